//! What an agent perceives: the per-segment index of occupants and users, the leader ahead, the
//! next controlled stop line, and the curves ahead.

use super::World;
use crate::synthetic::idm::{self, braking_distance};
use crate::synthetic::layout::Control;
use crate::synthetic::network::{RoutePlan, ZoneKind};

/// An agent on a segment: its index and its position on the segment.
#[derive(Clone, Copy, Debug)]
pub(super) struct Occupant {
    pub(super) agent: usize,
    pub(super) s: f64,
}

/// An agent whose remaining route uses a segment: its index and the route coordinate of the
/// segment's start.
#[derive(Clone, Copy, Debug)]
pub(super) struct User {
    pub(super) agent: usize,
    pub(super) base: f64,
}

/// The nearest agent ahead.
#[derive(Clone, Copy, Debug)]
pub(super) struct Lead {
    pub(super) gap: f64,
    pub(super) v: f64,
}

impl World<'_> {
    /// Rebuilds the per-segment occupants and users.
    pub(super) fn index(&mut self) {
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

    /// Acceleration that keeps the lateral acceleration in the curves ahead below the driver's
    /// limit (braking in time for each curve).
    pub(super) fn curve_accel(&self, i: usize) -> f64 {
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
    pub(super) fn leader(&self, i: usize) -> Option<Lead> {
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
    pub(super) fn next_control(&self, i: usize) -> Option<(usize, f64, Control)> {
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
}
