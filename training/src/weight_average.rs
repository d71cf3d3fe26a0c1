//! Stochastic weight averaging (Izmailov et al., 2018, "Averaging Weights Leads to Wider Optima
//! and Better Generalization"; ours, not the Scene Transformer paper's): the uniform mean of the
//! weights after every optimiser step from a chosen step on
//! ([`crate::TrainingConfig::average_from_step`]), which the run exports in place of its last
//! weights.
//!
//! Every floating parameter is averaged, the batch norms' running statistics with them (SWA as
//! published recomputes those with one more pass over the training data instead; here they are the
//! mean of the running statistics, like every other value). The mean is kept in `f64`; a
//! checkpoint stores it as an `f32` weights file (`average.stw`) with the number of steps it holds,
//! so a resumed run goes on averaging where it stopped.

use model::SceneTransformer;
use model::artifact::weights::{self, WeightsError};

/// The running mean of a model's weights over consecutive steps.
#[derive(Debug, Clone)]
pub struct WeightAverage {
    /// The mean of every floating parameter, in [`weights::parameter_values`]'s order.
    mean: Vec<f64>,
    /// How many steps' weights the mean holds.
    count: usize,
    /// The step of the first weights in the mean (1-based: the weights after that step).
    first_step: usize,
}

impl WeightAverage {
    /// A mean of one: the weights of `model` after step `step`.
    pub fn start(model: &SceneTransformer, step: usize) -> Self {
        let mean = weights::parameter_values(model).into_iter().map(f64::from).collect();
        WeightAverage { mean, count: 1, first_step: step }
    }

    /// A mean read back from a checkpoint: `model` holds the mean of `count` steps' weights, the
    /// last of them after step `last_step`.
    pub fn resumed(model: &SceneTransformer, count: usize, last_step: usize) -> Self {
        let mut average = Self::start(model, last_step + 1 - count.max(1));
        average.count = count.max(1);
        average
    }

    /// Adds the weights of `model` (after the next step) to the mean.
    pub fn add(&mut self, model: &SceneTransformer) -> Result<(), WeightsError> {
        let values = weights::parameter_values(model);
        if values.len() != self.mean.len() {
            return Err(WeightsError::Record(format!(
                "a model of {} parameter values added to a weight average of {}",
                values.len(),
                self.mean.len()
            )));
        }
        self.count += 1;
        let n = self.count as f64;
        for (m, v) in self.mean.iter_mut().zip(values) {
            *m += (f64::from(v) - *m) / n;
        }
        Ok(())
    }

    /// How many steps' weights the mean holds.
    pub fn count(&self) -> usize {
        self.count
    }

    /// The step whose weights came first into the mean.
    pub fn first_step(&self) -> usize {
        self.first_step
    }

    /// The step whose weights came last into the mean.
    pub fn last_step(&self) -> usize {
        self.first_step + self.count - 1
    }

    /// `template` (any model of the same configuration, e.g. the one being trained) with the
    /// mean in place of its weights, in validation mode on the plain device.
    pub fn model(&self, template: &SceneTransformer) -> Result<SceneTransformer, WeightsError> {
        let values: Vec<f32> = self.mean.iter().map(|&m| m as f32).collect();
        weights::with_parameter_values(template.clone(), &values)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Device;
    use model::ModelConfig;

    fn tiny() -> ModelConfig {
        ModelConfig::new(16, 2, 8).with_num_futures(2).with_ff_multiplier(2)
    }

    #[test]
    fn the_mean_of_three_models_is_their_parameters_mean() {
        let device = Device::flex();
        let config = tiny();
        let models: Vec<SceneTransformer> = (0..3)
            .map(|seed| {
                device.seed(seed);
                config.init(&device)
            })
            .collect();
        let values: Vec<Vec<f32>> = models.iter().map(weights::parameter_values).collect();
        assert_ne!(values[0], values[1], "differently seeded models differ");
        let mut average = WeightAverage::start(&models[0], 10);
        average.add(&models[1]).expect("same model");
        average.add(&models[2]).expect("same model");
        assert_eq!((average.count(), average.first_step(), average.last_step()), (3, 10, 12));
        let mean = weights::parameter_values(&average.model(&models[0]).expect("mean model"));
        assert_eq!(mean.len(), values[0].len());
        for (i, m) in mean.iter().enumerate() {
            let expected = (values[0][i] as f64 + values[1][i] as f64 + values[2][i] as f64) / 3.0;
            assert!((*m as f64 - expected).abs() <= 1e-6 * (1.0 + expected.abs()), "value {i}: {m} vs {expected}");
        }
    }

    #[test]
    fn a_resumed_mean_weighs_its_steps() {
        let device = Device::flex();
        let config = tiny();
        device.seed(1);
        let a = config.init(&device);
        device.seed(2);
        let b = config.init(&device);
        // The mean of three steps' weights all equal to `a`, then `b`: (3a + b) / 4.
        let mut average = WeightAverage::resumed(&a, 3, 20);
        assert_eq!((average.first_step(), average.last_step()), (18, 20));
        average.add(&b).expect("same model");
        let (va, vb) = (weights::parameter_values(&a), weights::parameter_values(&b));
        let mean = weights::parameter_values(&average.model(&a).expect("mean model"));
        for i in 0..mean.len() {
            let expected = (3.0 * va[i] as f64 + vb[i] as f64) / 4.0;
            assert!((mean[i] as f64 - expected).abs() <= 1e-6 * (1.0 + expected.abs()));
        }
    }

    #[test]
    fn a_model_of_another_size_is_refused() {
        let device = Device::flex();
        let small = tiny().init(&device);
        let wider = ModelConfig::new(32, 2, 8).with_num_futures(2).with_ff_multiplier(2).init(&device);
        let mut average = WeightAverage::start(&small, 1);
        let err = average.add(&wider).expect_err("sizes differ");
        assert!(err.to_string().contains("added to a weight average"), "{err}");
        assert_eq!(average.count(), 1, "nothing added");
        let short = weights::with_parameter_values(small, &[0.0; 3]).expect_err("too few values");
        assert!(short.to_string().contains("3 parameter values given"), "{short}");
    }
}
