//! The traffic signal plan of the signalised intersection: a fixed-time cycle over two axes
//! (north–south and east–west). Each axis optionally starts with a protected left-turn phase
//! (green arrow, then amber arrow) and then gives a green ball to through, right and
//! (permissive) left movements, followed by amber and an all-red clearance. Pedestrians crossing
//! parallel to an axis walk during the first part of its green.
//!
//! The phase durations and the offset into the cycle are drawn per scene, so that some scenes
//! see the signals change within their future and others do not.

use super::rng::SceneRng;
use scene::SignalState;

/// Axis of the north–south approaches (arms 0 and 2).
pub(crate) const AXIS_NS: usize = 0;
/// Axis of the east–west approaches (arms 1 and 3).
pub(crate) const AXIS_EW: usize = 1;

/// One phase: its end time in the cycle, the state of the left and through lanes of each axis,
/// and whether pedestrians parallel to each axis may start to cross.
#[derive(Clone, Copy, Debug)]
struct Phase {
    end: f64,
    left: [SignalState; 2],
    through: [SignalState; 2],
    walk: [bool; 2],
}

/// A fixed-time signal plan with a per-scene offset.
#[derive(Clone, Debug)]
pub(crate) struct SignalPlan {
    phases: Vec<Phase>,
    cycle: f64,
    offset: f64,
    /// Whether each axis has a protected left-turn phase.
    pub protected: [bool; 2],
}

impl SignalPlan {
    /// Draws durations, protected phases and an offset.
    pub fn random(rng: &mut SceneRng) -> Self {
        let protected = [rng.chance(0.6), rng.chance(0.6)];
        let mut phases = Vec::new();
        let mut t = 0.0;
        for axis in [AXIS_NS, AXIS_EW] {
            let other = 1 - axis;
            let mut push = |dur: f64, left: SignalState, through: SignalState, walk: bool| {
                t += dur;
                let mut p =
                    Phase { end: t, left: [SignalState::Stop; 2], through: [SignalState::Stop; 2], walk: [false; 2] };
                p.left[axis] = left;
                p.through[axis] = through;
                p.walk[axis] = walk;
                p.left[other] = SignalState::Stop;
                p.through[other] = SignalState::Stop;
                phases.push(p);
            };
            if protected[axis] {
                push(rng.uniform(5.0, 9.0), SignalState::ArrowGo, SignalState::Stop, false);
                push(3.0, SignalState::ArrowCaution, SignalState::Stop, false);
            }
            push(rng.uniform(8.0, 14.0), SignalState::Go, SignalState::Go, true);
            push(rng.uniform(4.0, 7.0), SignalState::Go, SignalState::Go, false);
            let amber = rng.uniform(3.0, 4.0);
            push(amber, SignalState::Caution, SignalState::Caution, false);
            push(rng.uniform(1.0, 2.0), SignalState::Stop, SignalState::Stop, false);
        }
        let cycle = t;
        let offset = rng.uniform(0.0, cycle);
        SignalPlan { phases, cycle, offset, protected }
    }

    fn phase(&self, t: f64) -> &Phase {
        let u = (t + self.offset).rem_euclid(self.cycle);
        let k = self.phases.partition_point(|p| p.end <= u).min(self.phases.len() - 1);
        &self.phases[k]
    }

    /// State of the left-turn (`left`) or through lanes of `axis` at scene time `t` seconds.
    pub fn state(&self, t: f64, axis: usize, left: bool) -> SignalState {
        let p = self.phase(t);
        if left { p.left[axis] } else { p.through[axis] }
    }

    /// Whether pedestrians crossing parallel to `axis` may start at time `t`.
    pub fn walk(&self, t: f64, axis: usize) -> bool {
        self.phase(t).walk[axis]
    }

    /// Cycle length, seconds.
    pub fn cycle(&self) -> f64 {
        self.cycle
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_never_both_go_and_cycle_is_complete() {
        for seed in 0..50 {
            let mut rng = SceneRng::new(seed, 9, 0, 0);
            let plan = SignalPlan::random(&mut rng);
            let mut seen_go = [false; 2];
            let mut seen_caution = false;
            let mut t = 0.0;
            while t < plan.cycle() {
                let ns = plan.state(t, AXIS_NS, false);
                let ew = plan.state(t, AXIS_EW, false);
                assert!(ns == SignalState::Stop || ew == SignalState::Stop, "conflicting greens at {t}");
                let red = |axis| plan.state(t, axis, true).is_stop() && plan.state(t, axis, false).is_stop();
                assert!(red(AXIS_NS) || red(AXIS_EW), "both axes have a movement at {t}");
                for axis in [AXIS_NS, AXIS_EW] {
                    if plan.state(t, axis, false) == SignalState::Go {
                        seen_go[axis] = true;
                    }
                    if plan.walk(t, axis) {
                        assert_eq!(plan.state(t, axis, false), SignalState::Go);
                    }
                }
                seen_caution |= ns == SignalState::Caution;
                t += 0.1;
            }
            assert!(seen_go[0] && seen_go[1] && seen_caution);
            // Protected axes show the arrow sometime in the cycle.
            for axis in [AXIS_NS, AXIS_EW] {
                let arrow = (0..(plan.cycle() * 10.0) as usize)
                    .any(|k| plan.state(k as f64 * 0.1, axis, true) == SignalState::ArrowGo);
                assert_eq!(arrow, plan.protected[axis]);
            }
        }
    }
}
