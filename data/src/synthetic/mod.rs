//! The deterministic synthetic driving-scene generator.
//!
//! [`generate`] simulates traffic on one of three maps ([`Layout`]) and returns a
//! [`scene::Scene`] in WOMD timing (91 steps of 0.1 s, current step 10):
//!
//! * a **signalised intersection** of two four-lane roads, with protected (green arrow) and
//!   permissive (green ball, yield to oncoming traffic) left turns and a fixed-time cycle whose
//!   offset is drawn per scene;
//! * an **unsignalised intersection** of two two-lane roads: all-way stop (first come, first
//!   served), or two-way stop or yield with a priority road;
//! * a **merge**: an arterial with an on-ramp whose acceleration lane ends, so that ramp traffic
//!   must find a gap in the main lane.
//!
//! Vehicles follow lane centre lines with the Intelligent Driver Model, pick a route (left,
//! straight, right), obey signals and stop signs, and resolve conflicts by right of way and gap
//! acceptance at conflict zones between paths; pedestrians cross at crosswalks and have right
//! of way there; a few cyclists ride at the lane edge. Every agent has hidden parameters (desired
//! speed, headway, gaps, accelerations, gap acceptance, reaction time, aggressiveness, courtesy),
//! so one past admits several futures. The simulation warms up for some seconds before the first
//! recorded step, so scenes start in flowing traffic.
//!
//! Each scene names an AV (a moving vehicle near the centre of the map, seen at every step, one
//! of the interacting pair), the interacting pair (two agents whose paths meet after the current
//! step, usually one giving way to the other), and up to eight agents to predict (the pair, then
//! the agents nearest the AV, moving ones first). Agents that enter or leave the map during the
//! scene are marked invalid at the steps they are outside it.
//!
//! Every scene is checked before it is returned: no two agents' boxes overlap at any step,
//! vehicle accelerations and jerks (from positions) stay bounded, and an interacting pair meets
//! after the current step. A simulation that fails is drawn again from the next attempt's
//! stream; `metadata.extra["redraws"]` records how many were needed and why.
//!
//! ```
//! use data::synthetic::{GeneratorConfig, Split, generate, stats};
//!
//! let config = GeneratorConfig::default();
//! let scenes: Vec<_> = (0..3).map(|i| generate(&config, 0, Split::Train, i)).collect();
//! assert!(scenes.iter().all(|s| s.validate().is_ok()));
//! assert_eq!(scenes[1], generate(&config, 0, Split::Train, 1));
//! assert_eq!(stats(&scenes).collisions, 0);
//! ```
//!
//! [`stats()`] measures a set of scenes from their data alone (collisions, accelerations,
//! jerks, yielding, routes, signal changes); the [`mod@stats`] module defines each figure.
//!
//! Determinism: a scene depends only on the [`GeneratorConfig`], the seed, the [`Split`] and the
//! index. Random numbers come from ChaCha8 keyed by them, transcendental functions from `libm`,
//! and there is no threading, hashing or platform-dependent arithmetic, so the bytes of a scene
//! are the same on every platform.

mod assemble;
pub mod counterfactual;
mod driver;
mod geometry;
mod idm;
mod lane_change;
mod layout;
mod network;
mod pedestrians;
pub mod reaction_floor;
mod right_of_way;
mod rng;
mod signals;
mod simulate;
pub mod stats;
mod traffic_control;

pub use stats::{GenerationStats, PairOutcome, RouteCounts, RouteKind, collisions, pair_outcome, route_kind, stats};

use scene::{Scene, Timing};
use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;

/// Version of the generator, recorded in every scene's metadata. Bumped whenever the scenes a
/// (config, seed, split, index) produces change.
pub const GENERATOR_VERSION: u32 = 1;

/// A dataset split. Each split draws from its own random streams, so the same index gives
/// different scenes in different splits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Split {
    Train,
    Val,
    Test,
}

impl Split {
    pub const ALL: [Split; 3] = [Split::Train, Split::Val, Split::Test];

    pub fn as_str(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }

    /// Part of the key of the split's random streams.
    fn code(self) -> u32 {
        match self {
            Split::Train => 1,
            Split::Val => 2,
            Split::Test => 3,
        }
    }
}

impl fmt::Display for Split {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A string that names no split.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown split {0:?}: expected \"train\", \"val\" or \"test\"")]
pub struct ParseSplitError(pub String);

impl FromStr for Split {
    type Err = ParseSplitError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "train" => Ok(Split::Train),
            "val" => Ok(Split::Val),
            "test" => Ok(Split::Test),
            _ => Err(ParseSplitError(s.to_string())),
        }
    }
}

/// The map a scene is simulated on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Layout {
    /// Four-way signalised intersection with protected and permissive left turns.
    SignalisedIntersection,
    /// Four-way intersection under all-way stop, or two-way stop or yield.
    UnsignalisedIntersection,
    /// Arterial with an on-ramp and a lane drop.
    Merge,
}

impl Layout {
    pub const ALL: [Layout; 3] = [Layout::SignalisedIntersection, Layout::UnsignalisedIntersection, Layout::Merge];

    /// Short name, also the scenes' `map_id`.
    pub fn as_str(self) -> &'static str {
        match self {
            Layout::SignalisedIntersection => "signalised",
            Layout::UnsignalisedIntersection => "unsignalised",
            Layout::Merge => "merge",
        }
    }
}

impl fmt::Display for Layout {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A string that names no layout.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown layout {0:?}: expected \"signalised\", \"unsignalised\" or \"merge\"")]
pub struct ParseLayoutError(pub String);

impl FromStr for Layout {
    type Err = ParseLayoutError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Layout::ALL.into_iter().find(|l| l.as_str() == s).ok_or_else(|| ParseLayoutError(s.to_string()))
    }
}

/// How scenes are generated.
#[derive(Clone, Debug, PartialEq)]
pub struct GeneratorConfig {
    /// The map; `None` cycles through [`Layout::ALL`] by index (index 0 signalised, 1
    /// unsignalised, 2 merge, 3 signalised, …).
    pub layout: Option<Layout>,
    /// Fewest agents a scene may have (at least 2).
    pub min_agents: usize,
    /// Most agents a scene may have.
    pub max_agents: usize,
    /// Most cyclists a scene may have.
    pub max_cyclists: usize,
    /// Seconds simulated before the first recorded step (0 to 60).
    pub warmup_s: f64,
    /// Simulations tried before giving up on a scene (at least 1).
    pub max_attempts: u32,
}

impl Default for GeneratorConfig {
    fn default() -> Self {
        GeneratorConfig {
            layout: None,
            min_agents: 10,
            max_agents: 40,
            max_cyclists: 3,
            warmup_s: 12.0,
            max_attempts: 60,
        }
    }
}

impl GeneratorConfig {
    /// The layout of scene `index`.
    pub fn layout_of(&self, index: u64) -> Layout {
        self.layout.unwrap_or(Layout::ALL[(index % Layout::ALL.len() as u64) as usize])
    }

    fn check(&self) -> Result<(), GenerateError> {
        let bad = |why: String| Err(GenerateError::InvalidConfig(why));
        if self.min_agents < 2 {
            return bad(format!(
                "min_agents is {}, a scene needs at least 2 agents for its interacting pair",
                self.min_agents
            ));
        }
        if self.max_agents < self.min_agents {
            return bad(format!("max_agents ({}) is below min_agents ({})", self.max_agents, self.min_agents));
        }
        if self.max_agents > 500 {
            return bad(format!("max_agents is {}, at most 500", self.max_agents));
        }
        if !(0.0..=60.0).contains(&self.warmup_s) {
            return bad(format!("warmup_s is {}, expected 0 to 60 seconds", self.warmup_s));
        }
        if self.max_attempts == 0 {
            return bad("max_attempts is 0".to_string());
        }
        Ok(())
    }
}

/// Why no scene could be generated.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum GenerateError {
    #[error("invalid generator config: {0}")]
    InvalidConfig(String),
    #[error("no acceptable scene in {attempts} attempts ({reasons})")]
    Exhausted { attempts: u32, reasons: String },
}

fn reasons_text(reasons: &BTreeMap<&'static str, usize>) -> String {
    reasons.iter().map(|(r, n)| format!("{r}:{n}")).collect::<Vec<_>>().join(",")
}

/// Generates scene `index` of `split` under `seed`, or says why it cannot.
pub fn try_generate(config: &GeneratorConfig, seed: u64, split: Split, index: u64) -> Result<Scene, GenerateError> {
    config.check()?;
    let layout = config.layout_of(index);
    let map = layout::LayoutMap::get(layout);
    let timing = Timing::WOMD;
    let sim_config = simulate::SimConfig {
        steps: timing.num_steps,
        warm_steps: (config.warmup_s / simulate::SIM_DT).round() as usize,
        max_agents: config.max_agents,
        max_cyclists: config.max_cyclists,
    };
    let info = assemble::SceneInfo {
        id: format!("synthetic-{}-{}-{}-{}", layout.as_str(), split.as_str(), seed, index),
        seed,
        split: split.as_str(),
        index,
        layout,
        min_agents: config.min_agents,
        max_agents: config.max_agents,
        warmup_s: config.warmup_s,
    };
    let mut reasons: BTreeMap<&'static str, usize> = BTreeMap::new();
    for attempt in 0..config.max_attempts {
        let mut rng = rng::SceneRng::new(seed, split.code(), index, attempt);
        let sim = simulate::simulate(map, sim_config, &mut rng);
        match assemble::assemble(map, &sim, &mut rng, &info) {
            Ok(mut scene) => {
                let extra = &mut scene.metadata.extra;
                extra.insert("redraws".to_string(), attempt.to_string());
                extra.insert("redraw_reasons".to_string(), reasons_text(&reasons));
                return Ok(scene);
            }
            Err(r) => *reasons.entry(r.as_str()).or_default() += 1,
        }
    }
    Err(GenerateError::Exhausted { attempts: config.max_attempts, reasons: reasons_text(&reasons) })
}

/// Generates scene `index` of `split` under `seed`: the same arguments give the same scene,
/// bit for bit, on every platform. Its id is `synthetic-{layout}-{split}-{seed}-{index}`.
///
/// # Panics
///
/// If `config` is invalid, or if no acceptable scene is found in `config.max_attempts`
/// simulations (with the default config this does not happen; the tests generate hundreds of
/// scenes). Use [`try_generate`] to get these as errors.
pub fn generate(config: &GeneratorConfig, seed: u64, split: Split, index: u64) -> Scene {
    match try_generate(config, seed, split, index) {
        Ok(scene) => scene,
        Err(e) => panic!("synthetic scene {index} of {split} (seed {seed}): {e}"),
    }
}

/// The small fixed set of scenes the app opens with: two of each layout, from the test split of
/// seed 0 (indices 0 and 1 with the layout fixed), named `synthetic-{layout}-{0|1}`.
pub fn default_scenes() -> Vec<Scene> {
    let mut out = Vec::new();
    for layout in Layout::ALL {
        let config = GeneratorConfig { layout: Some(layout), ..GeneratorConfig::default() };
        for index in 0..2 {
            let mut scene = generate(&config, 0, Split::Test, index);
            scene.id = format!("synthetic-{}-{}", layout.as_str(), index);
            out.push(scene);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_and_layouts_parse_and_print() {
        for s in Split::ALL {
            assert_eq!(s.as_str().parse::<Split>(), Ok(s));
            assert_eq!(s.to_string(), s.as_str());
        }
        let e = "training".parse::<Split>().unwrap_err();
        assert!(e.to_string().contains("\"training\"") && e.to_string().contains("train"), "{e}");
        for l in Layout::ALL {
            assert_eq!(l.as_str().parse::<Layout>(), Ok(l));
        }
        assert!("roundabout".parse::<Layout>().is_err());
        assert_ne!(Split::Train.code(), Split::Val.code());
    }

    #[test]
    fn invalid_configs_are_refused() {
        let ok = GeneratorConfig::default();
        for bad in [
            GeneratorConfig { min_agents: 1, ..ok.clone() },
            GeneratorConfig { max_agents: 5, ..ok.clone() },
            GeneratorConfig { warmup_s: -1.0, ..ok.clone() },
            GeneratorConfig { max_attempts: 0, ..ok.clone() },
        ] {
            assert!(matches!(try_generate(&bad, 0, Split::Train, 0), Err(GenerateError::InvalidConfig(_))));
        }
    }

    #[test]
    fn layouts_cycle_by_index() {
        let c = GeneratorConfig::default();
        assert_eq!(c.layout_of(0), Layout::SignalisedIntersection);
        assert_eq!(c.layout_of(4), Layout::UnsignalisedIntersection);
        assert_eq!(c.layout_of(5), Layout::Merge);
        let fixed = GeneratorConfig { layout: Some(Layout::Merge), ..c };
        assert_eq!(fixed.layout_of(0), Layout::Merge);
    }
}
