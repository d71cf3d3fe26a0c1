//! What-if ground truth: a synthetic scene's future re-run with one agent's behaviour changed
//! (an *intervention*), every other agent keeping its hidden parameters, route and rules and
//! reacting through them step by step.
//!
//! A synthetic scene records how it was made (seed, split, index, attempt, layout, warm-up), so
//! [`counterfactual`] re-runs exactly its simulation: the same draws, the same agents, the same
//! past (checked: a scene whose re-run past differs from the recorded one in any position or
//! validity, bit for bit, is refused), and from the current step on the intervention
//! ([`Intervention`]). The result is a scene with the same past
//! and map whose future is the simulator's answer to the what-if, collision-checked like a
//! factual scene: collisions the intervened agent is part of are reported
//! ([`Counterfactual::collisions`]), not hidden.
//!
//! Agents are matched between the factual and the counterfactual scene by id. Arrivals after the
//! current step may differ (an entry blocked by a queue the intervention caused takes its
//! arrival later, and the draws after it shift), so only agents present at the current step are
//! compared ([`reactions`]).
//!
//! ```
//! use data::synthetic::counterfactual::{Intervention, counterfactual, reactions};
//! use data::synthetic::{GeneratorConfig, Split, generate};
//!
//! let scene = generate(&GeneratorConfig::default(), 0, Split::Test, 0);
//! let av = scene.av.unwrap();
//! let cf = counterfactual(&scene, av, &Intervention::Stop).unwrap();
//! assert_eq!(cf.scene.metadata.extra["counterfactual_of"], scene.id);
//! assert!(reactions(&scene, &cf.scene, av).iter().all(|r| r.max_shift_m >= 0.0));
//! ```

use super::assemble::{self, SceneInfo};
use super::layout::LayoutMap;
use super::rng::SceneRng;
use super::simulate::intervene::{DriverDraw, Outcome, Override};
use super::simulate::{self, SimConfig};
use super::{GENERATOR_VERSION, GeneratorConfig, Layout, Split, stats};
use scene::Scene;
use serde::Serialize;
use std::collections::BTreeSet;
use std::fmt;
use std::str::FromStr;

/// An agent whose future moves by more than this (metres, at some future step) reacts.
pub const REACTION_THRESHOLD_M: f64 = 2.0;

/// What the intervened agent does from the current step on (see the module docs of the
/// simulation's interventions for the exact rules).
#[derive(Clone, Debug, PartialEq)]
pub enum Intervention {
    /// Takes the conflict with its interacting partner first.
    GoFirst,
    /// Gives way to its interacting partner, right of way or not.
    Yield,
    /// Stops as soon as it comfortably can and stays.
    Stop,
    /// Brakes hard (6 m/s²) down to 30 % of its speed, then drives on.
    BrakeHard,
    /// Takes another exit at the junction ahead.
    OtherRoute,
    /// Desired speed × 1.35.
    Faster,
    /// Desired speed × 0.55.
    Slower,
    /// Follows these world positions, one per step after the current one (placed on the route
    /// that fits them best).
    Path(Vec<[f64; 2]>),
}

impl Intervention {
    /// The behavioural interventions, in the order they are tried.
    pub const BEHAVIOURS: [Intervention; 7] = [
        Intervention::GoFirst,
        Intervention::Yield,
        Intervention::Stop,
        Intervention::BrakeHard,
        Intervention::OtherRoute,
        Intervention::Faster,
        Intervention::Slower,
    ];

    /// Its name in files and on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Intervention::GoFirst => "go-first",
            Intervention::Yield => "yield",
            Intervention::Stop => "stop",
            Intervention::BrakeHard => "brake-hard",
            Intervention::OtherRoute => "other-route",
            Intervention::Faster => "faster",
            Intervention::Slower => "slower",
            Intervention::Path(_) => "path",
        }
    }
}

impl fmt::Display for Intervention {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A string that names no behavioural intervention.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown intervention {0:?}: expected one of go-first, yield, stop, brake-hard, other-route, faster, slower")]
pub struct ParseInterventionError(pub String);

impl FromStr for Intervention {
    type Err = ParseInterventionError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Intervention::BEHAVIOURS
            .into_iter()
            .find(|i| i.name() == s)
            .ok_or_else(|| ParseInterventionError(s.to_string()))
    }
}

/// Why a scene cannot be re-run under an intervention.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CounterfactualError {
    #[error("scene {0} is not from the synthetic generator: only synthetic scenes can be re-run")]
    NotSynthetic(String),
    #[error("scene {scene}: metadata {key:?} is missing or unreadable")]
    Metadata { scene: String, key: &'static str },
    #[error("scene {scene} comes from generator version {found}; this is version {GENERATOR_VERSION}")]
    Version { scene: String, found: String },
    #[error("scene {scene} is itself a counterfactual (of {of}): re-run its factual scene")]
    AlreadyCounterfactual { scene: String, of: String },
    #[error("scene {scene} has no agent {agent} (it has {agents})")]
    NoSuchAgent { scene: String, agent: usize, agents: usize },
    #[error("scene {scene}: agent {agent} is not seen at the current step, so nothing can be imposed on it")]
    NotVisible { scene: String, agent: String },
    #[error(
        "scene {scene}: the imposed path has {got} points, expected {expected} (one per step after the current one)"
    )]
    PathLength { scene: String, got: usize, expected: usize },
    #[error("scene {scene}: {intervention} does not apply to agent {agent}: {why}")]
    NotApplicable { scene: String, agent: String, intervention: &'static str, why: String },
    #[error(
        "scene {scene} does not re-run to its recorded past (agent {agent} at step {step}): it was generated with another generator configuration than the default"
    )]
    DoesNotReproduce { scene: String, agent: String, step: usize },
}

/// Two agents' boxes overlapping at one step of a counterfactual.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Collision {
    pub step: usize,
    pub agents: [String; 2],
    /// One of the two is the intervened agent (its imposed behaviour caused it).
    pub involves_intervened: bool,
}

/// How far one agent's future moved between the factual and the counterfactual scene.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Reaction {
    pub agent: String,
    /// Largest and mean distance between its factual and counterfactual positions at the
    /// future steps valid in both, metres (0 without such steps).
    pub max_shift_m: f64,
    pub mean_shift_m: f64,
}

/// A counterfactual re-run.
#[derive(Clone, Debug)]
pub struct Counterfactual {
    /// Same past and map as the factual scene, the re-run future; id `{factual}-cf-{name}`;
    /// `metadata.extra` records `counterfactual_of`, `intervention`, `intervened_agent`,
    /// `intervention_step` and `collisions_with_intervened`.
    pub scene: Scene,
    /// The intervened agent's index in [`Self::scene`].
    pub agent: usize,
    pub intervention: &'static str,
    pub collisions: Vec<Collision>,
    /// For an imposed path: mean distance between the imposed positions and where the simulator
    /// placed them on the road, metres.
    pub path_deviation_m: Option<f64>,
}

fn meta<'s>(scene: &'s Scene, key: &'static str) -> Result<&'s str, CounterfactualError> {
    scene
        .metadata
        .extra
        .get(key)
        .map(String::as_str)
        .ok_or_else(|| CounterfactualError::Metadata { scene: scene.id.clone(), key })
}

fn parsed<T: FromStr>(scene: &Scene, key: &'static str) -> Result<T, CounterfactualError> {
    meta(scene, key)?.parse().map_err(|_| CounterfactualError::Metadata { scene: scene.id.clone(), key })
}

/// The simulator's uid of a generated agent (`vehicle-17` → 17).
fn uid(scene: &Scene, agent: usize) -> Option<u32> {
    scene.agents.get(agent)?.id.rsplit('-').next()?.parse().ok()
}

/// Re-runs `factual` (a synthetic scene) with `intervention` on agent `agent` from the current
/// step on. Deterministic: the same arguments give the same scene, bit for bit.
pub fn counterfactual(
    factual: &Scene,
    agent: usize,
    intervention: &Intervention,
) -> Result<Counterfactual, CounterfactualError> {
    rerun(factual, agent, intervention, None)
}

/// [`counterfactual`] with every agent other than `agent` given new hidden parameters at the
/// current step, drawn from its kind's prior (draw number `draw`; the same draw gives the same
/// drivers in every re-run of the scene): the same past, other drivers behind it. With
/// `Intervention::Path` of an agent's recorded future, the re-runs of two draws show how much
/// of the others' future the past leaves open. The scene's id ends in `-draw-{draw}`.
pub fn counterfactual_other_drivers(
    factual: &Scene,
    agent: usize,
    intervention: &Intervention,
    draw: u32,
) -> Result<Counterfactual, CounterfactualError> {
    rerun(factual, agent, intervention, Some(Redraw { draw, routes: false }))
}

/// [`counterfactual_other_drivers`] with every other agent's route drawn anew too, uniformly from
/// the routes it can still take from where it is (its own included): the same past, other
/// drivers going where they may. The scene's id ends in `-draw-routes-{draw}`.
pub fn counterfactual_other_drivers_and_routes(
    factual: &Scene,
    agent: usize,
    intervention: &Intervention,
    draw: u32,
) -> Result<Counterfactual, CounterfactualError> {
    rerun(factual, agent, intervention, Some(Redraw { draw, routes: true }))
}

/// What a re-run draws anew for the agents other than the intervened one.
#[derive(Clone, Copy)]
struct Redraw {
    draw: u32,
    routes: bool,
}

fn rerun(
    factual: &Scene,
    agent: usize,
    intervention: &Intervention,
    redraw: Option<Redraw>,
) -> Result<Counterfactual, CounterfactualError> {
    let id = || factual.id.clone();
    if meta(factual, "generator").ok() != Some("scene-transformer-synthetic") {
        return Err(CounterfactualError::NotSynthetic(id()));
    }
    if let Ok(of) = meta(factual, "counterfactual_of") {
        return Err(CounterfactualError::AlreadyCounterfactual { scene: id(), of: of.to_string() });
    }
    let version = meta(factual, "generator_version")?;
    if version != GENERATOR_VERSION.to_string() {
        return Err(CounterfactualError::Version { scene: id(), found: version.to_string() });
    }
    let seed: u64 = parsed(factual, "seed")?;
    let index: u64 = parsed(factual, "index")?;
    let attempt: u32 = parsed(factual, "redraws")?;
    let layout: Layout = parsed(factual, "layout")?;
    let warmup_s: f64 = parsed(factual, "warmup_s")?;
    let split: Split = factual
        .metadata
        .split
        .as_deref()
        .and_then(|s| s.parse().ok())
        .ok_or(CounterfactualError::Metadata { scene: id(), key: "split" })?;
    let n = factual.agents.len();
    let the_agent =
        factual.agents.get(agent).ok_or(CounterfactualError::NoSuchAgent { scene: id(), agent, agents: n })?;
    let current = factual.timing.current_step;
    if !the_agent.track.valid.get(current).copied().unwrap_or(false) {
        return Err(CounterfactualError::NotVisible { scene: id(), agent: the_agent.id.clone() });
    }
    let future = factual.timing.num_steps - current - 1;
    if let Intervention::Path(points) = intervention
        && points.len() != future
    {
        return Err(CounterfactualError::PathLength { scene: id(), got: points.len(), expected: future });
    }
    let metadata_error = |key| CounterfactualError::Metadata { scene: id(), key };
    let partner = factual.interacting_pair.and_then(|[a, b]| {
        if a == agent {
            Some(b)
        } else if b == agent {
            Some(a)
        } else {
            None
        }
    });
    let ov = Override {
        uid: uid(factual, agent).ok_or(metadata_error("agent id"))?,
        partner_uid: partner.and_then(|p| uid(factual, p)),
        step: current,
        action: intervention.clone(),
        drivers: redraw.map(|r| DriverDraw { seed, split_code: split.code(), index, draw: r.draw, routes: r.routes }),
    };

    let defaults = GeneratorConfig::default();
    let map = LayoutMap::get(layout);
    let sim_config = SimConfig {
        steps: factual.timing.num_steps,
        warm_steps: (warmup_s / simulate::SIM_DT).round() as usize,
        max_agents: defaults.max_agents,
        max_cyclists: defaults.max_cyclists,
    };
    let mut rng = SceneRng::new(seed, split.code(), index, attempt);
    let sim = simulate::simulate_with(map, sim_config, &mut rng, Some(ov));
    let path_deviation_m = match sim.intervention {
        Some(Outcome::Applied { path_deviation }) => path_deviation,
        Some(Outcome::NotApplicable(why)) => {
            return Err(CounterfactualError::NotApplicable {
                scene: id(),
                agent: the_agent.id.clone(),
                intervention: intervention.name(),
                why,
            });
        }
        Some(Outcome::AgentMissing) | None => {
            return Err(CounterfactualError::DoesNotReproduce {
                scene: id(),
                agent: the_agent.id.clone(),
                step: current,
            });
        }
    };
    let info = SceneInfo {
        id: match redraw {
            None => format!("{}-cf-{}", factual.id, intervention.name()),
            Some(Redraw { draw, routes: false }) => format!("{}-cf-{}-draw-{draw}", factual.id, intervention.name()),
            Some(Redraw { draw, routes: true }) => {
                format!("{}-cf-{}-draw-routes-{draw}", factual.id, intervention.name())
            }
        },
        seed,
        split: split.as_str(),
        index,
        layout,
        min_agents: defaults.min_agents,
        max_agents: defaults.max_agents,
        warmup_s,
    };
    let (mut scene, _) = assemble::build(map, &sim, &info);

    // The same past, agent for agent.
    for a in &factual.agents {
        let Some(t0) = a.track.valid_steps().next().filter(|&t| t <= current) else { continue };
        let same = scene.agents.iter().find(|b| b.id == a.id).is_some_and(|b| {
            (0..=current).all(|t| {
                b.track.valid[t] == a.track.valid[t]
                    && (!a.track.valid[t] || (b.track.x[t] == a.track.x[t] && b.track.y[t] == a.track.y[t]))
            })
        });
        if !same {
            return Err(CounterfactualError::DoesNotReproduce { scene: id(), agent: a.id.clone(), step: t0 });
        }
    }
    let index_of = |i: usize| scene.agents.iter().position(|b| b.id == factual.agents[i].id);
    let mapped = |i: usize| index_of(i).ok_or_else(|| metadata_error("agents present at the current step"));
    let new_agent = mapped(agent)?;
    let av = factual.av.map(mapped).transpose()?;
    let to_predict = factual.to_predict.iter().map(|&i| mapped(i)).collect::<Result<Vec<_>, _>>()?;
    let pair = match factual.interacting_pair {
        Some([a, b]) => Some([mapped(a)?, mapped(b)?]),
        None => None,
    };
    scene.av = av;
    scene.to_predict = to_predict;
    scene.interacting_pair = pair;

    let collisions: Vec<Collision> = stats::collisions(&scene)
        .into_iter()
        .map(|(step, a, b)| Collision {
            step,
            agents: [scene.agents[a].id.clone(), scene.agents[b].id.clone()],
            involves_intervened: a == new_agent || b == new_agent,
        })
        .collect();
    let mut metadata = factual.metadata.clone();
    let extra = &mut metadata.extra;
    extra.insert("counterfactual_of".into(), factual.id.clone());
    extra.insert("intervention".into(), intervention.name().into());
    extra.insert("intervened_agent".into(), factual.agents[agent].id.clone());
    extra.insert("intervention_step".into(), current.to_string());
    extra.insert(
        "collisions_with_intervened".into(),
        collisions.iter().filter(|c| c.involves_intervened).count().to_string(),
    );
    if let Some(d) = path_deviation_m {
        extra.insert("path_deviation_m".into(), format!("{d:.3}"));
    }
    scene.metadata = metadata;
    Ok(Counterfactual { scene, agent: new_agent, intervention: intervention.name(), collisions, path_deviation_m })
}

/// How far each agent other than `intervened` (an index of `factual`) moved: agents seen at
/// the current step in both scenes, matched by id, in `factual`'s order.
pub fn reactions(factual: &Scene, counterfactual: &Scene, intervened: usize) -> Vec<Reaction> {
    let c = factual.timing.current_step;
    let n = factual.timing.num_steps.min(counterfactual.timing.num_steps);
    let intervened_id = factual.agents.get(intervened).map(|a| a.id.as_str());
    factual
        .agents
        .iter()
        .filter(|a| Some(a.id.as_str()) != intervened_id && a.track.valid.get(c) == Some(&true))
        .filter_map(|a| {
            let b = counterfactual.agents.iter().find(|b| b.id == a.id)?;
            let (ta, tb) = (&a.track, &b.track);
            let shifts: Vec<f64> = (c + 1..n)
                .filter(|&t| ta.valid[t] && tb.valid[t])
                .map(|t| (ta.x[t] - tb.x[t]).hypot(ta.y[t] - tb.y[t]))
                .collect();
            Some(Reaction {
                agent: a.id.clone(),
                max_shift_m: shifts.iter().copied().fold(0.0, f64::max),
                mean_shift_m: if shifts.is_empty() { 0.0 } else { shifts.iter().sum::<f64>() / shifts.len() as f64 },
            })
        })
        .collect()
}

/// A counterfactual [`select`] kept, with the largest shift of another agent (metres).
#[derive(Clone, Debug)]
pub struct Chosen {
    pub counterfactual: Counterfactual,
    pub max_shift_m: f64,
}

/// What [`select`] tried for one scene.
#[derive(Clone, Debug, Default)]
pub struct Selection {
    /// The chosen counterfactuals, most reaction first.
    pub chosen: Vec<Chosen>,
    /// Left out because agents other than the intervened one collided (the simulator failing
    /// to avoid a collision): `(intervention, first collision)`.
    pub rejected: Vec<(&'static str, Collision)>,
    /// Interventions that did not apply, with the reason.
    pub not_applicable: Vec<(&'static str, String)>,
    /// Every intervention that applied: its name, the largest other agent's shift (metres)
    /// and whether the intervened agent collided.
    pub applied_shifts: Vec<(&'static str, f64, bool)>,
}

/// Tries every behavioural intervention on the scene's AV and keeps the `k` with the largest
/// reaction of another agent (ties in [`Intervention::BEHAVIOURS`] order), leaving out those in
/// which agents other than the AV collide.
pub fn select(factual: &Scene, k: usize) -> Result<Selection, CounterfactualError> {
    let av = factual.av.ok_or(CounterfactualError::Metadata { scene: factual.id.clone(), key: "av" })?;
    let mut out = Selection::default();
    let mut candidates: Vec<Chosen> = Vec::new();
    for intervention in Intervention::BEHAVIOURS {
        let cf = match counterfactual(factual, av, &intervention) {
            Ok(cf) => cf,
            Err(CounterfactualError::NotApplicable { why, .. }) => {
                out.not_applicable.push((intervention.name(), why));
                continue;
            }
            Err(e) => return Err(e),
        };
        let shift = reactions(factual, &cf.scene, av).iter().map(|r| r.max_shift_m).fold(0.0, f64::max);
        out.applied_shifts.push((intervention.name(), shift, cf.collisions.iter().any(|c| c.involves_intervened)));
        if let Some(c) = cf.collisions.iter().find(|c| !c.involves_intervened) {
            out.rejected.push((intervention.name(), c.clone()));
            continue;
        }
        candidates.push(Chosen { counterfactual: cf, max_shift_m: shift });
    }
    // Stable: ties keep the order of `BEHAVIOURS`.
    candidates.sort_by(|a, b| b.max_shift_m.total_cmp(&a.max_shift_m));
    candidates.truncate(k);
    out.chosen = candidates;
    Ok(out)
}

/// Which agents' futures depend on one agent's behaviour in the simulator ([`dependence`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Dependence {
    /// Ids of the agents (never the intervened one) that at least one re-run moved by more than
    /// [`REACTION_THRESHOLD_M`] at some future step.
    pub dependent: BTreeSet<String>,
    /// The behavioural interventions that applied, in [`Intervention::BEHAVIOURS`] order: the
    /// re-runs `dependent` was measured on.
    pub interventions: Vec<&'static str>,
}

/// Re-runs `factual` once per behavioural intervention on `agent` ([`Intervention::BEHAVIOURS`]:
/// go first, yield, stop, brake hard, another route, faster, slower; those that do not apply
/// are left out) and returns the agents some re-run moves by more than [`REACTION_THRESHOLD_M`]:
/// the agents whose future the simulator makes depend on `agent`'s. Every applied re-run
/// counts, a collision or not: it is the simulator's answer either way. Only these agents can
/// gain from conditioning on `agent`'s future through its effect on them; the others' futures
/// are the same whatever it does.
pub fn dependence(factual: &Scene, agent: usize) -> Result<Dependence, CounterfactualError> {
    let mut out = Dependence::default();
    for intervention in Intervention::BEHAVIOURS {
        let cf = match counterfactual(factual, agent, &intervention) {
            Ok(cf) => cf,
            Err(CounterfactualError::NotApplicable { .. }) => continue,
            Err(e) => return Err(e),
        };
        out.interventions.push(intervention.name());
        out.dependent.extend(
            reactions(factual, &cf.scene, agent)
                .into_iter()
                .filter(|r| r.max_shift_m > REACTION_THRESHOLD_M)
                .map(|r| r.agent),
        );
    }
    Ok(out)
}

/// Per intervention, over a set of scenes: how often it applied and made another agent react.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct InterventionStats {
    pub tried: usize,
    pub applied: usize,
    /// Applied, and at least one other agent's future moved by more than
    /// [`REACTION_THRESHOLD_M`].
    pub reacting: usize,
    /// Mean over the applied ones of the largest other agent's shift, metres.
    pub mean_max_shift_m: f64,
    /// Applied, with a collision the intervened agent is part of.
    pub colliding: usize,
    /// Applied, but left out: agents other than the intervened one collided.
    pub rejected: usize,
}

/// What `generate --counterfactuals` reports.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct CounterfactualStats {
    pub factual_scenes: usize,
    /// Counterfactual scenes chosen (written).
    pub counterfactuals: usize,
    /// Of the chosen: how many make at least one other agent react (> 2 m).
    pub reacting: usize,
    /// `reacting / counterfactuals`.
    pub reacting_share: f64,
    /// Of the chosen: how many have a collision the intervened agent is part of.
    pub colliding_with_intervened: usize,
    /// Collisions between agents other than the intervened one in the chosen (0: those are
    /// never chosen).
    pub collisions_among_others: usize,
    /// Every intervention tried on every scene, by name.
    pub by_intervention: std::collections::BTreeMap<String, InterventionStats>,
}

impl CounterfactualStats {
    /// Counts one scene's [`select`]: the chosen counterfactuals, and every intervention it
    /// tried.
    pub fn add(&mut self, selection: &Selection) {
        self.factual_scenes += 1;
        for Chosen { counterfactual: cf, max_shift_m } in &selection.chosen {
            self.counterfactuals += 1;
            if *max_shift_m > REACTION_THRESHOLD_M {
                self.reacting += 1;
            }
            if cf.collisions.iter().any(|c| c.involves_intervened) {
                self.colliding_with_intervened += 1;
            }
            self.collisions_among_others += cf.collisions.iter().filter(|c| !c.involves_intervened).count();
        }
        self.reacting_share =
            if self.counterfactuals == 0 { 0.0 } else { self.reacting as f64 / self.counterfactuals as f64 };
        for (name, _) in &selection.not_applicable {
            self.by_intervention.entry(name.to_string()).or_default().tried += 1;
        }
        for (name, shift, colliding) in &selection.applied_shifts {
            let e = self.by_intervention.entry(name.to_string()).or_default();
            let n = e.applied as f64;
            e.tried += 1;
            e.applied += 1;
            e.mean_max_shift_m = (e.mean_max_shift_m * n + shift) / (n + 1.0);
            if *shift > REACTION_THRESHOLD_M {
                e.reacting += 1;
            }
            if *colliding {
                e.colliding += 1;
            }
        }
        for (name, _) in &selection.rejected {
            self.by_intervention.entry(name.to_string()).or_default().rejected += 1;
        }
    }
}

impl fmt::Display for CounterfactualStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let pct = |n: usize, of: usize| if of == 0 { 0.0 } else { 100.0 * n as f64 / of as f64 };
        writeln!(f, "{:<34} {}", "factual scenes", self.factual_scenes)?;
        writeln!(f, "{:<34} {}", "counterfactual scenes", self.counterfactuals)?;
        writeln!(f, "{:<34} {} ({:.1} %)", "  another agent moves > 2 m", self.reacting, 100.0 * self.reacting_share)?;
        writeln!(f, "{:<34} {}", "  collision with the intervened", self.colliding_with_intervened)?;
        writeln!(f, "{:<34} {}", "  collisions among the others", self.collisions_among_others)?;
        writeln!(f, "every intervention tried on the AV:")?;
        writeln!(
            f,
            "  {:<12} {:>6} {:>8} {:>9} {:>15} {:>10} {:>9}",
            "intervention", "tried", "applied", "reacting", "mean max shift", "colliding", "rejected"
        )?;
        for (name, s) in &self.by_intervention {
            writeln!(
                f,
                "  {:<12} {:>6} {:>8} {:>5} {:>2.0} % {:>13.2} m {:>10} {:>9}",
                name,
                s.tried,
                s.applied,
                s.reacting,
                pct(s.reacting, s.applied),
                s.mean_max_shift_m,
                s.colliding,
                s.rejected
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::generate;

    fn scene(index: u64) -> Scene {
        generate(&GeneratorConfig::default(), 3, Split::Test, index)
    }

    #[test]
    fn dependence_is_every_agent_a_re_run_moves_more_than_the_threshold() {
        let mut some_dependent = false;
        let mut some_independent = false;
        for index in 0..6 {
            let s = scene(index);
            let av = s.av.unwrap();
            let d = dependence(&s, av).unwrap();
            let selection = select(&s, Intervention::BEHAVIOURS.len()).unwrap();
            let applied: Vec<&str> = selection.applied_shifts.iter().map(|(name, ..)| *name).collect();
            assert_eq!(d.interventions, applied, "{}", s.id);
            assert!(!d.dependent.contains(&s.agents[av].id), "the intervened agent is not its own reaction");
            // Every agent seen at the current step is dependent exactly when one applied re-run
            // moves it more than the threshold.
            let c = s.timing.current_step;
            let reruns: Vec<Counterfactual> =
                Intervention::BEHAVIOURS.iter().filter_map(|x| counterfactual(&s, av, x).ok()).collect();
            for (i, a) in s.agents.iter().enumerate().filter(|(i, a)| *i != av && a.track.valid[c]) {
                let moved = reruns.iter().any(|cf| {
                    let b = cf.scene.agents.iter().find(|b| b.id == a.id).unwrap();
                    (c + 1..s.timing.num_steps).any(|t| {
                        a.track.valid[t]
                            && b.track.valid[t]
                            && (a.track.x[t] - b.track.x[t]).hypot(a.track.y[t] - b.track.y[t]) > REACTION_THRESHOLD_M
                    })
                });
                assert_eq!(d.dependent.contains(&a.id), moved, "{} agent {i} ({})", s.id, a.id);
                some_dependent |= moved;
                some_independent |= !moved;
            }
        }
        assert!(some_dependent && some_independent, "the scenes have both kinds of agents");
        let mut real = scene(0);
        real.metadata.extra.remove("generator");
        assert!(matches!(dependence(&real, 0), Err(CounterfactualError::NotSynthetic(_))));
    }

    #[test]
    fn the_past_is_kept_and_the_rerun_is_deterministic() {
        let s = scene(0);
        let av = s.av.unwrap();
        let a = counterfactual(&s, av, &Intervention::Stop).unwrap();
        let b = counterfactual(&s, av, &Intervention::Stop).unwrap();
        assert_eq!(a.scene, b.scene);
        assert!(a.scene.validate().is_ok());
        let c = s.timing.current_step;
        let t = &a.scene.agents[a.agent].track;
        let last = (c..t.len()).rev().find(|&k| t.valid[k]).unwrap();
        let moved_after = (t.x[last] - t.x[c]).hypot(t.y[last] - t.y[c]);
        let f = &s.agents[av].track;
        let moved_before = (f.x[last] - f.x[c]).hypot(f.y[last] - f.y[c]);
        assert!(moved_after < moved_before, "stopping moved it {moved_after} m, driving {moved_before} m");
        let v_end = t.vx[last].hypot(t.vy[last]);
        assert!(v_end < 0.1, "still moving at {v_end} m/s");
    }

    #[test]
    fn imposing_a_scenes_own_future_changes_nothing() {
        for index in 0..3 {
            let s = scene(index);
            let av = s.av.unwrap();
            let t = &s.agents[av].track;
            let path: Vec<[f64; 2]> =
                (s.timing.current_step + 1..s.timing.num_steps).map(|k| [t.x[k], t.y[k]]).collect();
            let cf = counterfactual(&s, av, &Intervention::Path(path)).unwrap();
            assert!(cf.path_deviation_m.unwrap() < 0.05, "{:?}", cf.path_deviation_m);
            let worst = reactions(&s, &cf.scene, av).iter().map(|r| r.max_shift_m).fold(0.0, f64::max);
            assert!(worst < 0.5, "scene {index}: imposing the recorded future moved someone {worst} m");
        }
    }

    #[test]
    fn stopping_the_av_makes_another_agent_react_in_most_scenes() {
        // Somebody reacts to the AV stopping in most scenes.
        let reacting = (0..6)
            .filter(|&i| {
                let s = scene(i);
                let av = s.av.unwrap();
                let cf = counterfactual(&s, av, &Intervention::Stop).unwrap();
                reactions(&s, &cf.scene, av).iter().any(|r| r.max_shift_m > REACTION_THRESHOLD_M)
            })
            .count();
        assert!(reacting >= 3, "only {reacting} of 6 scenes react to the AV stopping");
    }

    #[test]
    fn bad_requests_are_refused_with_the_reason() {
        let s = scene(1);
        let av = s.av.unwrap();
        let e = counterfactual(&s, av, &Intervention::Path(vec![[0.0, 0.0]; 3])).unwrap_err();
        assert!(matches!(e, CounterfactualError::PathLength { got: 3, expected: 80, .. }), "{e}");
        let e = counterfactual(&s, 999, &Intervention::Stop).unwrap_err();
        assert!(e.to_string().contains("no agent 999"), "{e}");
        let cf = counterfactual(&s, av, &Intervention::Slower).unwrap();
        let e = counterfactual(&cf.scene, cf.agent, &Intervention::Stop).unwrap_err();
        assert!(matches!(e, CounterfactualError::AlreadyCounterfactual { .. }), "{e}");
        let mut other = s.clone();
        other.metadata.extra.remove("generator");
        assert!(matches!(counterfactual(&other, av, &Intervention::Stop), Err(CounterfactualError::NotSynthetic(_))));
        let mut shifted = s.clone();
        shifted.metadata.extra.insert("redraws".into(), "7".into());
        let e = counterfactual(&shifted, av, &Intervention::Stop).unwrap_err();
        assert!(matches!(e, CounterfactualError::DoesNotReproduce { .. }), "{e}");
        assert_eq!("stop".parse::<Intervention>(), Ok(Intervention::Stop));
        assert!("teleport".parse::<Intervention>().unwrap_err().to_string().contains("go-first"));
    }

    #[test]
    fn selection_prefers_reactions() {
        let s = scene(2);
        let sel = select(&s, 3).unwrap();
        assert_eq!(sel.applied_shifts.len() + sel.not_applicable.len(), Intervention::BEHAVIOURS.len());
        assert!(sel.chosen.len() <= 3);
        let shift = |cf: &Counterfactual| {
            reactions(&s, &cf.scene, s.av.unwrap()).iter().map(|r| r.max_shift_m).fold(0.0, f64::max)
        };
        for c in &sel.chosen {
            assert_eq!(c.max_shift_m, shift(&c.counterfactual));
        }
        for w in sel.chosen.windows(2) {
            assert!(w[0].max_shift_m >= w[1].max_shift_m);
        }
        // Every other applied intervention reacts no more than the last one kept.
        let kept: Vec<&str> = sel.chosen.iter().map(|c| c.counterfactual.intervention).collect();
        if sel.chosen.len() == 3 {
            let least = sel.chosen[2].max_shift_m;
            let rejected: Vec<&str> = sel.rejected.iter().map(|(n, _)| *n).collect();
            let others = sel.applied_shifts.iter().filter(|(n, ..)| !kept.contains(n) && !rejected.contains(n));
            assert!(others.clone().all(|(_, m, _)| *m <= least), "{:?}", others.collect::<Vec<_>>());
        }
    }
}
