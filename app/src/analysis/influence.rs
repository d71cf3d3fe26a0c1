//! The influence of the last change: how far each other agent's most likely future moved.

use super::{Analysis, Round};
use crate::inference::ModelPrediction;
use crate::query::{AgentMode, Query};
use leptos::prelude::*;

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

/// The most likely future of `agent` in world coordinates.
fn best_world(p: &ModelPrediction, agent: usize) -> Option<Vec<[f64; 2]>> {
    let i = p.forecast.agents.iter().position(|x| x.agent == agent)?;
    let best = p.forecast.best_futures()[i];
    Some(p.forecast.agents[i].positions[best].iter().map(|q| p.frame.to_world(*q)).collect())
}

/// How far each agent the change between `prev` and `round` did not touch moved (mean
/// displacement of its most likely future over the horizon, metres, first model), largest
/// first; empty when the rounds are of different scenes or models.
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

impl Analysis {
    /// How far each other agent's most likely future moved with the last change (mean
    /// displacement over the horizon, metres), largest first; empty without an earlier round.
    pub fn influence(&self) -> Vec<(usize, f64)> {
        let (Some(prev), round) = (self.previous.get(), self.round.get()) else { return Vec::new() };
        influence_between(&prev, &round)
    }
}
