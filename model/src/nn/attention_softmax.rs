//! The attention softmax of [`super::transformer_layer`] on flex, forward and backward written
//! out (ours, not the paper's: the same function, computed in fewer passes).
//!
//! burn 0.22's autodiff differentiates softmax through its decomposition — a maximum, a
//! subtraction, `exp`, a sum and a division — so a training step holds five score-sized tensors
//! per attention layer and its backward pass runs the division's and `exp`'s gradients, `exp`
//! computed a second time. On the small preset the scores are the largest tensors of a step (the
//! cross-attention to 256 road-graph polylines: 32× the features), and those operations were
//! about a quarter of a training step's profile (README, "Training throughput"). burn-flex's own
//! fused softmax, which replaced them first, calls the C library's scalar `expf` per score (its
//! comment: no SIMD `exp` in its SIMD layer), and that call was the largest item of the step's
//! profile after gemm. Here, over plain slices, one row (the keys of one query) at a time:
//!
//! - forward: the row's maximum, `exp(x − max)` as a polynomial that the compiler vectorises
//!   ([`exp_nonpositive`], within 2 ulp of `f32::exp` on the scores' range), the sum, the scaling;
//! - backward: `∂x = y ⊙ (g − Σ_last g ⊙ y)` in two passes over the row, no `exp`.
//!
//! A burn backend extension ([`burn::backend::backend_extension`]) on `Flex` and `Autodiff`, so
//! both inference and training on flex take it; any other device (WebGPU, tch) keeps burn's
//! softmax ([`softmax_last`] decides). The app's build has no `autodiff` feature and keeps
//! burn's softmax on every device.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind, unary};
use burn::backend::ops::ActivationOps;
use burn::backend::{Autodiff, Backend, Dispatch, Flex, TensorMetadata, backend_extension, tensor::FloatTensor};
use burn::tensor::activation::softmax;
use burn::tensor::{DType, Device, Tensor, TensorData};
use rayon::prelude::*;

/// Softmax over the last axis as a backend operation, with its gradient.
#[backend_extension(Flex, Autodiff)]
pub trait SoftmaxLastBackend: Backend {
    /// Softmax over the last axis. By default the backend's own operation.
    fn softmax_last(x: FloatTensor<Self>) -> FloatTensor<Self> {
        let last = x.shape().num_dims() - 1;
        Self::softmax(x, last)
    }

    /// The gradient at the input of [`Self::softmax_last`] from its output `y` and the gradient
    /// `g` at that output: `y ⊙ (g − Σ_last g ⊙ y)`. By default composed of backend operations.
    fn softmax_last_backward(y: FloatTensor<Self>, g: FloatTensor<Self>) -> FloatTensor<Self> {
        composed_backward::<Self>(y, g)
    }
}

/// `y ⊙ (g − Σ_last g ⊙ y)` composed of `B`'s operations (two products, a sum, a subtraction).
fn composed_backward<B: Backend>(y: FloatTensor<B>, g: FloatTensor<B>) -> FloatTensor<B> {
    let last = y.shape().num_dims() - 1;
    let gy = B::float_mul(g, y.clone());
    let sum = B::float_sum_dim(gy.clone(), last);
    B::float_sub(gy, B::float_mul(y, sum))
}

/// Rows per parallel task, as burn-flex's own softmax splits its rows (not tuned here).
const ROWS_PER_TASK: usize = 64;

impl SoftmaxLastBackend for Flex {
    fn softmax_last(x: FloatTensor<Self>) -> FloatTensor<Self> {
        if x.dtype() != DType::F32 {
            let last = x.shape().num_dims() - 1;
            return Self::softmax(x, last);
        }
        let x = x.to_contiguous();
        let shape = x.shape();
        let row = shape[shape.num_dims() - 1];
        let n = shape.num_elements();
        if n == 0 || row == 0 {
            return x;
        }
        let input = &x.storage::<f32>()[..n];
        let mut output = vec![0.0f32; n];
        output
            .par_chunks_mut(ROWS_PER_TASK * row)
            .zip(input.par_chunks(ROWS_PER_TASK * row))
            .for_each(|(out, inp)| kernels::softmax_rows(inp, out, row));
        FloatTensor::<Flex>::from_data(TensorData::new(output, shape))
    }

    fn softmax_last_backward(y: FloatTensor<Self>, g: FloatTensor<Self>) -> FloatTensor<Self> {
        if y.dtype() != DType::F32 || g.dtype() != DType::F32 || y.shape() != g.shape() {
            return composed_backward::<Self>(y, g);
        }
        let (y, g) = (y.to_contiguous(), g.to_contiguous());
        let shape = y.shape();
        let row = shape[shape.num_dims() - 1];
        let n = shape.num_elements();
        if n == 0 || row == 0 {
            return g;
        }
        let (ys, gs) = (&y.storage::<f32>()[..n], &g.storage::<f32>()[..n]);
        let mut dx = vec![0.0f32; n];
        let chunk = ROWS_PER_TASK * row;
        dx.par_chunks_mut(chunk)
            .zip(ys.par_chunks(chunk).zip(gs.par_chunks(chunk)))
            .for_each(|(out, (y, g))| kernels::softmax_backward_rows(y, g, out, row));
        FloatTensor::<Flex>::from_data(TensorData::new(dx, shape))
    }
}

impl<B: Backend + SoftmaxLastBackend, C: CheckpointStrategy> SoftmaxLastBackend for Autodiff<B, C> {
    fn softmax_last(x: FloatTensor<Self>) -> FloatTensor<Self> {
        /// The backward step; its state is the forward output `y`.
        #[derive(Debug)]
        struct SoftmaxLast;

        impl<B: Backend + SoftmaxLastBackend> Backward<B, 1> for SoftmaxLast {
            type State = B::FloatTensorPrimitive;

            fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
                let y = ops.state;
                unary::<B, _>(ops.parents, ops.node, grads, |g| B::softmax_last_backward(y, g));
            }
        }

        // The guard first, then the primitive (burn-autodiff's order for a dependent operation).
        let prep = SoftmaxLast.prepare::<C>([x.node()]).compute_bound().stateful();
        let y = B::softmax_last(x.into_primitive());
        match prep {
            OpsKind::Tracked(prep) => prep.finish(y.clone(), y),
            OpsKind::UnTracked(prep) => prep.finish(y),
        }
    }
}

/// Whether [`softmax_last`] takes the written-out kernels on this device: flex, with or
/// without autodiff.
pub fn has_written_softmax(device: &Device) -> bool {
    *device == Device::flex()
}

/// Softmax over the last axis of `[batch, heads, queries, keys]` scores: the written-out
/// kernels on flex, burn's softmax elsewhere. The same values either way (within rounding).
pub fn softmax_last(scores: Tensor<4>) -> Tensor<4> {
    if has_written_softmax(&scores.device()) {
        Tensor::from_dispatch(<Dispatch as SoftmaxLastBackend>::softmax_last(scores.into_dispatch()))
    } else {
        softmax(scores, 3)
    }
}

/// `exp(x)` for `x ≤ 0`, branch-free so that a loop over a row vectorises: `x = n ln 2 + r` with
/// `|r| ≤ ln 2 / 2`, `exp(r)` by the polynomial of Cephes' `expf` (relative error below 2e-7
/// there), `2ⁿ` built in the exponent bits. Plain products and sums, no `mul_add`: without FMA
/// in the target that would be a library call per element. Below `ln(2⁻¹²⁶)` (the smallest normal
/// float) it returns 0, where `f32::exp` returns a subnormal under 1.2e-38 (a masked key's weight
/// either way); a NaN stays NaN. For `x > 0` it is not defined (the softmax never asks).
#[inline(always)]
pub fn exp_nonpositive(x: f32) -> f32 {
    const LOWEST: f32 = -87.336_55; // ln(2⁻¹²⁶)
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4; // 0.693359375, exact in 12 bits
    const LN2_LO: f32 = -2.121_944_4e-4;
    // 1.5 · 2²³: adding it rounds to an integer held in the low mantissa bits.
    const ROUND: f32 = 12_582_912.0;
    let clamped = if x < LOWEST { LOWEST } else { x };
    let t = clamped * LOG2E + ROUND;
    let n = t - ROUND;
    let r = (clamped - n * LN2_HI) - n * LN2_LO;
    let mut p = 1.987_569_1e-4_f32;
    p = p * r + 1.398_2e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 0.5;
    let e = (p * r * r + r) + 1.0;
    // t's bits are ROUND's plus n: (n + 127) << 23 is 2ⁿ.
    let scale = f32::from_bits(t.to_bits().wrapping_sub(ROUND.to_bits() - 127) << 23);
    if x < LOWEST { 0.0 } else { e * scale }
}

/// The row kernels over plain slices, compiled twice on x86-64 (baseline and AVX2 + FMA, chosen
/// at run time) so that the loops vectorise where the CPU allows.
mod kernels {
    use super::exp_nonpositive;

    /// Lanes of the partial maxima and sums (one AVX register of f32).
    const LANES: usize = 8;

    #[inline(always)]
    fn row_max(x: &[f32]) -> f32 {
        let mut acc = [f32::NEG_INFINITY; LANES];
        let chunks = x.chunks_exact(LANES);
        let tail = chunks.remainder();
        for c in chunks {
            for (a, &v) in acc.iter_mut().zip(c) {
                *a = if v > *a { v } else { *a };
            }
        }
        tail.iter().chain(acc.iter()).fold(f32::NEG_INFINITY, |m, &v| if v > m { v } else { m })
    }

    #[inline(always)]
    fn row_dot(a: &[f32], b: &[f32]) -> f32 {
        let mut acc = [0.0f32; LANES];
        let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
        let tail: f32 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
        for (x, y) in ca.zip(cb) {
            for ((s, &x), &y) in acc.iter_mut().zip(x).zip(y) {
                *s += x * y;
            }
        }
        acc.iter().sum::<f32>() + tail
    }

    #[inline(always)]
    fn row_sum(x: &[f32]) -> f32 {
        let mut acc = [0.0f32; LANES];
        let chunks = x.chunks_exact(LANES);
        let tail: f32 = chunks.remainder().iter().sum();
        for c in chunks {
            for (s, &v) in acc.iter_mut().zip(c) {
                *s += v;
            }
        }
        acc.iter().sum::<f32>() + tail
    }

    #[inline(always)]
    fn softmax_rows_generic(input: &[f32], output: &mut [f32], row: usize) {
        for (x, y) in input.chunks_exact(row).zip(output.chunks_exact_mut(row)) {
            let max = row_max(x);
            for (y, &x) in y.iter_mut().zip(x) {
                *y = exp_nonpositive(x - max);
            }
            let inv = 1.0 / row_sum(y);
            for y in y.iter_mut() {
                *y *= inv;
            }
        }
    }

    #[inline(always)]
    fn softmax_backward_rows_generic(y: &[f32], g: &[f32], dx: &mut [f32], row: usize) {
        for ((y, g), dx) in y.chunks_exact(row).zip(g.chunks_exact(row)).zip(dx.chunks_exact_mut(row)) {
            let dot = row_dot(g, y);
            for ((dx, &y), &g) in dx.iter_mut().zip(y).zip(g) {
                *dx = y * (g - dot);
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn softmax_rows_avx2(input: &[f32], output: &mut [f32], row: usize) {
        softmax_rows_generic(input, output, row)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn softmax_backward_rows_avx2(y: &[f32], g: &[f32], dx: &mut [f32], row: usize) {
        softmax_backward_rows_generic(y, g, dx, row)
    }

    #[cfg(target_arch = "x86_64")]
    fn has_avx2() -> bool {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }

    /// Softmax of each `row`-long row of `input` into `output` (whole rows only).
    pub fn softmax_rows(input: &[f32], output: &mut [f32], row: usize) {
        assert!(input.len() == output.len() && input.len().is_multiple_of(row), "softmax_rows: whole rows");
        #[cfg(target_arch = "x86_64")]
        if has_avx2() {
            // SAFETY: the CPU has AVX2 and FMA (checked just above).
            return unsafe { softmax_rows_avx2(input, output, row) };
        }
        softmax_rows_generic(input, output, row)
    }

    /// The softmax gradient of each row: `dx = y ⊙ (g − Σ g ⊙ y)` (whole rows only).
    pub fn softmax_backward_rows(y: &[f32], g: &[f32], dx: &mut [f32], row: usize) {
        assert!(
            y.len() == g.len() && y.len() == dx.len() && y.len().is_multiple_of(row),
            "softmax_backward_rows: whole rows"
        );
        #[cfg(target_arch = "x86_64")]
        if has_avx2() {
            // SAFETY: the CPU has AVX2 and FMA (checked just above).
            return unsafe { softmax_backward_rows_avx2(y, g, dx, row) };
        }
        softmax_backward_rows_generic(y, g, dx, row)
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
    fn the_written_softmax_is_taken_on_flex_with_or_without_autodiff() {
        assert!(has_written_softmax(&Device::flex().autodiff()));
        assert!(has_written_softmax(&Device::flex()));
    }

    #[test]
    fn exp_is_the_standard_one_within_two_ulp() {
        let mut worst = 0.0f32;
        for i in 0..=2_000_000 {
            let x = -90.0 * i as f32 / 2_000_000.0;
            let (ours, std) = (exp_nonpositive(x), x.exp());
            if std >= f32::MIN_POSITIVE {
                let ulp = (ours.to_bits() as i64 - std.to_bits() as i64).unsigned_abs() as f32;
                worst = worst.max(ulp);
            } else {
                assert!(ours == 0.0 || (ours - std).abs() < 1.2e-38, "exp({x}) = {ours}, not {std}");
            }
        }
        assert!(worst <= 2.0, "exp is {worst} ulp off");
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert_eq!(exp_nonpositive(-1.0e9), 0.0);
        assert!(exp_nonpositive(f32::NAN).is_nan());
    }

    /// Scores `[2, 3, 5, keys]` with masked keys at −1e9, as the attention makes them, and one
    /// row all masked.
    fn scores(keys: usize) -> Vec<f32> {
        let raw = Tensor::<4>::random([2, 3, 5, keys], Distribution::Normal(0.0, 3.0), &Device::flex());
        let mut data = values(raw);
        for (i, v) in data.iter_mut().enumerate() {
            if i % keys == keys - 1 || (i / keys) % 5 == 4 {
                *v -= 1.0e9;
            }
        }
        data
    }

    #[test]
    fn values_and_gradients_are_burns_softmax() {
        let device = Device::flex().autodiff();
        // Rows shorter than the kernels' lanes, a lane multiple with a tail, and the small
        // preset's road graph.
        for keys in [7, 37, 256] {
            let data = scores(keys);
            let shape = [2, 3, 5, keys];
            let weights = Tensor::<4>::random(shape, Distribution::Normal(0.0, 1.0), &Device::flex());
            let run = |ours: bool| {
                let x = Tensor::<4>::from_data(TensorData::new(data.clone(), shape), &device).require_grad();
                let y = if ours { softmax_last(x.clone()) } else { softmax(x.clone(), 3) };
                let loss = y.clone().mul(weights.clone().to_device(&device)).sum();
                let grads = loss.backward();
                let grad = x.grad(&grads).expect("a gradient");
                (values(y.inner()), values(grad))
            };
            let (y_ours, g_ours) = run(true);
            let (y_burn, g_burn) = run(false);
            let (dy, dg) = (max_abs_diff(&y_ours, &y_burn), max_abs_diff(&g_ours, &g_burn));
            assert!(dy < 1e-6, "{keys} keys: values differ by {dy}");
            assert!(dg < 1e-5, "{keys} keys: gradients differ by {dg}");
            assert!(g_ours.iter().any(|g| g.abs() > 1e-3), "a gradient that is zero everywhere tests nothing");
            // Masked keys get no weight; every row sums to 1.
            for (i, row) in y_ours.chunks(keys).enumerate() {
                if i % 5 != 4 {
                    assert!(row[keys - 1] == 0.0, "a masked key has weight {}", row[keys - 1]);
                }
                let sum: f32 = row.iter().sum();
                assert!((sum - 1.0).abs() < 1e-5, "row {i} sums to {sum}");
            }
        }
    }

    #[test]
    fn inference_on_flex_gives_burns_softmax() {
        let data = scores(37);
        let x = Tensor::<4>::from_data(TensorData::new(data, [2, 3, 5, 37]), &Device::flex());
        let (ours, burn) = (values(softmax_last(x.clone())), values(softmax(x, 3)));
        assert!(max_abs_diff(&ours, &burn) < 1e-6, "values differ by {}", max_abs_diff(&ours, &burn));
    }

    #[test]
    fn a_non_contiguous_input_is_read_in_its_logical_order() {
        let data = scores(20);
        let x = Tensor::<4>::from_data(TensorData::new(data, [2, 3, 5, 20]), &Device::flex());
        // Keys and queries swapped: a strided view, the softmax then over the former queries.
        let t = x.swap_dims(2, 3);
        let (ours, burn) = (values(softmax_last(t.clone())), values(softmax(t, 3)));
        assert!(max_abs_diff(&ours, &burn) < 1e-6, "values differ by {}", max_abs_diff(&ours, &burn));
    }
}
