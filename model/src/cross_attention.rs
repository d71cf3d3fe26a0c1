//! Cross-attention from the agents to the road graph (layers J, K, N, O): queries from the agent
//! features, keys and values from the road-graph features, which are not updated. Attention is
//! across time: at every time step all agents attend to the road-graph elements (attention matrix
//! `[T, A, G]`). Static elements are the same at every step; dynamic elements have one feature per
//! step.

use crate::transformer_layer::{TransformerLayer, TransformerLayerConfig};
use burn::config::Config;
use burn::module::Module;
use burn::tensor::{Device, Tensor};

/// Configuration of a [`CrossAttention`] layer.
#[derive(Config, Debug)]
pub struct CrossAttentionConfig {
    /// The Transformer layer.
    pub layer: TransformerLayerConfig,
}

/// Agents attend to road-graph elements, step by step.
#[derive(Module, Debug)]
pub struct CrossAttention {
    /// The Transformer layer (queries: agents; keys/values: road graph).
    pub layer: TransformerLayer,
}

impl CrossAttentionConfig {
    /// Builds the layer.
    pub fn init(&self, device: &Device) -> CrossAttention {
        CrossAttention { layer: self.layer.init(device) }
    }
}

impl CrossAttention {
    /// Attention to static elements, shared by every time step.
    ///
    /// # Shapes
    /// - `x`: `[batch, agents, time, d_model]`
    /// - `elements`: `[batch, elements, d_model]`
    /// - `element_mask`: `[batch, elements]`, 1 for a real element
    /// - output: `[batch, agents, time, d_model]`
    pub fn forward_static(&self, x: Tensor<4>, elements: Tensor<3>, element_mask: Tensor<2>) -> Tensor<4> {
        let [b, a, t, d] = x.dims();
        let g = elements.dims()[1];
        let context = elements.reshape([b, 1, g, d]).expand([b, t, g, d]).reshape([b * t, g, d]);
        let mask = element_mask.reshape([b, 1, g]).expand([b, t, g]).reshape([b * t, g]);
        self.attend(x, context, mask, [b, a, t, d])
    }

    /// Attention to dynamic elements at the same time step.
    ///
    /// # Shapes
    /// - `x`: `[batch, agents, time, d_model]`
    /// - `elements`: `[batch, elements, time, d_model]`
    /// - `element_mask`: `[batch, elements]`, 1 for a real element
    /// - output: `[batch, agents, time, d_model]`
    pub fn forward_dynamic(&self, x: Tensor<4>, elements: Tensor<4>, element_mask: Tensor<2>) -> Tensor<4> {
        let [b, a, t, d] = x.dims();
        let g = elements.dims()[1];
        let context = elements.swap_dims(1, 2).reshape([b * t, g, d]);
        let mask = element_mask.reshape([b, 1, g]).expand([b, t, g]).reshape([b * t, g]);
        self.attend(x, context, mask, [b, a, t, d])
    }

    fn attend(&self, x: Tensor<4>, context: Tensor<3>, mask: Tensor<2>, [b, a, t, d]: [usize; 4]) -> Tensor<4> {
        let queries = x.swap_dims(1, 2).reshape([b * t, a, d]);
        self.layer.forward_cross(queries, context, mask).reshape([b, t, a, d]).swap_dims(1, 2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    #[test]
    fn shapes_and_static_equals_constant_dynamic() {
        let d = Device::flex();
        let layer = CrossAttentionConfig::new(TransformerLayerConfig::new(8, 2)).init(&d);
        let x = Tensor::<4>::random([2, 3, 4, 8], Distribution::Normal(0.0, 1.0), &d);
        let g = Tensor::<3>::random([2, 5, 8], Distribution::Normal(0.0, 1.0), &d);
        let s = layer.forward_static(x.clone(), g.clone(), Tensor::ones([2, 5], &d));
        assert_eq!(s.dims(), [2, 3, 4, 8]);
        let tiled = g.reshape([2, 5, 1, 8]).expand([2, 5, 4, 8]);
        let dy = layer.forward_dynamic(x, tiled, Tensor::ones([2, 5], &d));
        assert!(s.sub(dy).abs().max().into_scalar::<f32>() < 1e-5);
    }
}
