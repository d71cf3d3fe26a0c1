//! Geometry of a four-way intersection, shared by the signalised and the unsignalised layout.
//!
//! Four arms at right angles, numbered counter-clockwise: 0 comes from the south (traffic on it
//! heads north), 1 from the east, 2 from the north, 3 from the west. Everything is built for
//! arm 0 in its own frame and turned by exact quarter rotations. Right-hand traffic: inbound
//! lanes lie east of arm 0's centre line. From an arm, a left turn exits on arm +3, straight on
//! arm +2 and a right turn on arm +1. Lane connectors start at the stop line of the inbound lane
//! and end where the outbound lane of the exit arm starts (the same distance out), so that every
//! movement is its own polyline. Corners are kerb arcs; a crosswalk crosses each arm between the
//! corner and the stop line; pedestrians walk along the sidewalks and across the crosswalks.

use super::super::geometry::{Path, PathBuilder, V2, straight};
use super::super::network::{Curb, RouteSpec, SegId, Turn};
use super::{Entry, MapBuilder, line_points};
use scene::PolylineKind;

/// Dimensions of an intersection, metres.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Dims {
    /// Lanes per direction on every arm.
    pub lanes: usize,
    pub lane_w: f64,
    pub corner_r: f64,
    /// Length of each arm beyond its stop line.
    pub arm_len: f64,
    pub crosswalk_w: f64,
    /// Distance from the outer edge of the crosswalk back to the stop line.
    pub stop_setback: f64,
    /// Distance from the kerb to the middle of the sidewalk.
    pub sidewalk: f64,
}

impl Dims {
    /// Half width of the carriageway.
    pub fn half_width(&self) -> f64 {
        self.lanes as f64 * self.lane_w
    }

    /// Distance from the centre to the inner edge of the crosswalks (where kerbs turn).
    pub fn crosswalk_inner(&self) -> f64 {
        self.half_width() + self.corner_r
    }

    pub fn crosswalk_outer(&self) -> f64 {
        self.crosswalk_inner() + self.crosswalk_w
    }

    /// Distance from the centre to the stop lines (where lanes meet connectors).
    pub fn stop(&self) -> f64 {
        self.crosswalk_outer() + self.stop_setback
    }

    pub fn far(&self) -> f64 {
        self.stop() + self.arm_len
    }
}

/// One movement from an inbound lane: the turn, the outbound lane index on the exit arm, its
/// relative demand and whether cyclists take it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Movement {
    pub turn: Turn,
    pub exit_lane: usize,
    pub weight: f64,
    pub cyclists: bool,
}

/// Handles to what [`build`] made.
#[derive(Clone, Debug)]
pub(crate) struct Intersection {
    /// Inbound lane segments per arm, inner first.
    pub inbound: Vec<Vec<SegId>>,
    pub entries: Vec<Entry>,
}

fn exit_arm(arm: usize, turn: Turn) -> usize {
    match turn {
        Turn::Left => (arm + 3) % 4,
        Turn::Straight | Turn::Walk => (arm + 2) % 4,
        Turn::Right => (arm + 1) % 4,
    }
}

/// Builds lanes, connectors, routes, road lines, edges, crosswalks and walkways.
/// `movements(lane)` lists the movements from inbound lane `lane` (0 = inner); `rates(lane)` is
/// the arrival rate range of that lane; `walk_signal` makes pedestrians wait for the walk phase.
pub(crate) fn build(
    b: &mut MapBuilder,
    d: &Dims,
    movements: &dyn Fn(usize) -> Vec<Movement>,
    rates: &dyn Fn(usize) -> (f64, f64),
    walk_signal: bool,
) -> Intersection {
    let (w, hw, far, stop) = (d.lane_w, d.half_width(), d.far(), d.stop());
    let up = V2::new(0.0, 1.0);
    let down = V2::new(0.0, -1.0);
    let lane_x = |i: usize| (i as f64 + 0.5) * w;

    let mut inbound = vec![Vec::new(); 4];
    let mut outbound = vec![Vec::new(); 4];
    for arm in 0..4 {
        for i in 0..d.lanes {
            let x = lane_x(i);
            inbound[arm].push(b.lane(straight(V2::new(x, -far).rot90(arm), V2::new(x, -stop).rot90(arm))));
        }
        for i in 0..d.lanes {
            let x = -lane_x(i);
            outbound[arm].push(b.lane(straight(V2::new(x, -stop).rot90(arm), V2::new(x, -far).rot90(arm))));
        }
    }

    let mut entries = Vec::new();
    for (arm, lanes) in inbound.iter().enumerate() {
        for (lane, &in_seg) in lanes.iter().enumerate() {
            let mut routes = Vec::new();
            for m in movements(lane) {
                let ex = exit_arm(arm, m.turn);
                let start = V2::new(lane_x(lane), -stop).rot90(arm);
                let end = V2::new(-lane_x(m.exit_lane), -stop).rot90(ex);
                let path = match m.turn {
                    Turn::Straight | Turn::Walk => straight(start, end),
                    Turn::Left | Turn::Right => {
                        PathBuilder::new(start, up.rot90(arm)).turn_to(end, down.rot90(ex)).build()
                    }
                };
                let conn = b.lane(path);
                routes.push(b.net.add_route(RouteSpec {
                    segs: vec![in_seg, conn, outbound[ex][m.exit_lane]],
                    turn: m.turn,
                    arm,
                    weight: m.weight,
                    cyclists: m.cyclists,
                    curb: None,
                    dead_end: false,
                }));
            }
            entries.push(Entry { routes, rate: rates(lane), walk: false, arm });
        }
    }

    // Road lines.
    for arm in 0..4 {
        let r = |p: V2| p.rot90(arm);
        let centre = line_points(r(V2::new(0.0, -stop)), r(V2::new(0.0, -far)), 2.0);
        b.add_feature(PolylineKind::RoadLineSolidDoubleYellow, &centre);
        for i in 1..d.lanes {
            let x = i as f64 * w;
            b.add_feature(
                PolylineKind::RoadLineBrokenSingleWhite,
                &line_points(r(V2::new(x, -far)), r(V2::new(x, -stop)), 2.0),
            );
            b.add_feature(
                PolylineKind::RoadLineBrokenSingleWhite,
                &line_points(r(V2::new(-x, -stop)), r(V2::new(-x, -far)), 2.0),
            );
        }
    }

    // Kerbs: one road edge per corner, from arm `arm`'s right kerb round to arm `arm + 1`'s left kerb.
    let c0 = d.crosswalk_inner();
    let c1 = d.crosswalk_outer();
    for arm in 0..4 {
        let mut pts = line_points(V2::new(hw, -far), V2::new(hw, -c0), 2.0);
        let centre = V2::new(c0, -c0);
        let n = 12;
        for k in 1..n {
            let ang = std::f64::consts::PI - std::f64::consts::FRAC_PI_2 * k as f64 / n as f64;
            pts.push(centre + V2::from_angle(ang) * d.corner_r);
        }
        pts.extend(line_points(V2::new(c0, -hw), V2::new(far, -hw), 2.0));
        let pts: Vec<V2> = pts.into_iter().map(|p| p.rot90(arm)).collect();
        b.add_feature(PolylineKind::RoadEdgeBoundary, &pts);
    }

    // Crosswalks.
    for arm in 0..4 {
        let poly: Vec<V2> = [V2::new(-hw, -c0), V2::new(hw, -c0), V2::new(hw, -c1), V2::new(-hw, -c1)]
            .iter()
            .map(|p| p.rot90(arm))
            .collect();
        b.add_feature(PolylineKind::Crosswalk, &poly);
    }

    // Walkways: along the sidewalk towards the crosswalk, across (keeping right), and away
    // along the far sidewalk. Two directions per crosswalk, 1.2 m apart.
    let yc = -(c0 + c1) / 2.0;
    let sw = hw + d.sidewalk;
    let approach = 25.0;
    let corner = 1.5;
    for arm in 0..4 {
        for dir in [1.0, -1.0] {
            // `dir` = +1 walks towards +x (local), on the south half of the crosswalk.
            let y1 = yc - 0.6 * dir;
            let x_from = -dir * (sw - 0.6 * dir);
            let x_to = dir * (sw - 0.6 * dir);
            let local = PathBuilder::new(V2::new(x_from, y1 - corner - approach), up)
                .line_to(V2::new(x_from, y1 - corner))
                .turn_to(V2::new(x_from + dir * corner, y1), V2::new(dir, 0.0))
                .line_to(V2::new(x_to - dir * corner, y1))
                .turn_to(V2::new(x_to, y1 - corner), down)
                .line_to(V2::new(x_to, y1 - corner - approach))
                .build();
            let (kerb, kerb_end) = kerb_positions(&local, hw);
            let world = local.rotated(arm);
            let seg = b.walkway(world);
            let route = b.net.add_route(RouteSpec {
                segs: vec![seg],
                turn: Turn::Walk,
                arm,
                weight: 1.0,
                cyclists: false,
                curb: Some(Curb { s: kerb, end: kerb_end, axis: if walk_signal { Some((arm + 1) % 2) } else { None } }),
                dead_end: false,
            });
            entries.push(Entry { routes: vec![route], rate: (0.008, 0.03), walk: true, arm });
        }
    }

    Intersection { inbound, entries }
}

/// Arc lengths at which a local-frame walkway steps onto and off the carriageway.
fn kerb_positions(path: &Path, half_width: f64) -> (f64, f64) {
    let on_road = |s: f64| path.eval(s).p.x.abs() <= half_width;
    let n = (path.len() / 0.05) as usize;
    let first = (0..=n).map(|k| k as f64 * 0.05).find(|&s| on_road(s)).unwrap_or(path.len());
    let last = (0..=n).rev().map(|k| k as f64 * 0.05).find(|&s| on_road(s)).unwrap_or(first);
    (first, last)
}
