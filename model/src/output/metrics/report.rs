//! [`MetricsAccumulator`]: sums the metrics over scenes; [`MetricsReport`]: its tables.

use super::average_precision::average_precision;
use super::horizon::{Horizon, MissCriterion};
use super::scoring::{SceneMetrics, agent_metrics, pair_metrics, scene_metrics};
use super::trajectory_type::TrajectoryType;
use crate::output::forecast::{AgentTruth, Forecast};
use crate::output::overlap::inter_prediction_overlaps;
use scene::AgentKind;
use serde::Serialize;
use std::collections::BTreeMap;

/// [`MarginalRow::kind`] of the rows that pool the agents of every kind (each agent counts once).
pub const POOLED: &str = "all";
/// [`MarginalRow::kind`] of the rows that average the per-kind figures over the kinds present.
pub const TYPE_MEAN: &str = "type-mean";

#[derive(Debug, Default, Clone)]
struct MarginalSums {
    ade: (f64, usize),
    fde: (f64, usize),
    miss: (usize, usize),
    /// Per mAP bucket: the detections (score, true positive) and the number of positives.
    buckets: BTreeMap<TrajectoryType, (Vec<(f32, bool)>, usize)>,
}

#[derive(Debug, Default, Clone)]
struct JointSums {
    sade: (f64, usize),
    sfde: (f64, usize),
    miss: (usize, usize),
}

impl JointSums {
    fn add(&mut self, m: SceneMetrics) {
        self.sade = (self.sade.0 + m.min_sade as f64, self.sade.1 + 1);
        if let Some(v) = m.min_sfde {
            self.sfde = (self.sfde.0 + v as f64, self.sfde.1 + 1);
        }
        if let Some(miss) = m.miss {
            self.miss = (self.miss.0 + miss as usize, self.miss.1 + 1);
        }
    }

    fn row(&self, horizon: &Horizon) -> JointRow {
        JointRow {
            horizon: horizon.label(),
            scenes: self.sade.1,
            min_sade: mean(self.sade),
            min_sfde: mean(self.sfde),
            smr: mean((self.miss.0 as f64, self.miss.1)),
        }
    }
}

/// One row of the marginal table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MarginalRow {
    pub horizon: String,
    /// An agent kind, [`POOLED`] (`"all"`: every agent counts once) or [`TYPE_MEAN`]
    /// (`"type-mean"`: the mean of the per-kind figures over the kinds present).
    pub kind: String,
    /// Agents counted for minADE (for [`TYPE_MEAN`]: the sum over the kinds).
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

/// One row of a joint (scene-level) table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointRow {
    pub horizon: String,
    /// Scenes counted for minSADE.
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
    /// Per horizon: the [`POOLED`] row, one row per kind present, the [`TYPE_MEAN`] row.
    pub marginal: Vec<MarginalRow>,
    /// Per horizon, joint futures over all the scored agents of a scene.
    pub joint: Vec<JointRow>,
    /// Per horizon, joint futures over the interacting pair of a scene, both agents scored.
    #[serde(rename = "jointPair")]
    pub joint_pair: Vec<JointRow>,
    pub overlap: OverlapRow,
}

impl MetricsReport {
    /// The marginal row of `horizon` (a label) and `kind` (a kind, [`POOLED`] or [`TYPE_MEAN`]).
    pub fn marginal_row(&self, horizon: &str, kind: &str) -> Option<&MarginalRow> {
        self.marginal.iter().find(|r| r.horizon == horizon && r.kind == kind)
    }
    /// The all-agent joint row of `horizon`.
    pub fn joint_row(&self, horizon: &str) -> Option<&JointRow> {
        self.joint.iter().find(|r| r.horizon == horizon)
    }
    /// The interacting-pair joint row of `horizon`.
    pub fn joint_pair_row(&self, horizon: &str) -> Option<&JointRow> {
        self.joint_pair.iter().find(|r| r.horizon == horizon)
    }
}

/// Sums metrics over scenes.
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    horizons: Vec<Horizon>,
    criterion: MissCriterion,
    /// Keyed by (horizon index, kind or `None` for all kinds pooled).
    marginal: BTreeMap<(usize, Option<AgentKind>), MarginalSums>,
    joint: Vec<JointSums>,
    joint_pair: Vec<JointSums>,
    overlap: (usize, usize),
}

fn mean((sum, n): (f64, usize)) -> Option<f64> {
    (n > 0).then(|| sum / n as f64)
}

/// The mean of the values that exist; `None` without any.
fn mean_of(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let v: Vec<f64> = values.flatten().collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

impl MarginalSums {
    fn row(&self, horizon: &Horizon, kind: &str) -> MarginalRow {
        let aps = self.buckets.values().map(|(d, n)| Some(average_precision(d, *n) as f64));
        MarginalRow {
            horizon: horizon.label(),
            kind: kind.to_string(),
            agents: self.ade.1,
            min_ade: mean(self.ade),
            min_fde: mean(self.fde),
            miss_rate: mean((self.miss.0 as f64, self.miss.1)),
            map: mean_of(aps),
        }
    }
}

/// The [`TYPE_MEAN`] row of the per-kind rows `rows`.
fn type_mean(horizon: &Horizon, rows: &[MarginalRow]) -> MarginalRow {
    MarginalRow {
        horizon: horizon.label(),
        kind: TYPE_MEAN.to_string(),
        agents: rows.iter().map(|r| r.agents).sum(),
        min_ade: mean_of(rows.iter().map(|r| r.min_ade)),
        min_fde: mean_of(rows.iter().map(|r| r.min_fde)),
        miss_rate: mean_of(rows.iter().map(|r| r.miss_rate)),
        map: mean_of(rows.iter().map(|r| r.map)),
    }
}

impl MetricsAccumulator {
    pub fn new(horizons: Vec<Horizon>, criterion: MissCriterion) -> Self {
        let joint = vec![JointSums::default(); horizons.len()];
        MetricsAccumulator {
            joint_pair: joint.clone(),
            horizons,
            criterion,
            marginal: BTreeMap::new(),
            joint,
            overlap: (0, 0),
        }
    }

    pub fn horizons(&self) -> &[Horizon] {
        &self.horizons
    }

    /// Adds the marginal metrics of every agent of `forecast` (scored by each agent's own
    /// probabilities) whose truth is in `truths`.
    pub fn add_marginal(&mut self, forecast: &Forecast, truths: &[AgentTruth]) {
        for a in &forecast.agents {
            let Some(truth) = truths.iter().find(|t| t.agent == a.agent) else { continue };
            // One bucket for every horizon: the whole future classifies the agent.
            let bucket = TrajectoryType::classify(truth).map(TrajectoryType::map_bucket);
            for (hi, &horizon) in self.horizons.iter().enumerate() {
                let m = agent_metrics(a, truth, horizon, self.criterion);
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

    /// Adds the scene-level metrics of a joint `forecast` over all its agents (ignored when not
    /// joint).
    pub fn add_joint(&mut self, forecast: &Forecast, truths: &[AgentTruth]) {
        for (hi, &horizon) in self.horizons.iter().enumerate() {
            if let Some(m) = scene_metrics(forecast, truths, horizon, self.criterion) {
                self.joint[hi].add(m);
            }
        }
    }

    /// Adds the scene-level metrics of a joint `forecast` over the interacting `pair`
    /// ([`pair_metrics`]; ignored where it gives none). For a marginal model, build the joint
    /// futures from the pair's own futures (the pair's [`Forecast::marginal_as_joint`]).
    pub fn add_pair(&mut self, forecast: &Forecast, truths: &[AgentTruth], pair: [usize; 2]) {
        for (hi, &horizon) in self.horizons.iter().enumerate() {
            if let Some(m) = pair_metrics(forecast, truths, pair, horizon, self.criterion) {
                self.joint_pair[hi].add(m);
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
        let mut marginal = Vec::new();
        for (hi, horizon) in self.horizons.iter().enumerate() {
            let of_horizon = || self.marginal.range((hi, None)..=(hi, Some(AgentKind::Other)));
            if let Some(pooled) = self.marginal.get(&(hi, None)) {
                marginal.push(pooled.row(horizon, POOLED));
            }
            let kinds: Vec<MarginalRow> =
                of_horizon().filter_map(|(&(_, kind), s)| kind.map(|k| s.row(horizon, k.as_str()))).collect();
            if !kinds.is_empty() {
                let mean_row = type_mean(horizon, &kinds);
                marginal.extend(kinds);
                marginal.push(mean_row);
            }
        }
        let rows = |sums: &[JointSums]| self.horizons.iter().zip(sums).map(|(h, s)| s.row(h)).collect();
        let (agents, overlapping) = self.overlap;
        MetricsReport {
            marginal,
            joint: rows(&self.joint),
            joint_pair: rows(&self.joint_pair),
            overlap: OverlapRow { agents, overlapping, rate: (agents > 0).then(|| overlapping as f64 / agents as f64) },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::forecast::AgentForecast;
    use crate::output::metrics::test_support::{shifted, straight, straight_kind};
    use std::f32::consts::PI;

    #[test]
    fn joint_as_marginal_ties_are_scored_pessimistically() {
        let (a, b) = (straight(0, 12.0, 30), straight(1, 12.0, 30));
        let fa = shifted(&a, &[(0.0, 0.0), (0.0, 5.0)], &[0.5, 0.5]);
        let fb = shifted(&b, &[(0.0, 5.0), (0.0, 0.0)], &[0.5, 0.5]);
        let joint = Forecast { agents: vec![fa, fb], joint: Some(vec![0.5, 0.5]) };
        let h = Horizon::at(3.0, 0.1);
        let mut acc = MetricsAccumulator::new(vec![h], MissCriterion::Waymo);
        acc.add_marginal(&joint.joint_as_marginal(), &[a.clone(), b.clone()]);
        acc.add_joint(&joint, &[a, b]);
        let report = acc.report();
        let row = report.marginal_row("3s", POOLED).expect("row");
        assert_eq!((row.agents, row.min_ade, row.miss_rate), (2, Some(0.0), Some(0.0)));
        assert_eq!(report.joint_row("3s").and_then(|r| r.smr), Some(1.0));
        // One bucket (straight); detections a0 TP, a1 FP, b0 FP, b1 TP, all scored 0.5. Waymo
        // puts the false positives first among equal scores: FP, FP, TP, TP → precision 0, 0,
        // ⅓, ½ at recall 0, 0, ½, 1; made monotone, ½ everywhere → AP = ½ (in the order of
        // addition it would be ½·1 + ½·½ = ¾).
        assert_eq!(row.map, Some(0.5));
    }

    /// An agent of `kind` along +x at 12 m/s with one future `dy` m to the side, scored 1.
    fn one_future(agent: usize, kind: AgentKind, dy: f32) -> (AgentForecast, AgentTruth) {
        let truth = straight_kind(agent, kind, 12.0, 30);
        (shifted(&truth, &[(0.0, dy)], &[1.0]), truth)
    }

    #[test]
    fn pooled_rows_weigh_agents_type_mean_rows_weigh_kinds() {
        // Three vehicles 1 m to the side of their truth (hits: lateral 1 ≤ 1 m at 3 s, 12 m/s)
        // and one pedestrian 5 m off (a miss).
        let agents = [
            one_future(0, AgentKind::Vehicle, 1.0),
            one_future(1, AgentKind::Vehicle, 1.0),
            one_future(2, AgentKind::Vehicle, 1.0),
            one_future(3, AgentKind::Pedestrian, 5.0),
        ];
        let forecast = Forecast { agents: agents.iter().map(|(f, _)| f.clone()).collect(), joint: None };
        let truths: Vec<AgentTruth> = agents.iter().map(|(_, t)| t.clone()).collect();
        let mut acc = MetricsAccumulator::new(vec![Horizon::at(3.0, 0.1)], MissCriterion::Waymo);
        acc.add_marginal(&forecast, &truths);
        let report = acc.report();
        let kinds: Vec<&str> = report.marginal.iter().map(|r| r.kind.as_str()).collect();
        assert_eq!(kinds, vec![POOLED, "vehicle", "pedestrian", TYPE_MEAN]);
        let row = |kind| report.marginal_row("3s", kind).expect("row");
        // Pooled: minADE (1 + 1 + 1 + 5)/4 = 2, MR ¼; the straight bucket holds 4 positives, 3 TPs
        // and one FP at equal scores, FP first: precision 0, ½, ⅔, ¾ at recall 0, ¼, ½, ¾; made
        // monotone, ¾ up to recall ¾ → AP ¾·¾ = 9/16.
        assert_eq!((row(POOLED).agents, row(POOLED).min_ade, row(POOLED).miss_rate), (4, Some(2.0), Some(0.25)));
        assert_eq!(row(POOLED).map, Some(0.5625));
        // Per kind: vehicles minADE 1, MR 0, AP 1; the pedestrian 5, 1, 0.
        assert_eq!(
            (row("vehicle").min_ade, row("vehicle").miss_rate, row("vehicle").map),
            (Some(1.0), Some(0.0), Some(1.0))
        );
        assert_eq!((row("pedestrian").min_ade, row("pedestrian").miss_rate), (Some(5.0), Some(1.0)));
        assert_eq!(row("pedestrian").map, Some(0.0));
        // Type mean: (1 + 5)/2 = 3, MR (0 + 1)/2, mAP (1 + 0)/2; agents 3 + 1.
        let mean = row(TYPE_MEAN);
        assert_eq!((mean.agents, mean.min_ade, mean.min_fde), (4, Some(3.0), Some(3.0)));
        assert_eq!((mean.miss_rate, mean.map), (Some(0.5), Some(0.5)));
    }

    #[test]
    fn right_u_turns_are_scored_in_the_right_turn_bucket() {
        // Agent 0 turns right (ends 20 m ahead, 20 m right, heading −π/2), its one future a hit
        // scored 0.9; agent 1 makes a right U-turn (ends 2 m behind, 8 m right, heading ≈ −π),
        // its one future a miss scored 0.95.
        let mut turn = straight(0, 12.0, 30);
        turn.positions[29] = [20.0, -20.0, 0.0];
        turn.headings[29] = -PI / 2.0;
        let mut u_turn = straight(1, 12.0, 30);
        u_turn.positions[29] = [-2.0, -8.0, 0.0];
        u_turn.headings[29] = -PI + 0.1;
        assert_eq!(TrajectoryType::classify(&u_turn), Some(TrajectoryType::RightUTurn));
        let forecast = Forecast {
            agents: vec![shifted(&turn, &[(0.0, 0.0)], &[0.9]), shifted(&u_turn, &[(0.0, 9.0)], &[0.95])],
            joint: None,
        };
        let mut acc = MetricsAccumulator::new(vec![Horizon::at(3.0, 0.1)], MissCriterion::Waymo);
        acc.add_marginal(&forecast, &[turn, u_turn]);
        // One bucket: FP at 0.95, TP at 0.9 with 2 positives → precision ½ at recall ½ → AP ¼
        // (two buckets would give mAP (1 + 0)/2 = ½).
        assert_eq!(acc.report().marginal_row("3s", POOLED).and_then(|r| r.map), Some(0.25));
    }

    #[test]
    fn pair_rows_beside_the_all_agent_rows() {
        // Joint future 0 fits agents 0 and 1 (0 and 0.5 m off), agent 2 is 4 m off in both.
        let truths: Vec<AgentTruth> = (0..3).map(|a| straight(a, 12.0, 30)).collect();
        let joint = Forecast {
            agents: vec![
                shifted(&truths[0], &[(0.0, 0.0), (0.0, 3.0)], &[0.6, 0.4]),
                shifted(&truths[1], &[(0.0, 0.5), (0.0, 3.0)], &[0.6, 0.4]),
                shifted(&truths[2], &[(0.0, 4.0), (0.0, 4.0)], &[0.6, 0.4]),
            ],
            joint: Some(vec![0.6, 0.4]),
        };
        let mut acc = MetricsAccumulator::new(vec![Horizon::at(3.0, 0.1)], MissCriterion::Waymo);
        acc.add_joint(&joint, &truths);
        acc.add_pair(&joint, &truths, [0, 1]);
        // A second scene whose pair has an agent without truth: counted for all agents only
        // (there agent 0 alone, exact in future 0: minSADE 0, a hit).
        acc.add_joint(&joint, &truths[..1]);
        acc.add_pair(&joint, &truths[..1], [0, 1]);
        let report = acc.report();
        let all = report.joint_row("3s").expect("all");
        // All agents: scene 1 minSADE 1.5 (future 0: (0 + 0.5 + 4)/3), a miss; scene 2: 0, a hit.
        assert_eq!((all.scenes, all.min_sade, all.min_sfde, all.smr), (2, Some(0.75), Some(0.75), Some(0.5)));
        // The pair: scene 1 only, minSADE (0 + 0.5)/2 in future 0, a hit.
        let pair = report.joint_pair_row("3s").expect("pair");
        assert_eq!((pair.scenes, pair.min_sade, pair.min_sfde, pair.smr), (1, Some(0.25), Some(0.25), Some(0.0)));
    }

    #[test]
    fn empty_accumulator_reports_empty_rows() {
        let report = MetricsAccumulator::new(vec![Horizon::at(3.0, 0.1)], MissCriterion::Waymo).report();
        assert!(report.marginal.is_empty());
        assert_eq!(report.joint_pair_row("3s").map(|r| (r.scenes, r.smr)), Some((0, None)));
        let json = serde_json::to_value(&report).expect("json");
        assert!(json.get("jointPair").is_some() && json.get("joint").is_some());
    }
}
