//! A run interrupted after a checkpoint and resumed ends with the same weights as the run that was
//! never interrupted (same data order, masks, augmentation and optimiser state), and its metrics
//! log has one line per step.

use burn::tensor::Device;
use data::synthetic::Split;
use model::ModelConfig;
use model::artifact::weights::parameter_values;
use model::input::InputConfig;
use model::nn::loss::LossFormulation;
use training::trainer::Silent;
use training::{SceneSet, Tasks, TrainingConfig, train};

fn config(steps: usize) -> TrainingConfig {
    TrainingConfig::new(
        ModelConfig::new(16, 2, 8)
            .with_num_futures(2)
            .with_ff_multiplier(2)
            .with_input(InputConfig::new().with_max_agents(Some(8))),
        LossFormulation::Joint,
        Tasks::Multitask,
        steps,
    )
    .with_batch_size(2)
    .with_learning_rate(1e-3)
    .with_checkpoint_every(2)
    .with_validate_every(0)
}

fn tmp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("training-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn resumed_run_matches_uninterrupted_run() {
    let device = Device::flex();
    let scenes = SceneSet::synthetic(11, Split::Train, 0, 3).materialize().expect("scenes");
    let straight = tmp("straight");
    let whole = train(&config(4), &scenes, None, &straight, false, &device, &mut Silent).expect("train");
    let split = tmp("split");
    train(&config(2), &scenes, None, &split, false, &device, &mut Silent).expect("first half");
    // Starting over in a directory with checkpoints is refused without --resume.
    let err = train(&config(4), &scenes, None, &split, false, &device, &mut Silent).err().expect("refused");
    assert!(err.to_string().contains("--resume"), "{err}");
    // Another configuration is refused on resume.
    let other = config(4).with_learning_rate(5e-4);
    let err = train(&other, &scenes, None, &split, true, &device, &mut Silent).err().expect("refused");
    assert!(err.to_string().contains("another configuration"), "{err}");
    let resumed = train(&config(4), &scenes, None, &split, true, &device, &mut Silent).expect("resume");
    let (a, b) = (parameter_values(&whole.model), parameter_values(&resumed.model));
    assert_eq!(a.len(), b.len());
    let diff = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    assert!(diff < 1e-5, "resumed weights differ by {diff}");
    let log = std::fs::read_to_string(split.join("metrics.jsonl")).expect("log");
    let steps: Vec<u64> = log
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["kind"] == "step")
        .filter_map(|v| v["step"].as_u64())
        .collect();
    assert_eq!(steps, vec![1, 2, 3, 4]);
    for dir in [straight, split] {
        std::fs::remove_dir_all(dir).ok();
    }
}
