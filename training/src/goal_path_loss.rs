//! The goal path loss (`train --goal-path-weight W`).
//!
//! Under GCP an agent shows its past and one future step, its goal; what is learned is the path
//! between them. The paper's joint loss supervises that path only inside the best joint future,
//! where it is one agent of up to 16, and only in that future: the most likely future (the one
//! the app draws and `goal_path` scores) may carry another path. This term supervises it in
//! **every** future: for every predicted agent with a hidden step before a visible one (a goal
//! after its hidden path; under MP and CMP no agent has one), the regression loss of the paper
//! ([`model::nn::loss::step_loss`]: the Laplace loss of position in the true box's frame, Huber on
//! heading) at each hidden step with ground truth, averaged over the futures,
//!
//! `Σ_{agents, steps} (1/F) Σ_k step_loss_k`.
//!
//! A goal leaves little of the agent's own multimodality (where it ends is given), so its futures
//! need not spread; the other agents' futures are untouched by this term.

use burn::tensor::{Device, Int, Tensor, TensorData};
use model::input::features::SceneFeatures;
use model::nn::loss::step_loss;

/// The conditioned agents of one sample: `(slot, [T] weights)` for each predicted agent that
/// has a visible step after a hidden one, 1 at its hidden steps with ground truth.
fn conditioned_rows(features: &SceneFeatures) -> Vec<(usize, Vec<f32>)> {
    let t = features.num_steps;
    let mut rows = Vec::new();
    for slot in (0..features.agent_indices.len()).filter(|&slot| features.predicted[slot]) {
        let hidden = &features.hidden[slot * t..(slot + 1) * t];
        let valid = &features.ground_truth_valid[slot * t..(slot + 1) * t];
        let Some(first) = (0..t).find(|&s| hidden[s] && valid[s]) else { continue };
        if !hidden[first + 1..].contains(&false) {
            continue; // nothing shown after its hidden steps: not conditioned on a goal
        }
        let weight = (0..t).map(|s| if s >= first && hidden[s] && valid[s] { 1.0 } else { 0.0 }).collect();
        rows.push((slot, weight));
    }
    rows
}

/// The goal path loss of a batch, summed over its samples (the caller averages over the batch's
/// scenes like the other terms), with the number of agent-steps it counted; 0 when no sample
/// conditions an agent on a goal. Only the conditioned agents' rows are scored (a gather of at
/// most one agent per sample in training), not the whole batch. Each step is scored by the
/// paper's loss with the Laplace target scale `target_scale` (`model::nn::loss::step_loss`; the
/// run's own, so that the term and the likelihood agree on the scales).
///
/// # Shapes
/// - `trajectories`: `[batch, futures, agents, time, 7]`, in the batch order of `features`
/// - `ground_truth`: `[batch, agents, time, 4]` (the batch's)
/// - output: `[1]`
///
/// # Panics
/// When a sample's step count is not the batch's (`model::input::batch::batch` refuses such a
/// batch).
pub fn goal_path_loss(
    trajectories: &Tensor<5>,
    ground_truth: &Tensor<4>,
    features: &[SceneFeatures],
    target_scale: f64,
    device: &Device,
) -> (Tensor<1>, usize) {
    let [b, f, a, t, _] = trajectories.dims();
    assert!(features.iter().all(|s| s.num_steps == t), "every sample has the batch's {t} steps");
    // (batch index · agents + slot) of every conditioned agent, and its steps' weights.
    let (mut rows, mut weight) = (Vec::new(), Vec::new());
    for (i, sample) in features.iter().take(b).enumerate() {
        for (slot, w) in conditioned_rows(sample) {
            rows.push((i * a + slot) as i64);
            weight.extend(w);
        }
    }
    let counted = weight.iter().filter(|&&w| w > 0.0).count();
    if counted == 0 {
        return (Tensor::<1>::zeros([1], device), 0);
    }
    let n = rows.len();
    let rows = Tensor::<1, Int>::from_data(TensorData::new(rows, [n]), device);
    // [batch · agents, futures, time, 7] → the conditioned rows, as n samples of one agent.
    let picked =
        trajectories.clone().swap_dims(1, 2).reshape([b * a, f, t, 7]).select(0, rows.clone()).reshape([n, f, 1, t, 7]);
    let truth = ground_truth.clone().reshape([b * a, t, 4]).select(0, rows).reshape([n, 1, t, 4]);
    let weight = Tensor::<4>::from_data(TensorData::new(weight, [n, 1, 1, t]), device);
    let loss = step_loss(picked, truth, target_scale).mul(weight).sum().div_scalar(f as f64);
    (loss, counted)
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::ModelConfig;
    use model::input::features::scene_features;
    use model::input::masks::TaskMask;

    fn scene() -> scene::Scene {
        data::synthetic::generate(&data::synthetic::GeneratorConfig::default(), 3, data::synthetic::Split::Train, 0)
    }

    fn features(mask: &TaskMask, scene: &scene::Scene) -> SceneFeatures {
        let config = ModelConfig::new(16, 2, 8);
        scene_features(scene, mask, &config.features()).expect("features")
    }

    /// `[futures, agents, T, 7]` of one sample: `output(k, truth)` of every agent-step's ground
    /// truth `[x, y, z, heading]` in future `k`.
    fn around_truth(s: &SceneFeatures, futures: usize, output: impl Fn(usize, &[f32]) -> [f32; 7]) -> Vec<f32> {
        (0..futures).flat_map(|k| s.ground_truth.chunks(4).flat_map(|g| output(k, g)).collect::<Vec<_>>()).collect()
    }

    /// The `[agents · T]` weights of one sample, 0 outside its conditioned rows.
    fn weights(f: &SceneFeatures) -> Vec<f32> {
        let t = f.num_steps;
        let mut all = vec![0.0; f.agent_indices.len() * t];
        for (slot, w) in conditioned_rows(f) {
            all[slot * t..(slot + 1) * t].copy_from_slice(&w);
        }
        all
    }

    /// Only a goal-conditioned agent's hidden path counts: nothing under MP or CMP, and under GCP
    /// exactly the conditioned agent's hidden steps with ground truth, never its goal or past.
    #[test]
    fn only_the_hidden_path_of_a_goal_conditioned_agent_counts() {
        let scene = scene();
        let av = scene.av.expect("an AV");
        for mask in [TaskMask::motion_prediction(&scene), TaskMask::conditional(&scene, &[av])] {
            assert!(conditioned_rows(&features(&mask, &scene)).is_empty(), "{:?} counts nothing", mask.kind);
        }
        let mask = TaskMask::goal_conditioned(&scene, &[av]);
        let goal = mask.goals[0].step;
        let f = features(&mask, &scene);
        let t = f.num_steps;
        let slot = f.agent_indices.iter().position(|&i| i == av).expect("the AV has a slot");
        assert_eq!(conditioned_rows(&f).iter().map(|(s, _)| *s).collect::<Vec<_>>(), vec![slot]);
        let w = weights(&f);
        for (i, &x) in w.iter().enumerate() {
            let (s, step) = (i / t, i % t);
            let expected =
                s == slot && step > scene.timing.current_step && step < goal && f.ground_truth_valid[i] && f.hidden[i];
            assert_eq!(x == 1.0, expected, "slot {s} step {step}");
        }
        assert!(w.iter().filter(|&&x| x == 1.0).count() > 10, "the AV's path to its goal counts");
    }

    /// The term is the mean over futures of the paper's step loss at the counted steps: a future
    /// far from the truth raises it by its share, and trajectories equal to the truth in every
    /// future give only the scale and heading terms, the same as one future alone.
    #[test]
    fn it_is_the_mean_over_futures_of_the_step_loss() {
        let device = Device::flex();
        let scene = scene();
        let av = scene.av.expect("an AV");
        let f = features(&TaskMask::goal_conditioned(&scene, &[av]), &scene);
        let (a, t) = (f.agent_indices.len(), f.num_steps);
        let truth = Tensor::<4>::from_data(TensorData::new(f.ground_truth.clone(), [1, a, t, 4]), &device);
        let exact = |futures: usize, shift: f32| {
            let values = around_truth(&f, futures, |k, g| {
                [g[0] + if k == 0 { shift } else { 0.0 }, g[1], g[2], 0.0, 0.0, 0.0, g[3]]
            });
            Tensor::<5>::from_data(TensorData::new(values, [1, futures, a, t, 7]), &device)
        };
        let value = |traj: Tensor<5>| goal_path_loss(&traj, &truth, std::slice::from_ref(&f), 0.0, &device);
        let (one, counted) = value(exact(1, 0.0));
        let (two, _) = value(exact(2, 0.0));
        let (one, two) = (one.into_scalar::<f32>(), two.into_scalar::<f32>());
        assert!(counted > 10);
        assert!((one - two).abs() < 1e-3 * one.abs().max(1.0), "{one} vs {two}");
        // Shifting the first of two futures by 3 m along x adds, at each counted step, the
        // Laplace term of that error in the true box's frame (scale softplus(0) + minimum), halved.
        let (shifted, _) = value(exact(2, 3.0));
        let scale = 2.0f64.ln() + model::nn::loss::MIN_SCALE;
        let added: f64 = (weights(&f).iter().enumerate())
            .filter(|&(_, &w)| w > 0.0)
            .map(|(i, _)| {
                let h = f.ground_truth[i * 4 + 3] as f64;
                3.0 * (h.cos().abs() + h.sin().abs()) / scale
            })
            .sum();
        let expected = two as f64 + 0.5 * added;
        let shifted = shifted.into_scalar::<f32>() as f64;
        assert!((shifted - expected).abs() < 1e-3 * expected.abs(), "{shifted} vs {expected}");
    }

    /// In a batch, only the conditioned agent's rows count, wherever its sample and slot are: an
    /// MP sample beside it, however wrong its trajectories, adds nothing.
    #[test]
    fn in_a_batch_only_the_conditioned_rows_count() {
        let device = Device::flex();
        let scene = scene();
        let av = scene.av.expect("an AV");
        let gcp = features(&TaskMask::goal_conditioned(&scene, &[av]), &scene);
        let mp = features(&TaskMask::motion_prediction(&scene), &scene);
        let (a, t, f) = (gcp.agent_indices.len(), gcp.num_steps, 2);
        let value = |samples: &[&SceneFeatures], shifts: &[f32]| {
            let b = samples.len();
            // [batch, futures, agents, time, 7] and [batch, agents, time, 4].
            let traj: Vec<f32> = samples
                .iter()
                .zip(shifts)
                .flat_map(|(s, &d)| {
                    around_truth(s, f, |k, g| {
                        [g[0] + d * (k as f32 + 1.0), g[1] - 1.0, g[2], 0.3, -0.2, 0.0, g[3] + 0.1]
                    })
                })
                .collect();
            let truth: Vec<f32> = samples.iter().flat_map(|s| s.ground_truth.clone()).collect();
            let traj = Tensor::<5>::from_data(TensorData::new(traj, [b, f, a, t, 7]), &device);
            let truth = Tensor::<4>::from_data(TensorData::new(truth, [b, a, t, 4]), &device);
            let owned: Vec<SceneFeatures> = samples.iter().map(|&s| s.clone()).collect();
            let (loss, counted) = goal_path_loss(&traj, &truth, &owned, 0.0, &device);
            (loss.into_scalar::<f32>(), counted)
        };
        let (alone, counted) = value(&[&gcp], &[0.5]);
        assert!(counted > 10);
        for (samples, shifts) in [(vec![&mp, &gcp], vec![7.0, 0.5]), (vec![&gcp, &mp], vec![0.5, -4.0])] {
            let (both, n) = value(&samples, &shifts);
            assert_eq!(n, counted);
            assert!((both - alone).abs() < 1e-4 * alone.abs().max(1.0), "{both} vs {alone}");
        }
        let (two, n) = value(&[&gcp, &gcp], &[0.5, 0.5]);
        assert_eq!(n, 2 * counted);
        assert!((two - 2.0 * alone).abs() < 1e-4 * alone.abs().max(1.0), "{two} vs 2 × {alone}");
    }
}
