//! The optimiser step: burn's Adam after clipping the gradients to a global norm (the norm of all
//! gradients together, as TensorFlow's `clip_by_global_norm`; burn's own clipping is per tensor).

use burn::module::{Module, ModuleVisitor, Param, ParamId};
use burn::optim::GradientsParams;
use burn::tensor::Tensor;

struct SquaredNorm<'a> {
    grads: &'a GradientsParams,
    total: Option<Tensor<1>>,
}

impl ModuleVisitor for SquaredNorm<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.get::<D>(param.id) {
            let s = g.powi_scalar(2).sum();
            self.total = Some(match self.total.take() {
                Some(t) => t.add(s),
                None => s,
            });
        }
    }
}

struct Scale<'a> {
    grads: &'a mut GradientsParams,
    factor: f64,
    seen: Vec<ParamId>,
}

impl ModuleVisitor for Scale<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if self.seen.contains(&param.id) {
            return;
        }
        if let Some(g) = self.grads.remove::<D>(param.id) {
            self.grads.register(param.id, g.mul_scalar(self.factor));
            self.seen.push(param.id);
        }
    }
}

/// The global L2 norm of `grads` over the parameters of `module`.
pub fn global_norm<M: Module>(module: &M, grads: &GradientsParams) -> f64 {
    let mut norm = SquaredNorm { grads, total: None };
    module.visit(&mut norm);
    norm.total.map_or(0.0, |t| (t.into_scalar::<f32>() as f64).sqrt())
}

/// Multiplies every gradient of `module`'s parameters in `grads` by `factor`.
pub fn scale_gradients<M: Module>(module: &M, grads: &mut GradientsParams, factor: f64) {
    module.visit(&mut Scale { grads, factor, seen: Vec::new() });
}

/// Scales `grads` so their global norm is at most `max_norm`; returns the norm before clipping.
pub fn clip_global_norm<M: Module>(module: &M, grads: &mut GradientsParams, max_norm: f64) -> f64 {
    let norm = global_norm(module, grads);
    if norm.is_finite() && norm > max_norm {
        scale_gradients(module, grads, max_norm / norm);
    }
    norm
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::{Linear, LinearConfig};
    use burn::tensor::Device;

    #[test]
    fn clipping_scales_to_the_global_norm() {
        let device = Device::flex().autodiff();
        let linear: Linear = LinearConfig::new(3, 2).init(&device);
        let x = Tensor::<2>::from_floats([[10.0, 20.0, 30.0]], &device);
        let loss = linear.forward(x).sum().mul_scalar(100.0);
        let mut grads = GradientsParams::from_grads(loss.backward(), &linear);
        let before = global_norm(&linear, &grads);
        assert!(before > 5.0, "norm {before}");
        let reported = clip_global_norm(&linear, &mut grads, 5.0);
        assert!((reported - before).abs() < 1e-6 * before);
        let after = global_norm(&linear, &grads);
        assert!((after - 5.0).abs() < 1e-3, "clipped norm {after}");
        // Below the threshold nothing changes.
        let again = clip_global_norm(&linear, &mut grads, 10.0);
        assert!((global_norm(&linear, &grads) - again).abs() < 1e-6);
    }
}
