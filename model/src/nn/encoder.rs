//! The encoder of Table `table:architecture` (layers A–Q): embeds agents (A), the dynamic road
//! graph (B) and the static road graph (C, a PointNet), then runs three factorized
//! self-attention pairs (D–I), cross-attention to the static then dynamic road graph (J, K), a
//! pair (L, M), cross-attention again (N, O) and a final pair (P, Q).
//!
//! After the first pair (D, E) an artificial agent (the mean over the real agents) and an
//! artificial time step (the mean over time) are appended, so the representation becomes
//! `[A+1, T+1, D]`; the corner `[A, T]` is the mean over both. The dynamic road graph gets the
//! same artificial time step (its mean over time) so that the artificial step can attend to it.

use crate::nn::cross_attention::{CrossAttention, CrossAttentionConfig, CrossAttentionInput, RoadGraphElements};
use crate::nn::embedding_mlp::{EmbeddingMlp, EmbeddingMlpConfig};
use crate::nn::factorized_attention::{FactorizedAttention, FactorizedAttentionConfig};
use crate::nn::pointnet::{PointNet, PointNetConfig};
use crate::nn::transformer_layer::TransformerLayerConfig;
use burn::config::Config;
use burn::module::Module;
use burn::tensor::{Device, Tensor};

/// Configuration of the [`Encoder`].
#[derive(Config, Debug)]
pub struct EncoderConfig {
    /// The Transformer layer shared by every attention layer.
    pub layer: TransformerLayerConfig,
    /// Width of one agent-step input feature.
    pub agent_input_dim: usize,
    /// Width of one dynamic road-graph element-step input feature.
    pub dynamic_input_dim: usize,
    /// Width of one static road-graph point input feature.
    pub static_input_dim: usize,
    /// Replace each factorized pair by one flat attention over agents × time.
    #[config(default = false)]
    pub flat_attention: bool,
}

/// Tensors the encoder reads; masks hold 1 for real entries and 0 for padding.
#[derive(Debug, Clone)]
pub struct EncoderInput {
    /// Agent features `[batch, agents, time, agent_input_dim]`.
    pub agents: Tensor<4>,
    /// Real (non-padded) agents `[batch, agents]`.
    pub agent_mask: Tensor<2>,
    /// Dynamic road graph `[batch, dynamic_elements, time, dynamic_input_dim]`.
    pub dynamic_road_graph: Tensor<4>,
    /// Real dynamic elements `[batch, dynamic_elements]`.
    pub dynamic_mask: Tensor<2>,
    /// Static road-graph points `[batch, polylines, points, static_input_dim]`.
    pub static_road_graph: Tensor<4>,
    /// Real points `[batch, polylines, points]`.
    pub static_point_mask: Tensor<3>,
    /// Each future's anchor of each agent and the gap to the agent's nearest visible step,
    /// `[batch, futures, agents, time, 5]` ([`ANCHOR_CHANNELS`]: x, y, z, heading of
    /// [`crate::input::features::SceneFeatures::anchors`], then
    /// [`crate::input::features::SceneFeatures::anchor_gap`]); read only by an anchored decoder
    /// ([`crate::ModelConfig::anchored_outputs`]), never by the encoder.
    pub anchors: Tensor<5>,
}

/// Channels of [`EncoderInput::anchors`]: the anchor's x, y, z and heading, the gap.
pub const ANCHOR_CHANNELS: usize = 5;

/// What the encoder produces.
#[derive(Debug, Clone)]
pub struct EncoderOutput {
    /// `[batch, agents + 1, time + 1, d_model]`; the last agent and the last step are artificial.
    pub features: Tensor<4>,
    /// `[batch, agents + 1]`, the agent mask with the (always real) artificial agent.
    pub agent_mask: Tensor<2>,
}

/// Layers A–Q.
#[derive(Module, Debug)]
pub struct Encoder {
    /// A: agent embedding.
    pub agent_embedding: EmbeddingMlp,
    /// B: dynamic road-graph embedding.
    pub dynamic_embedding: EmbeddingMlp,
    /// C: static road-graph PointNet.
    pub static_pointnet: PointNet,
    /// D, E.
    pub pair_de: FactorizedAttention,
    /// F, G.
    pub pair_fg: FactorizedAttention,
    /// H, I.
    pub pair_hi: FactorizedAttention,
    /// J: cross-attention to the static road graph.
    pub static_j: CrossAttention,
    /// K: cross-attention to the dynamic road graph.
    pub dynamic_k: CrossAttention,
    /// L, M.
    pub pair_lm: FactorizedAttention,
    /// N: cross-attention to the static road graph.
    pub static_n: CrossAttention,
    /// O: cross-attention to the dynamic road graph.
    pub dynamic_o: CrossAttention,
    /// P, Q.
    pub pair_pq: FactorizedAttention,
}

impl EncoderConfig {
    /// Builds the encoder.
    pub fn init(&self, device: &Device) -> Encoder {
        let d = self.layer.d_model;
        let pair = || FactorizedAttentionConfig::new(self.layer.clone()).with_flat(self.flat_attention).init(device);
        let cross = || CrossAttentionConfig::new(self.layer.clone()).init(device);
        Encoder {
            agent_embedding: EmbeddingMlpConfig::new(self.agent_input_dim, d).init(device),
            dynamic_embedding: EmbeddingMlpConfig::new(self.dynamic_input_dim, d).init(device),
            static_pointnet: PointNetConfig::new(self.static_input_dim, d).init(device),
            pair_de: pair(),
            pair_fg: pair(),
            pair_hi: pair(),
            static_j: cross(),
            dynamic_k: cross(),
            pair_lm: pair(),
            static_n: cross(),
            dynamic_o: cross(),
            pair_pq: pair(),
        }
    }
}

/// Mean over the real entries of axis 1 of `x`, keeping the axis.
fn masked_mean_axis1(x: Tensor<4>, mask: Tensor<2>) -> Tensor<4> {
    let [b, n, _, _] = x.dims();
    let mask = mask.reshape([b, n, 1, 1]);
    let count = mask.clone().sum_dim(1).clamp_min(1.0);
    x.mul(mask).sum_dim(1).div(count)
}

impl Encoder {
    /// Encodes a batch of scenes.
    ///
    /// # Shapes
    /// - input: see [`EncoderInput`] (`[batch, agents, time, ·]` …)
    /// - output `features`: `[batch, agents + 1, time + 1, d_model]`
    pub fn forward(&self, input: EncoderInput) -> EncoderOutput {
        let [b, a, t, fa] = input.agents.dims();
        let [_, gd, _, fd] = input.dynamic_road_graph.dims();
        let agent_rows = input.agent_mask.clone().reshape([b, a, 1]).expand([b, a, t]).reshape([b * a * t, 1]);
        let x = self.agent_embedding.forward(input.agents.reshape([b * a * t, fa]), agent_rows);
        let d = x.dims()[1];
        let x = x.reshape([b, a, t, d]);
        let dyn_rows = input.dynamic_mask.clone().reshape([b, gd, 1]).expand([b, gd, t]).reshape([b * gd * t, 1]);
        let dynamic = self.dynamic_embedding.forward(input.dynamic_road_graph.reshape([b * gd * t, fd]), dyn_rows);
        let dynamic = dynamic.reshape([b, gd, t, d]);
        let statics = self.static_pointnet.forward(input.static_road_graph, input.static_point_mask.clone());
        let static_mask = input.static_point_mask.max_dim(2).reshape([b, statics.dims()[1]]);

        let x = self.pair_de.forward(x, input.agent_mask.clone());
        // Artificial agent (mean over real agents) and artificial time (mean over time).
        let artificial_agent = masked_mean_axis1(x.clone(), input.agent_mask.clone());
        let x = Tensor::cat(vec![x, artificial_agent], 1);
        let x = Tensor::cat(vec![x.clone(), x.mean_dim(2)], 2);
        let agent_mask = Tensor::cat(vec![input.agent_mask, Tensor::ones([b, 1], &x.device())], 1);
        let dynamic = Tensor::cat(vec![dynamic.clone(), dynamic.mean_dim(2)], 2);
        let dynamic_mask = input.dynamic_mask;

        let x = self.pair_fg.forward(x, agent_mask.clone());
        let x = self.pair_hi.forward(x, agent_mask.clone());
        let x = self.static_j.forward(CrossAttentionInput {
            x,
            elements: RoadGraphElements::Static(statics.clone()),
            element_mask: static_mask.clone(),
        });
        let x = self.dynamic_k.forward(CrossAttentionInput {
            x,
            elements: RoadGraphElements::Dynamic(dynamic.clone()),
            element_mask: dynamic_mask.clone(),
        });
        let x = self.pair_lm.forward(x, agent_mask.clone());
        let x = self.static_n.forward(CrossAttentionInput {
            x,
            elements: RoadGraphElements::Static(statics),
            element_mask: static_mask,
        });
        let x = self.dynamic_o.forward(CrossAttentionInput {
            x,
            elements: RoadGraphElements::Dynamic(dynamic),
            element_mask: dynamic_mask,
        });
        let features = self.pair_pq.forward(x, agent_mask.clone());
        EncoderOutput { features, agent_mask }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Distribution, TensorData};

    fn input(b: usize, a: usize, t: usize, config: &EncoderConfig, device: &Device) -> EncoderInput {
        let n = Distribution::Normal(0.0, 1.0);
        EncoderInput {
            agents: Tensor::random([b, a, t, config.agent_input_dim], n, device),
            agent_mask: Tensor::ones([b, a], device),
            dynamic_road_graph: Tensor::random([b, 2, t, config.dynamic_input_dim], n, device),
            dynamic_mask: Tensor::ones([b, 2], device),
            static_road_graph: Tensor::random([b, 3, 4, config.static_input_dim], n, device),
            static_point_mask: Tensor::ones([b, 3, 4], device),
            anchors: Tensor::zeros([b, 1, a, t, ANCHOR_CHANNELS], device),
        }
    }

    #[test]
    fn appends_artificial_agent_and_time() {
        let d = Device::flex();
        let config = EncoderConfig::new(TransformerLayerConfig::new(8, 2), 5, 6, 7);
        let out = config.init(&d).forward(input(2, 3, 4, &config, &d));
        assert_eq!(out.features.dims(), [2, 4, 5, 8]);
        assert_eq!(out.agent_mask.dims(), [2, 4]);
    }

    #[test]
    fn padded_agent_changes_no_real_feature() {
        let d = Device::flex();
        let config = EncoderConfig::new(TransformerLayerConfig::new(8, 2), 5, 6, 7);
        let encoder = config.init(&d);
        let small = input(1, 2, 3, &config, &d);
        let mut padded = small.clone();
        let junk = Tensor::<4>::random([1, 1, 3, 5], Distribution::Normal(4.0, 2.0), &d);
        padded.agents = Tensor::cat(vec![small.agents.clone(), junk], 1);
        padded.agent_mask = Tensor::from_data(TensorData::new(vec![1.0f32, 1.0, 0.0], [1, 3]), &d);
        let a = encoder.forward(small).features;
        let b = encoder.forward(padded).features;
        // Real agents, then the artificial agent (last row of each).
        let real = a.clone().slice([0..1, 0..2, 0..4, 0..8]).sub(b.clone().slice([0..1, 0..2, 0..4, 0..8]));
        let artificial = a.slice([0..1, 2..3, 0..4, 0..8]).sub(b.slice([0..1, 3..4, 0..4, 0..8]));
        assert!(real.abs().max().into_scalar::<f32>() < 1e-5);
        assert!(artificial.abs().max().into_scalar::<f32>() < 1e-5);
    }
}
