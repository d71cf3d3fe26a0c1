//! `scene-transformer eval`: marginal metrics tables (per kind, pooled over kinds as `all`, averaged
//! over kinds as `type-mean`, at each horizon), joint tables (over all scored agents, and over the
//! interacting pair as `jointPair` in JSON), the overlap rate and the constant-velocity baseline on
//! the same agents, as text or JSON.

use crate::backend::Backend;
use crate::scene_sets::scene_set;
use crate::train::Loss;
use anyhow::Context;
use data::synthetic::Split;
use model::artifact::model_card::{CARD_FILE_SUFFIX, ModelCard};
use model::artifact::weights;
use model::output::metrics::{MetricsReport, MissCriterion, POOLED, TYPE_MEAN};
use std::path::{Path, PathBuf};
use training::av_dependence::{DependenceReport, DependenceScorer, Dependences, GroupRow};
use training::counterfactual::{Conditioning, CounterfactualMetrics, evaluate_counterfactuals, pair_up};
use training::evaluate::{EvalOptions, EvalReport, EvalTask, ScoredView, evaluate_views_into};
use training::goal_path::{GoalPathReport, goal_path_report};
use training::report::ReportWriter;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Task {
    /// Motion prediction, scoring the agents to predict.
    Mp,
    /// Motion prediction scoring the AV only (the GCP reference).
    MpAv,
    /// Goal-conditioned: the AV's recorded final position as its goal, the AV scored.
    GcpAv,
    /// Motion prediction scoring the agents to predict other than the AV (the CMP reference).
    MpOthers,
    /// Conditioned on the AV's recorded future, the other agents to predict scored.
    CmpOthers,
}

impl Task {
    fn eval_task(self) -> EvalTask {
        match self {
            Task::Mp => EvalTask::Mp,
            Task::MpAv => EvalTask::MpAv,
            Task::GcpAv => EvalTask::GcpAv,
            Task::MpOthers => EvalTask::MpOthers,
            Task::CmpOthers => EvalTask::CmpOthers,
        }
    }
}

#[derive(clap::Args)]
pub struct EvalArgs {
    /// The weights file (`.stw`); its model card beside it (`<id>.card.json`) gives the loss.
    #[arg(long)]
    weights: PathBuf,
    /// The loss the model was trained with, when no model card is beside the weights.
    #[arg(long, value_enum)]
    loss: Option<Loss>,
    /// Scene directories (repeatable).
    #[arg(long = "scenes", value_name = "DIR")]
    scene_dirs: Vec<PathBuf>,
    /// Evaluate on this many synthetic scenes of --split.
    #[arg(long, value_name = "N")]
    synthetic: Option<usize>,
    /// Split of the synthetic scenes.
    #[arg(long, default_value = "test")]
    split: Split,
    /// Seed of the synthetic scene stream.
    #[arg(long, default_value_t = 0)]
    data_seed: u64,
    /// Task and scored agents.
    #[arg(long, value_enum, default_value = "mp")]
    task: Task,
    /// Horizons in seconds, comma-separated (default: 3, 5, 8 where the future reaches).
    #[arg(long, value_delimiter = ',')]
    horizons: Option<Vec<f32>>,
    /// Miss criterion: `waymo` (speed-scaled lateral/longitudinal) or a radius in metres (`2.0`).
    #[arg(long, default_value = "waymo")]
    miss: String,
    /// Merge futures whose final points are within 3.2 m before scoring.
    #[arg(long)]
    aggregate: bool,
    /// Print JSON instead of tables.
    #[arg(long)]
    json: bool,
    /// The paper's findings 1–5: --weights is the joint model, --marginal-weights the marginal
    /// one (and --flat-weights a flat-attention model for finding 6), on the same scenes.
    #[arg(long, requires = "marginal_weights")]
    findings: bool,
    /// The marginal model of --findings.
    #[arg(long)]
    marginal_weights: Option<PathBuf>,
    /// A flat-attention model trained at the same budget, for finding 6.
    #[arg(long)]
    flat_weights: Option<PathBuf>,
    /// Write SVG plots here: metrics against the horizon, error against the number of agents
    /// (and the training curves with --training-log).
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
    /// The run's metrics log (`<run>/metrics.jsonl`) for the loss and validation plots.
    #[arg(long, value_name = "FILE", requires = "plot")]
    training_log: Option<PathBuf>,
    /// A directory written by `generate --counterfactuals K`: each counterfactual with its
    /// factual scene, the model conditioned (CMP) on the intervened agent's imposed and then
    /// factual future, the other agents' predicted reaction scored against the simulator's re-run.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["findings", "scene_dirs", "synthetic", "plot"])]
    counterfactuals: Option<PathBuf>,
    /// How --counterfactuals shows the intervened agent: its whole future (CMP, the paper's) or
    /// its goal only (GCP without heading, as the app's star).
    #[arg(long, value_enum, default_value = "future", requires = "counterfactuals")]
    conditioning: ConditioningArg,
    /// Also write a browsable report here: one JSON per evaluated scene (its metrics, the task's
    /// query, the futures) with the scene itself, and an index sorted worst first
    /// (`server --reports DIR` serves it; the app lists and opens its scenes without inference).
    #[arg(long, value_name = "DIR", conflicts_with = "findings")]
    report: Option<PathBuf>,
    /// Evaluate the anchors alone of every model given: its learned position offsets removed
    /// (`SceneTransformer::anchors_alone`: Z2's position outputs zeroed), its learned scores,
    /// scales and headings kept. The same command's figures then say what the anchors give
    /// without the learned part, deterministically for given weights: a minimum over futures is
    /// that of the anchors whatever the weights, a figure that reads the most likely future
    /// (reaction, order, off-road) is the model's own choice among its anchors.
    #[arg(long)]
    anchors_alone: bool,
    /// CPU backend.
    #[arg(long, value_enum, default_value = "flex")]
    backend: Backend,
}

/// The model card beside a weights file, if there is one.
pub fn card_beside(weights_path: &Path) -> anyhow::Result<Option<ModelCard>> {
    let stem = weights_path.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
    let card_path = weights_path.with_file_name(format!("{stem}{CARD_FILE_SUFFIX}"));
    if !card_path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&card_path).with_context(|| format!("cannot read {}", card_path.display()))?;
    Ok(Some(ModelCard::from_json(&text).with_context(|| format!("{} is not a valid model card", card_path.display()))?))
}

pub fn parse_miss(text: &str) -> anyhow::Result<MissCriterion> {
    if text == "waymo" {
        return Ok(MissCriterion::Waymo);
    }
    let radius: f32 =
        text.parse().with_context(|| format!("--miss {text:?}: expected `waymo` or a radius in metres"))?;
    anyhow::ensure!(radius > 0.0, "--miss radius must be positive, got {radius}");
    Ok(MissCriterion::Distance(radius))
}

fn fmt(v: Option<f64>) -> String {
    v.map_or_else(|| "—".to_string(), |v| format!("{v:.3}"))
}

/// Prints the marginal and joint tables of `model` beside `baseline`.
pub fn print_tables(title: &str, model: &MetricsReport, baseline: &MetricsReport) {
    println!("{title}");
    println!("  marginal     kind        agents  minADE (cv)        minFDE (cv)        MR (cv)          mAP");
    for row in &model.marginal {
        let cv = baseline.marginal_row(&row.horizon, &row.kind);
        println!(
            "  {:<12} {:<11} {:>6}  {:>7} ({:>7})  {:>7} ({:>7})  {:>6} ({:>6})  {:>6}",
            row.horizon,
            row.kind,
            row.agents,
            fmt(row.min_ade),
            fmt(cv.and_then(|r| r.min_ade)),
            fmt(row.min_fde),
            fmt(cv.and_then(|r| r.min_fde)),
            fmt(row.miss_rate),
            fmt(cv.and_then(|r| r.miss_rate)),
            fmt(row.map)
        );
    }
    println!("  (kind `{POOLED}`: every agent counts once; `{TYPE_MEAN}`: the mean of the per-kind figures)");
    let tables = [
        ("joint, all agents", &model.joint, &baseline.joint),
        ("joint, interacting pair", &model.joint_pair, &baseline.joint_pair),
    ];
    for (name, rows, cv_rows) in tables {
        println!("  {name}");
        println!("  horizon      scenes  minSADE (cv)       minSFDE (cv)       SMR (cv)");
        for row in rows {
            let cv = cv_rows.iter().find(|r| r.horizon == row.horizon);
            println!(
                "  {:<12} {:>6}  {:>7} ({:>7})  {:>7} ({:>7})  {:>6} ({:>6})",
                row.horizon,
                row.scenes,
                fmt(row.min_sade),
                fmt(cv.and_then(|r| r.min_sade)),
                fmt(row.min_sfde),
                fmt(cv.and_then(|r| r.min_sfde)),
                fmt(row.smr),
                fmt(cv.and_then(|r| r.smr))
            );
        }
    }
    println!(
        "  inter-prediction overlap rate: {} ({} of {} agents)",
        fmt(model.overlap.rate),
        model.overlap.overlapping,
        model.overlap.agents
    );
}

/// Prints minADE by the number of agents in the scene.
fn print_agent_counts(report: &EvalReport) {
    let Some(first) = report.by_agent_count.first() else { return };
    println!("  by agents    scenes  agents  minADE@{} (cv)", first.horizon);
    for row in &report.by_agent_count {
        println!(
            "  {:>3}–{:<3}     {:>6}  {:>6}  {:>7} ({:>7})",
            row.min_agents,
            row.max_agents,
            row.scenes,
            row.agents,
            fmt(row.min_ade),
            fmt(row.cv_min_ade)
        );
    }
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    if args.findings {
        let device = args.backend.device();
        let load = |path: &Path| {
            crate::findings::load(path, &device).map(|m| if args.anchors_alone { m.anchors_alone() } else { m })
        };
        let joint = load(&args.weights)?;
        let marginal = load(args.marginal_weights.as_ref().expect("clap requires it"))?;
        let flat = args.flat_weights.as_deref().map(load).transpose()?;
        let set = scene_set(&args.scene_dirs, args.synthetic, args.split, args.data_seed)?.materialize()?;
        let found =
            crate::findings::findings(&joint, &marginal, flat.as_ref(), &set, parse_miss(&args.miss)?, &device)?;
        if args.json {
            println!("{}", serde_json::to_string_pretty(&tagged(serde_json::to_value(&found)?, &args))?);
        } else {
            println!("findings on {}{}", set.describe(), anchors_alone_label(&args));
            crate::findings::print(&found);
        }
        return Ok(());
    }
    let bytes = std::fs::read(&args.weights).with_context(|| format!("cannot read {}", args.weights.display()))?;
    let device = args.backend.device();
    let (config, model) =
        weights::from_bytes(&bytes, &device).with_context(|| format!("{}", args.weights.display()))?;
    let model = if args.anchors_alone { model.anchors_alone() } else { model };
    let card = card_beside(&args.weights)?;
    let formulation = match (args.loss, &card) {
        (Some(loss), _) => loss.formulation(),
        (None, Some(card)) => card.loss,
        (None, None) => anyhow::bail!(
            "no model card beside {}: say which loss it was trained with (--loss)",
            args.weights.display()
        ),
    };
    if let Some(dir) = &args.counterfactuals {
        return run_counterfactuals(dir, &args, &model, &config, formulation, &device);
    }
    let set = scene_set(&args.scene_dirs, args.synthetic, args.split, args.data_seed)?.materialize()?;
    let options = EvalOptions {
        task: args.task.eval_task(),
        horizons: args.horizons.clone(),
        criterion: parse_miss(&args.miss)?,
        aggregate: args.aggregate,
        batch_size: 8,
    };
    // With motion prediction, finding 5 as numbers (the other agents' minADE at the longest
    // horizon with the AV's future shown, CMP, and without it, MP: the same forward pass) and the
    // AV's path to its true goal beside the anchors alone.
    let model_id = card.as_ref().map(|c| c.id.clone()).unwrap_or_else(|| {
        args.weights.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "model".into())
    });
    let model_id = if args.anchors_alone { format!("{model_id}-anchors-alone") } else { model_id };
    let mut writer = args
        .report
        .as_ref()
        .map(|dir| ReportWriter::create(dir, &model_id, options.task, formulation, &config, &options))
        .transpose()?;
    // With motion prediction, the scenes are read once here: for the goal paths, and to re-run
    // the synthetic ones under the AV's interventions (which others depend on the AV: CMP
    // against MP on both groups apart, `training::av_dependence`).
    let scenes = if options.task == EvalTask::Mp {
        (0..set.len()).map(|i| set.get(i)).collect::<Result<Vec<_>, _>>()?
    } else {
        Vec::new()
    };
    let mut dependence = (options.task == EvalTask::Mp)
        .then(|| DependenceScorer::new(Dependences::measure(&scenes), formulation, config.num_futures, &options));
    let mut sink = |view: ScoredView<'_>| {
        if let Some(d) = dependence.as_mut() {
            d.add(&view);
        }
        if let Some(w) = writer.as_mut() {
            w.add(view)
        }
    };
    let (report, findings) = if options.task == EvalTask::Mp {
        let tasks = [EvalTask::Mp, EvalTask::CmpOthers, EvalTask::MpOthers];
        let mut r =
            evaluate_views_into(&model, &config, formulation, &set, &options, &tasks, &device, &mut sink)?.into_iter();
        let (mp, cmp, mp_others) = (r.next().expect("3 reports"), r.next().expect("3"), r.next().expect("3"));
        let others = |r: &EvalReport| {
            let h = r.model.marginal.iter().map(|row| row.horizon.clone()).next_back().unwrap_or_default();
            r.model.marginal_row(&h, POOLED).and_then(|row| row.min_ade)
        };
        let goal_path = goal_path_report(&model, &config, &scenes, &device)?;
        let by_dependence = dependence.take().expect("made for motion prediction").finish();
        let findings = (others(&cmp), others(&mp_others), goal_path, by_dependence);
        (mp, Some(findings))
    } else {
        let tasks = [options.task];
        let mut r = evaluate_views_into(&model, &config, formulation, &set, &options, &tasks, &device, &mut sink)?;
        (r.remove(0), None)
    };
    if let (Some(w), Some(dir)) = (writer, &args.report) {
        let command =
            std::env::args().map(|a| if a.contains(' ') { format!("'{a}'") } else { a }).collect::<Vec<_>>().join(" ");
        let index = w.finish(&command)?;
        eprintln!(
            "wrote a report of {} scenes to {} (worst first by minADE@{}: {})",
            index.scenes.len(),
            dir.display(),
            index.horizon,
            index.scenes.first().map_or_else(|| "none".to_string(), |e| e.scene.clone())
        );
    }
    if args.json {
        let mut value = tagged(serde_json::to_value(&report)?, &args);
        if let Some((cmp, mp, goal_path, by_dependence)) = findings {
            value["findings"] = serde_json::json!({
                "cmp_others_min_ade": cmp,
                "mp_others_min_ade": mp,
                "cmp_by_av_dependence": by_dependence,
                "gcp_av_path_m": goal_path,
            });
        }
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        let title = format!(
            "{}{} ({:?} loss) on {}, task {:?}: {} scenes",
            args.weights.display(),
            anchors_alone_label(&args),
            formulation,
            set.describe(),
            options.task,
            report.scenes
        );
        print_tables(&title, &report.model, &report.constant_velocity);
        print_agent_counts(&report);
        let o = &report.offroad_rate;
        println!(
            "  off-road rate of the vehicles' most likely future: {} (recorded {}, cv {}; {} points, drivable area from outlines in {} scenes, lanes in {}, unknown in {})",
            fmt(o.model),
            fmt(o.recorded),
            fmt(o.constant_velocity),
            o.points,
            o.scenes_with_outlines,
            o.scenes_with_lanes,
            o.scenes_without_map
        );
        if let Some((cmp, mp, goal_path, by_dependence)) = findings {
            println!(
                "  the other agents' minADE with the AV's future shown (CMP) {} against {} without (MP)",
                fmt(cmp),
                fmt(mp)
            );
            print_dependence(&by_dependence);
            print_goal_path("true goals", &goal_path);
        }
    }
    if let Some(dir) = &args.plot {
        for path in crate::plot::write_plots(dir, &report, args.training_log.as_deref())? {
            eprintln!("wrote {}", path.display());
        }
    }
    Ok(())
}

fn print_dependence(r: &DependenceReport) {
    let pct = |c: Option<f64>| c.map_or_else(|| "-".to_string(), |c| format!("{:+.1} %", 100.0 * c));
    if r.scenes > 0 {
        println!("  split by what the simulator's re-runs of the AV move (> 2 m), {} synthetic scenes:", r.scenes);
        let groups = [
            ("depend on the AV", &r.dependent, &r.dependent_by_kind),
            ("do not", &r.independent, &r.independent_by_kind),
        ];
        let line = |label: &str, g: &GroupRow| {
            println!(
                "    {label:<17} {:>5} agents: CMP {} against MP {} ({}), constant velocity {}",
                g.agents,
                fmt(g.cmp_min_ade),
                fmt(g.mp_min_ade),
                pct(g.cmp_change),
                fmt(g.cv_min_ade)
            )
        };
        for (name, all, kinds) in groups {
            line(name, all);
            kinds.iter().for_each(|k| line(&format!("  {}", k.kind), k));
        }
    }
    if let Some((scene, why)) = &r.first_left_out {
        println!("  {} scenes not split by dependence on the AV (first: {scene}, {why})", r.scenes_left_out);
    }
}

fn print_goal_path(name: &str, r: &GoalPathReport) {
    println!(
        "  the AV's most likely path to its {name} (GCP, {} scenes): {} m from its true future, anchors alone {} m ({}); its best future's {} m",
        r.scenes,
        fmt(r.model_m),
        fmt(r.anchors_alone_m),
        r.learned_change().map_or("-".into(), |c| format!("{:+.1} %", 100.0 * c)),
        fmt(r.best_future_m)
    );
}

fn print_counterfactual(name: &str, m: &CounterfactualMetrics) {
    println!(
        "  {:<16} {:>5} {:>8}  {:>7}  {:>7}  {:>8}  {:>11}  {:>9}  {:>6}  {:>9}  {:>11}  {:>15}  {:>21}  {:>11}  {:>11}  {:>6} ({})  {:>6} ({})",
        name,
        m.pairs,
        m.reacting_agents,
        fmt(m.min_ade),
        fmt(m.min_fde),
        fmt(m.reaction_error_m),
        fmt(m.no_reaction_error_m),
        fmt(m.predicted_change_m),
        fmt(m.reaction_gain),
        fmt(m.still_change_m),
        fmt(m.still_error_m),
        format!("{} / {}", fmt(m.all_reaction_error_m), fmt(m.all_no_reaction_error_m)),
        format!("{} ({} / {})", fmt(m.who_reacts_auc), fmt(m.reacting_detected), fmt(m.still_false_alarms)),
        fmt(m.reaction_error_same_future_m),
        fmt(m.reaction_error_best_future_m),
        fmt(m.order_accuracy),
        m.order_pairs,
        fmt(m.order_flip_accuracy),
        m.order_flip_pairs
    );
}

/// `--conditioning`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum ConditioningArg {
    Future,
    Goal,
}

/// What the tables' titles add under `--anchors-alone`.
fn anchors_alone_label(args: &EvalArgs) -> &'static str {
    if args.anchors_alone { ", its anchors alone (learned offsets removed)" } else { "" }
}

/// A `--json` object with `"anchors_alone": true` under `--anchors-alone`.
fn tagged(mut value: serde_json::Value, args: &EvalArgs) -> serde_json::Value {
    if args.anchors_alone {
        value["anchors_alone"] = serde_json::Value::Bool(true);
    }
    value
}

/// `eval --counterfactuals DIR`.
fn run_counterfactuals(
    dir: &Path,
    args: &EvalArgs,
    model: &model::SceneTransformer,
    config: &model::ModelConfig,
    formulation: model::nn::loss::LossFormulation,
    device: &burn::tensor::Device,
) -> anyhow::Result<()> {
    let set = training::SceneSet::load_dirs(&[dir.to_path_buf()])?;
    let scenes = (0..set.len()).map(|i| set.get(i)).collect::<Result<Vec<_>, _>>()?;
    let pairs = pair_up(&scenes).with_context(|| format!("{}", dir.display()))?;
    let options = EvalOptions { task: EvalTask::CmpOthers, batch_size: 8, ..EvalOptions::default() };
    let conditioning = match args.conditioning {
        ConditioningArg::Future => Conditioning::Future,
        ConditioningArg::Goal => Conditioning::Goal,
    };
    let report = evaluate_counterfactuals(model, config, formulation, &pairs, conditioning, &options, device)?;
    // Goals on another branch: the re-runs in which the AV took another route.
    let other_route: Vec<scene::Scene> =
        pairs.iter().filter(|p| p.intervention == "other-route").map(|p| p.counterfactual.clone()).collect();
    let goal_path = goal_path_report(model, config, &other_route, device)?;
    if args.json {
        let value = serde_json::json!({ "counterfactual": report, "gcp_other_route_path_m": goal_path });
        println!("{}", serde_json::to_string_pretty(&tagged(value, args))?);
        return Ok(());
    }
    println!(
        "{}{} ({:?} loss) on the counterfactuals of {}, conditioned on the intervened agent's {}: {} pairs, scored over {} s",
        args.weights.display(),
        anchors_alone_label(args),
        formulation,
        dir.display(),
        match conditioning {
            Conditioning::Future => "future (CMP)",
            Conditioning::Goal => "goal (GCP, no heading)",
        },
        report.model.pairs,
        report.model.horizon_s
    );
    println!(
        "  (reacting agents: their true future moves > 2 m; reaction error: predicted change of the most likely future against the true change; predicted: the predicted change's mean length; gain: the least-squares gain of the predicted change on the true one, sum p.t / sum |t|^2 (1: the truth, 0: no reaction); same future: the change of the factual's most likely future index in both; best future: of the index closest to the true change; still: the predicted change's mean length for the other agents, whose truth moves <= 2 m — false reactions; still error: their reaction error; all: the reaction error / no-reaction error over every other agent, pooled by step; who reacts: the AUC of each agent's largest predicted change between the reacting and the still agents (0.5: no better than chance) and the shares whose predicted change exceeds 2 m, reacting / still)"
    );
    println!(
        "  {:<16} {:>5} {:>8}  {:>7}  {:>7}  {:>8}  {:>11}  {:>9}  {:>6}  {:>9}  {:>11}  {:>15}  {:>21}  {:>11}  {:>11}  {:>6}  {:>6}",
        "",
        "pairs",
        "reacting",
        "minADE",
        "minFDE",
        "reaction",
        "no reaction",
        "predicted",
        "gain",
        "still",
        "still error",
        "all",
        "who reacts (> 2 m)",
        "same future",
        "best future",
        "order (pairs)",
        "order flipped (pairs)"
    );
    print_counterfactual("model", &report.model);
    print_counterfactual("constant velocity", &report.constant_velocity);
    for (name, m) in &report.by_intervention {
        print_counterfactual(&format!("  {name}"), m);
    }
    print_goal_path("goal down another route (the other-route re-runs)", &goal_path);
    Ok(())
}
