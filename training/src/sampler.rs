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
}

impl<'a> Sampler<'a> {
    /// The sampler of a run; with pairs, the set must hold counterfactuals beside their factual
    /// scenes (read from files), and factual scenes to draw the rest of the batch from.
    pub fn new(config: &'a TrainingConfig, set: &'a SceneSet) -> Result<Self, SampleError> {
        let p = config.counterfactual_pairs;
        if p == 0 {
            return Ok(Sampler { config, set, ordinary: (0..set.len()).collect(), pairs: Vec::new() });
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
        Ok(Sampler { config, set, ordinary, pairs })
    }

    /// The counterfactual pairs the sampler draws from.
    pub fn pairs(&self) -> usize {
        self.pairs.len()
    }

    /// Ordinary sample `sample`: a scene, a task mask drawn from the run's tasks, agent dropout and
    /// a rotation of the scene frame.
    pub fn ordinary_features(&self, sample: u64) -> Result<SceneFeatures, SampleError> {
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
        features(config, &scene, &mask, rotation)
    }

    /// Pair `sample`: the factual scene's features, then the counterfactual's, both under CMP on
    /// the intervened agent, with one rotation and the same agents (by id) dropped.
    pub fn pair_features(&self, sample: u64) -> Result<[SceneFeatures; 2], SampleError> {
        let config = self.config;
        let pair = &self.pairs[sample_scene(config.seed ^ PAIR_STREAM, sample, self.pairs.len())];
        let factual = config.model.prepare(&self.set.get(pair.factual)?);
        let counterfactual = config.model.prepare(&self.set.get(pair.counterfactual)?);
        let mut rng = sample_rng(config.seed ^ PAIR_STREAM, sample);
        let dropped = sample_agent_dropout(&factual, config.agent_dropout, &mut rng);
        let rotation = self.rotation(&mut rng);
        let mask = |scene: &Scene, agent: usize, dropped: &[usize]| {
            let mut mask = TaskMask::conditional(scene, &[agent]);
            mask.drop_agents(dropped);
            mask
        };
        let ids: Vec<&str> = dropped.iter().map(|&a| factual.agents[a].id.as_str()).collect();
        let dropped_cf: Vec<usize> =
            (0..counterfactual.agents.len()).filter(|&a| ids.contains(&counterfactual.agents[a].id.as_str())).collect();
        Ok([
            features(config, &factual, &mask(&factual, pair.factual_agent, &dropped), rotation)?,
            features(
                config,
                &counterfactual,
                &mask(&counterfactual, pair.counterfactual_agent, &dropped_cf),
                rotation,
            )?,
        ])
    }

    fn rotation(&self, rng: &mut ChaCha8Rng) -> f64 {
        let max = self.config.max_rotation;
        if max > 0.0 { rng.random_range(-max..=max) } else { 0.0 }
    }

    /// The features of optimiser step `step` (0-based): its ordinary samples, then its pairs
    /// (each pair's two scenes side by side). Host side only, so the trainer builds the next
    /// step's while the device runs this one.
    pub fn step_features(&self, step: usize) -> Result<Vec<SceneFeatures>, SampleError> {
        let p = self.config.counterfactual_pairs as u64;
        let ordinary = self.config.batch_size as u64 - 2 * p;
        let step = step as u64;
        let mut out = (step * ordinary..(step + 1) * ordinary)
            .map(|sample| self.ordinary_features(sample))
            .collect::<Result<Vec<_>, _>>()?;
        for sample in step * p..(step + 1) * p {
            out.extend(self.pair_features(sample)?);
        }
        Ok(out)
    }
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
        let batch = sampler.step_features(3).expect("features");
        assert_eq!(batch.len(), 6);
        assert_eq!(batch, sampler.step_features(3).expect("again"), "a step's batch is a function of the step");
        // The ordinary samples are the factual scenes only.
        let factual: Vec<usize> = (0..scenes.len()).filter(|&i| !is_counterfactual(&scenes[i])).collect();
        assert_eq!(sampler.ordinary, factual);
        for pair in batch[2..].chunks(2) {
            let (f, cf) = (&pair[0], &pair[1]);
            assert_eq!(f.frame, cf.frame, "one past, one rotation: one scene frame");
            // Exactly one agent, the intervened one, is visible at every step of both …
            let (t, n) = (f.num_steps, f.agent_present.len());
            let dim = f.agents.len() / (n * t);
            let shown = |x: &SceneFeatures| {
                (0..n)
                    .filter(|&a| x.agent_present[a] && x.hidden[a * t..(a + 1) * t].iter().all(|h| !h))
                    .collect::<Vec<_>>()
            };
            let av = shown(f);
            assert_eq!(av.len(), 1, "CMP on one agent");
            assert_eq!(shown(cf), av);
            // … its future differs between the two, and every other agent's input is the same.
            let row = |x: &SceneFeatures, a: usize| x.agents[a * t * dim..(a + 1) * t * dim].to_vec();
            assert_ne!(row(f, av[0]), row(cf, av[0]));
            assert_eq!(f.hidden, cf.hidden);
            for a in (0..n).filter(|&a| a != av[0]) {
                assert_eq!(row(f, a), row(cf, a), "agent slot {a}");
            }
        }
        // A set without counterfactuals is refused with the reason, as is a batch too small.
        let plain = SceneSet::synthetic(1, Split::Train, 0, 2).materialize().expect("scenes");
        let err = Sampler::new(&config, &plain).err().expect("no pairs").to_string();
        assert!(err.contains("none of the 2 training scenes is a counterfactual"), "{err}");
        assert!(err.contains("generate --counterfactuals"), "{err}");
        assert!(config.with_batch_size(3).check().unwrap_err().contains("more than the batch of 3"));
    }
}
