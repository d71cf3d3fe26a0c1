//! The simulator's re-run of the current edit (synthetic scenes): what the other agents would
//! really have done had the edited agent followed its new future. The server re-runs the scene
//! (`GET /api/scenes/{id}/counterfactual`, a few milliseconds of simulation) with the agent's
//! future imposed — its edited future, or the model's most likely path to its goal — and the
//! page draws every agent's re-run future beside the prediction, with the reaction error:
//! how far the model's predicted change (its prediction with the edit, minus its prediction with
//! the agent's recorded future shown) is from the true change (the re-run minus the recorded
//! future), on the agents whose true future moves by more than 2 m — the figure
//! `eval --counterfactuals` reports.

use super::{Analysis, Round};
use crate::inference::ModelPrediction;
use crate::query::{AgentMode, Query};
use leptos::prelude::*;
use scene::Scene;
use scene::listing::Rerun;
use serde::Serialize;
use std::sync::Arc;

/// An agent whose true future moves by more than this reacts (metres, as in `eval`).
pub const REACTION_THRESHOLD_M: f64 = 2.0;

/// What the page says of one agent of the re-run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RerunRow {
    pub id: String,
    /// Largest and mean distance between its re-run and recorded futures, metres.
    pub max_shift_m: f64,
    pub mean_shift_m: f64,
    pub end_speed: f64,
    /// Where its re-run ends (world).
    pub end: Option<[f64; 2]>,
    /// Mean distance between the model's predicted change and the true change over the model's
    /// future steps (reacting agents the model predicts).
    pub reaction_error_m: Option<f64>,
    /// On the same steps: the largest length of the model's predicted change (its most likely
    /// future with the edit minus with the recorded future shown) — does it react at all?
    pub predicted_change_m: Option<f64>,
    /// On the same steps: the mean length of the true change, the reaction error of a model
    /// that does not react (a reaction error below it is a change toward the re-run).
    pub no_reaction_error_m: Option<f64>,
}

/// A finished re-run with the page's figures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RerunView {
    /// The intervened agent and how (its edited future, or its path to its goal).
    pub agent: String,
    pub imposed: &'static str,
    pub path_deviation_m: Option<f64>,
    /// Collisions of the intervened agent in the re-run, as `step: a × b`.
    pub collisions: Vec<String>,
    /// Every other agent, largest true reaction first.
    pub rows: Vec<RerunRow>,
    pub reacting_agents: usize,
    /// Over the reacting agents the model predicts: the mean distance between predicted and
    /// true change, and the mean true change (what a model that does not react would score).
    pub reaction_error_m: Option<f64>,
    pub no_reaction_error_m: Option<f64>,
    /// From the pointer's release (or the last change of the inputs) to this answer, ms.
    pub ms_after_release: f64,
    /// The server's re-run request alone (simulation and transfer), ms.
    pub fetch_ms: f64,
    /// Re-run futures by scene agent index, for drawing (not in the summary).
    #[serde(skip)]
    pub futures: Vec<(usize, Vec<Option<[f64; 2]>>)>,
}

/// Where the re-run stands.
#[derive(Clone, Debug, PartialEq, Default)]
pub enum RerunState {
    /// The toggle is off.
    #[default]
    Off,
    /// Nothing to re-run, and why (not a synthetic scene; no edit or goal).
    Idle(String),
    Loading,
    Ready(Arc<RerunView>),
    Failed(String),
}

impl RerunState {
    /// `data-state` of the page's re-run element.
    pub fn label(&self) -> &'static str {
        match self {
            RerunState::Off => "off",
            RerunState::Idle(_) => "idle",
            RerunState::Loading => "loading",
            RerunState::Ready(_) => "ready",
            RerunState::Failed(_) => "failed",
        }
    }
}

/// Whether the server can re-run `scene`: a scene of our synthetic generator (not a re-run).
pub fn can_rerun(scene: &Scene) -> bool {
    let extra = &scene.metadata.extra;
    extra.get("generator").is_some_and(|g| g == "scene-transformer-synthetic")
        && !extra.contains_key("counterfactual_of")
}

/// The intervened agent of `query`: the AV if it has a goal or an edited future, else the first
/// agent that has one.
pub fn intervened(scene: &Scene, query: &Query) -> Option<usize> {
    let has = |a: usize| query.edited.contains_key(&a) || query.goals.contains_key(&a);
    scene.av.filter(|&a| has(a)).or_else(|| query.edited.keys().chain(query.goals.keys()).copied().min())
}

/// The most likely future of `agent` in `p`, world positions at the model's future steps.
fn best_world(p: &ModelPrediction, agent: usize) -> Option<Vec<[f64; 2]>> {
    let i = p.forecast.agents.iter().position(|x| x.agent == agent)?;
    let best = p.forecast.best_futures()[i];
    Some(p.forecast.agents[i].positions[best].iter().map(|q| p.frame.to_world(*q)).collect())
}

/// `points` at the model's future steps (scene steps `stride.future_steps`) as one point per
/// scene step after the current one: linear between them, from the current position, held after
/// the last.
pub fn to_scene_steps(
    scene: &Scene,
    agent: usize,
    stride: scene::Stride,
    points: &[[f64; 2]],
) -> Option<Vec<[f64; 2]>> {
    let c = scene.timing.current_step;
    let n = scene.timing.num_steps;
    let t = &scene.agents.get(agent)?.track;
    if !t.valid.get(c).copied().unwrap_or(false) || points.is_empty() {
        return None;
    }
    let mut knots: Vec<(usize, [f64; 2])> = vec![(c, [t.x[c], t.y[c]])];
    knots.extend(stride.future_steps(n).zip(points.iter().copied()));
    Some(
        (c + 1..n)
            .map(|s| {
                let k = knots.partition_point(|&(step, _)| step < s);
                match (knots.get(k.wrapping_sub(1)), knots.get(k)) {
                    (Some(&(s0, p0)), Some(&(s1, p1))) if s1 > s0 => {
                        let w = (s - s0) as f64 / (s1 - s0) as f64;
                        [p0[0] + w * (p1[0] - p0[0]), p0[1] + w * (p1[1] - p0[1])]
                    }
                    (_, Some(&(_, p))) => p,
                    (Some(&(_, p)), None) => p,
                    (None, None) => [t.x[c], t.y[c]],
                }
            })
            .collect(),
    )
}

/// The imposed future of `agent` under `round`'s query: its edited future, else the model's
/// most likely path to its goal; at every scene step after the current one.
fn imposed(scene: &Scene, round: &Round, agent: usize) -> Option<(Vec<[f64; 2]>, &'static str)> {
    let p = round.predictions.first()?;
    if let Some(e) = round.query.edited.get(&agent) {
        return Some((to_scene_steps(scene, agent, p.stride, e)?, "its edited future"));
    }
    let path = best_world(p, agent)?;
    Some((to_scene_steps(scene, agent, p.stride, &path)?, "the model's most likely path to its goal"))
}

/// The query whose prediction the change is measured from: `query` with `agent`'s goal and
/// edit taken away and its recorded future shown (the factual side of `eval --counterfactuals`).
pub fn base_query(query: &Query, agent: usize) -> Query {
    let mut q = query.clone();
    q.goals.remove(&agent);
    q.edited.remove(&agent);
    q.set_mode(agent, AgentMode::Condition);
    q
}

/// The page's figures of a re-run: per agent its true reaction and, where the model predicts it
/// in both `with_edit` and `base`, the reaction error.
pub fn view_of(
    scene: &Scene,
    answer: &Rerun,
    with_edit: &ModelPrediction,
    base: Option<&ModelPrediction>,
    imposed: &'static str,
) -> RerunView {
    let c = scene.timing.current_step;
    let index = |id: &str| scene.agents.iter().position(|a| a.id == id);
    let mut rows = Vec::new();
    let (mut err, mut none, mut n) = (0.0, 0.0, 0usize);
    let mut futures = Vec::new();
    let mut reacting = 0;
    for ag in &answer.agents {
        let Some(i) = index(&ag.id) else { continue };
        futures.push((i, ag.future.clone()));
        if ag.id == answer.agent {
            continue;
        }
        let mut row = RerunRow {
            id: ag.id.clone(),
            max_shift_m: ag.max_shift_m,
            mean_shift_m: ag.mean_shift_m,
            end_speed: ag.end_speed,
            end: ag.future.iter().rev().find_map(|p| *p),
            reaction_error_m: None,
            predicted_change_m: None,
            no_reaction_error_m: None,
        };
        if ag.max_shift_m > REACTION_THRESHOLD_M {
            reacting += 1;
            if let (Some(base), Some(now), Some(b)) =
                (base.and_then(|b| best_world(b, i)), best_world(with_edit, i), base)
            {
                let t = &scene.agents[i].track;
                let (mut e, mut k, mut largest, mut still) = (0.0, 0usize, 0.0f64, 0.0);
                for (j, s) in b.stride.future_steps(scene.timing.num_steps).enumerate() {
                    let (Some(p0), Some(p1), Some(Some(r))) = (base.get(j), now.get(j), ag.future.get(s - c - 1))
                    else {
                        continue;
                    };
                    if !t.valid[s] {
                        continue;
                    }
                    let predicted = [p1[0] - p0[0], p1[1] - p0[1]];
                    let truth = [r[0] - t.x[s], r[1] - t.y[s]];
                    let d = (predicted[0] - truth[0]).hypot(predicted[1] - truth[1]);
                    e += d;
                    err += d;
                    none += truth[0].hypot(truth[1]);
                    still += truth[0].hypot(truth[1]);
                    largest = largest.max(predicted[0].hypot(predicted[1]));
                    k += 1;
                    n += 1;
                }
                row.reaction_error_m = (k > 0).then(|| e / k as f64);
                row.predicted_change_m = (k > 0).then_some(largest);
                row.no_reaction_error_m = (k > 0).then(|| still / k as f64);
            }
        }
        rows.push(row);
    }
    rows.sort_by(|a, b| b.max_shift_m.total_cmp(&a.max_shift_m));
    RerunView {
        agent: answer.agent.clone(),
        imposed,
        path_deviation_m: answer.path_deviation_m,
        collisions: answer
            .collisions
            .iter()
            .map(|c| format!("step {}: {} × {}", c.step, c.agents[0], c.agents[1]))
            .collect(),
        rows,
        reacting_agents: reacting,
        reaction_error_m: (n > 0).then(|| err / n as f64),
        no_reaction_error_m: (n > 0).then(|| none / n as f64),
        ms_after_release: 0.0,
        fetch_ms: 0.0,
        futures,
    }
}

/// The prediction the reaction is measured from, kept while its inputs stay the same.
#[derive(Clone)]
pub struct BaseRound {
    pub scene_id: String,
    pub model: String,
    pub query: Query,
    pub agents: Vec<usize>,
    pub prediction: ModelPrediction,
}

impl Analysis {
    /// After a round: re-runs the scene for the current edit (when the toggle is on) and measures
    /// the model's reaction against it. Runs inside the inference loop, so that the prediction
    /// it needs without the edit is never run beside another round.
    pub async fn refresh_rerun(&self) {
        if !self.show_rerun.get_untracked() {
            self.rerun.set(RerunState::Off);
            return;
        }
        let Some(scene) = self.scene_untracked() else { return };
        if !can_rerun(&scene) {
            self.rerun.set(RerunState::Idle("only synthetic scenes can be re-run by the simulator".into()));
            return;
        }
        let round = self.round.get_untracked();
        let Some(agent) = intervened(&scene, &round.query) else {
            self.rerun.set(RerunState::Idle("drag a goal star or edit a future to see the simulator's answer".into()));
            // The AV is the agent edited most: its prediction without the edit is ready then.
            if let Some(av) = scene.av {
                self.base_round(&scene, &round, av).await;
            }
            return;
        };
        let Some((path, how)) = imposed(&scene, &round, agent) else {
            self.rerun.set(RerunState::Idle("the model has no future for the edited agent yet".into()));
            return;
        };
        self.rerun.set(RerunState::Loading);
        let generation = round.generation;
        let fetch_start = crate::perf::now_ms();
        let answer = crate::api::fetch_rerun(&scene.id, &scene.agents[agent].id, &path).await;
        let fetch_ms = crate::perf::now_ms() - fetch_start;
        let answer = match answer {
            Ok(a) => a,
            Err(e) => {
                self.rerun.set(RerunState::Failed(e));
                return;
            }
        };
        let Some(with_edit) = round.predictions.first() else { return };
        let base = self.base_round(&scene, &round, agent).await;
        if self.round.with_untracked(|r| r.generation) != generation {
            return; // A newer round will refresh it.
        }
        let mut view = view_of(&scene, &answer, with_edit, base.as_ref().map(|b| &b.prediction), how);
        let changed = self.released_ms.get_value().max(self.last_change_ms.get_value());
        view.ms_after_release = crate::perf::now_ms() - changed;
        view.fetch_ms = fetch_ms;
        self.rerun.set(RerunState::Ready(Arc::new(view)));
    }

    /// The first model's prediction for [`base_query`] (cached while scene, model, query and the
    /// agents shown stay the same).
    async fn base_round(&self, scene: &Scene, round: &Round, agent: usize) -> Option<BaseRound> {
        let p = round.predictions.first()?;
        let query = base_query(&round.query, agent);
        let agents: Vec<usize> = p.forecast.agents.iter().map(|a| a.agent).collect();
        let cached = self.rerun_base.with_value(|b| {
            b.as_ref()
                .filter(|b| b.scene_id == scene.id && b.model == p.model && b.query == query && b.agents == agents)
                .cloned()
        });
        if cached.is_some() {
            return cached;
        }
        let service = self.service.get_value();
        let prediction = service.predict(&p.model, p.loss, p.backend, scene, &query, &agents).await.ok()?;
        let base = BaseRound { scene_id: scene.id.clone(), model: p.model.clone(), query, agents, prediction };
        self.rerun_base.set_value(Some(base.clone()));
        Some(base)
    }
}
