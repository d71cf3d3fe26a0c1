//! **Ours, not the paper's.** Anchors: the trajectory an anchored decoder
//! ([`crate::ModelConfig::anchored_outputs`]) adds its outputs to, one per future, built from
//! an agent's visible steps only (a goal counts as visible) and, with
//! [`AnchorConfig::follow_lanes`], the static road graph.
//!
//! At and between visible steps every future shares one anchor ([`anchor_at`]). Past the last
//! visible step future `k` goes on at a speed factor of the last speed:
//! - without lanes (or for a vehicle on no lane, or any other agent), in a straight line, constant
//!   velocity scaled by factors evenly spaced from [`AnchorConfig::speed_min`] to
//!   [`AnchorConfig::speed_max`] — or, with [`AnchorConfig::turns`] above 1, on an arc of
//!   constant speed and constant turn rate, future `k` at turn rate `k mod turns` of rates
//!   evenly spaced from `-turn_rate_max` to `turn_rate_max` (a fan of paths, at the same speed
//!   factor as a straight future `k`);
//! - with lanes, along one of the agent's routes ([`LaneGraph::routes`]: up to
//!   [`MAX_ROUTES`], straightest first), route `k mod R`, at the same speed factor as a straight
//!   future `k`, so that a future's speed means the same for every agent and each route gets
//!   slow and fast futures; the agent's offset from the centre line and its heading turn with
//!   the route.
//!
//! Not in the paper (it predicts scene-frame positions directly); the README gives the measured
//! effect of each.

use lane_graph::{LaneGraph, Path};
use scene::AgentKind;
use scene::angle::difference as angle_difference;

pub mod lane_graph;

/// Routes per agent, at most.
pub const MAX_ROUTES: usize = 3;
/// Two routes count as one unless they are this far apart (metres) somewhere along them.
const ROUTE_SEPARATION: f32 = 2.0;

/// How the anchors of one scene are built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnchorConfig {
    /// Futures `F`: one anchor each.
    pub num_futures: usize,
    /// Speed factor of the slowest future.
    pub speed_min: f32,
    /// Speed factor of the fastest future.
    pub speed_max: f32,
    /// Vehicles on a lane follow its routes.
    pub follow_lanes: bool,
    /// Turn rates of the straight futures (1: straight lines only).
    pub turns: usize,
    /// The largest of those turn rates, radians per second (left positive).
    pub turn_rate_max: f32,
}

impl AnchorConfig {
    /// One straight constant-velocity anchor.
    pub fn straight() -> Self {
        AnchorConfig {
            num_futures: 1,
            speed_min: 1.0,
            speed_max: 1.0,
            follow_lanes: false,
            turns: 1,
            turn_rate_max: 0.0,
        }
    }

    /// Turn rate (radians per second) of straight future `k`: level `k mod turns` of rates
    /// evenly spaced from `-turn_rate_max` to `turn_rate_max`, both ends included; 0 for one
    /// level.
    fn turn_rate(&self, k: usize) -> f32 {
        let n = self.turns.max(1);
        if n == 1 { 0.0 } else { self.turn_rate_max * (2.0 * (k % n) as f32 / (n - 1) as f32 - 1.0) }
    }

    /// Speed factor of future `j` of `m`: evenly spaced, both ends included.
    fn speed_factor(&self, j: usize, m: usize) -> f32 {
        let (lo, hi) = (self.speed_min, self.speed_max);
        if m <= 1 { (lo + hi) / 2.0 } else { lo + (hi - lo) * j as f32 / (m - 1) as f32 }
    }
}

/// The anchors of one agent: `[F, T]` of x, y, z, heading (frame), and `[T]` of the seconds to
/// the nearest visible step (0 at a visible step and for an agent with none).
pub(crate) fn future_anchors(
    states: &[AnchorState],
    kind: AgentKind,
    lanes: Option<&LaneGraph>,
    num_steps: usize,
    dt: f32,
    config: &AnchorConfig,
) -> (Vec<[f32; 4]>, Vec<f32>) {
    let f = config.num_futures.max(1);
    let mut anchors = vec![[0.0f32; 4]; f * num_steps];
    let mut gaps = vec![0.0f32; num_steps];
    let last = states.last();
    let routes = match (lanes, last) {
        (Some(lanes), Some(last)) if kind == AgentKind::Vehicle => {
            agent_routes(lanes, last, num_steps.saturating_sub(last.step + 1) as f32 * dt, config)
        }
        _ => Vec::new(),
    };
    let r = routes.len();
    for s in 0..num_steps {
        let (anchor, extrapolated, gap) = anchor_at(states, s, dt);
        let heading = anchor_heading_at(states, s);
        gaps[s] = gap;
        for k in 0..f {
            let factor = config.speed_factor(k, f);
            anchors[k * num_steps + s] = match last {
                Some(last) if r > 0 && s > last.step => {
                    let moved = last.velocity[0].hypot(last.velocity[1]) * factor * (s - last.step) as f32 * dt;
                    along_route(&routes[k % r], last, moved)
                }
                // Past the last visible step `gap` is the seconds since it.
                _ if config.turn_rate(k) != 0.0 && extrapolated != [0.0; 3] => {
                    let angle = config.turn_rate(k) * gap;
                    let turned = turned(extrapolated, angle);
                    let p = [0, 1, 2].map(|c| anchor[c] - extrapolated[c] + turned[c] * factor);
                    [p[0], p[1], p[2], angle_difference(heading + angle, 0.0)]
                }
                _ => {
                    let p = [0, 1, 2].map(|c| anchor[c] + extrapolated[c] * (factor - 1.0));
                    [p[0], p[1], p[2], heading]
                }
            };
        }
    }
    (anchors, gaps)
}

/// A straight displacement `d` (constant velocity for some seconds) bent into the arc of the
/// same length that turns by `angle` radians at a constant rate: `sin(a)/a` of it along `d` and
/// `(1 − cos(a))/a` across it, to the left for a positive angle. `d` itself for no turn.
fn turned(d: [f32; 3], angle: f32) -> [f32; 3] {
    if angle.abs() < 1e-6 {
        return d;
    }
    let (sin, cos) = angle.sin_cos();
    let (along, across) = (sin / angle, (1.0 - cos) / angle);
    [along * d[0] - across * d[1], along * d[1] + across * d[0], d[2]]
}

/// The routes of an agent whose last visible state is `last`, long enough for `horizon` seconds
/// at the fastest speed factor.
fn agent_routes(lanes: &LaneGraph, last: &AnchorState, horizon: f32, config: &AnchorConfig) -> Vec<Path> {
    let speed = last.velocity[0].hypot(last.velocity[1]);
    let heading = last.heading.unwrap_or_else(|| last.velocity[1].atan2(last.velocity[0]));
    let reach = speed * horizon;
    let length = reach * config.speed_max.max(1.0) + 1.0;
    let probes = [reach * config.speed_min, reach, reach * config.speed_max];
    let max_routes = MAX_ROUTES.min(config.num_futures.max(1));
    lanes.routes([last.position[0], last.position[1]], heading, length, &probes, ROUTE_SEPARATION, max_routes)
}

/// The anchor `distance` metres along `route` from `last`: the agent's offset from the route's
/// start and its heading turned by as much as the route turns.
fn along_route(route: &Path, last: &AnchorState, distance: f32) -> [f32; 4] {
    let (start, start_direction) = route.at(0.0);
    let (point, direction) = route.at(distance);
    let turn = angle_difference(direction, start_direction);
    let (sin, cos) = turn.sin_cos();
    let offset = [last.position[0] - start[0], last.position[1] - start[1]];
    let heading = last.heading.unwrap_or(start_direction) + turn;
    let heading = angle_difference(heading, 0.0);
    [
        point[0] + cos * offset[0] - sin * offset[1],
        point[1] + sin * offset[0] + cos * offset[1],
        last.position[2],
        heading,
    ]
}

/// A visible step of an agent, in the scene frame.
#[derive(Debug, Clone, Copy)]
pub(crate) struct AnchorState {
    pub(crate) step: usize,
    pub(crate) position: [f32; 3],
    pub(crate) velocity: [f32; 2],
    /// Absent for a goal given without heading.
    pub(crate) heading: Option<f32>,
}

/// The heading (frame radians) of the last visible step at or before `s` that has one, else of
/// the first after it, else 0.
pub(crate) fn anchor_heading_at(states: &[AnchorState], s: usize) -> f32 {
    let after = states.partition_point(|v| v.step <= s);
    states[..after].iter().rev().chain(&states[after..]).find_map(|v| v.heading).unwrap_or(0.0)
}

/// The anchor at step `s` from the visible states (in time order), the part of it that is
/// extrapolation past the last visible step, and the seconds to the nearest visible step: the
/// visible position itself; between two visible steps a quadratic that leaves the earlier one
/// with its velocity and reaches the later one (the start velocity shortened where it would
/// overshoot and come back); after the last visible step constant velocity; before the first,
/// constant velocity backwards from it; 0 for an agent with none.
pub(crate) fn anchor_at(states: &[AnchorState], s: usize, dt: f32) -> ([f32; 3], [f32; 3], f32) {
    let after = states.partition_point(|v| v.step < s);
    let next = states.get(after);
    let prev = states[..after].last();
    match (prev, next) {
        (_, Some(n)) if n.step == s => (n.position, [0.0; 3], 0.0),
        (Some(p), Some(n)) => {
            let span = (n.step - p.step) as f32 * dt;
            let tau = (s - p.step) as f32 * dt;
            let d = [n.position[0] - p.position[0], n.position[1] - p.position[1]];
            let distance = d[0].hypot(d[1]);
            let speed = p.velocity[0].hypot(p.velocity[1]);
            // Moving backwards at the end happens when the start velocity exceeds 2·d/span.
            let shrink = if speed * span > 2.0 * distance { 2.0 * distance / (speed * span) } else { 1.0 };
            let v = [p.velocity[0] * shrink, p.velocity[1] * shrink];
            let u = tau / span;
            let along = |k: usize| p.position[k] + v[k] * tau + (d[k] - v[k] * span) * u * u;
            let z = p.position[2] + (n.position[2] - p.position[2]) * u;
            ([along(0), along(1), z], [0.0; 3], tau.min(span - tau))
        }
        (Some(p), None) => {
            let tau = (s - p.step) as f32 * dt;
            let moved = [p.velocity[0] * tau, p.velocity[1] * tau];
            ([p.position[0] + moved[0], p.position[1] + moved[1], p.position[2]], [moved[0], moved[1], 0.0], tau)
        }
        (None, Some(n)) => {
            let tau = (n.step - s) as f32 * dt;
            let back = [n.position[0] - n.velocity[0] * tau, n.position[1] - n.velocity[1] * tau, n.position[2]];
            (back, [0.0; 3], tau)
        }
        (None, None) => ([0.0; 3], [0.0; 3], 0.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::frame::SceneFrame;
    use scene::{Polyline, PolylineKind, RoadGraph};

    fn state(step: usize, x: f32, y: f32, vx: f32, vy: f32) -> AnchorState {
        AnchorState { step, position: [x, y, 0.0], velocity: [vx, vy], heading: Some(vy.atan2(vx)) }
    }

    #[test]
    fn anchor_heading_is_the_last_visible_one_else_the_next() {
        let goal = AnchorState { step: 6, position: [5.0, 5.0, 0.0], velocity: [0.0; 2], heading: None };
        let states = [state(2, 0.0, 0.0, 0.0, 1.0), state(3, 0.0, 1.0, 1.0, 0.0), goal];
        assert_eq!(anchor_heading_at(&states, 0), std::f32::consts::FRAC_PI_2);
        assert_eq!(anchor_heading_at(&states, 2), std::f32::consts::FRAC_PI_2);
        assert_eq!(anchor_heading_at(&states, 3), 0.0);
        // A goal without heading keeps the last known one.
        assert_eq!(anchor_heading_at(&states, 8), 0.0);
        assert_eq!(anchor_heading_at(&[goal], 1), 0.0);
    }

    #[test]
    fn anchors_extrapolate_at_constant_velocity_and_mark_it() {
        let states = [state(2, 1.0, 0.0, 2.0, 1.0)];
        assert_eq!(anchor_at(&states, 2, 0.5), ([1.0, 0.0, 0.0], [0.0; 3], 0.0));
        // 3 steps of 0.5 s past the last visible one: 1.5 s at (2, 1) m/s, all extrapolated.
        assert_eq!(anchor_at(&states, 5, 0.5), ([4.0, 1.5, 0.0], [3.0, 1.5, 0.0], 1.5));
        // Before the first visible step: backwards from it, not extrapolation into the future.
        assert_eq!(anchor_at(&states, 0, 0.5), ([-1.0, -1.0, 0.0], [0.0; 3], 1.0));
        assert_eq!(anchor_at(&[], 3, 0.5), ([0.0; 3], [0.0; 3], 0.0));
    }

    #[test]
    fn anchors_bend_towards_a_later_visible_step() {
        // Leaving (0, 0) eastwards at 1 m/s, a goal at (2, 2) four 0.5 s steps later.
        let states = [state(0, 0.0, 0.0, 1.0, 0.0), state(4, 2.0, 2.0, 0.0, 0.0)];
        assert_eq!(anchor_at(&states, 4, 0.5), ([2.0, 2.0, 0.0], [0.0; 3], 0.0));
        // Halfway: x = 0 + 1·1 + (2 − 2)·¼ = 1, y = 0 + 0 + 2·¼ = 0.5; nothing extrapolated.
        let (mid, extrapolated, gap) = anchor_at(&states, 2, 0.5);
        assert!((mid[0] - 1.0).abs() < 1e-6 && (mid[1] - 0.5).abs() < 1e-6, "{mid:?}");
        assert_eq!((extrapolated, gap), ([0.0; 3], 1.0));
        // One step after the start: 0.5 s from it, 1.5 s from the goal.
        assert_eq!(anchor_at(&states, 1, 0.5).2, 0.5);
        // Past the goal: constant velocity from it (zero for a goal).
        assert_eq!(anchor_at(&states, 6, 0.5), ([2.0, 2.0, 0.0], [0.0; 3], 1.0));
    }

    #[test]
    fn anchors_towards_a_near_goal_never_go_past_it_and_back() {
        // 10 m/s towards a goal 5 m ahead, 2 s later: the full start velocity would overshoot.
        let states = [state(0, 0.0, 0.0, 10.0, 0.0), state(20, 5.0, 0.0, 0.0, 0.0)];
        let xs: Vec<f32> = (0..=20).map(|s| anchor_at(&states, s, 0.1).0[0]).collect();
        assert!(xs.windows(2).all(|w| w[1] >= w[0] - 1e-5), "{xs:?}");
        assert!((xs[20] - 5.0).abs() < 1e-6);
    }

    fn lanes() -> LaneGraph {
        // Eastwards to (0, 0), then straight on or a right turn down to (10, −10).
        let lane = |id: i64, points: Vec<[f64; 3]>| Polyline { id, kind: PolylineKind::LaneSurfaceStreet, points };
        let quarter = (0..=16)
            .map(|k| {
                let a = std::f64::consts::FRAC_PI_2 * k as f64 / 16.0;
                [10.0 * a.sin(), -10.0 + 10.0 * a.cos(), 0.0]
            })
            .collect();
        let road = RoadGraph {
            polylines: vec![
                lane(1, vec![[-40.0, 0.0, 0.0], [0.0, 0.0, 0.0]]),
                lane(2, vec![[0.0, 0.0, 0.0], [60.0, 0.0, 0.0]]),
                lane(3, quarter),
            ],
        };
        LaneGraph::new(&road, &SceneFrame { origin: [0.0; 3], heading: 0.0 })
    }

    const SPEEDS: AnchorConfig = AnchorConfig {
        num_futures: 4,
        speed_min: 0.5,
        speed_max: 1.5,
        follow_lanes: true,
        turns: 1,
        turn_rate_max: 0.0,
    };

    #[test]
    fn without_lanes_futures_go_straight_at_evenly_spaced_speed_factors() {
        // Last seen at step 1, (−20, 0) at 10 m/s; 2 s later (step 3 of 1 s).
        let states = [state(0, -30.0, 0.0, 10.0, 0.0), state(1, -20.0, 0.0, 10.0, 0.0)];
        let (anchors, gaps) = future_anchors(&states, AgentKind::Vehicle, None, 4, 1.0, &SPEEDS);
        let xs: Vec<f32> = (0..4).map(|k| anchors[k * 4 + 3][0]).collect();
        // Factors 0.5, 5/6, 7/6, 1.5 of 20 m.
        for (x, want) in xs.iter().zip([-10.0, -20.0 + 50.0 / 3.0, -20.0 + 70.0 / 3.0, 10.0]) {
            assert!((x - want).abs() < 1e-4, "{xs:?}");
        }
        assert_eq!(gaps, vec![0.0, 0.0, 1.0, 2.0]);
        // Visible steps are shared by every future.
        assert!((0..4).all(|k| anchors[k * 4 + 1] == [-20.0, 0.0, 0.0, 0.0]));
    }

    #[test]
    fn straight_futures_fan_out_on_arcs_of_constant_turn_rate() {
        // Three turn rates (−0.5, 0, 0.5 rad/s) over six futures at one speed: 10 m/s east from
        // (0, 0), last seen at step 0; step 2 of 1 s.
        let fan = AnchorConfig { num_futures: 6, follow_lanes: false, turns: 3, turn_rate_max: 0.5, ..SPEEDS };
        let fan = AnchorConfig { speed_min: 1.0, speed_max: 1.0, ..fan };
        let states = [state(0, 0.0, 0.0, 10.0, 0.0)];
        let (anchors, gaps) = future_anchors(&states, AgentKind::Pedestrian, None, 3, 1.0, &fan);
        assert_eq!(gaps, vec![0.0, 1.0, 2.0]);
        let at = |k: usize, s: usize| anchors[k * 3 + s];
        // Future 1 (and 4) is the middle level: straight on, 20 m.
        assert_eq!(at(1, 2), [20.0, 0.0, 0.0, 0.0]);
        assert_eq!(at(1, 2), at(4, 2));
        // Future 2 turns left at 0.5 rad/s: after 2 s on the circle of radius v/ω = 20 m about
        // (0, 20), heading 1 rad, 20 m of arc from the start.
        let [x, y, _, h] = at(2, 2);
        assert!((x - 20.0 * 1f32.sin()).abs() < 1e-3 && (y - 20.0 * (1.0 - 1f32.cos())).abs() < 1e-3, "{:?}", at(2, 2));
        assert!((h - 1.0).abs() < 1e-5 && (x.hypot(y - 20.0) - 20.0).abs() < 1e-3);
        // … and after 1 s half as far round.
        let [x, y, _, h] = at(2, 1);
        assert!((x - 20.0 * 0.5f32.sin()).abs() < 1e-3 && (y - 20.0 * (1.0 - 0.5f32.cos())).abs() < 1e-3);
        assert!((h - 0.5).abs() < 1e-5);
        // Future 0 is its mirror image, to the right.
        let (l, r) = (at(2, 2), at(0, 2));
        assert!((l[0] - r[0]).abs() < 1e-5 && (l[1] + r[1]).abs() < 1e-5 && (l[3] + r[3]).abs() < 1e-5, "{l:?} {r:?}");
        // The visible step is every future's.
        assert!((0..6).all(|k| at(k, 0) == [0.0, 0.0, 0.0, 0.0]));
        // One turn level is the straight fan of speeds, exactly.
        let one = AnchorConfig { turns: 1, ..fan };
        let straight = AnchorConfig { turn_rate_max: 0.0, ..fan };
        let (a, _) = future_anchors(&states, AgentKind::Pedestrian, None, 3, 1.0, &one);
        let (b, _) = future_anchors(&states, AgentKind::Pedestrian, None, 3, 1.0, &straight);
        assert!(a == b && a.iter().all(|p| p[1] == 0.0 && p[3] == 0.0));
    }

    #[test]
    fn a_fan_leaves_lane_routes_and_a_goal_path_as_they_are() {
        let lanes = lanes();
        let fan = AnchorConfig { turns: 3, turn_rate_max: 0.5, ..SPEEDS };
        let states = [state(1, -20.0, 0.5, 10.0, 0.0)];
        let on_lane = |c: &AnchorConfig| future_anchors(&states, AgentKind::Vehicle, Some(&lanes), 4, 1.0, c).0;
        assert_eq!(on_lane(&fan), on_lane(&SPEEDS));
        // Towards a goal (a later visible step) and standing at it after: nothing to turn.
        let goal = AnchorState { step: 2, position: [-5.0, 0.0, 0.0], velocity: [0.0; 2], heading: None };
        let towards = [states[0], goal];
        let no_lanes = |c: &AnchorConfig| future_anchors(&towards, AgentKind::Pedestrian, None, 4, 1.0, c).0;
        assert_eq!(no_lanes(&fan), no_lanes(&SPEEDS));
    }

    #[test]
    fn with_lanes_futures_follow_each_branch_at_their_speeds() {
        let lanes = lanes();
        let states = [state(1, -20.0, 0.5, 10.0, 0.0)];
        let (anchors, _) = future_anchors(&states, AgentKind::Vehicle, Some(&lanes), 4, 1.0, &SPEEDS);
        let at = |k: usize, s: usize| anchors[k * 4 + s];
        // Two routes (straight first): futures 0 and 2 straight on at factors 0.5 and 7/6,
        // 1 and 3 round the bend at 5/6 and 1.5.
        // Future 0: 0.5 · 10 m/s · 2 s = 10 m on, 0.5 m left of the centre line.
        let [x, y, _, h] = at(0, 3);
        assert!((x + 10.0).abs() < 1e-3 && (y - 0.5).abs() < 1e-3 && h.abs() < 1e-4, "{:?}", at(0, 3));
        // Future 2: 7/6 · 20 m on.
        assert!((at(2, 3)[0] - (-20.0 + 70.0 / 3.0)).abs() < 1e-3, "{:?}", at(2, 3));
        // Future 3: the right turn at 1.5 (30 m: 20 to the junction, 10 round the bend), heading
        // turned by 1 rad and the 0.5 m offset turned with it.
        let [x, y, _, h] = at(3, 3);
        let a = 1.0f32;
        let want = [10.0 * a.sin() + 0.5 * a.sin(), -10.0 + 10.0 * a.cos() + 0.5 * a.cos()];
        assert!((x - want[0]).abs() < 0.05 && (y - want[1]).abs() < 0.05, "{:?} vs {want:?}", at(3, 3));
        assert!((h + a).abs() < 0.06, "{h}");
        // Future 1 takes the turn at 5/6, still before the junction after 16.7 m.
        assert!((at(1, 3)[0] - (-20.0 + 50.0 / 3.0)).abs() < 1e-3, "{:?}", at(1, 3));
        // Only vehicles follow lanes.
        for kind in [AgentKind::Pedestrian, AgentKind::Cyclist] {
            let (straight, _) = future_anchors(&states, kind, Some(&lanes), 4, 1.0, &SPEEDS);
            assert!((straight[3][0] - (-20.0 + 10.0)).abs() < 1e-4, "{kind:?}: {:?}", straight[3]);
        }
    }
}
