//! The static road-graph PointNet (layer C): the embedding MLP applied to every point, then a
//! max pool over the points of each polyline, giving one feature per polyline.

use crate::nn::embedding_mlp::{EmbeddingMlp, EmbeddingMlpConfig};
use burn::config::Config;
use burn::module::Module;
use burn::tensor::{Device, Tensor};

/// Configuration of a [`PointNet`].
#[derive(Config, Debug)]
pub struct PointNetConfig {
    /// Per-point input feature width.
    pub d_input: usize,
    /// Output width `D`.
    pub d_model: usize,
}

/// Per-point MLP + masked max pool per polyline.
#[derive(Module, Debug)]
pub struct PointNet {
    /// The per-point 2-layer MLP with batch norm.
    pub mlp: EmbeddingMlp,
}

impl PointNetConfig {
    /// Builds the PointNet.
    pub fn init(&self, device: &Device) -> PointNet {
        PointNet { mlp: EmbeddingMlpConfig::new(self.d_input, self.d_model).init(device) }
    }
}

impl PointNet {
    /// One feature per polyline; a polyline without valid points gets a zero feature.
    ///
    /// # Shapes
    /// - `points`: `[batch, polylines, points, d_input]`
    /// - `point_mask`: `[batch, polylines, points]`, 1 for a valid point
    /// - output: `[batch, polylines, d_model]`
    pub fn forward(&self, points: Tensor<4>, point_mask: Tensor<3>) -> Tensor<3> {
        let [b, g, p, f] = points.dims();
        let rows = self.mlp.forward(points.reshape([b * g * p, f]), point_mask.clone().reshape([b * g * p, 1]));
        let d = rows.dims()[1];
        let rows = rows.reshape([b, g, p, d]);
        let mask = point_mask.reshape([b, g, p, 1]);
        let pooled = rows.mask_fill(mask.clone().equal_elem(0.0).expand([b, g, p, d]), -1.0e9).max_dim(2);
        let any_point = mask.max_dim(2);
        pooled.mul(any_point).reshape([b, g, d])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Distribution, TensorData};

    #[test]
    fn pools_valid_points_only() {
        let d = Device::flex();
        let net = PointNetConfig::new(4, 8).init(&d);
        let pts = Tensor::<4>::random([1, 2, 3, 4], Distribution::Normal(0.0, 1.0), &d);
        let mask = Tensor::<3>::from_data(TensorData::new(vec![1.0f32, 1.0, 0.0, 0.0, 0.0, 0.0], [1, 2, 3]), &d);
        let out = net.forward(pts.clone(), mask);
        assert_eq!(out.dims(), [1, 2, 8]);
        let two = net.forward(pts.slice([0..1, 0..1, 0..2, 0..4]), Tensor::ones([1, 1, 2], &d));
        let diff = out.clone().slice([0..1, 0..1, 0..8]).sub(two).abs().max().into_scalar::<f32>();
        assert!(diff < 1e-5, "masked point changed the pool by {diff}");
        let empty = out.slice([0..1, 1..2, 0..8]).abs().max().into_scalar::<f32>();
        assert_eq!(empty, 0.0);
    }
}
