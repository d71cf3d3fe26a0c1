//! The metrics of one agent ([`agent_metrics`]) and of one scene's joint futures, over all its
//! scored agents ([`scene_metrics`]) or over its interacting pair ([`pair_metrics`]).

use super::horizon::{Horizon, MissCriterion, base_thresholds, speed_scale};
use crate::output::forecast::{AgentForecast, AgentTruth, Forecast};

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

/// The per-agent metrics of the agents of `forecast` that have a truth in `truths`.
fn per_agent(
    forecast: &Forecast,
    truths: &[AgentTruth],
    horizon: Horizon,
    criterion: MissCriterion,
) -> Vec<AgentMetrics> {
    forecast
        .agents
        .iter()
        .filter_map(|a| truths.iter().find(|t| t.agent == a.agent).map(|t| agent_metrics(a, t, horizon, criterion)))
        .collect()
}

/// min over the `futures` joint futures of the mean over `values` (one `[futures]` per agent).
fn min_of_means(values: &[&Vec<f32>], futures: usize) -> f32 {
    let mean = |k: usize| values.iter().map(|v| v[k]).sum::<f32>() / values.len() as f32;
    (0..futures).map(mean).fold(f32::INFINITY, f32::min)
}

/// Whether no joint future is a hit for every agent of `hits`.
fn joint_miss(hits: &[&Vec<bool>], futures: usize) -> bool {
    !(0..futures).any(|k| hits.iter().all(|h| h[k]))
}

/// Scene-level metrics of a joint `forecast` over all its agents with a truth; an agent without
/// the ground truth a metric needs is left out of it. `None` when the forecast is not joint or
/// no agent has a valid ground-truth step up to the horizon.
pub fn scene_metrics(
    forecast: &Forecast,
    truths: &[AgentTruth],
    horizon: Horizon,
    criterion: MissCriterion,
) -> Option<SceneMetrics> {
    let futures = forecast.joint.as_ref()?.len();
    let per_agent = per_agent(forecast, truths, horizon, criterion);
    let ades: Vec<&Vec<f32>> = per_agent.iter().filter_map(|m| m.ade.as_ref()).collect();
    if ades.is_empty() {
        return None;
    }
    let fdes: Vec<&Vec<f32>> = per_agent.iter().filter_map(|m| m.fde.as_ref()).collect();
    let hits: Vec<&Vec<bool>> = per_agent.iter().filter_map(|m| m.hits.as_ref()).collect();
    Some(SceneMetrics {
        min_sade: min_of_means(&ades, futures),
        min_sfde: (!fdes.is_empty()).then(|| min_of_means(&fdes, futures)),
        miss: (!hits.is_empty()).then(|| joint_miss(&hits, futures)),
    })
}

/// The futures of the two agents of `pair` (in that order), keeping the joint scores; `None`
/// unless both are in `forecast`.
pub fn pair_forecast(forecast: &Forecast, pair: [usize; 2]) -> Option<Forecast> {
    let agents = pair
        .iter()
        .map(|&p| forecast.agents.iter().find(|a| a.agent == p).cloned())
        .collect::<Option<Vec<AgentForecast>>>()?;
    Some(Forecast { agents, joint: forecast.joint.clone() })
}

/// Scene-level metrics of a joint `forecast` over the interacting `pair`, as Waymo's interactive
/// metrics score it: `None` unless the forecast is joint, both agents have a forecast and a
/// truth, and both have a valid step up to the horizon; minSFDE and the miss only when both are
/// valid at the horizon.
pub fn pair_metrics(
    forecast: &Forecast,
    truths: &[AgentTruth],
    pair: [usize; 2],
    horizon: Horizon,
    criterion: MissCriterion,
) -> Option<SceneMetrics> {
    let forecast = pair_forecast(forecast, pair)?;
    let futures = forecast.joint.as_ref()?.len();
    let per_agent = per_agent(&forecast, truths, horizon, criterion);
    if per_agent.len() != 2 {
        return None;
    }
    let ades = per_agent.iter().map(|m| m.ade.as_ref()).collect::<Option<Vec<&Vec<f32>>>>()?;
    let fdes = per_agent.iter().map(|m| m.fde.as_ref()).collect::<Option<Vec<&Vec<f32>>>>();
    let hits = per_agent.iter().map(|m| m.hits.as_ref()).collect::<Option<Vec<&Vec<bool>>>>();
    Some(SceneMetrics {
        min_sade: min_of_means(&ades, futures),
        min_sfde: fdes.map(|f| min_of_means(&f, futures)),
        miss: hits.map(|h| joint_miss(&h, futures)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::metrics::test_support::{shifted, straight};
    use std::f32::consts::PI;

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
    fn scene_level_metrics_need_one_future_good_for_all() {
        let (a, b) = (straight(0, 12.0, 30), straight(1, 12.0, 30));
        // Future 0 is perfect for agent a only, future 1 for agent b only: every agent has a
        // hit, but no single future is a hit for both, so the scene is a miss.
        let fa = shifted(&a, &[(0.0, 0.0), (0.0, 5.0)], &[0.5, 0.5]);
        let fb = shifted(&b, &[(0.0, 5.0), (0.0, 0.0)], &[0.5, 0.5]);
        let joint = Forecast { agents: vec![fa, fb], joint: Some(vec![0.5, 0.5]) };
        let h = Horizon::at(3.0, 0.1);
        let m = scene_metrics(&joint, &[a, b], h, MissCriterion::Waymo).expect("metrics");
        assert_eq!((m.min_sade, m.min_sfde, m.miss), (2.5, Some(2.5), Some(true)));
    }

    /// Three agents along +x at 12 m/s over 30 steps; joint future 0 puts agents 0 and 1 within
    /// 0.5 m laterally, future 1 puts them 3 m off; agent 2 is 4 m off in both.
    fn three_agents() -> (Forecast, Vec<AgentTruth>) {
        let truths: Vec<AgentTruth> = (0..3).map(|a| straight(a, 12.0, 30)).collect();
        let f0 = shifted(&truths[0], &[(0.0, 0.0), (0.0, 3.0)], &[0.6, 0.4]);
        let f1 = shifted(&truths[1], &[(0.0, 0.5), (0.0, 3.0)], &[0.6, 0.4]);
        let f2 = shifted(&truths[2], &[(0.0, 4.0), (0.0, 4.0)], &[0.6, 0.4]);
        (Forecast { agents: vec![f0, f1, f2], joint: Some(vec![0.6, 0.4]) }, truths)
    }

    #[test]
    fn pair_metrics_score_the_two_agents_only() {
        let (joint, truths) = three_agents();
        let h = Horizon::at(3.0, 0.1);
        // All agents: future 0 has mean ADE (0 + 0.5 + 4)/3 = 1.5, future 1 (3 + 3 + 4)/3; agent 2
        // misses in both (4 m lateral > 1 m), so the scene misses.
        let all = scene_metrics(&joint, &truths, h, MissCriterion::Waymo).expect("all");
        assert_eq!((all.min_sade, all.min_sfde, all.miss), (1.5, Some(1.5), Some(true)));
        // The pair (0, 1): future 0 has mean ADE (0 + 0.5)/2 = 0.25 and is a hit for both.
        let pair = pair_metrics(&joint, &truths, [0, 1], h, MissCriterion::Waymo).expect("pair");
        assert_eq!((pair.min_sade, pair.min_sfde, pair.miss), (0.25, Some(0.25), Some(false)));
        // The order of the pair does not matter; a pair with an agent not forecast is not scored.
        assert_eq!(pair_metrics(&joint, &truths, [1, 0], h, MissCriterion::Waymo), Some(pair));
        assert_eq!(pair_metrics(&joint, &truths, [0, 7], h, MissCriterion::Waymo), None);
        assert_eq!(pair_metrics(&joint, &truths[..1], [0, 1], h, MissCriterion::Waymo), None);
        // Not joint: no scene-level metrics.
        let marginal = Forecast { joint: None, ..joint.clone() };
        assert_eq!(pair_metrics(&marginal, &truths, [0, 1], h, MissCriterion::Waymo), None);
    }

    #[test]
    fn pair_metrics_need_both_agents_valid_as_waymo_does() {
        let (joint, mut truths) = three_agents();
        let h = Horizon::at(3.0, 0.1);
        // Agent 1 invalid at the horizon: all-agent metrics leave it out of the FDE and miss
        // (agents 0 and 2: future 0 has mean FDE (0 + 4)/2 = 2, still a miss through agent 2);
        // the pair gets no minSFDE and no miss, only its minSADE.
        truths[1].valid[29] = false;
        let all = scene_metrics(&joint, &truths, h, MissCriterion::Waymo).expect("all");
        assert_eq!((all.min_sfde, all.miss), (Some(2.0), Some(true)));
        let pair = pair_metrics(&joint, &truths, [0, 1], h, MissCriterion::Waymo).expect("pair");
        assert_eq!((pair.min_sade, pair.min_sfde, pair.miss), (0.25, None, None));
        // Agent 1 never valid up to the horizon: the pair is not scored; all agents still are.
        truths[1].valid = vec![false; 30];
        assert_eq!(pair_metrics(&joint, &truths, [0, 1], h, MissCriterion::Waymo), None);
        assert!(scene_metrics(&joint, &truths, h, MissCriterion::Waymo).is_some());
    }

    #[test]
    fn pair_forecast_keeps_the_pair_in_order_with_the_joint_scores() {
        let (joint, _) = three_agents();
        let pair = pair_forecast(&joint, [2, 0]).expect("pair");
        assert_eq!(pair.agents.iter().map(|a| a.agent).collect::<Vec<_>>(), vec![2, 0]);
        assert_eq!(pair.joint, Some(vec![0.6, 0.4]));
        assert_eq!(pair_forecast(&joint, [0, 3]), None);
    }
}
