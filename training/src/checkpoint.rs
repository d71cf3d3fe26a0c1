//! Checkpoints of a run directory, written atomically.
//!
//! ```text
//! RUN/training.json            the TrainingConfig
//! RUN/metrics.jsonl            one JSON object per logged step / validation
//! RUN/checkpoints/step-000400/ model.stw (weights), optimizer.bin (Adam state), state.json,
//!                               average.stw (the weight average, when the run keeps one)
//! RUN/checkpoints/latest       the name of the newest complete checkpoint
//! RUN/checkpoints/best/        the best validated weights, with `keep_best` (crate::best_checkpoint)
//! ```
//!
//! A checkpoint directory is written under a temporary name and renamed into place, then
//! `latest` is replaced by rename, so a run killed at any moment leaves the previous checkpoint
//! intact; only the two newest are kept.

use model::artifact::weights::{self, Precision};
use model::{ModelConfig, SceneTransformer};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {reason}")]
    Invalid { path: PathBuf, reason: String },
}

pub(crate) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CheckpointError + '_ {
    move |source| CheckpointError::Io { path: path.to_path_buf(), source }
}

/// What a checkpoint records besides the tensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointState {
    /// Optimiser steps completed.
    pub step: usize,
    /// Training seconds spent so far (over all resumed segments).
    pub elapsed_seconds: f64,
    /// How many steps' weights the checkpoint's weight average (`average.stw`) holds, the last
    /// of them this checkpoint's step; 0: the run keeps none ([`crate::weight_average`]).
    #[serde(default)]
    pub averaged_steps: usize,
}

/// Writes `bytes` to `path` through a temporary file and a rename.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

/// Writes `files` (name, bytes) as the directory `final_dir`: under `<final_dir>.partial`, then
/// renamed into place, an older `final_dir` replaced, so that a reader finds the old directory or
/// the new one whole.
pub(crate) fn write_dir_atomically(final_dir: &Path, files: &[(&str, &[u8])]) -> Result<(), CheckpointError> {
    let tmp = final_dir.with_extension("partial");
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
    }
    std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
    for (name, bytes) in files {
        std::fs::write(tmp.join(name), bytes).map_err(io(&tmp))?;
    }
    if final_dir.exists() {
        std::fs::remove_dir_all(final_dir).map_err(io(final_dir))?;
    }
    std::fs::rename(&tmp, final_dir).map_err(io(final_dir))
}

/// `model`'s weights file (f32), an error naming the directory `dir` it is for.
pub(crate) fn weights_file(
    model: &SceneTransformer,
    config: &ModelConfig,
    dir: &Path,
) -> Result<Vec<u8>, CheckpointError> {
    weights::to_bytes(model, config, Precision::F32)
        .map_err(|e| CheckpointError::Invalid { path: dir.to_path_buf(), reason: e.to_string() })
}

/// The checkpoints directory of a run.
pub fn checkpoints_dir(run: &Path) -> PathBuf {
    run.join("checkpoints")
}

/// Saves a checkpoint of step `state.step`.
pub fn save(
    run: &Path,
    model: &SceneTransformer,
    config: &ModelConfig,
    optimizer: &[u8],
    average: Option<&SceneTransformer>,
    state: &CheckpointState,
) -> Result<PathBuf, CheckpointError> {
    let dir = checkpoints_dir(run);
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    let name = format!("step-{:06}", state.step);
    let final_dir = dir.join(&name);
    let weights = weights_file(model, config, &final_dir)?;
    let mean = average.map(|a| weights_file(a, config, &final_dir)).transpose()?;
    let json = serde_json::to_vec_pretty(state).expect("state serialises");
    let mut files: Vec<(&str, &[u8])> =
        vec![("model.stw", &weights), ("optimizer.bin", optimizer), ("state.json", &json)];
    if let Some(mean) = &mean {
        files.push(("average.stw", mean));
    }
    write_dir_atomically(&final_dir, &files)?;
    write_atomically(&dir.join("latest"), name.as_bytes())?;
    prune(&dir, 2)?;
    Ok(final_dir)
}

fn prune(dir: &Path, keep: usize) -> Result<(), CheckpointError> {
    let mut steps: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_dir()
                && p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with("step-") && !n.ends_with(".partial"))
        })
        .collect();
    steps.sort();
    let excess = steps.len().saturating_sub(keep);
    for old in &steps[..excess] {
        std::fs::remove_dir_all(old).map_err(io(old))?;
    }
    Ok(())
}

/// A loaded checkpoint.
pub struct Checkpoint {
    pub dir: PathBuf,
    pub model: SceneTransformer,
    pub optimizer: Vec<u8>,
    /// The weight average (`average.stw`) when [`CheckpointState::averaged_steps`] is not 0.
    pub average: Option<SceneTransformer>,
    pub state: CheckpointState,
}

/// The newest complete checkpoint of a run, if any.
pub fn load_latest(
    run: &Path,
    config: &ModelConfig,
    device: &burn::tensor::Device,
) -> Result<Option<Checkpoint>, CheckpointError> {
    let dir = checkpoints_dir(run);
    let latest = dir.join("latest");
    if !latest.exists() {
        return Ok(None);
    }
    let name = std::fs::read_to_string(&latest).map_err(io(&latest))?;
    let ckpt = dir.join(name.trim());
    let invalid = |reason: String| CheckpointError::Invalid { path: ckpt.clone(), reason };
    let weights_path = ckpt.join("model.stw");
    let bytes = std::fs::read(&weights_path).map_err(io(&weights_path))?;
    let model = weights::load(&bytes, config, device).map_err(|e| invalid(e.to_string()))?;
    let optimizer_path = ckpt.join("optimizer.bin");
    let optimizer = std::fs::read(&optimizer_path).map_err(io(&optimizer_path))?;
    let state_path = ckpt.join("state.json");
    let state_text = std::fs::read_to_string(&state_path).map_err(io(&state_path))?;
    let state: CheckpointState = serde_json::from_str(&state_text).map_err(|e| invalid(e.to_string()))?;
    let average = if state.averaged_steps > 0 {
        let path = ckpt.join("average.stw");
        let bytes = std::fs::read(&path).map_err(io(&path))?;
        Some(weights::load(&bytes, config, device).map_err(|e| invalid(format!("average.stw: {e}")))?)
    } else {
        None
    };
    Ok(Some(Checkpoint { dir: ckpt, model, optimizer, average, state }))
}
