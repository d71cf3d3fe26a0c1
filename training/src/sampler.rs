//! The training batches: which scenes, under which task masks, with which augmentation. Every draw
//! is a function of the run's seed and the sample number only, so a resumed run builds exactly the
//! batches the uninterrupted run would have.
//!
//! With [`TrainingConfig::counterfactual_pairs`] `P > 0`, each batch of `B` is `B − 2P` ordinary
//! samples of the set's factual scenes and `P` counterfactual pairs: a factual scene and one of
//! its re-runs, side by side, both under CMP on the intervened agent, with one rotation and the
//! same agents dropped. The two samples show the same past and differ only in the intervened
//! agent's future and the others' reactions to it: the one signal that teaches a conditional
//! model to react.

use crate::config::{Tasks, TrainingConfig};
use crate::counterfactual::{PairError, PairIndex, is_counterfactual, pair_indices};
use crate::dataset::{DatasetError, SceneSet, sample_scene};
use crate::reaction_loss::PairSlots;
use crate::road_loss::RoadSample;
use model::input::features::{FeatureError, SceneFeatures, scene_features};
use model::input::masks::{TaskMask, sample_agent_dropout, sample_task_mask};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scene::Scene;

/// Why a batch could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SampleError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error("scene {id}: {source}")]
    Features { id: String, source: FeatureError },
    #[error("batch: {0}")]
    Batch(#[from] FeatureError),
    #[error(transparent)]
    Predict(#[from] model::predict::PredictError),
    #[error("training pairs: {0}")]
    Pairs(#[from] PairError),
    #[error(
        "{pairs} counterfactual pairs per batch were asked for, but {reason} (write counterfactuals beside their scenes with `generate --counterfactuals K` and train on that directory)"
    )]
    NoPairs { pairs: usize, reason: String },
    #[error(
        "a pair weight names the intervention {name:?}, which no pair of the training set has (they have: {known})"
    )]
    UnknownIntervention { name: String, known: String },
}

/// `(factual slot, counterfactual slot)` of each agent a pair's two samples share.
pub type SlotPairs = Vec<(usize, usize)>;

/// One counterfactual pair of a batch, as [`Sampler`] builds it.
struct PairSample {
    /// The factual scene's features, then the counterfactual's.
    features: [SceneFeatures; 2],
    slots: SlotPairs,
    /// The intervened agent's slot in each, when both keep it (none with
    /// [`TrainingConfig::reaction_of_intervened`]).
    intervened: Option<(usize, usize)>,
    /// The two scenes the features were built from (prepared).
    scenes: [Scene; 2],
}

/// The random stream of sample `sample` of the run seeded `seed`.
fn sample_rng(seed: u64, sample: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x2545_f491_4f6c_dd1d) ^ sample.wrapping_add(0x7a11_5eed))
}

/// The pairs' own stream of seeds, apart from the ordinary samples'.
const PAIR_STREAM: u64 = 0x9a1e_d5ce_0e5f_0000;

/// Draws a run's batches from its scene set.
pub struct Sampler<'a> {
    config: &'a TrainingConfig,
    set: &'a SceneSet,
    /// The scenes ordinary samples are drawn from: all of them without pairs, else the factual ones.
    ordinary: Vec<usize>,
    /// The set's counterfactual pairs (only with pairs).
    pairs: Vec<PairIndex>,
    /// What a pair draw picks from: each pair's index into [`Self::pairs`] as many times as its
    /// intervention's weight ([`TrainingConfig::pair_weights`]; once each without weights).
    draws: Vec<usize>,
}

impl<'a> Sampler<'a> {
    /// The sampler of a run; with pairs, the set must hold counterfactuals beside their factual
    /// scenes (read from files), and factual scenes to draw the rest of the batch from.
    pub fn new(config: &'a TrainingConfig, set: &'a SceneSet) -> Result<Self, SampleError> {
        let p = config.counterfactual_pairs;
        if p == 0 {
            return Ok(Sampler {
                config,
                set,
                ordinary: (0..set.len()).collect(),
                pairs: Vec::new(),
                draws: Vec::new(),
            });
        }
        let no_pairs = |reason: String| SampleError::NoPairs { pairs: p, reason };
        let SceneSet::Loaded { scenes, .. } = set else {
            return Err(no_pairs(format!("the training set is {}, which has no counterfactuals", set.describe())));
        };
        let pairs = pair_indices(scenes)?;
        if pairs.is_empty() {
            return Err(no_pairs(format!("none of the {} training scenes is a counterfactual", scenes.len())));
        }
        let ordinary: Vec<usize> = (0..scenes.len()).filter(|&i| !is_counterfactual(&scenes[i])).collect();
        if ordinary.is_empty() && 2 * p < config.batch_size {
            return Err(no_pairs("the training set has no factual scene for the rest of the batch".into()));
        }
        let mut known: Vec<&str> = pairs.iter().map(|p| p.intervention.as_str()).collect();
        known.sort_unstable();
        known.dedup();
        if let Some(w) = config.pair_weights.iter().find(|w| !known.contains(&w.intervention.as_str())) {
            return Err(SampleError::UnknownIntervention { name: w.intervention.clone(), known: known.join(", ") });
        }
        let weight = |name: &str| config.pair_weights.iter().find(|w| w.intervention == name).map_or(1, |w| w.weight);
        let draws: Vec<usize> =
            (0..pairs.len()).flat_map(|i| std::iter::repeat_n(i, weight(&pairs[i].intervention))).collect();
        if draws.is_empty() {
            return Err(no_pairs("the pair weights leave every intervention out".into()));
        }
        Ok(Sampler { config, set, ordinary, pairs, draws })
    }

    /// How many times each intervention's pairs are in the sampler's draws (its pairs × weight).
    #[cfg(test)]
    fn pair_draws(&self) -> std::collections::BTreeMap<&str, usize> {
        let mut out = std::collections::BTreeMap::new();
        for &i in &self.draws {
            *out.entry(self.pairs[i].intervention.as_str()).or_default() += 1;
        }
        out
    }

    /// The counterfactual pairs the sampler draws from.
    pub fn pairs(&self) -> usize {
        self.pairs.len()
    }

    /// Ordinary sample `sample`: a scene, a task mask drawn from the run's tasks, agent dropout and
    /// a rotation of the scene frame.
    pub fn ordinary_features(&self, sample: u64) -> Result<SceneFeatures, SampleError> {
        Ok(self.ordinary_sample(sample)?.0)
    }

    /// [`Self::ordinary_features`] and the scene they were built from (prepared).
    fn ordinary_sample(&self, sample: u64) -> Result<(SceneFeatures, Scene), SampleError> {
        let config = self.config;
        let index = self.ordinary[sample_scene(config.seed, sample, self.ordinary.len())];
        let scene = config.model.prepare(&self.set.get(index)?);
        let mut rng = sample_rng(config.seed, sample);
        let mut mask = match config.tasks {
            Tasks::Mp => TaskMask::motion_prediction(&scene),
            Tasks::Multitask => sample_task_mask(&scene, &mut rng),
        };
        mask.drop_agents(&sample_agent_dropout(&scene, config.agent_dropout, &mut rng));
        let rotation = self.rotation(&mut rng);
        Ok((features(config, &scene, &mask, rotation)?, scene))
    }

    /// Pair `sample`: the factual scene's features, then the counterfactual's, both under CMP on
    /// the intervened agent, with one rotation and the same agents (by id) dropped; and the
    /// `(factual slot, counterfactual slot)` of every agent in both, matched by id.
    pub fn pair_features(&self, sample: u64) -> Result<([SceneFeatures; 2], SlotPairs), SampleError> {
        self.pair_sample(sample).map(|p| (p.features, p.slots))
    }

    /// [`Self::pair_features`], the intervened agent's two slots (when both samples keep it, for
    /// the reaction loss to leave out: none with [`TrainingConfig::reaction_of_intervened`]) and
    /// the two scenes they were built from (prepared).
    fn pair_sample(&self, sample: u64) -> Result<PairSample, SampleError> {
        let config = self.config;
        let index = &self.pairs[self.draws[sample_scene(config.seed ^ PAIR_STREAM, sample, self.draws.len())]];
        let factual = config.model.prepare(&self.set.get(index.factual)?);
        let counterfactual = config.model.prepare(&self.set.get(index.counterfactual)?);
        let mut rng = sample_rng(config.seed ^ PAIR_STREAM, sample);
        let dropped = sample_agent_dropout(&factual, config.agent_dropout, &mut rng);
        let rotation = self.rotation(&mut rng);
        // Drawn only with a goal share, so runs without one keep their streams.
        let by_goal = config.pair_goal_share > 0.0 && rng.random_bool(config.pair_goal_share);
        let mask = |scene: &Scene, agent: usize, dropped: &[usize]| {
            let mut mask = if by_goal {
                let mut mask = TaskMask::goal_conditioned(scene, &[agent]);
                mask.goals.iter_mut().for_each(|g| g.heading = None);
                mask
            } else {
                TaskMask::conditional(scene, &[agent])
            };
            mask.drop_agents(dropped);
            mask
        };
        let ids: Vec<&str> = dropped.iter().map(|&a| factual.agents[a].id.as_str()).collect();
        let dropped_cf: Vec<usize> =
            (0..counterfactual.agents.len()).filter(|&a| ids.contains(&counterfactual.agents[a].id.as_str())).collect();
        let pair = [
            features(config, &factual, &mask(&factual, index.factual_agent, &dropped), rotation)?,
            features(
                config,
                &counterfactual,
                &mask(&counterfactual, index.counterfactual_agent, &dropped_cf),
                rotation,
            )?,
        ];
        let slots = (0..pair[0].agent_indices.len())
            .filter_map(|sf| {
                let wanted = factual.agents[pair[0].agent_indices[sf]].id.as_str();
                (0..pair[1].agent_indices.len())
                    .find(|&sc| counterfactual.agents[pair[1].agent_indices[sc]].id == wanted)
                    .map(|sc| (sf, sc))
            })
            .collect();
        let slot_of = |x: &SceneFeatures, agent: usize| x.agent_indices.iter().position(|&i| i == agent);
        let intervened = slot_of(&pair[0], index.factual_agent)
            .zip(slot_of(&pair[1], index.counterfactual_agent))
            .filter(|_| !config.reaction_of_intervened);
        Ok(PairSample { features: pair, slots, intervened, scenes: [factual, counterfactual] })
    }

    fn rotation(&self, rng: &mut ChaCha8Rng) -> f64 {
        let max = self.config.max_rotation;
        if max > 0.0 { rng.random_range(-max..=max) } else { 0.0 }
    }

    /// The features of optimiser step `step` (0-based): its ordinary samples, then its pairs
    /// (each pair's two scenes side by side). Host side only, so the trainer builds the next
    /// step's while the device runs this one.
    pub fn step_features(&self, step: usize) -> Result<StepBatch, SampleError> {
        let p = self.config.counterfactual_pairs as u64;
        let ordinary = self.config.batch_size as u64 - 2 * p;
        let step = step as u64;
        let road = |scene: &Scene, features: &SceneFeatures| {
            (self.config.road_weight > 0.0).then(|| RoadSample::new(scene, features))
        };
        let (mut features, mut roads) = (Vec::new(), Vec::new());
        for sample in step * ordinary..(step + 1) * ordinary {
            let (one, scene) = self.ordinary_sample(sample)?;
            roads.push(road(&scene, &one));
            features.push(one);
        }
        let mut pairs = Vec::new();
        for sample in step * p..(step + 1) * p {
            let PairSample { features: two, slots, intervened, scenes } = self.pair_sample(sample)?;
            pairs.push(PairSlots { factual: features.len(), counterfactual: features.len() + 1, slots, intervened });
            roads.extend(two.iter().zip(&scenes).map(|(f, s)| road(s, f)));
            features.extend(two);
        }
        Ok(StepBatch { features, pairs, roads })
    }
}

/// The samples of one optimiser step.
#[derive(Debug, Clone, PartialEq)]
pub struct StepBatch {
    /// Every sample, ordinary ones first, then each pair's two side by side.
    pub features: Vec<SceneFeatures>,
    /// Where the pairs are in [`Self::features`], with their agents' slots.
    pub pairs: Vec<PairSlots>,
    /// One per sample of [`Self::features`]: what the road loss needs (`None` without
    /// [`TrainingConfig::road_weight`]).
    pub roads: Vec<Option<RoadSample>>,
}

fn features(
    config: &TrainingConfig,
    scene: &Scene,
    mask: &TaskMask,
    rotation: f64,
) -> Result<SceneFeatures, SampleError> {
    let features = config.model.features().with_rotation(rotation);
    scene_features(scene, mask, &features).map_err(|source| SampleError::Features { id: scene.id.clone(), source })
}

#[cfg(test)]
mod tests {
    use super::*;
    use data::synthetic::Split;
    use data::synthetic::counterfactual::REACTION_THRESHOLD_M;
    use model::ModelConfig;
    use model::nn::loss::LossFormulation;

    #[test]
    fn the_same_sample_is_the_same_features() {
        let set = SceneSet::synthetic(1, Split::Train, 0, 3).materialize().expect("scenes");
        let config = TrainingConfig::new(ModelConfig::new(16, 2, 8), LossFormulation::Joint, Tasks::Multitask, 10);
        let sampler = Sampler::new(&config, &set).expect("sampler");
        let a = sampler.ordinary_features(4).expect("features");
        let b = sampler.ordinary_features(4).expect("features");
        assert_eq!(a, b);
        let c = sampler.ordinary_features(5).expect("features");
        assert_ne!(a.frame, c.frame, "rotation and scene differ between samples");
    }

    /// Factual test scenes and their re-runs of the AV stopping, as `generate --counterfactuals`
    /// writes them.
    fn with_counterfactuals() -> SceneSet {
        use data::synthetic::counterfactual::{Intervention, counterfactual};
        use data::synthetic::{GeneratorConfig, generate};
        let mut scenes = Vec::new();
        for index in 0..4 {
            let factual = generate(&GeneratorConfig::default(), 9, Split::Test, index);
            if let Ok(cf) = counterfactual(&factual, factual.av.expect("an AV"), &Intervention::Stop) {
                scenes.push(cf.scene);
            }
            scenes.push(factual);
        }
        SceneSet::Loaded { scenes, description: "test scenes".into() }
    }

    #[test]
    fn a_pair_shows_both_scenes_under_cmp_with_one_rotation_and_the_rest_is_factual() {
        let set = with_counterfactuals();
        let SceneSet::Loaded { scenes, .. } = &set else { unreachable!() };
        let config = TrainingConfig::new(ModelConfig::new(16, 2, 8), LossFormulation::Joint, Tasks::Multitask, 10)
            .with_batch_size(6)
            .with_counterfactual_pairs(2);
        assert!(config.check().is_ok());
        let sampler = Sampler::new(&config, &set).expect("sampler");
        assert!(sampler.pairs() >= 2, "{} pairs", sampler.pairs());
        let step = sampler.step_features(3).expect("features");
        assert_eq!(step, sampler.step_features(3).expect("again"), "a step's batch is a function of the step");
        let batch = &step.features;
        assert_eq!(batch.len(), 6);
        assert_eq!(step.pairs.iter().map(|p| (p.factual, p.counterfactual)).collect::<Vec<_>>(), [(2, 3), (4, 5)]);
        // The ordinary samples are the factual scenes only.
        let factual: Vec<usize> = (0..scenes.len()).filter(|&i| !is_counterfactual(&scenes[i])).collect();
        assert_eq!(sampler.ordinary, factual);
        for (pair, slots) in batch[2..].chunks(2).zip(&step.pairs) {
            let (f, cf) = (&pair[0], &pair[1]);
            assert_eq!(f.frame, cf.frame, "one past, one rotation: one scene frame");
            // Exactly one agent, the intervened one, is visible at every step of both …
            let t = f.num_steps;
            let dim = f.agents.len() / (f.agent_indices.len() * t);
            let shown = |x: &SceneFeatures| {
                (0..x.agent_indices.len())
                    .filter(|&a| x.agent_present[a] && x.hidden[a * t..(a + 1) * t].iter().all(|h| !h))
                    .collect::<Vec<_>>()
            };
            let (av, av_cf) = (shown(f), shown(cf));
            assert_eq!((av.len(), av_cf.len()), (1, 1), "CMP on one agent");
            assert!(slots.slots.contains(&(av[0], av_cf[0])), "the intervened agent is matched to itself");
            assert_eq!(slots.intervened, Some((av[0], av_cf[0])), "and known as the intervened one");
            // … every agent seen in the past is matched to itself by id (agents that enter only
            // after the current step may differ: the re-run's later draws shift) …
            for a in (0..f.agent_indices.len()).filter(|&a| f.agent_present[a]) {
                assert!(slots.slots.iter().any(|&(x, _)| x == a), "slot {a} of the factual sample is unmatched");
            }
            // … its future differs between the two, and every other agent's input is the same.
            let row = |x: &SceneFeatures, a: usize| x.agents[a * t * dim..(a + 1) * t * dim].to_vec();
            assert_ne!(row(f, av[0]), row(cf, av_cf[0]));
            for &(a, b) in slots.slots.iter().filter(|&&(a, _)| a != av[0]) {
                assert_eq!(row(f, a), row(cf, b), "agent slots {a} and {b}");
                assert_eq!(f.hidden[a * t..(a + 1) * t], cf.hidden[b * t..(b + 1) * t]);
            }
        }
        // A set without counterfactuals is refused with the reason, as is a batch too small.
        let plain = SceneSet::synthetic(1, Split::Train, 0, 2).materialize().expect("scenes");
        let err = Sampler::new(&config, &plain).err().expect("no pairs").to_string();
        assert!(err.contains("none of the 2 training scenes is a counterfactual"), "{err}");
        assert!(err.contains("generate --counterfactuals"), "{err}");
        assert!(config.with_batch_size(3).check().unwrap_err().contains("more than the batch of 3"));
    }

    #[test]
    fn pair_weights_repeat_an_interventions_pairs_and_a_goal_share_shows_only_the_goal() {
        let set = with_counterfactuals();
        let config = TrainingConfig::new(ModelConfig::new(16, 2, 8), LossFormulation::Joint, Tasks::Multitask, 10)
            .with_batch_size(4)
            .with_counterfactual_pairs(2);
        let plain = Sampler::new(&config, &set).expect("sampler");
        let n = plain.pairs();
        assert_eq!(plain.pair_draws().into_iter().collect::<Vec<_>>(), [("stop", n)]);
        let weighted = |w: &str| config.clone().with_pair_weights(vec![w.parse().expect("weight")]);
        let three = weighted("stop=3");
        assert_eq!(Sampler::new(&three, &set).expect("sampler").pair_draws()["stop"], 3 * n);
        let err = Sampler::new(&weighted("go-first=2"), &set).err().expect("unknown").to_string();
        assert!(err.contains("\"go-first\", which no pair of the training set has (they have: stop)"), "{err}");
        let err = Sampler::new(&weighted("stop=0"), &set).err().expect("none left").to_string();
        assert!(err.contains("leave every intervention out"), "{err}");

        // With a goal share of 1 every pair shows the intervened agent's goal only: of what CMP
        // shows, its future steps but the last are hidden, and nothing else changes.
        let goal = config.clone().with_pair_goal_share(1.0);
        let by_goal = Sampler::new(&goal, &set).expect("sampler").step_features(1).expect("features");
        let counted = goal.clone().with_reaction_of_intervened(true);
        let with_intervened = Sampler::new(&counted, &set).expect("sampler").step_features(1).expect("features");
        assert!(by_goal.pairs.iter().all(|p| p.intervened.is_some()), "the reaction loss knows whom to leave out");
        assert!(with_intervened.pairs.iter().all(|p| p.intervened.is_none()), "… unless told to count it");
        let by_future = plain.step_features(1).expect("features");
        for pair in &by_goal.pairs {
            for i in [pair.factual, pair.counterfactual] {
                let (g, c) = (&by_goal.features[i], &by_future.features[i]);
                let t = c.num_steps;
                let shown = |x: &SceneFeatures| (0..x.hidden.len()).filter(|&k| !x.hidden[k]).collect::<Vec<_>>();
                let (g_shown, c_shown) = (shown(g), shown(c));
                assert!(g_shown.iter().all(|k| c_shown.contains(k)), "GCP shows nothing CMP does not");
                let cut: Vec<usize> = c_shown.iter().copied().filter(|k| !g_shown.contains(k)).collect();
                assert!(!cut.is_empty(), "the goal hides some of the shown future");
                let slot = cut[0] / t;
                assert!(cut.iter().all(|k| k / t == slot), "only the intervened agent's steps are hidden");
                let last = *c_shown.iter().filter(|&&k| k / t == slot).max().expect("shown");
                assert!(g_shown.contains(&last), "its goal, the last shown step, stays");
            }
        }
    }

    /// The reaction loss on trajectories made of the ground truth: 0 when each future moves by the
    /// true change, and the Huber of the true change itself when the re-run's prediction is the
    /// factual one (no reaction) — with a followed AV stopping, someone reacts.
    #[test]
    fn the_reaction_loss_is_zero_for_the_true_change_and_the_change_itself_without_reaction() {
        check_reaction_loss(0.0);
    }

    /// The same with the pairs conditioned on the AV's goal: its hidden path changes between the
    /// two samples, but that is the intervention, not a reaction, and stays out of the loss.
    #[test]
    fn the_reaction_loss_of_goal_conditioned_pairs_leaves_the_intervened_agent_out() {
        check_reaction_loss(1.0);
    }

    /// The first step of a batch of 4 with 2 pairs (`goal_share` of them goal-conditioned), its
    /// ground truth (`[b, a, t, 4]`, flat) and sizes.
    struct PairedStep {
        step: StepBatch,
        truth: Vec<f32>,
        dims: [usize; 3],
        futures: usize,
        device: burn::tensor::Device,
    }

    fn first_paired_step(goal_share: f64) -> PairedStep {
        let set = with_counterfactuals();
        let config = TrainingConfig::new(ModelConfig::new(16, 2, 8), LossFormulation::Joint, Tasks::Multitask, 10)
            .with_batch_size(4)
            .with_counterfactual_pairs(2)
            .with_pair_goal_share(goal_share);
        let sampler = Sampler::new(&config, &set).expect("sampler");
        let step = sampler.step_features(0).expect("features");
        let device = burn::tensor::Device::flex();
        let batch = model::input::batch::batch(&step.features, config.model.embedding_dim, &device).expect("batch");
        let [b, a, t, _] = batch.ground_truth.dims();
        let futures = step.features[0].num_futures;
        let truth: Vec<f32> = batch.ground_truth.clone().into_data().iter::<f32>().collect();
        PairedStep { step, truth, dims: [b, a, t], futures, device }
    }

    #[test]
    fn the_best_future_reaction_counts_only_the_mode_the_truth_took() {
        use crate::reaction_loss::{ReactionFutures, ReactionTerm, reaction_loss_of};
        use burn::tensor::{Tensor, TensorData};
        let PairedStep { step, truth, dims: [b, a, t], futures: f, device } = first_paired_step(0.0);
        let is_counterfactual = |j: usize| step.pairs.iter().any(|p| p.counterfactual == j);
        // Future 0 is every sample's truth; future k > 0 is off it by 3k m in a factual sample
        // and by 5k m in a re-run: only future 0 moves by the true change.
        let mut out = vec![0.0f32; b * f * a * t * 7];
        for j in 0..b {
            let per_k = if is_counterfactual(j) { 5.0 } else { 3.0 };
            for r in 0..a {
                for k in 0..f {
                    for s in 0..t {
                        let o = (((j * f + k) * a + r) * t + s) * 7;
                        let g = ((j * a + r) * t + s) * 4;
                        out[o] = truth[g] + per_k * k as f32;
                        out[o + 1] = truth[g + 1];
                    }
                }
            }
        }
        let out = Tensor::<5>::from_data(TensorData::new(out, [b, f, a, t, 7]), &device);
        let loss = |futures| {
            let term = ReactionTerm { futures, ..ReactionTerm::default() };
            reaction_loss_of(&out, &step.features, &step.pairs, term, &device).into_scalar::<f32>()
        };
        assert!(
            loss(ReactionFutures::Best) < 1e-3,
            "the best future moves by the true change: {}",
            loss(ReactionFutures::Best)
        );
        assert!(loss(ReactionFutures::Every) > 0.5, "the other futures do not: {}", loss(ReactionFutures::Every));
    }

    /// What predicting no reaction costs under `term`, computed from the features by hand: the
    /// penalty of each counted step's true change, every agent but the intervened one (those
    /// moved by no more than 2 m weighted by the term's still-agent weight); the steps counted,
    /// weighted alike; and the intervened agent's steps hidden in both samples.
    fn no_reaction_cost(step: &StepBatch, t: usize, term: crate::reaction_loss::ReactionTerm) -> (f64, f64, usize) {
        let delta = term.huber_delta;
        let huber = |e: f64| {
            let e = e.abs();
            let c = e.min(delta);
            0.5 * c * c + delta * (e - c)
        };
        let mut expected = 0.0;
        let mut steps = 0.0;
        let mut intervened_steps = 0;
        for p in &step.pairs {
            let (x, y) = (&step.features[p.factual], &step.features[p.counterfactual]);
            let (av, av_cf) = p.intervened.expect("both samples keep the intervened agent");
            intervened_steps += (0..t).filter(|&s| x.hidden[av * t + s] && y.hidden[av_cf * t + s]).count();
            for &(sf, sc) in p.slots.iter().filter(|&&s| Some(s) != p.intervened) {
                let counted: Vec<(usize, usize)> = (0..t)
                    .map(|s| (sf * t + s, sc * t + s))
                    .filter(|&(i, j)| {
                        x.predicted[sf]
                            && y.predicted[sc]
                            && x.hidden[i]
                            && y.hidden[j]
                            && x.ground_truth_valid[i]
                            && y.ground_truth_valid[j]
                    })
                    .collect();
                let change =
                    |i: usize, j: usize, k: usize| (y.ground_truth[j * 4 + k] - x.ground_truth[i * 4 + k]) as f64;
                let shift = counted.iter().map(|&(i, j)| change(i, j, 0).hypot(change(i, j, 1))).fold(0.0, f64::max);
                let weight = if shift > REACTION_THRESHOLD_M { 1.0 } else { term.still_weight };
                steps += weight * counted.len() as f64;
                for &(i, j) in &counted {
                    expected += weight * (huber(change(i, j, 0)) + huber(change(i, j, 1)));
                }
            }
        }
        (expected, steps, intervened_steps)
    }

    fn check_reaction_loss(goal_share: f64) {
        use crate::reaction_loss::{ReactionTerm, reaction_loss, reaction_loss_of};
        use burn::tensor::{Tensor, TensorData};
        let PairedStep { step, truth, dims: [b, a, t], futures: f, device } = first_paired_step(goal_share);
        // xy of sample `i`, agent slot `s`, step `k` into every future of `out`'s sample `j`, slot
        // `r`, each future shifted by its own offset (the same in both samples of a pair).
        let build = |take: &dyn Fn(usize, usize) -> (usize, usize)| {
            let mut out = vec![0.0f32; b * f * a * t * 7];
            for j in 0..b {
                for r in 0..a {
                    let (i, s) = take(j, r);
                    for k in 0..f {
                        for step in 0..t {
                            let o = (((j * f + k) * a + r) * t + step) * 7;
                            let g = ((i * a + s) * t + step) * 4;
                            out[o] = truth[g] + 3.0 * k as f32;
                            out[o + 1] = truth[g + 1] - k as f32;
                        }
                    }
                }
            }
            Tensor::<5>::from_data(TensorData::new(out, [b, f, a, t, 7]), &device)
        };
        let reacting = build(&|j, r| (j, r));
        let loss = reaction_loss(&reacting, &step.features, &step.pairs, &device).into_scalar::<f32>();
        assert!(loss.abs() < 1e-3, "the true change costs {loss}");
        // No reaction: the re-run's sample predicts what the factual one does.
        let counterfactual_of = |j: usize| step.pairs.iter().find(|p| p.counterfactual == j);
        let still = build(&|j, r| match counterfactual_of(j) {
            Some(p) => (p.factual, p.slots.iter().find(|&&(_, c)| c == r).map_or(r, |&(x, _)| x)),
            None => (j, r),
        });
        let loss = reaction_loss(&still, &step.features, &step.pairs, &device).into_scalar::<f32>() as f64;
        let (expected, _, intervened_steps) = no_reaction_cost(&step, t, ReactionTerm::default());
        assert!(expected > 1.0, "somebody reacts to the AV stopping ({expected})");
        assert!((loss - expected).abs() <= 1e-3 * expected, "no reaction costs {loss}, expected {expected}");
        // Only the agents moved by more than 2 m, the still ones at a weight of 0.3, and a squared
        // error: no reaction costs each term its own sum; a false reaction of everyone (every
        // re-run's prediction the truth 3 m further along x) costs every counted step the same,
        // fewer of them for the reacting agents alone (some agent does not react), the still
        // ones' steps at 0.3 between.
        let reacting_only = ReactionTerm { still_weight: 0.0, ..ReactionTerm::default() };
        let still_weighted = ReactionTerm { still_weight: 0.3, ..ReactionTerm::default() };
        let squared = ReactionTerm { huber_delta: 100.0, ..ReactionTerm::default() };
        let is_counterfactual = |j: usize| step.pairs.iter().any(|p| p.counterfactual == j);
        let moved = reacting.clone().add(Tensor::<5>::from_data(
            TensorData::new(
                (0..b * f * a * t * 7)
                    .map(|o| if o % 7 == 0 && is_counterfactual(o / (f * a * t * 7)) { 3.0f32 } else { 0.0 })
                    .collect(),
                [b, f, a, t, 7],
            ),
            &device,
        ));
        let mut counted = Vec::new();
        for term in [ReactionTerm::default(), reacting_only, squared, still_weighted] {
            let (expected, steps, _) = no_reaction_cost(&step, t, term);
            let loss = reaction_loss_of(&still, &step.features, &step.pairs, term, &device).into_scalar::<f32>() as f64;
            assert!(
                (loss - expected).abs() <= 1e-3 * expected,
                "{term:?}: no reaction costs {loss}, expected {expected}"
            );
            let loss = reaction_loss_of(&moved, &step.features, &step.pairs, term, &device).into_scalar::<f32>() as f64;
            let expected = steps * if term.huber_delta > 3.0 { 4.5 } else { 2.5 };
            assert!(
                (loss - expected).abs() <= 1e-3 * expected,
                "{term:?}: moving all costs {loss}, expected {expected}"
            );
            counted.push(steps);
        }
        assert!(
            counted[1] > 0.0 && counted[1] < counted[0],
            "steps counted of the reacting agents and of all: {counted:?}"
        );
        let between = counted[1] + 0.3 * (counted[0] - counted[1]);
        assert!((counted[3] - between).abs() < 1e-6, "the still agents' steps at 0.3: {counted:?}");
        if goal_share == 0.0 {
            assert_eq!(intervened_steps, 0, "CMP shows the intervened agent's whole future");
        } else {
            assert!(intervened_steps > 10, "its goal alone leaves its path hidden ({intervened_steps} steps)");
            return; // its anchors are quadratics to two goals: not the same in both samples
        }
        // The anchors of the others are their past's, the same in both samples: no reaction.
        let (x, y) = (&step.features[step.pairs[0].factual], &step.features[step.pairs[0].counterfactual]);
        let n = x.agent_indices.len();
        let shown = (0..n).find(|&s| x.hidden[s * x.num_steps..(s + 1) * x.num_steps].iter().all(|h| !h));
        let per_agent = x.anchors.len() / (x.num_futures * n);
        for k in 0..x.num_futures {
            for s in (0..n).filter(|&s| Some(s) != shown) {
                let at = (k * n + s) * per_agent..(k * n + s + 1) * per_agent;
                assert_eq!(x.anchors[at.clone()], y.anchors[at], "future {k}, slot {s}");
            }
        }
    }
}
