//! The whole Scene Transformer: [`Encoder`] then [`Decoder`], the joint and marginal scores, and
//! the per-layer parameter table named as Table `table:architecture` names the layers.

use crate::nn::decoder::{Decoder, DecoderOutput};
use crate::nn::encoder::{Encoder, EncoderInput};
use crate::nn::factorized_attention::FactorizedAttention;
use burn::module::Module;
use burn::tensor::activation::softmax;
use burn::tensor::{Device, Tensor};

/// The model input: the encoder's input tensors.
pub type SceneTransformerInput = EncoderInput;

/// The model's predictions for a batch.
#[derive(Debug, Clone)]
pub struct SceneTransformerOutput {
    /// `[batch, futures, agents, time, 7]`: x, y, z, the raw Laplace scale parameters of x, y, z
    /// (see [`crate::nn::loss`] for the mapping to scales) and heading, in the scene frame.
    pub trajectories: Tensor<5>,
    /// Joint (scene-level) score logits from the corner feature: `[batch, futures]`.
    pub joint_logits: Tensor<2>,
    /// Marginal (per-agent) score logits from each agent's artificial step:
    /// `[batch, futures, agents]`.
    pub marginal_logits: Tensor<3>,
}

impl SceneTransformerOutput {
    /// Softmax over the futures of [`Self::joint_logits`].
    ///
    /// # Shapes
    /// - output: `[batch, futures]`
    pub fn joint_probabilities(&self) -> Tensor<2> {
        softmax(self.joint_logits.clone(), 1)
    }

    /// Softmax over the futures of [`Self::marginal_logits`], per agent.
    ///
    /// # Shapes
    /// - output: `[batch, futures, agents]`
    pub fn marginal_probabilities(&self) -> Tensor<3> {
        softmax(self.marginal_logits.clone(), 1)
    }
}

/// One row of [`SceneTransformer::parameter_table`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LayerParameters {
    /// The layer's name in Table `table:architecture` (`"A"` … `"Z2"`).
    pub name: &'static str,
    /// Its parameter count as burn's `num_params` gives it.
    pub params: usize,
}

/// Encoder + decoder.
#[derive(Module, Debug)]
pub struct SceneTransformer {
    /// Layers A–Q.
    pub encoder: Encoder,
    /// Layers R–Z2.
    pub decoder: Decoder,
}

fn pair_counts(pair: &FactorizedAttention) -> (usize, usize) {
    (pair.across_time.num_params(), pair.across_agents.as_ref().map_or(0, |l| l.num_params()))
}

impl SceneTransformer {
    /// Predicts `F` futures for every agent and step.
    ///
    /// # Shapes
    /// - input: `agents [batch, agents, time, ·]` etc., see [`EncoderInput`]
    /// - output: `trajectories [batch, futures, agents, time, 7]`, `joint_logits [batch, futures]`,
    ///   `marginal_logits [batch, futures, agents]`
    pub fn forward(&self, input: SceneTransformerInput) -> SceneTransformerOutput {
        let anchors = input.anchors.clone();
        let encoded = self.encoder.forward(input);
        let DecoderOutput { trajectories, score_logits } =
            self.decoder.forward(encoded.features, encoded.agent_mask, anchors.clone());
        let trajectories =
            if self.decoder.anchored { self.decoder.anchor_trajectories(trajectories, anchors) } else { trajectories };
        let [b, f, a1] = score_logits.dims();
        let joint_logits = score_logits.clone().slice([0..b, 0..f, a1 - 1..a1]).reshape([b, f]);
        let marginal_logits = score_logits.slice([0..b, 0..f, 0..a1 - 1]);
        SceneTransformerOutput { trajectories, joint_logits, marginal_logits }
    }

    /// The same model with the position outputs of Z2 (weights and bias) zeroed: an anchored
    /// model then predicts its anchors exactly (scores, scales and headings as learned), the
    /// "anchors alone" every learned figure is reported against. Unanchored, its positions are 0.
    pub fn anchors_alone(&self) -> SceneTransformer {
        SceneTransformer { encoder: self.encoder.clone(), decoder: self.decoder.without_position_outputs() }
    }

    /// The same model with layer T reading every future's anchor too, with new weights drawn ×
    /// `scale` (0: zero, the same predictions until training moves them;
    /// [`Decoder::with_anchor_inputs`], [`crate::ModelConfig::anchor_inputs`]).
    pub fn with_anchor_inputs(&self, scale: f64, device: &Device) -> SceneTransformer {
        SceneTransformer { encoder: self.encoder.clone(), decoder: self.decoder.with_anchor_inputs(scale, device) }
    }

    /// The same model with the scale outputs of Z2 zeroed ([`Decoder::with_scale_outputs_reset`]).
    pub fn with_scale_outputs_reset(&self) -> SceneTransformer {
        SceneTransformer { encoder: self.encoder.clone(), decoder: self.decoder.with_scale_outputs_reset() }
    }

    /// Parameter count of every layer, named as the paper's table names it, in table order
    /// (R and S, which have none, are listed with 0). With flat attention the second layer of
    /// each pair is absent and listed with 0.
    pub fn parameter_table(&self) -> Vec<LayerParameters> {
        let e = &self.encoder;
        let dec = &self.decoder;
        let (d, ee) = pair_counts(&e.pair_de);
        let (f, g) = pair_counts(&e.pair_fg);
        let (h, i) = pair_counts(&e.pair_hi);
        let (l, m) = pair_counts(&e.pair_lm);
        let (p, q) = pair_counts(&e.pair_pq);
        let (u, v) = pair_counts(&dec.pair_uv);
        let (w, x) = pair_counts(&dec.pair_wx);
        let rows = [
            ("A", e.agent_embedding.num_params()),
            ("B", e.dynamic_embedding.num_params()),
            ("C", e.static_pointnet.num_params()),
            ("D", d),
            ("E", ee),
            ("F", f),
            ("G", g),
            ("H", h),
            ("I", i),
            ("J", e.static_j.num_params()),
            ("K", e.dynamic_k.num_params()),
            ("L", l),
            ("M", m),
            ("N", e.static_n.num_params()),
            ("O", e.dynamic_o.num_params()),
            ("P", p),
            ("Q", q),
            ("R", 0),
            ("S", 0),
            ("T", dec.future_mlp.num_params() + dec.anchor_input.as_ref().map_or(0, |l| l.num_params())),
            ("U", u),
            ("V", v),
            ("W", w),
            ("X", x),
            ("Y", dec.norm.num_params()),
            ("Z1", dec.score_head.num_params()),
            ("Z2", dec.trajectory_head.num_params()),
        ];
        rows.into_iter().map(|(name, params)| LayerParameters { name, params }).collect()
    }

    /// Total of [`Self::parameter_table`]; equals `num_params()`.
    pub fn total_parameters(&self) -> usize {
        self.parameter_table().iter().map(|r| r.params).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ModelConfig;
    use burn::tensor::{Device, Distribution};

    fn tiny() -> ModelConfig {
        ModelConfig::new(16, 2, 8).with_num_futures(3).with_ff_multiplier(2)
    }

    pub(crate) fn random_input(
        config: &ModelConfig,
        [b, a, t, gd, gs, p]: [usize; 6],
        device: &Device,
    ) -> EncoderInput {
        let n = Distribution::Normal(0.0, 1.0);
        EncoderInput {
            agents: Tensor::random([b, a, t, config.agent_input_dim()], n, device),
            agent_mask: Tensor::ones([b, a], device),
            dynamic_road_graph: Tensor::random([b, gd, t, config.dynamic_input_dim()], n, device),
            dynamic_mask: Tensor::ones([b, gd], device),
            static_road_graph: Tensor::random([b, gs, p, config.static_input_dim()], n, device),
            static_point_mask: Tensor::ones([b, gs, p], device),
            anchors: Tensor::zeros([b, 1, a, t, crate::nn::encoder::ANCHOR_CHANNELS], device),
        }
    }

    #[test]
    fn paper_womd_parameter_table() {
        let model = ModelConfig::paper_womd().init(&Device::flex());
        let table = model.parameter_table();
        let names: Vec<&str> = table.iter().map(|r| r.name).collect();
        assert_eq!(names.len(), 27);
        assert_eq!(names.first(), Some(&"A"));
        assert_eq!(names.last(), Some(&"Z2"));
        for row in &table {
            if matches!(row.name, "D" | "E" | "F" | "G" | "H" | "I" | "J" | "K" | "L" | "M" | "N" | "O" | "P" | "Q")
                || matches!(row.name, "U" | "V" | "W" | "X")
            {
                assert_eq!(row.params, 789_824, "layer {}", row.name);
            }
        }
        let get = |n: &str| table.iter().find(|r| r.name == n).map(|r| r.params);
        assert_eq!(get("Y"), Some(512));
        assert_eq!(get("Z2"), Some(1_799));
        assert_eq!(get("R"), Some(0));
        let total = model.total_parameters();
        assert_eq!(total, model.num_params());
        assert_eq!(total, 15_287_176);
        let paper = 15_296_136f64;
        assert!(((total as f64) - paper).abs() / paper < 0.005, "total {total}");
    }

    #[test]
    fn paper_argoverse_layer_size() {
        let model = ModelConfig::paper_argoverse().init(&Device::flex());
        // 2·2D (norms) + 4·(D² + D) (K, V, Q, Y2) + D/H (rescale) + 2·4D² + 5D (feed-forward).
        let d = 512;
        let layer = 4 * d + 4 * (d * d + d) + d / 4 + 8 * d * d + 5 * d;
        let table = model.parameter_table();
        assert!(table.iter().filter(|r| r.params == layer).count() == 18);
        // A, B, C: (input·D + D) + 4D (batch norm) + (D² + D); T: (D + F)·D + D; Y: 2D;
        // Z1: D² + D + 4D + D + 1; Z2: 7D + 7.
        let mlp = |input: usize| input * d + d + 4 * d + d * d + d;
        let expected = 18 * layer
            + mlp(4 * d + 12)
            + mlp(4 * d + 10)
            + mlp(3 * d + 23)
            + (d + 6) * d
            + d
            + 2 * d
            + d * d
            + 6 * d
            + 1
            + 7 * d
            + 7;
        assert_eq!(model.total_parameters(), expected);
        assert_eq!(expected, 60_983_048);
    }

    #[test]
    fn flat_attention_has_one_layer_per_pair() {
        let d = Device::flex();
        let factorized = tiny().init(&d).total_parameters();
        let flat = tiny().with_flat_attention(true).init(&d);
        let layer = tiny().layer().init(&d).num_params();
        assert_eq!(factorized - flat.total_parameters(), 7 * layer);
        let out = flat.forward(random_input(&tiny(), [1, 3, 4, 2, 5, 3], &d));
        assert_eq!(out.trajectories.dims(), [1, 3, 3, 4, 7]);
    }

    #[test]
    fn forward_shapes() {
        let d = Device::flex();
        let config = tiny();
        let model = config.init(&d);
        let out = model.forward(random_input(&config, [2, 3, 5, 2, 4, 3], &d));
        assert_eq!(out.trajectories.dims(), [2, 3, 3, 5, 7]);
        assert_eq!(out.joint_logits.dims(), [2, 3]);
        assert_eq!(out.marginal_logits.dims(), [2, 3, 3]);
        let sums = out.joint_probabilities().sum_dim(1).sub_scalar(1.0).abs().max().into_scalar::<f32>();
        assert!(sums < 1e-5);
        let sums = out.marginal_probabilities().sum_dim(1).sub_scalar(1.0).abs().max().into_scalar::<f32>();
        assert!(sums < 1e-5);
    }
}
