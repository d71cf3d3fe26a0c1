//! Factorized self-attention: a pair of Transformer layers, the first across time (attention
//! matrix `[A, T, T]`), the second across agents (`[T, A, A]`). With `flat = true` the pair is
//! replaced by one Transformer layer attending over all agents × time steps (the paper's
//! non-factorized ablation).

use crate::nn::transformer_layer::{LayerInput, TransformerLayer, TransformerLayerConfig};
use burn::config::Config;
use burn::module::Module;
use burn::tensor::{Device, Tensor};

/// Configuration of a [`FactorizedAttention`] pair.
#[derive(Config, Debug)]
pub struct FactorizedAttentionConfig {
    /// The Transformer layer used across time and across agents.
    pub layer: TransformerLayerConfig,
    /// Replace the pair by a single attention over agents × time.
    #[config(default = false)]
    pub flat: bool,
}

/// Time attention followed by agent attention, or one flat attention.
#[derive(Module, Debug)]
pub struct FactorizedAttention {
    /// Across time, or across agents × time when flat.
    pub across_time: TransformerLayer,
    /// Across agents; absent when flat.
    pub across_agents: Option<TransformerLayer>,
}

impl FactorizedAttentionConfig {
    /// Builds the pair (or the single flat layer).
    pub fn init(&self, device: &Device) -> FactorizedAttention {
        FactorizedAttention {
            across_time: self.layer.init(device),
            across_agents: if self.flat { None } else { Some(self.layer.init(device)) },
        }
    }
}

impl FactorizedAttention {
    /// Updates every agent-step; padded agents are never attended to.
    ///
    /// # Shapes
    /// - `x`: `[batch, agents, time, d_model]`
    /// - `agent_mask`: `[batch, agents]`, 1 for a real agent, 0 for padding
    /// - output: `[batch, agents, time, d_model]`
    pub fn forward(&self, x: Tensor<4>, agent_mask: Tensor<2>) -> Tensor<4> {
        let [b, a, t, d] = x.dims();
        let Some(across_agents) = &self.across_agents else {
            let mask = agent_mask.reshape([b, a, 1]).expand([b, a, t]).reshape([b, a * t]);
            return self
                .across_time
                .forward(LayerInput::self_attention(x.reshape([b, a * t, d]), mask))
                .reshape([b, a, t, d]);
        };
        let time_mask = agent_mask.clone().reshape([b * a, 1]).expand([b * a, t]);
        let x = self
            .across_time
            .forward(LayerInput::self_attention(x.reshape([b * a, t, d]), time_mask))
            .reshape([b, a, t, d]);
        let agent_mask = agent_mask.reshape([b, 1, a]).expand([b, t, a]).reshape([b * t, a]);
        let x = x.swap_dims(1, 2).reshape([b * t, a, d]);
        across_agents.forward(LayerInput::self_attention(x, agent_mask)).reshape([b, t, a, d]).swap_dims(1, 2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Distribution, TensorData};

    fn max_diff(a: Tensor<4>, b: Tensor<4>) -> f32 {
        a.sub(b).abs().max().into_scalar::<f32>()
    }

    #[test]
    fn shapes_and_agent_permutation_equivariance() {
        let d = Device::flex();
        for flat in [false, true] {
            let pair = FactorizedAttentionConfig::new(TransformerLayerConfig::new(8, 2)).with_flat(flat).init(&d);
            let x = Tensor::<4>::random([2, 3, 4, 8], Distribution::Normal(0.0, 1.0), &d);
            let out = pair.forward(x.clone(), Tensor::ones([2, 3], &d));
            assert_eq!(out.dims(), [2, 3, 4, 8]);
            let perm = Tensor::<1, burn::tensor::Int>::from_data(TensorData::new(vec![2i64, 0, 1], [3]), &d);
            let permuted = pair.forward(x.select(1, perm.clone()), Tensor::ones([2, 3], &d));
            assert!(max_diff(out.select(1, perm), permuted) < 1e-4, "flat = {flat}");
        }
    }

    #[test]
    fn padded_agents_change_nothing() {
        let d = Device::flex();
        let pair = FactorizedAttentionConfig::new(TransformerLayerConfig::new(8, 2)).init(&d);
        let x = Tensor::<4>::random([1, 2, 3, 8], Distribution::Normal(0.0, 1.0), &d);
        let junk = Tensor::<4>::random([1, 2, 3, 8], Distribution::Normal(3.0, 2.0), &d);
        let mask = Tensor::<2>::from_data(TensorData::new(vec![1.0f32, 1.0, 0.0, 0.0], [1, 4]), &d);
        let a = pair.forward(x.clone(), Tensor::ones([1, 2], &d));
        let b = pair.forward(Tensor::cat(vec![x, junk], 1), mask).slice([0..1, 0..2, 0..3, 0..8]);
        assert!(max_diff(a, b) < 1e-5);
    }
}
