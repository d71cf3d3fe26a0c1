//! The panels beside the map: the agents and their masks, the futures and their scores, the
//! comparison of the models (scores, overlap, metrics) and the influence of the last change.

use super::{Analysis, Round};
use crate::inference::{ModelPrediction, to_world};
use crate::query::{AgentMode, Query};
use leptos::prelude::*;
use serde_json::json;

fn fmt_m(v: Option<f32>) -> String {
    v.map_or("–".into(), |v| format!("{v:.2} m"))
}

/// Agents whose part of the query differs between two queries.
fn touched(a: &Query, b: &Query) -> Vec<usize> {
    let mut v: Vec<usize> = a
        .modes
        .keys()
        .chain(b.modes.keys())
        .chain(a.goals.keys())
        .chain(b.goals.keys())
        .chain(a.edited.keys())
        .chain(b.edited.keys())
        .copied()
        .collect();
    v.sort_unstable();
    v.dedup();
    v.retain(|&x| a.mode(x) != b.mode(x) || a.goals.get(&x) != b.goals.get(&x) || a.edited.get(&x) != b.edited.get(&x));
    v
}

/// How far each other agent's most likely future moved with the last change (mean displacement
/// over the horizon, metres), largest first; empty without an earlier round.
pub fn influence(a: &Analysis) -> Vec<(usize, f64)> {
    let (Some(prev), round) = (a.previous.get(), a.round.get()) else { return Vec::new() };
    influence_between(&prev, &round)
}

fn best_world(p: &ModelPrediction, agent: usize) -> Option<Vec<[f64; 2]>> {
    let i = p.forecast.agents.iter().position(|x| x.agent == agent)?;
    let best = p.forecast.best_futures()[i];
    Some(p.forecast.agents[i].positions[best].iter().map(|q| to_world(&p.frame, *q)).collect())
}

pub fn influence_between(prev: &Round, round: &Round) -> Vec<(usize, f64)> {
    let (Some(old), Some(new)) = (prev.predictions.first(), round.predictions.first()) else { return Vec::new() };
    if old.model != new.model || prev.scene_id != round.scene_id {
        return Vec::new();
    }
    let skip = touched(&prev.query, &round.query);
    let mut out: Vec<(usize, f64)> = new
        .forecast
        .agents
        .iter()
        .filter(|x| !skip.contains(&x.agent) && round.query.mode(x.agent) == AgentMode::Predict)
        .filter_map(|x| {
            let (o, n) = (best_world(old, x.agent)?, best_world(new, x.agent)?);
            let k = o.len().min(n.len());
            (k > 0).then(|| {
                (x.agent, (0..k).map(|t| (o[t][0] - n[t][0]).hypot(o[t][1] - n[t][1])).sum::<f64>() / k as f64)
            })
        })
        .collect();
    out.sort_by(|x, y| y.1.total_cmp(&x.1));
    out
}

/// One row of the agent list: everything it shows, so that a row is rebuilt only when it changes.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
struct AgentRow {
    index: usize,
    id: String,
    kind: &'static str,
    is_av: bool,
    mode: AgentMode,
    /// The goal as shown (`★ x, y`).
    goal: Option<String>,
    edited: bool,
    dropped: bool,
}

#[component]
pub fn AgentPanel() -> impl IntoView {
    let a = expect_context::<Analysis>();
    let rows = Memo::new(move |_| {
        let _span = crate::perf::span("st:render:agents");
        let Some(scene) = a.scene() else { return Vec::new() };
        let query = a.query.get();
        let selected = a.selected_agent.get();
        let agents = Analysis::shown_agents(&scene, &query, selected);
        let slots: Vec<usize> = a.round.with(|r| r.predictions.first().map(|p| p.slots.clone()).unwrap_or_default());
        agents
            .into_iter()
            .map(|i| AgentRow {
                index: i,
                id: scene.agents[i].id.clone(),
                kind: scene.agents[i].kind.as_str(),
                is_av: scene.av == Some(i),
                mode: query.mode(i),
                goal: query.goals.get(&i).map(|g| format!("★ {:.1}, {:.1}", g[0], g[1])),
                edited: query.edited.contains_key(&i),
                dropped: !slots.is_empty() && !slots.contains(&i),
            })
            .collect::<Vec<_>>()
    });
    let row = move |r: AgentRow| {
        let i = r.index;
        let cycle = move |ev: leptos::ev::MouseEvent| {
            ev.stop_propagation();
            a.query.update(|q| {
                let next = q.mode(i).next();
                q.set_mode(i, next);
            });
        };
        let clear_goal = move |ev: leptos::ev::MouseEvent| {
            ev.stop_propagation();
            a.query.update(|q| {
                q.goals.remove(&i);
            });
        };
        view! {
            <li data-agent-id=r.id.clone() data-agent-index=i.to_string() data-mode=r.mode.label()
                class:selected=move || a.selected_agent.get() == Some(i)
                on:click=move |_| a.selected_agent.set(Some(i))>
                <span class="agent-name">{format!("{}{}", r.id, if r.is_av { " (AV)" } else { "" })}</span>
                <span class="meta">{r.kind}</span>
                <button class=format!("mode {}", r.mode.label()) title="cycle predict → condition → remove" on:click=cycle>
                    {r.mode.label()}{if r.edited { " (edited)" } else { "" }}
                </button>
                {r.goal.map(|g| view! {
                    <span class="goal">{g}</span>
                    <button class="clear-goal" on:click=clear_goal>"✕"</button>
                })}
                {r.dropped.then(|| view! { <span class="meta">" not among the model's agents"</span> })}
            </li>
        }
    };
    let edit_label =
        move || if a.editing.get() { "Stop editing the future" } else { "Edit the selected agent's future" };
    view! {
        <section>
            <h2>"Agents"</h2>
            <div class="muted">"Click an agent on the map to add it. The mode button cycles predict / condition / remove."</div>
            <ul class="agent-list" id="agents">
                // Keyed by the whole row: a goal drag rebuilds the AV's row only.
                <For each=move || rows.get() key=|r| r.clone() children=row />
            </ul>
            <div class="row">
                <button id="edit-future" disabled=move || a.selected_agent.get().is_none()
                    on:click=move |_| a.editing.update(|e| *e = !*e)>{edit_label}</button>
                <button id="reset-query" on:click=move |_| { a.query.set(Query::default()); a.editing.set(false); }>"Reset"</button>
            </div>
        </section>
    }
}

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
                            on:click=move |_| a.selected_future.update(|s| *s = if *s == Some(k) { None } else { Some(k) })>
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
                        x.positions.iter().map(|f| f.last().map_or([0.0; 2], |q| to_world(&p.frame, *q))).collect();
                    json!({
                        "index": x.agent,
                        "id": scene.agents[x.agent].id,
                        "mode": mode.label(),
                        "shown_future": shown_future,
                        "best": best[i],
                        "best_end": ends[best[i]],
                        "ends": ends,
                        "probabilities": x.probabilities,
                        "best_path": x.positions[best[i]].iter().map(|q| to_world(&p.frame, *q)).collect::<Vec<_>>(),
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
                "time_stride": p.time_stride,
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
                <tr><td>"inference"</td>{round.predictions.iter().map(|p| view! { <td>{format!("{:.0} ms ({})", p.ms, p.backend.label())}</td> }).collect_view()}</tr>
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

#[component]
pub fn InfluencePanel() -> impl IntoView {
    let a = expect_context::<Analysis>();
    let list = move || {
        let _span = crate::perf::span("st:render:influence");
        let scene = a.scene()?;
        let inf = influence(&a);
        if inf.is_empty() {
            return Some(view! { <div class="muted">"Change a goal or a mask to see how the other agents' predictions move."</div> }.into_any());
        }
        Some(view! {
            <ol class="influence" id="influence">
                {inf.into_iter().map(|(i, d)| view! {
                    <li data-agent-id=scene.agents[i].id.clone()>{format!("{} moved {:.2} m", scene.agents[i].id, d)}</li>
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
