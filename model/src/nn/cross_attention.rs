//! Cross-attention from the agents to the road graph (layers J, K, N, O): queries from the agent
//! features, keys and values from the road-graph features, which are not updated. Attention is
//! across time: at every time step all agents attend to the road-graph elements (attention matrix
//! `[T, A, G]`). Static elements are the same at every step, so all agent-steps attend to them as
//! one set of queries and their keys and values are projected once; dynamic elements have one
//! feature per step.

use crate::nn::transformer_layer::{LayerInput, TransformerLayer, TransformerLayerConfig};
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

/// The road-graph elements one [`CrossAttention`] attends to.
#[derive(Debug, Clone)]
pub enum RoadGraphElements {
    /// Static elements (polylines), the same at every time step: `[batch, elements, d_model]`.
    Static(Tensor<3>),
    /// Dynamic elements (signals), one feature per step: `[batch, elements, time, d_model]`.
    Dynamic(Tensor<4>),
}

/// The input of a [`CrossAttention`]: the agent features, the elements and their padding mask.
///
/// # Shapes
/// - `x`: `[batch, agents, time, d_model]`
/// - `elements`: see [`RoadGraphElements`]
/// - `element_mask`: `[batch, elements]`, 1 for a real element
#[derive(Debug, Clone)]
pub struct CrossAttentionInput {
    pub x: Tensor<4>,
    pub elements: RoadGraphElements,
    pub element_mask: Tensor<2>,
}

impl CrossAttention {
    /// Every agent-step attends to the elements at its time step; output
    /// `[batch, agents, time, d_model]`.
    pub fn forward(&self, input: CrossAttentionInput) -> Tensor<4> {
        let CrossAttentionInput { x, elements, element_mask } = input;
        let [b, a, t, d] = x.dims();
        match elements {
            // The same elements at every step: every agent-step is one query over them, so the
            // keys and values are projected once per element, not once per step.
            RoadGraphElements::Static(context) => {
                let queries = x.reshape([b, a * t, d]);
                let input = LayerInput::cross_attention(queries, context, element_mask);
                self.layer.forward(input).reshape([b, a, t, d])
            }
            RoadGraphElements::Dynamic(e) => {
                let g = e.dims()[1];
                let context = e.swap_dims(1, 2).reshape([b * t, g, d]);
                let mask = element_mask.reshape([b, 1, g]).expand([b, t, g]).reshape([b * t, g]);
                let queries = x.swap_dims(1, 2).reshape([b * t, a, d]);
                let input = LayerInput::cross_attention(queries, context, mask);
                self.layer.forward(input).reshape([b, t, a, d]).swap_dims(1, 2)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Distribution, TensorData};

    #[test]
    fn shapes_and_static_equals_constant_dynamic() {
        let d = Device::flex();
        let layer = CrossAttentionConfig::new(TransformerLayerConfig::new(8, 2)).init(&d);
        let x = Tensor::<4>::random([2, 3, 4, 8], Distribution::Normal(0.0, 1.0), &d);
        let g = Tensor::<3>::random([2, 5, 8], Distribution::Normal(0.0, 1.0), &d);
        // The second scene's last two elements are padding.
        let mask =
            Tensor::<2>::from_data(TensorData::new(vec![1.0f32, 1., 1., 1., 1., 1., 1., 1., 0., 0.], [2, 5]), &d);
        let s = layer.forward(CrossAttentionInput {
            x: x.clone(),
            elements: RoadGraphElements::Static(g.clone()),
            element_mask: mask.clone(),
        });
        assert_eq!(s.dims(), [2, 3, 4, 8]);
        let tiled = g.reshape([2, 5, 1, 8]).expand([2, 5, 4, 8]);
        let dy =
            layer.forward(CrossAttentionInput { x, elements: RoadGraphElements::Dynamic(tiled), element_mask: mask });
        assert!(s.sub(dy).abs().max().into_scalar::<f32>() < 1e-5);
    }
}
