//! Evaluation: run a model on scenes under a task, read the futures back, and sum the metrics
//! tables, beside the constant-velocity baseline on the same agents.
//!
//! A model is scored in both views the paper compares: the **marginal** table uses per-agent
//! futures and scores (a joint model's futures are scored joint-as-marginal), the **joint** table
//! uses scene-level futures (a marginal model's are built marginal-as-joint: the top `F` of the
//! `F^n` combinations by product of probabilities), the **pair** table the interacting pair's
//! joint futures (for a marginal model the top `F` of the pair's `F²` combinations). The overlap
//! rate is measured on the model's own view (joint futures for a joint model, per-agent futures
//! for a marginal one). [`Scorer`] (and [`score`]) sum the tables from [`Prediction`]s.

use crate::dataset::SceneSet;
use crate::sampler::SampleError;
use burn::module::Module;
use burn::tensor::Device;
use model::input::features::SceneFeatures;
use model::input::masks::TaskMask;
use model::nn::loss::LossFormulation;
use model::output::baseline::constant_velocity;
use model::output::forecast::{AGGREGATION_RADIUS, AgentForecast, AgentTruth, Forecast};
use model::output::metrics::{Horizon, MetricsAccumulator, MetricsReport, MissCriterion, POOLED, pair_forecast};
use model::output::offroad::{Definition, DrivableArea, OffroadCount};
use model::predict::PredictError;
use model::{ModelConfig, SceneTransformer};
use scene::{AgentKind, Scene};
use serde::Serialize;
use std::collections::BTreeMap;

/// The task a scene is evaluated under and the agents that are scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum EvalTask {
    /// Motion prediction; the scene's agents to predict are scored.
    Mp,
    /// Motion prediction, scoring the conditioned agent (the AV) only: the reference for GCP.
    MpAv,
    /// Goal-conditioned prediction with the AV's recorded final position (no heading) as the
    /// goal; the AV is scored.
    GcpAv,
    /// Motion prediction, scoring the agents to predict other than the AV: the reference for CMP.
    MpOthers,
    /// Conditional motion prediction on the AV's recorded future; the other agents to predict
    /// are scored.
    CmpOthers,
}

impl EvalTask {
    /// The task mask of `scene`.
    pub fn mask(self, scene: &Scene) -> TaskMask {
        let av = scene.agent_of_interest();
        match self {
            EvalTask::Mp | EvalTask::MpAv | EvalTask::MpOthers => TaskMask::motion_prediction(scene),
            EvalTask::GcpAv => {
                let mut mask = TaskMask::goal_conditioned(scene, &[av]);
                mask.goals.iter_mut().for_each(|g| g.heading = None);
                mask
            }
            EvalTask::CmpOthers => TaskMask::conditional(scene, &[av]),
        }
    }

    /// The task's name as `eval --task` spells it.
    pub fn name(self) -> &'static str {
        match self {
            EvalTask::Mp => "mp",
            EvalTask::MpAv => "mp-av",
            EvalTask::GcpAv => "gcp-av",
            EvalTask::MpOthers => "mp-others",
            EvalTask::CmpOthers => "cmp-others",
        }
    }

    /// Whether the task's mask is plain motion prediction (its views differ only in the agents
    /// scored, so one forward pass serves them all: [`evaluate_views`]).
    pub fn is_motion_prediction(self) -> bool {
        matches!(self, EvalTask::Mp | EvalTask::MpAv | EvalTask::MpOthers)
    }

    /// The scene agents scored.
    pub fn scored(self, scene: &Scene) -> Vec<usize> {
        let av = scene.agent_of_interest();
        match self {
            EvalTask::Mp => scene.to_predict.clone(),
            EvalTask::MpAv | EvalTask::GcpAv => vec![av],
            EvalTask::MpOthers | EvalTask::CmpOthers => scene.to_predict.iter().copied().filter(|&a| a != av).collect(),
        }
    }
}

/// How to evaluate.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    pub task: EvalTask,
    /// Horizons in seconds; `None`: WOMD's 3, 5, 8 s where the scenes' future reaches.
    pub horizons: Option<Vec<f32>>,
    pub criterion: MissCriterion,
    /// Merge futures whose final points are within 3.2 m (the Appendix's aggregation).
    pub aggregate: bool,
    pub batch_size: usize,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            task: EvalTask::Mp,
            horizons: None,
            criterion: MissCriterion::Waymo,
            aggregate: false,
            batch_size: 8,
        }
    }
}

/// The futures of one scene in both views ([`model::predict::Prediction`]), with the ground
/// truth of the scored agents.
#[derive(Debug, Clone)]
pub struct Prediction {
    pub scene_id: String,
    pub features: SceneFeatures,
    /// Scene-level futures with the joint scores.
    pub joint: Forecast,
    /// Per-agent futures with the marginal scores.
    pub marginal: Forecast,
    pub truths: Vec<AgentTruth>,
}

impl Prediction {
    /// A deterministic prediction: one certain future per agent ([`Forecast::certain`]), the
    /// same in both views.
    pub fn certain(
        scene_id: String,
        features: SceneFeatures,
        agents: Vec<AgentForecast>,
        truths: Vec<AgentTruth>,
    ) -> Prediction {
        let joint = Forecast::certain(agents);
        let marginal = Forecast { agents: joint.agents.clone(), joint: None };
        Prediction { scene_id, features, joint, marginal, truths }
    }

    /// The same prediction scored on the agents `keep` accepts only (the futures and scores of
    /// the others are left out; joint scores are the scene's, unchanged).
    pub fn restricted(&self, keep: impl Fn(usize) -> bool) -> Prediction {
        let only = |f: &Forecast| Forecast {
            agents: f.agents.iter().filter(|a| keep(a.agent)).cloned().collect(),
            joint: f.joint.clone(),
        };
        Prediction {
            scene_id: self.scene_id.clone(),
            features: self.features.clone(),
            joint: only(&self.joint),
            marginal: only(&self.marginal),
            truths: self.truths.iter().filter(|t| keep(t.agent)).cloned().collect(),
        }
    }
}

/// Runs `model` on `scenes` (already prepared for the model: [`ModelConfig::prepare`]) under
/// `task`.
pub fn predict(
    model: &SceneTransformer,
    config: &ModelConfig,
    scenes: &[Scene],
    options: &EvalOptions,
    device: &Device,
) -> Result<Vec<Prediction>, PredictError> {
    let masks: Vec<TaskMask> = scenes.iter().map(|s| options.task.mask(s)).collect();
    let scored: Vec<Vec<usize>> = scenes.iter().map(|s| options.task.scored(s)).collect();
    predict_with_masks(model, config, scenes, &masks, &scored, options, device)
}

/// Runs `model` on prepared `scenes`, scene `i` under `masks[i]`, scoring the agents `scored[i]`
/// ([`model::predict::predict`], with the ground truth from the same scenes).
pub fn predict_with_masks(
    model: &SceneTransformer,
    config: &ModelConfig,
    scenes: &[Scene],
    masks: &[TaskMask],
    scored: &[Vec<usize>],
    options: &EvalOptions,
    device: &Device,
) -> Result<Vec<Prediction>, PredictError> {
    let predictions = model::predict::predict(model, config, scenes, masks, scored, options.batch_size, device)?;
    Ok(scenes
        .iter()
        .zip(predictions)
        .zip(scored)
        .map(|((scene, p), agents)| Prediction {
            scene_id: scene.id.clone(),
            truths: agents.iter().map(|&a| AgentTruth::from_scene(scene, a, &p.features.frame)).collect(),
            features: p.features,
            joint: p.joint,
            marginal: p.marginal,
        })
        .collect())
}

/// The tables of one model and of the constant-velocity baseline on the same agents.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    pub task: EvalTask,
    pub scenes: usize,
    pub model: MetricsReport,
    #[serde(rename = "constantVelocity")]
    pub constant_velocity: MetricsReport,
    /// minADE at the longest horizon by the number of agents in the scene.
    #[serde(rename = "byAgentCount")]
    pub by_agent_count: Vec<AgentCountRow>,
    /// Road compliance of the scored vehicles ([`model::output::offroad`]).
    pub offroad_rate: OffroadReport,
}

/// The share of vehicle centres off the road ([`model::output::offroad`]) at the future steps
/// where the recorded future is valid, of the scored vehicles: the model's most likely future
/// (its own view), the recorded future, constant velocity.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct OffroadReport {
    pub model: Option<f64>,
    pub recorded: Option<f64>,
    #[serde(rename = "constantVelocity")]
    pub constant_velocity: Option<f64>,
    /// Vehicle centres counted (per predictor).
    pub points: usize,
    /// Scenes whose drivable area is known from outlines, from lane centre lines, or not at all
    /// (their points are not counted).
    pub scenes_with_outlines: usize,
    pub scenes_with_lanes: usize,
    pub scenes_without_map: usize,
}

#[derive(Debug, Clone, Default)]
struct OffroadSums {
    model: OffroadCount,
    recorded: OffroadCount,
    cv: OffroadCount,
    outlines: usize,
    lanes: usize,
    none: usize,
}

impl OffroadSums {
    /// Adds the scored vehicles of one scene: `own` is the model's view, `cv` constant velocity.
    fn add(&mut self, scene: &Scene, p: &Prediction, own: &Forecast, cv: &Forecast) {
        let area = DrivableArea::of(scene);
        match area.definition() {
            Some(Definition::Outlines) => self.outlines += 1,
            Some(Definition::LaneDistance) => self.lanes += 1,
            None => {
                self.none += 1;
                return;
            }
        }
        let frame = &p.features.frame;
        let best = own.best_futures();
        for truth in p.truths.iter().filter(|t| t.kind == AgentKind::Vehicle) {
            let pick = |f: &Forecast, best: Option<&[usize]>| {
                let i = f.agents.iter().position(|a| a.agent == truth.agent)?;
                Some(f.agents[i].positions[best.map_or(0, |b| b[i])].clone())
            };
            let (Some(model), Some(baseline)) = (pick(own, Some(&best)), pick(cv, None)) else { continue };
            for k in (0..truth.valid.len()).filter(|&k| truth.valid[k]) {
                self.recorded.add(&area, frame.to_world(truth.positions[k]));
                if let (Some(m), Some(c)) = (model.get(k), baseline.get(k)) {
                    self.model.add(&area, frame.to_world(*m));
                    self.cv.add(&area, frame.to_world(*c));
                }
            }
        }
    }

    fn report(&self) -> OffroadReport {
        OffroadReport {
            model: self.model.rate(),
            recorded: self.recorded.rate(),
            constant_velocity: self.cv.rate(),
            points: self.model.points,
            scenes_with_outlines: self.outlines,
            scenes_with_lanes: self.lanes,
            scenes_without_map: self.none,
        }
    }
}

/// Width of the agent-count bins of [`EvalReport::by_agent_count`].
pub const AGENT_COUNT_BIN: usize = 8;

/// One bin of [`EvalReport::by_agent_count`]: scenes with `min_agents ..= max_agents` agents
/// (all the scene's agents, not only those the model keeps).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AgentCountRow {
    #[serde(rename = "minAgents")]
    pub min_agents: usize,
    #[serde(rename = "maxAgents")]
    pub max_agents: usize,
    pub scenes: usize,
    /// The longest horizon's label.
    pub horizon: String,
    /// Scored agents.
    pub agents: usize,
    #[serde(rename = "minADE")]
    pub min_ade: Option<f64>,
    #[serde(rename = "cvMinADE")]
    pub cv_min_ade: Option<f64>,
}

pub(crate) fn horizons_for(options: &EvalOptions, scene: &Scene) -> Vec<Horizon> {
    let dt = scene.timing.dt;
    let future = scene.timing.num_steps - scene.timing.current_step - 1;
    match &options.horizons {
        Some(h) => h.iter().map(|&s| Horizon::at(s, dt)).filter(|h| h.steps <= future).collect(),
        None => Horizon::womd(dt, future),
    }
}

/// Sums the tables of one model's [`Prediction`]s and of the constant-velocity baseline on the
/// same agents, scene by scene ([`evaluate`] feeds it the model's predictions; a test can feed
/// hand-made ones).
///
/// Views: the marginal table scores per-agent futures (a joint model's joint-as-marginal), the
/// all-agent joint table scene-level futures (a marginal model's marginal-as-joint over all its
/// scored agents), the pair table the interacting pair's joint futures (a joint model's joint
/// futures of the two agents; a marginal model's marginal-as-joint of the two agents alone, the
/// top `F` of its `F²` combinations). Scenes whose pair are not both scored add no pair row.
#[derive(Debug, Clone)]
pub struct Scorer {
    formulation: LossFormulation,
    num_futures: usize,
    task: EvalTask,
    aggregate: bool,
    criterion: MissCriterion,
    model: MetricsAccumulator,
    baseline: MetricsAccumulator,
    last_horizon: Vec<Horizon>,
    /// Per agent-count bin: scenes, the model's and the baseline's marginal sums at the longest horizon.
    bins: BTreeMap<usize, (usize, MetricsAccumulator, MetricsAccumulator)>,
    offroad: OffroadSums,
    scenes: usize,
}

impl Scorer {
    /// A scorer at `horizons` of a model trained with `formulation` that predicts `num_futures`
    /// futures.
    pub fn new(
        formulation: LossFormulation,
        num_futures: usize,
        horizons: Vec<Horizon>,
        options: &EvalOptions,
    ) -> Self {
        let last_horizon: Vec<Horizon> = horizons.iter().max_by_key(|h| h.steps).into_iter().copied().collect();
        Scorer {
            formulation,
            num_futures,
            task: options.task,
            aggregate: options.aggregate,
            criterion: options.criterion,
            model: MetricsAccumulator::new(horizons.clone(), options.criterion),
            baseline: MetricsAccumulator::new(horizons, options.criterion),
            last_horizon,
            bins: BTreeMap::new(),
            offroad: OffroadSums::default(),
            scenes: 0,
        }
    }

    /// Adds the prediction `p` of `scene` (the prepared scene it was made on); a prediction
    /// without scored agents is skipped.
    pub fn add(&mut self, scene: &Scene, p: &Prediction) {
        if p.truths.is_empty() {
            return;
        }
        self.scenes += 1;
        let agg = |f: Forecast| if self.aggregate { f.aggregate(AGGREGATION_RADIUS) } else { f };
        let (marginal_view, joint_view, own) = match self.formulation {
            LossFormulation::Joint => (p.joint.joint_as_marginal(), p.joint.clone(), p.joint.clone()),
            LossFormulation::Marginal => {
                (p.marginal.clone(), p.marginal.marginal_as_joint(self.num_futures), p.marginal.clone())
            }
        };
        let marginal_view = agg(marginal_view);
        self.model.add_marginal(&marginal_view, &p.truths);
        self.model.add_joint(&agg(joint_view), &p.truths);
        self.model.add_overlap(&own, &p.truths);
        let scored: Vec<usize> = p.truths.iter().map(|t| t.agent).collect();
        let cv = constant_velocity(scene, &p.features.frame, &scored);
        self.offroad.add(scene, p, &own, &cv);
        self.baseline.add_marginal(&cv, &p.truths);
        self.baseline.add_joint(&cv, &p.truths);
        self.baseline.add_overlap(&cv, &p.truths);
        if let Some(pair) = scene.interacting_pair.filter(|pair| pair.iter().all(|a| scored.contains(a))) {
            let pair_view = match self.formulation {
                LossFormulation::Joint => pair_forecast(&p.joint, pair),
                LossFormulation::Marginal => {
                    pair_forecast(&p.marginal, pair).map(|f| f.marginal_as_joint(self.num_futures))
                }
            };
            if let Some(view) = pair_view {
                self.model.add_pair(&agg(view), &p.truths, pair);
            }
            self.baseline.add_pair(&cv, &p.truths, pair);
        }
        let bin = scene.agents.len().saturating_sub(1) / AGENT_COUNT_BIN;
        let entry = self.bins.entry(bin).or_insert_with(|| {
            let new = || MetricsAccumulator::new(self.last_horizon.clone(), self.criterion);
            (0, new(), new())
        });
        entry.0 += 1;
        entry.1.add_marginal(&marginal_view, &p.truths);
        entry.2.add_marginal(&cv, &p.truths);
    }

    /// The report of everything added.
    pub fn finish(self) -> EvalReport {
        let by_agent_count = match self.last_horizon.first().map(Horizon::label) {
            Some(label) => self
                .bins
                .into_iter()
                .map(|(bin, (scenes, model, cv))| {
                    let (model, cv) = (model.report(), cv.report());
                    let row = model.marginal_row(&label, POOLED);
                    AgentCountRow {
                        min_agents: bin * AGENT_COUNT_BIN + 1,
                        max_agents: (bin + 1) * AGENT_COUNT_BIN,
                        scenes,
                        horizon: label.clone(),
                        agents: row.map_or(0, |r| r.agents),
                        min_ade: row.and_then(|r| r.min_ade),
                        cv_min_ade: cv.marginal_row(&label, POOLED).and_then(|r| r.min_ade),
                    }
                })
                .collect(),
            None => Vec::new(),
        };
        EvalReport {
            task: self.task,
            scenes: self.scenes,
            model: self.model.report(),
            constant_velocity: self.baseline.report(),
            by_agent_count,
            offroad_rate: self.offroad.report(),
        }
    }
}

/// The report of `predictions` of a model trained with `formulation` (`num_futures` futures),
/// prediction `i` made on the prepared scene `scenes[i]`, at the horizons of `options` for the
/// first scene.
pub fn score(
    formulation: LossFormulation,
    num_futures: usize,
    scenes: &[Scene],
    predictions: &[Prediction],
    options: &EvalOptions,
) -> EvalReport {
    let horizons = scenes.first().map_or_else(Vec::new, |s| horizons_for(options, s));
    let mut scorer = Scorer::new(formulation, num_futures, horizons, options);
    for (scene, p) in scenes.iter().zip(predictions) {
        scorer.add(scene, p);
    }
    scorer.finish()
}

/// Evaluates a model trained with `formulation` on `set`.
pub fn evaluate(
    model: &SceneTransformer,
    config: &ModelConfig,
    formulation: LossFormulation,
    set: &SceneSet,
    options: &EvalOptions,
    device: &Device,
) -> Result<EvalReport, SampleError> {
    let mut reports = evaluate_views(model, config, formulation, set, options, &[options.task], device)?;
    Ok(reports.remove(0))
}

/// Evaluates `set` once per mask and scores it in every view of `tasks`: the motion-prediction
/// views ([`EvalTask::is_motion_prediction`]: Mp, MpAv, MpOthers) share one forward pass on the
/// union of their scored agents; any other task gets its own. One report per task, in order.
pub fn evaluate_views(
    model: &SceneTransformer,
    config: &ModelConfig,
    formulation: LossFormulation,
    set: &SceneSet,
    options: &EvalOptions,
    tasks: &[EvalTask],
    device: &Device,
) -> Result<Vec<EvalReport>, SampleError> {
    evaluate_views_into(model, config, formulation, set, options, tasks, device, &mut |_| {})
}

/// One scored prediction of [`evaluate_views_into`]: the view, the scene as stored and as the
/// model saw it ([`ModelConfig::prepare`]), and the prediction restricted to the view's agents.
pub struct ScoredView<'a> {
    pub task: EvalTask,
    pub original: &'a Scene,
    pub prepared: &'a Scene,
    pub prediction: &'a Prediction,
}

/// [`evaluate_views`], handing every scored prediction to `sink` as well (`eval --report`
/// writes them: [`crate::report`]).
#[allow(clippy::too_many_arguments)]
pub fn evaluate_views_into(
    model: &SceneTransformer,
    config: &ModelConfig,
    formulation: LossFormulation,
    set: &SceneSet,
    options: &EvalOptions,
    tasks: &[EvalTask],
    device: &Device,
    sink: &mut dyn FnMut(ScoredView<'_>),
) -> Result<Vec<EvalReport>, SampleError> {
    let model = model.valid();
    let first = config.prepare(&set.get(0)?);
    let horizons = horizons_for(options, &first);
    let mut scorers: Vec<Scorer> = tasks
        .iter()
        .map(|&task| {
            Scorer::new(formulation, config.num_futures, horizons.clone(), &EvalOptions { task, ..options.clone() })
        })
        .collect();
    // The passes: one for the motion-prediction views together, one per other task.
    let mut passes: Vec<Vec<usize>> = Vec::new();
    let mp: Vec<usize> = (0..tasks.len()).filter(|&k| tasks[k].is_motion_prediction()).collect();
    if !mp.is_empty() {
        passes.push(mp);
    }
    passes.extend((0..tasks.len()).filter(|&k| !tasks[k].is_motion_prediction()).map(|k| vec![k]));
    let chunk = options.batch_size.max(1) * 4;
    for start in (0..set.len()).step_by(chunk) {
        let originals = (start..(start + chunk).min(set.len())).map(|i| set.get(i)).collect::<Result<Vec<_>, _>>()?;
        let scenes: Vec<Scene> = originals.iter().map(|s| config.prepare(s)).collect();
        for pass in &passes {
            let task = tasks[pass[0]];
            let masks: Vec<TaskMask> = scenes.iter().map(|s| task.mask(s)).collect();
            let scored: Vec<Vec<usize>> = scenes
                .iter()
                .map(|s| {
                    let mut all: Vec<usize> = pass.iter().flat_map(|&k| tasks[k].scored(s)).collect();
                    all.sort_unstable();
                    all.dedup();
                    all
                })
                .collect();
            let predictions = predict_with_masks(&model, config, &scenes, &masks, &scored, options, device)?;
            for ((scene, p), original) in scenes.iter().zip(&predictions).zip(&originals) {
                if let [k] = pass[..] {
                    scorers[k].add(scene, p);
                    sink(ScoredView { task: tasks[k], original, prepared: scene, prediction: p });
                    continue;
                }
                for &k in pass {
                    let view = tasks[k].scored(scene);
                    let restricted = p.restricted(|a| view.contains(&a));
                    scorers[k].add(scene, &restricted);
                    sink(ScoredView { task: tasks[k], original, prepared: scene, prediction: &restricted });
                }
            }
        }
    }
    Ok(scorers.into_iter().map(Scorer::finish).collect())
}
