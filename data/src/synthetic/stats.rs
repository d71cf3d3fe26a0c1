//! Statistics of a set of scenes, computed from the scene data alone (tracks, boxes, signals and
//! metadata), never from the simulator's internals, so that they check the generator from the
//! outside and apply to any [`Scene`].
//!
//! Definitions:
//!
//! * **Collision**: at one step, two valid agents whose oriented boxes (centre, heading, length,
//!   width) overlap. Counted once per pair and step.
//! * **Acceleration and jerk** (vehicles only): from finite differences of valid consecutive
//!   positions, `a(t) = (p(t+1) - 2 p(t) + p(t-1)) / dt²` (a vector: longitudinal and lateral)
//!   and `j(t) = (a(t+1) - a(t)) / dt`; their magnitudes are reported.
//! * **Conflict point of a pair** ([`pair_outcome`]): among all pairs of valid samples `(s, u)`
//!   of the two agents whose positions are closer than half the sum of their widths plus 1 m,
//!   the one with the smallest `s + u`: where their paths first meet. The agent that is there
//!   earlier *passes first*.
//! * **Yield**: the pair yields to one another when the agent that passes second reaches the
//!   conflict point after the current step (the order is settled in the future), at least 0.5 s
//!   after the first, and slowed down for it: between 3 s before the first agent's passage and
//!   its own, its speed (from positions) fell below 1 m/s or to at most 75 % of the highest
//!   speed it had earlier in that window. A pair where the second agent starts behind the first on
//!   the line along the first one's initial heading is a leader and its follower, not a yield.
//! * **Route** of a vehicle ([`route_kind`]): from its first to its last valid step, stationary if
//!   it moved less than 3 m; else left (right) if its heading turned by more than 30°
//!   counter-clockwise (clockwise); else a lane change if it ended at least 2.5 m to either
//!   side of the line along its first heading; else straight. Turns still under way at the
//!   scene's end count by the part of them that is inside the scene.
//! * **Signal change in the future**: some signal's state at a step after the current one
//!   differs from its state at the current step.

use super::geometry::{OrientedBox, V2, wrap_angle};
use scene::Scene;
use scene::{AgentKind, Track};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt;

/// What a route looked like within a scene (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RouteKind {
    Stationary,
    Straight,
    Left,
    Right,
    LaneChange,
}

/// How the interacting pair met (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PairOutcome {
    /// Agent index that reached the conflict point first, and its step there.
    pub first: usize,
    pub first_step: usize,
    /// The other agent, and its step at the conflict point.
    pub second: usize,
    pub second_step: usize,
    /// Conflict point (x, y), metres.
    pub point: [f64; 2],
    /// Whether the second agent started behind the first one in its lane (within the threshold
    /// of the line along the first one's initial heading): a follower, not a crossing or merge.
    pub same_path: bool,
    /// Whether the second agent slowed for the first, with the order settled in the future
    /// (never for agents on the same path).
    pub yielded: bool,
}

/// Counts of vehicle routes.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RouteCounts {
    pub stationary: usize,
    pub straight: usize,
    pub left: usize,
    pub right: usize,
    pub lane_change: usize,
}

/// Statistics of a set of scenes (see the module docs for the definitions).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct GenerationStats {
    pub scenes: usize,
    /// Scenes per map (`metadata.map_id`).
    pub scenes_by_map: BTreeMap<String, usize>,
    pub agents: usize,
    pub agents_by_kind: BTreeMap<String, usize>,
    pub min_agents_per_scene: usize,
    pub max_agents_per_scene: usize,
    pub mean_agents_per_scene: f64,
    /// Overlapping pairs of valid agents, summed over all steps of all scenes.
    pub collisions: usize,
    /// Vehicle acceleration magnitude from positions, m/s².
    pub max_abs_accel: f64,
    pub p99_abs_accel: f64,
    /// Vehicle jerk magnitude from positions, m/s³.
    pub max_abs_jerk: f64,
    pub p99_abs_jerk: f64,
    /// Scenes naming an interacting pair.
    pub scenes_with_pair: usize,
    /// Pairs whose paths meet within the scene.
    pub pairs_meeting: usize,
    /// Pairs where the first passage at the conflict point is after the current step.
    pub pairs_decided_in_future: usize,
    /// Pairs that yield to one another.
    pub yielding_pairs: usize,
    /// `yielding_pairs / scenes_with_pair`.
    pub yield_share: f64,
    pub routes: RouteCounts,
    pub scenes_with_signals: usize,
    /// Scenes where some signal changes state after the current step.
    pub signal_change_scenes: usize,
    /// `signal_change_scenes / scenes_with_signals`.
    pub signal_change_share: f64,
    /// Sum of `metadata.extra["redraws"]` where present.
    pub redraws: usize,
}

fn agent_box(scene: &Scene, i: usize, t: usize) -> OrientedBox {
    let a = &scene.agents[i];
    let tr = &a.track;
    OrientedBox::new(V2::new(tr.x[t], tr.y[t]), tr.heading[t] as f64, a.length as f64, a.width as f64)
}

/// Overlapping pairs of valid agents summed over steps: `(step, agent, agent)` for each.
pub fn collisions(scene: &Scene) -> Vec<(usize, usize, usize)> {
    let mut out = Vec::new();
    let n = scene.timing.num_steps;
    for t in 0..n {
        let valid: Vec<usize> =
            (0..scene.agents.len()).filter(|&i| scene.agents[i].track.valid.get(t) == Some(&true)).collect();
        let boxes: Vec<OrientedBox> = valid.iter().map(|&i| agent_box(scene, i, t)).collect();
        for a in 0..valid.len() {
            for b in (a + 1)..valid.len() {
                if boxes[a].overlaps(&boxes[b]) {
                    out.push((t, valid[a], valid[b]));
                }
            }
        }
    }
    out
}

fn pos(tr: &Track, t: usize) -> V2 {
    V2::new(tr.x[t], tr.y[t])
}

fn valid(tr: &Track, t: usize) -> bool {
    tr.valid.get(t) == Some(&true)
}

/// Acceleration vectors of a track from finite differences, by step (where defined).
fn accelerations(tr: &Track, dt: f64) -> Vec<Option<V2>> {
    let n = tr.len();
    (0..n)
        .map(|t| {
            if t == 0 || t + 1 >= n || !(valid(tr, t - 1) && valid(tr, t) && valid(tr, t + 1)) {
                return None;
            }
            let d2 = pos(tr, t + 1) - pos(tr, t) * 2.0 + pos(tr, t - 1);
            Some(d2 * (1.0 / (dt * dt)))
        })
        .collect()
}

/// Magnitudes of the accelerations and jerks of every vehicle of a scene, from positions.
pub fn vehicle_kinematics(scene: &Scene) -> (Vec<f64>, Vec<f64>) {
    let dt = scene.timing.dt as f64;
    let (mut acc, mut jerk) = (Vec::new(), Vec::new());
    for a in scene.agents.iter().filter(|a| a.kind == AgentKind::Vehicle) {
        let av = accelerations(&a.track, dt);
        for t in 0..av.len() {
            if let Some(x) = av[t] {
                acc.push(x.norm());
                if let Some(Some(y)) = av.get(t + 1) {
                    jerk.push(((*y - x) * (1.0 / dt)).norm());
                }
            }
        }
    }
    (acc, jerk)
}

/// Speed at step `t` from positions (central difference where possible).
fn speed(tr: &Track, t: usize, dt: f64) -> Option<f64> {
    if !valid(tr, t) {
        return None;
    }
    let prev = t.checked_sub(1).filter(|&u| valid(tr, u));
    let next = Some(t + 1).filter(|&u| valid(tr, u));
    match (prev, next) {
        (Some(a), Some(b)) => Some(pos(tr, b).dist(pos(tr, a)) / (2.0 * dt)),
        (Some(a), None) => Some(pos(tr, t).dist(pos(tr, a)) / dt),
        (None, Some(b)) => Some(pos(tr, b).dist(pos(tr, t)) / dt),
        (None, None) => None,
    }
}

/// Where and in which order agents `a` and `b` of `scene` meet, and whether they yield to one
/// another (see the module docs). `None` if their paths never come close.
pub fn pair_outcome(scene: &Scene, a: usize, b: usize) -> Option<PairOutcome> {
    let (aa, bb) = (scene.agents.get(a)?, scene.agents.get(b)?);
    let (ta, tb) = (&aa.track, &bb.track);
    let thr = 0.5 * (aa.width as f64 + bb.width as f64) + 1.0;
    let sa: Vec<usize> = ta.valid_steps().collect();
    let sb: Vec<usize> = tb.valid_steps().collect();
    let mut best: Option<(usize, usize)> = None;
    for &s in &sa {
        let p = pos(ta, s);
        for &u in &sb {
            if best.is_some_and(|(bs, bu)| s + u >= bs + bu) {
                break;
            }
            if p.dist(pos(tb, u)) < thr {
                best = Some((s, u));
                break;
            }
        }
    }
    let (s, u) = best?;
    let point = (pos(ta, s) + pos(tb, u)) * 0.5;
    let (first, first_step, second, second_step) = if s <= u { (a, s, b, u) } else { (b, u, a, s) };
    let dt = scene.timing.dt as f64;
    let tr = &scene.agents[second].track;
    let w0 = first_step.saturating_sub((3.0 / dt).round() as usize);
    let mut v_max_before: f64 = 0.0;
    let mut slowed = false;
    for t in w0..=second_step {
        if let Some(v) = speed(tr, t, dt) {
            if v < 1.0 || (v_max_before > 0.0 && v <= 0.75 * v_max_before) {
                slowed = true;
            }
            v_max_before = v_max_before.max(v);
        }
    }
    let settled_in_future = second_step > scene.timing.current_step;
    let apart = (second_step - first_step) as f64 * dt >= 0.5;
    let (tf, ts) = (&scene.agents[first].track, &scene.agents[second].track);
    let same_path = match (tf.valid_steps().next(), ts.valid_steps().next()) {
        (Some(f0), Some(u0)) => {
            let dir = V2::from_angle(tf.heading[f0] as f64);
            let d = pos(ts, u0) - pos(tf, f0);
            d.dot(dir) < 0.0 && dir.cross(d).abs() < thr
        }
        _ => false,
    };
    Some(PairOutcome {
        first,
        first_step,
        second,
        second_step,
        point: [point.x, point.y],
        same_path,
        yielded: slowed && settled_in_future && apart && !same_path,
    })
}

/// The route kind of a track (see the module docs); `None` with fewer than two valid steps.
pub fn route_kind(tr: &Track) -> Option<RouteKind> {
    let steps: Vec<usize> = tr.valid_steps().collect();
    if steps.len() < 2 {
        return None;
    }
    let (f, l) = (steps[0], steps[steps.len() - 1]);
    let travelled: f64 = steps.windows(2).map(|w| pos(tr, w[1]).dist(pos(tr, w[0]))).sum();
    if travelled < 3.0 {
        return Some(RouteKind::Stationary);
    }
    let turn = wrap_angle(tr.heading[l] as f64 - tr.heading[f] as f64);
    let limit = 30f64.to_radians();
    if turn > limit {
        return Some(RouteKind::Left);
    }
    if turn < -limit {
        return Some(RouteKind::Right);
    }
    let lateral = V2::from_angle(tr.heading[f] as f64).cross(pos(tr, l) - pos(tr, f));
    Some(if lateral.abs() >= 2.5 { RouteKind::LaneChange } else { RouteKind::Straight })
}

/// Whether some signal changes state after the current step.
pub fn signal_changes_in_future(scene: &Scene) -> bool {
    let c = scene.timing.current_step;
    scene.signals.iter().any(|s| match s.states.get(c) {
        Some(Some(now)) => s.states.iter().skip(c + 1).any(|x| x.is_some_and(|x| x != *now)),
        _ => false,
    })
}

fn percentile99(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let k = ((v.len() as f64 * 0.99).ceil() as usize).clamp(1, v.len()) - 1;
    v[k]
}

/// Statistics of `scenes` (see the module docs).
pub fn stats(scenes: &[Scene]) -> GenerationStats {
    let mut st = GenerationStats { scenes: scenes.len(), min_agents_per_scene: usize::MAX, ..Default::default() };
    let (mut accs, mut jerks) = (Vec::new(), Vec::new());
    for scene in scenes {
        if let Some(m) = &scene.metadata.map_id {
            *st.scenes_by_map.entry(m.clone()).or_default() += 1;
        }
        st.agents += scene.agents.len();
        st.min_agents_per_scene = st.min_agents_per_scene.min(scene.agents.len());
        st.max_agents_per_scene = st.max_agents_per_scene.max(scene.agents.len());
        for a in &scene.agents {
            *st.agents_by_kind.entry(a.kind.as_str().to_string()).or_default() += 1;
            if a.kind == AgentKind::Vehicle {
                match route_kind(&a.track) {
                    Some(RouteKind::Stationary) => st.routes.stationary += 1,
                    Some(RouteKind::Straight) => st.routes.straight += 1,
                    Some(RouteKind::Left) => st.routes.left += 1,
                    Some(RouteKind::Right) => st.routes.right += 1,
                    Some(RouteKind::LaneChange) => st.routes.lane_change += 1,
                    None => {}
                }
            }
        }
        st.collisions += collisions(scene).len();
        let (a, j) = vehicle_kinematics(scene);
        accs.extend(a);
        jerks.extend(j);
        if let Some([x, y]) = scene.interacting_pair {
            st.scenes_with_pair += 1;
            if let Some(o) = pair_outcome(scene, x, y) {
                st.pairs_meeting += 1;
                if o.first_step > scene.timing.current_step {
                    st.pairs_decided_in_future += 1;
                }
                if o.yielded {
                    st.yielding_pairs += 1;
                }
            }
        }
        if !scene.signals.is_empty() {
            st.scenes_with_signals += 1;
            if signal_changes_in_future(scene) {
                st.signal_change_scenes += 1;
            }
        }
        st.redraws += scene.metadata.extra.get("redraws").and_then(|r| r.parse::<usize>().ok()).unwrap_or(0);
    }
    if scenes.is_empty() {
        st.min_agents_per_scene = 0;
    } else {
        st.mean_agents_per_scene = st.agents as f64 / scenes.len() as f64;
    }
    st.max_abs_accel = accs.iter().copied().fold(0.0, f64::max);
    st.max_abs_jerk = jerks.iter().copied().fold(0.0, f64::max);
    st.p99_abs_accel = percentile99(accs);
    st.p99_abs_jerk = percentile99(jerks);
    st.yield_share = if st.scenes_with_pair > 0 { st.yielding_pairs as f64 / st.scenes_with_pair as f64 } else { 0.0 };
    st.signal_change_share =
        if st.scenes_with_signals > 0 { st.signal_change_scenes as f64 / st.scenes_with_signals as f64 } else { 0.0 };
    st
}

impl fmt::Display for GenerationStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let share = |n: usize, of: usize| if of == 0 { 0.0 } else { 100.0 * n as f64 / of as f64 };
        writeln!(f, "{:<34} {}", "scenes", self.scenes)?;
        for (m, n) in &self.scenes_by_map {
            writeln!(f, "{:<34} {}", format!("  map {m}"), n)?;
        }
        writeln!(
            f,
            "{:<34} {} (per scene {} .. {}, mean {:.1})",
            "agents", self.agents, self.min_agents_per_scene, self.max_agents_per_scene, self.mean_agents_per_scene
        )?;
        for (k, n) in &self.agents_by_kind {
            writeln!(f, "{:<34} {} ({:.1} %)", format!("  {k}"), n, share(*n, self.agents))?;
        }
        writeln!(f, "{:<34} {}", "collisions (pair-steps)", self.collisions)?;
        writeln!(
            f,
            "{:<34} max {:.2}, p99 {:.2}",
            "vehicle |acceleration| m/s²", self.max_abs_accel, self.p99_abs_accel
        )?;
        writeln!(f, "{:<34} max {:.2}, p99 {:.2}", "vehicle |jerk| m/s³", self.max_abs_jerk, self.p99_abs_jerk)?;
        writeln!(f, "{:<34} {}", "scenes with interacting pair", self.scenes_with_pair)?;
        writeln!(
            f,
            "{:<34} {} ({:.1} %)",
            "  paths meet",
            self.pairs_meeting,
            share(self.pairs_meeting, self.scenes_with_pair)
        )?;
        writeln!(
            f,
            "{:<34} {} ({:.1} %)",
            "  first passage in the future",
            self.pairs_decided_in_future,
            share(self.pairs_decided_in_future, self.scenes_with_pair)
        )?;
        writeln!(f, "{:<34} {} ({:.1} %)", "  yield to one another", self.yielding_pairs, 100.0 * self.yield_share)?;
        let r = &self.routes;
        writeln!(
            f,
            "{:<34} straight {}, left {}, right {}, lane change {}, stationary {}",
            "vehicle routes", r.straight, r.left, r.right, r.lane_change, r.stationary
        )?;
        writeln!(
            f,
            "{:<34} {} of {} ({:.1} %)",
            "signal changes in the future",
            self.signal_change_scenes,
            self.scenes_with_signals,
            100.0 * self.signal_change_share
        )?;
        write!(f, "{:<34} {}", "re-draws", self.redraws)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use scene::{Agent, SceneMetadata, SceneSource};
    use scene::{RoadGraph, Timing};

    fn agent(id: &str, kind: AgentKind, f: impl Fn(usize) -> Option<(f64, f64, f32)>) -> Agent {
        let mut track = Track::invalid(91);
        for t in 0..91 {
            if let Some((x, y, h)) = f(t) {
                track.set(t, x, y, 0.8, h, 0.0, 0.0);
            }
        }
        Agent { id: id.into(), kind, length: 4.5, width: 1.9, height: 1.5, track }
    }

    fn scene(agents: Vec<Agent>) -> Scene {
        Scene {
            version: scene::SCENE_FORMAT_VERSION,
            id: "t".into(),
            timing: Timing::WOMD,
            agents,
            av: None,
            to_predict: vec![],
            interacting_pair: Some([0, 1]),
            road_graph: RoadGraph::default(),
            signals: vec![],
            metadata: SceneMetadata::new(SceneSource::Synthetic),
        }
    }

    #[test]
    fn a_car_waiting_for_a_crossing_car_yields() {
        // Car 0 drives east through the origin at 10 m/s, there at step 40. Car 1 comes north,
        // stops short of the crossing from step 20 to 50, then crosses.
        let east = agent("a", AgentKind::Vehicle, |t| Some((-40.0 + t as f64, 0.0, 0.0)));
        let north_y = |t: usize| -> f64 {
            match t {
                0..=20 => -25.0 + 0.8 * t as f64,
                21..=50 => -9.0,
                _ => -9.0 + 0.8 * (t - 50) as f64,
            }
        };
        let north = agent("b", AgentKind::Vehicle, |t| Some((0.0, north_y(t), std::f32::consts::FRAC_PI_2)));
        let s = scene(vec![east, north]);
        let o = pair_outcome(&s, 0, 1).expect("paths cross");
        assert_eq!(o.first, 0);
        assert_eq!(o.second, 1);
        assert!(o.first_step >= 37 && o.first_step <= 40, "{o:?}");
        assert!(o.yielded);
        assert!(collisions(&s).is_empty());
        let st = stats(&[s]);
        assert_eq!(st.yielding_pairs, 1);
        assert_eq!(st.routes.straight, 2);
        assert!(st.max_abs_accel > 5.0, "the stop and start show up: {}", st.max_abs_accel);
    }

    #[test]
    fn cars_that_never_meet_do_not_yield_and_overlaps_are_collisions() {
        let a = agent("a", AgentKind::Vehicle, |t| Some((t as f64, 0.0, 0.0)));
        let b = agent("b", AgentKind::Vehicle, |t| Some((t as f64, 20.0, 0.0)));
        assert!(pair_outcome(&scene(vec![a.clone(), b]), 0, 1).is_none());
        let c = agent("c", AgentKind::Vehicle, |t| Some((t as f64 + 3.0, 0.5, 0.0)));
        let s = scene(vec![a, c]);
        assert_eq!(collisions(&s).len(), 91);
        assert_eq!(stats(&[s]).collisions, 91);
    }

    #[test]
    fn routes_are_classified_by_heading_and_offset() {
        let left = agent("l", AgentKind::Vehicle, |t| {
            let ang = t as f64 / 90.0 * std::f64::consts::FRAC_PI_2;
            Some((20.0 * libm::sin(ang), 20.0 - 20.0 * libm::cos(ang), ang as f32))
        });
        assert_eq!(route_kind(&left.track), Some(RouteKind::Left));
        let right = agent("r", AgentKind::Vehicle, |t| {
            let ang = t as f64 / 90.0 * std::f64::consts::FRAC_PI_2;
            Some((20.0 * libm::sin(ang), -20.0 + 20.0 * libm::cos(ang), -ang as f32))
        });
        assert_eq!(route_kind(&right.track), Some(RouteKind::Right));
        let lc = agent("c", AgentKind::Vehicle, |t| {
            Some((t as f64, if t < 40 { 0.0 } else { 3.5f64.min((t - 40) as f64 * 0.2) }, 0.0))
        });
        assert_eq!(route_kind(&lc.track), Some(RouteKind::LaneChange));
        let parked = agent("p", AgentKind::Vehicle, |t| if t > 5 { Some((1.0, 1.0, 0.3)) } else { None });
        assert_eq!(route_kind(&parked.track), Some(RouteKind::Stationary));
        let ghost = agent("g", AgentKind::Vehicle, |_| None);
        assert_eq!(route_kind(&ghost.track), None);
    }
}
