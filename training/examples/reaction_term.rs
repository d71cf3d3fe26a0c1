//! What the reaction loss measures of a model: the reaction term of training batches (as
//! `train --reaction-weight` computes it, per scene of the batch) for trained weights, for the
//! same weights' anchors alone (no learned change: the term of not reacting), on the same
//! batches.
//!
//! `cargo run --release -p training --example reaction_term -- WEIGHTS DIR [STEPS]` — `DIR`
//! holds factual scenes with their counterfactual re-runs (`generate --counterfactuals`);
//! batches of 12 with 3 pairs, half of them goal-conditioned, as the shipped model's runs.

use burn::tensor::Device;
use model::input::batch::batch;
use model::nn::loss::LossFormulation;
use std::path::PathBuf;
use training::reaction_loss::reaction_loss;
use training::sampler::Sampler;
use training::{SceneSet, Tasks, TrainingConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        return Err("usage: reaction_term WEIGHTS DIR [STEPS]".into());
    }
    let steps: usize = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(20);
    let device = Device::flex();
    let (config, model) = model::artifact::weights::from_bytes(&std::fs::read(&args[1])?, &device)?;
    let alone = model.anchors_alone();
    let set = SceneSet::load_dirs(&[PathBuf::from(&args[2])])?;
    let run = TrainingConfig::new(config.clone(), LossFormulation::Joint, Tasks::Multitask, steps)
        .with_batch_size(12)
        .with_counterfactual_pairs(3)
        .with_pair_goal_share(0.5)
        .with_seed(22);
    let sampler = Sampler::new(&run, &set)?;
    let (mut sum_model, mut sum_alone) = (0.0f64, 0.0f64);
    println!("step  model  anchors-alone  (reaction term per scene of the batch)");
    for step in 0..steps {
        let b = sampler.step_features(step)?;
        let input = batch(&b.features, config.embedding_dim, &device)?.input;
        let term = |m: &model::SceneTransformer| {
            let out = m.forward(input.clone());
            let t =
                reaction_loss(&out.trajectories, &b.features, &b.pairs, &device).div_scalar(b.features.len() as f64);
            t.into_scalar::<f32>() as f64
        };
        let (a, z) = (term(&model), term(&alone));
        sum_model += a;
        sum_alone += z;
        println!("{step:4} {a:7.2} {z:14.2}");
    }
    let n = steps as f64;
    println!(
        "mean over {steps} batches: model {:.2}, anchors alone {:.2} ({:.1} % lower with the model)",
        sum_model / n,
        sum_alone / n,
        100.0 * (1.0 - sum_model / sum_alone)
    );
    Ok(())
}
