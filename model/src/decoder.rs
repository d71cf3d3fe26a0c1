//! The decoder of Table `table:architecture` (layers R–Z2): tile the encoding `F` times (R),
//! append a one-hot future id (S), a small MLP back to `D` (T), two factorized pairs (U–X), a
//! layer norm (Y), the score head Z1 (MLP + BN → one logit) and the trajectory head Z2 (7 values:
//! x, y, z, their three Laplace scales, heading).

use crate::batch_norm::{MaskedBatchNorm, MaskedBatchNormConfig};
use crate::factorized_attention::{FactorizedAttention, FactorizedAttentionConfig};
use crate::transformer_layer::TransformerLayerConfig;
use burn::config::Config;
use burn::module::Module;
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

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
}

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
            trajectory_head: LinearConfig::new(d, TRAJECTORY_OUTPUTS).init(device),
            num_futures: f,
            anchored: self.anchored,
        }
    }
}

impl Decoder {
    /// Decodes `F` futures.
    ///
    /// # Shapes
    /// - `features`: `[batch, agents + 1, time + 1, d_model]` (artificial agent and step last)
    /// - `agent_mask`: `[batch, agents + 1]`
    /// - output: see [`DecoderOutput`]
    pub fn forward(&self, features: Tensor<4>, agent_mask: Tensor<2>) -> DecoderOutput {
        let [b, a1, t1, d] = features.dims();
        let f = self.num_futures;
        let device = features.device();
        let tiled = features.reshape([b, 1, a1, t1, d]).expand([b, f, a1, t1, d]);
        let one_hot = Tensor::<2>::eye(f, &device).reshape([1, f, 1, 1, f]).expand([b, f, a1, t1, f]);
        let x = Tensor::cat(vec![tiled, one_hot], 4).reshape([b * f * a1 * t1, d + f]);
        let x = relu(self.future_mlp.forward(x)).reshape([b * f, a1, t1, d]);
        let mask = agent_mask.reshape([b, 1, a1]).expand([b, f, a1]).reshape([b * f, a1]);
        let x = self.pair_uv.forward(x, mask.clone());
        let x = self.pair_wx.forward(x, mask.clone());
        let x = self.norm.forward(x);

        let trajectories = self
            .trajectory_head
            .forward(x.clone().slice([0..b * f, 0..a1 - 1, 0..t1 - 1, 0..d]))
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
    use burn::module::Param;
    use burn::tensor::Distribution;

    #[test]
    fn output_shapes() {
        let d = Device::flex();
        let decoder = DecoderConfig::new(TransformerLayerConfig::new(8, 2), 3).init(&d);
        let x = Tensor::<4>::random([2, 4, 5, 8], Distribution::Normal(0.0, 1.0), &d);
        let out = decoder.forward(x, Tensor::ones([2, 4], &d));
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
            let t = decoder.forward(x.clone(), mask.clone()).trajectories;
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
