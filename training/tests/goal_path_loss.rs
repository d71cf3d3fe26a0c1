//! `train --goal-path-weight W` reaches the optimiser: the run logs the goal path loss of each
//! step (non-zero at a step whose batch has a goal-conditioned sample), and the
//! weights it ends with differ from the same run without it (a wired-up term that never moved
//! anything would leave them bit for bit equal).

use burn::tensor::Device;
use data::synthetic::Split;
use model::ModelConfig;
use model::artifact::weights::parameter_values;
use model::input::InputConfig;
use model::nn::loss::LossFormulation;
use training::trainer::Silent;
use training::{SceneSet, Tasks, TrainingConfig, train};

const STEPS: usize = 6;

fn config(goal_path_weight: f64) -> TrainingConfig {
    TrainingConfig::new(
        ModelConfig::new(16, 2, 8)
            .with_num_futures(2)
            .with_ff_multiplier(2)
            .with_anchored_outputs(true)
            .with_input(InputConfig::new().with_max_agents(Some(8)).with_time_stride(5)),
        LossFormulation::Joint,
        Tasks::Multitask,
        STEPS,
    )
    .with_batch_size(2)
    .with_learning_rate(1e-3)
    .with_checkpoint_every(0)
    .with_validate_every(0)
    .with_goal_path_weight(goal_path_weight)
}

fn goal_path_terms(run: &std::path::Path) -> Vec<f64> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .expect("log")
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["kind"] == "step")
        .map(|v| v["goal_path"].as_f64().expect("every step logs its goal path term"))
        .collect()
}

#[test]
fn the_goal_path_loss_is_logged_and_moves_the_weights() {
    let device = Device::flex();
    let scenes = SceneSet::synthetic(21, Split::Train, 0, 6).materialize().expect("scenes");
    let run = |weight: f64| {
        let dir = std::env::temp_dir().join(format!("training-goal-path-{weight}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        device.seed(7);
        let outcome = train(&config(weight), &scenes, None, &dir, false, &device, &mut Silent).expect("train");
        let terms = goal_path_terms(&dir);
        std::fs::remove_dir_all(&dir).ok();
        (parameter_values(&outcome.model), terms)
    };
    let (without, off) = run(0.0);
    let (with, on) = run(10.0);
    assert_eq!(off, vec![0.0; STEPS], "no goal path term without its weight");
    assert_eq!(on.len(), STEPS);
    // A third of the samples are GCP on the AV: some batch of the six has one.
    assert!(on.iter().any(|&t| t != 0.0), "no step had a goal-conditioned sample: {on:?}");
    let moved = without.iter().zip(&with).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
    assert!(moved > 0, "the goal path loss changed no weight");
}
