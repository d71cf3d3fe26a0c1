//! What the reaction loss measures of a model: the reaction term of training batches (as
//! `train --reaction-weight` computes it, per scene of the batch) for trained weights and for the
//! same weights' anchors alone (no learned change: the term of not reacting), on the same
//! batches; over every future (the default) and over the factual sample's best future only
//! (`--reaction-best-future`); and the every-future term split between the agents that react
//! (their true change exceeds 2 m at some counted step, as `eval` counts them) and the rest.
//!
//! `cargo run --release -p training --example reaction_term -- WEIGHTS DIR [STEPS]` — `DIR`
//! holds factual scenes with their counterfactual re-runs (`generate --counterfactuals`);
//! batches of 12 with 3 pairs, half of them goal-conditioned, as the shipped model's runs.

use burn::tensor::Device;
use model::input::batch::batch;
use model::input::features::SceneFeatures;
use model::nn::loss::LossFormulation;
use std::path::PathBuf;
use training::reaction_loss::{PairSlots, REACTION_HUBER_DELTA, ReactionFutures, reaction_loss_of};
use training::sampler::Sampler;
use training::{SceneSet, Tasks, TrainingConfig};

/// The every-future reaction term of `pairs` (as `reaction_loss` sums it) split into the agents
/// whose true change exceeds 2 m at some counted step and the rest; `trajectories` flat
/// `[batch, futures, agents, time, 7]`.
fn split_term(trajectories: &[f32], dims: [usize; 4], features: &[SceneFeatures], pairs: &[PairSlots]) -> [f64; 2] {
    let [_, f, a, t] = dims;
    let at = |sample: usize, k: usize, slot: usize, step: usize, axis: usize| {
        trajectories[(((sample * f + k) * a + slot) * t + step) * 7 + axis] as f64
    };
    let huber = |e: f64| {
        let e = e.abs();
        let c = e.min(REACTION_HUBER_DELTA);
        0.5 * c * c + REACTION_HUBER_DELTA * (e - c)
    };
    let mut split = [0.0; 2];
    for p in pairs {
        let (x, y) = (&features[p.factual], &features[p.counterfactual]);
        for &(sf, sc) in &p.slots {
            if !(x.predicted[sf] && y.predicted[sc]) || p.intervened == Some((sf, sc)) {
                continue;
            }
            let (mut term, mut largest) = (0.0, 0.0f64);
            for s in 0..t {
                let (i, j) = (sf * t + s, sc * t + s);
                if !(x.hidden[i] && y.hidden[j] && x.ground_truth_valid[i] && y.ground_truth_valid[j]) {
                    continue;
                }
                let truth = [0, 1].map(|k| (y.ground_truth[j * 4 + k] - x.ground_truth[i * 4 + k]) as f64);
                largest = largest.max(truth[0].hypot(truth[1]));
                for k in 0..f {
                    for (axis, true_change) in truth.iter().enumerate() {
                        let change = at(p.counterfactual, k, sc, s, axis) - at(p.factual, k, sf, s, axis);
                        term += huber(change - true_change) / f as f64;
                    }
                }
            }
            split[usize::from(largest <= 2.0)] += term;
        }
    }
    split
}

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
    // Reacting agents and the rest: model, then anchors alone.
    let mut split_sums = [0.0f64; 4];
    println!("step  every future: model, anchors alone   best future: model, anchors alone");
    for step in 0..steps {
        let b = sampler.step_features(step)?;
        let input = batch(&b.features, config.embedding_dim, &device)?.input;
        let scenes = b.features.len() as f64;
        let terms = |m: &model::SceneTransformer| {
            let out = m.forward(input.clone());
            let [bb, f, a, t, _] = out.trajectories.dims();
            let flat: Vec<f32> = out.trajectories.clone().into_data().iter::<f32>().collect();
            let split = split_term(&flat, [bb, f, a, t], &b.features, &b.pairs).map(|v| v / scenes);
            let terms = [ReactionFutures::Every, ReactionFutures::Best].map(|which| {
                let t = reaction_loss_of(&out.trajectories, &b.features, &b.pairs, which, &device);
                t.into_scalar::<f32>() as f64 / scenes
            });
            (terms, split)
        };
        let (([every, best], split), ([every_alone, best_alone], split_alone)) = (terms(&model), terms(&alone));
        for (sum, v) in split_sums.iter_mut().zip([split[0], split[1], split_alone[0], split_alone[1]]) {
            *sum += v;
        }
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
    println!(
        "every future, reacting agents: {:.2} against {:.2} alone ({:.1} % lower); the rest: {:.2} against {:.2} ({:.1} % lower)",
        split_sums[0] / n,
        split_sums[2] / n,
        lower(split_sums[0], split_sums[2]),
        split_sums[1] / n,
        split_sums[3] / n,
        lower(split_sums[1], split_sums[3])
    );
    Ok(())
}
