//! The plots of the selected agent (the AV when none is selected) under the first model: the
//! futures' scores, every future's error against the recorded future over time, and the speed
//! profile of the selected (else the most likely) future. Drawn by [`crate::plots`].

use crate::analysis::Analysis;
use crate::plots::{error_svg, scores_svg, speed_svg};
use leptos::prelude::*;

/// One plot, or the reason there is none.
fn figure(id: &'static str, plot: Result<String, String>) -> impl IntoView {
    match plot {
        Ok(svg) => view! { <div class="plot" id=id inner_html=svg></div> }.into_any(),
        Err(why) => view! { <div class="plot muted" id=id>{why}</div> }.into_any(),
    }
}

#[component]
pub fn PlotsPanel() -> impl IntoView {
    let a = expect_context::<Analysis>();
    let plots = move || {
        let _span = crate::perf::span("st:render:plots");
        let round = a.round.get();
        let p = round.predictions.first()?.clone();
        let scene = a.scene()?;
        let agent = a.selected_agent.get().or(scene.av)?;
        let i = p.forecast.agents.iter().position(|x| x.agent == agent)?;
        let forecast = &p.forecast.agents[i];
        let selected = a.selected_future.get().filter(|&k| k < forecast.positions.len());
        let shown = selected.unwrap_or(p.forecast.best_futures()[i]);
        let probabilities = p.forecast.joint.clone().unwrap_or_else(|| forecast.probabilities.clone());
        let step_seconds = p.stride.seconds_per_step(scene.timing.dt) as f64;
        let truth = p.truths.iter().find(|t| t.agent == agent);
        let no_truth = || Err("no recorded future for this agent".to_string());
        Some(view! {
            <div class="muted">{format!("{} under {}", scene.agents[agent].id, p.model)}</div>
            {figure("plot-scores", scores_svg(&probabilities, Some(shown)))}
            {figure("plot-error", truth.map_or_else(no_truth, |t| error_svg(forecast, t, step_seconds, shown)))}
            {figure("plot-speed", truth.map_or_else(no_truth, |t| speed_svg(forecast, t, step_seconds, shown)))}
        })
    };
    view! {
        <section>
            <h2>"Plots"</h2>
            {plots}
        </section>
    }
}
