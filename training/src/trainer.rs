//! The training loop: batches from [`crate::sampler`], the paper's loss, global-norm clipping,
//! Adam with linear warm-up, a JSON-lines metrics log, validation every N steps and atomic
//! checkpoints every N steps, resumable to the step.

use crate::best_checkpoint::{self, BestValidation};
use crate::checkpoint::{self, CheckpointError, CheckpointState};
use crate::config::TrainingConfig;
use crate::dataset::SceneSet;
use crate::evaluate::{EvalOptions, EvalReport, evaluate};
use crate::optimizer::clip_global_norm;
use crate::reaction_loss::{ReactionFutures, ReactionTerm};
use crate::sampler::{SampleError, Sampler};
use crate::shards::{StepGradients, StepLoss, step_gradients};
use crate::weight_average::WeightAverage;
use burn::module::Module;
use burn::optim::AdamConfig;
use burn::tensor::{Bytes, Device};
use model::SceneTransformer;
use model::nn::loss::LossConfig;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Why training stopped.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("invalid training config: {0}")]
    Config(String),
    #[error(transparent)]
    Sample(#[from] SampleError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{0} has checkpoints of an earlier run: pass --resume to continue it, or choose another directory")]
    RunExists(PathBuf),
    #[error(
        "--resume: {path} was written for another configuration; a run continues with the config it started with (only --steps and the learning-rate decay may change)"
    )]
    ConfigChanged { path: PathBuf },
    #[error("the training set is empty")]
    EmptyTrainingSet,
    #[error("loss became {value} at step {step}; lower the learning rate or check the data")]
    NonFinite { step: usize, value: f32 },
    #[error("optimizer state: {0}")]
    Optimizer(String),
    #[error("--init {path}: {reason}")]
    InitWeights { path: PathBuf, reason: String },
    #[error("weight average: {0}")]
    Average(#[from] model::artifact::weights::WeightsError),
    #[error("{0}")]
    KeepBest(String),
}

/// One logged optimiser step.
#[derive(Debug, Clone, Serialize)]
pub struct StepRecord {
    pub step: usize,
    pub loss: f32,
    pub regression: f32,
    pub classification: f32,
    /// The counterfactual pairs' reaction loss (unweighted; 0 without `reaction_weight`).
    pub reaction: f32,
    /// The road loss (unweighted; 0 without `road_weight`).
    pub road: f32,
    /// The goal path loss (unweighted; 0 without `goal_path_weight`).
    pub goal_path: f32,
    pub learning_rate: f64,
    pub grad_norm: f64,
    pub scenes_per_second: f64,
    pub elapsed_seconds: f64,
    /// Share of this segment's wall time the step waited for its scenes' features (scene
    /// preparation, features and anchors run on another thread, two steps ahead at most).
    pub input_share: f64,
}

/// One validation.
#[derive(Debug, Clone, Serialize)]
pub struct ValidationRecord {
    pub step: usize,
    pub metrics: BTreeMap<String, f64>,
}

/// Hooks for progress display.
pub trait Observer {
    fn start(&mut self, _first_step: usize, _total_steps: usize) {}
    fn step(&mut self, _record: &StepRecord) {}
    fn validation(&mut self, _record: &ValidationRecord) {}
    fn checkpoint(&mut self, _step: usize, _dir: &Path) {}
}

/// An observer that shows nothing.
pub struct Silent;
impl Observer for Silent {}

/// What a finished run gives.
pub struct TrainOutcome {
    /// The trained model (validation mode, on the plain device): the weight average when the
    /// run keeps one ([`TrainingConfig::average_from_step`]), else the last weights.
    pub model: SceneTransformer,
    /// The steps whose weights [`Self::model`] averages (the weights after each), if it does.
    pub averaged: Option<std::ops::RangeInclusive<usize>>,
    pub steps: usize,
    /// Training seconds over all segments of the run.
    pub wall_seconds: f64,
    /// Training throughput of this segment.
    pub scenes_per_second: f64,
    /// The last validation, if a validation set was given (of the last or averaged weights).
    pub validation: Option<ValidationRecord>,
    /// With [`TrainingConfig::keep_best`]: the validation of the kept weights, [`Self::model`]
    /// ([`crate::best_checkpoint`]).
    pub best: Option<BestValidation>,
}

/// The headline figures of an evaluation, keyed `metric@horizon` (and `cv_` for the baseline).
pub fn headline_metrics(report: &EvalReport) -> BTreeMap<String, f64> {
    let mut out = BTreeMap::new();
    for (prefix, r) in [("", &report.model), ("cv_", &report.constant_velocity)] {
        for row in r.marginal.iter().filter(|r| r.kind == "all") {
            for (name, v) in [("minADE", row.min_ade), ("minFDE", row.min_fde), ("MR", row.miss_rate), ("mAP", row.map)]
            {
                if let Some(v) = v {
                    out.insert(format!("{prefix}{name}@{}", row.horizon), v);
                }
            }
        }
        for row in &r.joint {
            for (name, v) in [("minSADE", row.min_sade), ("minSFDE", row.min_sfde), ("SMR", row.smr)] {
                if let Some(v) = v {
                    out.insert(format!("{prefix}{name}@{}", row.horizon), v);
                }
            }
        }
        if let Some(rate) = r.overlap.rate {
            out.insert(format!("{prefix}overlapRate"), rate);
        }
    }
    out
}

struct MetricsLog {
    path: PathBuf,
    file: std::fs::File,
}

impl MetricsLog {
    /// Opens the log; on resume, drops the lines of steps after `keep_through`.
    fn open(run: &Path, keep_through: Option<usize>) -> Result<MetricsLog, TrainError> {
        let path = run.join("metrics.jsonl");
        let io = |source| TrainError::Io { path: path.clone(), source };
        if let Some(last) = keep_through {
            let text = std::fs::read_to_string(&path).unwrap_or_default();
            let kept: String = text
                .lines()
                .filter(|l| {
                    serde_json::from_str::<serde_json::Value>(l)
                        .ok()
                        .and_then(|v| v.get("step").and_then(|s| s.as_u64()))
                        .is_some_and(|s| s as usize <= last)
                })
                .map(|l| format!("{l}\n"))
                .collect();
            checkpoint::write_atomically(&path, kept.as_bytes())?;
        } else {
            std::fs::write(&path, b"").map_err(io)?;
        }
        let file = std::fs::OpenOptions::new().append(true).open(&path).map_err(io)?;
        Ok(MetricsLog { path, file })
    }

    fn write<T: Serialize>(&mut self, kind: &str, record: &T) -> Result<(), TrainError> {
        let mut value = serde_json::to_value(record).expect("records serialise");
        value["kind"] = serde_json::Value::from(kind);
        writeln!(self.file, "{value}").map_err(|source| TrainError::Io { path: self.path.clone(), source })
    }
}

/// Trains per `config` on `train`, validating on `validation`, in the run directory `run`.
/// With `resume`, continues from the newest checkpoint of `run` (same config required).
pub fn train(
    config: &TrainingConfig,
    train_set: &SceneSet,
    validation: Option<&SceneSet>,
    run: &Path,
    resume: bool,
    device: &Device,
    observer: &mut dyn Observer,
) -> Result<TrainOutcome, TrainError> {
    config.check().map_err(TrainError::Config)?;
    if train_set.is_empty() {
        return Err(TrainError::EmptyTrainingSet);
    }
    if config.keep_best.is_some() && validation.is_none() {
        return Err(TrainError::Config("keep_best needs a validation set to keep the best weights by".into()));
    }
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| TrainError::Io { path, source }
    };
    std::fs::create_dir_all(run).map_err(io(run))?;
    let config_path = run.join("training.json");
    let config_json = serde_json::to_string_pretty(config).expect("config serialises");
    if resume {
        if let Ok(existing) = std::fs::read_to_string(&config_path) {
            // Everything but the step count, the decay, the weight average's start and the shards
            // must match: a resumed run may be extended, annealed, averaged and spread over
            // another number of threads (fields an older config lacks count as their defaults).
            let without_steps = |text: &str| {
                let mut v: serde_json::Value = serde_json::from_str(text).unwrap_or_default();
                TrainingConfig::fill_defaults(&mut v);
                if let Some(o) = v.as_object_mut() {
                    for schedule in
                        ["steps", "decay_from_step", "decay_final_fraction", "average_from_step", "shards", "keep_best"]
                    {
                        o.remove(schedule);
                    }
                }
                v
            };
            if without_steps(&existing) != without_steps(&config_json) {
                return Err(TrainError::ConfigChanged { path: config_path });
            }
        }
    } else if checkpoint::checkpoints_dir(run).join("latest").exists() {
        return Err(TrainError::RunExists(run.to_path_buf()));
    }
    checkpoint::write_atomically(&config_path, config_json.as_bytes())?;

    let ad = device.clone().autodiff();
    ad.seed(config.seed);
    let mut model = config.model.init(&ad);
    if let Some(path) = &config.init_weights {
        let path = PathBuf::from(path);
        let bytes = std::fs::read(&path).map_err(io(&path))?;
        // Weights without the anchor inputs this run's model has get new ones (at zero by
        // default: the run starts from the same predictions; `model::ModelConfig::anchor_inputs`).
        let adds_anchor_inputs = config.model.anchor_inputs
            && model::artifact::weights::read_header(&bytes).is_ok_and(|h| !h.config.anchor_inputs);
        let expected = config.model.clone().with_anchor_inputs(config.model.anchor_inputs && !adds_anchor_inputs);
        model = model::artifact::weights::load(&bytes, &expected, &ad)
            .map_err(|e| TrainError::InitWeights { path: path.clone(), reason: e.to_string() })?;
        if adds_anchor_inputs {
            model = model.with_anchor_inputs(config.anchor_input_init_scale, &ad);
        }
    } else if config.model.anchor_inputs && config.anchor_input_init_scale != 0.0 {
        model = model.with_anchor_inputs(config.anchor_input_init_scale, &ad);
    }
    if config.reset_scale_outputs {
        model = model.with_scale_outputs_reset();
    }
    let mut optim = AdamConfig::new().with_beta_1(config.beta_1).with_beta_2(config.beta_2).init();
    let (mut start, mut elapsed_before) = (0usize, 0.0f64);
    let mut average: Option<WeightAverage> = None;
    if resume && let Some(ckpt) = checkpoint::load_latest(run, &config.model, &ad)? {
        // A mean the checkpoint holds goes on unless the resumed config averages from a later
        // step than its first (or not at all); then it starts again where the config says.
        average = ckpt
            .average
            .map(|mean| WeightAverage::resumed(&mean, ckpt.state.averaged_steps, ckpt.state.step))
            .filter(|a| config.average_from_step > 0 && a.first_step() >= config.average_from_step);
        model = ckpt.model;
        optim = optim
            .from_bytes(Bytes::from_bytes_vec(ckpt.optimizer))
            .map_err(|e| TrainError::Optimizer(format!("{}: {e}", ckpt.dir.display())))?;
        start = ckpt.state.step;
        elapsed_before = ckpt.state.elapsed_seconds;
    }
    let mut log = MetricsLog::open(run, resume.then_some(start))?;
    // The best a resumed run had seen by its checkpoint's step, by the metric it keeps now; any
    // other (a fresh run's leftover, a later step's, another metric's) goes. A run that keeps
    // none leaves the directory alone.
    let mut best = None;
    if let Some(spec) = &config.keep_best {
        if resume {
            // (The same metric: the name resolves to it among that validation's own figures.)
            best = best_checkpoint::read(run)?
                .filter(|b| b.step <= start && best_checkpoint::resolve(spec, &b.metrics).is_ok_and(|m| m == b.metric));
        }
        if best.is_none() {
            best_checkpoint::remove(run)?;
        }
    }
    let keep_if_best =
        |model: &SceneTransformer, v: &ValidationRecord, best: &mut Option<BestValidation>| -> Result<(), TrainError> {
            let Some(spec) = &config.keep_best else { return Ok(()) };
            if best.as_ref().is_some_and(|b| !b.beaten_by(&v.metrics)) {
                return Ok(());
            }
            let metric = best_checkpoint::resolve(spec, &v.metrics).map_err(TrainError::KeepBest)?;
            let kept = BestValidation { step: v.step, value: v.metrics[&metric], metric, metrics: v.metrics.clone() };
            best_checkpoint::save(run, model, &config.model, &kept)?;
            *best = Some(kept);
            Ok(())
        };
    let loss_config = StepLoss {
        loss: LossConfig::new(config.loss)
            .with_classification_weight(config.classification_weight)
            .with_label_smoothing(config.label_smoothing)
            .with_laplace_target_scale(config.laplace_target_scale),
        reaction_weight: config.reaction_weight,
        reaction: ReactionTerm {
            futures: if config.reaction_best_future { ReactionFutures::Best } else { ReactionFutures::Every },
            still_weight: if config.reaction_reacting_only { 0.0 } else { config.reaction_still_weight },
            huber_delta: config.reaction_huber_delta,
        },
        pair_minimum: config.pair_minimum,
        road_weight: config.road_weight,
        goal_path_weight: config.goal_path_weight,
        kind_weights: config.kind_weight_table(),
    };
    let warmup = config.warmup_steps(train_set.len());
    let eval_options = EvalOptions { horizons: config.validation_horizons.clone(), ..EvalOptions::default() };
    let validate = |model: &SceneTransformer, step: usize| -> Result<Option<ValidationRecord>, TrainError> {
        let Some(set) = validation else { return Ok(None) };
        let report = evaluate(model, &config.model, config.loss, set, &eval_options, device)?;
        Ok(Some(ValidationRecord { step, metrics: headline_metrics(&report) }))
    };

    let sampler = Sampler::new(config, train_set)?;
    observer.start(start, config.steps);
    let began = Instant::now();
    let mut last_validation = None;
    let mut input_seconds = 0.0f64;
    std::thread::scope(|scope| -> Result<(), TrainError> {
        // The next steps' features are built beside the running step (two steps ahead at most).
        let (next, features) = std::sync::mpsc::sync_channel(2);
        let sampler = &sampler;
        scope.spawn(move || {
            for step in start..config.steps {
                if next.send(sampler.step_features(step)).is_err() {
                    break; // training stopped
                }
            }
        });
        for step in start..config.steps {
            let waiting = Instant::now();
            let step_features = features.recv().expect("the feature thread runs to the last step")?;
            input_seconds += waiting.elapsed().as_secs_f64();
            let StepGradients { mut grads, loss: value, regression, classification, reaction, road, goal_path } =
                step_gradients(&model, &step_features, config.shards, config.model.embedding_dim, &loss_config, &ad)
                    .map_err(SampleError::from)?;
            if !value.is_finite() {
                return Err(TrainError::NonFinite { step: step + 1, value });
            }
            let grad_norm = clip_global_norm(&model, &mut grads, config.grad_clip_norm);
            let learning_rate = config.learning_rate_at(step + 1, warmup);
            model = optim.step(learning_rate, model.clone(), grads);
            let done = step + 1;
            if config.average_from_step > 0 && done >= config.average_from_step {
                match &mut average {
                    Some(mean) => mean.add(&model)?,
                    None => average = Some(WeightAverage::start(&model, done)),
                }
            }
            let seconds = began.elapsed().as_secs_f64();
            let record = StepRecord {
                step: step + 1,
                loss: value,
                regression,
                classification,
                reaction,
                road,
                goal_path,
                learning_rate,
                grad_norm,
                scenes_per_second: ((step + 1 - start) * config.batch_size) as f64 / seconds.max(1e-9),
                elapsed_seconds: elapsed_before + seconds,
                input_share: input_seconds / seconds.max(1e-9),
            };
            log.write("step", &record)?;
            observer.step(&record);
            let last = done == config.steps;
            if config.validate_every > 0
                && done.is_multiple_of(config.validate_every)
                && !last
                && let Some(v) = validate(&model, done)?
            {
                log.write("validation", &v)?;
                observer.validation(&v);
                keep_if_best(&model, &v, &mut best)?;
                last_validation = Some(v);
            }
            if (config.checkpoint_every > 0 && done.is_multiple_of(config.checkpoint_every)) || last {
                let optimizer = optim.into_bytes().map_err(|e| TrainError::Optimizer(e.to_string()))?;
                let state = CheckpointState {
                    step: done,
                    elapsed_seconds: elapsed_before + began.elapsed().as_secs_f64(),
                    averaged_steps: average.as_ref().map_or(0, WeightAverage::count),
                };
                let mean = average.as_ref().map(|a| a.model(&model)).transpose()?;
                let dir = checkpoint::save(run, &model, &config.model, &optimizer, mean.as_ref(), &state)?;
                observer.checkpoint(done, &dir);
            }
        }
        Ok(())
    })?;
    let seconds = began.elapsed().as_secs_f64();
    let steps_run = config.steps.saturating_sub(start);
    let averaged = average.as_ref().map(|a| a.first_step()..=a.last_step());
    let mut model = match &average {
        Some(mean) => mean.model(&model)?,
        None => model.valid(),
    };
    if let Some(v) = validate(&model, config.steps)? {
        log.write("validation", &v)?;
        observer.validation(&v);
        keep_if_best(&model, &v, &mut best)?;
        last_validation = Some(v);
    }
    if config.keep_best.is_some() {
        // The kept weights, read back as they were written (the last validation left the best).
        let (kept, record) = best_checkpoint::load(run, &config.model, device)?.ok_or_else(|| {
            TrainError::KeepBest(format!("{} has no best weights", best_checkpoint::best_dir(run).display()))
        })?;
        model = kept;
        best = Some(record);
    }
    Ok(TrainOutcome {
        model,
        averaged,
        steps: config.steps,
        wall_seconds: elapsed_before + seconds,
        scenes_per_second: (steps_run * config.batch_size) as f64 / seconds.max(1e-9),
        validation: last_validation,
        best,
    })
}
