//! The futures of the first model and their scores (joint, or the selected agent's marginal
//! ones); a click selects a future.

use crate::analysis::Analysis;
use leptos::prelude::*;

#[component]
pub fn FuturesPanel() -> impl IntoView {
    let a = expect_context::<Analysis>();
    let list = move || {
        let _span = crate::perf::span("st:render:futures");
        let round = a.round.get();
        let p = round.predictions.first()?.clone();
        let scene = a.scene()?;
        let selected_agent = a.selected_agent.get().or(scene.av);
        let (label, probs): (String, Vec<f32>) = match &p.forecast.joint {
            Some(j) => (format!("{}: joint futures (one per colour, for every agent)", p.model), j.clone()),
            None => {
                let ag =
                    p.forecast.agents.iter().find(|x| Some(x.agent) == selected_agent).or(p.forecast.agents.first())?;
                (format!("{}: futures of {} (marginal)", p.model, scene.agents[ag.agent].id), ag.probabilities.clone())
            }
        };
        let mut order: Vec<usize> = (0..probs.len()).collect();
        order.sort_by(|&x, &y| probs[y].total_cmp(&probs[x]));
        Some(view! {
            <div class="muted">{label}</div>
            <ul class="future-list" id="futures">
                {order.into_iter().map(|k| {
                    let pk = probs[k];
                    view! {
                        <li data-future=k.to_string() class:selected=move || a.selected_future.get() == Some(k)
                            on:click=move |_| a.toggle_future(k)>
                            <span class="swatch" style=format!("background:{}", crate::palette::future(k))></span>
                            {format!("future {k}")}
                            <span class="bar" style=format!("width:{:.0}px", 80.0 * pk)></span>
                            {format!("{:.1} %", 100.0 * pk)}
                        </li>
                    }
                }).collect_view()}
            </ul>
        })
    };
    view! {
        <section>
            <h2>"Futures"</h2>
            {list}
        </section>
    }
}
