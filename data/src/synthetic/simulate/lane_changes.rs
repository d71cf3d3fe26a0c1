//! Lane changes in the merge layout: mandatory merges waiting for a gap, discretionary changes
//! (MOBIL), the neighbours in a target lane, and courtesy to vehicles merging alongside.

use super::perception::Lead;
use super::{InteractionKind, World};
use crate::synthetic::idm;
use crate::synthetic::lane_change::{self, Changer, LaneChange, Neighbour};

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

impl World<'_> {
    /// Lane-change decisions of `i` (merge layout): a change to start, or an adjusted
    /// acceleration and the agent it gives way to while it waits for a gap.
    #[allow(clippy::type_complexity)]
    pub(super) fn lane_changes(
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
            // An intervention makes its agent change to this lane as a merger must.
            let mandatory = opt.mandatory || self.forced_lane_change(i) == Some(opt.target);
            if !mandatory && (!(self.step + me.uid as usize).is_multiple_of(10) || me.v < 4.0 || me.lc_cooldown > 0.0) {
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
            if mandatory {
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
    pub(super) fn merger_alongside(&self, i: usize) -> Option<(f64, f64, usize)> {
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
}
