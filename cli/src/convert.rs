//! `scene-transformer convert`: a model (weights + card) stored again at another precision, and
//! how far that moves its predictions. The release bundle serves the shipped models in f16
//! (half the bytes over the wire) only because this measures the change as negligible.

use crate::eval::card_beside;
use crate::scene_sets::scene_set;
use anyhow::Context;
use burn::tensor::Device;
use data::synthetic::Split;
use model::ModelConfig;
use model::SceneTransformer;
use model::artifact::model_card::CARD_FILE_SUFFIX;
use model::artifact::weights::{self, Precision};
use model::input::masks::TaskMask;
use model::output::forecast::Forecast;
use std::path::PathBuf;
use training::SceneSet;
use training::evaluate::{EvalOptions, predict_with_masks};

#[derive(clap::Args)]
pub struct ConvertArgs {
    /// Weights files (`.stw`), each with its model card beside it.
    #[arg(required = true)]
    weights: Vec<PathBuf>,
    /// The precision to store them at.
    #[arg(long)]
    precision: Precision,
    /// Where the converted weights and cards go (same file names).
    #[arg(long)]
    out: PathBuf,
    /// Scene directories to measure the change on: every scene under MP, CMP and GCP, both
    /// heads, every future, agent and step (repeatable).
    #[arg(long = "scenes", value_name = "DIR")]
    scene_dirs: Vec<PathBuf>,
    /// CPU backend.
    #[arg(long, value_enum, default_value = "flex")]
    backend: crate::backend::Backend,
}

/// How far two forecasts of the same agents lie apart.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct Change {
    /// Points compared.
    pub points: usize,
    /// Largest distance between corresponding future points (metres, x–y).
    pub max_m: f64,
    /// Sum of the distances (for the mean).
    pub sum_m: f64,
    /// Largest change of a future's probability (joint and per agent).
    pub max_probability: f64,
}

impl Change {
    /// One line: the scenes, the points compared, the largest and mean move, the largest
    /// probability change.
    pub fn describe(&self, scenes: usize) -> String {
        format!(
            "  predictions moved on {scenes} scenes (MP, CMP, GCP; both heads; {} future points): max {:.5} m, mean {:.6} m; largest probability change {:.6}",
            self.points,
            self.max_m,
            self.mean_m(),
            self.max_probability
        )
    }

    pub fn mean_m(&self) -> f64 {
        if self.points == 0 { 0.0 } else { self.sum_m / self.points as f64 }
    }

    /// Adds the differences between `a` and `b` (the same agents, futures and steps).
    pub fn add(&mut self, a: &Forecast, b: &Forecast) -> anyhow::Result<()> {
        anyhow::ensure!(a.agents.len() == b.agents.len(), "the two forecasts have different agents");
        for (x, y) in a.agents.iter().zip(&b.agents) {
            anyhow::ensure!(x.agent == y.agent && x.positions.len() == y.positions.len(), "forecasts differ in shape");
            for (fx, fy) in x.positions.iter().zip(&y.positions) {
                for (p, q) in fx.iter().zip(fy) {
                    let d = f64::from(p[0] - q[0]).hypot(f64::from(p[1] - q[1]));
                    self.points += 1;
                    self.sum_m += d;
                    self.max_m = self.max_m.max(d);
                }
            }
            for (p, q) in x.probabilities.iter().zip(&y.probabilities) {
                self.max_probability = self.max_probability.max(f64::from((p - q).abs()));
            }
        }
        for (p, q) in a.joint.iter().flatten().zip(b.joint.iter().flatten()) {
            self.max_probability = self.max_probability.max(f64::from((p - q).abs()));
        }
        Ok(())
    }
}

pub fn run(args: ConvertArgs) -> anyhow::Result<()> {
    let device = args.backend.device();
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let set = if args.scene_dirs.is_empty() { None } else { Some(scene_set(&args.scene_dirs, None, Split::Test, 0)?) };
    for path in &args.weights {
        let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        let (config, model) = weights::from_bytes(&bytes, &device).with_context(|| format!("{}", path.display()))?;
        let mut card = card_beside(path)?.with_context(|| format!("no model card beside {}", path.display()))?;
        let converted = weights::to_bytes(&model, &config, args.precision)?;
        let name = path.file_name().context("a weights path names a file")?;
        let out_weights = args.out.join(name);
        anyhow::ensure!(
            std::fs::canonicalize(path).ok() != std::fs::canonicalize(&out_weights).ok(),
            "--out would overwrite {} itself",
            path.display()
        );
        std::fs::write(&out_weights, &converted).with_context(|| format!("cannot write {}", out_weights.display()))?;
        card.precision = args.precision;
        let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
        let out_card = args.out.join(format!("{stem}{CARD_FILE_SUFFIX}"));
        std::fs::write(&out_card, card.to_json()).with_context(|| format!("cannot write {}", out_card.display()))?;
        println!(
            "{}: {} bytes ({:?}) -> {} bytes ({:?}): {}",
            path.display(),
            bytes.len(),
            weights::read_header(&bytes)?.precision,
            converted.len(),
            args.precision,
            out_weights.display()
        );
        let Some(set) = &set else { continue };
        let (other_config, other) = weights::from_bytes(&converted, &device)?;
        let change = prediction_change((&model, &config), (&other, &other_config), set, &device)?;
        println!("{}", change.describe(set.len()));
    }
    Ok(())
}

/// How far model `b` moves the predictions of model `a` on every scene of `set`: under MP and,
/// where the scene has an AV, CMP and GCP on it; both heads, every future, agent and step.
pub fn prediction_change(
    (a, a_config): (&SceneTransformer, &ModelConfig),
    (b, b_config): (&SceneTransformer, &ModelConfig),
    set: &SceneSet,
    device: &Device,
) -> anyhow::Result<Change> {
    let mut change = Change::default();
    let options = EvalOptions { batch_size: 8, ..EvalOptions::default() };
    for i in 0..set.len() {
        let scene = a_config.prepare(&set.get(i)?);
        let mut masks = vec![TaskMask::motion_prediction(&scene)];
        if let Some(av) = scene.av {
            masks.push(TaskMask::conditional(&scene, &[av]));
            masks.push(TaskMask::goal_conditioned(&scene, &[av]));
        }
        let scenes = vec![scene.clone(); masks.len()];
        let scored = vec![scene.to_predict.clone(); masks.len()];
        let p = predict_with_masks(a, a_config, &scenes, &masks, &scored, &options, device)?;
        let q = predict_with_masks(b, b_config, &scenes, &masks, &scored, &options, device)?;
        for (p, q) in p.iter().zip(&q) {
            change.add(&p.joint, &q.joint)?;
            change.add(&p.marginal, &q.marginal)?;
        }
    }
    Ok(change)
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::output::forecast::AgentForecast;

    fn forecast(x: f32, p: f32) -> Forecast {
        Forecast {
            agents: vec![AgentForecast {
                agent: 3,
                positions: vec![vec![[x, 0.0, 0.0], [1.0, 1.0, 0.0]], vec![[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]],
                headings: vec![vec![0.0; 2]; 2],
                scales: vec![vec![[1.0, 1.0]; 2]; 2],
                probabilities: vec![p, 1.0 - p],
            }],
            joint: Some(vec![p, 1.0 - p]),
        }
    }

    #[test]
    fn the_change_is_the_largest_and_mean_point_distance_and_probability_change() {
        let mut change = Change::default();
        change.add(&forecast(0.0, 0.5), &forecast(0.0, 0.5)).unwrap();
        assert_eq!((change.points, change.max_m, change.max_probability), (4, 0.0, 0.0));
        change.add(&forecast(3.0, 0.5), &forecast(0.0, 0.75)).unwrap();
        assert_eq!(change.points, 8);
        assert!((change.max_m - 3.0).abs() < 1e-9 && (change.mean_m() - 3.0 / 8.0).abs() < 1e-9);
        assert!((change.max_probability - 0.25).abs() < 1e-6);
        let mut other = forecast(0.0, 0.5);
        other.agents[0].agent = 4;
        assert!(change.add(&forecast(0.0, 0.5), &other).is_err(), "different agents are refused");
    }
}
