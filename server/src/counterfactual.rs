//! `GET /api/scenes/{id}/counterfactual`: the simulator's answer to a what-if on a synthetic
//! scene ([`data::synthetic::counterfactual`]). The query names the intervened agent and either
//! an imposed path (`path=x,y;x,y;…`, world metres, one point per step after the current one)
//! or a behavioural intervention (`intervention=stop`, …); the answer is every agent's re-run
//! future (seen at the current step), how far it moved from the recorded one, and the collisions
//! the intervened agent is part of. A re-run is a few milliseconds of simulation; the route is
//! read-only like every other and under the same limits.

use crate::AppState;
use crate::error::AppError;
use crate::routes::{ApiPath, ApiQuery};
use axum::Json;
use axum::extract::State;
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use data::synthetic::counterfactual::{Counterfactual, CounterfactualError, Intervention, counterfactual, reactions};
use scene::Scene;
use scene::listing::{Rerun, RerunAgent, RerunCollision};
use serde::Deserialize;

/// `?agent=&path=` or `?agent=&intervention=`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CounterfactualQuery {
    /// The intervened agent's id (default: the scene's AV).
    pub agent: Option<String>,
    /// Imposed positions `x,y;x,y;…`, one per step after the current one.
    pub path: Option<String>,
    /// A behavioural intervention by name (`go-first`, `yield`, `stop`, …).
    pub intervention: Option<String>,
}

/// `x,y;x,y;…` as world positions (the simulator checks their number).
fn parse_path(text: &str) -> Result<Vec<[f64; 2]>, AppError> {
    text.split(';')
        .enumerate()
        .map(|(k, pair)| {
            let mut it = pair.split(',').map(|v| v.trim().parse::<f64>());
            match (it.next(), it.next(), it.next()) {
                (Some(Ok(x)), Some(Ok(y)), None) if x.is_finite() && y.is_finite() => Ok([x, y]),
                _ => Err(AppError::BadQuery(format!("path point {k} is {pair:?}: expected two finite numbers `x,y`"))),
            }
        })
        .collect()
}

/// The answer: the intervened agent first, then every other agent seen at the current step,
/// with its shift from the recorded future ([`reactions`]) and its end speed.
fn rerun(factual: &Scene, cf: &Counterfactual, agent: usize) -> Rerun {
    let c = factual.timing.current_step;
    let n = factual.timing.num_steps;
    let dt = factual.timing.dt as f64;
    let s = &cf.scene;
    let moved = reactions(factual, s, agent);
    let mut order = vec![cf.agent];
    order.extend((0..s.agents.len()).filter(|&i| i != cf.agent && s.agents[i].track.valid[c]));
    let agents = order
        .into_iter()
        .map(|i| {
            let a = &s.agents[i];
            let t = &a.track;
            let last = (c..n).rev().find(|&k| t.valid[k]).unwrap_or(c);
            let end_speed = if last > 0 && t.valid[last - 1] {
                (t.x[last] - t.x[last - 1]).hypot(t.y[last] - t.y[last - 1]) / dt
            } else {
                (t.vx[last] as f64).hypot(t.vy[last] as f64)
            };
            let shift = moved.iter().find(|r| r.agent == a.id);
            RerunAgent {
                id: a.id.clone(),
                future: (c + 1..n).map(|k| t.valid[k].then(|| [t.x[k], t.y[k]])).collect(),
                max_shift_m: shift.map_or(0.0, |r| r.max_shift_m),
                mean_shift_m: shift.map_or(0.0, |r| r.mean_shift_m),
                end_speed,
            }
        })
        .collect();
    Rerun {
        scene: factual.id.clone(),
        agent: factual.agents[agent].id.clone(),
        intervention: cf.intervention.to_string(),
        path_deviation_m: cf.path_deviation_m,
        collisions: cf
            .collisions
            .iter()
            .filter(|c| c.involves_intervened)
            .map(|c| RerunCollision { step: c.step, agents: c.agents.clone() })
            .collect(),
        agents,
    }
}

/// `GET /api/scenes/{id}/counterfactual`.
pub async fn counterfactual_get(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
    ApiQuery(query): ApiQuery<CounterfactualQuery>,
) -> Result<Response, AppError> {
    let entry = state.scenes.get(&id).ok_or(AppError::SceneNotFound(id))?;
    let scene = &entry.scene;
    let agent = match &query.agent {
        Some(a) => scene
            .agents
            .iter()
            .position(|x| &x.id == a)
            .ok_or_else(|| AppError::BadQuery(format!("scene {} has no agent {a:?}", scene.id)))?,
        None => scene.av.ok_or_else(|| AppError::BadQuery(format!("scene {} names no AV: give agent=", scene.id)))?,
    };
    let intervention = match (&query.path, &query.intervention) {
        (Some(path), None) => Intervention::Path(parse_path(path)?),
        (None, Some(name)) => name
            .parse()
            .map_err(|e: data::synthetic::counterfactual::ParseInterventionError| AppError::BadQuery(e.to_string()))?,
        _ => return Err(AppError::BadQuery("give exactly one of path= and intervention=".into())),
    };
    // Milliseconds of simulation: off the async workers.
    let task = {
        let entry = entry.clone();
        tokio::task::spawn_blocking(move || counterfactual(&entry.scene, agent, &intervention))
    };
    let cf = task.await.map_err(|_| AppError::Internal)?.map_err(|e| match e {
        // The scene cannot be re-run, or the what-if does not apply: the request's problem.
        e @ (CounterfactualError::NotSynthetic(_)
        | CounterfactualError::NotApplicable { .. }
        | CounterfactualError::NotVisible { .. }
        | CounterfactualError::PathLength { .. }
        | CounterfactualError::AlreadyCounterfactual { .. }
        | CounterfactualError::NoSuchAgent { .. }) => AppError::BadQuery(e.to_string()),
        e => AppError::Unprocessable(e.to_string()),
    })?;
    let mut response = Json(rerun(&entry.scene, &cf, agent)).into_response();
    // Recomputed on every request (milliseconds); it has no validator to revalidate with.
    response.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    Ok(response)
}
