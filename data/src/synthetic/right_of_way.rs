//! Right of way and gap acceptance at conflict zones.
//!
//! For each zone ahead, an agent looks at every other agent whose route crosses the zone and
//! has not yet passed it. Of each such pair exactly one *goes first* ([`goes_first`] is
//! antisymmetric): an agent inside the zone before one outside; an agent that can no longer stop
//! before one that can; an agent that already decided to go through (a *claim*, made when it
//! found its way clear a few seconds before reaching the zone) before one that did not, so that
//! an agent released from a stop never cuts in front of one already on its way; then the rules: a pedestrian before a vehicle unless the vehicle is fast
//! and close, a higher-ranked movement (protected arrow > green through/right > permissive left;
//! priority road > stop or yield approach) before a lower one; then first come, first served
//! (the time an agent stopped at its stop sign, else its expected arrival); then the lower id.
//!
//! The agent that does not go first still enters if the gap is acceptable ([`verdict`]):
//! it can clear the zone at least its own gap-acceptance time before the other arrives (and the
//! other can still stop), or the other will have cleared the zone before it arrives. Otherwise
//! it yields: it stops short of the zone until the situation changes. Agents that are held by a
//! stop line or by yielding themselves before the zone do not count ("blocked").

use super::idm::{braking_distance, time_to_cover};
use super::pedestrians;

/// What one agent's state means for one zone on its route (route coordinates).
#[derive(Clone, Copy, Debug)]
pub(crate) struct ZoneView {
    pub entry: f64,
    pub exit: f64,
    pub front: f64,
    pub v: f64,
    /// Some part of the agent is in the zone.
    pub inside: bool,
    /// The agent's rear has left the zone.
    pub passed: bool,
    /// It cannot stop comfortably before the zone any more.
    pub committed: bool,
    /// It holds at a stop point before the zone.
    pub blocked: bool,
    /// Earliest plausible arrival of its front at the zone, s from now.
    pub t_arr: f64,
    /// Time until its rear leaves the zone if it goes now (accelerating as it can), s.
    pub t_clear: f64,
    /// A late estimate of the same (gentle acceleration, a margin), s.
    pub t_clear_late: f64,
}

/// Kinematic inputs of [`ZoneView::new`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct Motion {
    /// Route coordinate of the agent's centre.
    pub s: f64,
    pub length: f64,
    pub v: f64,
    pub a_max: f64,
    /// Speed it would cross the zone at (desired speed, capped by curvature).
    pub v_cross: f64,
    /// Deceleration beyond which it would rather go than stop.
    pub b_commit: f64,
    /// Delay before moving off from standstill.
    pub reaction: f64,
    /// The stop point it currently holds at (route coordinate of its front), or infinity.
    pub stop_s: f64,
}

impl ZoneView {
    pub fn new(entry: f64, exit: f64, m: &Motion) -> Self {
        let front = m.s + 0.5 * m.length;
        let rear = m.s - 0.5 * m.length;
        let passed = rear > exit;
        let inside = !passed && front >= entry;
        let blocked = !inside && !passed && m.stop_s <= entry + 0.01;
        // A stop point inside or just past the zone keeps its rear from clearing it.
        let held = m.stop_s - m.length < exit;
        let committed = !inside && !passed && !blocked && front + braking_distance(m.v, m.b_commit) > entry - 0.5;
        let delay = if m.v < 0.1 { m.reaction } else { 0.0 };
        let t_arr = if inside || passed {
            0.0
        } else if blocked {
            f64::INFINITY
        } else {
            delay + time_to_cover(entry - front, m.v, m.a_max, m.v_cross)
        };
        let (t_clear, t_clear_late) = if passed {
            (0.0, 0.0)
        } else if blocked || held {
            (f64::INFINITY, f64::INFINITY)
        } else {
            let d = exit - rear;
            (
                delay + time_to_cover(d, m.v, m.a_max, m.v_cross),
                delay + time_to_cover(d, m.v, 0.6 * m.a_max, m.v_cross) + 0.5,
            )
        };
        ZoneView { entry, exit, front, v: m.v, inside, passed, committed, blocked, t_arr, t_clear, t_clear_late }
    }

    /// How far through the zone the front is (for two agents both inside).
    fn progress(&self) -> f64 {
        (self.front - self.entry) / (self.exit - self.entry).max(0.1)
    }
}

/// One side of a pairwise right-of-way decision.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Party {
    pub uid: u32,
    pub pedestrian: bool,
    pub view: ZoneView,
    /// Movement rank by the rules (higher goes first).
    pub rank: i32,
    /// First-come-first-served key: when it stopped at its stop sign, else its expected
    /// arrival time (absolute seconds; smaller goes first).
    pub fcfs: f64,
    /// Time it wants beyond its own clearing time before a priority agent arrives, s.
    pub gap_accept: f64,
    /// It decided earlier to go through this zone (and has not given way there since).
    pub claimed: bool,
}

/// Whether `a` goes before `b` at their common zone. Antisymmetric for distinct agents.
pub(crate) fn goes_first(a: &Party, b: &Party) -> bool {
    let (va, vb) = (&a.view, &b.view);
    if va.inside != vb.inside {
        return va.inside;
    }
    if va.inside {
        let (pa, pb) = (va.progress(), vb.progress());
        if pa != pb {
            return pa > pb;
        }
        return a.uid < b.uid;
    }
    if va.committed != vb.committed {
        return va.committed;
    }
    if a.claimed != b.claimed {
        return a.claimed;
    }
    if a.pedestrian != b.pedestrian {
        let (veh, ped) = if a.pedestrian { (b, a) } else { (a, b) };
        let vehicle_first = pedestrians::vehicle_goes_first(&veh.view, ped.gap_accept);
        return vehicle_first != a.pedestrian;
    }
    if a.rank != b.rank {
        return a.rank > b.rank;
    }
    if a.fcfs != b.fcfs {
        return a.fcfs < b.fcfs;
    }
    a.uid < b.uid
}

/// What `me` does about `other` at their common zone.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Verdict {
    /// The other agent does not matter here (held before the zone, past it, or `me` is inside).
    Unconcerned,
    /// `me` has the right of way.
    GoFirst,
    /// `me` enters ahead of an agent with the right of way, in a gap it accepts.
    AcceptGap,
    /// The other agent will be through before `me` gets there.
    GoAfter,
    /// `me` must stop short of the zone.
    Yield,
}

/// The verdict for `me` about `other` (see the module docs).
pub(crate) fn verdict(me: &Party, other: &Party) -> Verdict {
    let (vm, vo) = (&me.view, &other.view);
    if vo.blocked || vo.passed || (vm.inside && !vo.inside) {
        return Verdict::Unconcerned;
    }
    if goes_first(me, other) {
        return Verdict::GoFirst;
    }
    if vm.inside {
        // Both in the zone and the other one is further through: stop where we are.
        return Verdict::Yield;
    }
    // Accept the gap ahead of the other agent, if it can still stop should it have to.
    if !vo.inside && !vo.committed && vm.t_clear + me.gap_accept <= vo.t_arr {
        return Verdict::AcceptGap;
    }
    // (Not behind an agent standing in the zone: it may stand there longer than it looks.)
    if vo.t_clear_late + 0.3 <= vm.t_arr && !(vo.inside && vo.v < 0.5) {
        return Verdict::GoAfter;
    }
    Verdict::Yield
}

#[cfg(test)]
mod tests {
    use super::*;

    fn must_yield(me: &Party, other: &Party) -> bool {
        verdict(me, other) == Verdict::Yield
    }

    fn motion(s: f64, v: f64) -> Motion {
        Motion { s, length: 4.5, v, a_max: 1.5, v_cross: 10.0, b_commit: 3.5, reaction: 0.5, stop_s: f64::INFINITY }
    }

    fn party(uid: u32, view: ZoneView, rank: i32, fcfs: f64) -> Party {
        Party { uid, pedestrian: false, view, rank, fcfs, gap_accept: 1.5, claimed: false }
    }

    #[test]
    fn exactly_one_of_two_goes_first() {
        let cases = [(0.0, 10.0, 5.0, 8.0), (30.0, 0.0, 28.0, 0.0), (45.0, 3.0, 0.0, 12.0)];
        for (sa, va, sb, vb) in cases {
            for (ra, rb) in [(1, 2), (2, 2), (2, 1)] {
                let a = party(1, ZoneView::new(50.0, 56.0, &motion(sa, va)), ra, 3.0);
                let b = party(2, ZoneView::new(40.0, 46.0, &motion(sb, vb)), rb, 3.0);
                assert_ne!(goes_first(&a, &b), goes_first(&b, &a), "{sa} {va} {sb} {vb} {ra} {rb}");
            }
        }
    }

    #[test]
    fn lower_rank_yields_unless_the_gap_is_large() {
        // A permissive left turner waiting at the zone; oncoming traffic with priority.
        let left = |v| party(1, ZoneView::new(20.0, 28.0, &motion(16.0, v)), 1, 10.0);
        let near = party(2, ZoneView::new(40.0, 47.0, &motion(20.0, 12.0)), 2, 11.0);
        let far = party(3, ZoneView::new(40.0, 47.0, &motion(-60.0, 12.0)), 2, 19.0);
        assert!(must_yield(&left(0.0), &near));
        assert!(!must_yield(&near, &left(0.0)));
        assert!(!must_yield(&left(0.0), &far), "a 8 s gap is acceptable");
        // Blocked priority traffic (held at a red light) does not count.
        let mut held = motion(20.0, 0.0);
        held.stop_s = 30.0;
        let blocked = party(4, ZoneView::new(40.0, 47.0, &held), 2, 11.0);
        assert!(blocked.view.blocked);
        assert!(!must_yield(&left(0.0), &blocked));
    }

    #[test]
    fn an_agent_inside_the_zone_goes_first() {
        let inside = party(1, ZoneView::new(20.0, 28.0, &motion(22.0, 2.0)), 0, 50.0);
        let coming = party(2, ZoneView::new(40.0, 47.0, &motion(10.0, 12.0)), 3, 1.0);
        assert!(inside.view.inside);
        assert!(must_yield(&coming, &inside));
        assert!(!must_yield(&inside, &coming));
    }

    #[test]
    fn a_claim_beats_the_rules() {
        let released = party(1, ZoneView::new(20.0, 28.0, &motion(16.0, 0.0)), 2, 1.0);
        let mut going = party(2, ZoneView::new(40.0, 47.0, &motion(25.0, 5.0)), 0, 9.0);
        assert!(must_yield(&going, &released));
        going.claimed = true;
        assert!(must_yield(&released, &going));
        assert!(!must_yield(&going, &released));
    }

    #[test]
    fn first_come_first_served_at_equal_rank() {
        let a = party(7, ZoneView::new(2.0, 9.0, &motion(-1.8, 0.0)), 0, 3.0);
        let b = party(3, ZoneView::new(2.0, 9.0, &motion(-1.8, 0.0)), 0, 4.5);
        assert!(goes_first(&a, &b));
        assert!(must_yield(&b, &a));
    }
}
