//! The attention softmax of [`super::transformer_layer`] on an autodiff device, with its gradient
//! written out (ours, not the paper's: the same function, computed in fewer passes).
//!
//! burn 0.22's autodiff differentiates softmax through its decomposition — a maximum, a
//! subtraction, `exp`, a sum and a division — so a training step holds five score-sized tensors
//! per attention layer and its backward pass runs the division's and `exp`'s gradients, `exp`
//! computed a second time. On the small preset the scores are the largest tensors of a step (the
//! cross-attention to 256 road-graph polylines: 32× the features), and those operations were
//! about a quarter of a training step's profile (README, "Training throughput"). Here the forward
//! pass is the inner backend's own softmax (burn-flex: one fused kernel) and the backward pass
//! the softmax gradient itself, `∂x = y ⊙ (g − Σ_last g ⊙ y)`: two products, one sum, one
//! subtraction, no `exp`.
//!
//! A burn backend extension ([`burn::backend::backend_extension`]) on `Flex` and `Autodiff`; any
//! other device (WebGPU, tch) keeps burn's softmax ([`softmax_last`] decides).

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind, unary};
use burn::backend::{Autodiff, Backend, Dispatch, Flex, TensorMetadata, backend_extension, tensor::FloatTensor};
use burn::tensor::activation::softmax;
use burn::tensor::{Device, Tensor};

/// Softmax over the last axis as a backend operation.
#[backend_extension(Flex, Autodiff)]
pub trait SoftmaxLastBackend: Backend {
    /// Softmax over the last axis: the backend's own operation.
    fn softmax_last(x: FloatTensor<Self>) -> FloatTensor<Self> {
        let last = x.shape().num_dims() - 1;
        Self::softmax(x, last)
    }
}

impl SoftmaxLastBackend for Flex {}

impl<B: Backend + SoftmaxLastBackend, C: CheckpointStrategy> SoftmaxLastBackend for Autodiff<B, C> {
    fn softmax_last(x: FloatTensor<Self>) -> FloatTensor<Self> {
        /// The backward step; its state is the forward output `y`.
        #[derive(Debug)]
        struct SoftmaxLast;

        impl<B: Backend> Backward<B, 1> for SoftmaxLast {
            type State = B::FloatTensorPrimitive;

            fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
                let y = ops.state;
                unary::<B, _>(ops.parents, ops.node, grads, |g| {
                    let last = y.shape().num_dims() - 1;
                    let gy = B::float_mul(g, y.clone());
                    let sum = B::float_sum_dim(gy.clone(), last);
                    B::float_sub(gy, B::float_mul(y, sum))
                });
            }
        }

        let last = x.shape().num_dims() - 1;
        // The guard first, then the primitive (burn-autodiff's order for a dependent operation).
        let prep = SoftmaxLast.prepare::<C>([x.node()]).compute_bound().stateful();
        let y = B::softmax(x.into_primitive(), last);
        match prep {
            OpsKind::Tracked(prep) => prep.finish(y.clone(), y),
            OpsKind::UnTracked(prep) => prep.finish(y),
        }
    }
}

/// Whether [`softmax_last`] takes the written-out gradient on this device: autodiff over flex.
pub fn has_written_gradient(device: &Device) -> bool {
    device.is_autodiff() && *device == Device::flex()
}

/// Softmax over the last axis of `[batch, heads, queries, keys]` scores: the written-out
/// gradient on autodiff over flex, burn's softmax elsewhere. The same values either way.
pub fn softmax_last(scores: Tensor<4>) -> Tensor<4> {
    if has_written_gradient(&scores.device()) {
        Tensor::from_dispatch(<Dispatch as SoftmaxLastBackend>::softmax_last(scores.into_dispatch()))
    } else {
        softmax(scores, 3)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    fn values(t: Tensor<4>) -> Vec<f32> {
        t.into_data().convert::<f32>().try_to_vec::<f32>().expect("f32 values")
    }

    fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
        assert_eq!(a.len(), b.len());
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
    }

    #[test]
    fn the_written_gradient_is_taken_on_autodiff_flex_only() {
        assert!(has_written_gradient(&Device::flex().autodiff()));
        assert!(!has_written_gradient(&Device::flex()));
    }

    #[test]
    fn values_and_gradients_are_burns_softmax() {
        let device = Device::flex().autodiff();
        // Scores with masked keys at −1e9, as the attention makes them, and one row all masked.
        let raw = Tensor::<4>::random([2, 3, 5, 7], Distribution::Normal(0.0, 3.0), &Device::flex());
        let mut data = values(raw);
        for (i, v) in data.iter_mut().enumerate() {
            if i % 7 == 6 || i / 7 == 4 {
                *v -= 1.0e9;
            }
        }
        let weights = Tensor::<4>::random([2, 3, 5, 7], Distribution::Normal(0.0, 1.0), &Device::flex());
        let run = |ours: bool| {
            let x = Tensor::<4>::from_data(burn::tensor::TensorData::new(data.clone(), [2, 3, 5, 7]), &device)
                .require_grad();
            let y = if ours { softmax_last(x.clone()) } else { softmax(x.clone(), 3) };
            let loss = y.clone().mul(weights.clone().to_device(&device)).sum();
            let grads = loss.backward();
            let grad = x.grad(&grads).expect("a gradient");
            (values(y.inner()), values(grad))
        };
        let (y_ours, g_ours) = run(true);
        let (y_burn, g_burn) = run(false);
        assert!(max_abs_diff(&y_ours, &y_burn) < 1e-6, "values differ by {}", max_abs_diff(&y_ours, &y_burn));
        assert!(max_abs_diff(&g_ours, &g_burn) < 1e-5, "gradients differ by {}", max_abs_diff(&g_ours, &g_burn));
        assert!(g_ours.iter().any(|g| g.abs() > 1e-3), "a gradient that is zero everywhere tests nothing");
    }
}
