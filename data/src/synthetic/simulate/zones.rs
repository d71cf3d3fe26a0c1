//! Right of way at the conflict zones ahead: movement ranks, the parties at a zone, and where an
//! agent must give way or may claim a zone.

use super::World;
use super::perception::Lead;
use crate::synthetic::Layout;
use crate::synthetic::idm::{B_MAX, STOP_GAP, braking_distance};
use crate::synthetic::layout::Control;
use crate::synthetic::network::{Turn, ZoneKind};
use crate::synthetic::pedestrians::{PEDESTRIAN_MARGIN, VEHICLE_MARGIN};
use crate::synthetic::right_of_way::{self, Motion, Party, Verdict, ZoneView};
use scene::{AgentKind, SignalState};

/// An agent claims the zones it finds clear that it would reach within this time, s.
const CLAIM_HORIZON: f64 = 4.0;

impl World<'_> {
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
    pub(super) fn right_of_way(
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
                match self.forced_order(i, j) {
                    // An intervention: it goes first, whatever the rules say.
                    Some(true) => continue,
                    // An intervention: it gives way while it still can.
                    Some(false) if can_stop || theirs.view.inside => {
                        found = Some((zk, pt, Some(j)));
                        break;
                    }
                    _ => {}
                }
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
}
