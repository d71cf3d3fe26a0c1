//! The decoder of Table `table:architecture` (layers R–Z2): tile the encoding `F` times (R),
//! append a one-hot future id (S), a small MLP back to `D` (T), two factorized pairs (U–X), a
//! layer norm (Y), the score head Z1 (MLP + BN → one logit) and the trajectory head Z2 (7 values:
//! x, y, z, their three Laplace scales, heading).

use crate::nn::batch_norm::{MaskedBatchNorm, MaskedBatchNormConfig};
use crate::nn::factorized_attention::{FactorizedAttention, FactorizedAttentionConfig};
use crate::nn::transformer_layer::{TransformerLayerConfig, linear_rows};
use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};

/// Number of values Z2 predicts per agent-step.
pub const TRAJECTORY_OUTPUTS: usize = 7;

/// Configuration of the [`Decoder`].
#[derive(Config, Debug)]
pub struct DecoderConfig {
    /// The Transformer layer of U–X.
    pub layer: TransformerLayerConfig,
    /// Number of futures `F`.
    pub num_futures: usize,
    /// Replace each factorized pair by one flat attention over agents × time.
    #[config(default = false)]
    pub flat_attention: bool,
    /// Add each agent's anchor to its predicted positions. Default: false (the paper).
    #[config(default = false)]
    pub anchored: bool,
    /// Layer T also reads every future's anchor at every step and the others' anchors seen from
    /// it ([`ANCHOR_INPUT_FEATURES`] values, [`crate::nn::anchor_inputs`]), through
    /// [`Decoder::anchor_input`]. Default: false (the paper's T reads the encoding and the future
    /// id only).
    #[config(default = false)]
    pub anchor_inputs: bool,
}

pub use crate::nn::anchor_inputs::ANCHOR_INPUT_FEATURES;
use crate::nn::anchor_inputs::{anchor_features, anchor_input_layer};

/// What the decoder produces.
#[derive(Debug, Clone)]
pub struct DecoderOutput {
    /// Z2 for the real agents and steps: `[batch, futures, agents, time, 7]`.
    pub trajectories: Tensor<5>,
    /// Z1 of the artificial time step of every agent, the artificial agent last:
    /// `[batch, futures, agents + 1]`.
    pub score_logits: Tensor<3>,
}

/// Z1: `Linear(D → D) → BN → ReLU → Linear(D → 1)`.
#[derive(Module, Debug)]
pub struct ScoreHead {
    /// Hidden layer.
    pub hidden: Linear,
    /// Padding-aware batch norm.
    pub norm: MaskedBatchNorm,
    /// The logit.
    pub output: Linear,
}

/// Layers T–Z2 (R and S have no parameters).
#[derive(Module, Debug)]
pub struct Decoder {
    /// T: `Linear(D + F → D)` with ReLU.
    pub future_mlp: Linear,
    /// U, V.
    pub pair_uv: FactorizedAttention,
    /// W, X.
    pub pair_wx: FactorizedAttention,
    /// Y.
    pub norm: LayerNorm,
    /// Z1.
    pub score_head: ScoreHead,
    /// Z2.
    pub trajectory_head: Linear,
    /// T's weights for the anchor inputs ([`DecoderConfig::anchor_inputs`]):
    /// `Linear(ANCHOR_INPUT_FEATURES → D)` without bias, added before T's ReLU; zero at
    /// initialisation, so a decoder with it computes what the decoder without it does until
    /// training moves it ([`Decoder::with_anchor_inputs`] gives a trained decoder new ones).
    pub anchor_input: Option<Linear>,
    /// `F`.
    pub num_futures: usize,
    /// See [`DecoderConfig::anchored`].
    pub anchored: bool,
}

impl DecoderConfig {
    /// Builds the decoder.
    pub fn init(&self, device: &Device) -> Decoder {
        let d = self.layer.d_model;
        let f = self.num_futures.max(1);
        let pair = || FactorizedAttentionConfig::new(self.layer.clone()).with_flat(self.flat_attention).init(device);
        Decoder {
            future_mlp: LinearConfig::new(d + f, d).init(device),
            pair_uv: pair(),
            pair_wx: pair(),
            norm: LayerNormConfig::new(d).init(device),
            score_head: ScoreHead {
                hidden: LinearConfig::new(d, d).init(device),
                norm: MaskedBatchNormConfig::new(d).init(device),
                output: LinearConfig::new(d, 1).init(device),
            },
            trajectory_head: self.trajectory_head(device),
            anchor_input: self.anchor_inputs.then(|| anchor_input_layer(d, 0.0, device)),
            num_futures: f,
            anchored: self.anchored,
        }
    }
}

/// Z2's weights and bias with the position outputs (0..3) zeroed and the rest kept.
fn zero_positions(head: &Linear) -> Linear {
    zero_outputs(head, 0..3)
}

/// Z2's weights and bias with the outputs `zeroed` zeroed and the rest kept.
fn zero_outputs(head: &Linear, zeroed: std::ops::Range<usize>) -> Linear {
    let device = head.weight.val().device();
    let keep: Vec<f32> = (0..TRAJECTORY_OUTPUTS).map(|k| if zeroed.contains(&k) { 0.0 } else { 1.0 }).collect();
    let keep = Tensor::<1>::from_data(TensorData::new(keep, [TRAJECTORY_OUTPUTS]), &device);
    let mut head = head.clone();
    head.weight = Param::from_tensor(head.weight.val().mul(keep.clone().reshape([1, TRAJECTORY_OUTPUTS])).detach());
    head.bias = head.bias.map(|b| Param::from_tensor(b.val().mul(keep).detach()));
    head
}

impl DecoderConfig {
    /// Z2, Glorot-initialised; anchored, its position outputs (weights and bias) start at zero,
    /// so that every future starts on its anchor instead of metres of noise scaled by the gap
    /// (measured: the first 100 steps' regression loss 104 against 651 with Glorot).
    fn trajectory_head(&self, device: &Device) -> Linear {
        let head = LinearConfig::new(self.layer.d_model, TRAJECTORY_OUTPUTS).init(device);
        if self.anchored { zero_positions(&head) } else { head }
    }
}

impl Decoder {
    /// The decoder with Z2's position outputs zeroed (see
    /// [`crate::SceneTransformer::anchors_alone`]).
    pub fn without_position_outputs(&self) -> Decoder {
        Decoder { trajectory_head: zero_positions(&self.trajectory_head), ..self.clone() }
    }

    /// The decoder with Z2's three scale outputs (weights and bias) zeroed: every Laplace scale
    /// then starts at `softplus(0) + MIN_SCALE` ≈ 0.70 m, whatever the weights were trained
    /// with (see `training::TrainingConfig::reset_scale_outputs`); positions and heading kept.
    pub fn with_scale_outputs_reset(&self) -> Decoder {
        Decoder { trajectory_head: zero_outputs(&self.trajectory_head, 3..6), ..self.clone() }
    }

    /// The decoder with T reading the anchors too ([`DecoderConfig::anchor_inputs`]), with new
    /// weights: burn's default initialisation of `Linear(ANCHOR_INPUT_FEATURES → D)` scaled by
    /// `scale`. At 0 they are zero and the predictions stay the same until training moves them;
    /// otherwise a trained decoder's predictions move, by about `scale` of a fresh layer's effect.
    pub fn with_anchor_inputs(&self, scale: f64, device: &Device) -> Decoder {
        let d = self.future_mlp.weight.val().dims()[1];
        Decoder { anchor_input: Some(anchor_input_layer(d, scale, device)), ..self.clone() }
    }

    /// An anchored decoder's trajectories: Z2's position outputs read as longitudinal, lateral
    /// and vertical offsets in the frame of future `k`'s anchor heading and scaled by the gap
    /// (seconds to the agent's nearest visible step: a visible step's output is its input, a
    /// goal's the goal), plus future `k`'s anchor; Z2's heading output plus the anchor heading;
    /// the scales as Z2 gives them.
    ///
    /// # Shapes
    /// - `trajectories`: `[batch, futures, agents, time, 7]`
    /// - `anchors`: `[batch, futures, agents, time, 5]` ([`crate::nn::encoder::ANCHOR_CHANNELS`]), or
    ///   `[batch, 1, agents, time, 5]`: one anchor for every future
    /// - output: `[batch, futures, agents, time, 7]`
    pub fn anchor_trajectories(&self, trajectories: Tensor<5>, anchors: Tensor<5>) -> Tensor<5> {
        let [b, f, a, t, _] = trajectories.dims();
        let channels = anchors.dims()[4];
        let anchors = anchors.expand([b, f, a, t, channels]);
        let channel = |range: std::ops::Range<usize>| anchors.clone().slice([0..b, 0..f, 0..a, 0..t, range]);
        let (anchor, heading, gap) = (channel(0..3), channel(3..4), channel(4..5));
        let raw = |k: usize| trajectories.clone().slice([0..b, 0..f, 0..a, 0..t, k..k + 1]).mul(gap.clone());
        let (lon, lat, up) = (raw(0), raw(1), raw(2));
        let (sin, cos) = (heading.clone().sin(), heading.clone().cos());
        let dx = lon.clone().mul(cos.clone()).sub(lat.clone().mul(sin.clone()));
        let dy = lon.mul(sin).add(lat.mul(cos));
        let offsets = Tensor::cat(vec![dx, dy, up], 4);
        let scales = trajectories.clone().slice([0..b, 0..f, 0..a, 0..t, 3..6]);
        let yaw = trajectories.slice([0..b, 0..f, 0..a, 0..t, 6..7]).add(heading);
        Tensor::cat(vec![offsets.add(anchor), scales, yaw], 4)
    }

    /// Decodes `F` futures; `anchors` are read by T when the decoder has
    /// [`Decoder::anchor_input`] (and ignored otherwise).
    ///
    /// # Shapes
    /// - `features`: `[batch, agents + 1, time + 1, d_model]` (artificial agent and step last)
    /// - `agent_mask`: `[batch, agents + 1]`
    /// - `anchors`: `[batch, futures or 1, agents, time, 5]`
    /// - output: see [`DecoderOutput`]
    pub fn forward(&self, features: Tensor<4>, agent_mask: Tensor<2>, anchors: Tensor<5>) -> DecoderOutput {
        let [b, a1, t1, d] = features.dims();
        let f = self.num_futures;
        // T on [features, one-hot future k] is W_x·features + (row k of W_e + bias): the product
        // with the features does not depend on the future, so it runs once, not F times.
        let weight = self.future_mlp.weight.val();
        let shared = features.reshape([b * a1 * t1, d]).matmul(weight.clone().slice([0..d, 0..d]));
        let mut per_future = weight.slice([d..d + f, 0..d]);
        if let Some(bias) = &self.future_mlp.bias {
            per_future = per_future.add(bias.val().reshape([1, d]));
        }
        let mut x = shared.reshape([b, 1, a1, t1, d]).add(per_future.reshape([1, f, 1, 1, d]));
        if let Some(anchor_input) = &self.anchor_input {
            let values =
                anchor_features(anchors, agent_mask.clone(), f, t1).reshape([b * f * a1 * t1, ANCHOR_INPUT_FEATURES]);
            x = x.add(values.matmul(anchor_input.weight.val()).reshape([b, f, a1, t1, d]));
        }
        let x = relu(x).reshape([b * f, a1, t1, d]);
        let mask = agent_mask.reshape([b, 1, a1]).expand([b, f, a1]).reshape([b * f, a1]);
        let x = self.pair_uv.forward(x, mask.clone());
        let x = self.pair_wx.forward(x, mask.clone());
        let x = self.norm.forward(x);

        let trajectories = linear_rows(&self.trajectory_head, x.clone().slice([0..b * f, 0..a1 - 1, 0..t1 - 1, 0..d]))
            .reshape([b, f, a1 - 1, t1 - 1, TRAJECTORY_OUTPUTS]);
        let summary = x.slice([0..b * f, 0..a1, t1 - 1..t1, 0..d]).reshape([b * f * a1, d]);
        let head = &self.score_head;
        let hidden = head.norm.forward(head.hidden.forward(summary), mask.reshape([b * f * a1, 1]));
        let score_logits = head.output.forward(relu(hidden)).reshape([b, f, a1]);
        DecoderOutput { trajectories, score_logits }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    /// Zero anchors for `agents` agents and `steps` steps (one for every future).
    fn no_anchors(batch: usize, agents: usize, steps: usize, d: &Device) -> Tensor<5> {
        Tensor::zeros([batch, 1, agents, steps, 5], d)
    }

    #[test]
    fn drawn_anchor_inputs_are_trainable_parameters() {
        // On an autodiff device, as `train --anchor-input-init-scale` draws them.
        let d = Device::flex().autodiff();
        let decoder = DecoderConfig::new(TransformerLayerConfig::new(8, 2), 2)
            .with_anchored(true)
            .init(&d)
            .with_anchor_inputs(0.3, &d);
        let w = decoder.anchor_input.as_ref().expect("anchor inputs").weight.val();
        let largest = w.clone().abs().max().into_scalar::<f32>();
        assert!(largest > 0.0 && largest < 0.3, "drawn × 0.3: {largest}");
        let x = Tensor::<4>::random([1, 4, 5, 8], Distribution::Normal(0.0, 1.0), &d);
        let anchors = Tensor::<5>::random([1, 2, 3, 4, 5], Distribution::Normal(0.0, 20.0), &d);
        let out = decoder.forward(x, Tensor::ones([1, 4], &d), anchors);
        let grads = out.trajectories.sum().backward();
        let g = w.grad(&grads).expect("a gradient for the anchor inputs");
        assert!(g.abs().max().into_scalar::<f32>() > 0.0);
    }

    #[test]
    fn anchor_inputs_start_at_zero_and_then_let_an_agent_read_the_others_anchors() {
        let d = Device::flex();
        let config = DecoderConfig::new(TransformerLayerConfig::new(8, 2), 2).with_anchored(true);
        let plain = config.init(&d);
        let x = Tensor::<4>::random([1, 4, 5, 8], Distribution::Normal(0.0, 1.0), &d);
        let mask = Tensor::<2>::ones([1, 4], &d);
        let anchors = Tensor::<5>::random([1, 2, 3, 4, 5], Distribution::Normal(0.0, 20.0), &d);
        let raw = |dec: &Decoder, anchors: &Tensor<5>| dec.forward(x.clone(), mask.clone(), anchors.clone());
        // Added to a trained decoder, or built fresh, they change nothing until trained.
        let added = plain.with_anchor_inputs(0.0, &d);
        assert_eq!(added.anchor_input.as_ref().map(|l| l.weight.val().dims()), Some([ANCHOR_INPUT_FEATURES, 8]));
        let gap = |a: DecoderOutput, b: DecoderOutput| {
            let t = a.trajectories.sub(b.trajectories).abs().max().into_scalar::<f32>();
            t.max(a.score_logits.sub(b.score_logits).abs().max().into_scalar::<f32>())
        };
        assert!(gap(raw(&plain, &anchors), raw(&added, &anchors)) < 1e-6);
        // Trained (weights not zero): moving agent 2's anchor changes agent 0's outputs —
        // through the agent attention of U–X, what the inputs are for.
        let mut trained = added.clone();
        let w = trained.anchor_input.as_ref().unwrap().weight.val();
        trained.anchor_input.as_mut().unwrap().weight =
            Param::from_tensor(Tensor::random(w.dims(), Distribution::Normal(0.0, 1.0), &d));
        let moved = anchors.clone().slice_assign(
            [0..1, 0..2, 2..3, 0..4, 0..2],
            Tensor::random([1, 2, 1, 4, 2], Distribution::Normal(0.0, 20.0), &d),
        );
        let agent0 = |o: DecoderOutput| o.trajectories.slice([0..1, 0..2, 0..1, 0..4, 0..7]);
        let change = agent0(raw(&trained, &anchors)).sub(agent0(raw(&trained, &moved))).abs().max();
        assert!(change.into_scalar::<f32>() > 1e-4, "agent 0 does not see agent 2's anchor");
        // Without them, the anchors are not read at all.
        assert!(gap(raw(&plain, &anchors), raw(&plain, &moved)) < 1e-7);
    }

    #[test]
    fn offsets_turn_with_each_futures_anchor_heading_and_scale_with_the_gap() {
        let d = Device::flex();
        let decoder = DecoderConfig::new(TransformerLayerConfig::new(8, 2), 2).with_anchored(true).init(&d);
        // One agent, one step 1.5 s from its nearest visible step. Future 0's anchor is (10, 4, 1)
        // heading north, future 1's (3, 2, 1) heading east; Z2 gives a longitudinal 1 and a
        // lateral 2 (→ 1.5 m ahead, 3 m left), scales 0.3 … 0.5 and heading 0.1.
        let half_pi = std::f32::consts::FRAC_PI_2;
        let anchors = vec![10.0f32, 4.0, 1.0, half_pi, 1.5, 3.0, 2.0, 1.0, 0.0, 1.5];
        let anchors = Tensor::<5>::from_data(TensorData::new(anchors, [1, 2, 1, 1, 5]), &d);
        let raw: Vec<f32> = (0..2).flat_map(|_| [1.0f32, 2.0, 0.0, 0.3, 0.4, 0.5, 0.1]).collect();
        let raw = Tensor::<5>::from_data(TensorData::new(raw, [1, 2, 1, 1, 7]), &d);
        let out = decoder.anchor_trajectories(raw.clone(), anchors).into_data().try_to_vec::<f32>().expect("f32");
        let expected = [([7.0, 5.5, 1.0], half_pi + 0.1), ([4.5, 5.0, 1.0], 0.1)];
        for (k, (want, yaw)) in expected.iter().enumerate() {
            let row = &out[k * TRAJECTORY_OUTPUTS..(k + 1) * TRAJECTORY_OUTPUTS];
            for (got, want) in row[..3].iter().zip(want) {
                assert!((got - want).abs() < 1e-5, "future {k}: {row:?}");
            }
            assert_eq!(&row[3..6], &[0.3, 0.4, 0.5], "future {k}");
            assert!((row[6] - yaw).abs() < 1e-6, "future {k}: {row:?}");
        }
        // One anchor for every future: both futures read it.
        let shared = Tensor::<5>::from_data(TensorData::new(vec![3.0f32, 2.0, 1.0, 0.0, 1.5], [1, 1, 1, 1, 5]), &d);
        let out = decoder.anchor_trajectories(raw, shared).into_data().try_to_vec::<f32>().expect("f32");
        assert!((out[TRAJECTORY_OUTPUTS] - 4.5).abs() < 1e-5 && (out[0] - 4.5).abs() < 1e-5, "{out:?}");
    }

    #[test]
    fn reset_scale_outputs_are_zero_and_nothing_else_moves() {
        let d = Device::default();
        // Unanchored: every output Glorot-initialised, so that kept positions are not trivially 0.
        let decoder = DecoderConfig::new(TransformerLayerConfig::new(8, 2), 2).init(&d);
        let features = Tensor::<4>::random([1, 3, 4, 8], Distribution::Normal(0.0, 1.0), &d);
        let mask = Tensor::<2>::ones([1, 3], &d);
        let out = |dec: &Decoder| dec.forward(features.clone(), mask.clone(), no_anchors(1, 2, 3, &d)).trajectories;
        let (before, after) = (out(&decoder), out(&decoder.with_scale_outputs_reset()));
        let channels = |t: Tensor<5>, r: std::ops::Range<usize>| t.slice([0..1, 0..2, 0..2, 0..3, r]);
        assert!(channels(before.clone(), 3..6).abs().max().into_scalar::<f32>() > 1e-3);
        assert!(channels(after.clone(), 3..6).abs().max().into_scalar::<f32>() < 1e-9);
        for kept in [0..3, 6..7] {
            let moved = channels(before.clone(), kept.clone()).sub(channels(after.clone(), kept)).abs().max();
            assert!(moved.into_scalar::<f32>() < 1e-7);
        }
    }

    #[test]
    fn without_its_position_outputs_an_anchored_decoder_predicts_its_anchors() {
        let d = Device::flex();
        let decoder = DecoderConfig::new(TransformerLayerConfig::new(8, 2), 2).with_anchored(true).init(&d);
        // Trained: the position outputs are no longer zero.
        let mut trained = decoder.clone();
        let w = trained.trajectory_head.weight.val();
        trained.trajectory_head.weight =
            Param::from_tensor(w.clone().add(Tensor::random(w.dims(), Distribution::Normal(0.0, 1.0), &d)));
        let x = Tensor::<4>::random([1, 3, 4, 8], Distribution::Normal(0.0, 1.0), &d);
        let anchors = Tensor::<5>::random([1, 2, 2, 3, 5], Distribution::Normal(0.0, 3.0), &d).abs();
        let positions = |decoder: &Decoder| {
            let out = decoder.forward(x.clone(), Tensor::ones([1, 3], &d), anchors.clone());
            decoder.anchor_trajectories(out.trajectories, anchors.clone()).slice([0..1, 0..2, 0..2, 0..3, 0..3])
        };
        let on_anchors = |t: Tensor<5>| t.sub(anchors.clone().slice([0..1, 0..2, 0..2, 0..3, 0..3])).abs().max();
        assert!(on_anchors(positions(&trained)).into_scalar::<f32>() > 1e-3);
        let alone = trained.without_position_outputs();
        assert!(on_anchors(positions(&alone)).into_scalar::<f32>() < 1e-6);
        // Scores and the other outputs stay as trained.
        let scores =
            |decoder: &Decoder| decoder.forward(x.clone(), Tensor::ones([1, 3], &d), anchors.clone()).score_logits;
        assert!(scores(&trained).sub(scores(&alone)).abs().max().into_scalar::<f32>() < 1e-6);
    }

    #[test]
    fn output_shapes() {
        let d = Device::flex();
        let decoder = DecoderConfig::new(TransformerLayerConfig::new(8, 2), 3).init(&d);
        let x = Tensor::<4>::random([2, 4, 5, 8], Distribution::Normal(0.0, 1.0), &d);
        let out = decoder.forward(x, Tensor::ones([2, 4], &d), no_anchors(2, 3, 4, &d));
        assert_eq!(out.trajectories.dims(), [2, 3, 3, 4, TRAJECTORY_OUTPUTS]);
        assert_eq!(out.score_logits.dims(), [2, 3, 4]);
    }

    #[test]
    fn futures_differ_only_through_the_one_hot() {
        let d = Device::flex();
        let mut decoder = DecoderConfig::new(TransformerLayerConfig::new(8, 2), 3).init(&d);
        let x = Tensor::<4>::random([1, 3, 4, 8], Distribution::Normal(0.0, 1.0), &d);
        let mask = Tensor::ones([1, 3], &d);
        let differs = |decoder: &Decoder| {
            let t = decoder.forward(x.clone(), mask.clone(), no_anchors(1, 2, 3, &d)).trajectories;
            let first = t.clone().slice([0..1, 0..1, 0..2, 0..3, 0..7]);
            t.slice([0..1, 1..2, 0..2, 0..3, 0..7]).sub(first).abs().max().into_scalar::<f32>()
        };
        assert!(differs(&decoder) > 1e-4);
        // Zero the weights that read the one-hot future id: every future becomes the same.
        let w = decoder.future_mlp.weight.val();
        let [rows, cols] = w.dims();
        let keep = Tensor::<2>::ones([rows - 3, cols], &d);
        let zero = Tensor::<2>::zeros([3, cols], &d);
        decoder.future_mlp.weight = Param::from_tensor(w.mul(Tensor::cat(vec![keep, zero], 0)));
        assert!(differs(&decoder) < 1e-6);
    }
}
