//! The traffic simulation of one scene.
//!
//! Agents move along route plans (chains of lane or walkway segments) at a step of 0.1 s. Each
//! step, in a fixed order, every agent looks at its leader (agents ahead on its route, agents
//! just past a diverge on a sibling connector, vehicles still covering its lane while changing
//! out of it), the control at its next stop line, the conflict zones ahead (right of way and gap
//! acceptance), and in the merge layout its lane-change options and merging traffic. The most
//! restrictive of the resulting IDM accelerations is applied through a jerk-limited actuator.
//! Decisions are sequential within a step: an agent sees the decisions (stop points, lane
//! changes) taken by the agents before it in the same step, which rules out two agents entering
//! a zone at once because each saw the other waiting.
//!
//! Traffic enters at the ends of the map as Poisson arrivals and leaves at the far ends. The
//! simulation starts from a population placed along the approaches, runs a warm-up so that
//! queues and headways settle, then records the 91 steps of the scene.
//!
//! This file holds the simulation's types and its step loop; the parts of a step live beside it:
//! `population` (the initial population and arrivals), `perception` (who is where, the leader,
//! the next control, curves), `zones` (right of way at conflict zones), `lane_changes` (merging
//! and discretionary changes), `decide` (one agent's decision and its application), `motion`
//! (moving the agents and recording their poses).

mod decide;
pub(crate) mod intervene;
mod lane_changes;
mod motion;
mod perception;
mod population;
mod zones;

use super::driver::{Body, DriverParams};
use super::lane_change::LaneChange;
use super::layout::{Control, LayoutMap};
use super::network::RoutePlan;
use super::rng::SceneRng;
use super::signals::SignalPlan;
use perception::{Occupant, User};
use scene::{AgentKind, SignalState};

/// Simulation step, s (the scene's step).
pub(crate) const SIM_DT: f64 = 0.1;

/// What the simulation needs to know from the generator configuration.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SimConfig {
    /// Recorded steps.
    pub steps: usize,
    /// Steps simulated before the first recorded one.
    pub warm_steps: usize,
    pub max_agents: usize,
    pub max_cyclists: usize,
}

/// State of one agent at one recorded step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Pose {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    pub vx: f64,
    pub vy: f64,
}

/// One simulated agent.
#[derive(Clone, Debug)]
pub(crate) struct SimAgent {
    pub uid: u32,
    pub kind: AgentKind,
    pub body: Body,
    pub p: DriverParams,
    /// Route plan it is on.
    pub route: usize,
    /// Route coordinate of its centre, metres.
    pub s: f64,
    pub v: f64,
    /// Applied acceleration.
    pub a: f64,
    a_cmd: f64,
    /// Constant lateral offset from the lane centre (cyclists keep right).
    side_offset: f64,
    lc: Option<LaneChange>,
    lc_cooldown: f64,
    pub alive: bool,
    /// Stop point it holds at this step (route coordinate of its front), or infinity.
    stop_s: f64,
    /// Amber decision at the stop line of a segment: (segment, stop).
    amber: Option<(usize, bool)>,
    /// Segment whose stop sign it has completed.
    stop_done: Option<usize>,
    dwell: f64,
    /// When it came to rest at its stop sign (absolute s), for first come, first served.
    stop_time: f64,
    start_wait: f64,
    /// Zone it gave way at in the last step.
    yield_zone: Option<usize>,
    /// Zones it has decided to go through.
    claims: Vec<usize>,
}

/// What an [`Interaction`] was.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum InteractionKind {
    /// `second` gave way to `first` (at a zone, or waiting for a gap to merge, or letting a
    /// merger in).
    Yield,
    /// `first` entered a zone in a gap ahead of `second`, which had the right of way.
    Gap,
    /// `first` merged into a lane just ahead of `second`, or `second` just behind `first`.
    Merge,
}

/// Two agents interacting at a recorded step: `first` is expected to go first, `second` to wait
/// or slow down.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Interaction {
    pub step: usize,
    pub first: usize,
    pub second: usize,
    pub kind: InteractionKind,
}

/// Everything a simulation produced.
#[derive(Clone, Debug)]
pub(crate) struct SimResult {
    pub agents: Vec<SimAgent>,
    /// Per agent: its pose at each recorded step (empty if it never appeared in them).
    pub tracks: Vec<Vec<Option<Pose>>>,
    pub events: Vec<Interaction>,
    /// Per signal lane of the map: its state at each recorded step.
    pub signal_states: Vec<Vec<SignalState>>,
    pub variant: &'static str,
    pub demand: f64,
    /// Cycle length and whether each axis has a protected left phase (signalised layout).
    pub signal_plan: Option<(f64, [bool; 2])>,
    /// How the intervention went, if there was one (a simulation whose intervention could not
    /// apply stops at its step).
    pub intervention: Option<intervene::Outcome>,
}

struct World<'m> {
    map: &'m LayoutMap,
    cfg: SimConfig,
    controls: Vec<Control>,
    major: [bool; 4],
    signal: Option<SignalPlan>,
    agents: Vec<SimAgent>,
    tracks: Vec<Vec<Option<Pose>>>,
    events: Vec<Interaction>,
    rng: &'m mut SceneRng,
    step: usize,
    entry_rate: Vec<f64>,
    pending: Vec<u8>,
    occupants: Vec<Vec<Occupant>>,
    users: Vec<Vec<User>>,
    next_uid: u32,
    cyclists: usize,
    window_agents: usize,
    intervention: Option<intervene::Override>,
    active: Option<intervene::Active>,
}

/// Runs the simulation of one scene of `map`, drawing everything from `rng`.
pub(crate) fn simulate(map: &LayoutMap, cfg: SimConfig, rng: &mut SceneRng) -> SimResult {
    simulate_with(map, cfg, rng, None)
}

/// [`simulate`] with an intervention on one agent from a recorded step on
/// ([`intervene`]); before that step it draws and does exactly what [`simulate`] does.
pub(crate) fn simulate_with(
    map: &LayoutMap,
    cfg: SimConfig,
    rng: &mut SceneRng,
    intervention: Option<intervene::Override>,
) -> SimResult {
    let variant = &map.variants[rng.weighted(&map.variants.iter().map(|v| v.weight).collect::<Vec<_>>())];
    let mut controls = vec![Control::None; map.net.segs.len()];
    for &(seg, c) in &variant.controls {
        controls[seg] = c;
    }
    let signal = if map.signal_lanes.is_empty() { None } else { Some(SignalPlan::random(rng)) };
    let demand = rng.uniform(0.6, 1.25);
    let entry_rate = map
        .entries
        .iter()
        .map(|e| rng.uniform(e.rate.0, e.rate.1) * if e.walk { 1.0 } else { demand * variant.arm_rate[e.arm] })
        .collect();
    let nseg = map.net.segs.len();
    let mut w = World {
        map,
        cfg,
        controls,
        major: variant.major,
        signal,
        agents: Vec::new(),
        tracks: Vec::new(),
        events: Vec::new(),
        rng,
        step: 0,
        entry_rate,
        pending: vec![0; map.entries.len()],
        occupants: vec![Vec::new(); nseg],
        users: vec![Vec::new(); nseg],
        next_uid: 0,
        cyclists: 0,
        window_agents: 0,
        intervention,
        active: None,
    };
    let mut outcome = None;
    w.populate();
    let total = cfg.warm_steps + cfg.steps;
    for step in 0..total {
        w.step = step;
        w.index();
        if step >= cfg.warm_steps {
            if step == cfg.warm_steps {
                w.window_agents = w.agents.iter().filter(|a| a.alive).count();
            }
            w.record(step - cfg.warm_steps);
            if let Some(ov) = w.intervention.clone()
                && step == cfg.warm_steps + ov.step
            {
                match w.begin_intervention(&ov) {
                    Ok(active) => {
                        outcome = Some(intervene::Outcome::Applied {
                            path_deviation: active.path.as_ref().map(|p| p.deviation),
                        });
                        w.active = Some(active);
                    }
                    Err(why) => {
                        outcome = Some(why);
                        break;
                    }
                }
            }
        }
        if step + 1 == total {
            break;
        }
        w.update_intervention();
        for i in 0..w.agents.len() {
            if w.agents[i].alive {
                let d = w.decide(i);
                w.apply(i, d);
            }
        }
        w.integrate();
        if step >= cfg.warm_steps {
            w.follow_path(step - cfg.warm_steps);
        }
        w.spawn();
    }
    let signal_states = match &w.signal {
        Some(plan) => map
            .signal_lanes
            .iter()
            .map(|l| (0..cfg.steps).map(|k| plan.state(k as f64 * SIM_DT, l.axis, l.left)).collect())
            .collect(),
        None => Vec::new(),
    };
    let signal_plan = w.signal.as_ref().map(|p| (p.cycle(), p.protected));
    SimResult {
        agents: w.agents,
        tracks: w.tracks,
        events: w.events,
        signal_states,
        variant: variant.name,
        demand,
        signal_plan,
        intervention: outcome,
    }
}

impl World<'_> {
    /// Scene time of the current step, s (0 at the first recorded step).
    fn time(&self) -> f64 {
        (self.step as f64 - self.cfg.warm_steps as f64) * SIM_DT
    }

    fn plan(&self, i: usize) -> &RoutePlan {
        &self.map.net.routes[self.agents[i].route]
    }
}

#[cfg(test)]
mod tests {
    use super::super::Layout;
    use super::super::geometry::V2;
    use super::*;

    fn run(layout: Layout, index: u64) -> SimResult {
        let map = LayoutMap::get(layout);
        let mut rng = SceneRng::new(11, 1, index, 0);
        simulate(map, SimConfig { steps: 91, warm_steps: 120, max_agents: 40, max_cyclists: 3 }, &mut rng)
    }

    #[test]
    fn tracks_are_consistent_with_speeds_and_headings() {
        for layout in Layout::ALL {
            for index in 0..3 {
                let r = run(layout, index);
                let mut checked = 0;
                for (a, t) in r.agents.iter().zip(&r.tracks) {
                    for k in 1..t.len() {
                        if let (Some(p0), Some(p1)) = (t[k - 1], t[k]) {
                            let (dx, dy) = (p1.x - p0.x, p1.y - p0.y);
                            let v_mid = V2::new(0.5 * (p0.vx + p1.vx), 0.5 * (p0.vy + p1.vy));
                            let fd = V2::new(dx / SIM_DT, dy / SIM_DT);
                            assert!(
                                (fd - v_mid).norm() < 0.6,
                                "{layout:?} agent {} step {k}: {fd:?} vs {v_mid:?}",
                                a.uid
                            );
                            if fd.norm() > 1.0 {
                                let h = V2::from_angle(p1.heading);
                                assert!(
                                    h.dot(fd.normalized()) > 0.95,
                                    "{layout:?} agent {} heading off its motion",
                                    a.uid
                                );
                            }
                            checked += 1;
                        }
                    }
                }
                assert!(checked > 500, "{layout:?}: only {checked} steps");
            }
        }
    }

    #[test]
    fn traffic_flows_and_gives_way() {
        for layout in Layout::ALL {
            let mut yields = 0;
            let mut agents = 0;
            for index in 0..4 {
                let r = run(layout, index);
                yields += r.events.len();
                agents += r.tracks.iter().filter(|t| !t.is_empty()).count();
            }
            assert!(agents >= 40, "{layout:?}: {agents} agents in 4 scenes");
            assert!(yields > 0, "{layout:?}: nobody gave way in 4 scenes");
        }
    }
}
