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
use training::reaction_loss::{PairSlots, ReactionFutures, ReactionTerm, reaction_loss_of};
use training::sampler::Sampler;
use training::{SceneSet, Tasks, TrainingConfig};

/// `pairs` split into two sets of the same pairs: with only the agents that react (their true
/// change exceeds 2 m at some step both samples hide and have the ground truth of, as `eval`
/// counts them) and with only the rest, so that the reaction loss of each is that part's term.
fn split_by_reaction(features: &[SceneFeatures], pairs: &[PairSlots]) -> [Vec<PairSlots>; 2] {
    let reacts = |p: &PairSlots, (sf, sc): (usize, usize)| {
        let (x, y) = (&features[p.factual], &features[p.counterfactual]);
        let t = x.num_steps;
        (0..t).any(|s| {
            let (i, j) = (sf * t + s, sc * t + s);
            let counted = x.hidden[i] && y.hidden[j] && x.ground_truth_valid[i] && y.ground_truth_valid[j];
            let dx = y.ground_truth[j * 4] - x.ground_truth[i * 4];
            let dy = y.ground_truth[j * 4 + 1] - x.ground_truth[i * 4 + 1];
            counted && dx.hypot(dy) > 2.0
        })
    };
    let part = |reacting: bool| {
        pairs
            .iter()
            .map(|p| PairSlots {
                slots: p.slots.iter().copied().filter(|&slot| reacts(p, slot) == reacting).collect(),
                ..p.clone()
            })
            .collect()
    };
    [part(true), part(false)]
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
        let split = split_by_reaction(&b.features, &b.pairs);
        let terms = |m: &model::SceneTransformer| {
            let out = m.forward(input.clone());
            let term = |pairs: &[PairSlots], futures| {
                let term = ReactionTerm { futures, ..ReactionTerm::default() };
                reaction_loss_of(&out.trajectories, &b.features, pairs, term, &device).into_scalar::<f32>() as f64
                    / scenes
            };
            let terms = [ReactionFutures::Every, ReactionFutures::Best].map(|which| term(&b.pairs, which));
            (terms, split.clone().map(|pairs| term(&pairs, ReactionFutures::Every)))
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
    // "MODEL against ALONE alone (±x %)" for two sums over the batches.
    let against = |model: f64, alone: f64| {
        format!("{:.2} against {:.2} alone ({:+.1} %)", model / n, alone / n, 100.0 * (model / alone - 1.0))
    };
    println!(
        "mean over {steps} batches: every future {}; best future {}",
        against(sums[0], sums[1]),
        against(sums[2], sums[3])
    );
    println!(
        "every future, reacting agents: {}; the rest: {}",
        against(split_sums[0], split_sums[2]),
        against(split_sums[1], split_sums[3])
    );
    Ok(())
}
