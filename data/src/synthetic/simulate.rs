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

use super::Layout;
use super::driver::{Body, DriverParams};
use super::idm::{self, B_MAX, STOP_GAP, braking_distance};
use super::lane_change::{self, Changer, LaneChange, Neighbour};
use super::layout::{Control, LayoutMap};
use super::network::{RoutePlan, Turn, ZoneKind};
use super::pedestrians::{self, PEDESTRIAN_MARGIN, VEHICLE_MARGIN};
use super::right_of_way::{self, Motion, Party, Verdict, ZoneView};
use super::rng::SceneRng;
use super::signals::SignalPlan;
use super::traffic_control;
use model::scene::{AgentKind, SignalState};

/// Simulation step, s (the scene's step).
pub(crate) const SIM_DT: f64 = 0.1;

/// An agent claims the zones it finds clear that it would reach within this time, s.
const CLAIM_HORIZON: f64 = 4.0;

/// Lateral offset of cyclists from their lane's centre line (to the right), metres.
const CYCLIST_OFFSET: f64 = -0.9;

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
}

/// Who a vehicle changing lanes interacts with: the nearer of its new follower and its new
/// leader within 30 m, as (first, second, kind).
fn merge_partner(i: usize, lead: Option<Neighbour>, lag: Option<Neighbour>) -> Option<(usize, usize, InteractionKind)> {
    match (lag.filter(|g| g.gap < 30.0), lead.filter(|l| l.gap < 30.0)) {
        (Some(g), Some(l)) if l.gap < g.gap => Some((l.idx, i, InteractionKind::Merge)),
        (Some(g), _) => Some((i, g.idx, InteractionKind::Merge)),
        (None, Some(l)) => Some((l.idx, i, InteractionKind::Merge)),
        (None, None) => None,
    }
}

/// An agent on a segment: its index and its position on the segment.
#[derive(Clone, Copy, Debug)]
struct Occupant {
    agent: usize,
    s: f64,
}

/// An agent whose remaining route uses a segment: its index and the route coordinate of the
/// segment's start.
#[derive(Clone, Copy, Debug)]
struct User {
    agent: usize,
    base: f64,
}

/// The nearest agent ahead.
#[derive(Clone, Copy, Debug)]
struct Lead {
    gap: f64,
    v: f64,
}

/// What an agent decided in one step.
#[derive(Clone, Debug)]
struct Decision {
    a_cmd: f64,
    stop_s: f64,
    amber: Option<(usize, bool)>,
    stop_done: Option<usize>,
    dwell: f64,
    stop_time: f64,
    lane_change: Option<(usize, f64, LaneChange)>,
    yield_to: Option<usize>,
    yield_zone: Option<usize>,
    /// Other interactions noticed this step: (first, second, kind).
    noticed: Option<(usize, usize, InteractionKind)>,
    claims: Vec<usize>,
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
}

/// Runs the simulation of one scene of `map`, drawing everything from `rng`.
pub(crate) fn simulate(map: &LayoutMap, cfg: SimConfig, rng: &mut SceneRng) -> SimResult {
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
    };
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
        }
        if step + 1 == total {
            break;
        }
        for i in 0..w.agents.len() {
            if w.agents[i].alive {
                let d = w.decide(i);
                w.apply(i, d);
            }
        }
        w.integrate();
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

    fn new_agent(&mut self, kind: AgentKind, route: usize, s: f64, v: f64) -> usize {
        let body = Body::random(self.rng, kind);
        let p = match kind {
            AgentKind::Vehicle => DriverParams::vehicle(self.rng, self.map.speed_limit),
            AgentKind::Cyclist => DriverParams::cyclist(self.rng),
            _ => DriverParams::pedestrian(self.rng),
        };
        if kind == AgentKind::Cyclist {
            self.cyclists += 1;
        }
        self.next_uid += 1;
        self.agents.push(SimAgent {
            uid: self.next_uid,
            kind,
            body,
            p,
            route,
            s,
            v: v.min(p.v_des),
            a: 0.0,
            a_cmd: 0.0,
            side_offset: if kind == AgentKind::Cyclist { CYCLIST_OFFSET } else { 0.0 },
            lc: None,
            lc_cooldown: 0.0,
            alive: true,
            stop_s: f64::INFINITY,
            amber: None,
            stop_done: None,
            dwell: 0.0,
            stop_time: f64::INFINITY,
            start_wait: 0.0,
            yield_zone: None,
            claims: Vec::new(),
        });
        self.tracks.push(Vec::new());
        self.agents.len() - 1
    }

    /// Whether another pedestrian may appear: vehicles stay the large majority.
    fn pedestrian_room(&self) -> bool {
        let alive = self.agents.iter().filter(|a| a.alive);
        let (peds, others) =
            alive.fold((0, 0), |(p, o), a| if a.kind == AgentKind::Pedestrian { (p + 1, o) } else { (p, o + 1) });
        3 * (peds + 1) <= others
    }

    fn pick_kind(&mut self, route: usize, walk: bool) -> AgentKind {
        if walk {
            AgentKind::Pedestrian
        } else if self.map.net.routes[route].spec.cyclists
            && self.cyclists < self.cfg.max_cyclists
            && self.rng.chance(0.06)
        {
            AgentKind::Cyclist
        } else {
            AgentKind::Vehicle
        }
    }

    fn pick_route(&mut self, entry: usize) -> usize {
        let map = self.map;
        let e = &map.entries[entry];
        let weights: Vec<f64> = e.routes.iter().map(|&r| map.net.routes[r].spec.weight).collect();
        e.routes[self.rng.weighted(&weights)]
    }

    /// The initial population: vehicles along each approach (queued near stop lines that hold
    /// them), pedestrians on sidewalks.
    fn populate(&mut self) {
        let map = self.map;
        for entry in 0..map.entries.len() {
            let e = &map.entries[entry];
            let rate = self.entry_rate[entry];
            let first_seg = map.net.routes[e.routes[0]].spec.segs[0];
            let seg_len = map.net.segs[first_seg].path.len();
            if e.walk {
                if self.rng.chance(0.35) && self.pedestrian_room() {
                    let r = e.routes[0];
                    let plan = &map.net.routes[r];
                    let (len, curb) = (plan.len, plan.spec.curb);
                    let i = self.new_agent(AgentKind::Pedestrian, r, 0.0, 0.0);
                    let s = pedestrians::initial_position(self.rng, len, curb, self.agents[i].body.length);
                    self.agents[i].s = s;
                    self.agents[i].v = self.agents[i].p.v_des;
                }
                continue;
            }
            // Walk upstream from the stop line, leaving headways drawn from the arrival rate.
            let held = match self.controls[first_seg] {
                Control::Signal(k) => {
                    let lane = map.signal_lanes[k];
                    self.signal.as_ref().is_some_and(|p| {
                        !matches!(p.state(self.time(), lane.axis, lane.left), SignalState::Go | SignalState::ArrowGo)
                    })
                }
                Control::Stop => true,
                Control::None | Control::Yield => false,
            } || map.net.routes[e.routes[0]].spec.dead_end;
            let mut front_limit = seg_len - self.rng.uniform(0.5, if held { 4.0 } else { 30.0 });
            let mut leader_v = f64::INFINITY;
            loop {
                if self.agents.len() + 8 >= self.cfg.max_agents {
                    break;
                }
                let r = self.pick_route(entry);
                let kind = self.pick_kind(r, false);
                let before = self.agents.len();
                let i = self.new_agent(kind, r, 0.0, 0.0);
                let (len, p) = (self.agents[i].body.length, self.agents[i].p);
                let s = front_limit - 0.5 * len;
                if s < 0.5 * len + 2.0 {
                    self.agents.truncate(before);
                    self.tracks.truncate(before);
                    if kind == AgentKind::Cyclist {
                        self.cyclists -= 1;
                    }
                    break;
                }
                let to_stop = seg_len - (s + 0.5 * len);
                let mut v = p.v_des.min(leader_v + 1.0);
                if held {
                    v = v.min((2.0 * p.b_comf * (to_stop - 2.0).max(0.0)).sqrt() * 0.8);
                }
                if v < 0.5 {
                    v = 0.0;
                }
                self.agents[i].s = s;
                self.agents[i].v = v;
                leader_v = v;
                let headway = if v < 0.5 { 0.0 } else { -libm::log(1.0 - self.rng.unit()) / rate.max(1e-3) * v * 0.6 };
                front_limit = s - 0.5 * len - p.min_gap - v * p.headway - headway.min(120.0);
            }
        }
    }

    /// New arrivals at the map's entries.
    fn spawn(&mut self) {
        let map = self.map;
        let next_step = self.step + 1;
        for entry in 0..map.entries.len() {
            if self.rng.chance(self.entry_rate[entry] * SIM_DT) {
                self.pending[entry] = (self.pending[entry] + 1).min(2);
            }
            if self.pending[entry] == 0 {
                continue;
            }
            let room = if next_step < self.cfg.warm_steps {
                self.agents.iter().filter(|a| a.alive).count() + 8 < self.cfg.max_agents
            } else {
                self.window_agents < self.cfg.max_agents
            };
            let walk = map.entries[entry].walk;
            if !room || (walk && !self.pedestrian_room()) {
                continue;
            }
            let r = self.pick_route(entry);
            let kind = self.pick_kind(r, walk);
            let first_seg = map.net.routes[r].spec.segs[0];
            // The nearest agent on the entry segment.
            let mut nearest: Option<(f64, f64)> = None;
            for a in self.agents.iter().filter(|a| a.alive) {
                let plan = &map.net.routes[a.route];
                let k = plan.seg_index(a.s.max(0.0));
                if plan.spec.segs[k] == first_seg {
                    let rear = a.s - plan.base[k] - 0.5 * a.body.length;
                    if nearest.is_none_or(|(r0, _)| rear < r0) {
                        nearest = Some((rear, a.v));
                    }
                }
            }
            let before = self.agents.len();
            let i = self.new_agent(kind, r, 0.0, 0.0);
            let (len, p) = (self.agents[i].body.length, self.agents[i].p);
            let v = match nearest {
                None => p.v_des,
                Some((rear, v_lead)) => p.v_des.min(v_lead + 1.5).min((rear - len - p.min_gap) / p.headway),
            };
            let min_v = if kind == AgentKind::Pedestrian { 0.5 } else { 3.0 };
            if v < min_v {
                self.agents.truncate(before);
                self.tracks.truncate(before);
                if kind == AgentKind::Cyclist {
                    self.cyclists -= 1;
                }
                continue;
            }
            self.agents[i].s = 0.5 * len;
            self.agents[i].v = v;
            self.pending[entry] -= 1;
            if next_step >= self.cfg.warm_steps {
                self.window_agents += 1;
            }
        }
    }

    /// Rebuilds the per-segment occupants and users.
    fn index(&mut self) {
        for v in &mut self.occupants {
            v.clear();
        }
        for v in &mut self.users {
            v.clear();
        }
        let net = &self.map.net;
        for (i, a) in self.agents.iter().enumerate() {
            if !a.alive {
                continue;
            }
            let plan = &net.routes[a.route];
            let k = plan.seg_index(a.s.max(0.0));
            self.occupants[plan.spec.segs[k]].push(Occupant { agent: i, s: a.s - plan.base[k] });
            if let Some(lc) = a.lc
                && lc.shadow(a.s)
            {
                let from = &net.routes[lc.from_route];
                let s_from = a.s - lc.delta;
                let kf = from.seg_index(s_from.max(0.0));
                self.occupants[from.spec.segs[kf]].push(Occupant { agent: i, s: s_from - from.base[kf] });
            }
            let rear = a.s - 0.5 * a.body.length;
            for (k, &seg) in plan.spec.segs.iter().enumerate() {
                if plan.base[k] + net.segs[seg].path.len() >= rear - 1.0 {
                    self.users[seg].push(User { agent: i, base: plan.base[k] });
                }
            }
        }
    }

    /// Pose of agent `i` now.
    fn pose(&self, i: usize) -> Pose {
        let a = &self.agents[i];
        let c = self.map.net.route_point(a.route, a.s);
        let (mut d, mut dd) = (a.side_offset, 0.0);
        if let Some(lc) = a.lc {
            let (o, od) = lc.offset(a.s);
            d += o;
            dd += od;
        }
        let n = c.t.left();
        let p = c.p + n * d;
        let dir = c.t * (1.0 - c.kappa * d) + n * dd;
        let vel = dir * a.v;
        Pose { x: p.x, y: p.y, heading: dir.angle(), vx: vel.x, vy: vel.y }
    }

    fn record(&mut self, k: usize) {
        for i in 0..self.agents.len() {
            if !self.agents[i].alive {
                continue;
            }
            let pose = self.pose(i);
            let t = &mut self.tracks[i];
            if t.is_empty() {
                t.resize(self.cfg.steps, None);
            }
            t[k] = Some(pose);
        }
    }

    /// Acceleration that keeps the lateral acceleration in the curves ahead below the driver's
    /// limit (braking in time for each curve).
    fn curve_accel(&self, i: usize) -> f64 {
        let a = &self.agents[i];
        let plan = self.plan(i);
        let look = (braking_distance(a.v, a.p.b_comf) + 10.0).min(80.0);
        let mut acc = f64::INFINITY;
        let mut d = 0.0;
        while d <= look {
            let k = plan.kappa_at(a.s + d);
            if k > 1e-4 {
                acc = acc.min(idm::speed_limit_accel(a.v, (a.p.a_lat / k).sqrt(), d));
            }
            d += 1.0;
        }
        acc
    }

    /// The nearest agent ahead of `i`.
    fn leader(&self, i: usize) -> Option<Lead> {
        let me = &self.agents[i];
        let net = &self.map.net;
        let plan = &net.routes[me.route];
        let horizon = 60.0 + 3.0 * me.v;
        let mut best: Option<Lead> = None;
        let consider = |j: usize, pos: f64, offset: f64, best: &mut Option<Lead>| {
            let o = &self.agents[j];
            if pos + offset <= me.s {
                return;
            }
            let gap = pos + offset - me.s - 0.5 * (me.body.length + o.body.length);
            if best.is_none_or(|b| gap < b.gap) {
                *best = Some(Lead { gap, v: o.v });
            }
        };
        let scan = |route: &RoutePlan, from_s: f64, offset: f64, best: &mut Option<Lead>| {
            let k0 = route.seg_index(from_s.max(0.0));
            for k in k0..route.spec.segs.len() {
                let base = route.base[k];
                if base - from_s > horizon {
                    break;
                }
                let seg = route.spec.segs[k];
                for occ in &self.occupants[seg] {
                    if occ.agent != i {
                        consider(occ.agent, base + occ.s, offset, best);
                    }
                }
                for z in net.segs[seg].zones.iter().filter(|z| z.kind == ZoneKind::Diverge) {
                    for occ in &self.occupants[z.other] {
                        // Still (partly) within the diverge: its rear has not left it.
                        if occ.agent != i && occ.s - 0.5 * self.agents[occ.agent].body.length <= z.o1 + 1.0 {
                            consider(occ.agent, base + occ.s, offset, best);
                        }
                    }
                }
                let end = base + net.segs[seg].path.len();
                if best.is_some_and(|b| b.gap + me.s + offset < end + 10.0) {
                    break;
                }
            }
        };
        scan(plan, me.s, 0.0, &mut best);
        if let Some(lc) = me.lc
            && lc.shadow(me.s)
        {
            scan(&net.routes[lc.from_route], me.s - lc.delta, lc.delta, &mut best);
        }
        best
    }

    /// The next stop line ahead of the front and its control: (route segment index, stop point).
    fn next_control(&self, i: usize) -> Option<(usize, f64, Control)> {
        let a = &self.agents[i];
        let plan = self.plan(i);
        let front = a.s + 0.5 * a.body.length;
        let net = &self.map.net;
        for (k, &seg) in plan.spec.segs.iter().enumerate() {
            let c = self.controls[seg];
            if c == Control::None {
                continue;
            }
            let sp = plan.base[k] + net.segs[seg].path.len();
            if front < sp {
                return Some((k, sp, c));
            }
        }
        None
    }

    /// Movement rank for right of way (see [`right_of_way`]).
    fn rank(&self, j: usize) -> i32 {
        let a = &self.agents[j];
        if a.kind == AgentKind::Pedestrian {
            return 0;
        }
        let plan = self.plan(j);
        match self.map.layout {
            Layout::SignalisedIntersection => {
                let first = plan.spec.segs[0];
                if let (Control::Signal(k), Some(sig)) = (self.controls[first], &self.signal) {
                    let lane = self.map.signal_lanes[k];
                    let st = sig.state(self.time(), lane.axis, lane.left);
                    if matches!(st, SignalState::ArrowGo | SignalState::ArrowCaution) {
                        return 3;
                    }
                }
                if plan.spec.turn == Turn::Left { 1 } else { 2 }
            }
            Layout::UnsignalisedIntersection => {
                if self.major[plan.spec.arm] {
                    if plan.spec.turn == Turn::Left { 1 } else { 2 }
                } else {
                    0
                }
            }
            Layout::Merge => 0,
        }
    }

    /// `j` as a party at a zone; `stop_s` overrides its stop point (an agent judging itself).
    /// Seen by others, an agent standing at its stop sign is not held there: it will go when
    /// its dwell is over, in its first-come place.
    fn party(&self, j: usize, zone: usize, entry: f64, exit: f64, kappa: f64, stop_s: Option<f64>) -> Party {
        let a = &self.agents[j];
        let dwelling = stop_s.is_none() && a.dwell > 0.0;
        let pedestrian = a.kind == AgentKind::Pedestrian;
        let v_cross = if pedestrian || kappa <= 1e-4 { a.p.v_des } else { a.p.v_des.min((a.p.a_lat / kappa).sqrt()) };
        let m = Motion {
            s: a.s,
            length: a.body.length,
            v: a.v,
            a_max: a.p.a_max,
            v_cross,
            b_commit: if pedestrian { 3.0 } else { (1.6 * a.p.b_comf).min(5.0) },
            reaction: a.p.reaction + if dwelling { (a.p.stop_dwell - a.dwell).max(0.0) } else { 0.0 },
            stop_s: if dwelling { f64::INFINITY } else { stop_s.unwrap_or(a.stop_s) },
        };
        let view = ZoneView::new(entry, exit, &m);
        let fcfs = if a.stop_time.is_finite() { a.stop_time } else { self.time() + view.t_arr };
        let claimed = a.claims.contains(&zone);
        Party { uid: a.uid, pedestrian, view, rank: self.rank(j), fcfs, gap_accept: a.p.gap_accept, claimed }
    }

    /// The first zone ahead where `i` must give way, as (stop point, agent it yields to, zone),
    /// and the first agent with the right of way that `i` accepted a gap ahead of.
    ///
    /// `i` judges its own clearing times with only the stop points of this step's controls
    /// (`hard_stop`), not with its own yield of the last step, and a stop that would leave it
    /// standing in an earlier zone is moved back before that zone.
    #[allow(clippy::type_complexity)]
    fn right_of_way(
        &self,
        i: usize,
        hard_stop: f64,
        lead: Option<Lead>,
    ) -> (Option<(f64, Option<usize>, usize)>, Option<usize>, Vec<usize>) {
        let me = &self.agents[i];
        let plan = self.plan(i);
        let half = 0.5 * me.body.length;
        let (front, rear) = (me.s + half, me.s - half);
        let vehicle = me.kind != AgentKind::Pedestrian;
        let horizon = if vehicle { (me.v * 4.0 + 15.0).max(30.0) } else { 12.0 };
        let margin = if vehicle { VEHICLE_MARGIN } else { PEDESTRIAN_MARGIN };
        let mut gap_over = None;
        let mut found = None;
        let mut claims = Vec::new();
        for (zk, rz) in plan.zones.iter().enumerate() {
            if rz.z.kind == ZoneKind::Diverge || rear > rz.exit {
                continue;
            }
            if rz.entry - front > horizon || rz.entry >= hard_stop {
                break;
            }
            let inside = front >= rz.entry;
            // Where to stop: short of the zone, or (already in it) as soon as it firmly can.
            let pt = if inside { front + STOP_GAP + braking_distance(me.v, 4.0) } else { rz.entry - margin };
            let can_stop = inside || front + braking_distance(me.v, B_MAX - 1.0) <= pt - STOP_GAP + 0.5;
            let mut mine = self.party(i, rz.z.id, rz.entry, rz.exit, rz.kappa, Some(hard_stop));
            if me.yield_zone == Some(rz.z.id) {
                // Hysteresis: once waiting, wait for a clearly larger gap.
                mine.gap_accept += 0.7;
            }
            for u in &self.users[rz.z.other] {
                let j = u.agent;
                if j == i {
                    continue;
                }
                let o = &self.agents[j];
                let (je, jx) = (u.base + rz.z.o0, u.base + rz.z.o1);
                if o.s - 0.5 * o.body.length > jx {
                    continue;
                }
                let kappa =
                    self.map.net.routes[o.route].zones.iter().find(|z| z.z.id == rz.z.id).map_or(0.0, |z| z.kappa);
                let theirs = self.party(j, rz.z.id, je, jx, kappa, None);
                match right_of_way::verdict(&mine, &theirs) {
                    Verdict::Yield if can_stop || theirs.view.inside => {
                        found = Some((zk, pt, Some(j)));
                        break;
                    }
                    Verdict::AcceptGap if theirs.view.t_arr < 6.0 => gap_over = gap_over.or(Some(j)),
                    _ => {}
                }
            }
            if found.is_some() {
                break;
            }
            if inside || mine.view.t_arr < CLAIM_HORIZON {
                claims.push(rz.z.id);
            }
            // Do not enter a crossing that the queue ahead would leave us stuck in.
            if vehicle
                && !inside
                && rz.z.kind == ZoneKind::Crossing
                && let Some(l) = lead
                && l.v < 1.5
                && front + l.gap < rz.exit + me.body.length + me.p.min_gap
                && front + braking_distance(me.v, 1.5 * me.p.b_comf) <= pt - STOP_GAP
            {
                claims.pop();
                found = Some((zk, pt, None));
                break;
            }
        }
        let Some((zk, mut pt, who)) = found else { return (None, gap_over, claims) };
        let mut zone = plan.zones[zk].z.id;
        // Standing at `pt` must not leave the rear in an earlier crossing or merge zone (if
        // stopping before that one is still comfortable).
        if vehicle {
            for rz in plan.zones[..zk].iter().filter(|z| z.z.kind != ZoneKind::Diverge) {
                let back = rz.entry - margin;
                if rz.entry > front
                    && rz.exit > pt - me.body.length
                    && back < pt
                    && front + braking_distance(me.v, 1.5 * me.p.b_comf) <= back - STOP_GAP
                {
                    pt = back;
                    zone = rz.z.id;
                    claims.retain(|&c| plan.zones.iter().any(|z| z.z.id == c && z.entry < rz.entry));
                    break;
                }
            }
        }
        (Some((pt, who, zone)), gap_over, claims)
    }

    /// Lane-change decisions of `i` (merge layout): a change to start, or an adjusted
    /// acceleration and the agent it gives way to while it waits for a gap.
    #[allow(clippy::type_complexity)]
    fn lane_changes(
        &self,
        i: usize,
        acc: f64,
        v0: f64,
        lead: Option<Lead>,
    ) -> (Option<(usize, f64, LaneChange)>, f64, Option<usize>, Option<(usize, usize, InteractionKind)>) {
        let me = &self.agents[i];
        let plan = self.plan(i);
        let net = &self.map.net;
        let changer = Changer { v: me.v, v0, p: me.p };
        let mut acc = acc;
        let mut yield_to = None;
        for opt in &plan.lane_changes {
            if me.s < opt.from || me.s > opt.to {
                continue;
            }
            if !opt.mandatory
                && (!(self.step + me.uid as usize).is_multiple_of(10) || me.v < 4.0 || me.lc_cooldown > 0.0)
            {
                continue;
            }
            let tgt_s = me.s + opt.delta;
            let (t_lead, t_lag) = self.lane_neighbours(opt.target, tgt_s, i);
            let start = |length: f64| {
                let here = net.route_point(me.route, me.s).p;
                let there = net.route_point(opt.target, tgt_s);
                let d0 = (here - there.p).dot(there.t.left());
                (opt.target, tgt_s, LaneChange { from_route: me.route, delta: opt.delta, d0, s_start: tgt_s, length })
            };
            if opt.mandatory {
                let urgency = ((me.s - opt.from) / (opt.to - opt.from)).clamp(0.0, 1.0);
                // Room left for the lateral move (the taper beyond the lane's end included).
                let room = plan.len - (me.s + 0.5 * me.body.length) + lane_change::TAPER_ROOM;
                let length = lane_change::change_length(me.v).min(room);
                if length >= lane_change::min_change_length(me.v)
                    && lane_change::accept_merge(&changer, t_lead.as_ref(), t_lag.as_ref(), urgency)
                {
                    return (Some(start(length)), acc, None, merge_partner(i, t_lead, t_lag));
                }
                // Wait for a gap: slot in behind a vehicle just ahead, or let one alongside pass.
                if let Some(l) = t_lead
                    && l.gap > 0.5
                    && l.gap < 30.0
                {
                    let a = idm::follow_accel(me.v, v0, l.gap, l.v, &me.p);
                    if a < acc {
                        acc = a;
                        if a < -0.3 {
                            yield_to = Some(l.idx);
                        }
                    }
                }
                let blocker = [t_lead.filter(|l| l.gap <= 0.5), t_lag.filter(|g| g.gap < 12.0 && g.v + 1.0 >= me.v)]
                    .into_iter()
                    .flatten()
                    .next();
                if let Some(b) = blocker
                    && me.p.aggressiveness < 0.65
                    && me.v > 2.0
                {
                    acc = acc.min(-(0.6 + 0.8 * (1.0 - me.p.aggressiveness)));
                    yield_to = Some(b.idx);
                }
            } else {
                let a_current = lead.map_or_else(
                    || idm::free_accel(me.v, v0, &me.p),
                    |l| idm::follow_accel(me.v, v0, l.gap, l.v, &me.p),
                );
                let (_, _, lc) = start(0.0);
                let to_right = lc.d0 > 0.0;
                let mut bias = if to_right { 0.3 } else { -0.1 };
                if !to_right && me.p.courtesy > 0.5 && self.merger_alongside(i).is_some() {
                    bias += 0.7;
                }
                if lane_change::mobil(&changer, a_current, t_lead.as_ref(), t_lag.as_ref(), bias) {
                    return (Some(start(lane_change::change_length(me.v))), acc, None, merge_partner(i, t_lead, t_lag));
                }
            }
        }
        (None, acc, yield_to, None)
    }

    /// The vehicles just ahead of and behind route coordinate `s` of route `r` (excluding `i`).
    fn lane_neighbours(&self, r: usize, s: f64, i: usize) -> (Option<Neighbour>, Option<Neighbour>) {
        let me = &self.agents[i];
        let plan = &self.map.net.routes[r];
        let (mut lead, mut lag): (Option<Neighbour>, Option<Neighbour>) = (None, None);
        for (k, &seg) in plan.spec.segs.iter().enumerate() {
            for occ in &self.occupants[seg] {
                if occ.agent == i {
                    continue;
                }
                let o = &self.agents[occ.agent];
                let pos = plan.base[k] + occ.s;
                let half = 0.5 * (me.body.length + o.body.length);
                if pos > s {
                    let gap = pos - s - half;
                    if lead.is_none_or(|l| gap < l.gap) {
                        lead = Some(Neighbour { gap, v: o.v, p: o.p, idx: occ.agent });
                    }
                } else {
                    let gap = s - pos - half;
                    if lag.is_none_or(|g| gap < g.gap) {
                        lag = Some(Neighbour { gap, v: o.v, p: o.p, idx: occ.agent });
                    }
                }
            }
        }
        (lead, lag)
    }

    /// The nearest vehicle ahead of `i` waiting to merge into its lane: (gap, speed, index).
    fn merger_alongside(&self, i: usize) -> Option<(f64, f64, usize)> {
        let me = &self.agents[i];
        let net = &self.map.net;
        let mut best: Option<(f64, f64, usize)> = None;
        for &src in &self.map.merge_sources[me.route] {
            let plan = &net.routes[src];
            for opt in plan.lane_changes.iter().filter(|o| o.mandatory && o.target == me.route) {
                for (k, &seg) in plan.spec.segs.iter().enumerate() {
                    for occ in &self.occupants[seg] {
                        let m = &self.agents[occ.agent];
                        if occ.agent == i || m.lc.is_some() || m.route != src {
                            continue;
                        }
                        let pos = plan.base[k] + occ.s;
                        if pos < opt.from - 30.0 {
                            continue;
                        }
                        let gap = pos + opt.delta - me.s - 0.5 * (me.body.length + m.body.length);
                        if (1.0..40.0).contains(&gap) && best.is_none_or(|b| gap < b.0) {
                            best = Some((gap, m.v, occ.agent));
                        }
                    }
                }
            }
        }
        best
    }

    fn decide(&self, i: usize) -> Decision {
        let me = &self.agents[i];
        let p = me.p;
        let front = me.s + 0.5 * me.body.length;
        let now = self.time();
        let vehicle = me.kind != AgentKind::Pedestrian;
        let mut d = Decision {
            a_cmd: 0.0,
            stop_s: f64::INFINITY,
            amber: me.amber,
            stop_done: me.stop_done,
            dwell: me.dwell,
            stop_time: me.stop_time,
            lane_change: None,
            yield_to: None,
            yield_zone: None,
            noticed: None,
            claims: Vec::new(),
        };

        let v0 = p.v_des;
        let mut limit = if vehicle { self.curve_accel(i) } else { f64::INFINITY };

        // The control at the next stop line.
        let mut hard_stop = f64::INFINITY;
        if let Some((k, sp, control)) = self.next_control(i) {
            let seg = self.plan(i).spec.segs[k];
            let dist = sp - front;
            match control {
                Control::Signal(idx) => {
                    if let Some(sig) = &self.signal {
                        let lane = self.map.signal_lanes[idx];
                        let state = sig.state(now, lane.axis, lane.left);
                        let latched = me.amber.filter(|(s, _)| *s == seg).map(|(_, stop)| stop);
                        let (stop, latch) = traffic_control::at_signal(state, me.v, dist, &p, latched);
                        d.amber = latch.map(|st| (seg, st));
                        if stop {
                            hard_stop = sp;
                        }
                    }
                }
                Control::Stop => {
                    if me.stop_done != Some(seg) {
                        let (dwell, done) = traffic_control::at_stop_sign(me.v, dist, me.dwell, SIM_DT, &p);
                        if dwell > 0.0 && !me.stop_time.is_finite() {
                            // Arrived at the line: this is its place in the first-come order.
                            d.stop_time = now - dwell + SIM_DT;
                        }
                        if done {
                            d.stop_done = Some(seg);
                            d.dwell = 0.0;
                        } else {
                            d.dwell = dwell;
                            hard_stop = sp;
                        }
                    }
                }
                Control::Yield => limit = limit.min(traffic_control::yield_accel(me.v, dist)),
                Control::None => {}
            }
        }
        let plan = self.plan(i);
        if let Some(curb) = plan.spec.curb
            && let Some(axis) = curb.axis
            && front < curb.s
            && self.signal.as_ref().is_some_and(|sig| !sig.walk(now, axis))
        {
            hard_stop = hard_stop.min(curb.s - 0.2);
        }
        if plan.spec.dead_end {
            hard_stop = hard_stop.min(plan.len - 0.2);
        }

        let lead = self.leader(i);
        let mut acc = idm::free_accel(me.v, v0, &p).min(limit);
        if let Some(l) = lead {
            acc = acc.min(idm::follow_accel(me.v, v0, l.gap, l.v, &p));
        }

        let mut stop_pt = hard_stop;
        let (yield_at, gap_over, claims) = self.right_of_way(i, hard_stop, lead);
        d.claims = claims;
        if let Some((pt, who, zone)) = yield_at {
            stop_pt = stop_pt.min(pt);
            d.yield_to = who;
            d.yield_zone = Some(zone);
        }
        if let Some(j) = gap_over {
            d.noticed = Some((i, j, InteractionKind::Gap));
        }

        if me.kind == AgentKind::Vehicle && me.lc.is_none() {
            if !plan.lane_changes.is_empty() {
                let (change, a, who, merge) = self.lane_changes(i, acc, v0, lead);
                d.lane_change = change;
                acc = a;
                d.yield_to = d.yield_to.or(who);
                d.noticed = d.noticed.or(merge);
            }
            if !self.map.merge_sources[me.route].is_empty()
                && d.lane_change.is_none()
                && p.courtesy > 0.45
                && let Some((gap, vm, m)) = self.merger_alongside(i)
            {
                let a = idm::follow_accel(me.v, v0, gap, vm, &p);
                if a > -1.8 && a < acc {
                    acc = a;
                    d.yield_to = d.yield_to.or(Some(m));
                }
            }
        }

        if stop_pt.is_finite() {
            acc = acc.min(idm::stop_accel(me.v, v0, stop_pt - front, &p));
            d.stop_s = stop_pt;
        }
        d.a_cmd = acc.clamp(-B_MAX, p.a_max);
        d
    }

    fn apply(&mut self, i: usize, d: Decision) {
        let record = self.step >= self.cfg.warm_steps;
        let step = self.step.saturating_sub(self.cfg.warm_steps);
        let a = &mut self.agents[i];
        a.stop_s = d.stop_s;
        a.amber = d.amber;
        a.stop_done = d.stop_done;
        a.dwell = d.dwell;
        a.stop_time = d.stop_time;
        a.yield_zone = d.yield_zone;
        a.claims = d.claims;
        let mut cmd = d.a_cmd;
        if a.v < 0.05 && cmd > 0.05 {
            a.start_wait += SIM_DT;
            if a.start_wait < a.p.reaction {
                cmd = 0.0;
            }
        } else {
            a.start_wait = 0.0;
        }
        a.a_cmd = cmd;
        if record {
            if let Some(who) = d.yield_to {
                self.events.push(Interaction { step, first: who, second: i, kind: InteractionKind::Yield });
            }
            if let Some((first, second, kind)) = d.noticed {
                self.events.push(Interaction { step, first, second, kind });
            }
        }
        if let Some((target, s, lc)) = d.lane_change {
            let a = &mut self.agents[i];
            a.route = target;
            a.s = s;
            a.stop_s = f64::INFINITY;
            a.lc = Some(lc);
            a.lc_cooldown = 6.0;
            a.amber = None;
            self.index();
        }
    }

    fn integrate(&mut self) {
        let net = &self.map.net;
        for a in self.agents.iter_mut().filter(|a| a.alive) {
            let (acc, v, ds) = idm::actuate(a.v, a.a, a.a_cmd, SIM_DT);
            a.a = acc;
            a.v = v;
            a.s += ds;
            a.lc_cooldown = (a.lc_cooldown - SIM_DT).max(0.0);
            if let Some(lc) = a.lc
                && lc.done(a.s)
            {
                a.lc = None;
            }
            let plan = &net.routes[a.route];
            if !plan.spec.dead_end && a.s - 0.5 * a.body.length > plan.len {
                a.alive = false;
            }
        }
    }
}

#[cfg(test)]
mod tests {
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
