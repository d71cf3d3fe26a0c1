//! Agents entering the simulation: the initial population along the approaches and the
//! Poisson arrivals at the map's entries.

use super::{SIM_DT, SimAgent, World};
use crate::synthetic::driver::{Body, DriverParams};
use crate::synthetic::layout::Control;
use crate::synthetic::pedestrians;
use scene::{AgentKind, SignalState};

/// Lateral offset of cyclists from their lane's centre line (to the right), metres.
const CYCLIST_OFFSET: f64 = -0.9;

impl World<'_> {
    fn new_agent(&mut self, kind: AgentKind, route: usize, s: f64, v: f64) -> usize {
        let body = Body::random(self.rng, kind);
        let p = DriverParams::of_kind(kind, self.rng, self.map.speed_limit);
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
    pub(super) fn populate(&mut self) {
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
    pub(super) fn spawn(&mut self) {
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
}
