//! `scene-transformer train`: trains a model (paper defaults) with a progress bar, a JSON-lines
//! metrics log, validation and atomic checkpoints in a run directory (`--resume` continues it),
//! and exports the final weights with their model card.

use crate::backend::Backend;
use crate::info::Preset;
use crate::scene_sets::scene_set;
use anyhow::Context;
use burn::tensor::Device;
use clap::ValueEnum;
use data::synthetic::Split;
use indicatif::{ProgressBar, ProgressStyle};
use model::artifact::model_card::{CARD_FILE_SUFFIX, ModelCard, TrainingSummary};
use model::artifact::weights::{self, Precision};
use model::nn::loss::LossFormulation;
use std::path::{Path, PathBuf};
use training::trainer::{Observer, StepRecord, ValidationRecord};
use training::{Tasks, TrainingConfig};

/// The loss formulation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Loss {
    Joint,
    Marginal,
}

impl Loss {
    pub fn formulation(self) -> LossFormulation {
        match self {
            Loss::Joint => LossFormulation::Joint,
            Loss::Marginal => LossFormulation::Marginal,
        }
    }
}

/// The anchors of an anchored model ([`model::ModelConfig::lane_anchors`]).
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Anchors {
    Straight,
    Lanes,
}

#[derive(clap::Args)]
pub struct TrainArgs {
    /// Model preset.
    #[arg(long, value_enum, default_value = "small")]
    preset: Preset,
    /// Override the preset's feature dimension D.
    #[arg(long)]
    d_model: Option<usize>,
    /// Override the preset's number of futures F.
    #[arg(long)]
    futures: Option<usize>,
    /// Flat attention over agents × time instead of factorized pairs (the ablation).
    #[arg(long)]
    flat: bool,
    /// The decoder's layer T also reads every future's anchor at every step (ours, not the
    /// paper's: `model::ModelConfig::anchor_inputs`). With --init weights that lack them they
    /// are added at zero, so the run starts from the same predictions.
    #[arg(long)]
    anchor_inputs: bool,
    /// The reaction loss asks only the factual sample's best future to move by the true change
    /// (a mode of an agent does not move by the same metres as another; default: every future).
    #[arg(long, requires = "reaction_weight")]
    reaction_best_future: bool,
    /// The reaction loss counts only the agents whose true future moves by more than 2 m (those
    /// `eval --counterfactuals` scores as reacting; default: every other agent).
    #[arg(long, requires = "reaction_weight", conflicts_with = "reaction_still_weight")]
    reaction_reacting_only: bool,
    /// The reaction loss's weight, in [0, 1], of the agents whose true future moves by no more
    /// than 2 m (the reacting agents weigh 1; 0 is --reaction-reacting-only).
    #[arg(long, value_name = "W", default_value_t = 1.0, requires = "reaction_weight")]
    reaction_still_weight: f64,
    /// The reaction loss's Huber threshold, metres: squared below, linear above (100: a squared
    /// error throughout).
    #[arg(long, value_name = "M", default_value_t = 1.0, requires = "reaction_weight")]
    reaction_huber_delta: f64,
    /// New anchor inputs (a fresh model, or --init weights without them) start drawn from burn's
    /// default initialisation scaled by S instead of at zero.
    #[arg(long, value_name = "S", default_value_t = 0.0, requires = "anchor_inputs")]
    anchor_input_init_scale: f64,
    /// Override the preset's anchors: `lanes` (vehicles on a lane follow the lane graph's
    /// routes) or `straight` (constant velocity at spread speed factors).
    #[arg(long, value_enum)]
    anchors: Option<Anchors>,
    /// The straight futures (pedestrians', cyclists', vehicles' off a lane; everyone's with
    /// `--anchors straight`) fan out on arcs of N constant turn rates from -R to R
    /// (`--anchor-turn-rate`), future k at rate k mod N (`model::InputConfig::anchor_turns`).
    #[arg(long, value_name = "N", requires = "anchor_turn_rate")]
    anchor_turns: Option<usize>,
    /// The largest turn rate of `--anchor-turns`, radians per second.
    #[arg(long, value_name = "R", requires = "anchor_turns")]
    anchor_turn_rate: Option<f64>,
    /// Loss formulation.
    #[arg(long, value_enum, default_value = "joint")]
    loss: Loss,
    /// Tasks: `mp` (motion prediction) or `multitask` (MP/CMP/GCP a third each).
    #[arg(long, default_value = "multitask")]
    tasks: Tasks,
    /// Scenes per step.
    #[arg(long, default_value_t = 8)]
    batch_size: usize,
    /// Optimiser steps.
    #[arg(long, default_value_t = 1000)]
    steps: usize,
    /// Peak learning rate (the paper: 1e-4).
    #[arg(long, default_value_t = 1e-4)]
    lr: f64,
    /// Decay the learning rate after this step along a half cosine (0: constant; a resumed run
    /// may add it).
    #[arg(long, default_value_t = 0)]
    decay_from_step: usize,
    /// The decay's final rate, as a fraction of the peak.
    #[arg(long, default_value_t = 0.1)]
    decay_final_fraction: f64,
    /// Stochastic weight averaging: from this step on, keep the mean of the weights after every
    /// step and export it (and validate it at the end) in place of the last weights; the
    /// checkpoints hold both (0: none; a resumed run may add it).
    #[arg(long, default_value_t = 0)]
    average_from_step: usize,
    /// Keep the weights of the best validation by this metric (minADE, minFDE, MR, mAP,
    /// minSADE, minSFDE, SMR or overlapRate; bare: at the longest horizon, or e.g. minADE@3s) in
    /// the run's checkpoints/best and export them in place of the last (or averaged) weights.
    /// Needs --val or --val-synthetic; a resumed run may add, change or drop it.
    #[arg(long, value_name = "METRIC")]
    keep_best: Option<String>,
    /// The validation's horizons in seconds, comma-separated (default: 3, 5, 8 where the
    /// validation scenes' future reaches, as `eval`'s --horizons).
    #[arg(long, value_delimiter = ',', value_name = "SECONDS")]
    val_horizons: Option<Vec<f32>>,
    /// Data-parallel shards of each batch, one thread and model replica each, gradients summed
    /// (batch norm's batch statistics become per shard). A resumed run may change it.
    #[arg(long, default_value_t = 1)]
    shards: usize,
    /// Override the preset's agent limit (the AV and predicted agents always kept, then the nearest).
    #[arg(long)]
    max_agents: Option<usize>,
    /// Override the preset's time stride (the model sees every n-th step).
    #[arg(long)]
    time_stride: Option<usize>,
    /// Label smoothing of the classification target.
    #[arg(long, default_value_t = 0.0)]
    label_smoothing: f64,
    /// Largest rotation of the scene frame drawn for each training sample, in radians, uniform in
    /// [-A, A] (default π/2, the paper's; π: any heading; 0: none).
    #[arg(long, value_name = "A", default_value_t = std::f64::consts::FRAC_PI_2)]
    max_rotation: f64,
    /// Weight of the best-future classification in the loss (the paper: 0.1). It alone decides
    /// which future is the most likely, so what a conditioned model's most likely future does
    /// when the conditioning changes rests on it.
    #[arg(long, default_value_t = 0.1)]
    classification_weight: f64,
    /// Counterfactual pairs per batch: a factual scene and one of its re-runs side by side, both
    /// conditioned (CMP) on the intervened agent, with the same rotation and dropout; the rest of
    /// the batch comes from the factual scenes only. Needs --train directories written by
    /// `generate --counterfactuals K`.
    #[arg(long, default_value_t = 0, value_name = "P")]
    counterfactual_pairs: usize,
    /// Weight of the pairs' reaction loss: every future's predicted change between the two
    /// samples of a pair against the others' true change (0: the paper's loss only). Needs
    /// --counterfactual-pairs.
    #[arg(long, default_value_t = 0.0, value_name = "W")]
    reaction_weight: f64,
    /// Weight of the road loss: every future's predicted vehicle centres beyond half a lane (or
    /// the recorded position's own distance) from the lane centre lines are pulled back toward
    /// them (0: none).
    #[arg(long, default_value_t = 0.0, value_name = "W")]
    road_weight: f64,
    /// Weight of the goal path loss: a goal-conditioned agent's hidden path to its goal (GCP
    /// tasks and goal-conditioned pairs) supervised in every future, not only the best joint one
    /// (0: none).
    #[arg(long, default_value_t = 0.0, value_name = "W")]
    goal_path_weight: f64,
    /// The target scale of the position loss's LaplaceKL in metres (the paper's 1.0), or 0 for
    /// the negative log-likelihood of the ground truth that runs before 2026-12-21 used.
    #[arg(long, default_value_t = 1.0, value_name = "M")]
    laplace_target_scale: f64,
    /// Start every Laplace scale output at zero (0.70 m) before the first step: for --init
    /// weights trained with the likelihood (--laplace-target-scale 0), whose scales sit at 1 cm
    /// where the error was about 0.
    #[arg(long)]
    reset_scale_outputs: bool,
    /// A counterfactual pair's two samples take one best future together (the least summed
    /// loss), so that a future fits both only by reading the shown future. Joint loss; needs
    /// --counterfactual-pairs.
    #[arg(long)]
    pair_minimum: bool,
    /// How often the pairs of one intervention are drawn against 1 for the others, as NAME=K
    /// (e.g. `--pair-weight go-first=3 --pair-weight other-route=3`; 0 leaves it out). Needs
    /// --counterfactual-pairs.
    #[arg(long = "pair-weight", value_name = "NAME=K")]
    pair_weights: Vec<training::config::PairWeight>,
    /// How much each agent of a kind weighs in the loss against 1 for the others, as KIND=W
    /// (e.g. `--kind-weight pedestrian=2 --kind-weight cyclist=1.5`): a heavier kind also has
    /// more say in which future is the joint best.
    #[arg(long = "kind-weight", value_name = "KIND=W")]
    kind_weights: Vec<training::config::KindWeight>,
    /// The share of pairs conditioned on the intervened agent's goal (GCP without heading, as the
    /// app's star) instead of its whole future (CMP). Needs --counterfactual-pairs.
    #[arg(long, default_value_t = 0.0, value_name = "SHARE")]
    pair_goal_share: f64,
    /// Count the intervened agent's own change in the reaction loss too (by default it is left
    /// out: its change is the intervention). Only matters with --pair-goal-share; reproduces the
    /// first goal-conditioned run of the shipped joint model.
    #[arg(long)]
    reaction_of_intervened: bool,
    /// Start from these weights (`.stw`, e.g. `static/models/joint.stw`) instead of a fresh
    /// initialisation: the model is the file's (the preset and its overrides must agree with it).
    #[arg(long, value_name = "WEIGHTS")]
    init: Option<PathBuf>,
    /// Seed of initialisation, data order, masks and augmentation.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Training scene directories (repeatable).
    #[arg(long = "train", value_name = "DIR")]
    train_dirs: Vec<PathBuf>,
    /// Train on this many synthetic scenes of the train split (generated on the fly).
    #[arg(long, value_name = "N")]
    train_synthetic: Option<usize>,
    /// Validation scene directories (repeatable).
    #[arg(long = "val", value_name = "DIR")]
    val_dirs: Vec<PathBuf>,
    /// Validate on this many synthetic scenes of the val split.
    #[arg(long, value_name = "N")]
    val_synthetic: Option<usize>,
    /// Seed of the synthetic scene streams.
    #[arg(long, default_value_t = 0)]
    data_seed: u64,
    /// Validate every this many steps (0: only at the end).
    #[arg(long, default_value_t = 200)]
    validate_every: usize,
    /// Checkpoint every this many steps (0: only at the end).
    #[arg(long, default_value_t = 100)]
    checkpoint_every: usize,
    /// Run directory: training.json, metrics.jsonl, checkpoints/.
    #[arg(long)]
    run: PathBuf,
    /// Continue the run in --run from its newest checkpoint (same config; --steps may grow).
    #[arg(long)]
    resume: bool,
    /// Write the final weights and model card into this directory as `<id>.stw` and
    /// `<id>.card.json`.
    #[arg(long, value_name = "DIR")]
    export: Option<PathBuf>,
    /// Model id of the export (default: the loss, `joint` or `marginal`).
    #[arg(long)]
    id: Option<String>,
    /// Storage precision of the exported weights.
    #[arg(long, default_value = "f32")]
    precision: Precision,
    /// CPU backend.
    #[arg(long, value_enum, default_value = "flex")]
    backend: Backend,
}

struct Progress {
    bar: ProgressBar,
}

impl Observer for Progress {
    fn start(&mut self, first_step: usize, total: usize) {
        self.bar.set_length(total as u64);
        self.bar.set_position(first_step as u64);
        self.bar.reset_eta();
    }
    fn step(&mut self, r: &StepRecord) {
        self.bar.set_position(r.step as u64);
        self.bar.set_message(format!(
            "loss {:.2}{}{}{}  lr {:.1e}  |g| {:.1}  {:.1} scenes/s  input {:.0} %",
            r.loss,
            if r.reaction > 0.0 { format!(" (reaction {:.1})", r.reaction) } else { String::new() },
            if r.road > 0.0 { format!(" (road {:.2})", r.road) } else { String::new() },
            if r.goal_path != 0.0 { format!(" (goal path {:.1})", r.goal_path) } else { String::new() },
            r.learning_rate,
            r.grad_norm,
            r.scenes_per_second,
            100.0 * r.input_share
        ));
    }
    fn validation(&mut self, r: &ValidationRecord) {
        let pick = |k: &str| r.metrics.iter().find(|(name, _)| name.starts_with(k)).map(|(n, v)| format!("{n} {v:.3}"));
        let shown: Vec<String> = ["minADE", "minSADE", "cv_minADE"].iter().filter_map(|k| pick(k)).collect();
        self.bar.println(format!("step {}: validation {}", r.step, shown.join(", ")));
    }
    fn checkpoint(&mut self, step: usize, dir: &Path) {
        self.bar.println(format!("step {step}: checkpoint {}", dir.display()));
    }
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.shards >= 1, "--shards must be at least 1, not {}", args.shards);
    let mut model = match &args.init {
        Some(path) => {
            let bytes = std::fs::read(path).with_context(|| format!("--init {}", path.display()))?;
            weights::read_header(&bytes).with_context(|| format!("--init {}", path.display()))?.config
        }
        None => args.preset.config(),
    };
    if let Some(d) = args.d_model {
        model.d_model = d;
        model.embedding_dim = d;
    }
    if let Some(f) = args.futures {
        model.num_futures = f;
    }
    model.flat_attention = args.flat;
    if args.anchor_inputs {
        model.anchor_inputs = true;
    }
    if let Some(anchors) = args.anchors {
        model.input.lane_anchors = anchors == Anchors::Lanes;
    }
    if let (Some(turns), Some(rate)) = (args.anchor_turns, args.anchor_turn_rate) {
        anyhow::ensure!(turns >= 2, "--anchor-turns must be at least 2 for a fan of paths, not {turns}");
        anyhow::ensure!(
            turns <= model.num_futures,
            "--anchor-turns {turns} needs at least as many futures (F = {}): future k takes turn rate k mod N",
            model.num_futures
        );
        anyhow::ensure!(
            rate.is_finite() && rate > 0.0,
            "--anchor-turn-rate must be a positive number of radians per second, not {rate}"
        );
        model.input.anchor_turns = turns;
        model.input.anchor_turn_rate_max = rate;
    }
    if let Some(n) = args.max_agents {
        model.input.max_agents = Some(n);
    }
    if let Some(stride) = args.time_stride {
        model.input.time_stride = stride;
    }
    anyhow::ensure!(
        (0.0..=std::f64::consts::PI).contains(&args.max_rotation),
        "--max-rotation must lie in [0, π] radians, not {}",
        args.max_rotation
    );
    anyhow::ensure!(
        args.keep_best.is_none() || !args.val_dirs.is_empty() || args.val_synthetic.is_some(),
        "--keep-best needs validation scenes to keep the best weights by: --val DIR or --val-synthetic N"
    );
    let preset = args.preset.to_possible_value().map(|v| v.get_name().to_string()).unwrap_or_default();
    let config = TrainingConfig::new(model.clone(), args.loss.formulation(), args.tasks, args.steps)
        .with_preset(preset.clone())
        .with_batch_size(args.batch_size)
        .with_learning_rate(args.lr)
        .with_decay_from_step(args.decay_from_step)
        .with_decay_final_fraction(args.decay_final_fraction)
        .with_average_from_step(args.average_from_step)
        .with_keep_best(args.keep_best.clone())
        .with_validation_horizons(args.val_horizons.clone())
        .with_shards(args.shards)
        .with_label_smoothing(args.label_smoothing)
        .with_max_rotation(args.max_rotation)
        .with_counterfactual_pairs(args.counterfactual_pairs)
        .with_reaction_weight(args.reaction_weight)
        .with_road_weight(args.road_weight)
        .with_goal_path_weight(args.goal_path_weight)
        .with_pair_minimum(args.pair_minimum)
        .with_pair_weights(args.pair_weights.clone())
        .with_kind_weights(args.kind_weights.clone())
        .with_pair_goal_share(args.pair_goal_share)
        .with_reaction_of_intervened(args.reaction_of_intervened)
        .with_init_weights(args.init.as_ref().map(|p| p.display().to_string()))
        .with_laplace_target_scale(args.laplace_target_scale)
        .with_reset_scale_outputs(args.reset_scale_outputs)
        .with_anchor_input_init_scale(args.anchor_input_init_scale)
        .with_reaction_best_future(args.reaction_best_future)
        .with_reaction_reacting_only(args.reaction_reacting_only)
        .with_reaction_still_weight(args.reaction_still_weight)
        .with_reaction_huber_delta(args.reaction_huber_delta)
        .with_classification_weight(args.classification_weight)
        .with_seed(args.seed)
        .with_validate_every(args.validate_every)
        .with_checkpoint_every(args.checkpoint_every);
    let train_set =
        scene_set(&args.train_dirs, args.train_synthetic, Split::Train, args.data_seed).context("training scenes")?;
    let train_set = if train_set.len() <= 4096 { train_set.materialize()? } else { train_set };
    let val_set = if args.val_dirs.is_empty() && args.val_synthetic.is_none() {
        None
    } else {
        Some(
            scene_set(&args.val_dirs, args.val_synthetic, Split::Val, args.data_seed)
                .context("validation scenes")?
                .materialize()?,
        )
    };
    eprintln!(
        "training {} ({} parameters) on {}{}",
        preset,
        model.init(&Device::flex()).total_parameters(),
        train_set.describe(),
        val_set.as_ref().map(|v| format!(", validating on {}", v.describe())).unwrap_or_default()
    );
    let bar = ProgressBar::new(args.steps as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} steps  {msg}  [{elapsed_precise} < {eta_precise}]")
            .expect("valid template"),
    );
    let mut progress = Progress { bar };
    let device = args.backend.device();
    let outcome =
        training::train(&config, &train_set, val_set.as_ref(), &args.run, args.resume, &device, &mut progress)?;
    progress.bar.finish();
    eprintln!(
        "trained {} steps in {:.0} s ({:.2} scenes/s this segment); run directory {}",
        outcome.steps,
        outcome.wall_seconds,
        outcome.scenes_per_second,
        args.run.display()
    );
    // The weight average is the model unless an earlier validation's weights were kept instead.
    let exported_average =
        outcome.averaged.as_ref().filter(|_| outcome.best.as_ref().is_none_or(|b| b.step == outcome.steps));
    if let Some(steps) = exported_average {
        eprintln!(
            "the model is the mean of the weights after steps {} to {} ({} steps)",
            steps.start(),
            steps.end(),
            steps.end() + 1 - steps.start()
        );
    }
    if let Some(best) = &outcome.best {
        eprintln!(
            "the model is the best validated weights: step {} of {} ({} {:.4}, the last validation {})",
            best.step,
            outcome.steps,
            best.metric,
            best.value,
            outcome
                .validation
                .as_ref()
                .and_then(|v| v.metrics.get(&best.metric))
                .map_or("none".to_string(), |v| format!("{v:.4}"))
        );
    }
    if let Some(dir) = &args.export {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let id = args.id.clone().unwrap_or_else(|| format!("{:?}", args.loss).to_lowercase());
        let bytes = weights::to_bytes(&outcome.model, &model, args.precision)?;
        let command =
            std::env::args().map(|a| if a.contains(' ') { format!("'{a}'") } else { a }).collect::<Vec<_>>().join(" ");
        let card = ModelCard {
            id: id.clone(),
            loss: config.loss,
            preset,
            config: model.clone(),
            precision: args.precision,
            parameters: weights::read_header(&bytes)?.parameters,
            training: TrainingSummary {
                data: match &args.init {
                    None => train_set.describe(),
                    Some(init) => format!("{}, starting from the weights {}", train_set.describe(), init.display()),
                },
                tasks: format!(
                    "{}{}{}{}{}{}",
                    match args.counterfactual_pairs {
                        0 => args.tasks.as_str().to_string(),
                        p => format!(
                            "{}, {p} counterfactual pairs ({}) per batch{}{}{}",
                            args.tasks.as_str(),
                            if args.pair_goal_share > 0.0 {
                                format!("CMP, {:.0} % GCP on the goal", 100.0 * args.pair_goal_share)
                            } else {
                                "CMP".to_string()
                            },
                            if args.pair_weights.is_empty() {
                                String::new()
                            } else {
                                let w: Vec<String> = args
                                    .pair_weights
                                    .iter()
                                    .map(|w| format!("{}×{}", w.intervention, w.weight))
                                    .collect();
                                format!(" drawn {}", w.join(", "))
                            },
                            if args.pair_minimum { ", one best future per pair" } else { "" },
                            if args.reaction_weight > 0.0 {
                                format!(", reaction loss weight {}", args.reaction_weight)
                            } else {
                                String::new()
                            }
                        ),
                    },
                    if args.road_weight > 0.0 {
                        format!(", road loss weight {}", args.road_weight)
                    } else {
                        String::new()
                    },
                    if args.goal_path_weight > 0.0 {
                        format!(", goal path loss weight {}", args.goal_path_weight)
                    } else {
                        String::new()
                    },
                    if args.kind_weights.is_empty() {
                        String::new()
                    } else {
                        let w: Vec<String> =
                            args.kind_weights.iter().map(|w| format!("{}×{}", w.kind, w.weight)).collect();
                        format!(", loss weighted {}", w.join(", "))
                    },
                    match exported_average {
                        Some(steps) => format!(
                            ", the weights averaged over steps {}-{} (stochastic weight averaging)",
                            steps.start(),
                            steps.end()
                        ),
                        None => String::new(),
                    },
                    match &outcome.best {
                        Some(best) => format!(
                            ", the best validated weights: step {} of {} by {} ({:.4})",
                            best.step, outcome.steps, best.metric, best.value
                        ),
                        None => String::new(),
                    }
                ),
                steps: outcome.steps,
                batch_size: args.batch_size,
                seed: args.seed,
                scenes_per_second: outcome.scenes_per_second,
                wall_seconds: outcome.wall_seconds,
                backend: args.backend.name(),
                command,
            },
            // The exported weights' validation: the kept best's, else the last.
            validation: match &outcome.best {
                Some(best) => best.metrics.clone(),
                None => outcome.validation.map(|v| v.metrics).unwrap_or_default(),
            },
            validation_data: val_set.map(|v| v.describe()).unwrap_or_else(|| "none".into()),
        };
        let weights_path = dir.join(format!("{id}.{}", weights::FILE_EXTENSION));
        training::checkpoint::write_atomically(&weights_path, &bytes)?;
        let card_path = dir.join(format!("{id}{CARD_FILE_SUFFIX}"));
        training::checkpoint::write_atomically(&card_path, card.to_json().as_bytes())?;
        eprintln!("exported {} ({} bytes) and {}", weights_path.display(), bytes.len(), card_path.display());
    }
    Ok(())
}
