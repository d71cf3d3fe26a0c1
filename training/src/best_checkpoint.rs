//! The best validated weights of a run ([`crate::TrainingConfig::keep_best`]): early stopping
//! without stopping. Every validation of the run (every `validate_every` steps and the last)
//! that improves the chosen metric replaces
//!
//! ```text
//! RUN/checkpoints/best/model.stw   the weights that were validated
//! RUN/checkpoints/best/best.json   which step, which metric, its value and every headline figure
//! ```
//!
//! written like a checkpoint (under a temporary name, then renamed), so a run killed at any moment
//! keeps the best so far; the run then exports these weights in place of the last ones. The
//! checkpoints' pruning (the two newest `step-…`) leaves `best` alone. A resumed run goes on from
//! the best its checkpoint's step had seen (a best validated after that step is re-run, as are
//! the steps). In a run that averages weights ([`crate::weight_average`]) the validations during
//! training see the live weights and the last one the average; the best of them is kept.

use crate::checkpoint::{self, CheckpointError, io};
use model::artifact::weights;
use model::{ModelConfig, SceneTransformer};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The headline metrics a run may keep its best weights by (the keys of
/// [`crate::trainer::headline_metrics`] without the horizon).
pub const METRICS: [&str; 8] = ["minADE", "minFDE", "MR", "mAP", "minSADE", "minSFDE", "SMR", "overlapRate"];

/// Whether a smaller value of `metric` is better (every metric but mAP).
pub fn lower_is_better(metric: &str) -> bool {
    !metric.starts_with("mAP")
}

/// Checks a metric as [`crate::TrainingConfig::keep_best`] names it: one of [`METRICS`], bare or
/// with its horizon (`minADE`, `minADE@3s`).
pub fn check_name(spec: &str) -> Result<(), String> {
    let name = spec.split('@').next().unwrap_or_default();
    if METRICS.contains(&name) {
        Ok(())
    } else {
        Err(format!(
            "keep_best: {spec:?} is not a validation metric; one of {} (bare: the longest horizon, or e.g. minADE@3s)",
            METRICS.join(", ")
        ))
    }
}

/// The key of `metrics` that `spec` names: `spec` itself when it has a horizon, else the
/// metric at the longest horizon (`overlapRate` has none). An error lists the keys there are.
pub fn resolve(spec: &str, metrics: &BTreeMap<String, f64>) -> Result<String, String> {
    let found = if spec.contains('@') || !metrics.keys().any(|k| k.starts_with(&format!("{spec}@"))) {
        metrics.contains_key(spec).then(|| spec.to_string())
    } else {
        let seconds = |k: &str| k.rsplit('@').next().and_then(|h| h.trim_end_matches('s').parse::<f64>().ok());
        metrics
            .keys()
            .filter(|k| k.starts_with(&format!("{spec}@")))
            .filter_map(|k| seconds(k).map(|s| (s, k)))
            .max_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, k)| k.clone())
    };
    found.ok_or_else(|| {
        let keys: Vec<&str> = metrics.keys().map(String::as_str).filter(|k| !k.starts_with("cv_")).collect();
        format!("keep_best: the validation has no metric {spec:?}; it has {}", keys.join(", "))
    })
}

/// Which validation the kept weights had.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BestValidation {
    /// The step after which the weights were validated.
    pub step: usize,
    /// The metric the weights were kept by, with its horizon (`minADE@3s`).
    pub metric: String,
    /// Its value.
    pub value: f64,
    /// Every headline figure of that validation.
    pub metrics: BTreeMap<String, f64>,
}

impl BestValidation {
    /// Whether a validation with `metrics` beats this one on its metric (a tie does not: the
    /// earlier weights stay).
    pub fn beaten_by(&self, metrics: &BTreeMap<String, f64>) -> bool {
        metrics
            .get(&self.metric)
            .is_some_and(|&v| if lower_is_better(&self.metric) { v < self.value } else { v > self.value })
    }
}

/// The directory of a run's best weights.
pub fn best_dir(run: &Path) -> PathBuf {
    checkpoint::checkpoints_dir(run).join("best")
}

/// Replaces the run's best weights with `model`, validated as `best` says.
pub fn save(
    run: &Path,
    model: &SceneTransformer,
    config: &ModelConfig,
    best: &BestValidation,
) -> Result<(), CheckpointError> {
    let dir = best_dir(run);
    let weights = checkpoint::weights_file(model, config, &dir)?;
    let json = serde_json::to_vec_pretty(best).expect("best validation serialises");
    checkpoint::write_dir_atomically(&dir, &[("model.stw", &weights), ("best.json", &json)])
}

/// The run's best validation so far, if it kept one (`best.json` alone; [`load`] reads the weights).
pub fn read(run: &Path) -> Result<Option<BestValidation>, CheckpointError> {
    let path = best_dir(run).join("best.json");
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(io(&path))?;
    serde_json::from_str(&text).map(Some).map_err(|e| CheckpointError::Invalid { path, reason: e.to_string() })
}

/// The run's best weights with their validation, if it kept them.
pub fn load(
    run: &Path,
    config: &ModelConfig,
    device: &burn::tensor::Device,
) -> Result<Option<(SceneTransformer, BestValidation)>, CheckpointError> {
    let Some(best) = read(run)? else { return Ok(None) };
    let path = best_dir(run).join("model.stw");
    let bytes = std::fs::read(&path).map_err(io(&path))?;
    let model = weights::load(&bytes, config, device)
        .map_err(|e| CheckpointError::Invalid { path: path.clone(), reason: e.to_string() })?;
    Ok(Some((model, best)))
}

/// Removes a run's best weights (a fresh run in a directory that has them).
pub fn remove(run: &Path) -> Result<(), CheckpointError> {
    let dir = best_dir(run);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).map_err(io(&dir))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metrics(pairs: &[(&str, f64)]) -> BTreeMap<String, f64> {
        pairs.iter().map(|(k, v)| (k.to_string(), *v)).collect()
    }

    #[test]
    fn a_bare_name_is_the_longest_horizon_and_a_missing_one_is_named() {
        let m = metrics(&[
            ("minADE@3s", 1.0),
            ("minADE@4.8s", 2.0),
            ("minADE@10s", 3.0),
            ("cv_minADE@12s", 4.0),
            ("overlapRate", 0.1),
        ]);
        assert_eq!(resolve("minADE", &m).unwrap(), "minADE@10s");
        assert_eq!(resolve("minADE@4.8s", &m).unwrap(), "minADE@4.8s");
        assert_eq!(resolve("overlapRate", &m).unwrap(), "overlapRate");
        let err = resolve("minADE@8s", &m).unwrap_err();
        assert!(err.contains("minADE@8s") && err.contains("minADE@3s") && !err.contains("cv_"), "{err}");
        assert!(resolve("minFDE", &m).is_err());
    }

    #[test]
    fn names_are_checked_and_map_counts_higher_as_better() {
        assert!(check_name("minADE").is_ok() && check_name("mAP@8s").is_ok());
        let err = check_name("ADE").unwrap_err();
        assert!(err.contains("\"ADE\"") && err.contains("minADE"), "{err}");
        let best =
            |metric: &str, value| BestValidation { step: 1, metric: metric.into(), value, metrics: BTreeMap::new() };
        assert!(best("minADE@3s", 1.0).beaten_by(&metrics(&[("minADE@3s", 0.9)])));
        assert!(!best("minADE@3s", 1.0).beaten_by(&metrics(&[("minADE@3s", 1.0)])));
        assert!(!best("minADE@3s", 1.0).beaten_by(&metrics(&[("minFDE@3s", 0.1)])));
        assert!(best("mAP@3s", 0.2).beaten_by(&metrics(&[("mAP@3s", 0.3)])));
        assert!(!best("mAP@3s", 0.2).beaten_by(&metrics(&[("mAP@3s", 0.1)])));
    }
}
