//! One optimiser step's gradients, optionally over data-parallel shards of the batch: each shard
//! runs the forward and backward pass as a task of rayon's pool with its own replica of the model
//! (`Module::fork`: the same parameters as fresh autodiff leaves, so the shards' graphs are
//! independent), and the gradients are summed weighted by each shard's share of the scenes. The
//! loss is a mean over the batch's scenes, so this is the gradient of the whole batch except for
//! batch normalisation, whose batch statistics are then each shard's own (as in DDP without
//! synchronised batch norm); the running averages are shared and see every shard. A
//! counterfactual pair's reaction loss ([`crate::reaction_loss`]) needs both its samples in one
//! shard ([`crate::TrainingConfig::check`] refuses a split that would cut a pair).

use crate::optimizer::scale_gradients;
use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor};
use model::SceneTransformer;
use model::input::batch::batch;
use model::input::features::{FeatureError, SceneFeatures};
use model::nn::loss::LossConfig;
use rayon::prelude::*;

use crate::goal_path_loss::goal_path_loss;
use crate::reaction_loss::{PairSlots, ReactionTerm, reaction_loss_of};
use crate::road_loss::{RoadSample, road_loss};
use crate::sampler::StepBatch;

/// The gradients of one step and the loss terms they came from (means over the batch).
pub struct StepGradients {
    pub grads: GradientsParams,
    pub loss: f32,
    pub regression: f32,
    pub classification: f32,
    /// The reaction loss of the batch's counterfactual pairs (0 without pairs or weight).
    pub reaction: f32,
    /// The road loss of the batch (0 without its weight).
    pub road: f32,
    /// The goal path loss of the batch (0 without its weight).
    pub goal_path: f32,
}

/// The loss a step minimises: the paper's, plus the reaction loss of the counterfactual pairs
/// weighted by `reaction_weight`, the road loss weighted by `road_weight` and the goal path loss
/// weighted by `goal_path_weight`.
#[derive(Debug, Clone)]
pub struct StepLoss {
    pub loss: LossConfig,
    pub reaction_weight: f64,
    /// Which futures the reaction loss counts, the weight of its still agents and its Huber
    /// threshold ([`crate::TrainingConfig::reaction_best_future`], `reaction_reacting_only` and
    /// `reaction_still_weight`, `reaction_huber_delta`).
    pub reaction: ReactionTerm,
    /// A counterfactual pair's two samples share their best future (joint loss:
    /// [`LossConfig::forward_paired`]).
    pub pair_minimum: bool,
    /// Weight of the road loss ([`crate::road_loss`]).
    pub road_weight: f64,
    /// Weight of the goal path loss ([`crate::goal_path_loss`]).
    pub goal_path_weight: f64,
    /// Each agent kind's weight in the paper's loss, indexed by `AgentKind::index`
    /// ([`crate::TrainingConfig::kind_weights`]; all 1 is the paper's loss).
    pub kind_weights: [f64; scene::AgentKind::ALL.len()],
}

/// `[batch, agents]`: each slot's kind weight (1 for padding, which the loss masks anyway), or
/// `None` when every kind weighs 1.
fn agent_weights(features: &[SceneFeatures], agents: usize, table: &[f64], device: &Device) -> Option<Tensor<2>> {
    if table.iter().all(|&w| w == 1.0) {
        return None;
    }
    let mut weights = vec![1.0f32; features.len() * agents];
    for (s, one) in features.iter().enumerate() {
        for (slot, kind) in one.kinds.iter().enumerate() {
            weights[s * agents + slot] = table[kind.index()] as f32;
        }
    }
    Some(Tensor::from_data(burn::tensor::TensorData::new(weights, [features.len(), agents]), device))
}

/// Adds every gradient of `from` into `into`.
struct Sum<'a> {
    into: &'a mut GradientsParams,
    from: &'a mut GradientsParams,
}

impl ModuleVisitor for Sum<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.from.remove::<D>(param.id) {
            let total = match self.into.remove::<D>(param.id) {
                Some(t) => t.add(g),
                None => g,
            };
            self.into.register(param.id, total);
        }
    }
}

fn one_shard(
    model: &SceneTransformer,
    features: &[SceneFeatures],
    pairs: &[PairSlots],
    roads: &[Option<RoadSample>],
    embedding_dim: usize,
    loss: &StepLoss,
    device: &Device,
) -> Result<StepGradients, FeatureError> {
    let batch = batch(features, embedding_dim, device)?;
    let output = model.forward(batch.input.clone());
    let partners: Option<Vec<usize>> = loss.pair_minimum.then(|| {
        let mut partners: Vec<usize> = (0..features.len()).collect();
        for p in pairs {
            partners[p.factual] = p.counterfactual;
            partners[p.counterfactual] = p.factual;
        }
        partners
    });
    let agents = batch.predicted.dims()[1];
    let weights = agent_weights(features, agents, &loss.kind_weights, device);
    let terms = loss.loss.forward_paired(&output, &batch, partners.as_deref(), weights);
    let scalar = |t: &Tensor<1>| t.clone().inner().into_scalar::<f32>();
    let mut total = terms.total;
    let mut reaction = 0.0;
    if loss.reaction_weight > 0.0 && !pairs.is_empty() {
        let term = reaction_loss_of(&output.trajectories, features, pairs, loss.reaction, device)
            .div_scalar(features.len() as f64);
        reaction = scalar(&term);
        total = total.add(term.mul_scalar(loss.reaction_weight));
    }
    let mut road = 0.0;
    if loss.road_weight > 0.0 {
        let (term, _) = road_loss(&output.trajectories, features, roads, device);
        let term = term.div_scalar(features.len() as f64);
        road = scalar(&term);
        total = total.add(term.mul_scalar(loss.road_weight));
    }
    let mut goal_path = 0.0;
    if loss.goal_path_weight > 0.0 {
        let (term, _) =
            goal_path_loss(&output.trajectories, &batch.ground_truth, features, loss.loss.laplace_target_scale, device);
        let term = term.div_scalar(features.len() as f64);
        goal_path = scalar(&term);
        total = total.add(term.mul_scalar(loss.goal_path_weight));
    }
    let (value, regression, classification) =
        (scalar(&total), scalar(&terms.regression), scalar(&terms.classification));
    let grads = GradientsParams::from_grads(total.backward(), model);
    Ok(StepGradients { grads, loss: value, regression, classification, reaction, road, goal_path })
}

/// One shard's part of a step: its samples, its pairs (indices within the shard) and its
/// samples' road targets.
struct Shard<'a> {
    features: &'a [SceneFeatures],
    pairs: Vec<PairSlots>,
    roads: &'a [Option<RoadSample>],
}

/// The gradients of the batch in `shards` tasks of rayon's pool (1, or 0: on this thread, no
/// replica; never more shards than scenes). A pair cut by the split loses its reaction term (the
/// config check refuses such splits).
pub fn step_gradients(
    model: &SceneTransformer,
    step: &StepBatch,
    shards: usize,
    embedding_dim: usize,
    loss: &StepLoss,
    device: &Device,
) -> Result<StepGradients, FeatureError> {
    let features = &step.features;
    let shards = shards.clamp(1, features.len().max(1));
    if shards == 1 {
        return one_shard(model, features, &step.pairs, &step.roads, embedding_dim, loss, device);
    }
    let per_shard = features.len().div_ceil(shards);
    let parts: Vec<Shard> = features
        .chunks(per_shard)
        .enumerate()
        .map(|(i, part)| {
            let range = i * per_shard..i * per_shard + part.len();
            let pairs = step
                .pairs
                .iter()
                .filter(|p| range.contains(&p.factual) && range.contains(&p.counterfactual))
                .map(|p| PairSlots {
                    factual: p.factual - range.start,
                    counterfactual: p.counterfactual - range.start,
                    slots: p.slots.clone(),
                    intervened: p.intervened,
                })
                .collect();
            let roads = step.roads.get(range).unwrap_or(&[]);
            Shard { features: part, pairs, roads }
        })
        .collect();
    // The first shard runs on the model itself, the others on replicas; gradients are keyed by
    // parameter id, which a replica shares with `model`.
    let replicas: Vec<SceneTransformer> =
        (0..parts.len()).map(|i| if i == 0 { model.clone() } else { model.clone().fork(device) }).collect();
    // The shards run as tasks of rayon's pool, the one burn-flex's kernels (gemm, softmax) split
    // their work on: a shard waiting for such a kernel then works on it (or on the other shard)
    // instead of blocking its own thread beside the pool's.
    let results: Vec<Result<StepGradients, FeatureError>> = replicas
        .into_par_iter()
        .zip(parts.par_iter())
        .map(|(replica, Shard { features: part, pairs, roads })| {
            one_shard(&replica, part, pairs, roads, embedding_dim, loss, device)
        })
        .collect();
    let mut total = StepGradients {
        grads: GradientsParams::new(),
        loss: 0.0,
        regression: 0.0,
        classification: 0.0,
        reaction: 0.0,
        road: 0.0,
        goal_path: 0.0,
    };
    for (part, result) in parts.iter().zip(results) {
        let mut shard = result?;
        let share = part.features.len() as f64 / features.len() as f64;
        scale_gradients(model, &mut shard.grads, share);
        model.visit(&mut Sum { into: &mut total.grads, from: &mut shard.grads });
        let share = share as f32;
        total.loss += share * shard.loss;
        total.regression += share * shard.regression;
        total.classification += share * shard.classification;
        total.reaction += share * shard.reaction;
        total.road += share * shard.road;
        total.goal_path += share * shard.goal_path;
    }
    Ok(total)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optimizer::global_norm;
    use model::ModelConfig;
    use model::input::features::scene_features;
    use model::input::masks::TaskMask;
    use model::nn::loss::LossFormulation;

    /// A small model seeded with `seed` and the features of synthetic train scene `index` under MP.
    fn model_and_scene(seed: u64, index: u64) -> (ModelConfig, SceneTransformer, SceneFeatures, Device) {
        let device = Device::flex().autodiff();
        device.seed(seed);
        let config = ModelConfig::small();
        let model = config.init(&device);
        let generator = data::synthetic::GeneratorConfig::default();
        let scene = config.prepare(&data::synthetic::generate(&generator, 0, data::synthetic::Split::Train, index));
        let mask = TaskMask::motion_prediction(&scene);
        let one = scene_features(&scene, &mask, &config.features()).expect("features");
        (config, model, one, device)
    }

    /// The paper's joint loss, each kind weighted by `kind_weights`.
    fn joint_loss(kind_weights: [f64; 4]) -> StepLoss {
        StepLoss {
            loss: LossConfig::new(LossFormulation::Joint),
            reaction_weight: 0.0,
            reaction: ReactionTerm::default(),
            pair_minimum: false,
            road_weight: 0.0,
            goal_path_weight: 0.0,
            kind_weights,
        }
    }

    /// Two shards give the whole batch's gradient up to batch norm's per-shard statistics: with
    /// the same scene in both halves, those statistics are the whole batch's too.
    #[test]
    fn two_shards_of_a_repeated_scene_give_the_batch_gradient() {
        let (config, model, one, device) = model_and_scene(3, 1);
        let step = StepBatch {
            features: vec![one.clone(), one.clone(), one.clone(), one],
            pairs: Vec::new(),
            roads: Vec::new(),
        };
        let loss = joint_loss([1.0; 4]);
        let whole = step_gradients(&model, &step, 1, config.embedding_dim, &loss, &device).unwrap();
        let split = step_gradients(&model, &step, 2, config.embedding_dim, &loss, &device).unwrap();
        assert!(
            (whole.loss - split.loss).abs() <= 1e-4 * whole.loss.abs().max(1.0),
            "{} vs {}",
            whole.loss,
            split.loss
        );
        let (a, b) = (global_norm(&model, &whole.grads), global_norm(&model, &split.grads));
        assert!(a > 0.0 && (a - b).abs() <= 1e-3 * a, "gradient norms {a} vs {b}");
    }

    /// Kind weights scale the regression of the agents of that kind: every kind at 2 doubles it
    /// (the joint best future is the same), a kind the scene lacks changes nothing.
    #[test]
    fn kind_weights_scale_the_regression_of_their_agents() {
        let (config, model, one, device) = model_and_scene(4, 2);
        let present: Vec<usize> = one.kinds.iter().map(|k| k.index()).collect();
        let absent = (0..4).find(|k| !present.contains(k)).expect("a scene without some kind");
        let step = StepBatch { features: vec![one.clone(), one], pairs: Vec::new(), roads: Vec::new() };
        let with = |table: [f64; 4]| {
            step_gradients(&model, &step, 1, config.embedding_dim, &joint_loss(table), &device).unwrap().regression
        };
        let plain = with([1.0; 4]);
        let doubled = with([2.0; 4]);
        assert!((doubled - 2.0 * plain).abs() <= 1e-4 * plain.abs().max(1.0), "{doubled} vs 2 x {plain}");
        let mut table = [1.0; 4];
        table[absent] = 5.0;
        assert!((with(table) - plain).abs() <= 1e-5 * plain.abs().max(1.0), "an absent kind changed the loss");
    }
}
