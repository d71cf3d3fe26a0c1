//! Lane changes between parallel lanes: the lateral motion, and the decisions to start one.
//!
//! A changing vehicle moves onto the target lane's route at once (so the target lane's followers
//! see it as their leader from the start) with a lateral offset that goes from the old lane's
//! position to zero along a quintic (zero lateral speed and acceleration at both ends) over a
//! distance that grows with speed. While it still covers part of the old lane it keeps a
//! "shadow" there, so that the old lane's followers keep following it.
//!
//! Merging from a lane that ends is mandatory: the merger needs a gap in the target lane that
//! leaves room ahead and does not make the new follower brake harder than the merger's
//! tolerance, with a time gap to that follower at least its threshold; both thresholds shrink as
//! the end of the lane nears. Discretionary changes follow MOBIL (Kesting, Treiber & Helbing
//! 2007): go if the acceleration gained, plus a keep-right bias (and a courtesy bias to make room
//! for merging traffic), exceeds a driver-specific threshold, and the new follower need not
//! brake hard.

use super::driver::DriverParams;
use super::idm::{follow_accel, free_accel};

/// Lateral offset under which the changing vehicle no longer occupies its old lane, metres.
const SHADOW_OFFSET: f64 = 1.2;

/// A lane change in progress.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LaneChange {
    /// Route the vehicle came from.
    pub from_route: usize,
    /// Position on the old route = position on the new route - `delta`.
    pub delta: f64,
    /// Lateral offset (to the left of the new lane) at the start, metres.
    pub d0: f64,
    /// New-route coordinate where the change started.
    pub s_start: f64,
    /// Distance over which it completes, metres.
    pub length: f64,
}

impl LaneChange {
    fn tau(&self, s: f64) -> f64 {
        ((s - self.s_start) / self.length).clamp(0.0, 1.0)
    }

    /// Lateral offset from the new lane's centre line and its derivative along the lane.
    pub fn offset(&self, s: f64) -> (f64, f64) {
        let t = self.tau(s);
        let (t2, t3) = (t * t, t * t * t);
        let q = 10.0 * t3 - 15.0 * t2 * t2 + 6.0 * t3 * t2;
        let dq = 30.0 * t2 - 60.0 * t3 + 30.0 * t2 * t2;
        let inside = s > self.s_start && s < self.s_start + self.length;
        (self.d0 * (1.0 - q), if inside { -self.d0 * dq / self.length } else { 0.0 })
    }

    pub fn done(&self, s: f64) -> bool {
        s >= self.s_start + self.length
    }

    /// Whether the vehicle still covers part of its old lane.
    pub fn shadow(&self, s: f64) -> bool {
        self.offset(s).0.abs() > SHADOW_OFFSET
    }
}

/// Distance over which a lane change at speed `v` completes, metres.
pub(crate) fn change_length(v: f64) -> f64 {
    (v * 3.2).clamp(15.0, 45.0)
}

/// Shortest acceptable lane change at speed `v`, metres: over a quintic profile of a 3.5 m shift
/// and length `L` the peak lateral acceleration is about 20 v² / L², so `L` = 2.9 v keeps it
/// below 2.5 m/s² (and the lateral jerk below 10 m/s³).
pub(crate) fn min_change_length(v: f64) -> f64 {
    (2.9 * v).max(9.0)
}

/// How far beyond the end of a dropped lane's centre line its taper still gives room, metres.
pub(crate) const TAPER_ROOM: f64 = 10.0;

/// A vehicle next to the changer's position on the target lane.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Neighbour {
    /// Bumper-to-bumper gap, metres (negative when they overlap lengthwise).
    pub gap: f64,
    pub v: f64,
    pub p: DriverParams,
    pub idx: usize,
}

/// The changer's own state.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Changer {
    pub v: f64,
    pub v0: f64,
    pub p: DriverParams,
}

/// Whether a merger accepts the gap between `lead` and `lag`; `urgency` runs from 0 where the
/// merge may start to 1 at the end of the lane.
pub(crate) fn accept_merge(me: &Changer, lead: Option<&Neighbour>, lag: Option<&Neighbour>, urgency: f64) -> bool {
    let p = &me.p;
    let relax = 1.0 - 0.6 * urgency;
    let lead_ok = lead.is_none_or(|l| {
        l.gap >= (p.min_gap * relax).max(1.0) + 0.3 * me.v * p.headway * relax
            && follow_accel(me.v, me.v0, l.gap, l.v, p) >= -p.b_comf
    });
    let tolerance = 1.0 + 2.0 * p.aggressiveness + 1.5 * urgency;
    let time_gap = (0.4 + 0.5 * p.gap_accept) * relax;
    let lag_ok = lag.is_none_or(|g| {
        g.gap >= 1.5
            && follow_accel(g.v, g.p.v_des, g.gap, me.v, &g.p) >= -tolerance
            && g.gap / g.v.max(1.0) >= time_gap
    });
    lead_ok && lag_ok
}

/// MOBIL: whether a discretionary change is worth it and safe. `a_current` is the changer's
/// acceleration in its lane; `bias` the keep-right and courtesy bias towards the target.
pub(crate) fn mobil(
    me: &Changer,
    a_current: f64,
    lead: Option<&Neighbour>,
    lag: Option<&Neighbour>,
    bias: f64,
) -> bool {
    let p = &me.p;
    let a_new = lead.map_or_else(|| free_accel(me.v, me.v0, p), |l| follow_accel(me.v, me.v0, l.gap, l.v, p));
    let safe_lead = lead.is_none_or(|l| l.gap > p.min_gap.max(2.0));
    let safe_lag = lag.is_none_or(|g| g.gap > 2.0 && follow_accel(g.v, g.p.v_des, g.gap, me.v, &g.p) > -2.0);
    let threshold = 0.2 + 0.35 * (1.0 - p.aggressiveness);
    safe_lead && safe_lag && a_new - a_current + bias > threshold
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(aggressiveness: f64) -> DriverParams {
        DriverParams { v_des: 15.0, headway: 1.4, gap_accept: 1.8, aggressiveness, ..DriverParams::typical() }
    }

    #[test]
    fn lateral_profile_is_smooth_and_complete() {
        let lc = LaneChange { from_route: 0, delta: 0.0, d0: -3.5, s_start: 10.0, length: 30.0 };
        assert_eq!(lc.offset(5.0), (-3.5, 0.0));
        assert_eq!(lc.offset(40.0).0, 0.0);
        assert!((lc.offset(25.0).0 + 1.75).abs() < 1e-12);
        assert!(lc.offset(25.0).1 > 0.0);
        assert!(lc.shadow(12.0) && !lc.shadow(35.0));
        assert!(lc.done(40.0) && !lc.done(39.9));
        // Offsets sampled along the change never jump.
        let mut prev = lc.offset(10.0).0;
        for k in 1..=300 {
            let d = lc.offset(10.0 + k as f64 * 0.1).0;
            assert!((d - prev).abs() < 0.03);
            prev = d;
        }
    }

    #[test]
    fn merge_needs_a_gap_that_shrinks_with_urgency() {
        let me = Changer { v: 12.0, v0: 15.0, p: params(0.3) };
        let n = |gap: f64, v: f64| Neighbour { gap, v, p: params(0.5), idx: 0 };
        assert!(accept_merge(&me, None, None, 0.0));
        assert!(accept_merge(&me, Some(&n(40.0, 14.0)), Some(&n(35.0, 13.0)), 0.0));
        assert!(!accept_merge(&me, Some(&n(40.0, 14.0)), Some(&n(4.0, 14.0)), 0.0));
        // A tight gap behind a slow follower: refused early, taken at the end of the lane.
        let lag = n(7.0, 6.0);
        assert!(!accept_merge(&Changer { v: 5.0, ..me }, None, Some(&lag), 0.0));
        assert!(accept_merge(&Changer { v: 5.0, ..me }, None, Some(&lag), 1.0));
    }

    #[test]
    fn mobil_passes_slow_leaders_only_when_safe() {
        let me = Changer { v: 12.0, v0: 15.0, p: params(0.5) };
        let n = |gap: f64, v: f64| Neighbour { gap, v, p: params(0.5), idx: 0 };
        let stuck = follow_accel(12.0, 15.0, 15.0, 6.0, &me.p);
        assert!(mobil(&me, stuck, None, Some(&n(30.0, 12.0)), -0.1));
        assert!(!mobil(&me, stuck, None, Some(&n(3.0, 14.0)), -0.1));
        assert!(!mobil(&me, free_accel(12.0, 15.0, &me.p), None, None, -0.1));
    }
}
