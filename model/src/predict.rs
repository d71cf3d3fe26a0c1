//! The one host pipeline: prepared scene + task mask → features ([`crate::input::features`]) →
//! padded batch ([`crate::input::batch`]) → forward pass → read-back ([`RawOutput`]) → the
//! futures in both views ([`Prediction`]). Evaluation (`training::evaluate`), the page and the
//! inference worker (`app`) all go through it: the worker runs [`forward_async`] on features the
//! page built with [`features`], and the page turns its [`RawOutput`] into a [`Prediction`].
//!
//! The read-back is synchronous ([`forward`], native backends) or asynchronous
//! ([`forward_async`], required by WebGPU in the browser); both give the same [`RawOutput`].

use crate::ModelConfig;
use crate::input::batch::batch;
use crate::input::features::{FeatureError, SceneFeatures, scene_features};
use crate::input::masks::TaskMask;
use crate::nn::scene_transformer::{SceneTransformer, SceneTransformerOutput};
use crate::output::forecast::{Forecast, HostOutput};
use burn::tensor::{Device, TensorData};
use scene::Scene;

/// Why a prediction failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PredictError {
    /// A scene could not be turned into features.
    #[error("scene {id}: {source}")]
    Features { id: String, source: FeatureError },
    /// The features could not be batched.
    #[error("batch: {0}")]
    Batch(#[from] FeatureError),
    /// The outputs could not be read back from the device.
    #[error("read-back: {0}")]
    ReadBack(String),
    /// The inputs do not line up (one mask and one list of agents per scene).
    #[error("{scenes} scenes, {masks} masks and {agents} lists of agents: one of each per scene")]
    Mismatch { scenes: usize, masks: usize, agents: usize },
}

/// A forward pass's outputs on the host, as [`HostOutput`] reads them (serde: the inference
/// worker sends them to the page).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RawOutput {
    /// `[batch, futures, agents, time, 7]`.
    pub dims: [usize; 5],
    /// `[batch, futures, agents, time, 7]`, row-major.
    pub trajectories: Vec<f32>,
    /// `[batch, futures]`.
    pub joint_logits: Vec<f32>,
    /// `[batch, futures, agents]`.
    pub marginal_logits: Vec<f32>,
}

impl RawOutput {
    /// The borrowed view the forecast reads.
    pub fn host(&self) -> HostOutput<'_> {
        HostOutput {
            trajectories: &self.trajectories,
            dims: self.dims,
            joint_logits: &self.joint_logits,
            marginal_logits: &self.marginal_logits,
        }
    }
}

/// The futures of one scene in both views, in the scene frame of its features.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    pub features: SceneFeatures,
    /// Scene-level futures with the joint scores.
    pub joint: Forecast,
    /// Per-agent futures with the marginal scores (either model has both heads).
    pub marginal: Forecast,
}

impl Prediction {
    /// Scene `b` of `raw` for the scene agents `agents` (those the model did not keep are left
    /// out); `current_step` is the prepared scene's.
    pub fn from_output(
        raw: &RawOutput,
        b: usize,
        features: SceneFeatures,
        current_step: usize,
        agents: &[usize],
    ) -> Prediction {
        let joint = Forecast::from_output(raw.host(), b, &features, current_step, agents, true);
        let marginal = Forecast::from_output(raw.host(), b, &features, current_step, agents, false);
        Prediction { features, joint, marginal }
    }
}

/// The features of a prepared scene ([`ModelConfig::prepare`]) under `mask`, as `config` builds
/// them.
pub fn features(config: &ModelConfig, prepared: &Scene, mask: &TaskMask) -> Result<SceneFeatures, PredictError> {
    scene_features(prepared, mask, &config.features())
        .map_err(|source| PredictError::Features { id: prepared.id.clone(), source })
}

fn read(data: TensorData) -> Result<Vec<f32>, PredictError> {
    data.convert::<f32>().try_into_vec::<f32>().map_err(|e| PredictError::ReadBack(format!("{e:?}")))
}

fn run(
    model: &SceneTransformer,
    config: &ModelConfig,
    features: &[SceneFeatures],
    device: &Device,
) -> Result<SceneTransformerOutput, PredictError> {
    let input = batch(features, config.embedding_dim, device)?;
    Ok(model.forward(input.input))
}

/// One forward pass on a batch of `features`, read back synchronously.
pub fn forward(
    model: &SceneTransformer,
    config: &ModelConfig,
    features: &[SceneFeatures],
    device: &Device,
) -> Result<RawOutput, PredictError> {
    let output = run(model, config, features, device)?;
    Ok(RawOutput {
        dims: output.trajectories.dims(),
        trajectories: read(output.trajectories.into_data())?,
        joint_logits: read(output.joint_logits.into_data())?,
        marginal_logits: read(output.marginal_logits.into_data())?,
    })
}

/// One forward pass on a batch of `features`, read back asynchronously (WebGPU in the browser
/// cannot block on it).
pub async fn forward_async(
    model: &SceneTransformer,
    config: &ModelConfig,
    features: &[SceneFeatures],
    device: &Device,
) -> Result<RawOutput, PredictError> {
    let output = run(model, config, features, device)?;
    let back = |r: Result<TensorData, _>| r.map_err(|e| PredictError::ReadBack(format!("{e:?}"))).and_then(read);
    Ok(RawOutput {
        dims: output.trajectories.dims(),
        trajectories: back(output.trajectories.into_data_async().await)?,
        joint_logits: back(output.joint_logits.into_data_async().await)?,
        marginal_logits: back(output.marginal_logits.into_data_async().await)?,
    })
}

/// Runs `model` on prepared `scenes`, scene `i` under `masks[i]`, for the scene agents
/// `agents[i]`, `batch_size` scenes per forward pass.
pub fn predict(
    model: &SceneTransformer,
    config: &ModelConfig,
    scenes: &[Scene],
    masks: &[TaskMask],
    agents: &[Vec<usize>],
    batch_size: usize,
    device: &Device,
) -> Result<Vec<Prediction>, PredictError> {
    if masks.len() != scenes.len() || agents.len() != scenes.len() {
        return Err(PredictError::Mismatch { scenes: scenes.len(), masks: masks.len(), agents: agents.len() });
    }
    let size = batch_size.max(1);
    let mut out = Vec::with_capacity(scenes.len());
    for (start, chunk) in (0..scenes.len()).step_by(size).zip(scenes.chunks(size)) {
        let features =
            chunk.iter().zip(&masks[start..]).map(|(s, m)| features(config, s, m)).collect::<Result<Vec<_>, _>>()?;
        let raw = forward(model, config, &features, device)?;
        for (b, (scene, f)) in chunk.iter().zip(features).enumerate() {
            out.push(Prediction::from_output(&raw, b, f, scene.timing.current_step, &agents[start + b]));
        }
    }
    Ok(out)
}
