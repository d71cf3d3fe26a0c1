//! The embedding MLP ("MLP + BN" of layers A, B, C in Table `table:architecture`): a 2-layer MLP
//! with hidden and output width `D`, padding-aware batch norm after the hidden layer, ReLU.

use crate::nn::batch_norm::{MaskedBatchNorm, MaskedBatchNormConfig};
use burn::config::Config;
use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

/// Configuration of an [`EmbeddingMlp`].
#[derive(Config, Debug)]
pub struct EmbeddingMlpConfig {
    /// Input feature width.
    pub d_input: usize,
    /// Hidden and output width `D`.
    pub d_model: usize,
}

/// `Linear(d_input → D) → BN → ReLU → Linear(D → D)`.
#[derive(Module, Debug)]
pub struct EmbeddingMlp {
    /// First layer.
    pub hidden: Linear,
    /// Padding-aware batch norm of the hidden layer.
    pub norm: MaskedBatchNorm,
    /// Second layer.
    pub output: Linear,
}

impl EmbeddingMlpConfig {
    /// Builds the MLP.
    pub fn init(&self, device: &Device) -> EmbeddingMlp {
        EmbeddingMlp {
            hidden: LinearConfig::new(self.d_input, self.d_model).init(device),
            norm: MaskedBatchNormConfig::new(self.d_model).init(device),
            output: LinearConfig::new(self.d_model, self.d_model).init(device),
        }
    }
}

impl EmbeddingMlp {
    /// Embeds every row; padded rows are excluded from the batch statistics.
    ///
    /// # Shapes
    /// - `x`: `[rows, d_input]`
    /// - `mask`: `[rows, 1]`, 1 for a valid row
    /// - output: `[rows, d_model]`
    pub fn forward(&self, x: Tensor<2>, mask: Tensor<2>) -> Tensor<2> {
        let h = self.norm.forward(self.hidden.forward(x), mask);
        self.output.forward(relu(h))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    #[test]
    fn shapes_and_parameter_count() {
        let d = Device::flex();
        let mlp = EmbeddingMlpConfig::new(10, 8).init(&d);
        // 10·8 + 8 (hidden) + 4·8 (BN γ, β and the running mean and variance, which burn counts) + 8·8 + 8.
        assert_eq!(mlp.num_params(), 88 + 32 + 72);
        let x = Tensor::<2>::random([5, 10], Distribution::Normal(0.0, 1.0), &d);
        assert_eq!(mlp.forward(x, Tensor::ones([5, 1], &d)).dims(), [5, 8]);
    }
}
