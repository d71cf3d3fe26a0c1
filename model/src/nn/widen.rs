//! Net2WiderNet (Chen, Goodfellow & Shlens, ICLR 2016) for the Scene Transformer: a model of
//! width `2·D` with `2·H` heads of the same size that computes **exactly** the function of a
//! trained model of width `D`, so that a larger model starts where the trained one stands and
//! spends its training on what the narrow one could not fit. Ours, not the paper's.
//!
//! Every `D`-wide vector `x` of the narrow model becomes `[x, x]` in the wide one:
//! - a layer that writes a `D`-wide vector (a linear layer's output columns and bias, layer and
//!   batch norm scales, shifts and running statistics) writes it twice;
//! - a linear layer that reads one reads each pair of copies with weights that sum to the narrow
//!   weight, `W·(1 + r)/2` and `W·(1 − r)/2` with `r` drawn uniformly from `[−split, split]`: the
//!   output is the narrow one for any `r`, and the two copies get different gradients, so that
//!   training makes them different units (equal halves would keep them equal forever);
//! - head `h + H` is a copy of head `h` (its queries, keys and values are the copies' halves of
//!   the `[x, x]` layout, `D/H` channels each), so the learned query rescale, shared by all heads,
//!   stays as it is; the attention output reads both heads' copies as above;
//! - a layer norm or batch norm of `[x, x]` has the statistics of `x`;
//! - the inputs (layers A–C's features) and outputs (Z1's score, Z2's trajectory) keep their
//!   widths; T reads `[x, x]` and the one-hot future, whose rows are kept.

use crate::config::ModelConfig;
use crate::nn::batch_norm::MaskedBatchNorm;
use crate::nn::cross_attention::CrossAttention;
use crate::nn::decoder::Decoder;
use crate::nn::embedding_mlp::EmbeddingMlp;
use crate::nn::encoder::Encoder;
use crate::nn::factorized_attention::FactorizedAttention;
use crate::nn::scene_transformer::SceneTransformer;
use crate::nn::transformer_layer::TransformerLayer;
use burn::module::{Param, RunningState};
use burn::nn::{LayerNorm, Linear};
use burn::tensor::{Device, Tensor, TensorData};
use rand::Rng;

/// What a linear layer's input rows are in the widened model.
#[derive(Clone, Copy)]
enum Rows {
    /// Features that are not widened (the inputs of layers A–C).
    Kept,
    /// A `D`-wide vector, doubled.
    Doubled,
    /// A `D`-wide vector, doubled, followed by rows that are kept (T's one-hot future).
    DoubledThenKept(usize),
}

/// Builds the widened model, layer by layer, from a narrow one.
struct Widener<'a, R: Rng> {
    rng: &'a mut R,
    split: f32,
    device: Device,
}

fn doubled(t: Tensor<1>) -> Tensor<1> {
    Tensor::cat(vec![t.clone(), t], 0)
}

impl<R: Rng> Widener<'_, R> {
    /// `W`'s rows of one doubled vector as the two halves `W·(1 + r)/2` and `W·(1 − r)/2`.
    fn split_rows(&mut self, w: Tensor<2>) -> Tensor<2> {
        let [rows, cols] = w.dims();
        let r: Vec<f32> = (0..rows * cols).map(|_| self.rng.random_range(-self.split..=self.split)).collect();
        let r = Tensor::<2>::from_data(TensorData::new(r, [rows, cols]), &self.device);
        let half = w.mul_scalar(0.5);
        let top = half.clone().mul(r.clone().add_scalar(1.0));
        let bottom = half.mul(r.neg().add_scalar(1.0));
        Tensor::cat(vec![top, bottom], 0)
    }

    /// A linear layer whose input rows are `rows` and whose output is doubled when `double_out`.
    fn linear(&mut self, narrow: &Linear, rows: Rows, double_out: bool) -> Linear {
        let mut w = narrow.weight.val();
        let mut bias = narrow.bias.as_ref().map(|b| b.val());
        if double_out {
            w = Tensor::cat(vec![w.clone(), w], 1);
            bias = bias.map(doubled);
        }
        let w = match rows {
            Rows::Kept => w,
            Rows::Doubled => self.split_rows(w),
            Rows::DoubledThenKept(d) => {
                let [n, cols] = w.dims();
                let head = self.split_rows(w.clone().slice([0..d, 0..cols]));
                Tensor::cat(vec![head, w.slice([d..n, 0..cols])], 0)
            }
        };
        let mut wide = narrow.clone();
        wide.weight = Param::from_tensor(w.detach());
        wide.bias = bias.map(|b| Param::from_tensor(b.detach()));
        wide
    }

    fn layer_norm(&self, narrow: &LayerNorm, wide: &LayerNorm) -> LayerNorm {
        let mut out = wide.clone();
        out.gamma = Param::from_tensor(doubled(narrow.gamma.val()).detach());
        out.beta = narrow.beta.as_ref().map(|b| Param::from_tensor(doubled(b.val()).detach()));
        out
    }

    fn batch_norm(&self, narrow: &MaskedBatchNorm) -> MaskedBatchNorm {
        MaskedBatchNorm {
            gamma: Param::from_tensor(doubled(narrow.gamma.val()).detach()),
            beta: Param::from_tensor(doubled(narrow.beta.val()).detach()),
            running_mean: RunningState::new(doubled(narrow.running_mean.value()).detach()),
            running_var: RunningState::new(doubled(narrow.running_var.value()).detach()),
            epsilon: narrow.epsilon,
            momentum: narrow.momentum,
        }
    }

    fn embedding(&mut self, narrow: &EmbeddingMlp) -> EmbeddingMlp {
        EmbeddingMlp {
            hidden: self.linear(&narrow.hidden, Rows::Kept, true),
            norm: self.batch_norm(&narrow.norm),
            output: self.linear(&narrow.output, Rows::Doubled, true),
        }
    }

    fn transformer_layer(&mut self, narrow: &TransformerLayer, wide: &TransformerLayer) -> TransformerLayer {
        TransformerLayer {
            input_norm: self.layer_norm(&narrow.input_norm, &wide.input_norm),
            key: self.linear(&narrow.key, Rows::Doubled, true),
            value: self.linear(&narrow.value, Rows::Doubled, true),
            query: self.linear(&narrow.query, Rows::Doubled, true),
            query_scale: Param::from_tensor(narrow.query_scale.val().detach()),
            output: self.linear(&narrow.output, Rows::Doubled, true),
            ff_hidden: self.linear(&narrow.ff_hidden, Rows::Doubled, true),
            ff_output: self.linear(&narrow.ff_output, Rows::Doubled, true),
            output_norm: self.layer_norm(&narrow.output_norm, &wide.output_norm),
            num_heads: 2 * narrow.num_heads,
        }
    }

    fn pair(&mut self, narrow: &FactorizedAttention, wide: &FactorizedAttention) -> FactorizedAttention {
        let across_agents = match (&narrow.across_agents, &wide.across_agents) {
            (Some(n), Some(w)) => Some(self.transformer_layer(n, w)),
            _ => None,
        };
        FactorizedAttention {
            across_time: self.transformer_layer(&narrow.across_time, &wide.across_time),
            across_agents,
        }
    }

    fn cross(&mut self, narrow: &CrossAttention, wide: &CrossAttention) -> CrossAttention {
        CrossAttention { layer: self.transformer_layer(&narrow.layer, &wide.layer) }
    }

    fn encoder(&mut self, n: &Encoder, w: &Encoder) -> Encoder {
        let mut static_pointnet = w.static_pointnet.clone();
        static_pointnet.mlp = self.embedding(&n.static_pointnet.mlp);
        Encoder {
            agent_embedding: self.embedding(&n.agent_embedding),
            dynamic_embedding: self.embedding(&n.dynamic_embedding),
            static_pointnet,
            pair_de: self.pair(&n.pair_de, &w.pair_de),
            pair_fg: self.pair(&n.pair_fg, &w.pair_fg),
            pair_hi: self.pair(&n.pair_hi, &w.pair_hi),
            static_j: self.cross(&n.static_j, &w.static_j),
            dynamic_k: self.cross(&n.dynamic_k, &w.dynamic_k),
            pair_lm: self.pair(&n.pair_lm, &w.pair_lm),
            static_n: self.cross(&n.static_n, &w.static_n),
            dynamic_o: self.cross(&n.dynamic_o, &w.dynamic_o),
            pair_pq: self.pair(&n.pair_pq, &w.pair_pq),
        }
    }

    fn decoder(&mut self, n: &Decoder, w: &Decoder, d: usize) -> Decoder {
        let mut score_head = w.score_head.clone();
        score_head.hidden = self.linear(&n.score_head.hidden, Rows::Doubled, true);
        score_head.norm = self.batch_norm(&n.score_head.norm);
        score_head.output = self.linear(&n.score_head.output, Rows::Doubled, false);
        Decoder {
            future_mlp: self.linear(&n.future_mlp, Rows::DoubledThenKept(d), true),
            pair_uv: self.pair(&n.pair_uv, &w.pair_uv),
            pair_wx: self.pair(&n.pair_wx, &w.pair_wx),
            norm: self.layer_norm(&n.norm, &w.norm),
            score_head,
            trajectory_head: self.linear(&n.trajectory_head, Rows::Doubled, false),
            anchor_input: n.anchor_input.as_ref().map(|l| self.linear(l, Rows::Kept, true)),
            num_futures: n.num_futures,
            anchored: n.anchored,
        }
    }
}

/// The configuration of the widened model: `2·D` and `2·H` (heads of the same size), the rest
/// (embedding widths, futures, anchors, input) unchanged.
pub fn widened_config(config: &ModelConfig) -> ModelConfig {
    ModelConfig { d_model: 2 * config.d_model, num_heads: 2 * config.num_heads, ..config.clone() }
}

impl SceneTransformer {
    /// This model (of `config`) widened to [`widened_config`]: the same function exactly (up to
    /// float rounding), with the copies of every unit read by weights split at random by up to
    /// `±split` (see the module documentation).
    ///
    /// # Panics
    /// If `split` is not in `[0, 1]` (a weight read with `1 − r < 0` would flip its sign).
    pub fn widened<R: Rng>(
        &self,
        config: &ModelConfig,
        split: f32,
        rng: &mut R,
        device: &Device,
    ) -> (ModelConfig, SceneTransformer) {
        assert!((0.0..=1.0).contains(&split), "the split must lie in [0, 1], got {split}");
        let wide_config = widened_config(config);
        let template = wide_config.init(device);
        let mut widener = Widener { rng, split, device: device.clone() };
        let encoder = widener.encoder(&self.encoder, &template.encoder);
        let decoder = widener.decoder(&self.decoder, &template.decoder, config.d_model);
        (wide_config, SceneTransformer { encoder, decoder })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::encoder::{ANCHOR_CHANNELS, EncoderInput};
    use burn::module::{Module, ModuleMapper};
    use burn::tensor::{Distribution, Tensor};
    use rand::SeedableRng;

    /// Adds noise to every parameter, so that no weight is at its initial value (Z2's position
    /// outputs start at zero, norms at one).
    struct Perturb;
    impl ModuleMapper for Perturb {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let t = param.val();
            let noise = Tensor::random(t.shape(), Distribution::Normal(0.0, 0.3), &t.device());
            Param::from_tensor(t.add(noise).detach())
        }
    }

    fn stats(norm: &mut MaskedBatchNorm, device: &Device) {
        let n = norm.gamma.dims()[0];
        norm.running_mean = RunningState::new(Tensor::random([n], Distribution::Normal(0.0, 1.0), device));
        norm.running_var = RunningState::new(Tensor::random([n], Distribution::Uniform(0.5, 2.0), device));
    }

    fn trained_like(config: &ModelConfig, device: &Device) -> SceneTransformer {
        let mut model = config.init(device).map(&mut Perturb);
        stats(&mut model.encoder.agent_embedding.norm, device);
        stats(&mut model.encoder.dynamic_embedding.norm, device);
        stats(&mut model.encoder.static_pointnet.mlp.norm, device);
        stats(&mut model.decoder.score_head.norm, device);
        model
    }

    fn input(config: &ModelConfig, device: &Device) -> EncoderInput {
        let (b, a, t, f) = (2, 4, 5, config.num_futures);
        let n = Distribution::Normal(0.0, 1.0);
        let mask = |rows: usize, valid: usize| {
            let v: Vec<f32> = (0..b * rows).map(|i| if i % rows < valid { 1.0 } else { 0.0 }).collect();
            Tensor::<2>::from_data(TensorData::new(v, [b, rows]), device)
        };
        let anchors = Tensor::<5>::random([b, f, a, t, ANCHOR_CHANNELS], Distribution::Uniform(0.1, 3.0), device);
        EncoderInput {
            agents: Tensor::random([b, a, t, config.agent_input_dim()], n, device),
            agent_mask: mask(a, 3),
            dynamic_road_graph: Tensor::random([b, 2, t, config.dynamic_input_dim()], n, device),
            dynamic_mask: mask(2, 1),
            static_road_graph: Tensor::random([b, 3, 4, config.static_input_dim()], n, device),
            static_point_mask: Tensor::ones([b, 3, 4], device),
            anchors,
        }
    }

    fn max_diff<const D: usize>(a: Tensor<D>, b: Tensor<D>) -> f32 {
        a.sub(b).abs().max().into_scalar::<f32>()
    }

    #[test]
    fn the_widened_model_computes_the_narrow_models_function() {
        let device = Device::flex();
        for flat in [false, true] {
            let config =
                ModelConfig::new(8, 2, 8).with_num_futures(3).with_anchored_outputs(true).with_flat_attention(flat);
            let narrow = trained_like(&config, &device);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
            let (wide_config, wide) = narrow.widened(&config, 0.5, &mut rng, &device);
            assert_eq!((wide_config.d_model, wide_config.num_heads, wide_config.embedding_dim), (16, 4, 8));
            assert_eq!(
                wide.num_params(),
                wide_config.init(&device).num_params(),
                "the widened model is the wide config's"
            );
            let x = input(&config, &device);
            let (a, b) = (narrow.forward(x.clone()), wide.forward(x));
            let scale = a.trajectories.clone().abs().max().into_scalar::<f32>();
            assert!(scale > 1.0, "the outputs are not trivial ({scale})");
            assert!(
                max_diff(a.trajectories, b.trajectories) < 1e-4 * scale.max(1.0),
                "flat {flat}: trajectories differ"
            );
            assert!(max_diff(a.joint_logits, b.joint_logits) < 1e-4, "flat {flat}: joint scores differ");
            assert!(max_diff(a.marginal_logits, b.marginal_logits) < 1e-4, "flat {flat}: marginal scores differ");
        }
    }

    #[test]
    fn the_copies_of_a_unit_are_read_by_different_weights_that_sum_to_the_narrow_one() {
        let device = Device::flex();
        let config = ModelConfig::new(8, 2, 8).with_num_futures(3).with_anchored_outputs(true);
        let narrow = trained_like(&config, &device);
        let read = |split: f32| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
            let (_, wide) = narrow.widened(&config, split, &mut rng, &device);
            let w = wide.decoder.trajectory_head.weight.val();
            (w.clone().slice([0..8, 0..7]), w.slice([8..16, 0..7]))
        };
        let narrow_w = narrow.decoder.trajectory_head.weight.val();
        let (top, bottom) = read(0.5);
        assert!(
            max_diff(top.clone().add(bottom.clone()), narrow_w.clone()) < 1e-6,
            "the halves sum to the narrow weight"
        );
        assert!(max_diff(top, bottom) > 1e-3, "a split of 0.5 makes the copies' weights differ");
        let (top, bottom) = read(0.0);
        assert!(max_diff(top.clone(), bottom) < 1e-7, "no split: equal halves");
        assert!(max_diff(top.mul_scalar(2.0), narrow_w) < 1e-6);
    }
}
