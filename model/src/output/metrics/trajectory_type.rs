//! WOMD's trajectory types, the buckets of the mAP metric: Waymo's `ClassifyTrack`
//! (`motion_metrics_utils.cc`) with its thresholds.

use crate::output::forecast::AgentTruth;
use scene::angle::difference;
use serde::Serialize;
use std::f32::consts::PI;

/// Waymo's `kMaxSpeedForStationary` (m/s): both end speeds below it, and …
pub const MAX_SPEED_FOR_STATIONARY: f32 = 2.0;
/// … the displacement below Waymo's `kMaxDisplacementForStationary` (m): stationary.
pub const MAX_DISPLACEMENT_FOR_STATIONARY: f32 = 3.0;
/// Waymo's `kMaxLateralDisplacementForStraight` (m): straight below it, straight-left/right at or
/// above it.
pub const MAX_LATERAL_DISPLACEMENT_FOR_STRAIGHT: f32 = 2.5;
/// Waymo's `kMinLongitudinalDisplacementForUTurn` (m): a turn ending behind it is a U-turn.
pub const MIN_LONGITUDINAL_DISPLACEMENT_FOR_U_TURN: f32 = 0.0;
/// Waymo's `kMaxAbsHeadingDiffForStraight` (rad): a heading change below it is a straight type.
pub const MAX_ABS_HEADING_DIFF_FOR_STRAIGHT: f32 = PI / 6.0;

/// WOMD's trajectory-type buckets of the mAP metric.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrajectoryType {
    Stationary,
    Straight,
    StraightLeft,
    StraightRight,
    LeftUTurn,
    LeftTurn,
    RightUTurn,
    RightTurn,
}

impl TrajectoryType {
    /// Waymo's `ClassifyTrack`: from the state at the current step (`None` when it is invalid) to
    /// the last valid state of the whole future (`None` without one). With `dx`, `dy` the
    /// displacement in the start heading's frame: stationary when both speeds are below
    /// [`MAX_SPEED_FOR_STATIONARY`] and the displacement below
    /// [`MAX_DISPLACEMENT_FOR_STATIONARY`]; else, with a heading change below
    /// [`MAX_ABS_HEADING_DIFF_FOR_STRAIGHT`], straight within
    /// [`MAX_LATERAL_DISPLACEMENT_FOR_STRAIGHT`] of lateral displacement, straight-right
    /// (`dy < 0`) or straight-left beyond; else right (`dy < 0`) or left by the lateral
    /// displacement, a U-turn when `dx` is below [`MIN_LONGITUDINAL_DISPLACEMENT_FOR_U_TURN`].
    pub fn classify(truth: &AgentTruth) -> Option<TrajectoryType> {
        let (start, start_heading, start_speed) = truth.current?;
        let last = (0..truth.valid.len().min(truth.positions.len())).rev().find(|&t| truth.valid[t])?;
        let (end, end_heading, end_speed) = (truth.positions[last], truth.headings[last], truth.speeds[last]);
        let (x_delta, y_delta) = (end[0] - start[0], end[1] - start[1]);
        let (s, c) = start_heading.sin_cos();
        let (dx, dy) = (c * x_delta + s * y_delta, -s * x_delta + c * y_delta);
        let heading_diff = difference(end_heading, start_heading);
        if start_speed.max(end_speed) < MAX_SPEED_FOR_STATIONARY
            && x_delta.hypot(y_delta) < MAX_DISPLACEMENT_FOR_STATIONARY
        {
            return Some(TrajectoryType::Stationary);
        }
        if heading_diff.abs() < MAX_ABS_HEADING_DIFF_FOR_STRAIGHT {
            return Some(if dy.abs() < MAX_LATERAL_DISPLACEMENT_FOR_STRAIGHT {
                TrajectoryType::Straight
            } else if dy < 0.0 {
                TrajectoryType::StraightRight
            } else {
                TrajectoryType::StraightLeft
            });
        }
        let u_turn = dx < MIN_LONGITUDINAL_DISPLACEMENT_FOR_U_TURN;
        Some(match (dy < 0.0, u_turn) {
            (true, true) => TrajectoryType::RightUTurn,
            (true, false) => TrajectoryType::RightTurn,
            (false, true) => TrajectoryType::LeftUTurn,
            (false, false) => TrajectoryType::LeftTurn,
        })
    }

    /// The mAP bucket of this type: Waymo bins right U-turns with right turns
    /// (`ComputeMeanAveragePrecision`), every other type is its own bucket.
    pub fn map_bucket(self) -> TrajectoryType {
        match self {
            TrajectoryType::RightUTurn => TrajectoryType::RightTurn,
            other => other,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::metrics::test_support::straight;

    /// [`straight`] at 10 m/s over 80 steps, its last state moved to `end` with `heading`.
    fn ending(end: [f32; 2], heading: f32) -> AgentTruth {
        let mut t = straight(0, 10.0, 80);
        t.positions[79] = [end[0], end[1], 0.0];
        t.headings[79] = heading;
        t
    }

    #[test]
    fn straight_types_at_waymos_lateral_threshold() {
        assert_eq!(TrajectoryType::classify(&ending([80.0, 0.0], 0.0)), Some(TrajectoryType::Straight));
        // kMaxLateralDisplacementForStraight = 2.5 m (it was 5 m here before).
        assert_eq!(TrajectoryType::classify(&ending([80.0, 2.4], 0.0)), Some(TrajectoryType::Straight));
        assert_eq!(TrajectoryType::classify(&ending([80.0, 2.6], 0.0)), Some(TrajectoryType::StraightLeft));
        assert_eq!(TrajectoryType::classify(&ending([80.0, -2.6], 0.0)), Some(TrajectoryType::StraightRight));
        // A heading change just below π/6 is still straight, just above it a turn.
        assert_eq!(TrajectoryType::classify(&ending([80.0, 1.0], PI / 6.0 - 0.01)), Some(TrajectoryType::Straight));
        assert_eq!(TrajectoryType::classify(&ending([80.0, 1.0], PI / 6.0 + 0.01)), Some(TrajectoryType::LeftTurn));
    }

    #[test]
    fn turns_follow_the_lateral_side_and_u_turns_end_behind_the_start() {
        assert_eq!(TrajectoryType::classify(&ending([20.0, -20.0], -PI / 2.0)), Some(TrajectoryType::RightTurn));
        assert_eq!(TrajectoryType::classify(&ending([10.0, 20.0], PI / 2.0)), Some(TrajectoryType::LeftTurn));
        // kMinLongitudinalDisplacementForUTurn = 0 m (it was −5 m): 0.1 m behind the start is a
        // U-turn, 0.1 m ahead a turn.
        assert_eq!(TrajectoryType::classify(&ending([-0.1, -8.0], -PI + 0.1)), Some(TrajectoryType::RightUTurn));
        assert_eq!(TrajectoryType::classify(&ending([0.1, -8.0], -PI + 0.1)), Some(TrajectoryType::RightTurn));
        assert_eq!(TrajectoryType::classify(&ending([-0.1, 8.0], PI)), Some(TrajectoryType::LeftUTurn));
        // As in Waymo the side is the lateral displacement's, not the heading change's: heading
        // turned left by π/2 but ending 3 m to the right is a right turn.
        assert_eq!(TrajectoryType::classify(&ending([10.0, -3.0], PI / 2.0)), Some(TrajectoryType::RightTurn));
        // The frame is the start heading's: heading +y at the start, ending at −x is to the left.
        let mut north = ending([-20.0, 20.0], PI);
        north.current = Some(([0.0; 3], PI / 2.0, 10.0));
        assert_eq!(TrajectoryType::classify(&north), Some(TrajectoryType::LeftTurn));
    }

    #[test]
    fn stationary_below_waymos_speed_and_displacement() {
        let still = |displacement: f32, speed: f32| {
            let mut t = ending([displacement, 0.0], 0.0);
            t.speeds[79] = speed;
            t.current = Some(([0.0; 3], 0.0, speed));
            TrajectoryType::classify(&t)
        };
        // kMaxDisplacementForStationary = 3 m (it was 5 m), kMaxSpeedForStationary = 2 m/s.
        assert_eq!(still(2.9, 1.9), Some(TrajectoryType::Stationary));
        assert_eq!(still(3.1, 1.9), Some(TrajectoryType::Straight));
        assert_eq!(still(2.9, 2.1), Some(TrajectoryType::Straight));
    }

    #[test]
    fn classified_from_the_current_step_to_the_last_valid_future_state() {
        // The start is the current state, whatever the history was: the truth starts at the
        // origin heading +x and ends 40 m ahead, 20 m to the left heading +y.
        let mut t = ending([40.0, 20.0], PI / 2.0);
        assert_eq!(TrajectoryType::classify(&t), Some(TrajectoryType::LeftTurn));
        // The end is the last valid state of the whole future (not of a horizon): invalid last
        // steps are skipped back to step 69, 70 m ahead on the straight line.
        for v in &mut t.valid[70..] {
            *v = false;
        }
        assert_eq!(TrajectoryType::classify(&t), Some(TrajectoryType::Straight));
        // Not classified without a valid current state, or without a valid future state.
        let mut no_current = t.clone();
        no_current.current = None;
        assert_eq!(TrajectoryType::classify(&no_current), None);
        t.valid = vec![false; 80];
        assert_eq!(TrajectoryType::classify(&t), None);
    }

    #[test]
    fn right_u_turns_share_the_right_turn_bucket() {
        assert_eq!(TrajectoryType::RightUTurn.map_bucket(), TrajectoryType::RightTurn);
        assert_eq!(TrajectoryType::LeftUTurn.map_bucket(), TrajectoryType::LeftUTurn);
        assert_eq!(TrajectoryType::Straight.map_bucket(), TrajectoryType::Straight);
    }
}
