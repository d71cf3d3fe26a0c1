//! The Transformer layer of the paper's Table `table:transformer`: pre-layer-norm, affine
//! Q/K/V projections with `H` heads, a learned rescale of the queries, an output projection, a
//! feed-forward block of width `k·D`, one skip connection to the layer input and a final layer
//! norm. With `D = 256, H = 4, k = 4` it has exactly 789,824 parameters.
//!
//! Attention is padding-aware: a key whose mask is 0 gets attention weight exactly 0, and a query
//! with no valid key at all attends to nothing (its attention output is the projection bias).

use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

#[cfg(feature = "autodiff")]
use super::attention_softmax::softmax_last;

/// Softmax over the scores' last axis (with the `autodiff` feature: [`super::attention_softmax`]).
#[cfg(not(feature = "autodiff"))]
fn softmax_last(scores: Tensor<4>) -> Tensor<4> {
    burn::tensor::activation::softmax(scores, 3)
}

/// Score given to masked keys before the softmax; finite so that an all-masked row stays finite.
const MASKED_SCORE: f32 = -1.0e9;

/// `linear` applied to the rows of `x` (`[..., d_in]` → `[..., d_out]`) as one
/// `[rows, d_in] @ [d_in, d_out]` product: the leading axes are folded into the rows first.
/// burn's own `Linear` keeps a `[batch, length, d]` input batched when `length` is short (its
/// matmul policy is tuned for GPU tiles), which on the CPU backend is one small gemm call per
/// batch element, forward and backward: for the time attention's `[batch · agents, time, d]`
/// that is hundreds of 20-row products where one would do.
pub(crate) fn linear_rows<const D: usize>(linear: &Linear, x: Tensor<D>) -> Tensor<D> {
    let mut dims = x.dims();
    let d_in = dims[D - 1];
    let rows = dims[..D - 1].iter().product::<usize>();
    let y = linear.forward(x.reshape([rows, d_in]));
    dims[D - 1] = y.dims()[1];
    y.reshape(dims)
}

/// Configuration of a [`TransformerLayer`].
#[derive(Config, Debug)]
pub struct TransformerLayerConfig {
    /// Feature dimension `D`.
    pub d_model: usize,
    /// Number of attention heads `H`; must divide `D`.
    pub num_heads: usize,
    /// Feed-forward width multiplier `k` (hidden width `k·D`).
    #[config(default = 4)]
    pub ff_multiplier: usize,
}

/// Table `table:transformer`: `X = LN(Xo)`, `K, V, Qo = affine(X)`, `Q = Qo ⊙ s`,
/// `Y1 = softmax(Q Kᵀ) V`, `Y2 = affine(Y1)`, `F1 = relu(affine(Y2))`, `F2 = affine(F1)`,
/// `S = F2 + Xo`, `Z = LN(S)`.
#[derive(Module, Debug)]
pub struct TransformerLayer {
    /// `X`: the pre layer norm.
    pub input_norm: LayerNorm,
    /// `K`: key projection `[D, H·D/H] + [H·D/H]`.
    pub key: Linear,
    /// `V`: value projection.
    pub value: Linear,
    /// `Qo`: query projection.
    pub query: Linear,
    /// `Q`: learned per-channel query rescale `[D/H]`, shared by all heads.
    pub query_scale: Param<Tensor<1>>,
    /// `Y2`: output projection.
    pub output: Linear,
    /// `F1`: first feed-forward layer `[D, kD]`.
    pub ff_hidden: Linear,
    /// `F2`: second feed-forward layer `[kD, D]`.
    pub ff_output: Linear,
    /// `Z`: the post layer norm.
    pub output_norm: LayerNorm,
    /// Number of heads `H`.
    pub num_heads: usize,
}

impl TransformerLayerConfig {
    /// Builds the layer; the query rescale starts at `1/√(D/H)`, the usual dot-product scaling.
    pub fn init(&self, device: &Device) -> TransformerLayer {
        let d = self.d_model;
        let heads = self.num_heads.max(1);
        let head_dim = (d / heads).max(1);
        let linear = |i: usize, o: usize| LinearConfig::new(i, o).init(device);
        let scale = Tensor::<1>::ones([head_dim], device).mul_scalar(1.0 / (head_dim as f64).sqrt());
        TransformerLayer {
            input_norm: LayerNormConfig::new(d).init(device),
            key: linear(d, head_dim * heads),
            value: linear(d, head_dim * heads),
            query: linear(d, head_dim * heads),
            query_scale: Param::from_tensor(scale),
            output: linear(head_dim * heads, d),
            ff_hidden: linear(d, self.ff_multiplier * d),
            ff_output: linear(self.ff_multiplier * d, d),
            output_norm: LayerNormConfig::new(d).init(device),
            num_heads: heads,
        }
    }
}

/// The input of a [`TransformerLayer`], as burn's `MhaInput`: the queries `x`, the keys and
/// values (`x` itself for self-attention, a `context` that is not updated for cross-attention)
/// and the padding mask over the keys.
///
/// # Shapes
/// - `x`: `[batch, length, d_model]`
/// - `context`: `[batch, context_length, d_model]` (cross-attention only)
/// - `key_mask`: `[batch, length]` for self-attention, `[batch, context_length]` for
///   cross-attention; 1 for a valid key, 0 for padding
#[derive(Debug, Clone)]
pub struct LayerInput {
    pub x: Tensor<3>,
    pub context: Option<Tensor<3>>,
    pub key_mask: Tensor<2>,
}

impl LayerInput {
    /// Self-attention over the second axis of `x`.
    pub fn self_attention(x: Tensor<3>, key_mask: Tensor<2>) -> LayerInput {
        LayerInput { x, context: None, key_mask }
    }

    /// Cross-attention: queries from `x`, keys and values from `context`.
    pub fn cross_attention(x: Tensor<3>, context: Tensor<3>, context_mask: Tensor<2>) -> LayerInput {
        LayerInput { x, context: Some(context), key_mask: context_mask }
    }
}

impl TransformerLayer {
    /// Self- or cross-attention ([`LayerInput`]), then the feed-forward block; output
    /// `[batch, length, d_model]`.
    pub fn forward(&self, input: LayerInput) -> Tensor<3> {
        let LayerInput { x, context, key_mask } = input;
        let normed = self.input_norm.forward(x.clone());
        match context {
            None => self.attend(x, normed.clone(), normed, key_mask),
            Some(context) => self.attend(x, normed, context, key_mask),
        }
    }

    fn attend(&self, residual: Tensor<3>, queries: Tensor<3>, context: Tensor<3>, mask: Tensor<2>) -> Tensor<3> {
        let [batch, length, _] = queries.dims();
        let [_, context_length, _] = context.dims();
        let heads = self.num_heads;
        let head_dim = self.query_scale.dims()[0];
        let split = |t: Tensor<3>, l: usize| t.reshape([batch, l, heads, head_dim]).swap_dims(1, 2);
        let scale = self.query_scale.val().reshape([1, 1, 1, head_dim]);
        let q = split(linear_rows(&self.query, queries), length).mul(scale);
        let k = split(linear_rows(&self.key, context.clone()), context_length);
        let v = split(linear_rows(&self.value, context), context_length);
        // A masked key's score is pushed to MASKED_SCORE by an added bias (0 or MASKED_SCORE,
        // broadcast over heads and queries), so its weight is exactly 0 whenever the row has a
        // valid key; a row with none (no valid key in this batch element) is zeroed after the
        // product with V, on `[batch, heads, length, head_dim]` rather than on the scores.
        let bias = mask.clone().sub_scalar(1.0).mul_scalar(-MASKED_SCORE).reshape([batch, 1, 1, context_length]);
        let any_key = mask.max_dim(1).reshape([batch, 1, 1, 1]);
        let scores = q.matmul(k.swap_dims(2, 3)).add(bias);
        let weights = softmax_last(scores);
        let attended = weights.matmul(v).mul(any_key).swap_dims(1, 2).reshape([batch, length, heads * head_dim]);
        let y2 = linear_rows(&self.output, attended);
        let f1 = relu(linear_rows(&self.ff_hidden, y2));
        let f2 = linear_rows(&self.ff_output, f1);
        self.output_norm.forward(f2.add(residual))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Distribution, TensorData};

    fn device() -> Device {
        Device::flex()
    }

    #[test]
    fn paper_layer_has_789824_parameters() {
        let layer = TransformerLayerConfig::new(256, 4).init(&device());
        assert_eq!(layer.num_params(), 789_824);
    }

    #[test]
    fn forward_shapes() {
        let d = device();
        let layer = TransformerLayerConfig::new(16, 4).init(&d);
        let x = Tensor::<3>::random([2, 5, 16], Distribution::Normal(0.0, 1.0), &d);
        let ctx = Tensor::<3>::random([2, 7, 16], Distribution::Normal(0.0, 1.0), &d);
        assert_eq!(layer.forward(LayerInput::self_attention(x.clone(), Tensor::ones([2, 5], &d))).dims(), [2, 5, 16]);
        assert_eq!(layer.forward(LayerInput::cross_attention(x, ctx, Tensor::ones([2, 7], &d))).dims(), [2, 5, 16]);
    }

    #[test]
    fn masked_keys_are_ignored() {
        let d = device();
        let layer = TransformerLayerConfig::new(16, 4).init(&d);
        let x = Tensor::<3>::random([1, 4, 16], Distribution::Normal(0.0, 1.0), &d);
        let ctx = Tensor::<3>::random([1, 3, 16], Distribution::Normal(0.0, 1.0), &d);
        let junk = Tensor::<3>::random([1, 2, 16], Distribution::Normal(5.0, 3.0), &d);
        let padded = Tensor::cat(vec![ctx.clone(), junk], 1);
        let mask = Tensor::<2>::from_data(TensorData::new(vec![1.0f32, 1.0, 1.0, 0.0, 0.0], [1, 5]), &d);
        let a = layer.forward(LayerInput::cross_attention(x.clone(), ctx, Tensor::ones([1, 3], &d)));
        let b = layer.forward(LayerInput::cross_attention(x, padded, mask));
        let diff = a.sub(b).abs().max().into_scalar::<f32>();
        assert!(diff < 1e-5, "padding changed the output by {diff}");
    }

    #[test]
    fn all_masked_context_is_finite() {
        let d = device();
        let layer = TransformerLayerConfig::new(8, 2).init(&d);
        let x = Tensor::<3>::random([1, 3, 8], Distribution::Normal(0.0, 1.0), &d);
        let out =
            layer.forward(LayerInput::cross_attention(x, Tensor::zeros([1, 2, 8], &d), Tensor::zeros([1, 2], &d)));
        let values = out.into_data().try_to_vec::<f32>().unwrap_or_default();
        assert!(!values.is_empty() && values.iter().all(|v| v.is_finite()));
    }
}
