//! How an agent reacts to the control at its next stop line: signals (stop on red, on amber
//! stop if it can, the decision latched until green), stop signs (a full stop and a short dwell
//! before right of way decides), and yield signs (approach slowly).

use super::driver::DriverParams;
use super::idm::{B_MAX, STOP_GAP};
use scene::SignalState;

/// Whether the agent stops for the signal, and the amber decision to remember (`Some(true)` =
/// stop, `Some(false)` = go; `None` when the signal is not amber).
/// `dist` is from the agent's front to the stop line; `latched` the decision taken earlier in
/// this amber, if any.
pub(crate) fn at_signal(
    state: SignalState,
    v: f64,
    dist: f64,
    p: &DriverParams,
    latched: Option<bool>,
) -> (bool, Option<bool>) {
    let room = (dist - STOP_GAP).max(0.01);
    let needed = v * v / (2.0 * room);
    match state {
        SignalState::Go | SignalState::ArrowGo | SignalState::FlashingCaution => (false, None),
        SignalState::Caution | SignalState::ArrowCaution => {
            // Cautious drivers stop even when it takes firm braking; aggressive ones go.
            let stop = latched.unwrap_or(v < 2.0 || needed <= p.b_comf * (1.5 - 0.8 * p.aggressiveness));
            (stop, Some(stop))
        }
        SignalState::Stop | SignalState::ArrowStop | SignalState::FlashingStop | SignalState::Unknown => {
            // Someone who decided to go on amber keeps going; otherwise stop if at all possible.
            let stop = match latched {
                Some(false) => false,
                _ => v < 2.0 || needed <= B_MAX - 1.0,
            };
            (stop, latched)
        }
    }
}

/// Progress of a full stop at a stop sign: the dwell time so far after this step, and whether
/// the stop is complete. The agent must be nearly at rest within 3 m of the line.
pub(crate) fn at_stop_sign(v: f64, dist: f64, dwell: f64, dt: f64, p: &DriverParams) -> (f64, bool) {
    if dist < 3.0 && v < 0.3 {
        let d = dwell + dt;
        (d, d >= p.stop_dwell)
    } else {
        (0.0, false)
    }
}

/// Speed at which a yield-controlled approach is taken at the line, m/s.
const YIELD_SPEED: f64 = 4.0;

/// Acceleration approaching a yield line `dist` metres ahead: down to a walking-pace approach.
pub(crate) fn yield_accel(v: f64, dist: f64) -> f64 {
    super::idm::speed_limit_accel(v, YIELD_SPEED, dist)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(aggressiveness: f64) -> DriverParams {
        DriverParams { v_des: 13.0, aggressiveness, ..DriverParams::typical() }
    }

    #[test]
    fn amber_stops_if_it_can_and_remembers() {
        let p = params(0.5);
        // Far from the line: stop; right at it: go.
        assert_eq!(at_signal(SignalState::Caution, 12.0, 60.0, &p, None), (true, Some(true)));
        assert_eq!(at_signal(SignalState::Caution, 12.0, 8.0, &p, None), (false, Some(false)));
        // The decision holds for the rest of the amber and into red.
        assert_eq!(at_signal(SignalState::Caution, 12.0, 60.0, &p, Some(false)), (false, Some(false)));
        assert_eq!(at_signal(SignalState::Stop, 12.0, 4.0, &p, Some(false)), (false, Some(false)));
        // Aggressive drivers go where cautious ones stop.
        assert!(at_signal(SignalState::Caution, 12.0, 28.0, &params(0.0), None).0);
        assert!(!at_signal(SignalState::Caution, 12.0, 28.0, &params(1.0), None).0);
    }

    #[test]
    fn red_means_stop_and_green_means_go() {
        let p = params(0.5);
        assert!(at_signal(SignalState::Stop, 10.0, 30.0, &p, None).0);
        assert!(at_signal(SignalState::ArrowStop, 0.0, 0.6, &p, None).0);
        assert!(!at_signal(SignalState::Go, 10.0, 30.0, &p, Some(true)).0);
        assert_eq!(at_signal(SignalState::ArrowGo, 10.0, 30.0, &p, Some(true)).1, None);
    }

    #[test]
    fn stop_sign_needs_a_full_stop_near_the_line() {
        let p = params(0.5);
        assert_eq!(at_stop_sign(3.0, 1.0, 0.0, 0.1, &p), (0.0, false));
        assert_eq!(at_stop_sign(0.1, 6.0, 0.3, 0.1, &p), (0.0, false));
        let (d, done) = at_stop_sign(0.1, 1.0, 0.3, 0.1, &p);
        assert!((d - 0.4).abs() < 1e-12 && !done);
        assert!(at_stop_sign(0.0, 1.0, 0.45, 0.1, &p).1);
    }
}
