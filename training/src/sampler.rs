//! The training batches: which scenes, under which task masks, with which augmentation. Every draw
//! is a function of the run's seed and the sample number only, so a resumed run builds exactly the
//! batches the uninterrupted run would have.

use crate::config::{Tasks, TrainingConfig};
use crate::dataset::{DatasetError, SceneSet, sample_scene};
use model::input::features::{FeatureError, SceneFeatures, scene_features};
use model::input::masks::{TaskMask, sample_agent_dropout, sample_task_mask};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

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
}

/// The random stream of sample `sample` of the run seeded `seed`.
fn sample_rng(seed: u64, sample: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x2545_f491_4f6c_dd1d) ^ sample.wrapping_add(0x7a11_5eed))
}

/// The features of sample `sample`: its scene, a task mask drawn from the run's tasks, agent
/// dropout and a rotation of the scene frame.
pub fn training_features(config: &TrainingConfig, set: &SceneSet, sample: u64) -> Result<SceneFeatures, SampleError> {
    let scene = config.model.prepare(&set.get(sample_scene(config.seed, sample, set.len()))?);
    let mut rng = sample_rng(config.seed, sample);
    let mut mask = match config.tasks {
        Tasks::Mp => TaskMask::motion_prediction(&scene),
        Tasks::Multitask => sample_task_mask(&scene, &mut rng),
    };
    mask.drop_agents(&sample_agent_dropout(&scene, config.agent_dropout, &mut rng));
    let rotation =
        if config.max_rotation > 0.0 { rng.random_range(-config.max_rotation..=config.max_rotation) } else { 0.0 };
    let features = config.model.features().with_rotation(rotation);
    scene_features(&scene, &mask, &features).map_err(|source| SampleError::Features { id: scene.id.clone(), source })
}

/// The features of optimiser step `step` (0-based): samples `step·B .. (step + 1)·B`. Host side
/// only, so the trainer builds the next step's while the device runs this one.
pub fn training_step_features(
    config: &TrainingConfig,
    set: &SceneSet,
    step: usize,
) -> Result<Vec<SceneFeatures>, SampleError> {
    let b = config.batch_size as u64;
    (step as u64 * b..(step as u64 + 1) * b).map(|sample| training_features(config, set, sample)).collect()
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
        let a = training_features(&config, &set, 4).expect("features");
        let b = training_features(&config, &set, 4).expect("features");
        assert_eq!(a, b);
        let c = training_features(&config, &set, 5).expect("features");
        assert_ne!(a.frame, c.frame, "rotation and scene differ between samples");
    }
}
