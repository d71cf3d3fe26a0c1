//! One agent's decision in a step (the most restrictive acceleration of its controls, leader,
//! zones and lane changes) and its application.

use super::{Interaction, InteractionKind, SIM_DT, World};
use crate::synthetic::idm::{self, B_MAX};
use crate::synthetic::lane_change::LaneChange;
use crate::synthetic::layout::Control;
use crate::synthetic::traffic_control;
use scene::AgentKind;

/// What an agent decided in one step.
#[derive(Clone, Debug)]
pub(super) struct Decision {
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

impl World<'_> {
    pub(super) fn decide(&self, i: usize) -> Decision {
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
        hard_stop = hard_stop.min(self.intervention_stop(i));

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
        d.a_cmd = self.intervention_accel(i, acc).clamp(-B_MAX, p.a_max);
        if let Some((claims, stop)) = self.path_intent(i, self.step.saturating_sub(self.cfg.warm_steps)) {
            // Its path decides; what others see of it is where it will go.
            d.claims = claims;
            d.stop_s = stop;
            d.yield_to = None;
            d.yield_zone = None;
            d.noticed = None;
            d.lane_change = None;
        }
        d
    }

    pub(super) fn apply(&mut self, i: usize, d: Decision) {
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
}
