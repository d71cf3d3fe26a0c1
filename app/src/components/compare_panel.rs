//! The models side by side (scores, overlap, metrics, time), and the round as JSON in the page's
//! `data-summary` (read by the end-to-end tests and the benchmark).

use crate::analysis::{Analysis, Round};
use crate::query::AgentMode;
use leptos::prelude::*;
use serde_json::json;

fn fmt_m(v: Option<f32>) -> String {
    v.map_or("–".into(), |v| format!("{v:.2} m"))
}

/// The round as JSON, for the page's `data-summary` (read by the end-to-end tests and bench).
fn summary(a: &Analysis, round: &Round) -> String {
    let Some(scene) = a.scene_untracked() else { return String::new() };
    let models: Vec<serde_json::Value> = round
        .predictions
        .iter()
        .map(|p| {
            let best = p.forecast.best_futures();
            let agents: Vec<serde_json::Value> = p
                .forecast
                .agents
                .iter()
                .enumerate()
                .map(|(i, x)| {
                    let mode = round.query.mode(x.agent);
                    // What the map draws for a conditioned agent: its edit or its recorded future.
                    let shown_future = (mode == AgentMode::Condition)
                        .then(|| crate::query::conditioned_future(&scene, &round.query, x.agent));
                    let ends: Vec<[f64; 2]> =
                        x.positions.iter().map(|f| f.last().map_or([0.0; 2], |q| p.frame.to_world(*q))).collect();
                    json!({
                        "index": x.agent,
                        "id": scene.agents[x.agent].id,
                        "av": scene.av == Some(x.agent),
                        "mode": mode.label(),
                        "shown_future": shown_future,
                        "best": best[i],
                        "best_end": ends[best[i]],
                        "ends": ends,
                        "probabilities": x.probabilities,
                        "best_path": x.positions[best[i]].iter().map(|q| p.frame.to_world(*q)).collect::<Vec<_>>(),
                    })
                })
                .collect();
            let overlapping: Vec<&str> = p
                .forecast
                .agents
                .iter()
                .zip(&p.overlaps)
                .filter(|(_, o)| **o)
                .map(|(x, _)| scene.agents[x.agent].id.as_str())
                .collect();
            json!({
                "model": p.model,
                "loss": format!("{:?}", p.loss),
                "backend": p.backend.label(),
                "ms": p.ms,
                "forward_ms": p.forward_ms,
                "thread": if p.in_worker { "worker" } else { "page" },
                "stored": p.stored,
                "time_stride": p.stride.stride,
                "overlap_rate": p.metrics.overlap_rate,
                "overlapping": overlapping,
                "min_ade": p.metrics.min_ade,
                "min_fde": p.metrics.min_fde,
                "min_sade": p.metrics.min_sade,
                "joint": p.forecast.joint,
                "agents": agents,
            })
        })
        .collect();
    json!({ "generation": round.generation, "scene": round.scene_id, "models": models }).to_string()
}

#[component]
pub fn ComparePanel() -> impl IntoView {
    let a = expect_context::<Analysis>();
    let table = move || {
        let _span = crate::perf::span("st:render:compare");
        let round = a.round.get();
        let scene = a.scene()?;
        Some(view! {
            <table class="compare" id="compare">
                <tr><th></th>{round.predictions.iter().map(|p| view! { <th>{p.model.clone()}</th> }).collect_view()}</tr>
                <tr><td>"loss"</td>{round.predictions.iter().map(|p| view! { <td>{format!("{:?}", p.loss)}</td> }).collect_view()}</tr>
                <tr><td>"top score"</td>{round.predictions.iter().map(|p| {
                    let top = match &p.forecast.joint {
                        Some(j) => j.iter().copied().fold(0.0f32, f32::max),
                        None => {
                            let v: Vec<f32> = p.forecast.agents.iter().map(|x| x.probabilities.iter().copied().fold(0.0f32, f32::max)).collect();
                            v.iter().sum::<f32>() / v.len().max(1) as f32
                        }
                    };
                    view! { <td>{format!("{:.1} %", 100.0 * top)}</td> }
                }).collect_view()}</tr>
                <tr><td>"overlap rate"</td>{round.predictions.iter().map(|p| view! {
                    <td class="overlap-rate" data-model=p.model.clone()>{p.metrics.overlap_rate.map_or("–".into(), |r| format!("{:.1} %", 100.0 * r))}</td>
                }).collect_view()}</tr>
                <tr><td>"overlapping"</td>{round.predictions.iter().map(|p| {
                    let ids: Vec<String> = p.forecast.agents.iter().zip(&p.overlaps).filter(|(_, o)| **o).map(|(x, _)| scene.agents[x.agent].id.clone()).collect();
                    view! { <td>{if ids.is_empty() { "none".to_string() } else { ids.join(", ") }}</td> }
                }).collect_view()}</tr>
                <tr><td>"minADE"</td>{round.predictions.iter().map(|p| view! { <td>{fmt_m(p.metrics.min_ade)}</td> }).collect_view()}</tr>
                <tr><td>"minFDE"</td>{round.predictions.iter().map(|p| view! { <td>{fmt_m(p.metrics.min_fde)}</td> }).collect_view()}</tr>
                <tr><td>"minSADE"</td>{round.predictions.iter().map(|p| view! { <td>{fmt_m(p.metrics.min_sade)}</td> }).collect_view()}</tr>
                <tr><td>"inference"</td>{round.predictions.iter().map(|p| view! { <td>{if p.stored { "none: stored in the report".to_string() } else { format!("{:.0} ms ({})", p.ms, p.backend.label()) }}</td> }).collect_view()}</tr>
            </table>
        })
    };
    let summary_attr = move || {
        let _span = crate::perf::span("st:render:summary");
        let round = a.round.get();
        summary(&a, &round)
    };
    view! {
        <section>
            <h2>"Marginal vs joint"</h2>
            <div class="muted">"Tick a second model to compare. Metrics against the recorded future of the shown agents, over the model's horizon; overlap on the most likely futures."</div>
            {table}
            <div id="predictions" hidden data-generation=move || a.round.get().generation.to_string() data-summary=summary_attr></div>
        </section>
    }
}
