//! `train --goal-path-weight W` reaches the optimiser: the run logs the goal path loss of each
//! step (non-zero at a step whose batch has a goal-conditioned sample), and the
//! weights it ends with differ from the same run without it (a wired-up term that never moved
//! anything would leave them bit for bit equal).

mod common;

use data::synthetic::Split;
use model::ModelConfig;
use model::input::InputConfig;
use model::nn::loss::LossFormulation;
use training::{SceneSet, Tasks, TrainingConfig};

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

#[test]
fn the_goal_path_loss_is_logged_and_moves_the_weights() {
    let scenes = SceneSet::synthetic(21, Split::Train, 0, 6).materialize().expect("scenes");
    let run =
        |weight: f64| common::train_logging(&config(weight), &scenes, &format!("goal-path-{weight}"), "goal_path");
    let (without, off) = run(0.0);
    let (with, on) = run(10.0);
    assert_eq!(off, vec![0.0; STEPS], "no goal path term without its weight");
    assert_eq!(on.len(), STEPS);
    // A third of the samples are GCP on the AV: some batch of the six has one.
    assert!(on.iter().any(|&t| t != 0.0), "no step had a goal-conditioned sample: {on:?}");
    let moved = without.iter().zip(&with).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
    assert!(moved > 0, "the goal path loss changed no weight");
}
