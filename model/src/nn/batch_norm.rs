//! Padding-aware batch normalisation ("BN" in Table `table:architecture`): the batch statistics
//! are computed over valid rows only, so padded entries neither shape nor receive a signal from
//! the statistics. Batch statistics are used (and the running averages updated) on an autodiff
//! device; elsewhere the running averages are used, so inference on one scene does not depend on
//! the other scenes of its batch.

use burn::config::Config;
use burn::module::{Module, Param, RunningState};
use burn::tensor::{Device, Tensor};

/// Configuration of a [`MaskedBatchNorm`].
#[derive(Config, Debug)]
pub struct MaskedBatchNormConfig {
    /// Number of features (the last axis).
    pub num_features: usize,
    /// Added to the variance for numerical stability.
    #[config(default = 1e-5)]
    pub epsilon: f64,
    /// Weight of the current batch in the running averages.
    #[config(default = 0.1)]
    pub momentum: f64,
}

/// Batch normalisation over the valid rows of a `[rows, features]` input.
#[derive(Module, Debug)]
pub struct MaskedBatchNorm {
    /// Scale `γ`.
    pub gamma: Param<Tensor<1>>,
    /// Shift `β`.
    pub beta: Param<Tensor<1>>,
    /// Running mean of the valid rows.
    pub running_mean: RunningState<Tensor<1>>,
    /// Running variance of the valid rows.
    pub running_var: RunningState<Tensor<1>>,
    /// See [`MaskedBatchNormConfig::epsilon`].
    pub epsilon: f64,
    /// See [`MaskedBatchNormConfig::momentum`].
    pub momentum: f64,
}

impl MaskedBatchNormConfig {
    /// Builds the layer with `γ = 1`, `β = 0`, running mean 0 and variance 1.
    pub fn init(&self, device: &Device) -> MaskedBatchNorm {
        let n = self.num_features;
        MaskedBatchNorm {
            gamma: Param::from_tensor(Tensor::ones([n], device)),
            beta: Param::from_tensor(Tensor::zeros([n], device)),
            running_mean: RunningState::new(Tensor::zeros([n], device)),
            running_var: RunningState::new(Tensor::ones([n], device)),
            epsilon: self.epsilon,
            momentum: self.momentum,
        }
    }
}

impl MaskedBatchNorm {
    /// Normalises each feature with the statistics of the valid rows.
    ///
    /// # Shapes
    /// - `x`: `[rows, features]`
    /// - `mask`: `[rows, 1]`, 1 for a valid row, 0 for padding
    /// - output: `[rows, features]` (padded rows are finite but meaningless)
    pub fn forward(&self, x: Tensor<2>, mask: Tensor<2>) -> Tensor<2> {
        let n = self.gamma.dims()[0];
        let (mean, var) = if x.device().is_autodiff() {
            let count = mask.clone().sum().clamp_min(1.0).reshape([1, 1]);
            let mean = x.clone().mul(mask.clone()).sum_dim(0).div(count.clone());
            let centred = x.clone().sub(mean.clone()).mul(mask);
            let var = centred.clone().mul(centred).sum_dim(0).div(count);
            let m = self.momentum;
            let new_mean = self
                .running_mean
                .value_sync()
                .mul_scalar(1.0 - m)
                .add(mean.clone().reshape([n]).detach().mul_scalar(m));
            let new_var =
                self.running_var.value_sync().mul_scalar(1.0 - m).add(var.clone().reshape([n]).detach().mul_scalar(m));
            self.running_mean.update(new_mean.detach());
            self.running_var.update(new_var.detach());
            (mean, var)
        } else {
            (self.running_mean.value().reshape([1, n]), self.running_var.value().reshape([1, n]))
        };
        let normed = x.sub(mean).div(var.add_scalar(self.epsilon).sqrt());
        normed.mul(self.gamma.val().reshape([1, n])).add(self.beta.val().reshape([1, n]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Distribution, TensorData};

    #[test]
    fn statistics_ignore_padded_rows() {
        let d = Device::flex().autodiff();
        let bn = MaskedBatchNormConfig::new(3).init(&d);
        let x = Tensor::<2>::random([4, 3], Distribution::Normal(1.0, 2.0), &d);
        let junk = Tensor::<2>::random([2, 3], Distribution::Normal(100.0, 50.0), &d);
        let a = bn.forward(x.clone(), Tensor::ones([4, 1], &d));
        let mask = Tensor::<2>::from_data(TensorData::new(vec![1.0f32, 1.0, 1.0, 1.0, 0.0, 0.0], [6, 1]), &d);
        let b = bn.forward(Tensor::cat(vec![x, junk], 0), mask).slice([0..4, 0..3]);
        assert_eq!(b.dims(), [4, 3]);
        let diff = a.clone().sub(b).abs().max().into_scalar::<f32>();
        assert!(diff < 1e-4, "padding changed the output by {diff}");
        let mean = a.mean_dim(0).abs().max().into_scalar::<f32>();
        assert!(mean < 1e-4, "normalised mean {mean}");
    }
}
