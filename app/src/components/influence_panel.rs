//! How far the other agents' most likely futures moved with the last change.

use crate::analysis::Analysis;
use leptos::prelude::*;

#[component]
pub fn InfluencePanel() -> impl IntoView {
    let a = expect_context::<Analysis>();
    let list = move || {
        let _span = crate::perf::span("st:render:influence");
        let scene = a.scene()?;
        let inf = a.influence();
        // The true reaction beside the model's, where the simulator re-ran the scene.
        let truth = a.rerun.with(|r| match r {
            crate::analysis::rerun::RerunState::Ready(v) => Some(v.clone()),
            _ => None,
        });
        let true_shift = move |id: &str| {
            truth.as_ref()?.rows.iter().find(|r| r.id == id).map(|r| format!(" (simulator: {:.2} m)", r.mean_shift_m))
        };
        if inf.is_empty() {
            return Some(view! { <div class="muted">"Change a goal or a mask to see how the other agents' predictions move."</div> }.into_any());
        }
        Some(view! {
            <ol class="influence" id="influence">
                {inf.into_iter().map(|(i, d)| view! {
                    <li data-agent-id=scene.agents[i].id.clone()>{format!(
                        "{} moved {:.2} m{}", scene.agents[i].id, d, true_shift(&scene.agents[i].id).unwrap_or_default()
                    )}</li>
                }).collect_view()}
            </ol>
        }.into_any())
    };
    view! {
        <section>
            <h2>"Influence of the last change"</h2>
            {list}
        </section>
    }
}
