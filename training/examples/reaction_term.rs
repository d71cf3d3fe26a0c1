//! What the reaction loss measures of a model: the reaction term of training batches (as
//! `train --reaction-weight` computes it, per scene of the batch) for trained weights and for the
//! same weights' anchors alone (no learned change: the term of not reacting), on the same
//! batches; over every future (the default) and over the factual sample's best future only
//! (`--reaction-best-future`).
//!
//! `cargo run --release -p training --example reaction_term -- WEIGHTS DIR [STEPS]` — `DIR`
//! holds factual scenes with their counterfactual re-runs (`generate --counterfactuals`);
//! batches of 12 with 3 pairs, half of them goal-conditioned, as the shipped model's runs.

use burn::tensor::Device;
use model::input::batch::batch;
use model::nn::loss::LossFormulation;
use std::path::PathBuf;
use training::reaction_loss::{ReactionFutures, reaction_loss_of};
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
    let mut sums = [0.0f64; 4];
    println!("step  every future: model, anchors alone   best future: model, anchors alone");
    for step in 0..steps {
        let b = sampler.step_features(step)?;
        let input = batch(&b.features, config.embedding_dim, &device)?.input;
        let scenes = b.features.len() as f64;
        let terms = |m: &model::SceneTransformer| {
            let out = m.forward(input.clone());
            [ReactionFutures::Every, ReactionFutures::Best].map(|which| {
                let t = reaction_loss_of(&out.trajectories, &b.features, &b.pairs, which, &device);
                t.into_scalar::<f32>() as f64 / scenes
            })
        };
        let ([every, best], [every_alone, best_alone]) = (terms(&model), terms(&alone));
        for (sum, v) in sums.iter_mut().zip([every, every_alone, best, best_alone]) {
            *sum += v;
        }
        println!("{step:4} {every:12.2} {every_alone:14.2} {best:18.2} {best_alone:14.2}");
    }
    let n = steps as f64;
    let lower = |model: f64, alone: f64| 100.0 * (1.0 - model / alone);
    println!(
        "mean over {steps} batches: every future {:.2} against {:.2} alone ({:.1} % lower); best future {:.2} against {:.2} ({:.1} % lower)",
        sums[0] / n,
        sums[1] / n,
        lower(sums[0], sums[1]),
        sums[2] / n,
        sums[3] / n,
        lower(sums[2], sums[3])
    );
    Ok(())
}
