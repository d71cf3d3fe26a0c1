//! The reaction loss of counterfactual pairs (`train --reaction-weight W`).
//!
//! A pair shows the model one past twice, under CMP on one agent (or GCP: its goal only), with
//! two futures of that agent: the recorded one and a simulator's re-run in which that agent was
//! intervened on and everybody else reacted, keeping their own parameters, routes and rules. The
//! minimum-over-futures loss alone does not ask a model to read the shown future: six futures can
//! cover both reactions without conditioning on anything (measured: the predictions of the others
//! move 4–18 cm where the re-run's move 5.4 m). This loss asks for the conditional change itself:
//! for every other predicted agent (never the intervened one: its change is the intervention, and
//! under GCP its hidden path is the likelihood's to learn), every hidden step and **every** future
//! `k`, the change of the predicted position between the two samples should be the change of the
//! ground truth,
//!
//! `Σ_{agents, steps} (1/F) Σ_k huber(Δpredicted_k − Δtrue)`, with `Δ = counterfactual − factual`,
//!
//! on x and y in the scene frame (the two samples share it: same past, same rotation), Huber
//! threshold 1 m. Every future moves by the true change because the re-run is an intervention
//! with all else held fixed: the reaction of an agent is a function of the intervened future, and
//! a mode of the agent's behaviour (its plan) stays that mode. Only the model's learned part can
//! lower it: the anchors of agents other than the intervened one are built from their past, the
//! same in both samples, so the anchors alone make `Δpredicted = 0` (the loss of not reacting).

use burn::tensor::{Device, Int, Tensor, TensorData};
use data::synthetic::counterfactual::REACTION_THRESHOLD_M;
use model::input::features::SceneFeatures;

/// Huber threshold of the reaction loss, metres (the default of [`ReactionTerm::huber_delta`]).
pub const REACTION_HUBER_DELTA: f64 = 1.0;

/// Which futures, how much of the agents that do not react, and which penalty the reaction
/// loss uses.
///
/// The defaults are the module docs' loss. The other choices test why a model trained with it
/// reacts less than the truth: past the Huber threshold the penalty is an absolute error, whose
/// minimiser under doubt is the *median* change — zero for every agent the model cannot tell
/// reacts with better than even odds — while a squared error's is the mean; and counting every
/// agent makes most of the term the agents that do not react (true change 0), where any change
/// the model predicts costs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReactionTerm {
    pub futures: ReactionFutures,
    /// The weight of the agents whose true future moves by no more than
    /// [`data::synthetic::counterfactual::REACTION_THRESHOLD_M`] at every counted step (the
    /// agents `eval --counterfactuals` scores as still), those moved further weighing 1: 1 counts
    /// every agent alike (the default), 0 only the reacting ones — the still ones are then left
    /// to the paper's loss of each sample, which already asks them to stay where their truth (the
    /// same in both) is — and a weight between trades the reacting agents' change against the
    /// still agents' false reactions.
    pub still_weight: f64,
    /// Huber threshold, metres: below it the penalty is squared, above it linear
    /// ([`REACTION_HUBER_DELTA`]; a threshold past every change makes it a squared error).
    pub huber_delta: f64,
}

impl Default for ReactionTerm {
    fn default() -> Self {
        Self { futures: ReactionFutures::Every, still_weight: 1.0, huber_delta: REACTION_HUBER_DELTA }
    }
}

/// Two samples of one batch that show the same past with two futures of one agent: batch indices
/// and, per agent the two share, its slot in each (matched by agent id, not by slot).
#[derive(Debug, Clone, PartialEq)]
pub struct PairSlots {
    /// Batch index of the factual sample.
    pub factual: usize,
    /// Batch index of the counterfactual sample.
    pub counterfactual: usize,
    /// `(factual slot, counterfactual slot)` of each agent in both.
    pub slots: Vec<(usize, usize)>,
    /// The intervened agent's `(factual slot, counterfactual slot)`, left out of the reaction
    /// loss: its change is the intervention, not a reaction, and its own hidden steps (those a
    /// goal-conditioned pair hides) are the likelihood's to supervise.
    pub intervened: Option<(usize, usize)>,
}

/// The host-side targets of one pair, built from the two samples' features.
#[derive(Debug, Clone)]
struct PairTarget {
    factual: usize,
    counterfactual: usize,
    factual_slots: Vec<i64>,
    counterfactual_slots: Vec<i64>,
    /// `[n, T, 2]`: the ground truth's change, counterfactual minus factual.
    change: Vec<f32>,
    /// `[n, T, 2]`: the factual sample's ground truth (zero where the weight is).
    factual_truth: Vec<f32>,
    /// `[n, T]`: where both samples hide the step, both have its ground truth and both predict
    /// the agent, the agent's weight (1, or [`ReactionTerm::still_weight`] for an agent that does
    /// not react); 0 elsewhere.
    weight: Vec<f32>,
}

fn target(features: &[SceneFeatures], pair: &PairSlots, still_weight: f64) -> Option<PairTarget> {
    let (f, c) = (&features[pair.factual], &features[pair.counterfactual]);
    let t = f.num_steps;
    if c.num_steps != t {
        return None;
    }
    let mut target = PairTarget {
        factual: pair.factual,
        counterfactual: pair.counterfactual,
        factual_slots: Vec::new(),
        counterfactual_slots: Vec::new(),
        change: Vec::new(),
        factual_truth: Vec::new(),
        weight: Vec::new(),
    };
    for &(sf, sc) in &pair.slots {
        if !(f.predicted[sf] && c.predicted[sc]) || pair.intervened == Some((sf, sc)) {
            continue;
        }
        let mut any = false;
        let mut shift = 0.0f32;
        for s in 0..t {
            let (i, j) = (sf * t + s, sc * t + s);
            let counts = f.hidden[i] && c.hidden[j] && f.ground_truth_valid[i] && c.ground_truth_valid[j];
            any |= counts;
            target.weight.push(if counts { 1.0 } else { 0.0 });
            let mut change = [0.0f32; 2];
            for (k, change) in change.iter_mut().enumerate() {
                *change = c.ground_truth[j * 4 + k] - f.ground_truth[i * 4 + k];
                target.change.push(if counts { *change } else { 0.0 });
                target.factual_truth.push(if counts { f.ground_truth[i * 4 + k] } else { 0.0 });
            }
            if counts {
                shift = shift.max(change[0].hypot(change[1]));
            }
        }
        let weight = if f64::from(shift) > REACTION_THRESHOLD_M { 1.0 } else { still_weight as f32 };
        if any && weight > 0.0 {
            target.factual_slots.push(sf as i64);
            target.counterfactual_slots.push(sc as i64);
            let n = target.weight.len();
            target.weight[n - t..].iter_mut().for_each(|w| *w *= weight);
        } else {
            target.weight.truncate(target.weight.len() - t);
            target.change.truncate(target.change.len() - 2 * t);
            target.factual_truth.truncate(target.factual_truth.len() - 2 * t);
        }
    }
    (!target.factual_slots.is_empty()).then_some(target)
}

/// The reaction loss of the `pairs` of a batch, summed over pairs (the caller averages over the
/// batch's scenes like the other terms); 0 without pairs, or when no pair has an agent it hides
/// in both samples.
///
/// # Shapes
/// - `trajectories`: `[batch, futures, agents, time, 7]`, in the batch order of `features`
/// - output: `[1]`
pub fn reaction_loss(
    trajectories: &Tensor<5>,
    features: &[SceneFeatures],
    pairs: &[PairSlots],
    device: &Device,
) -> Tensor<1> {
    reaction_loss_of(trajectories, features, pairs, ReactionTerm::default(), device)
}

/// Which futures the reaction loss asks to move by the true change.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ReactionFutures {
    /// Every future, averaged (the module docs' loss).
    #[default]
    Every,
    /// Only the factual sample's best future: the one whose positions of the pair's agents are
    /// nearest the factual ground truth (summed distance over the counted steps, each agent's
    /// weighted as the term weighs it ([`ReactionTerm::still_weight`]), as the joint
    /// loss picks a scene's best future), not divided by `F`. A future is a mode — fast, slow,
    /// another route — and an intervention does not move every mode by the same metres (a
    /// follower of an AV that stops ends behind it whatever its speed was), so only the mode the
    /// factual truth took has the true change for its target (`train --reaction-best-future`).
    Best,
}

/// [`reaction_loss`] with the choice of futures, still agents' weight and penalty.
pub fn reaction_loss_of(
    trajectories: &Tensor<5>,
    features: &[SceneFeatures],
    pairs: &[PairSlots],
    term: ReactionTerm,
    device: &Device,
) -> Tensor<1> {
    let [_, f, a, t, _] = trajectories.dims();
    let mut total = Tensor::<1>::zeros([1], device);
    let delta = term.huber_delta;
    for pair in pairs.iter().filter_map(|p| target(features, p, term.still_weight)) {
        let n = pair.factual_slots.len();
        let positions = |index: usize, slots: Vec<i64>| {
            let slots = Tensor::<1, Int>::from_data(TensorData::new(slots, [n]), device);
            trajectories.clone().slice([index..index + 1, 0..f, 0..a, 0..t, 0..2]).select(2, slots)
        };
        let factual = positions(pair.factual, pair.factual_slots);
        let mut predicted = positions(pair.counterfactual, pair.counterfactual_slots).sub(factual.clone());
        let change = Tensor::<5>::from_data(TensorData::new(pair.change, [1, 1, n, t, 2]), device);
        let weight = Tensor::<5>::from_data(TensorData::new(pair.weight, [1, 1, n, t, 1]), device);
        let mut futures_counted = f;
        if term.futures == ReactionFutures::Best {
            let truth = Tensor::<5>::from_data(TensorData::new(pair.factual_truth, [1, 1, n, t, 2]), device);
            let distance = factual.detach().sub(truth).powi_scalar(2).sum_dim(4).sqrt().mul(weight.clone());
            let per_future = distance.sum_dim(3).sum_dim(2).reshape([f]);
            let per_future = per_future.into_data().convert::<f32>().try_to_vec::<f32>().unwrap_or_default();
            let best = per_future.iter().enumerate().min_by(|x, y| x.1.total_cmp(y.1)).map_or(0, |(k, _)| k);
            predicted = predicted.slice([0..1, best..best + 1, 0..n, 0..t, 0..2]);
            futures_counted = 1;
        }
        let error = predicted.sub(change).abs();
        let clipped = error.clone().clamp_max(delta);
        let huber = clipped.clone().mul(clipped.clone()).mul_scalar(0.5).add(error.sub(clipped).mul_scalar(delta));
        total = total.add(huber.mul(weight).sum().div_scalar(futures_counted as f64));
    }
    total
}
