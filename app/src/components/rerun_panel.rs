//! The simulator's re-run of the current edit: who really reacts, and how far the model's
//! predicted reaction is from it. Its element reports the state and the figures in `data-*`
//! attributes (read by the end-to-end tests).

use crate::analysis::Analysis;
use crate::analysis::rerun::RerunState;
use leptos::prelude::*;

fn m(v: Option<f64>) -> String {
    v.map_or_else(|| "—".to_string(), |v| format!("{v:.2} m"))
}

#[component]
pub fn RerunPanel() -> impl IntoView {
    let a = expect_context::<Analysis>();
    let summary = move || match a.rerun.get() {
        RerunState::Ready(v) => serde_json::to_string(&*v).unwrap_or_default(),
        _ => String::new(),
    };
    let body = move || {
        match a.rerun.get() {
        RerunState::Off => None,
        RerunState::Idle(why) => Some(view! { <div class="muted">{why}</div> }.into_any()),
        RerunState::Loading => Some(view! { <div class="muted">"re-running the scene…"</div> }.into_any()),
        RerunState::Failed(e) => Some(view! { <div class="error">{e}</div> }.into_any()),
        RerunState::Ready(v) => Some(
            view! {
                <div>
                    {format!("{} follows {}", v.agent, v.imposed)}
                    {v.path_deviation_m.filter(|d| *d > 0.5).map(|d| format!(" (placed on the road {d:.1} m from it on average)"))}
                    {format!("; the re-run answered {:.0} ms after the release.", v.ms_after_release)}
                </div>
                <div id="rerun-error">{format!(
                    "{} agents react (> 2 m). Reaction error {} against {} for a model that does not react.",
                    v.reacting_agents, m(v.reaction_error_m), m(v.no_reaction_error_m)
                )}</div>
                {(!v.collisions.is_empty()).then(|| view! {
                    <div class="error">{format!("The imposed future collides: {}", v.collisions.join(", "))}</div>
                })}
                <ol class="influence">
                    {v.rows.iter().filter(|r| r.max_shift_m > 0.5).map(|r| view! {
                        <li data-agent-id=r.id.clone()>{format!(
                            "{} really moves {:.2} m (at most {:.1} m){}{}",
                            r.id,
                            r.mean_shift_m,
                            r.max_shift_m,
                            r.predicted_change_m
                                .map(|c| format!("; the model's most likely future moves up to {c:.1} m"))
                                .unwrap_or_default(),
                            r.reaction_error_m.map(|e| format!(", its reaction is off by {e:.2} m")).unwrap_or_default()
                        )}</li>
                    }).collect_view()}
                </ol>
            }
            .into_any(),
        ),
    }
    };
    view! {
        <section id="rerun" data-state=move || a.rerun.with(|r| r.label()) data-summary=summary>
            <h2>"Simulator's re-run"</h2>
            {move || (a.rerun.with(|r| *r == RerunState::Off)).then(|| view! {
                <div class="muted">"Tick “simulator's re-run” to see what the others would really do (synthetic scenes)."</div>
            })}
            {body}
        </section>
    }
}
