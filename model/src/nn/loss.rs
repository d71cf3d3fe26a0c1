//! The training loss (Appendix, section `section:loss-code`): a Laplace negative log-likelihood on
//! position, measured in each ground-truth box's longitudinal/lateral frame, a Huber loss on the
//! wrapped heading difference, and a cross-entropy on the best future (weight 0.1, optional label
//! smoothing). The joint loss sums over predicted agents and steps and then takes the minimum
//! over futures; the marginal loss takes the minimum over futures per agent. Only predicted
//! agents and valid ground-truth steps count.
//!
//! Z2's scale outputs are raw: the Laplace scale is `softplus(raw) + MIN_SCALE`.
//!
//! The position term is the paper's `LaplaceKL` (Meyer & Thakurdesai, 2020; "Laplace Target
//! Scale 1.0" in the hyperparameter table): the KL divergence from a Laplace of the target scale
//! `t` centred on the ground truth to the predicted Laplace of scale `b`, per axis,
//! `ln(b / t) + |e| / b + (t / b)·exp(−|e| / t) − 1` for an error `e`. Its gradient in `e` is
//! `sign(e)·(1 − exp(−|e| / t)) / b`, smooth at 0 and never above `1 / b`, and its best scale is
//! `|e| + t·exp(−|e| / t)`, never below about `0.7·t`. With [`LossConfig::laplace_target_scale`]
//! 0 it is the negative log-likelihood of the ground truth itself, `|e| / b + ln(2b)` (this
//! project's loss before 2026-12-21), whose scale collapses to `MIN_SCALE` wherever the error is
//! about 0 — every visible step, and the height of a flat scene — so that a few centimetres of
//! error there weigh `1 / MIN_SCALE` = 100 per metre.
//!
//! Ours, not the paper's: [`LossConfig::forward_paired`] takes the joint minimum over a
//! counterfactual pair's two samples together — one future index for the scene and its re-run,
//! the best for their summed loss — so a future can only fit both when it reads the intervened
//! agent's shown future (without conditioning, it predicts the same for both).

use crate::input::batch::Batch;
use crate::nn::scene_transformer::SceneTransformerOutput;
use burn::config::Config;
use burn::tensor::Tensor;
use burn::tensor::activation::{log_softmax, softplus};

/// Smallest Laplace scale, so the likelihood stays finite.
pub const MIN_SCALE: f64 = 1e-2;
/// Huber threshold on the heading error (radians).
pub const HUBER_DELTA: f64 = 1.0;

/// Where the minimum over futures is taken.
#[derive(Config, Debug, Copy, PartialEq, Eq)]
pub enum LossFormulation {
    /// One coherent future for all agents: sum over agents, then min over futures.
    Joint,
    /// Per agent: min over futures for every agent separately.
    Marginal,
}

/// Configuration of the loss.
#[derive(Config, Debug)]
pub struct LossConfig {
    /// Joint or marginal.
    pub formulation: LossFormulation,
    /// Weight of the best-future classification.
    #[config(default = 0.1)]
    pub classification_weight: f64,
    /// Label smoothing `ε` of the classification target.
    #[config(default = 0.0)]
    pub label_smoothing: f64,
    /// The target scale `t` of the position term's `LaplaceKL` (metres; the paper's 1.0), or 0
    /// for the negative log-likelihood of the ground truth (see the module documentation).
    #[config(default = 1.0)]
    pub laplace_target_scale: f64,
}

/// The loss terms; each is a one-element tensor, averaged over the scenes of the batch.
#[derive(Debug, Clone)]
pub struct LossOutput {
    /// `regression + classification_weight · classification`.
    pub total: Tensor<1>,
    /// The position NLL and heading Huber of the best future(s).
    pub regression: Tensor<1>,
    /// The cross-entropy of the best future(s).
    pub classification: Tensor<1>,
}

/// Wraps angles to `[-π, π)`.
pub fn wrap_angle<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    use std::f64::consts::{PI, TAU};
    x.clone().sub(x.add_scalar(PI).div_scalar(TAU).floor().mul_scalar(TAU))
}

/// Per-(future, agent, step) regression loss: the position term with the Laplace target scale
/// `target_scale` (0: the negative log-likelihood; see the module documentation) and the
/// heading's Huber loss.
///
/// # Shapes
/// - `trajectories`: `[batch, futures, agents, time, 7]`
/// - `ground_truth`: `[batch, agents, time, 4]`
/// - output: `[batch, futures, agents, time]`
pub fn step_loss(trajectories: Tensor<5>, ground_truth: Tensor<4>, target_scale: f64) -> Tensor<4> {
    let [b, f, a, t, _] = trajectories.dims();
    let part = |k: usize| trajectories.clone().slice([0..b, 0..f, 0..a, 0..t, k..k + 1]).reshape([b, f, a, t]);
    let truth = |k: usize| ground_truth.clone().slice([0..b, 0..a, 0..t, k..k + 1]).reshape([b, 1, a, t]);
    let heading = truth(3);
    let (sin, cos) = (heading.clone().sin(), heading.cos());
    let dx = part(0).sub(truth(0));
    let dy = part(1).sub(truth(1));
    let longitudinal = dx.clone().mul(cos.clone()).add(dy.clone().mul(sin.clone()));
    let lateral = dy.mul(cos).sub(dx.mul(sin));
    let dz = part(2).sub(truth(2));
    let laplace = |error: Tensor<4>, raw: Tensor<4>| {
        let scale = softplus(raw, 1.0).add_scalar(MIN_SCALE);
        let error = error.abs();
        if target_scale > 0.0 {
            let t = target_scale;
            let overlap = error.clone().div_scalar(-t).exp().mul_scalar(t).div(scale.clone());
            scale.clone().div_scalar(t).log().add(error.div(scale)).add(overlap).sub_scalar(1.0)
        } else {
            error.div(scale.clone()).add(scale.mul_scalar(2.0).log())
        }
    };
    let position = laplace(longitudinal, part(3)).add(laplace(lateral, part(4))).add(laplace(dz, part(5)));
    let error = wrap_angle(part(6).sub(truth(3))).abs();
    let clipped = error.clone().clamp_max(HUBER_DELTA);
    let huber = clipped.clone().mul(clipped.clone()).mul_scalar(0.5).add(error.sub(clipped).mul_scalar(HUBER_DELTA));
    position.add(huber)
}

/// One-hot (ties shared) of the minimum of `loss` along `dim`, without gradient.
fn best<const D: usize>(loss: Tensor<D>, dim: usize) -> Tensor<D> {
    let loss = loss.detach();
    let is_min = loss.clone().equal(loss.clone().min_dim(dim).expand(loss.dims())).float();
    is_min.clone().div(is_min.sum_dim(dim))
}

impl LossConfig {
    /// The loss of a batch.
    ///
    /// # Shapes
    /// - `output.trajectories`: `[batch, futures, agents, time, 7]`
    /// - `batch.ground_truth`: `[batch, agents, time, 4]`
    /// - output: one-element tensors
    pub fn forward(&self, output: &SceneTransformerOutput, batch: &Batch) -> LossOutput {
        self.forward_paired(output, batch, None, None)
    }

    /// The loss of a batch in which sample `i` and sample `partners[i]` are two worlds of one
    /// scene (a counterfactual pair; `partners[i] == i` for a sample alone): with the joint
    /// formulation, the best future of both is the one with the least summed loss over the two,
    /// for the regression and for the classification target. The marginal formulation ignores
    /// `partners` (its minimum is per agent, and a pair's agent slots need not line up).
    ///
    /// `agent_weight` (`[batch, agents]`, ours, not the paper's) scales each agent's regression
    /// loss before the minimum over futures, so a heavier agent also weighs more in which
    /// future is the joint best; in the marginal formulation it scales the agent's
    /// classification term too. `None` weighs every agent 1 (the paper).
    ///
    /// # Panics
    /// When `partners` does not have one valid index per sample, or `agent_weight` is not
    /// `[batch, agents]`.
    pub fn forward_paired(
        &self,
        output: &SceneTransformerOutput,
        batch: &Batch,
        partners: Option<&[usize]>,
        agent_weight: Option<Tensor<2>>,
    ) -> LossOutput {
        let [b, f, a, t, _] = output.trajectories.dims();
        let predicted = match agent_weight {
            Some(w) => {
                assert_eq!(w.dims(), [b, a], "one weight per agent slot");
                batch.predicted.clone().mul(w)
            }
            None => batch.predicted.clone(),
        };
        let weight = batch.ground_truth_valid.clone().mul(predicted.clone().reshape([b, a, 1])).reshape([b, 1, a, t]);
        let per_agent = step_loss(output.trajectories.clone(), batch.ground_truth.clone(), self.laplace_target_scale)
            .mul(weight)
            .sum_dim(3)
            .reshape([b, f, a]);
        let eps = self.label_smoothing;
        let smooth = |target: Tensor<2>| target.mul_scalar(1.0 - eps).add_scalar(eps / f as f64);
        let (regression, classification) = match self.formulation {
            LossFormulation::Joint => {
                let per_future = per_agent.sum_dim(2).reshape([b, f]);
                let chosen = match partners {
                    Some(p) => {
                        assert!(p.len() == b && p.iter().all(|&j| j < b), "one partner per sample");
                        let index: Vec<i64> = p.iter().map(|&j| j as i64).collect();
                        let index = Tensor::<1, burn::tensor::Int>::from_data(
                            burn::tensor::TensorData::new(index, [b]),
                            &per_future.device(),
                        );
                        per_future.clone().add(per_future.clone().select(0, index))
                    }
                    None => per_future.clone(),
                };
                let target = best(chosen, 1);
                let regression = per_future.mul(target.clone()).sum();
                let has_target = batch.predicted.clone().sum_dim(1).clamp_max(1.0);
                let ce = smooth(target).mul(log_softmax(output.joint_logits.clone(), 1)).sum_dim(1).neg();
                (regression, ce.mul(has_target).sum())
            }
            LossFormulation::Marginal => {
                let target = best(per_agent.clone(), 1);
                let regression = per_agent.mul(target.clone()).sum();
                let logits = log_softmax(output.marginal_logits.clone(), 1).swap_dims(1, 2).reshape([b * a, f]);
                let target = smooth(target.swap_dims(1, 2).reshape([b * a, f]));
                let ce = target.mul(logits).sum_dim(1).neg().mul(predicted.reshape([b * a, 1]));
                (regression, ce.sum())
            }
        };
        let scale = 1.0 / b as f64;
        let regression = regression.mul_scalar(scale);
        let classification = classification.mul_scalar(scale);
        let total = regression.clone().add(classification.clone().mul_scalar(self.classification_weight));
        LossOutput { total, regression, classification }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};

    #[test]
    fn wrapped_angles_are_in_range() {
        let d = Device::flex();
        let x = Tensor::<1>::from_data(TensorData::new(vec![7.0f32, -7.0, 3.0, 0.5], [4]), &d);
        let w = wrap_angle(x).into_data().try_to_vec::<f32>().unwrap_or_default();
        let expected = [7.0 - std::f32::consts::TAU, -7.0 + std::f32::consts::TAU, 3.0, 0.5];
        assert_eq!(w.len(), 4);
        for (got, want) in w.iter().zip(expected) {
            assert!((got - want).abs() < 1e-5, "{got} vs {want}");
        }
    }

    #[test]
    fn perfect_prediction_costs_only_the_scale_term_of_the_likelihood() {
        let d = Device::flex();
        // One future, one agent, one step at (3, 4, 0) heading 1 rad; prediction exact with a
        // huge raw scale parameter r: loss = 3·ln(2·(softplus(r) + MIN_SCALE)).
        let r = 0.0f32;
        let traj = Tensor::<5>::from_data(TensorData::new(vec![3.0f32, 4.0, 0.0, r, r, r, 1.0], [1, 1, 1, 1, 7]), &d);
        let gt = Tensor::<4>::from_data(TensorData::new(vec![3.0f32, 4.0, 0.0, 1.0], [1, 1, 1, 4]), &d);
        let loss = step_loss(traj, gt, 0.0).into_scalar::<f32>();
        let scale = (2.0f64.ln() + MIN_SCALE) as f32;
        let expected = 3.0 * (2.0 * scale).ln();
        assert!((loss - expected).abs() < 1e-4, "{loss} vs {expected}");
    }

    /// The paper's `LaplaceKL` per axis against its closed form, 0 for an exact prediction at the
    /// target scale, and quadratic in a small error where the likelihood is linear in it.
    #[test]
    fn the_laplace_kl_is_its_closed_form_and_smooth_at_zero_error() {
        let d = Device::flex();
        // Raw scale parameter of a Laplace scale b: softplus(raw) + MIN_SCALE = b.
        let raw = |b: f64| ((b - MIN_SCALE).exp() - 1.0).ln() as f32;
        // An x error only (heading 0: longitudinal), y and z exact at scale 1 = the target scale.
        let loss = |e: f32, b: f64, t: f64| {
            let traj = vec![e, 0.0, 0.0, raw(b), raw(1.0), raw(1.0), 0.0];
            let traj = Tensor::<5>::from_data(TensorData::new(traj, [1, 1, 1, 1, 7]), &d);
            step_loss(traj, Tensor::zeros([1, 1, 1, 4], &d), t).into_scalar::<f32>() as f64
        };
        assert!(loss(0.0, 1.0, 1.0).abs() < 1e-5, "exact at the target scale: {}", loss(0.0, 1.0, 1.0));
        let (e, b) = (2.0f64, 1.5f64);
        let closed = (b / 1.0).ln() + e / b + (1.0 / b) * (-e).exp() - 1.0;
        assert!((loss(e as f32, b, 1.0) - closed).abs() < 1e-4, "{} vs {closed}", loss(e as f32, b, 1.0));
        // Near zero error the KL grows with the square of the error, the likelihood in proportion.
        let rise = |e: f32, t: f64| loss(e, 1.0, t) - loss(0.0, 1.0, t);
        let kl_ratio = rise(0.02, 1.0) / rise(0.01, 1.0);
        let nll_ratio = rise(0.02, 0.0) / rise(0.01, 0.0);
        assert!((kl_ratio - 4.0).abs() < 0.1, "KL quadratic near 0: {kl_ratio}");
        assert!((nll_ratio - 2.0).abs() < 0.01, "likelihood linear: {nll_ratio}");
        // Its best scale for an exact prediction is the target's, not the smallest one.
        assert!(loss(0.0, 1.0, 1.0) < loss(0.0, 0.5, 1.0) && loss(0.0, 1.0, 1.0) < loss(0.0, 2.0, 1.0));
        assert!(loss(0.0, 0.05, 0.0) < loss(0.0, 1.0, 0.0), "the likelihood's scale collapses");
    }

    #[test]
    fn errors_are_measured_in_the_box_frame() {
        let d = Device::flex();
        // Ground truth heading π/2: an x error is lateral, so swapping the x and y scales swaps
        // which error is cheap.
        let gt = Tensor::<4>::from_data(
            TensorData::new(vec![0.0f32, 0.0, 0.0, std::f32::consts::FRAC_PI_2], [1, 1, 1, 4]),
            &d,
        );
        let pred = |lon: f32, lat: f32| {
            Tensor::<5>::from_data(
                TensorData::new(vec![1.0f32, 0.0, 0.0, lon, lat, 0.0, std::f32::consts::FRAC_PI_2], [1, 1, 1, 1, 7]),
                &d,
            )
        };
        let wide_lateral = step_loss(pred(-3.0, 3.0), gt.clone(), 1.0).into_scalar::<f32>();
        let wide_longitudinal = step_loss(pred(3.0, -3.0), gt, 1.0).into_scalar::<f32>();
        assert!(wide_lateral < wide_longitudinal, "{wide_lateral} vs {wide_longitudinal}");
    }
}

#[cfg(test)]
mod formulation_tests {
    use super::*;
    use crate::nn::encoder::EncoderInput;
    use burn::tensor::{Device, TensorData};

    /// The step loss of an exact prediction at raw scale 0 (the scale terms alone).
    fn exact_step_loss(device: &Device) -> f32 {
        step_loss(
            Tensor::from_data(TensorData::new(vec![0.0f32; 7], [1, 1, 1, 1, 7]), device),
            Tensor::zeros([1, 1, 1, 4], device),
            0.0,
        )
        .into_scalar::<f32>()
    }

    /// The loss with the negative log-likelihood (target scale 0), whose figures these tests
    /// write out; the formulations take their minima over any step loss alike.
    fn nll(formulation: LossFormulation) -> LossConfig {
        LossConfig::new(formulation).with_laplace_target_scale(0.0)
    }

    /// Two futures, two predicted agents, one step at the origin: future 0 is exact for agent 0
    /// and 10 m off for agent 1; future 1 the other way round.
    fn case(device: &Device) -> (SceneTransformerOutput, Batch) {
        let row = |x: f32| [x, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let values: Vec<f32> = [row(0.0), row(10.0), row(10.0), row(0.0)].concat();
        let output = SceneTransformerOutput {
            trajectories: Tensor::from_data(TensorData::new(values, [1, 2, 2, 1, 7]), device),
            joint_logits: Tensor::zeros([1, 2], device),
            marginal_logits: Tensor::zeros([1, 2, 2], device),
        };
        let batch = Batch {
            input: EncoderInput {
                agents: Tensor::zeros([1, 2, 1, 1], device),
                agent_mask: Tensor::ones([1, 2], device),
                dynamic_road_graph: Tensor::zeros([1, 1, 1, 1], device),
                dynamic_mask: Tensor::zeros([1, 1], device),
                static_road_graph: Tensor::zeros([1, 1, 1, 1], device),
                static_point_mask: Tensor::zeros([1, 1, 1], device),
                anchors: Tensor::zeros([1, 1, 2, 1, crate::nn::encoder::ANCHOR_CHANNELS], device),
            },
            ground_truth: Tensor::zeros([1, 2, 1, 4], device),
            ground_truth_valid: Tensor::ones([1, 2, 1], device),
            predicted: Tensor::ones([1, 2], device),
            hidden: Tensor::zeros([1, 2, 1], device),
        };
        (output, batch)
    }

    #[test]
    fn marginal_takes_the_minimum_per_agent_joint_per_scene() {
        let d = Device::flex();
        let (output, batch) = case(&d);
        let exact = exact_step_loss(&d);
        let marginal = nll(LossFormulation::Marginal).forward(&output, &batch);
        let joint = nll(LossFormulation::Joint).forward(&output, &batch);
        let marginal_reg = marginal.regression.into_scalar::<f32>();
        let joint_reg = joint.regression.into_scalar::<f32>();
        assert!((marginal_reg - 2.0 * exact).abs() < 1e-4, "{marginal_reg} vs {}", 2.0 * exact);
        assert!(joint_reg > marginal_reg + 1.0, "joint {joint_reg} marginal {marginal_reg}");
        // Uniform logits: the cross-entropy of the best future is ln 2 (shared ties included).
        let ce = joint.classification.into_scalar::<f32>();
        assert!((ce - 2.0f32.ln()).abs() < 1e-5, "{ce}");
        // Non-predicted agents do not count.
        let mut only_first = batch.clone();
        only_first.predicted = Tensor::from_data(TensorData::new(vec![1.0f32, 0.0], [1, 2]), &d);
        let joint = nll(LossFormulation::Joint).forward(&output, &only_first);
        assert!((joint.regression.into_scalar::<f32>() - exact).abs() < 1e-4);
    }

    /// An agent weight scales that agent's loss and so decides the joint best future: with the
    /// first agent three times as heavy, the future exact for it wins the tie of `case`.
    #[test]
    fn an_agent_weight_scales_its_loss_and_picks_the_joint_best() {
        let d = Device::flex();
        let (output, batch) = case(&d);
        let exact = exact_step_loss(&d);
        let off = 10.0 / (std::f32::consts::LN_2 + MIN_SCALE as f32);
        let heavy_first = || Some(Tensor::<2>::from_data(TensorData::new(vec![3.0f32, 1.0], [1, 2]), &d));
        let joint = nll(LossFormulation::Joint);
        let weighted = joint.forward_paired(&output, &batch, None, heavy_first());
        let regression = weighted.regression.into_scalar::<f32>();
        assert!((regression - (4.0 * exact + off)).abs() < 1e-3, "{regression} vs {}", 4.0 * exact + off);
        // The tie is broken: the classification target is future 0 alone (a shared tie would
        // cost logits favouring either future the same).
        let favour = |k: usize| {
            let mut logits = vec![0.0f32; 2];
            logits[k] = 2.0;
            SceneTransformerOutput {
                joint_logits: Tensor::from_data(TensorData::new(logits, [1, 2]), &d),
                ..output.clone()
            }
        };
        let ce = |k: usize| {
            joint.forward_paired(&favour(k), &batch, None, heavy_first()).classification.into_scalar::<f32>()
        };
        assert!(ce(0) < ce(1), "{} vs {}", ce(0), ce(1));
        let unit = Some(Tensor::<2>::ones([1, 2], &d));
        let plain = joint.forward(&output, &batch).regression.into_scalar::<f32>();
        let ones = joint.forward_paired(&output, &batch, None, unit).regression.into_scalar::<f32>();
        assert!((plain - ones).abs() < 1e-6, "unit weights are the paper's loss: {plain} vs {ones}");
        let marginal = nll(LossFormulation::Marginal).forward_paired(&output, &batch, None, heavy_first());
        let regression = marginal.regression.into_scalar::<f32>();
        assert!((regression - 4.0 * exact).abs() < 1e-4, "{regression} vs {}", 4.0 * exact);
    }

    /// A pair of samples: alone, each takes its own best future; paired, both take the future
    /// with the least summed loss, so one of them pays for it.
    #[test]
    fn a_pair_takes_one_future_for_both_samples() {
        let d = Device::flex();
        // One agent, two futures at x = 0 and x = 10; the first sample's truth at 0, the second's
        // at 10 (its "reaction"), each future's scale the same.
        let row = |x: f32| [x, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let values: Vec<f32> = [row(0.0), row(10.0), row(0.0), row(10.0)].concat();
        let output = SceneTransformerOutput {
            trajectories: Tensor::from_data(TensorData::new(values, [2, 2, 1, 1, 7]), &d),
            joint_logits: Tensor::zeros([2, 2], &d),
            marginal_logits: Tensor::zeros([2, 2, 1], &d),
        };
        let (_, one) = case(&d);
        let truth =
            Tensor::from_data(TensorData::new(vec![0.0f32, 0.0, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0], [2, 1, 1, 4]), &d);
        let batch = Batch {
            input: one.input,
            ground_truth: truth,
            ground_truth_valid: Tensor::ones([2, 1, 1], &d),
            predicted: Tensor::ones([2, 1], &d),
            hidden: Tensor::zeros([2, 1, 1], &d),
        };
        let loss = nll(LossFormulation::Joint);
        let alone = loss.forward_paired(&output, &batch, Some(&[0, 1]), None).regression.into_scalar::<f32>();
        let plain = loss.forward(&output, &batch).regression.into_scalar::<f32>();
        assert!((alone - plain).abs() < 1e-5, "partners of themselves are the plain loss");
        let paired = loss.forward_paired(&output, &batch, Some(&[1, 0]), None).regression.into_scalar::<f32>();
        // Alone both are exact; paired, one sample is 10 m off: the Laplace NLL of 10 m at scale
        // softplus(0) + 0.01 is 10 / 0.703 ≈ 14.2 more, averaged over the two samples.
        let s = std::f32::consts::LN_2 + MIN_SCALE as f32;
        assert!((paired - alone - 0.5 * 10.0 / s).abs() < 1e-2, "paired {paired}, alone {alone}");
    }
}
