//! [`TrainingConfig`]: everything a training run depends on, saved as JSON beside its checkpoints
//! so `--resume` continues the very same run. Defaults are the paper's (Appendix, "Training
//! details"): Adam with learning rate 1e-4 and β = (0.9, 0.999), linear warm-up over the first 0.1
//! epoch, gradient-norm clipping at 5.0, scene rotation uniform in [−π/2, π/2] after centring, and
//! agent dropout 0.1 on agents that are neither the AV nor to be predicted.

use burn::config::Config;
use model::ModelConfig;
use model::nn::loss::LossFormulation;
use scene::AgentKind;
use serde::{Deserialize, Serialize};

/// Which tasks the masks of a run are drawn from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Tasks {
    /// Motion prediction only.
    Mp,
    /// MP, CMP and GCP, a third each.
    Multitask,
}

impl std::str::FromStr for Tasks {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "mp" => Ok(Tasks::Mp),
            "multitask" => Ok(Tasks::Multitask),
            other => Err(format!("unknown tasks {other:?}: expected mp or multitask")),
        }
    }
}

impl Tasks {
    pub fn as_str(self) -> &'static str {
        match self {
            Tasks::Mp => "mp",
            Tasks::Multitask => "multitask",
        }
    }
}

/// `s` split at its `=` into a name and a value, or an error naming `what` and the `form` expected.
fn name_equals<'a>(s: &'a str, what: &str, form: &str) -> Result<(&'a str, &'a str), String> {
    s.split_once('=').ok_or_else(|| format!("{what} {s:?} is not {form}"))
}

/// How often the counterfactual pairs of one intervention are drawn ([`TrainingConfig::pair_weights`]).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PairWeight {
    /// The intervention's name, as the re-runs carry it (`metadata.extra["intervention"]`).
    pub intervention: String,
    /// Draws of each such pair per draw of an unlisted one.
    pub weight: usize,
}

impl std::str::FromStr for PairWeight {
    type Err = String;
    /// `NAME=K`, e.g. `go-first=3`.
    fn from_str(s: &str) -> Result<Self, String> {
        let (name, weight) = name_equals(s, "pair weight", "NAME=K (e.g. go-first=3)")?;
        let weight = weight
            .trim()
            .parse()
            .map_err(|_| format!("pair weight {s:?}: {weight:?} is not a whole number of draws"))?;
        let name = name.trim();
        if name.is_empty() {
            return Err(format!("pair weight {s:?} names no intervention"));
        }
        Ok(PairWeight { intervention: name.to_string(), weight })
    }
}

/// How much each agent of one kind weighs in the loss ([`TrainingConfig::kind_weights`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KindWeight {
    /// The agent kind, as `AgentKind::as_str` spells it (`vehicle`, `pedestrian`, `cyclist`, `other`).
    pub kind: String,
    /// The factor on each such agent's regression loss, against 1 for every kind not listed.
    pub weight: f64,
}

impl std::str::FromStr for KindWeight {
    type Err = String;
    /// `KIND=W`, e.g. `pedestrian=2`.
    fn from_str(s: &str) -> Result<Self, String> {
        let (kind, weight) = name_equals(s, "kind weight", "KIND=W (e.g. pedestrian=2)")?;
        let weight: f64 =
            weight.trim().parse().map_err(|_| format!("kind weight {s:?}: {weight:?} is not a number"))?;
        let kind = kind.trim();
        if !is_agent_kind(kind) {
            let known: Vec<&str> = AgentKind::ALL.iter().map(|k| k.as_str()).collect();
            return Err(format!("kind weight {s:?}: {kind:?} is not an agent kind ({})", known.join(", ")));
        }
        Ok(KindWeight { kind: kind.to_string(), weight })
    }
}

/// `name` is an agent kind as `AgentKind::as_str` spells it.
fn is_agent_kind(name: &str) -> bool {
    AgentKind::ALL.iter().any(|k| k.as_str() == name)
}

/// A training run.
#[derive(Config, Debug)]
pub struct TrainingConfig {
    /// The model.
    pub model: ModelConfig,
    /// The preset the model configuration came from, for the model card.
    #[config(default = "String::from(\"custom\")")]
    pub preset: String,
    /// Joint or marginal loss.
    pub loss: LossFormulation,
    /// The tasks masks are drawn from.
    pub tasks: Tasks,
    /// Scenes per step. Default: 8.
    #[config(default = 8)]
    pub batch_size: usize,
    /// Optimiser steps.
    pub steps: usize,
    /// Peak learning rate. Default: 1e-4.
    #[config(default = 1e-4)]
    pub learning_rate: f64,
    /// Adam β₁. Default: 0.9.
    #[config(default = 0.9)]
    pub beta_1: f32,
    /// Adam β₂. Default: 0.999.
    #[config(default = 0.999)]
    pub beta_2: f32,
    /// Linear warm-up length in epochs. Default: 0.1.
    #[config(default = 0.1)]
    pub warmup_epochs: f64,
    /// Global gradient-norm clipping threshold. Default: 5.0.
    #[config(default = 5.0)]
    pub grad_clip_norm: f64,
    /// Largest scene rotation of the augmentation (radians); 0 disables it. Default: π/2.
    #[config(default = "std::f64::consts::FRAC_PI_2")]
    pub max_rotation: f64,
    /// Probability of dropping each agent that is neither the AV nor to be predicted. Default: 0.1.
    #[config(default = 0.1)]
    pub agent_dropout: f64,
    /// Weight of the classification loss. Default: 0.1.
    #[config(default = 0.1)]
    pub classification_weight: f64,
    /// Label smoothing of the classification target. Default: 0.
    #[config(default = 0.0)]
    pub label_smoothing: f64,
    /// Seed of initialisation, data order, masks and augmentation. Default: 0.
    #[config(default = 0)]
    pub seed: u64,
    /// Evaluate on the validation scenes every this many steps (0: only at the end). Default: 200.
    #[config(default = 200)]
    pub validate_every: usize,
    /// Write a checkpoint every this many steps (0: only at the end). Default: 100.
    #[config(default = 100)]
    pub checkpoint_every: usize,
    /// Learning-rate decay: after this step the rate falls along a half cosine from the peak to
    /// [`Self::decay_final_fraction`] of it at the last step. 0: no decay (constant after the
    /// warm-up, the paper's schedule). A resumed run may change it, like `steps`: a run trained
    /// at a constant rate can be continued and annealed. Default: 0.
    #[config(default = 0)]
    pub decay_from_step: usize,
    /// Where the decay ends, as a fraction of the peak rate. Default: 0.1.
    #[config(default = 0.1)]
    pub decay_final_fraction: f64,
    /// Stochastic weight averaging ([`crate::weight_average`]): from this step on, the run keeps
    /// the mean of the weights after every step, validates it at the end and exports it in place
    /// of the last weights (its checkpoints hold both). 0: none, the last weights are the model.
    /// A resumed run may add or move it, like `steps`; a mean a checkpoint does not hold starts at
    /// the step the run resumes from. Default: 0.
    #[config(default = 0)]
    pub average_from_step: usize,
    /// Keep the best validated weights by this validation metric (`minADE`, `minADE@3s`, …:
    /// [`crate::best_checkpoint`]) in `RUN/checkpoints/best` and export them in place of the last
    /// (or averaged) weights; needs a validation set. A resumed run may add, change or drop it,
    /// like `steps`. Default: none (the last weights are the model).
    #[config(default = "None")]
    pub keep_best: Option<String>,
    /// The validation's horizons in seconds (e.g. `[4.8]` for ETH/UCY's 12 future steps at
    /// 0.4 s); none: WOMD's 3, 5 and 8 s where the validation scenes' future reaches, as `eval`
    /// scores by default. They name the validation's figures (`minADE@4.8s`) and so the metric
    /// [`Self::keep_best`] reads. Default: none.
    #[config(default = "None")]
    pub validation_horizons: Option<Vec<f32>>,
    /// Data-parallel shards of each batch, each on its own thread with its own replica of the
    /// model, gradients summed (`crate::shards`). Batch norm's batch statistics are then per
    /// shard. Default: 1 (the whole batch on one thread).
    #[config(default = 1)]
    pub shards: usize,
    /// Counterfactual pairs per batch (`crate::sampler`): a factual scene of the training set and
    /// one of its counterfactual re-runs (`generate --counterfactuals K`), both under CMP on the
    /// intervened agent, with the same rotation and dropout, so that the two samples differ only
    /// in that agent's future and the others' reactions. The rest of the batch is drawn from the
    /// factual scenes only (a re-run's future is only true given its intervention). Default: 0
    /// (every scene of the set drawn alike).
    #[config(default = 0)]
    pub counterfactual_pairs: usize,
    /// Weight of the counterfactual pairs' reaction loss (`crate::reaction_loss`): every future's
    /// predicted change between the two samples of a pair against the true change of the other
    /// agents. Needs [`Self::counterfactual_pairs`]. Default: 0 (the paper's loss only).
    #[config(default = 0.0)]
    pub reaction_weight: f64,
    /// A counterfactual pair's two samples take one best future together, the one with the least
    /// summed loss (joint loss only: [`model::nn::loss::LossConfig::forward_paired`]): a future
    /// then fits both worlds only when it reads the intervened agent's shown future. Needs
    /// [`Self::counterfactual_pairs`]. Default: false.
    #[config(default = false)]
    pub pair_minimum: bool,
    /// Weight of the road loss (`crate::road_loss`): every future's predicted vehicle centres
    /// beyond half a lane (or the recorded position's own distance) from the lane centre lines
    /// are pulled back toward them. Default: 0 (the paper's loss only).
    #[config(default = 0.0)]
    pub road_weight: f64,
    /// Weight of the goal path loss (`crate::goal_path_loss`): a goal-conditioned agent's hidden
    /// path to its goal, supervised in every future. Default: 0 (the paper's loss only).
    #[config(default = 0.0)]
    pub goal_path_weight: f64,
    /// How often a pair of each intervention is drawn, against 1 for every intervention not
    /// listed (`crate::sampler`): `("go-first", 3)` makes each go-first pair three times as
    /// likely as a stop pair, 0 leaves an intervention out. Needs
    /// [`Self::counterfactual_pairs`]; a name no pair of the training set has is an error when
    /// the sampler is built. Default: none (every pair alike).
    #[config(default = "Vec::new()")]
    pub pair_weights: Vec<PairWeight>,
    /// How much each agent of a kind weighs in the paper's loss, against 1 for every kind not
    /// listed (ours, not the paper's: [`model::nn::loss::LossConfig::forward_paired`]'s agent
    /// weight): `("pedestrian", 2)` doubles every pedestrian's regression loss, and so its say in
    /// which future is the joint best, so that a run does not trade pedestrians and cyclists,
    /// whose errors are a few decimetres, for the metres of the vehicles. Default: none (every
    /// agent 1, the paper).
    #[config(default = "Vec::new()")]
    pub kind_weights: Vec<KindWeight>,
    /// The share of counterfactual pairs conditioned on the intervened agent's goal (GCP on its
    /// last valid future step, without heading: what the app's star gives) instead of its whole
    /// future (CMP). Needs [`Self::counterfactual_pairs`]. Default: 0 (every pair CMP).
    #[config(default = 0.0)]
    pub pair_goal_share: f64,
    /// The intervened agent's own change counts in the reaction loss (it never does otherwise:
    /// its change is the intervention). Only goal-conditioned pairs hide any of its path, so
    /// this changes nothing without [`Self::pair_goal_share`]; kept to reproduce the first
    /// goal-conditioned run of the shipped joint model (README), trained before it was left out.
    /// Default: false.
    #[config(default = false)]
    pub reaction_of_intervened: bool,
    /// Start from these weights (a `.stw` file, e.g. a shipped model) instead of a fresh
    /// initialisation; their configuration must be [`Self::model`]. A resumed run starts from its
    /// checkpoint. Default: none.
    #[config(default = "None")]
    pub init_weights: Option<String>,
    /// The target scale of the position term's `LaplaceKL`, metres
    /// ([`model::nn::loss::LossConfig::laplace_target_scale`]): the paper's 1.0, or 0 for the
    /// negative log-likelihood of the ground truth that every run before 2026-12-21 trained with
    /// (a `training.json` without the field reads as 0). Default: 1 (the paper).
    #[config(default = 1.0)]
    pub laplace_target_scale: f64,
    /// Z2's scale outputs start at zero (every Laplace scale 0.70 m) before the first step
    /// ([`model::SceneTransformer::with_scale_outputs_reset`]): for [`Self::init_weights`]
    /// trained with the likelihood, whose scales sit at the 1 cm floor wherever the error was
    /// about 0 (visible steps, a flat scene's height), where the KL of target scale 1 costs about
    /// 94 per axis and step (`ln 0.01 + 100 − 1`). Default: false.
    #[config(default = false)]
    pub reset_scale_outputs: bool,
    /// Where the model's anchor inputs ([`model::ModelConfig::anchor_inputs`]) are new — a fresh
    /// model, or [`Self::init_weights`] without them — their weights start drawn from burn's
    /// default initialisation scaled by this factor instead of at zero (0: zero, the trained
    /// model's predictions kept exactly). Default: 0.
    #[config(default = 0.0)]
    pub anchor_input_init_scale: f64,
    /// The reaction loss counts only the factual sample's best future, not every future
    /// ([`crate::reaction_loss::ReactionFutures::Best`]). Needs [`Self::reaction_weight`].
    /// Default: false (every future).
    #[config(default = false)]
    pub reaction_best_future: bool,
    /// The reaction loss counts only the agents whose true future moves by more than 2 m (a
    /// still-agent weight of 0, [`crate::reaction_loss::ReactionTerm::still_weight`]), the others
    /// left to the paper's loss of each sample. Needs [`Self::reaction_weight`]; not with a
    /// [`Self::reaction_still_weight`] other than 1. Default: false (every other agent).
    #[config(default = false)]
    pub reaction_reacting_only: bool,
    /// The reaction loss's weight of the agents whose true future moves by no more than 2 m
    /// ([`crate::reaction_loss::ReactionTerm::still_weight`]), in [0, 1]; the reacting agents
    /// weigh 1. Default: 1 (every other agent alike).
    #[config(default = 1.0)]
    pub reaction_still_weight: f64,
    /// The reaction loss's Huber threshold, metres ([`crate::reaction_loss::ReactionTerm`]):
    /// squared below, linear above; a threshold past every change (say 100) makes it a squared
    /// error, whose minimiser under doubt is the mean change, not the median. Default: 1.
    #[config(default = 1.0)]
    pub reaction_huber_delta: f64,
}

impl TrainingConfig {
    /// Fills the fields a configuration written before they existed lacks (the learning-rate
    /// decay: none; the model's newer fields: [`ModelConfig::fill_defaults`]) in JSON, so that
    /// an older `training.json` still reads and compares equal to the same run written today.
    pub fn fill_defaults(config: &mut serde_json::Value) {
        let Some(given) = config.as_object_mut() else { return };
        if let Some(model) = given.get_mut("model") {
            ModelConfig::fill_defaults(model);
        }
        let defaults = TrainingConfig::new(ModelConfig::small(), LossFormulation::Joint, Tasks::Mp, 1);
        given.entry("decay_from_step").or_insert(defaults.decay_from_step.into());
        given.entry("decay_final_fraction").or_insert(defaults.decay_final_fraction.into());
        given.entry("average_from_step").or_insert(defaults.average_from_step.into());
        given.entry("keep_best").or_insert(serde_json::Value::Null);
        given.entry("validation_horizons").or_insert(serde_json::Value::Null);
        given.entry("shards").or_insert(defaults.shards.into());
        given.entry("counterfactual_pairs").or_insert(defaults.counterfactual_pairs.into());
        given.entry("reaction_weight").or_insert(defaults.reaction_weight.into());
        given.entry("pair_minimum").or_insert(defaults.pair_minimum.into());
        given.entry("road_weight").or_insert(defaults.road_weight.into());
        given.entry("goal_path_weight").or_insert(defaults.goal_path_weight.into());
        given.entry("pair_weights").or_insert(serde_json::Value::Array(Vec::new()));
        given.entry("kind_weights").or_insert(serde_json::Value::Array(Vec::new()));
        given.entry("pair_goal_share").or_insert(defaults.pair_goal_share.into());
        given.entry("reaction_of_intervened").or_insert(defaults.reaction_of_intervened.into());
        given.entry("init_weights").or_insert(serde_json::Value::Null);
        // Written before the field existed: trained with the likelihood, not today's default.
        given.entry("laplace_target_scale").or_insert(0.0.into());
        given.entry("reset_scale_outputs").or_insert(defaults.reset_scale_outputs.into());
        given.entry("anchor_input_init_scale").or_insert(defaults.anchor_input_init_scale.into());
        given.entry("reaction_best_future").or_insert(defaults.reaction_best_future.into());
        given.entry("reaction_reacting_only").or_insert(defaults.reaction_reacting_only.into());
        given.entry("reaction_huber_delta").or_insert(defaults.reaction_huber_delta.into());
        given.entry("reaction_still_weight").or_insert(defaults.reaction_still_weight.into());
    }

    /// Warm-up steps for a training set of `train_scenes` scenes: 0.1 epoch by default, at least 1.
    pub fn warmup_steps(&self, train_scenes: usize) -> usize {
        let per_epoch = train_scenes as f64 / self.batch_size.max(1) as f64;
        (self.warmup_epochs * per_epoch).ceil().max(1.0) as usize
    }

    /// The learning rate of step `step` (1-based): linear warm-up to the peak, then constant, or
    /// with [`Self::decay_from_step`] a half cosine down to [`Self::decay_final_fraction`] of the
    /// peak at step [`Self::steps`].
    pub fn learning_rate_at(&self, step: usize, warmup_steps: usize) -> f64 {
        let warm = self.learning_rate * (step as f64 / warmup_steps.max(1) as f64).min(1.0);
        if self.decay_from_step == 0 || step <= self.decay_from_step || self.steps <= self.decay_from_step {
            return warm;
        }
        let progress = ((step - self.decay_from_step) as f64 / (self.steps - self.decay_from_step) as f64).min(1.0);
        let f = self.decay_final_fraction;
        warm * (f + (1.0 - f) * 0.5 * (1.0 + (std::f64::consts::PI * progress).cos()))
    }

    /// Each agent kind's loss weight, indexed by `AgentKind::index` (1 for a kind not listed in
    /// [`Self::kind_weights`]).
    pub fn kind_weight_table(&self) -> [f64; AgentKind::ALL.len()] {
        AgentKind::ALL.map(|k| self.kind_weights.iter().find(|w| w.kind == k.as_str()).map_or(1.0, |w| w.weight))
    }

    /// Checks the values a run cannot start with.
    pub fn check(&self) -> Result<(), String> {
        if self.batch_size == 0 {
            return Err("batch size is 0".into());
        }
        if self.steps == 0 {
            return Err("steps is 0".into());
        }
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            return Err(format!("learning rate {} is not a positive number", self.learning_rate));
        }
        if !(0.0..=1.0).contains(&self.agent_dropout) {
            return Err(format!("agent dropout {} is not a probability", self.agent_dropout));
        }
        if !(0.0..=1.0).contains(&self.decay_final_fraction) {
            return Err(format!("decay final fraction {} is not in [0, 1]", self.decay_final_fraction));
        }
        if self.decay_from_step > 0 && self.decay_from_step >= self.steps {
            return Err(format!(
                "the decay starts at step {} but the run ends at {}",
                self.decay_from_step, self.steps
            ));
        }
        if self.average_from_step > self.steps {
            return Err(format!(
                "the weight average starts at step {} but the run ends at {}",
                self.average_from_step, self.steps
            ));
        }
        if let Some(metric) = &self.keep_best {
            crate::best_checkpoint::check_name(metric)?;
        }
        if let Some(horizons) = &self.validation_horizons {
            if horizons.is_empty() {
                return Err("validation horizons: none given".into());
            }
            if let Some(h) = horizons.iter().find(|h| !(h.is_finite() && **h > 0.0)) {
                return Err(format!("validation horizon {h} is not a positive number of seconds"));
            }
        }
        if 2 * self.counterfactual_pairs > self.batch_size {
            return Err(format!(
                "{} counterfactual pairs are {} scenes, more than the batch of {}",
                self.counterfactual_pairs,
                2 * self.counterfactual_pairs,
                self.batch_size
            ));
        }
        if !(self.reaction_weight >= 0.0 && self.reaction_weight.is_finite()) {
            return Err(format!("reaction weight {} is not a non-negative number", self.reaction_weight));
        }
        if !(self.road_weight >= 0.0 && self.road_weight.is_finite()) {
            return Err(format!("road weight {} is not a non-negative number", self.road_weight));
        }
        if !(self.goal_path_weight >= 0.0 && self.goal_path_weight.is_finite()) {
            return Err(format!("goal path weight {} is not a non-negative number", self.goal_path_weight));
        }
        if !self.anchor_input_init_scale.is_finite() {
            return Err(format!("anchor input init scale {} is not a number", self.anchor_input_init_scale));
        }
        if !(self.laplace_target_scale >= 0.0 && self.laplace_target_scale.is_finite()) {
            return Err(format!("Laplace target scale {} is not a non-negative number", self.laplace_target_scale));
        }
        if self.reaction_best_future && self.reaction_weight <= 0.0 {
            return Err("the reaction loss's best future (reaction_best_future) needs a reaction weight".into());
        }
        if self.reaction_reacting_only && self.reaction_weight <= 0.0 {
            return Err(
                "the reaction loss's reacting agents only (reaction_reacting_only) need a reaction weight".into()
            );
        }
        if !(0.0..=1.0).contains(&self.reaction_still_weight) {
            return Err(format!("reaction still-agent weight {} is not in [0, 1]", self.reaction_still_weight));
        }
        if self.reaction_still_weight != 1.0 && self.reaction_weight <= 0.0 {
            return Err("the reaction loss's still-agent weight (reaction_still_weight) needs a reaction weight".into());
        }
        if self.reaction_reacting_only && self.reaction_still_weight != 1.0 {
            return Err(format!(
                "reaction_reacting_only is a still-agent weight of 0; give it or reaction_still_weight {}, not both",
                self.reaction_still_weight
            ));
        }
        if !(self.reaction_huber_delta > 0.0 && self.reaction_huber_delta.is_finite()) {
            return Err(format!(
                "reaction Huber threshold {} m is not a positive number of metres",
                self.reaction_huber_delta
            ));
        }
        if self.reaction_weight > 0.0 && self.counterfactual_pairs == 0 {
            return Err("a reaction weight needs counterfactual pairs (--counterfactual-pairs P)".into());
        }
        if (!self.pair_weights.is_empty() || self.pair_goal_share > 0.0) && self.counterfactual_pairs == 0 {
            return Err(
                "pair weights and a pair goal share need counterfactual pairs (--counterfactual-pairs P)".into()
            );
        }
        if !(0.0..=1.0).contains(&self.pair_goal_share) {
            return Err(format!("pair goal share {} is not in [0, 1]", self.pair_goal_share));
        }
        for (i, w) in self.pair_weights.iter().enumerate() {
            if self.pair_weights[..i].iter().any(|v| v.intervention == w.intervention) {
                return Err(format!("intervention {:?} is weighted twice", w.intervention));
            }
        }
        for (i, w) in self.kind_weights.iter().enumerate() {
            if !is_agent_kind(&w.kind) {
                return Err(format!("kind weight: {:?} is not an agent kind", w.kind));
            }
            if !(w.weight > 0.0 && w.weight.is_finite()) {
                return Err(format!("kind weight of {} is {}, not a positive number", w.kind, w.weight));
            }
            if self.kind_weights[..i].iter().any(|v| v.kind == w.kind) {
                return Err(format!("agent kind {:?} is weighted twice", w.kind));
            }
        }
        if self.pair_minimum && (self.counterfactual_pairs == 0 || self.loss != LossFormulation::Joint) {
            return Err("a pair minimum needs counterfactual pairs and the joint loss".into());
        }
        if (self.reaction_weight > 0.0 || self.pair_minimum) && self.shards > 1 {
            // The shards are chunks of ⌈B / shards⌉ scenes; a pair's two samples must share one.
            let per_shard = self.batch_size.div_ceil(self.shards);
            let ordinary = self.batch_size - 2 * self.counterfactual_pairs;
            if let Some(j) = (0..self.counterfactual_pairs)
                .find(|j| (ordinary + 2 * j) / per_shard != (ordinary + 2 * j + 1) / per_shard)
            {
                return Err(format!(
                    "{} shards of a batch of {} cut counterfactual pair {j} in two (its reaction loss and pair minimum need both samples in one shard): pick shards that divide the batch into even parts",
                    self.shards, self.batch_size
                ));
            }
        }
        if self.grad_clip_norm <= 0.0 {
            return Err(format!("gradient clipping norm {} is not positive", self.grad_clip_norm));
        }
        if !self.model.d_model.is_multiple_of(self.model.num_heads) {
            return Err(format!("d_model {} is not divisible by {} heads", self.model.d_model, self.model.num_heads));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn warm_up_is_linear_over_a_tenth_of_an_epoch() {
        let c = TrainingConfig::new(ModelConfig::small(), LossFormulation::Joint, Tasks::Multitask, 1000);
        assert_eq!(c.warmup_steps(800), 10);
        assert!((c.learning_rate_at(5, 10) - 5e-5).abs() < 1e-12);
        assert_eq!(c.learning_rate_at(10, 10), 1e-4);
        assert_eq!(c.learning_rate_at(500, 10), 1e-4);
        let json = serde_json::to_string(&c).expect("json");
        let back: TrainingConfig = serde_json::from_str(&json).expect("parse");
        assert_eq!(back.max_rotation, std::f64::consts::FRAC_PI_2);
        assert_eq!(back.tasks, Tasks::Multitask);
        // A config written before the decay fields reads with no decay.
        let mut old: serde_json::Value = serde_json::from_str(&json).expect("value");
        old.as_object_mut().expect("object").remove("decay_from_step");
        old.as_object_mut().expect("object").remove("decay_final_fraction");
        // … and one written before the model's lane anchors and before its input settings were
        // nested (all at the top level of `model`), with lane anchors off, equals today's.
        let model = old["model"].as_object_mut().expect("model");
        let input = model.remove("input").expect("nested input settings");
        for (k, v) in input.as_object().expect("object") {
            model.insert(k.clone(), v.clone());
        }
        // (Nor had it the fan of turning anchors, which came after the nesting.)
        for later in ["lane_anchors", "anchor_turns", "anchor_turn_rate_max"] {
            model.remove(later);
        }
        TrainingConfig::fill_defaults(&mut old);
        let back: TrainingConfig = serde_json::from_value(old.clone()).expect("parse an older config");
        assert_eq!(back.decay_from_step, 0);
        let today = TrainingConfig {
            model: {
                let mut m = ModelConfig::small();
                m.input.lane_anchors = false;
                m
            },
            ..c.clone()
        };
        // (As the resume check reads both: from JSON text.)
        let mut today: serde_json::Value =
            serde_json::from_str(&serde_json::to_string(&today).expect("json")).expect("value");
        TrainingConfig::fill_defaults(&mut today);
        assert_eq!(old, today);
    }

    #[test]
    fn keep_best_names_a_validation_metric() {
        let c = TrainingConfig::new(ModelConfig::small(), LossFormulation::Joint, Tasks::Multitask, 10);
        assert!(c.clone().with_keep_best(Some("minADE".into())).check().is_ok());
        assert!(c.clone().with_keep_best(Some("mAP@3s".into())).check().is_ok());
        let refused = c.clone().with_keep_best(Some("ade@3s".into())).check().unwrap_err();
        assert!(refused.contains("\"ade@3s\" is not a validation metric"), "{refused}");
        assert!(c.clone().with_validation_horizons(Some(vec![4.8])).check().is_ok());
        let refused = c.clone().with_validation_horizons(Some(vec![3.0, -1.0])).check().unwrap_err();
        assert!(refused.contains("validation horizon -1 is not a positive number"), "{refused}");
        assert!(c.with_validation_horizons(Some(vec![])).check().unwrap_err().contains("none given"));
    }

    #[test]
    fn the_decay_is_a_half_cosine_to_its_final_fraction() {
        let c = TrainingConfig::new(ModelConfig::small(), LossFormulation::Joint, Tasks::Multitask, 2000)
            .with_learning_rate(1e-3)
            .with_decay_from_step(1000)
            .with_decay_final_fraction(0.1);
        assert!(c.check().is_ok());
        assert_eq!(c.learning_rate_at(1000, 10), 1e-3, "the peak until the decay starts");
        assert!((c.learning_rate_at(1500, 10) - 0.55e-3).abs() < 1e-12, "halfway: (1 + f) / 2 of the peak");
        assert!((c.learning_rate_at(2000, 10) - 1e-4).abs() < 1e-12, "the final fraction at the last step");
        assert!(c.learning_rate_at(1200, 10) > c.learning_rate_at(1800, 10));
        assert!(c.clone().with_decay_from_step(2000).check().is_err(), "a decay that never starts is refused");
        assert!(c.with_decay_final_fraction(1.5).check().is_err());
    }

    #[test]
    fn a_reaction_weight_needs_pairs_and_shards_that_keep_them_whole() {
        let c = TrainingConfig::new(ModelConfig::small(), LossFormulation::Joint, Tasks::Multitask, 10)
            .with_batch_size(8)
            .with_reaction_weight(1.0);
        assert!(c.check().unwrap_err().contains("needs counterfactual pairs"));
        let c = c.with_counterfactual_pairs(2);
        assert!(c.check().is_ok());
        assert!(c.clone().with_shards(2).check().is_ok(), "4 + 4: both pairs in the second shard");
        let err = c.clone().with_batch_size(7).with_shards(2).check().unwrap_err();
        assert!(err.contains("cut counterfactual pair 0 in two"), "{err}");
        assert!(c.clone().with_reaction_weight(-1.0).check().unwrap_err().contains("not a non-negative number"));
        assert!(c.clone().with_road_weight(f64::NAN).check().unwrap_err().contains("road weight NaN"));
        assert!(c.clone().with_road_weight(10.0).check().is_ok());
        let refused = c.clone().with_goal_path_weight(-0.5).check().unwrap_err();
        assert!(refused.contains("goal path weight -0.5 is not a non-negative number"), "{refused}");
        assert!(c.clone().with_goal_path_weight(2.0).check().is_ok());
        let refused = c.clone().with_laplace_target_scale(-1.0).check().unwrap_err();
        assert!(refused.contains("Laplace target scale -1"), "{refused}");
        assert!(c.clone().with_laplace_target_scale(0.0).check().is_ok());
        assert!(c.clone().with_pair_minimum(true).check().is_ok());
        assert!(c.clone().with_reaction_still_weight(0.3).check().is_ok());
        let refused = c.clone().with_reaction_still_weight(1.5).check().unwrap_err();
        assert!(refused.contains("still-agent weight 1.5 is not in [0, 1]"), "{refused}");
        let refused = c.clone().with_reaction_reacting_only(true).with_reaction_still_weight(0.5).check().unwrap_err();
        assert!(refused.contains("not both"), "{refused}");
        let unpaired = TrainingConfig::new(ModelConfig::small(), LossFormulation::Joint, Tasks::Multitask, 10);
        let refused = unpaired.with_reaction_still_weight(0.5).check().unwrap_err();
        assert!(refused.contains("needs a reaction weight"), "{refused}");
        let marginal = TrainingConfig { loss: LossFormulation::Marginal, ..c.with_pair_minimum(true) };
        assert!(marginal.check().unwrap_err().contains("the joint loss"));
    }

    #[test]
    fn kind_weights_read_kind_equals_weight_and_must_be_positive() {
        let w: KindWeight = "pedestrian=2".parse().expect("parse");
        assert_eq!(w, KindWeight { kind: "pedestrian".into(), weight: 2.0 });
        assert!("pedestrian".parse::<KindWeight>().unwrap_err().contains("is not KIND=W"));
        assert!("pedestrian=x".parse::<KindWeight>().unwrap_err().contains("is not a number"));
        assert!("horse=2".parse::<KindWeight>().unwrap_err().contains("is not an agent kind"));
        let c = TrainingConfig::new(ModelConfig::small(), LossFormulation::Joint, Tasks::Multitask, 10);
        assert_eq!(c.kind_weight_table(), [1.0; 4]);
        let c = c.with_kind_weights(vec![w.clone(), "cyclist=1.5".parse().expect("parse")]);
        assert!(c.check().is_ok());
        assert_eq!(c.kind_weight_table(), [1.0, 2.0, 1.5, 1.0]);
        assert!(c.clone().with_kind_weights(vec![w.clone(), w]).check().unwrap_err().contains("weighted twice"));
        let zero = KindWeight { kind: "vehicle".into(), weight: 0.0 };
        assert!(c.clone().with_kind_weights(vec![zero]).check().unwrap_err().contains("not a positive number"));
        let json = serde_json::to_string(&c).expect("json");
        let mut v: serde_json::Value = serde_json::from_str(&json).expect("parse");
        v.as_object_mut().expect("object").remove("kind_weights");
        TrainingConfig::fill_defaults(&mut v);
        let older: TrainingConfig = serde_json::from_value(v).expect("an older config reads");
        assert!(older.kind_weights.is_empty());
    }

    #[test]
    fn pair_weights_read_name_equals_draws_and_need_pairs() {
        let w: PairWeight = "go-first=3".parse().expect("parse");
        assert_eq!(w, PairWeight { intervention: "go-first".into(), weight: 3 });
        assert!("go-first".parse::<PairWeight>().unwrap_err().contains("is not NAME=K"));
        assert!("go-first=x".parse::<PairWeight>().unwrap_err().contains("not a whole number"));
        assert!("=2".parse::<PairWeight>().unwrap_err().contains("names no intervention"));
        let c = TrainingConfig::new(ModelConfig::small(), LossFormulation::Joint, Tasks::Multitask, 10)
            .with_batch_size(8)
            .with_pair_weights(vec![w.clone()]);
        assert!(c.check().unwrap_err().contains("need counterfactual pairs"));
        let c = c.with_counterfactual_pairs(2);
        assert!(c.check().is_ok());
        assert!(c.clone().with_pair_weights(vec![w.clone(), w]).check().unwrap_err().contains("weighted twice"));
        assert!(c.clone().with_pair_goal_share(1.5).check().unwrap_err().contains("not in [0, 1]"));
        assert!(c.with_pair_goal_share(0.5).check().is_ok());
    }
}
