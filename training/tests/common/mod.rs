//! What the tests of the added loss terms share: a short run that logs its steps, and one term
//! read back from its `metrics.jsonl`.

use burn::tensor::Device;
use model::artifact::weights::parameter_values;
use training::trainer::Silent;
use training::{SceneSet, TrainingConfig, train};

/// Trains `config` on `scenes` (device seed 7) in a fresh run directory named by `tag`, and gives
/// the weights it ends with and the `term` each step logged.
pub fn train_logging(config: &TrainingConfig, scenes: &SceneSet, tag: &str, term: &str) -> (Vec<f32>, Vec<f64>) {
    let device = Device::flex();
    let dir = std::env::temp_dir().join(format!("training-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    device.seed(7);
    let outcome = train(config, scenes, None, &dir, false, &device, &mut Silent).expect("train");
    let terms = std::fs::read_to_string(dir.join("metrics.jsonl"))
        .expect("log")
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["kind"] == "step")
        .map(|v| v[term].as_f64().unwrap_or_else(|| panic!("every step logs its {term} term")))
        .collect();
    std::fs::remove_dir_all(&dir).ok();
    (parameter_values(&outcome.model), terms)
}
