//! **Ours, not the paper's.** The lane graph of a scene's static road graph, for lane-following anchors
//! ([`crate::input::InputConfig::lane_anchors`]): lane centre lines (every polyline of the
//! [`PolylineFamily::Lane`] family, points in travel order) in the scene frame, each joined to
//! the lanes that start where it ends, and the routes an agent on a lane can take from where it
//! is: along its lane, then every branch at each lane end (straight, left, right at a junction).
//!
//! Not in the paper, which predicts scene-frame positions directly; it reads only the static
//! road graph, which every task shows, so masks and the no-leakage property are unchanged.

use crate::input::frame::SceneFrame;
use scene::angle::difference as angle_difference;
use scene::{PolylineFamily, RoadGraph};

/// A lane starts where another ends when its first point is this close to the other's last.
const JOIN_DISTANCE: f32 = 1.0;
/// … and their directions there differ by at most this (radians).
const JOIN_ANGLE: f32 = std::f32::consts::FRAC_PI_3;
/// An agent is on a lane when it is at most this far from the centre line (metres; a cyclist
/// rides at the lane edge) …
const MATCH_DISTANCE: f32 = 2.5;
/// … and heads along it within this angle (radians).
const MATCH_ANGLE: f32 = std::f32::consts::FRAC_PI_4;
/// Lanes whose match cost is within this of the best one are all starts of routes (overlapping
/// junction lanes that start at the same point).
const MATCH_SLACK: f32 = 1.0;
/// At most this many routes are followed before the most distinct are chosen.
const MAX_EXPLORED: usize = 16;
/// At most this many lanes in one route.
const MAX_LANES: usize = 24;

/// A polyline with its cumulative arc length.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    points: Vec<[f32; 2]>,
    /// `arc[i]`: metres from the first point to point `i`.
    arc: Vec<f32>,
}

fn direction(a: [f32; 2], b: [f32; 2]) -> f32 {
    (b[1] - a[1]).atan2(b[0] - a[0])
}

impl Path {
    /// The path through `points`, repeated points dropped. `None` with fewer than two distinct.
    pub fn new(points: impl IntoIterator<Item = [f32; 2]>) -> Option<Path> {
        let mut path = Path { points: Vec::new(), arc: Vec::new() };
        for p in points {
            path.push(p);
        }
        (path.points.len() >= 2).then_some(path)
    }

    fn push(&mut self, p: [f32; 2]) {
        match self.points.last() {
            None => self.arc.push(0.0),
            Some(q) => {
                let step = (p[0] - q[0]).hypot(p[1] - q[1]);
                if step < 1e-3 {
                    return;
                }
                self.arc.push(self.arc[self.arc.len() - 1] + step);
            }
        }
        self.points.push(p);
    }

    /// Total length in metres.
    pub fn length(&self) -> f32 {
        self.arc.last().copied().unwrap_or(0.0)
    }

    /// The point `s` metres along the path and the path's direction there; before the start and
    /// past the end, the first or last segment's straight line continued.
    pub fn at(&self, s: f32) -> ([f32; 2], f32) {
        let n = self.points.len();
        let i = self.arc.partition_point(|&a| a <= s).clamp(1, n - 1);
        let (a, b) = (self.points[i - 1], self.points[i]);
        let (s0, s1) = (self.arc[i - 1], self.arc[i]);
        let u = (s - s0) / (s1 - s0);
        ([a[0] + (b[0] - a[0]) * u, a[1] + (b[1] - a[1]) * u], direction(a, b))
    }

    /// The closest point to `p` whose segment heads within [`MATCH_ANGLE`] of `heading`: its
    /// arc length, its distance from `p` and the angle between the two directions.
    fn project(&self, p: [f32; 2], heading: f32) -> Option<(f32, f32, f32)> {
        let mut best: Option<(f32, f32, f32)> = None;
        for (i, w) in self.points.windows(2).enumerate() {
            let (a, b) = (w[0], w[1]);
            let angle = angle_difference(direction(a, b), heading).abs();
            if angle > MATCH_ANGLE {
                continue;
            }
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let len2 = dx * dx + dy * dy;
            let u = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0);
            let distance = (a[0] + dx * u - p[0]).hypot(a[1] + dy * u - p[1]);
            if best.is_none_or(|(_, d, _)| distance < d) {
                best = Some((self.arc[i] + u * (self.arc[i + 1] - self.arc[i]), distance, angle));
            }
        }
        best
    }

    fn end_direction(&self) -> f32 {
        let n = self.points.len();
        direction(self.points[n - 2], self.points[n - 1])
    }

    fn start_direction(&self) -> f32 {
        direction(self.points[0], self.points[1])
    }
}

/// The lanes of a scene in its frame and how they join.
#[derive(Debug, Clone, Default)]
pub struct LaneGraph {
    lanes: Vec<Path>,
    /// `successors[i]`: the lanes that start where lane `i` ends.
    successors: Vec<Vec<usize>>,
}

impl LaneGraph {
    /// The lane graph of `road_graph`, in `frame`.
    pub fn new(road_graph: &RoadGraph, frame: &SceneFrame) -> LaneGraph {
        let lanes: Vec<Path> = road_graph
            .polylines
            .iter()
            .filter(|p| p.kind.family() == PolylineFamily::Lane)
            .filter_map(|p| {
                Path::new(p.points.iter().map(|q| {
                    let q = frame.to_frame(*q);
                    [q[0], q[1]]
                }))
            })
            .collect();
        let successors = lanes
            .iter()
            .enumerate()
            .map(|(i, lane)| {
                let end = lane.points[lane.points.len() - 1];
                let heading = lane.end_direction();
                (0..lanes.len())
                    .filter(|&j| j != i)
                    .filter(|&j| {
                        let start = lanes[j].points[0];
                        (start[0] - end[0]).hypot(start[1] - end[1]) <= JOIN_DISTANCE
                            && angle_difference(lanes[j].start_direction(), heading).abs() <= JOIN_ANGLE
                    })
                    .collect()
            })
            .collect();
        LaneGraph { lanes, successors }
    }

    /// The routes from `position` heading `heading` that are at least `length` metres long (a
    /// lane that leads nowhere is continued straight), at most `max_routes`, straightest first,
    /// each starting at `position`'s projection on its first lane: none where the agent is on
    /// no lane. Two routes count as one where they stay within `min_separation` metres of each
    /// other at `probes` metres along them.
    pub fn routes(
        &self,
        position: [f32; 2],
        heading: f32,
        length: f32,
        probes: &[f32],
        min_separation: f32,
        max_routes: usize,
    ) -> Vec<Path> {
        let matches: Vec<(usize, f32, f32)> = self
            .lanes
            .iter()
            .enumerate()
            .filter_map(|(i, lane)| lane.project(position, heading).map(|(s, d, angle)| (i, s, d, angle)))
            .filter(|&(_, _, d, _)| d <= MATCH_DISTANCE)
            .map(|(i, s, d, angle)| (i, s, d + 2.0 * angle))
            .collect();
        let Some(best) = matches.iter().map(|m| m.2).min_by(f32::total_cmp) else { return Vec::new() };
        let mut explored: Vec<Path> = Vec::new();
        for &(lane, start, _) in matches.iter().filter(|m| m.2 <= best + MATCH_SLACK) {
            let (p, _) = self.lanes[lane].at(start);
            let mut points = vec![p];
            points.extend(
                self.lanes[lane].points.iter().zip(&self.lanes[lane].arc).filter(|(_, a)| **a > start).map(|(q, _)| *q),
            );
            let remaining = length - (self.lanes[lane].length() - start);
            self.explore(lane, points, remaining, 1, &mut explored);
        }
        let turn = |p: &Path| angle_difference(p.end_direction(), p.start_direction()).abs();
        explored.sort_by(|a, b| turn(a).total_cmp(&turn(b)));
        let mut chosen: Vec<Path> = Vec::new();
        for route in explored {
            if chosen.len() == max_routes {
                break;
            }
            let distinct = |other: &Path| {
                probes.iter().any(|&s| {
                    let (p, q) = (route.at(s).0, other.at(s).0);
                    (p[0] - q[0]).hypot(p[1] - q[1]) >= min_separation
                })
            };
            if chosen.iter().all(distinct) {
                chosen.push(route);
            }
        }
        chosen
    }

    /// Depth-first: extends `points` (ending on `lane`) through every successor until
    /// `remaining` metres are covered, pushing each finished route onto `out`.
    fn explore(&self, lane: usize, points: Vec<[f32; 2]>, remaining: f32, depth: usize, out: &mut Vec<Path>) {
        if out.len() >= MAX_EXPLORED {
            return;
        }
        let next = &self.successors[lane];
        if remaining <= 0.0 || next.is_empty() || depth >= MAX_LANES {
            if let Some(path) = Path::new(points) {
                out.push(path);
            }
            return;
        }
        for &j in next {
            let mut extended = points.clone();
            extended.extend(&self.lanes[j].points);
            self.explore(j, extended, remaining - self.lanes[j].length(), depth + 1, out);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use scene::{Polyline, PolylineKind};

    fn lane(id: i64, points: &[[f64; 2]]) -> Polyline {
        Polyline {
            id,
            kind: PolylineKind::LaneSurfaceStreet,
            points: points.iter().map(|p| [p[0], p[1], 0.0]).collect(),
        }
    }

    /// An approach lane eastwards to (0, 0), then straight on to (20, 0) or a right turn down to
    /// (10, −10), and a lane the other way that must not be joined.
    fn junction() -> LaneGraph {
        let quarter: Vec<[f64; 2]> = (0..=8)
            .map(|k| {
                let a = std::f64::consts::FRAC_PI_2 * k as f64 / 8.0;
                [10.0 * a.sin(), -10.0 + 10.0 * a.cos()]
            })
            .collect();
        let road = RoadGraph {
            polylines: vec![
                lane(1, &[[-30.0, 0.0], [-15.0, 0.0], [0.0, 0.0]]),
                lane(2, &[[0.0, 0.0], [20.0, 0.0]]),
                lane(3, &quarter),
                lane(4, &[[0.0, 3.5], [-30.0, 3.5]]),
                Polyline {
                    id: 5,
                    kind: PolylineKind::RoadEdgeBoundary,
                    points: vec![[-30.0, -2.0, 0.0], [0.0, -2.0, 0.0]],
                },
            ],
        };
        LaneGraph::new(&road, &SceneFrame { origin: [0.0; 3], heading: 0.0 })
    }

    #[test]
    fn lanes_join_where_one_ends_and_the_next_starts_the_same_way() {
        let graph = junction();
        assert_eq!(graph.lanes.len(), 4, "the road edge is not a lane");
        assert_eq!(graph.successors[0], vec![1, 2]);
        assert!(graph.successors[3].is_empty(), "the opposite lane ends where it ends");
    }

    #[test]
    fn an_agent_on_a_lane_gets_every_branch_straightest_first() {
        let graph = junction();
        let routes = graph.routes([-10.0, 0.4], 0.05, 30.0, &[10.0, 25.0], 1.5, 3);
        assert_eq!(routes.len(), 2);
        // Each starts at the agent's projection on the lane.
        assert_eq!(routes[0].at(0.0).0, [-10.0, 0.0]);
        // 25 m along: straight on at (15, 0); round the right turn at (10, −5).
        let (p, h) = routes[0].at(25.0);
        assert!((p[0] - 15.0).abs() < 1e-3 && p[1].abs() < 1e-3 && h.abs() < 1e-3, "{p:?} {h}");
        let (p, h) = routes[1].at(10.0 + std::f32::consts::FRAC_PI_2 * 10.0);
        assert!((p[0] - 10.0).abs() < 0.2 && (p[1] + 10.0).abs() < 0.2, "{p:?}");
        assert!((h + std::f32::consts::FRAC_PI_2).abs() < 0.2, "{h}");
        // Past the end of a lane that leads nowhere: its last direction, continued.
        let (p, _) = routes[0].at(40.0);
        assert!((p[0] - 30.0).abs() < 1e-3, "{p:?}");
    }

    #[test]
    fn an_agent_off_the_lanes_or_against_them_gets_no_route() {
        let graph = junction();
        assert!(graph.routes([-10.0, 10.0], 0.0, 30.0, &[10.0], 1.5, 3).is_empty(), "6.5 m from any lane");
        let against = graph.routes([-10.0, 0.0], std::f32::consts::PI, 30.0, &[10.0], 1.5, 3);
        assert!(against.is_empty(), "heading west on the eastbound lane, 3.5 m from the westbound one");
        let westbound = graph.routes([-10.0, 3.0], std::f32::consts::PI, 30.0, &[10.0], 1.5, 3);
        assert_eq!(westbound.len(), 1);
    }

    #[test]
    fn routes_that_stay_together_count_once() {
        let graph = junction();
        // Within 1.5 m at 5 m along (before the junction), the two branches are one route.
        assert_eq!(graph.routes([-10.0, 0.0], 0.0, 30.0, &[5.0], 1.5, 3).len(), 1);
        assert_eq!(graph.routes([-10.0, 0.0], 0.0, 30.0, &[10.0, 25.0], 1.5, 1).len(), 1);
    }
}
