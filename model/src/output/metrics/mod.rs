//! Waymo-faithful motion-prediction metrics on host-side [`Forecast`](crate::output::forecast::Forecast)s:
//! per agent minADE, minFDE, miss rate (speed-scaled lateral/longitudinal thresholds, or
//! Argoverse's 2 m) and mAP over the trajectory-type buckets; per scene minSADE, minSFDE and SMR
//! of joint futures, over all scored agents and over the interacting pair; at horizons in
//! seconds; per agent kind, pooled over kinds and averaged over kinds. [`MetricsAccumulator`]
//! sums them over scenes into a [`MetricsReport`].
//!
//! Checked against WOMD's `motion_metrics.cc` and `motion_metrics_utils.cc`
//! (waymo-open-dataset); Waymo's names are given where a constant comes from there.
//!
//! # Per agent ([`agent_metrics`])
//! - Displacement is the 2D distance (x, y). Only valid ground-truth steps count.
//! - **minADE** at horizon `h`: the minimum over futures of the mean displacement over the valid
//!   steps `1..=h` after the current one (an agent with none is not counted). **minFDE**: the
//!   minimum displacement at step `h`, for agents valid at `h` (others are not counted there).
//! - **Miss** (Waymo, [`MissCriterion::Waymo`]): at step `h` no future has both its longitudinal
//!   and its lateral error, measured in the ground truth's heading frame at `h`, within the
//!   thresholds. Waymo's `step_configurations` at 3, 5, 8 s are (lateral, longitudinal) =
//!   (1.0, 2.0), (1.8, 3.6), (3.0, 6.0) m ([`base_thresholds`]), scaled by the speed at the
//!   current step ([`speed_scale`]): `speed_scale_lower` 0.5 below `speed_lower_bound` 1.4 m/s,
//!   `speed_scale_upper` 1.0 above `speed_upper_bound` 11 m/s, linear between. Between those
//!   horizons the thresholds are interpolated linearly, below 3 s scaled in proportion to the
//!   horizon, past 8 s held (our extension for other timings). **MR** is the fraction of the
//!   agents valid at `h` that miss. Miss (distance, [`MissCriterion::Distance`]): the final
//!   displacement of every future exceeds a radius.
//! - **mAP**: each agent is put in a trajectory-type bucket by its ground truth
//!   ([`TrajectoryType::classify`], Waymo's `ClassifyTrack`): from the state at the *current*
//!   step (none when it is invalid) to the last valid state of the whole future (the same bucket
//!   at every horizon). With `dx`, `dy` the displacement in the start heading's frame and the
//!   heading change wrapped to `(-π, π]`: stationary when the larger of the two speeds is below
//!   `kMaxSpeedForStationary` 2.0 m/s and the displacement below
//!   `kMaxDisplacementForStationary` 3.0 m; else, with |heading change| below
//!   `kMaxAbsHeadingDiffForStraight` π/6, straight when `|dy|` is below
//!   `kMaxLateralDisplacementForStraight` 2.5 m, straight-right (`dy < 0`) or straight-left
//!   otherwise; else a right turn when `dy < 0` (a right U-turn when `dx` is below
//!   `kMinLongitudinalDisplacementForUTurn` 0.0 m), otherwise a left turn (a left U-turn when
//!   `dx < 0`). As in Waymo, the turn side follows the lateral displacement, not the heading's
//!   sign, and right U-turns are binned with right turns ([`TrajectoryType::map_bucket`]), so
//!   there are 7 buckets. In a bucket every future of an agent valid at `h` is a detection with
//!   its score; the highest-scored future that is not a miss is a true positive, every other
//!   future a false positive; each such agent is one positive. AP
//!   ([`average_precision()`]) is the area under the precision/recall curve made monotone
//!   (precision at recall `r` is the best at any recall ≥ `r`), detections taken by descending
//!   score with **false positives first among equal scores** (Waymo's pessimistic
//!   `SortSamples`). mAP is the mean of AP over the non-empty buckets.
//!
//! # Rows per kind ([`MarginalRow::kind`])
//! One row per agent kind present (`"vehicle"`, `"pedestrian"`, `"cyclist"`, `"other"`), and
//! two over all kinds:
//! - [`POOLED`] (`"all"`): every scored agent counts once whatever its kind (minADE, minFDE, MR
//!   are means over agents; mAP pools the detections of every kind in the buckets). Waymo's
//!   `AccumulateAcrossTypes`.
//! - [`TYPE_MEAN`] (`"type-mean"`): each metric is the unweighted mean over the kinds present of
//!   that kind's figure (the kinds whose figure exists); `agents` is their sum. The challenge's
//!   figure, which Waymo computes per object type and averages over the types.
//!
//! # Per scene, joint futures only ([`scene_metrics`], [`pair_metrics`])
//! **minSADE** is the minimum over the joint futures of the mean over agents of their ADE,
//! **minSFDE** likewise with the FDE, and a scene is a miss (**SMR**) unless one joint future is
//! a hit for every agent.
//! - [`MetricsReport::joint`] (**all agents**, up to 8 scored agents of a scene): an agent without
//!   a valid step up to the horizon (or at it, for minSFDE and SMR) is left out of the mean and of
//!   the miss.
//! - [`MetricsReport::joint_pair`] (**interacting pair**, `Scene::interacting_pair`, WOMD's
//!   `objects_of_interest`), as Waymo's interactive metrics score it: only scenes whose pair are
//!   both scored, and, as in Waymo, a scene counts for a metric only when *both* agents have the
//!   ground truth it needs (a valid step up to the horizon for minSADE, a valid step at the
//!   horizon for minSFDE and SMR).

mod average_precision;
mod horizon;
mod report;
mod scoring;
mod trajectory_type;

#[cfg(test)]
mod test_support;

pub use average_precision::average_precision;
pub use horizon::{Horizon, MissCriterion, base_thresholds, speed_scale};
pub use report::{JointRow, MarginalRow, MetricsAccumulator, MetricsReport, OverlapRow, POOLED, TYPE_MEAN};
pub use scoring::{AgentMetrics, SceneMetrics, agent_metrics, pair_forecast, pair_metrics, scene_metrics};
pub use trajectory_type::{
    MAX_ABS_HEADING_DIFF_FOR_STRAIGHT, MAX_DISPLACEMENT_FOR_STATIONARY, MAX_LATERAL_DISPLACEMENT_FOR_STRAIGHT,
    MAX_SPEED_FOR_STATIONARY, MIN_LONGITUDINAL_DISPLACEMENT_FOR_U_TURN, TrajectoryType,
};
