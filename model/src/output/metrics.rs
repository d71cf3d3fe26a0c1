//! Waymo-faithful motion-prediction metrics on host-side [`Forecast`]s: per agent minADE, minFDE,
//! miss rate (speed-scaled lateral/longitudinal thresholds, or Argoverse's 2 m), mAP over the
//! trajectory-type buckets; per scene minSADE, minSFDE and SMR for joint futures; at horizons in
//! seconds; per agent kind. [`MetricsAccumulator`] sums them over scenes into a [`MetricsReport`].
//!
//! # Definitions (WOMD's `motion_metrics`, restated)
//! - Displacement is the 2D distance (x, y). Only valid ground-truth steps count.
//! - minADE at horizon `h`: the minimum over futures of the mean displacement over the valid steps
//!   `1..=h` after the current one. minFDE: the minimum displacement at step `h`, for agents valid
//!   at `h` (others are not counted at that horizon).
//! - Miss (Waymo): at step `h` no future has both its longitudinal and lateral error, measured in
//!   the ground truth's heading frame, within the thresholds. The thresholds at 3, 5, 8 s are
//!   (lateral, longitudinal) = (1.0, 2.0), (1.8, 3.6), (3.0, 6.0) m, scaled by 0.5 below a current
//!   speed of 1.4 m/s, by 1 above 11 m/s and linearly between. Between those horizons they are
//!   interpolated linearly, below 3 s scaled in proportion to the horizon, past 8 s held (our
//!   extension for other timings). Miss (distance): the final displacement exceeds a radius.
//! - mAP: each agent is put in one of 8 trajectory-type buckets by its ground truth
//!   ([`TrajectoryType::classify`]); in a bucket every future is a detection with its score, the
//!   highest-scored future that is not a miss is a true positive and every other future a false
//!   positive; AP is the area under the interpolated precision/recall curve with one positive per
//!   agent; mAP is the mean over non-empty buckets.
//! - Scene level (joint futures only): minSADE is the minimum over futures of the mean over
//!   agents of their ADE, minSFDE likewise with the FDE, and a scene is a miss (SMR) unless one
//!   future is a hit for every agent valid at the horizon.

use crate::output::forecast::{AgentForecast, AgentTruth, Forecast};
use crate::output::overlap::inter_prediction_overlaps;
use scene::AgentKind;
use serde::Serialize;
use std::collections::BTreeMap;
use std::f32::consts::PI;

/// An evaluation horizon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Horizon {
    /// Seconds after the current step.
    pub seconds: f32,
    /// The same in steps (step `steps` after the current one).
    pub steps: usize,
}

impl Horizon {
    /// The horizon `seconds` after the current step at step length `dt`.
    pub fn at(seconds: f32, dt: f32) -> Horizon {
        Horizon { seconds, steps: (seconds / dt).round().max(1.0) as usize }
    }

    /// WOMD's 3, 5 and 8 s at `dt`, keeping those within `future_steps`; if none fit, the last
    /// future step alone.
    pub fn womd(dt: f32, future_steps: usize) -> Vec<Horizon> {
        let h: Vec<Horizon> =
            [3.0, 5.0, 8.0].map(|s| Horizon::at(s, dt)).into_iter().filter(|h| h.steps <= future_steps).collect();
        if h.is_empty() && future_steps > 0 {
            vec![Horizon { seconds: future_steps as f32 * dt, steps: future_steps }]
        } else {
            h
        }
    }

    /// A label such as `"3s"` or `"4.8s"`.
    pub fn label(&self) -> String {
        let rounded = (self.seconds * 10.0).round() / 10.0;
        if rounded.fract() == 0.0 { format!("{}s", rounded as i32) } else { format!("{rounded}s") }
    }
}

/// What counts as a miss.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MissCriterion {
    /// WOMD: speed-scaled lateral/longitudinal thresholds in the ground-truth heading frame.
    Waymo,
    /// Argoverse: final displacement above this many metres (2.0 in the paper's Argoverse table).
    Distance(f32),
}

/// WOMD's (lateral, longitudinal) miss thresholds at `seconds`, before speed scaling.
pub fn base_thresholds(seconds: f32) -> (f32, f32) {
    const TABLE: [(f32, f32, f32); 3] = [(3.0, 1.0, 2.0), (5.0, 1.8, 3.6), (8.0, 3.0, 6.0)];
    if seconds <= TABLE[0].0 {
        let r = seconds / TABLE[0].0;
        return (TABLE[0].1 * r, TABLE[0].2 * r);
    }
    for w in TABLE.windows(2) {
        let (a, b) = (w[0], w[1]);
        if seconds <= b.0 {
            let r = (seconds - a.0) / (b.0 - a.0);
            return (a.1 + r * (b.1 - a.1), a.2 + r * (b.2 - a.2));
        }
    }
    (TABLE[2].1, TABLE[2].2)
}

/// WOMD's speed scale of the miss thresholds.
pub fn speed_scale(speed: f32) -> f32 {
    const LOW: f32 = 1.4;
    const HIGH: f32 = 11.0;
    if speed < LOW {
        0.5
    } else if speed > HIGH {
        1.0
    } else {
        0.5 + 0.5 * (speed - LOW) / (HIGH - LOW)
    }
}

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

fn wrap(angle: f32) -> f32 {
    let a = (angle + PI).rem_euclid(2.0 * PI) - PI;
    if a <= -PI { a + 2.0 * PI } else { a }
}

impl TrajectoryType {
    /// WOMD's classification of a ground truth from its first valid state (history included) to
    /// its last valid state up to `horizon_steps` after the current step: stationary below 2 m/s
    /// at both ends with under 5 m travelled; else straight when the heading changed less than
    /// π/6 (left/right of straight beyond 5 m lateral); else a right turn (a U-turn with more than
    /// 5 m backwards) when it turned right with a rightward offset, otherwise left likewise.
    pub fn classify(truth: &AgentTruth, horizon_steps: usize) -> Option<TrajectoryType> {
        let (start, start_heading, start_speed) = truth.first?;
        let last = (0..horizon_steps.min(truth.valid.len())).rev().find(|&t| truth.valid[t])?;
        let (end, end_heading, end_speed) = (truth.positions[last], truth.headings[last], truth.speeds[last]);
        let (dx, dy) = (end[0] - start[0], end[1] - start[1]);
        let (s, c) = start_heading.sin_cos();
        let (lon, lat) = (c * dx + s * dy, -s * dx + c * dy);
        let heading_diff = wrap(end_heading - start_heading);
        if start_speed.max(end_speed) < 2.0 && dx.hypot(dy) < 5.0 {
            return Some(TrajectoryType::Stationary);
        }
        if heading_diff.abs() < PI / 6.0 {
            return Some(if lat.abs() < 5.0 {
                TrajectoryType::Straight
            } else if lat < 0.0 {
                TrajectoryType::StraightRight
            } else {
                TrajectoryType::StraightLeft
            });
        }
        if heading_diff < -PI / 6.0 && lat < 0.0 {
            return Some(if lon < -5.0 { TrajectoryType::RightUTurn } else { TrajectoryType::RightTurn });
        }
        Some(if lon < -5.0 { TrajectoryType::LeftUTurn } else { TrajectoryType::LeftTurn })
    }
}

/// The metrics of one agent at one horizon.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentMetrics {
    /// `[futures]`: mean displacement over the valid steps up to the horizon; `None` without any.
    pub ade: Option<Vec<f32>>,
    /// `[futures]`: displacement at the horizon; `None` when the ground truth is invalid there.
    pub fde: Option<Vec<f32>>,
    /// `[futures]`: within the miss thresholds at the horizon; `None` when invalid there.
    pub hits: Option<Vec<bool>>,
}

impl AgentMetrics {
    pub fn min_ade(&self) -> Option<f32> {
        self.ade.as_ref().map(|v| v.iter().copied().fold(f32::INFINITY, f32::min))
    }
    pub fn min_fde(&self) -> Option<f32> {
        self.fde.as_ref().map(|v| v.iter().copied().fold(f32::INFINITY, f32::min))
    }
    pub fn miss(&self) -> Option<bool> {
        self.hits.as_ref().map(|h| !h.iter().any(|&x| x))
    }
}

fn displacement(p: [f32; 3], g: [f32; 3]) -> f32 {
    (p[0] - g[0]).hypot(p[1] - g[1])
}

/// Whether `p` is within the miss thresholds of step `t` of `truth`.
fn is_hit(p: [f32; 3], truth: &AgentTruth, t: usize, horizon: Horizon, criterion: MissCriterion) -> bool {
    let g = truth.positions[t];
    match criterion {
        MissCriterion::Distance(radius) => displacement(p, g) <= radius,
        MissCriterion::Waymo => {
            let (dx, dy) = (p[0] - g[0], p[1] - g[1]);
            let (s, c) = truth.headings[t].sin_cos();
            let (lon, lat) = (c * dx + s * dy, -s * dx + c * dy);
            let (lat_th, lon_th) = base_thresholds(horizon.seconds);
            let scale = speed_scale(truth.current_speed);
            lat.abs() <= lat_th * scale && lon.abs() <= lon_th * scale
        }
    }
}

/// The metrics of `forecast` against `truth` at `horizon`.
pub fn agent_metrics(
    forecast: &AgentForecast,
    truth: &AgentTruth,
    horizon: Horizon,
    criterion: MissCriterion,
) -> AgentMetrics {
    let end = horizon.steps.min(truth.valid.len());
    let valid: Vec<usize> = (0..end).filter(|&t| truth.valid[t]).collect();
    let ade = (!valid.is_empty()).then(|| {
        forecast
            .positions
            .iter()
            .map(|future| {
                valid.iter().map(|&t| displacement(future[t], truth.positions[t])).sum::<f32>() / valid.len() as f32
            })
            .collect()
    });
    let at = horizon.steps - 1;
    let final_valid = horizon.steps <= truth.valid.len() && truth.valid[at];
    let fde =
        final_valid.then(|| forecast.positions.iter().map(|f| displacement(f[at], truth.positions[at])).collect());
    let hits =
        final_valid.then(|| forecast.positions.iter().map(|f| is_hit(f[at], truth, at, horizon, criterion)).collect());
    AgentMetrics { ade, fde, hits }
}

/// Scene-level metrics of joint futures at one horizon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneMetrics {
    pub min_sade: f32,
    /// `None` when no agent is valid at the horizon.
    pub min_sfde: Option<f32>,
    pub miss: Option<bool>,
}

/// Scene-level metrics of a joint `forecast`; `None` when it is not joint or no agent has a valid
/// ground-truth step up to the horizon.
pub fn scene_metrics(
    forecast: &Forecast,
    truths: &[AgentTruth],
    horizon: Horizon,
    criterion: MissCriterion,
) -> Option<SceneMetrics> {
    let joint = forecast.joint.as_ref()?;
    let per_agent: Vec<AgentMetrics> = forecast
        .agents
        .iter()
        .filter_map(|a| truths.iter().find(|t| t.agent == a.agent).map(|t| agent_metrics(a, t, horizon, criterion)))
        .collect();
    let mean_over = |values: Vec<&Vec<f32>>, k: usize| values.iter().map(|v| v[k]).sum::<f32>() / values.len() as f32;
    let ades: Vec<&Vec<f32>> = per_agent.iter().filter_map(|m| m.ade.as_ref()).collect();
    if ades.is_empty() {
        return None;
    }
    let min_over = |f: &dyn Fn(usize) -> f32| (0..joint.len()).map(f).fold(f32::INFINITY, f32::min);
    let min_sade = min_over(&|k| mean_over(ades.clone(), k));
    let fdes: Vec<&Vec<f32>> = per_agent.iter().filter_map(|m| m.fde.as_ref()).collect();
    let min_sfde = (!fdes.is_empty()).then(|| min_over(&|k| mean_over(fdes.clone(), k)));
    let hits: Vec<&Vec<bool>> = per_agent.iter().filter_map(|m| m.hits.as_ref()).collect();
    let miss = (!hits.is_empty()).then(|| !(0..joint.len()).any(|k| hits.iter().all(|h| h[k])));
    Some(SceneMetrics { min_sade, min_sfde, miss })
}

/// Interpolated average precision of `detections` (score, true positive) with `positives`
/// ground-truth objects.
pub fn average_precision(detections: &[(f32, bool)], positives: usize) -> f32 {
    if positives == 0 {
        return 0.0;
    }
    let mut sorted = detections.to_vec();
    // Stable: equal scores keep their order of addition (no preference for true positives).
    sorted.sort_by(|a, b| b.0.total_cmp(&a.0));
    let (mut tp, mut fp) = (0usize, 0usize);
    let mut curve: Vec<(f32, f32)> = Vec::with_capacity(sorted.len());
    for (_, hit) in sorted {
        if hit {
            tp += 1
        } else {
            fp += 1
        }
        curve.push((tp as f32 / positives as f32, tp as f32 / (tp + fp) as f32));
    }
    // Interpolate: precision at recall r is the best precision at any recall ≥ r.
    for i in (0..curve.len().saturating_sub(1)).rev() {
        curve[i].1 = curve[i].1.max(curve[i + 1].1);
    }
    let mut ap = 0.0;
    let mut last_recall = 0.0;
    for (recall, precision) in curve {
        ap += (recall - last_recall) * precision;
        last_recall = recall;
    }
    ap
}

#[derive(Debug, Default, Clone)]
struct MarginalSums {
    ade: (f64, usize),
    fde: (f64, usize),
    miss: (usize, usize),
    buckets: BTreeMap<TrajectoryType, (Vec<(f32, bool)>, usize)>,
}

#[derive(Debug, Default, Clone)]
struct JointSums {
    sade: (f64, usize),
    sfde: (f64, usize),
    miss: (usize, usize),
}

/// One row of the marginal table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MarginalRow {
    pub horizon: String,
    /// `"all"` or an agent kind.
    pub kind: String,
    /// Agents counted for minADE.
    pub agents: usize,
    #[serde(rename = "minADE")]
    pub min_ade: Option<f64>,
    #[serde(rename = "minFDE")]
    pub min_fde: Option<f64>,
    #[serde(rename = "MR")]
    pub miss_rate: Option<f64>,
    #[serde(rename = "mAP")]
    pub map: Option<f64>,
}

/// One row of the joint (scene-level) table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointRow {
    pub horizon: String,
    pub scenes: usize,
    #[serde(rename = "minSADE")]
    pub min_sade: Option<f64>,
    #[serde(rename = "minSFDE")]
    pub min_sfde: Option<f64>,
    #[serde(rename = "SMR")]
    pub smr: Option<f64>,
}

/// Inter-prediction overlap over all scenes added.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OverlapRow {
    pub agents: usize,
    pub overlapping: usize,
    #[serde(rename = "overlapRate")]
    pub rate: Option<f64>,
}

/// Everything [`MetricsAccumulator`] summed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MetricsReport {
    pub marginal: Vec<MarginalRow>,
    pub joint: Vec<JointRow>,
    pub overlap: OverlapRow,
}

impl MetricsReport {
    /// The marginal row of `horizon` (a label) and `kind` (`"all"` or a kind).
    pub fn marginal_row(&self, horizon: &str, kind: &str) -> Option<&MarginalRow> {
        self.marginal.iter().find(|r| r.horizon == horizon && r.kind == kind)
    }
    /// The joint row of `horizon`.
    pub fn joint_row(&self, horizon: &str) -> Option<&JointRow> {
        self.joint.iter().find(|r| r.horizon == horizon)
    }
}

/// Sums metrics over scenes.
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    horizons: Vec<Horizon>,
    criterion: MissCriterion,
    /// Keyed by (horizon index, kind or `None` for all).
    marginal: BTreeMap<(usize, Option<AgentKind>), MarginalSums>,
    joint: Vec<JointSums>,
    overlap: (usize, usize),
}

fn mean((sum, n): (f64, usize)) -> Option<f64> {
    (n > 0).then(|| sum / n as f64)
}

impl MetricsAccumulator {
    pub fn new(horizons: Vec<Horizon>, criterion: MissCriterion) -> Self {
        let joint = vec![JointSums::default(); horizons.len()];
        MetricsAccumulator { horizons, criterion, marginal: BTreeMap::new(), joint, overlap: (0, 0) }
    }

    pub fn horizons(&self) -> &[Horizon] {
        &self.horizons
    }

    /// Adds the marginal metrics of every agent of `forecast` (scored by each agent's own
    /// probabilities) whose truth is in `truths`.
    pub fn add_marginal(&mut self, forecast: &Forecast, truths: &[AgentTruth]) {
        for a in &forecast.agents {
            let Some(truth) = truths.iter().find(|t| t.agent == a.agent) else { continue };
            for (hi, &horizon) in self.horizons.iter().enumerate() {
                let m = agent_metrics(a, truth, horizon, self.criterion);
                let bucket = TrajectoryType::classify(truth, horizon.steps);
                for key in [(hi, None), (hi, Some(truth.kind))] {
                    let sums = self.marginal.entry(key).or_default();
                    if let Some(v) = m.min_ade() {
                        sums.ade = (sums.ade.0 + v as f64, sums.ade.1 + 1);
                    }
                    if let Some(v) = m.min_fde() {
                        sums.fde = (sums.fde.0 + v as f64, sums.fde.1 + 1);
                    }
                    if let Some(miss) = m.miss() {
                        sums.miss = (sums.miss.0 + miss as usize, sums.miss.1 + 1);
                    }
                    if let (Some(hits), Some(bucket)) = (&m.hits, bucket) {
                        let (detections, positives) = sums.buckets.entry(bucket).or_default();
                        *positives += 1;
                        let best_hit = (0..hits.len())
                            .filter(|&k| hits[k])
                            .max_by(|&x, &y| a.probabilities[x].total_cmp(&a.probabilities[y]).then(y.cmp(&x)));
                        detections.extend((0..hits.len()).map(|k| (a.probabilities[k], Some(k) == best_hit)));
                    }
                }
            }
        }
    }

    /// Adds the scene-level metrics of a joint `forecast` (ignored when not joint).
    pub fn add_joint(&mut self, forecast: &Forecast, truths: &[AgentTruth]) {
        for (hi, &horizon) in self.horizons.iter().enumerate() {
            if let Some(m) = scene_metrics(forecast, truths, horizon, self.criterion) {
                let sums = &mut self.joint[hi];
                sums.sade = (sums.sade.0 + m.min_sade as f64, sums.sade.1 + 1);
                if let Some(v) = m.min_sfde {
                    sums.sfde = (sums.sfde.0 + v as f64, sums.sfde.1 + 1);
                }
                if let Some(miss) = m.miss {
                    sums.miss = (sums.miss.0 + miss as usize, sums.miss.1 + 1);
                }
            }
        }
    }

    /// Adds the inter-prediction overlap of `forecast`'s best set.
    pub fn add_overlap(&mut self, forecast: &Forecast, truths: &[AgentTruth]) {
        let overlaps = inter_prediction_overlaps(forecast, truths);
        self.overlap.0 += overlaps.len();
        self.overlap.1 += overlaps.iter().filter(|&&o| o).count();
    }

    /// The tables.
    pub fn report(&self) -> MetricsReport {
        let marginal = self
            .marginal
            .iter()
            .map(|(&(hi, kind), s)| {
                let aps: Vec<f32> = s.buckets.values().map(|(d, n)| average_precision(d, *n)).collect();
                MarginalRow {
                    horizon: self.horizons[hi].label(),
                    kind: kind.map_or("all", AgentKind::as_str).to_string(),
                    agents: s.ade.1,
                    min_ade: mean(s.ade),
                    min_fde: mean(s.fde),
                    miss_rate: mean((s.miss.0 as f64, s.miss.1)),
                    map: (!aps.is_empty()).then(|| aps.iter().map(|&x| x as f64).sum::<f64>() / aps.len() as f64),
                }
            })
            .collect();
        let joint = self
            .horizons
            .iter()
            .zip(&self.joint)
            .map(|(h, s)| JointRow {
                horizon: h.label(),
                scenes: s.sade.1,
                min_sade: mean(s.sade),
                min_sfde: mean(s.sfde),
                smr: mean((s.miss.0 as f64, s.miss.1)),
            })
            .collect();
        let (agents, overlapping) = self.overlap;
        MetricsReport {
            marginal,
            joint,
            overlap: OverlapRow { agents, overlapping, rate: (agents > 0).then(|| overlapping as f64 / agents as f64) },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A truth along +x at `speed`, valid at every one of `steps` steps, heading 0.
    fn straight(agent: usize, speed: f32, steps: usize) -> AgentTruth {
        AgentTruth {
            agent,
            kind: AgentKind::Vehicle,
            size: [4.0, 2.0, 1.5],
            positions: (1..=steps).map(|t| [speed * 0.1 * t as f32, 0.0, 0.0]).collect(),
            headings: vec![0.0; steps],
            speeds: vec![speed; steps],
            valid: vec![true; steps],
            current_speed: speed,
            first: Some(([-speed, 0.0, 0.0], 0.0, speed)),
        }
    }

    /// Futures that are the truth shifted by `offsets` (dx, dy) at every step.
    fn shifted(truth: &AgentTruth, offsets: &[(f32, f32)], probs: &[f32]) -> AgentForecast {
        AgentForecast {
            agent: truth.agent,
            positions: offsets
                .iter()
                .map(|&(dx, dy)| truth.positions.iter().map(|p| [p[0] + dx, p[1] + dy, 0.0]).collect())
                .collect(),
            headings: vec![vec![0.0; truth.positions.len()]; offsets.len()],
            scales: vec![vec![[1.0; 2]; truth.positions.len()]; offsets.len()],
            probabilities: probs.to_vec(),
        }
    }

    #[test]
    fn min_ade_and_fde_of_hand_computed_futures() {
        let truth = straight(0, 10.0, 80);
        let f = shifted(&truth, &[(3.0, 4.0), (0.0, 1.0)], &[0.5, 0.5]);
        let m = agent_metrics(&f, &truth, Horizon::at(3.0, 0.1), MissCriterion::Waymo);
        assert_eq!(m.ade, Some(vec![5.0, 1.0]));
        assert_eq!(m.min_fde(), Some(1.0));
        // Invalid steps do not count; an invalid horizon step gives no FDE or miss.
        let mut gaps = truth.clone();
        gaps.valid[29] = false;
        let m = agent_metrics(&f, &gaps, Horizon::at(3.0, 0.1), MissCriterion::Waymo);
        assert_eq!(m.min_ade(), Some(1.0));
        assert_eq!((m.fde.clone(), m.miss()), (None, None));
    }

    #[test]
    fn miss_thresholds_at_their_edges() {
        assert_eq!(base_thresholds(3.0), (1.0, 2.0));
        assert_eq!(base_thresholds(5.0), (1.8, 3.6));
        assert_eq!(base_thresholds(8.0), (3.0, 6.0));
        assert_eq!(speed_scale(1.0), 0.5);
        assert_eq!(speed_scale(11.5), 1.0);
        assert!((speed_scale(6.2) - 0.75).abs() < 1e-6);
        let h = Horizon::at(8.0, 0.1);
        // Fast agent (scale 1): lateral 3.0 is a hit, 3.01 a miss; longitudinal 6.0 / 6.01.
        let fast = straight(0, 12.0, 80);
        let miss = |truth: &AgentTruth, dx: f32, dy: f32| {
            agent_metrics(&shifted(truth, &[(dx, dy)], &[1.0]), truth, h, MissCriterion::Waymo).miss()
        };
        assert_eq!(miss(&fast, 0.0, 3.0), Some(false));
        assert_eq!(miss(&fast, 0.0, 3.01), Some(true));
        assert_eq!(miss(&fast, 6.0, 0.0), Some(false));
        assert_eq!(miss(&fast, 6.01, 0.0), Some(true));
        // Slow agent (scale 0.5): lateral 1.5 is the edge.
        let slow = straight(0, 1.0, 80);
        assert_eq!(miss(&slow, 0.0, 1.49), Some(false));
        assert_eq!(miss(&slow, 0.0, 1.51), Some(true));
        // The thresholds follow the ground-truth heading: along a truth heading +y, an error of
        // 5 m in y is longitudinal (a hit) and in x lateral (a miss).
        let mut north = fast.clone();
        north.headings = vec![PI / 2.0; 80];
        assert_eq!(miss(&north, 0.0, 5.0), Some(false));
        assert_eq!(miss(&north, 5.0, 0.0), Some(true));
        // Argoverse: 2 m radius.
        let f = shifted(&fast, &[(0.0, 2.0)], &[1.0]);
        assert_eq!(agent_metrics(&f, &fast, h, MissCriterion::Distance(2.0)).miss(), Some(false));
        let f = shifted(&fast, &[(0.0, 2.01)], &[1.0]);
        assert_eq!(agent_metrics(&f, &fast, h, MissCriterion::Distance(2.0)).miss(), Some(true));
    }

    #[test]
    fn trajectory_types() {
        let mut t = straight(0, 10.0, 80);
        assert_eq!(TrajectoryType::classify(&t, 80), Some(TrajectoryType::Straight));
        t.positions[79] = [80.0, 6.0, 0.0];
        assert_eq!(TrajectoryType::classify(&t, 80), Some(TrajectoryType::StraightLeft));
        t.positions[79] = [20.0, -20.0, 0.0];
        t.headings[79] = -PI / 2.0;
        assert_eq!(TrajectoryType::classify(&t, 80), Some(TrajectoryType::RightTurn));
        t.positions[79] = [-20.0, -8.0, 0.0];
        t.headings[79] = -PI + 0.1;
        // Turned right by almost π with a rightward offset and 10 m backwards: a right U-turn.
        assert_eq!(TrajectoryType::classify(&t, 80), Some(TrajectoryType::RightUTurn));
        // A heading change of exactly π wraps to +π (the range is (−π, π]): a left U-turn.
        t.headings[79] = PI;
        assert_eq!(TrajectoryType::classify(&t, 80), Some(TrajectoryType::LeftUTurn));
        t.positions[79] = [10.0, 20.0, 0.0];
        t.headings[79] = PI / 2.0;
        assert_eq!(TrajectoryType::classify(&t, 80), Some(TrajectoryType::LeftTurn));
        let still = AgentTruth {
            positions: vec![[0.5, 0.0, 0.0]; 80],
            speeds: vec![0.1; 80],
            first: Some(([0.0; 3], 0.0, 0.1)),
            ..t
        };
        assert_eq!(TrajectoryType::classify(&still, 80), Some(TrajectoryType::Stationary));
    }

    #[test]
    fn average_precision_of_hand_computed_lists() {
        assert_eq!(average_precision(&[(0.9, true), (0.5, true)], 2), 1.0);
        // FP first, then TP: precision 0.5 at recall 1.
        assert_eq!(average_precision(&[(0.9, false), (0.5, true)], 1), 0.5);
        // TP, FP, TP with 2 positives: recall .5 @ p 1, recall 1 @ p 2/3 → 0.5 + 0.5·2/3.
        assert!((average_precision(&[(0.9, true), (0.6, false), (0.3, true)], 2) - (0.5 + 1.0 / 3.0)).abs() < 1e-6);
        // A positive never detected caps recall.
        assert_eq!(average_precision(&[(0.9, true)], 2), 0.5);
    }

    #[test]
    fn scene_level_metrics_need_one_future_good_for_all() {
        let (a, b) = (straight(0, 12.0, 30), straight(1, 12.0, 30));
        // Future 0 is perfect for agent a only, future 1 for agent b only: every agent has a
        // hit, but no single future is a hit for both, so the scene is a miss.
        let fa = shifted(&a, &[(0.0, 0.0), (0.0, 5.0)], &[0.5, 0.5]);
        let fb = shifted(&b, &[(0.0, 5.0), (0.0, 0.0)], &[0.5, 0.5]);
        let joint = Forecast { agents: vec![fa, fb], joint: Some(vec![0.5, 0.5]) };
        let h = Horizon::at(3.0, 0.1);
        let m = scene_metrics(&joint, &[a.clone(), b.clone()], h, MissCriterion::Waymo).expect("metrics");
        assert_eq!((m.min_sade, m.min_sfde, m.miss), (2.5, Some(2.5), Some(true)));
        let mut acc = MetricsAccumulator::new(vec![h], MissCriterion::Waymo);
        acc.add_marginal(&joint.joint_as_marginal(), &[a.clone(), b.clone()]);
        acc.add_joint(&joint, &[a, b]);
        let report = acc.report();
        let row = report.marginal_row("3s", "all").expect("row");
        assert_eq!((row.agents, row.min_ade, row.miss_rate), (2, Some(0.0), Some(0.0)));
        assert_eq!(report.joint_row("3s").and_then(|r| r.smr), Some(1.0));
        // One bucket (straight); detections in order a0 TP, a1 FP, b0 FP, b1 TP, all scored 0.5:
        // recall ½ at precision 1, recall 1 at precision ½ → AP = ½ + ¼.
        assert_eq!(row.map, Some(0.75));
    }
}
