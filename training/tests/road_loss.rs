//! `train --road-weight W` reaches the optimiser: the run logs the road loss of each step, and the
//! weights it ends with differ from the same run without it (a wired-up term that never moved
//! anything would leave them bit for bit equal).

mod common;

use data::synthetic::Split;
use model::ModelConfig;
use model::input::InputConfig;
use model::nn::loss::LossFormulation;
use training::{SceneSet, Tasks, TrainingConfig};

fn config(road_weight: f64) -> TrainingConfig {
    TrainingConfig::new(
        ModelConfig::new(16, 2, 8)
            .with_num_futures(2)
            .with_ff_multiplier(2)
            // Straight anchors: turning vehicles' futures leave their lanes from the start.
            .with_anchored_outputs(true)
            .with_input(InputConfig::new().with_max_agents(Some(8)).with_time_stride(5).with_lane_anchors(false)),
        LossFormulation::Joint,
        Tasks::Mp,
        3,
    )
    .with_batch_size(2)
    .with_learning_rate(1e-3)
    .with_checkpoint_every(0)
    .with_validate_every(0)
    .with_road_weight(road_weight)
}

#[test]
fn the_road_loss_is_logged_and_moves_the_weights() {
    let scenes = SceneSet::synthetic(21, Split::Train, 0, 4).materialize().expect("scenes");
    let run = |weight: f64| common::train_logging(&config(weight), &scenes, &format!("road-{weight}"), "road");
    let (without, off) = run(0.0);
    let (with, on) = run(100.0);
    assert_eq!(off, vec![0.0; 3], "no road term without its weight");
    assert_eq!(on.len(), 3);
    // Straight anchors cut the corners of turns: some step's futures leave the lanes.
    assert!(on.iter().any(|&t| t > 0.0), "the road term of an untrained model: {on:?}");
    let moved = without.iter().zip(&with).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
    assert!(moved > 0, "the road loss changed no weight");
}
