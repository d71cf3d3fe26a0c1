//! What goal-conditioned prediction learned: the AV's most likely path to its true goal (GCP,
//! the goal without heading, as the app's star gives it) against its true future, for a model and
//! for the same model's anchors alone ([`SceneTransformer::anchors_alone`]). An anchored model
//! reaches a goal by construction (the goal is a visible step and the anchor is a quadratic to
//! it), so only the path between the last visible step and the goal measures the learned part:
//! on a goal down another branch of a junction, a path that follows the branch's lane instead of
//! the quadratic.

use crate::evaluate::{EvalOptions, predict_with_masks};
use burn::tensor::Device;
use model::input::masks::TaskMask;
use model::predict::PredictError;
use model::{ModelConfig, SceneTransformer};
use scene::Scene;
use serde::Serialize;

/// The path figures of a model beside its anchors alone.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GoalPathReport {
    /// Scenes with an AV and a valid future step, scored.
    pub scenes: usize,
    /// Mean over scenes of the mean displacement (metres) between the AV's most likely path and
    /// its true future.
    pub model_m: Option<f64>,
    /// The same for the anchors alone.
    pub anchors_alone_m: Option<f64>,
    /// The same for the model's best future of each scene (the least mean displacement of its
    /// futures): below [`Self::model_m`] by what picking the most likely future loses.
    pub best_future_m: Option<f64>,
}

impl GoalPathReport {
    /// `model_m / anchors_alone_m − 1`: below 0 when the learned part brings the path closer.
    pub fn learned_change(&self) -> Option<f64> {
        Some(self.model_m? / self.anchors_alone_m? - 1.0)
    }
}

/// Per scene (those with an AV that has a valid future step, in order), the mean displacement
/// between the AV's path to its true goal and its true future: of its most likely future, and of
/// its best future. Scenes are prepared here.
pub fn goal_path_errors(
    model: &SceneTransformer,
    config: &ModelConfig,
    scenes: &[Scene],
    device: &Device,
) -> Result<Vec<(f64, f64)>, PredictError> {
    let mut prepared = Vec::new();
    let mut masks = Vec::new();
    let mut scored = Vec::new();
    for scene in scenes {
        let scene = config.prepare(scene);
        let Some(av) = scene.av else { continue };
        let mut mask = TaskMask::goal_conditioned(&scene, &[av]);
        if mask.goals.is_empty() {
            continue;
        }
        mask.goals.iter_mut().for_each(|g| g.heading = None);
        prepared.push(scene);
        masks.push(mask);
        scored.push(vec![av]);
    }
    let options = EvalOptions { batch_size: 8, ..EvalOptions::default() };
    let predictions = predict_with_masks(model, config, &prepared, &masks, &scored, &options, device)?;
    Ok(predictions
        .iter()
        .filter_map(|p| {
            let (agent, truth) = (p.joint.agents.first()?, p.truths.first()?);
            // Every future has the same steps.
            let length = agent.positions.first()?.len();
            let steps: Vec<usize> = (0..truth.valid.len().min(length)).filter(|&k| truth.valid[k]).collect();
            if steps.is_empty() {
                return None;
            }
            let error = |future: &[[f32; 3]]| {
                let d = |k: usize| {
                    let (a, b) = (future[k], truth.positions[k]);
                    ((a[0] - b[0]) as f64).hypot((a[1] - b[1]) as f64)
                };
                steps.iter().map(|&k| d(k)).sum::<f64>() / steps.len() as f64
            };
            let likely = error(&agent.positions[p.joint.best_futures()[0]]);
            let best = agent.positions.iter().map(|f| error(f)).fold(f64::INFINITY, f64::min);
            Some((likely, best))
        })
        .collect())
}

/// [`goal_path_errors`] of `model` and of its anchors alone, averaged.
pub fn goal_path_report(
    model: &SceneTransformer,
    config: &ModelConfig,
    scenes: &[Scene],
    device: &Device,
) -> Result<GoalPathReport, PredictError> {
    let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    let learned = goal_path_errors(model, config, scenes, device)?;
    let alone = goal_path_errors(&model.anchors_alone(), config, scenes, device)?;
    let (likely, best): (Vec<f64>, Vec<f64>) = learned.iter().copied().unzip();
    let alone: Vec<f64> = alone.iter().map(|&(likely, _)| likely).collect();
    Ok(GoalPathReport {
        scenes: learned.len(),
        model_m: mean(&likely),
        anchors_alone_m: mean(&alone),
        best_future_m: mean(&best),
    })
}
