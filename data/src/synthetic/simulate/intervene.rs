//! Interventions: one agent's behaviour changed from a given step on (or its future imposed
//! outright), every other agent reacting through its own parameters, route and rules. The
//! counterfactual re-runs of [`crate::synthetic::counterfactual`] are made of these.
//!
//! Before the intervention's step the simulation is the factual one, draw for draw, so the past
//! of a re-run equals the recorded past. From it on, the intervened agent:
//!
//! * `GoFirst` — takes the conflict with its partner first: it never gives way to the partner
//!   and claims the zones it shares with it (so the partner, seeing the claim, gives way);
//! * `Yield` — gives way to its partner at every zone they share, right of way or not;
//! * `Stop` — stops as soon as it comfortably can and stays there;
//! * `BrakeHard` — brakes at [`HARD_BRAKE`] until it is down to [`BRAKE_TO`] of its speed (or
//!   nearly stopped), then drives on;
//! * `OtherRoute` — takes another exit at the junction ahead (a sibling route that shares its
//!   lanes up to where it is), or where no junction is ahead, changes to the next lane it may
//!   change to (as a merger must: waiting for an acceptable gap);
//! * `Faster` / `Slower` — its desired speed scaled by [`FASTER`] / [`SLOWER`];
//! * `Path` — follows imposed positions, one per recorded step after the current one: they are
//!   placed on the route (of those it can still take) that fits them best, and the agent is
//!   moved there kinematically. Other agents perceive it as any other: its position and speed,
//!   the zones it will reach within the claim horizon (claimed) and, if the path ends at rest,
//!   its stop.
//!
//! An intervention may also draw every other agent's hidden parameters at its step
//! ([`Override::drivers`]): the same past, other drivers behind it — what the reaction floor of
//! [`crate::synthetic::reaction_floor`] is measured with.

use super::{SIM_DT, World};
use crate::synthetic::counterfactual::Intervention;
use crate::synthetic::driver::DriverParams;
use crate::synthetic::geometry::V2;
use crate::synthetic::idm::braking_distance;
use crate::synthetic::network::ZoneKind;
use crate::synthetic::rng::SceneRng;

/// Deceleration of `BrakeHard`, m/s².
pub(crate) const HARD_BRAKE: f64 = 6.0;
/// `BrakeHard` brakes down to this share of the speed it had.
pub(crate) const BRAKE_TO: f64 = 0.3;
/// Desired-speed factors of `Faster` and `Slower`.
pub(crate) const FASTER: f64 = 1.35;
pub(crate) const SLOWER: f64 = 0.55;
/// Time ahead within which an agent on an imposed path claims the zones it will reach, s.
const PATH_CLAIM_HORIZON: f64 = 4.0;

/// An intervention on one agent of a simulation.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Override {
    /// The agent (`SimAgent::uid`).
    pub uid: u32,
    /// Its partner at the conflict (for `GoFirst` and `Yield`).
    pub partner_uid: Option<u32>,
    /// Recorded step whose decision is the first one changed.
    pub step: usize,
    pub action: Intervention,
    /// At the intervention's step, before it begins: every other agent's hidden parameters
    /// drawn anew from its kind's prior, from this stream (the scene's own stream is not
    /// touched, so arrivals after the step stay those of the recording). `None` keeps them.
    pub drivers: Option<DriverDraw>,
}

/// The stream a re-run's new drivers are drawn from: the scene's key with the draw's number in
/// place of the generation attempt (counted down from `u32::MAX`, far from any attempt a
/// generator makes), so that two re-runs with the same draw get the same drivers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct DriverDraw {
    pub seed: u64,
    pub split_code: u32,
    pub index: u64,
    pub draw: u32,
    /// Every other agent's route drawn anew too, uniformly from those it can still take from
    /// where it is (its own included; an agent changing lanes keeps its own).
    pub routes: bool,
}

impl DriverDraw {
    fn rng(&self) -> SceneRng {
        SceneRng::new(self.seed, self.split_code, self.index, u32::MAX - self.draw)
    }
}

/// Where the imposed path of `Path` lies: a route and a route coordinate per recorded step after
/// the intervention's one.
#[derive(Clone, Debug)]
pub(super) struct PlacedPath {
    pub(super) s: Vec<f64>,
    /// Mean distance between the imposed positions and where they were placed, metres.
    pub(super) deviation: f64,
}

/// An intervention in progress.
#[derive(Clone, Debug)]
pub(super) struct Active {
    pub(super) agent: usize,
    pub(super) partner: Option<usize>,
    pub(super) action: Intervention,
    /// `Stop`: the stop point (route coordinate of its front).
    stop_at: f64,
    /// `BrakeHard`: still braking, and the speed to brake down to.
    braking: bool,
    brake_to: f64,
    /// `OtherRoute` without a junction ahead: the route of the lane it changes to.
    lane_change_to: Option<usize>,
    pub(super) path: Option<PlacedPath>,
}

/// How an intervention went, for the caller.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Outcome {
    /// It took effect; for `Path`, the mean distance between the imposed and the placed
    /// positions (metres).
    Applied { path_deviation: Option<f64> },
    /// It cannot apply to this agent here; the reason.
    NotApplicable(String),
    /// The agent is not in the simulation at the intervention's step (this is not the
    /// simulation the caller thinks it is).
    AgentMissing,
}

impl World<'_> {
    /// Starts the intervention `ov` at the current step of the simulation: finds the agents and
    /// makes the one-time changes (a new desired speed, another route, a stop point, a placed
    /// path). `Err` says why it cannot apply ([`Outcome::NotApplicable`] or
    /// [`Outcome::AgentMissing`]).
    pub(super) fn begin_intervention(&mut self, ov: &Override) -> Result<Active, Outcome> {
        let find = |uid: u32| self.agents.iter().position(|a| a.uid == uid && a.alive);
        let agent = find(ov.uid).ok_or(Outcome::AgentMissing)?;
        let partner = ov.partner_uid.and_then(find);
        if let Some(drivers) = &ov.drivers {
            let mut rng = drivers.rng();
            let speed_limit = self.map.speed_limit;
            for a in self.agents.iter_mut().filter(|a| a.alive && a.uid != ov.uid) {
                a.p = DriverParams::of_kind(a.kind, &mut rng, speed_limit);
            }
            if drivers.routes {
                self.redraw_routes(ov.uid, &mut rng);
            }
        }
        self.begin_on(ov, agent, partner).map_err(Outcome::NotApplicable)
    }

    fn begin_on(&mut self, ov: &Override, agent: usize, partner: Option<usize>) -> Result<Active, String> {
        let mut active = Active {
            agent,
            partner,
            action: ov.action.clone(),
            stop_at: f64::INFINITY,
            braking: false,
            brake_to: 0.0,
            lane_change_to: None,
            path: None,
        };
        let a = &self.agents[agent];
        let front = a.s + 0.5 * a.body.length;
        match &ov.action {
            Intervention::GoFirst | Intervention::Yield => {
                let Some(j) = partner else {
                    return Err("it has no partner at a conflict (it is not one of the interacting pair)".into());
                };
                let other_segs = &self.map.net.routes[self.agents[j].route].spec.segs;
                let shared = self.plan(agent).zones.iter().any(|z| {
                    z.z.kind != ZoneKind::Diverge
                        && z.exit > a.s - 0.5 * a.body.length
                        && other_segs.contains(&z.z.other)
                });
                if !shared {
                    return Err("its route shares no conflict zone ahead with its partner's".into());
                }
            }
            Intervention::Stop => {
                active.stop_at = front + braking_distance(a.v, a.p.b_comf) + 0.5;
            }
            Intervention::BrakeHard => {
                if a.v < 2.0 {
                    return Err(format!("it moves at {:.1} m/s: too slow to brake hard", a.v));
                }
                active.braking = true;
                active.brake_to = (BRAKE_TO * a.v).max(0.5);
            }
            Intervention::Faster | Intervention::Slower => {
                let f = if ov.action == Intervention::Faster { FASTER } else { SLOWER };
                self.agents[agent].p.v_des *= f;
            }
            Intervention::OtherRoute => {
                if a.lc.is_some() {
                    return Err("it is changing lanes".into());
                }
                if let Some(route) = self.sibling_route(agent) {
                    self.switch_route(agent, route);
                    self.index();
                } else {
                    let s = a.s;
                    let option = self.plan(agent).lane_changes.iter().find(|o| o.to > s && !o.mandatory);
                    let option = option.ok_or("no other route branches off ahead of it and no lane to change to")?;
                    active.lane_change_to = Some(option.target);
                }
            }
            Intervention::Path(points) => {
                let (route, placed) = self.place_path(agent, points)?;
                let a = &mut self.agents[agent];
                a.route = route;
                a.claims.clear();
                active.path = Some(placed);
                self.index();
            }
        }
        Ok(active)
    }

    /// Routes agent `i` can still take from where it is: those sharing its route's segments up
    /// to (and including) the one it is on, its own first.
    fn reachable_routes(&self, i: usize) -> Vec<usize> {
        let a = &self.agents[i];
        let plan = self.plan(i);
        let k = plan.seg_index(a.s.max(0.0));
        let prefix = &plan.spec.segs[..=k];
        let mut out = vec![a.route];
        out.extend(
            (0..self.map.net.routes.len())
                .filter(|&r| r != a.route && self.map.net.routes[r].spec.segs.starts_with(prefix)),
        );
        out
    }

    /// Every other alive agent's route drawn uniformly from [`World::reachable_routes`] (after
    /// the parameters, from the same stream); an agent changing lanes keeps its own.
    fn redraw_routes(&mut self, intervened: u32, rng: &mut SceneRng) {
        let choices: Vec<(usize, usize)> = (0..self.agents.len())
            .filter(|&i| self.agents[i].alive && self.agents[i].uid != intervened && self.agents[i].lc.is_none())
            .filter_map(|i| {
                let routes = self.reachable_routes(i);
                let pick = routes[rng.weighted(&vec![1.0; routes.len()])];
                (pick != self.agents[i].route).then_some((i, pick))
            })
            .collect();
        if choices.is_empty() {
            return;
        }
        for (i, route) in choices {
            self.switch_route(i, route);
        }
        self.index();
    }

    /// Puts agent `i` on `route`, dropping what its old route held: its stop point, amber
    /// decision and zone claims (the caller re-indexes).
    fn switch_route(&mut self, i: usize, route: usize) {
        let a = &mut self.agents[i];
        a.route = route;
        a.stop_s = f64::INFINITY;
        a.amber = None;
        a.claims.clear();
    }

    /// Another route for `i` that leaves its own after its current segment: of another turn if
    /// there is one (left, then right, then straight), else any.
    fn sibling_route(&self, i: usize) -> Option<usize> {
        use crate::synthetic::network::Turn;
        let own = self.plan(i).spec.turn;
        let routes = self.reachable_routes(i);
        let net = &self.map.net;
        let order = [Turn::Left, Turn::Right, Turn::Straight];
        order
            .iter()
            .filter(|&&t| t != own)
            .find_map(|&t| routes[1..].iter().copied().find(|&r| net.routes[r].spec.turn == t))
            .or_else(|| routes.get(1).copied())
    }

    /// The route of those `i` can take whose centre line fits `points` best, and the route
    /// coordinates of the points on it (never going backwards).
    fn place_path(&self, i: usize, points: &[[f64; 2]]) -> Result<(usize, PlacedPath), String> {
        if let Some(k) = points.iter().position(|p| !(p[0].is_finite() && p[1].is_finite())) {
            return Err(format!("point {k} of the imposed path is not finite"));
        }
        let a = &self.agents[i];
        let net = &self.map.net;
        let mut best: Option<(usize, PlacedPath)> = None;
        for r in self.reachable_routes(i) {
            let end = net.routes[r].len + 0.5 * a.body.length + 1.0;
            let mut s_prev = a.s;
            let mut s = Vec::with_capacity(points.len());
            let mut total = 0.0;
            for p in points {
                let target = V2::new(p[0], p[1]);
                let dist = |x: f64| (net.route_point(r, x.min(end)).p - target).norm();
                // Coarse search forward (at most 60 m/s), then refine around the best.
                let (mut x_best, mut d_best) = (s_prev, dist(s_prev));
                let mut x = s_prev;
                while x < s_prev + 60.0 * SIM_DT {
                    x += 0.25;
                    let d = dist(x);
                    if d < d_best {
                        (x_best, d_best) = (x, d);
                    }
                }
                let lo = (x_best - 0.25).max(s_prev);
                for step in 0..=50 {
                    let x = lo + 0.01 * step as f64;
                    let d = dist(x);
                    if d < d_best {
                        (x_best, d_best) = (x, d);
                    }
                }
                let x = x_best.min(end);
                total += d_best;
                s.push(x);
                s_prev = x;
            }
            let deviation = total / points.len().max(1) as f64;
            if best.as_ref().is_none_or(|(_, b)| deviation < b.deviation) {
                best = Some((r, PlacedPath { s, deviation }));
            }
        }
        best.ok_or_else(|| "the agent has no route".to_string())
    }

    /// Whether the intervened agent `i` goes first against `j` (`Some(true)`), gives way to it
    /// (`Some(false)`), or follows the rules (`None`).
    pub(super) fn forced_order(&self, i: usize, j: usize) -> Option<bool> {
        let act = self.active.as_ref()?;
        if act.agent != i || act.partner != Some(j) {
            return None;
        }
        match act.action {
            Intervention::GoFirst => Some(true),
            Intervention::Yield => Some(false),
            _ => None,
        }
    }

    /// The route of the lane agent `i` is made to change to, if an intervention does so.
    pub(super) fn forced_lane_change(&self, i: usize) -> Option<usize> {
        self.active.as_ref().filter(|act| act.agent == i).and_then(|act| act.lane_change_to)
    }

    /// The stop point the intervention adds for agent `i`, or infinity.
    pub(super) fn intervention_stop(&self, i: usize) -> f64 {
        match &self.active {
            Some(act) if act.agent == i && act.action == Intervention::Stop => act.stop_at,
            _ => f64::INFINITY,
        }
    }

    /// The acceleration command of agent `i` under the intervention, given the one its rules
    /// chose.
    pub(super) fn intervention_accel(&self, i: usize, a_cmd: f64) -> f64 {
        match &self.active {
            Some(act) if act.agent == i && act.braking => a_cmd.min(-HARD_BRAKE),
            _ => a_cmd,
        }
    }

    /// Per step, before the decisions: ends the hard braking once the speed is down.
    pub(super) fn update_intervention(&mut self) {
        if let Some(act) = &mut self.active
            && act.braking
            && self.agents[act.agent].v <= act.brake_to
        {
            act.braking = false;
        }
    }

    /// For an agent on an imposed path at recorded step `k`: the zones it will enter within the
    /// claim horizon and the stop it comes to, if its path ends at rest (route coordinate of its
    /// front). `None` for any other agent.
    pub(super) fn path_intent(&self, i: usize, k: usize) -> Option<(Vec<usize>, f64)> {
        let act = self.active.as_ref().filter(|act| act.agent == i)?;
        let path = act.path.as_ref()?;
        let a = &self.agents[i];
        let j0 = k.checked_sub(self.intervention_step()?)?;
        let half = 0.5 * a.body.length;
        let horizon = (PATH_CLAIM_HORIZON / SIM_DT).round() as usize;
        let ahead = &path.s[j0.min(path.s.len())..(j0 + horizon).min(path.s.len())];
        let reach = ahead.last().copied().unwrap_or(a.s) + half;
        let claims = self
            .plan(i)
            .zones
            .iter()
            .filter(|z| z.z.kind != ZoneKind::Diverge && z.exit > a.s - half && z.entry <= reach)
            .map(|z| z.z.id)
            .collect();
        let n = path.s.len();
        let at_rest = n >= 2 && (path.s[n - 1] - path.s[n - 2]).abs() < 0.05 * SIM_DT;
        Some((claims, if at_rest { path.s[n - 1] + half } else { f64::INFINITY }))
    }

    /// Recorded step of the intervention, if there is one.
    fn intervention_step(&self) -> Option<usize> {
        self.intervention.as_ref().map(|ov| ov.step)
    }

    /// The agent on an imposed path, once its path has started.
    pub(super) fn path_agent(&self) -> Option<usize> {
        self.active.as_ref().filter(|act| act.path.is_some()).map(|act| act.agent)
    }

    /// Moves the agent on an imposed path (which `integrate` leaves alone) to its position at
    /// recorded step `k + 1`.
    pub(super) fn follow_path(&mut self, k: usize) {
        let Some(step) = self.intervention_step() else { return };
        let Some(act) = &self.active else { return };
        let Some(path) = &act.path else { return };
        let i = act.agent;
        let Some(&s_next) = k.checked_sub(step).and_then(|j| path.s.get(j)) else { return };
        let a = &mut self.agents[i];
        if !a.alive {
            return;
        }
        let v = (s_next - a.s).max(0.0) / SIM_DT;
        a.a = (v - a.v) / SIM_DT;
        a.v = v;
        a.s = s_next;
        let plan = &self.map.net.routes[a.route];
        if !plan.spec.dead_end && a.s - 0.5 * a.body.length > plan.len {
            a.alive = false;
        }
    }
}
