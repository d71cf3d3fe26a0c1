//! Measuring counterfactual predictions against counterfactual truth.
//!
//! A *pair* is a factual synthetic scene and its counterfactual re-run
//! ([`data::synthetic::counterfactual`]): the same past, one agent's future changed by an
//! intervention, the others' futures the simulator's reaction. The model is conditioned (CMP) on
//! the intervened agent's future in each scene — the imposed one, then the factual one — and
//! the other agents' predictions are compared with the re-run:
//!
//! * **reacting agents**: agents whose true future moves by more than
//!   [`REACTION_THRESHOLD_M`] at some future step valid in both scenes;
//! * `min_ade` / `min_fde`: theirs against the re-run futures (every future of the
//!   counterfactual prediction, the best one; over the whole future, 8 s on WOMD timing);
//! * `reaction_error_m`: the mean, over their future steps valid in both scenes, of the distance
//!   between the predicted change (the most likely counterfactual future minus the most likely
//!   factual one) and the true change; `no_reaction_error_m`: the same for a model whose
//!   predicted change is zero (the mean true change); `predicted_change_m`: the mean length of
//!   the predicted change (does the model react at all?); `reaction_gain`: the least-squares
//!   gain of the predicted change on the true one, `Σ predicted · true / Σ |true|²` over the
//!   same steps (1 for the truth, 0 for no reaction, 0.5 for the right way at half the size);
//! * `still_change_m`: the same length for the other agents, whose true future moves by no more
//!   than the threshold (`still_agents` of them): the false reactions, so that a model that
//!   moves everyone scores no better on the reacting agents unseen; `still_error_m`: their
//!   reaction error (as `reaction_error_m`, against their small true change);
//! * `all_reaction_error_m` / `all_no_reaction_error_m`: the reaction error and the no-reaction
//!   error over every other agent predicted in both scenes, reacting or not, pooled by step: a
//!   model gains here only when it reacts where the truth does and not elsewhere;
//! * **who reacts**: each agent predicted in both scenes is scored by its predicted change's
//!   largest length over the counted steps (the truth's largest length is what makes it a
//!   reacting agent); `who_reacts_auc` is the probability that a reacting agent's score exceeds
//!   a still agent's (ties count one half: 0.5 for a predictor that moves nobody or everybody
//!   alike, 1 for one that ranks every reacting agent above every still one), whatever the
//!   size of the change; `reacting_detected` is the share of reacting agents whose predicted
//!   change exceeds the threshold somewhere, `still_false_alarms` the share of still agents whose
//!   does — the app's user sees both as "who moves";
//! * `order_accuracy`: for pairs whose interacting pair includes the intervened agent and whose
//!   order at the conflict is decided after the current step, the share where the predicted
//!   order matches the re-run's — the conflict point is the re-run's
//!   ([`stats::pair_outcome`]), the intervened agent reaches it along its imposed future, the
//!   partner along its most likely predicted future (never reaching it: it comes second);
//!   `order_flip_accuracy`: the same on the pairs whose intervention changed who goes first (the
//!   factual scene's order at its own conflict is the other one), where predicting the factual
//!   order is wrong — on all pairs a model that does not react scores about as well as one that
//!   does, since most interventions leave the order as it was.
//!
//! The most likely future is the model's own view: the joint argmax for a joint model, each
//! agent's argmax for a marginal one. The constant-velocity baseline is scored the same way (it
//! cannot react: its reaction error equals the no-reaction error).

use crate::evaluate::{EvalOptions, Prediction, predict_with_masks};
use burn::module::Module;
use burn::tensor::Device;
use data::synthetic::counterfactual::REACTION_THRESHOLD_M;
use data::synthetic::stats;
use model::input::masks::TaskMask;
use model::nn::loss::LossFormulation;
use model::output::baseline::constant_velocity;
use model::output::forecast::{AgentTruth, Forecast};
use model::predict::PredictError;
use model::{ModelConfig, SceneTransformer};
use scene::Scene;
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};

/// A factual scene and one of its counterfactual re-runs.
#[derive(Debug, Clone)]
pub struct CounterfactualPair {
    pub factual: Scene,
    pub counterfactual: Scene,
    /// The intervention's name (`metadata.extra["intervention"]`).
    pub intervention: String,
    /// The intervened agent's index in each scene.
    pub factual_agent: usize,
    pub counterfactual_agent: usize,
}

/// Scenes that do not make pairs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PairError {
    #[error("counterfactual {scene} names its factual scene {of}, which is not among the scenes given")]
    MissingFactual { scene: String, of: String },
    #[error("counterfactual {scene}: its intervened agent {agent:?} is missing from it or from its factual scene")]
    MissingAgent { scene: String, agent: String },
    #[error("counterfactual {scene}: metadata {key:?} is missing")]
    Metadata { scene: String, key: &'static str },
    #[error("no counterfactual scenes among the {0} scenes given (write them with `generate --counterfactuals K`)")]
    None(usize),
}

/// Where one pair's scenes are in a list of scenes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PairIndex {
    /// Index of the factual scene.
    pub factual: usize,
    /// Index of the counterfactual scene.
    pub counterfactual: usize,
    /// The intervention's name (`metadata.extra["intervention"]`).
    pub intervention: String,
    /// The intervened agent's index in each scene.
    pub factual_agent: usize,
    pub counterfactual_agent: usize,
}

/// Whether a scene is a counterfactual re-run (its metadata names its factual scene).
pub fn is_counterfactual(scene: &Scene) -> bool {
    scene.metadata.extra.contains_key("counterfactual_of")
}

/// Every counterfactual among `scenes` with its factual scene (also among them), by index, in the
/// order the counterfactuals come; none is not an error here.
pub fn pair_indices(scenes: &[Scene]) -> Result<Vec<PairIndex>, PairError> {
    let by_id: HashMap<&str, usize> = scenes.iter().enumerate().map(|(i, s)| (s.id.as_str(), i)).collect();
    let mut out = Vec::new();
    for (counterfactual, cf) in scenes.iter().enumerate() {
        let extra = &cf.metadata.extra;
        let Some(of) = extra.get("counterfactual_of") else { continue };
        let meta = |key: &'static str| {
            extra.get(key).cloned().ok_or_else(|| PairError::Metadata { scene: cf.id.clone(), key })
        };
        let agent_id = meta("intervened_agent")?;
        let intervention = meta("intervention")?;
        let factual = *by_id
            .get(of.as_str())
            .ok_or_else(|| PairError::MissingFactual { scene: cf.id.clone(), of: of.clone() })?;
        let find = |s: &Scene| s.agents.iter().position(|a| a.id == agent_id);
        let (Some(factual_agent), Some(counterfactual_agent)) = (find(&scenes[factual]), find(cf)) else {
            return Err(PairError::MissingAgent { scene: cf.id.clone(), agent: agent_id });
        };
        out.push(PairIndex { factual, counterfactual, intervention, factual_agent, counterfactual_agent });
    }
    Ok(out)
}

/// Pairs every counterfactual among `scenes` with its factual scene (also among them), in the
/// order the counterfactuals come.
pub fn pair_up(scenes: &[Scene]) -> Result<Vec<CounterfactualPair>, PairError> {
    let pairs = pair_indices(scenes)?;
    if pairs.is_empty() {
        return Err(PairError::None(scenes.len()));
    }
    Ok(pairs
        .into_iter()
        .map(|p| CounterfactualPair {
            factual: scenes[p.factual].clone(),
            counterfactual: scenes[p.counterfactual].clone(),
            intervention: p.intervention,
            factual_agent: p.factual_agent,
            counterfactual_agent: p.counterfactual_agent,
        })
        .collect())
}

/// The figures of one predictor on a set of pairs (see the module docs).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct CounterfactualMetrics {
    pub pairs: usize,
    pub reacting_agents: usize,
    /// Length of the future scored, seconds.
    pub horizon_s: f64,
    pub min_ade: Option<f64>,
    pub min_fde: Option<f64>,
    pub reaction_error_m: Option<f64>,
    pub no_reaction_error_m: Option<f64>,
    /// The mean length of the predicted change (0 for a predictor that does not react).
    pub predicted_change_m: Option<f64>,
    /// How much of the true change the predicted one carries, on the reacting agents' steps:
    /// the least-squares gain `Σ predicted · true / Σ |true|²` (1 for the truth, 0 for no
    /// reaction; a predictor that reacts the right way with half the size scores 0.5).
    pub reaction_gain: Option<f64>,
    /// Agents predicted in both scenes whose true future moves by no more than the threshold.
    pub still_agents: usize,
    /// The mean length of their predicted change over their steps valid in both (0 for a
    /// predictor that does not react; the truth's is at most the threshold).
    pub still_change_m: Option<f64>,
    /// Their reaction error: the mean distance between the predicted and the true change.
    pub still_error_m: Option<f64>,
    /// The reaction error over every other agent predicted in both scenes (reacting and still,
    /// pooled by step), and the same for a predictor that does not react.
    pub all_reaction_error_m: Option<f64>,
    pub all_no_reaction_error_m: Option<f64>,
    /// Does the predictor tell who reacts? The probability that a reacting agent's largest
    /// predicted change exceeds a still agent's (ties one half; module docs).
    pub who_reacts_auc: Option<f64>,
    /// The share of reacting agents whose predicted change exceeds the threshold at some step.
    pub reacting_detected: Option<f64>,
    /// The share of still agents whose predicted change exceeds the threshold at some step.
    pub still_false_alarms: Option<f64>,
    /// `reaction_error_m` with the change read from one future index in both predictions, the
    /// factual prediction's most likely (the same mode, shifted or not): what is left when
    /// the most likely future does not switch between modes.
    pub reaction_error_same_future_m: Option<f64>,
    /// The same with the best future index per agent (the one whose change is closest to the
    /// true change over the agent's steps): does any mode move the right way?
    pub reaction_error_best_future_m: Option<f64>,
    pub order_accuracy: Option<f64>,
    /// Pairs whose order at the conflict was scored.
    pub order_pairs: usize,
    /// `order_accuracy` on the scored pairs whose intervention changed the order.
    pub order_flip_accuracy: Option<f64>,
    /// Scored pairs whose intervention changed the order.
    pub order_flip_pairs: usize,
}

#[derive(Debug, Clone, Default)]
struct Sums {
    pairs: usize,
    reacting: usize,
    horizon_s: f64,
    ade: (f64, usize),
    fde: (f64, usize),
    /// The reacting agents' change sums.
    reaction: ChangeSums,
    /// Sums of the reaction error of the same future index and of the best one (same steps).
    reaction_index: (f64, f64),
    /// The change sums of the agents that do not react.
    still: ChangeSums,
    /// Per agent predicted in both scenes: its largest predicted change and whether it reacts
    /// (the still agents are those that do not).
    who_reacts: Vec<(f64, bool)>,
    order: (usize, usize),
    /// Correct and scored orders on the pairs whose intervention changed the order.
    flipped: (usize, usize),
}

/// One counted step's predicted change against the true change.
#[derive(Debug, Clone, Copy)]
struct StepChange {
    /// The distance between the two changes.
    error: f64,
    /// The true change's length.
    truth: f64,
    /// The predicted change's length.
    predicted: f64,
    /// The predicted change's component along the true change, times the true change's length
    /// (their dot product).
    along: f64,
}

/// Sums over counted steps of [`StepChange`] (and of the true change's squared length), and the
/// steps counted.
#[derive(Debug, Clone, Copy, Default)]
struct ChangeSums {
    error: f64,
    truth: f64,
    predicted: f64,
    along: f64,
    truth_squared: f64,
    steps: usize,
}

impl ChangeSums {
    fn add(&mut self, c: StepChange) {
        self.error += c.error;
        self.truth += c.truth;
        self.predicted += c.predicted;
        self.along += c.along;
        self.truth_squared += c.truth * c.truth;
        self.steps += 1;
    }

    fn and(self, other: ChangeSums) -> ChangeSums {
        ChangeSums {
            error: self.error + other.error,
            truth: self.truth + other.truth,
            predicted: self.predicted + other.predicted,
            along: self.along + other.along,
            truth_squared: self.truth_squared + other.truth_squared,
            steps: self.steps + other.steps,
        }
    }

    /// The least-squares gain of the predicted change on the true change, `Σ p·t / Σ |t|²`.
    fn gain(&self) -> Option<f64> {
        (self.truth_squared > 0.0).then(|| self.along / self.truth_squared)
    }
}

impl Sums {
    fn report(&self) -> CounterfactualMetrics {
        let mean = |(s, n): (f64, usize)| (n > 0).then(|| s / n as f64);
        let (r, all) = (self.reaction, self.reaction.and(self.still));
        CounterfactualMetrics {
            pairs: self.pairs,
            reacting_agents: self.reacting,
            horizon_s: self.horizon_s,
            min_ade: mean(self.ade),
            min_fde: mean(self.fde),
            reaction_error_m: mean((r.error, r.steps)),
            no_reaction_error_m: mean((r.truth, r.steps)),
            predicted_change_m: mean((r.predicted, r.steps)),
            reaction_gain: r.gain(),
            still_agents: self.who_reacts.iter().filter(|(_, reacts)| !reacts).count(),
            still_change_m: mean((self.still.predicted, self.still.steps)),
            still_error_m: mean((self.still.error, self.still.steps)),
            all_reaction_error_m: mean((all.error, all.steps)),
            all_no_reaction_error_m: mean((all.truth, all.steps)),
            who_reacts_auc: auc(&self.who_reacts),
            reacting_detected: share(&self.who_reacts, true),
            still_false_alarms: share(&self.who_reacts, false),
            reaction_error_same_future_m: mean((self.reaction_index.0, r.steps)),
            reaction_error_best_future_m: mean((self.reaction_index.1, r.steps)),
            order_accuracy: (self.order.1 > 0).then(|| self.order.0 as f64 / self.order.1 as f64),
            order_pairs: self.order.1,
            order_flip_accuracy: (self.flipped.1 > 0).then(|| self.flipped.0 as f64 / self.flipped.1 as f64),
            order_flip_pairs: self.flipped.1,
        }
    }
}

/// The probability that a positive's score exceeds a negative's, ties counting one half (the
/// area under the ROC curve, by the Mann–Whitney rank sum); `None` without both.
fn auc(scored: &[(f64, bool)]) -> Option<f64> {
    let positives = scored.iter().filter(|s| s.1).count();
    let negatives = scored.len() - positives;
    if positives == 0 || negatives == 0 {
        return None;
    }
    let mut sorted = scored.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Sum of the positives' ranks (1-based), tied scores sharing their mean rank.
    let mut rank_sum = 0.0;
    let mut i = 0;
    while i < sorted.len() {
        let j = i + sorted[i..].iter().take_while(|s| s.0 == sorted[i].0).count();
        let mean_rank = (i + 1 + j) as f64 / 2.0;
        rank_sum += mean_rank * sorted[i..j].iter().filter(|s| s.1).count() as f64;
        i = j;
    }
    let (p, n) = (positives as f64, negatives as f64);
    Some((rank_sum - p * (p + 1.0) / 2.0) / (p * n))
}

/// The share of the agents with `reacts` whose largest predicted change exceeds the threshold.
fn share(scored: &[(f64, bool)], reacts: bool) -> Option<f64> {
    let of: Vec<f64> = scored.iter().filter(|s| s.1 == reacts).map(|s| s.0).collect();
    (!of.is_empty()).then(|| of.iter().filter(|&&c| c > REACTION_THRESHOLD_M).count() as f64 / of.len() as f64)
}

/// How the intervened agent is shown to the model in both scenes of a pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Conditioning {
    /// Its whole future (CMP): the paper's conditional motion prediction.
    #[default]
    Future,
    /// Its goal only (GCP on its last valid future step, without heading): what the app's star
    /// gives, so the reaction must be read from where it ends, not how it gets there.
    Goal,
}

/// The counterfactual report of a model beside constant velocity, pooled and by intervention.
#[derive(Debug, Clone, Serialize)]
pub struct CounterfactualReport {
    /// How the intervened agent was shown.
    pub conditioning: Conditioning,
    #[serde(flatten)]
    pub model: CounterfactualMetrics,
    pub constant_velocity: CounterfactualMetrics,
    pub by_intervention: BTreeMap<String, CounterfactualMetrics>,
}

fn xy(p: [f32; 3]) -> [f64; 2] {
    [p[0] as f64, p[1] as f64]
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// What one predictor said in both scenes of a pair: the forecasts in its own view.
struct Said<'a> {
    factual: &'a Forecast,
    counterfactual: &'a Forecast,
}

/// Adds one pair's figures for one predictor to `sums`.
fn add_pair(
    sums: &mut Sums,
    pair: &CounterfactualPair,
    said: &Said,
    truths: (&[AgentTruth], &[AgentTruth]),
    p: &Prediction,
) {
    let (f_truths, cf_truths) = truths;
    let (factual, cf) = (&pair.factual, &pair.counterfactual);
    sums.pairs += 1;
    let future = cf.timing.num_steps - cf.timing.current_step - 1;
    sums.horizon_s = (future as f64 * cf.timing.dt as f64 * 1000.0).round() / 1000.0;
    let f_best = said.factual.best_futures();
    let cf_best = said.counterfactual.best_futures();
    for t_cf in cf_truths {
        let id = &cf.agents[t_cf.agent].id;
        let Some(t_f) = f_truths.iter().find(|t| &factual.agents[t.agent].id == id) else { continue };
        let both: Vec<usize> =
            (0..t_cf.valid.len().min(t_f.valid.len())).filter(|&k| t_cf.valid[k] && t_f.valid[k]).collect();
        let shift = both.iter().map(|&k| dist(xy(t_cf.positions[k]), xy(t_f.positions[k]))).fold(0.0, f64::max);
        let find = |f: &Forecast, a: usize| f.agents.iter().position(|x| x.agent == a);
        let found = (find(said.counterfactual, t_cf.agent), find(said.factual, t_f.agent));
        // The distance of a predicted change (future positions `p_cf` minus `p_f` at step `k`) from
        // the true change, the true change's length and the predicted change's.
        let change_error = |p_cf: &[[f32; 3]], p_f: &[[f32; 3]], k: usize| {
            let predicted = [p_cf[k][0] as f64 - p_f[k][0] as f64, p_cf[k][1] as f64 - p_f[k][1] as f64];
            let truth = [
                t_cf.positions[k][0] as f64 - t_f.positions[k][0] as f64,
                t_cf.positions[k][1] as f64 - t_f.positions[k][1] as f64,
            ];
            StepChange {
                error: dist(predicted, truth),
                truth: dist([0.0, 0.0], truth),
                predicted: dist([0.0, 0.0], predicted),
                along: predicted[0] * truth[0] + predicted[1] * truth[1],
            }
        };
        // Adds the agent's counted steps of the change from `p_f` to `p_cf` to `into`; returns the
        // largest predicted change among them.
        let add_steps = |into: &mut ChangeSums, p_cf: &[[f32; 3]], p_f: &[[f32; 3]]| {
            let changes = both.iter().map(|&k| change_error(p_cf, p_f, k));
            changes.fold(0.0f64, |largest, change| {
                into.add(change);
                largest.max(change.predicted)
            })
        };
        if shift <= REACTION_THRESHOLD_M {
            if let (Some(i_cf), Some(i_f)) = found {
                let p_cf = &said.counterfactual.agents[i_cf].positions[cf_best[i_cf]];
                let p_f = &said.factual.agents[i_f].positions[f_best[i_f]];
                let largest = add_steps(&mut sums.still, p_cf, p_f);
                sums.who_reacts.push((largest, false));
            }
            continue;
        }
        sums.reacting += 1;
        let (Some(i_cf), Some(i_f)) = found else {
            continue;
        };
        let a_cf = &said.counterfactual.agents[i_cf];
        let a_f = &said.factual.agents[i_f];
        // minADE / minFDE against the re-run.
        let valid: Vec<usize> = (0..t_cf.valid.len()).filter(|&k| t_cf.valid[k]).collect();
        if !valid.is_empty() {
            let ade = a_cf
                .positions
                .iter()
                .map(|fut| {
                    valid.iter().map(|&k| dist(xy(fut[k]), xy(t_cf.positions[k]))).sum::<f64>() / valid.len() as f64
                })
                .fold(f64::INFINITY, f64::min);
            sums.ade.0 += ade;
            sums.ade.1 += 1;
        }
        let last = t_cf.valid.len() - 1;
        if t_cf.valid[last] {
            let fde = a_cf
                .positions
                .iter()
                .map(|fut| dist(xy(fut[last]), xy(t_cf.positions[last])))
                .fold(f64::INFINITY, f64::min);
            sums.fde.0 += fde;
            sums.fde.1 += 1;
        }
        // The predicted change of the most likely future against the true change; the same
        // with one future index in both (the factual's most likely, then the best).
        let (p_cf, p_f) = (&a_cf.positions[cf_best[i_cf]], &a_f.positions[f_best[i_f]]);
        let largest = add_steps(&mut sums.reaction, p_cf, p_f);
        sums.who_reacts.push((largest, true));
        let index_error =
            |j: usize| both.iter().map(|&k| change_error(&a_cf.positions[j], &a_f.positions[j], k).error).sum::<f64>();
        sums.reaction_index.0 += index_error(f_best[i_f]);
        sums.reaction_index.1 += (0..a_f.positions.len()).map(index_error).fold(f64::INFINITY, f64::min);
    }
    // Who passes the conflict first.
    let Some([a, b]) = cf.interacting_pair else { return };
    let me = pair.counterfactual_agent;
    let partner = if a == me {
        b
    } else if b == me {
        a
    } else {
        return;
    };
    let c = cf.timing.current_step;
    let Some(outcome) = stats::pair_outcome(cf, me, partner).filter(|o| o.second_step > c) else { return };
    let Some(i) = said.counterfactual.agents.iter().position(|x| x.agent == partner) else { return };
    // The re-run with the partner's future replaced by its most likely predicted one.
    let mut predicted = cf.clone();
    let frame = &p.features.frame;
    let track = &mut predicted.agents[partner].track;
    for (k, q) in said.counterfactual.agents[i].positions[cf_best[i]].iter().enumerate() {
        let t = c + 1 + k;
        if t < track.len() {
            let [x, y] = frame.to_world(*q);
            (track.x[t], track.y[t], track.valid[t]) = (x, y, true);
        }
    }
    // Never meeting the intervened agent: the partner did not reach the conflict first.
    let me_first = stats::pair_outcome(&predicted, me, partner).is_none_or(|o| o.first == me);
    let correct = me_first == (outcome.first == me);
    sums.order.1 += 1;
    sums.order.0 += usize::from(correct);
    // Did the intervention change the order? The factual scene's own outcome, its agents
    // matched by id.
    let f_partner = factual.agents.iter().position(|x| x.id == cf.agents[partner].id);
    let flipped = f_partner
        .and_then(|fp| stats::pair_outcome(factual, pair.factual_agent, fp))
        .filter(|o| o.second_step > c)
        .is_some_and(|o| (o.first == pair.factual_agent) != (outcome.first == me));
    if flipped {
        sums.flipped.1 += 1;
        sums.flipped.0 += usize::from(correct);
    }
}

/// Sums the counterfactual figures of a model (trained with `formulation`) and of constant
/// velocity, pair by pair.
#[derive(Debug, Clone)]
pub struct CounterfactualScorer {
    formulation: LossFormulation,
    /// How the predictions added were conditioned, for the report.
    conditioning: Conditioning,
    model: Sums,
    baseline: Sums,
    by_intervention: BTreeMap<String, Sums>,
}

impl CounterfactualScorer {
    pub fn new(formulation: LossFormulation, conditioning: Conditioning) -> Self {
        CounterfactualScorer {
            formulation,
            conditioning,
            model: Sums::default(),
            baseline: Sums::default(),
            by_intervention: BTreeMap::new(),
        }
    }

    /// Adds a pair with the model's predictions on its factual and counterfactual scene (each
    /// made on the prepared scene, conditioned on the intervened agent's future or goal, as
    /// [`evaluate_counterfactuals`] makes them; a test may hand-make them).
    pub fn add(&mut self, pair: &CounterfactualPair, factual: &Prediction, counterfactual: &Prediction) {
        let view = |p: &Prediction| match self.formulation {
            LossFormulation::Joint => p.joint.clone(),
            LossFormulation::Marginal => p.marginal.clone(),
        };
        let (vf, vcf) = (view(factual), view(counterfactual));
        let said = Said { factual: &vf, counterfactual: &vcf };
        let truths = (factual.truths.as_slice(), counterfactual.truths.as_slice());
        add_pair(&mut self.model, pair, &said, truths, counterfactual);
        add_pair(
            self.by_intervention.entry(pair.intervention.clone()).or_default(),
            pair,
            &said,
            truths,
            counterfactual,
        );
        let scored = |p: &Prediction| p.truths.iter().map(|t| t.agent).collect::<Vec<_>>();
        let cv_f = constant_velocity(&pair.factual, &factual.features.frame, &scored(factual));
        let cv_cf = constant_velocity(&pair.counterfactual, &counterfactual.features.frame, &scored(counterfactual));
        let said = Said { factual: &cv_f, counterfactual: &cv_cf };
        add_pair(&mut self.baseline, pair, &said, truths, counterfactual);
    }

    pub fn finish(self) -> CounterfactualReport {
        CounterfactualReport {
            conditioning: self.conditioning,
            model: self.model.report(),
            constant_velocity: self.baseline.report(),
            by_intervention: self.by_intervention.into_iter().map(|(k, v)| (k, v.report())).collect(),
        }
    }
}

/// The masks and scored agents of one scene of a pair: the intervened agent shown as
/// `conditioning` says, the other agents to predict scored.
fn task(scene: &Scene, agent: usize, conditioning: Conditioning) -> (TaskMask, Vec<usize>) {
    let mask = match conditioning {
        Conditioning::Future => TaskMask::conditional(scene, &[agent]),
        Conditioning::Goal => {
            let mut mask = TaskMask::goal_conditioned(scene, &[agent]);
            mask.goals.iter_mut().for_each(|g| g.heading = None);
            mask
        }
    };
    (mask, scene.to_predict.iter().copied().filter(|&a| a != agent).collect())
}

/// Runs `model` on every pair (both scenes prepared for the model, conditioned on the
/// intervened agent's future or goal) and scores them.
pub fn evaluate_counterfactuals(
    model: &SceneTransformer,
    config: &ModelConfig,
    formulation: LossFormulation,
    pairs: &[CounterfactualPair],
    conditioning: Conditioning,
    options: &EvalOptions,
    device: &Device,
) -> Result<CounterfactualReport, PredictError> {
    let model = model.valid();
    let mut scorer = CounterfactualScorer::new(formulation, conditioning);
    let chunk = options.batch_size.max(2) / 2;
    for group in pairs.chunks(chunk.max(1)) {
        let prepared: Vec<CounterfactualPair> = group
            .iter()
            .map(|p| CounterfactualPair {
                factual: config.prepare(&p.factual),
                counterfactual: config.prepare(&p.counterfactual),
                ..p.clone()
            })
            .collect();
        let mut scenes = Vec::new();
        let mut masks = Vec::new();
        let mut scored = Vec::new();
        for p in &prepared {
            for (scene, agent) in [(&p.factual, p.factual_agent), (&p.counterfactual, p.counterfactual_agent)] {
                let (mask, agents) = task(scene, agent, conditioning);
                scenes.push(scene.clone());
                masks.push(mask);
                scored.push(agents);
            }
        }
        let predictions = predict_with_masks(&model, config, &scenes, &masks, &scored, options, device)?;
        for (p, two) in prepared.iter().zip(predictions.chunks(2)) {
            scorer.add(p, &two[0], &two[1]);
        }
    }
    Ok(scorer.finish())
}

#[cfg(test)]
mod tests {
    use super::{auc, share};

    #[test]
    fn auc_counts_the_ordered_pairs_and_ties_as_one_half() {
        // Positives 3 and 1, negatives 2 and 0: of the four (positive, negative) pairs, three
        // are ordered (3 > 2, 3 > 0, 1 > 0) and one is not (1 < 2).
        let scored = [(3.0, true), (2.0, false), (1.0, true), (0.0, false)];
        assert_eq!(auc(&scored), Some(0.75));
        // A tie between a positive and a negative counts one half: (3 > 1) 1, (1 = 1) 0.5.
        assert_eq!(auc(&[(3.0, true), (1.0, true), (1.0, false)]), Some(0.75));
        // Everyone alike: one half; perfectly separated: 1; reversed: 0.
        assert_eq!(auc(&[(0.0, true), (0.0, false), (0.0, false)]), Some(0.5));
        assert_eq!(auc(&[(5.0, true), (4.0, true), (1.0, false)]), Some(1.0));
        assert_eq!(auc(&[(0.0, true), (4.0, false)]), Some(0.0));
        assert_eq!(auc(&[(1.0, true)]), None);
        assert_eq!(auc(&[]), None);
    }

    #[test]
    fn shares_count_changes_past_the_threshold() {
        let scored = [(2.5, true), (1.0, true), (2.0, false), (3.0, false), (0.1, false), (0.0, false)];
        assert_eq!(share(&scored, true), Some(0.5));
        assert_eq!(share(&scored, false), Some(0.25));
        assert_eq!(share(&[(3.0, true)], false), None);
    }
}
