//! The scoring path of `evaluate` ([`training::evaluate::score`], what `evaluate` runs on the
//! model's predictions) on two hand-built scenes with hand-made futures, every figure worked out
//! by hand in the comments.
//!
//! Both scenes: steps of 1 s, the current step 1 of 0–4, so the future is steps 2–4 and the one
//! WOMD horizon that fits is 3 s (Waymo thresholds lateral 1 m, longitudinal 2 m, scale 1 above
//! 11 m/s, 0.5 below 1.4 m/s). The AV is at the origin heading +x at the current step, so the
//! scene frame is the world's.
//!
//! - Scene A: the AV (agent 0) and a vehicle 10 m to its left (agent 1) drive +x at 12 m/s, a
//!   pedestrian (agent 2) stands at (0, −10); the interacting pair is (0, 1).
//! - Scene B: the AV drives +x at 12 m/s; a vehicle (agent 1) starts at (0, 20) heading +x at
//!   12 m/s and turns right through (10, 17), (15, 10) to (16, 0) heading −y; the pair is (0, 1).

use model::input::features::{FeatureConfig, scene_features};
use model::input::masks::TaskMask;
use model::nn::loss::LossFormulation;
use model::output::forecast::{AgentForecast, AgentTruth, Forecast};
use model::output::metrics::{MetricsReport, POOLED, TYPE_MEAN};
use scene::{Agent, AgentKind, RoadGraph, SCENE_FORMAT_VERSION, Scene, SceneMetadata, SceneSource, Timing, Track};
use std::f32::consts::FRAC_PI_2;
use training::evaluate::{EvalOptions, EvalReport, Prediction, score};

const TIMING: Timing = Timing { dt: 1.0, num_steps: 5, current_step: 1 };

/// An agent with the states `(step, x, y, heading, speed)` (velocity along the heading).
fn agent(id: &str, kind: AgentKind, states: &[(usize, f64, f64, f32, f32)]) -> Agent {
    let mut track = Track::invalid(TIMING.num_steps);
    for &(t, x, y, h, v) in states {
        track.set(t, x, y, 0.0, h, v * h.cos(), v * h.sin());
    }
    Agent { id: id.into(), kind, length: 4.5, width: 1.9, height: 1.6, track }
}

/// Along +x at 12 m/s through the origin at the current step, `y` m to the side.
fn cruising(id: &str, y: f64) -> Agent {
    let states: Vec<_> = (0..5).map(|t| (t, 12.0 * (t as f64 - 1.0), y, 0.0, 12.0)).collect();
    agent(id, AgentKind::Vehicle, &states)
}

fn scene(id: &str, agents: Vec<Agent>) -> Scene {
    let n = agents.len();
    Scene {
        version: SCENE_FORMAT_VERSION,
        id: id.into(),
        timing: TIMING,
        agents,
        av: Some(0),
        to_predict: (0..n).collect(),
        interacting_pair: Some([0, 1]),
        road_graph: RoadGraph { polylines: Vec::new() },
        signals: Vec::new(),
        metadata: SceneMetadata::new(SceneSource::Synthetic),
    }
}

fn scene_a() -> Scene {
    let still: Vec<_> = (0..5).map(|t| (t, 0.0, -10.0, 0.0, 0.0)).collect();
    scene("a", vec![cruising("av", 0.0), cruising("left", 10.0), agent("ped", AgentKind::Pedestrian, &still)])
}

fn scene_b() -> Scene {
    let turn = [
        (0, -12.0, 20.0, 0.0, 12.0),
        (1, 0.0, 20.0, 0.0, 12.0),
        (2, 10.0, 17.0, -0.5, 12.0),
        (3, 15.0, 10.0, -1.2, 12.0),
        (4, 16.0, 0.0, -FRAC_PI_2, 12.0),
    ];
    scene("b", vec![cruising("av", 0.0), agent("turning", AgentKind::Vehicle, &turn)])
}

/// Futures of `truth`: future `k` is the truth shifted by `offsets[k]` at every step.
fn futures(truth: &AgentTruth, offsets: &[(f32, f32)], probabilities: &[f32]) -> AgentForecast {
    let steps = truth.positions.len();
    AgentForecast {
        agent: truth.agent,
        positions: offsets
            .iter()
            .map(|&(dx, dy)| truth.positions.iter().map(|p| [p[0] + dx, p[1] + dy, p[2]]).collect())
            .collect(),
        headings: vec![truth.headings.clone(); offsets.len()],
        scales: vec![vec![[1.0, 1.0]; steps]; offsets.len()],
        probabilities: probabilities.to_vec(),
    }
}

/// The prediction of `scene`: per agent the offsets of its two futures, the joint scores, and
/// each agent's marginal scores.
fn prediction(scene: &Scene, offsets: &[[(f32, f32); 2]], joint: [f32; 2], marginal: &[[f32; 2]]) -> Prediction {
    let features =
        scene_features(scene, &TaskMask::motion_prediction(scene), &FeatureConfig::new(8)).expect("features");
    let truths: Vec<AgentTruth> =
        scene.to_predict.iter().map(|&a| AgentTruth::from_scene(scene, a, &features.frame)).collect();
    let forecast = |scores: &dyn Fn(usize) -> [f32; 2], joint: Option<Vec<f32>>| Forecast {
        agents: truths.iter().zip(offsets).map(|(t, o)| futures(t, o, &scores(t.agent))).collect(),
        joint,
    };
    Prediction {
        scene_id: scene.id.clone(),
        joint: forecast(&|_| joint, Some(joint.to_vec())),
        marginal: forecast(&|a| marginal[a], None),
        features,
        truths,
    }
}

/// Scene A: agent 0 exact in future 0 and 3 m to the left in future 1; agent 1 0.5 m and 3 m to
/// the left; the pedestrian 4 m ahead in both (a miss: 4 m > 2 m · 0.5). Joint scores 0.6, 0.4.
fn prediction_a(scene: &Scene) -> Prediction {
    let offsets = [[(0.0, 0.0), (0.0, 3.0)], [(0.0, 0.5), (0.0, 3.0)], [(4.0, 0.0), (4.0, 0.0)]];
    prediction(scene, &offsets, [0.6, 0.4], &[[0.9, 0.1], [0.2, 0.8], [0.5, 0.5]])
}

/// Scene B: agent 0 exact in future 0 and 3 m to the left in future 1; the turning vehicle 3 m
/// along +x in future 0 (lateral to its final heading −y: a miss) and exact in future 1. Joint
/// scores tied at 0.5.
fn prediction_b(scene: &Scene) -> Prediction {
    let offsets = [[(0.0, 0.0), (0.0, 3.0)], [(3.0, 0.0), (0.0, 0.0)]];
    prediction(scene, &offsets, [0.5, 0.5], &[[0.5, 0.5], [0.5, 0.5]])
}

fn close(actual: Option<f64>, expected: f64, what: &str) {
    let actual = actual.unwrap_or_else(|| panic!("{what}: no value"));
    assert!((actual - expected).abs() < 1e-5, "{what}: {actual} vs {expected}");
}

fn marginal(report: &MetricsReport, kind: &str) -> (usize, Option<f64>, Option<f64>, Option<f64>, Option<f64>) {
    let r = report.marginal_row("3s", kind).unwrap_or_else(|| panic!("no 3s row of {kind}"));
    (r.agents, r.min_ade, r.min_fde, r.miss_rate, r.map)
}

fn joint_model_report() -> EvalReport {
    let (a, b) = (scene_a(), scene_b());
    let predictions = [prediction_a(&a), prediction_b(&b)];
    score(LossFormulation::Joint, 2, &[a, b], &predictions, &EvalOptions::default())
}

#[test]
fn marginal_rows_pooled_per_kind_and_type_mean() {
    let report = joint_model_report();
    assert_eq!(report.scenes, 2);
    let m = &report.model;
    let kinds: Vec<(&str, &str)> = m.marginal.iter().map(|r| (r.horizon.as_str(), r.kind.as_str())).collect();
    assert_eq!(kinds, vec![("3s", POOLED), ("3s", "vehicle"), ("3s", "pedestrian"), ("3s", TYPE_MEAN)]);
    // Joint-as-marginal, minADE = minFDE here (constant offsets): A: 0, 0.5, 4; B: 0, 0.
    // Misses: only the pedestrian.
    let (agents, ade, fde, mr, map) = marginal(m, POOLED);
    assert_eq!(agents, 5);
    close(ade, 4.5 / 5.0, "pooled minADE");
    close(fde, 4.5 / 5.0, "pooled minFDE");
    close(mr, 0.2, "pooled MR");
    // mAP buckets (classified from the current step to the last future state):
    // - straight (A0, A1, B0): detections .6 TP, .4 FP (A0), .6 TP, .4 FP (A1), .5 TP, .5 FP
    //   (B0), 3 positives. False positives first at equal scores: .6T .6T .5F .5T .4F .4F →
    //   precision 1, 1, ⅔, ¾, ⅗, ½ at recall ⅓, ⅔, ⅔, 1, 1, 1; monotone: 1, 1, ¾, ¾ …
    //   → AP = ⅔·1 + ⅓·¾ = 11/12 (B0's tie in its order of addition, TP first, would give 1).
    // - stationary (the pedestrian): .6 FP, .4 FP, 1 positive → AP 0.
    // - right turn (B1): .5 FP, .5 TP, 1 positive → FP first → AP ½.
    // Pooled mAP = (11/12 + 0 + ½)/3 = 17/36.
    close(map, 17.0 / 36.0, "pooled mAP");
    // Vehicles: minADE (0 + 0.5 + 0 + 0)/4, MR 0, mAP (11/12 + ½)/2 = 17/24.
    let (agents, ade, fde, mr, map) = marginal(m, "vehicle");
    assert_eq!(agents, 4);
    close(ade, 0.125, "vehicle minADE");
    close(fde, 0.125, "vehicle minFDE");
    close(mr, 0.0, "vehicle MR");
    close(map, 17.0 / 24.0, "vehicle mAP");
    // The pedestrian: 4, 4, MR 1, mAP 0.
    let (agents, ade, _, mr, map) = marginal(m, "pedestrian");
    assert_eq!(agents, 1);
    close(ade, 4.0, "pedestrian minADE");
    close(mr, 1.0, "pedestrian MR");
    close(map, 0.0, "pedestrian mAP");
    // Type mean: (0.125 + 4)/2, MR (0 + 1)/2, mAP (17/24 + 0)/2.
    let (agents, ade, fde, mr, map) = marginal(m, TYPE_MEAN);
    assert_eq!(agents, 5);
    close(ade, 2.0625, "type-mean minADE");
    close(fde, 2.0625, "type-mean minFDE");
    close(mr, 0.5, "type-mean MR");
    close(map, 17.0 / 48.0, "type-mean mAP");
    // No overlaps: the agents stay ≥ 10 m apart.
    assert_eq!((m.overlap.agents, m.overlap.overlapping), (5, 0));
}

#[test]
fn joint_rows_over_all_agents_and_over_the_pair() {
    let report = joint_model_report();
    let all = report.model.joint_row("3s").expect("joint row");
    // All agents. A: future 0 mean ADE (0 + 0.5 + 4)/3 = 1.5, future 1 (3 + 3 + 4)/3 → 1.5; the
    // pedestrian misses in both → a miss. B: (0 + 3)/2 and (3 + 0)/2 → 1.5; future 0 misses
    // agent 1, future 1 agent 0 → a miss.
    assert_eq!(all.scenes, 2);
    close(all.min_sade, 1.5, "minSADE");
    close(all.min_sfde, 1.5, "minSFDE");
    close(all.smr, 1.0, "SMR");
    // The pair (0, 1). A: future 0 (0 + 0.5)/2 = 0.25, a hit for both. B: 1.5, a miss.
    let pair = report.model.joint_pair_row("3s").expect("pair row");
    assert_eq!(pair.scenes, 2);
    close(pair.min_sade, (0.25 + 1.5) / 2.0, "pair minSADE");
    close(pair.min_sfde, (0.25 + 1.5) / 2.0, "pair minSFDE");
    close(pair.smr, 0.5, "pair SMR");
}

#[test]
fn constant_velocity_baseline_on_the_same_agents() {
    let report = joint_model_report();
    let cv = &report.constant_velocity;
    // Constant velocity is exact for every agent but B's turning vehicle, which it sends from
    // (0, 20) to (12, 20), (24, 20), (36, 20) against (10, 17), (15, 10), (16, 0).
    let turning_ade = (13f64.sqrt() + 181f64.sqrt() + 800f64.sqrt()) / 3.0;
    let (agents, ade, fde, mr, map) = marginal(cv, POOLED);
    assert_eq!(agents, 5);
    close(ade, turning_ade / 5.0, "cv pooled minADE");
    close(fde, 800f64.sqrt() / 5.0, "cv pooled minFDE");
    close(mr, 0.2, "cv pooled MR");
    // One future scored 1 each: straight AP 1, stationary 1, right turn 0 → mAP ⅔.
    close(map, 2.0 / 3.0, "cv pooled mAP");
    let (_, ade, _, mr, _) = marginal(cv, TYPE_MEAN);
    close(ade, (turning_ade / 4.0 + 0.0) / 2.0, "cv type-mean minADE");
    close(mr, (0.25 + 0.0) / 2.0, "cv type-mean MR");
    // The pair: A exact, a hit; B (0 + turning ADE)/2, a miss.
    let pair = cv.joint_pair_row("3s").expect("cv pair row");
    close(pair.min_sade, turning_ade / 4.0, "cv pair minSADE");
    close(pair.smr, 0.5, "cv pair SMR");
    // By agent count: both scenes (3 and 2 agents) in the 1–8 bin.
    assert_eq!(report.by_agent_count.len(), 1);
    let bin = &report.by_agent_count[0];
    assert_eq!((bin.min_agents, bin.max_agents, bin.scenes, bin.agents), (1, 8, 2, 5));
    close(bin.min_ade, 0.9, "bin minADE");
    close(bin.cv_min_ade, turning_ade / 5.0, "bin cv minADE");
}

#[test]
fn a_marginal_models_pair_is_built_from_the_pairs_own_futures() {
    let a = scene_a();
    let p = prediction_a(&a);
    let report = score(
        LossFormulation::Marginal,
        2,
        std::slice::from_ref(&a),
        std::slice::from_ref(&p),
        &EvalOptions::default(),
    );
    // Marginal scores: agent 0 (0.9, 0.1), agent 1 (0.2, 0.8), the pedestrian (0.5, 0.5).
    // All agents, marginal-as-joint top 2 of 8: (0, 1, 0) and (0, 1, 1), both 0.36: agent 1 in its
    // future 1 (3 m off) → minSADE (0 + 3 + 4)/3 = 7/3, a miss.
    let all = report.model.joint_row("3s").expect("joint row");
    close(all.min_sade, 7.0 / 3.0, "minSADE");
    close(all.smr, 1.0, "SMR");
    // The pair alone, top 2 of 4: (0, 1) 0.72 and (0, 0) 0.18; (0, 0) is a hit for both with
    // mean ADE (0 + 0.5)/2 = 0.25. (Taken from the all-agent combinations it would be 1.5, a miss.)
    let pair = report.model.joint_pair_row("3s").expect("pair row");
    assert_eq!(pair.scenes, 1);
    close(pair.min_sade, 0.25, "pair minSADE");
    close(pair.smr, 0.0, "pair SMR");
    // Marginal table from the marginal futures: the same minima as the joint model's.
    close(report.model.marginal_row("3s", POOLED).and_then(|r| r.min_ade), 4.5 / 3.0, "minADE");
    // A pair not both scored (agent 0 left out): no pair row, the all-agent row still there.
    let mut others = p.clone();
    others.truths.retain(|t| t.agent != 0);
    let report = score(LossFormulation::Marginal, 2, &[a], &[others], &EvalOptions::default());
    assert_eq!(report.model.joint_pair_row("3s").map(|r| (r.scenes, r.min_sade)), Some((0, None)));
    assert_eq!(report.constant_velocity.joint_pair_row("3s").map(|r| r.scenes), Some(0));
    assert_eq!(report.model.joint_row("3s").map(|r| r.scenes), Some(1));
}
