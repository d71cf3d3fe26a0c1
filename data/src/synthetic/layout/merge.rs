//! A four-lane arterial (two lanes each way, x from -110 m to 110 m) with an on-ramp from the
//! south-west. The ramp joins a parallel acceleration lane that ends (a lane drop) at x = 65 m:
//! ramp vehicles must change into the right eastbound lane, accepting a gap in its traffic;
//! main-lane drivers may let them in (slow down, or move to the left lane) or not. Main-lane
//! drivers also change lanes at will (to pass slower vehicles, or back to the right).
//! Pedestrians walk the sidewalks; cyclists ride at the right edge of the westbound outer lane.

use super::super::geometry::{PathBuilder, V2, straight};
use super::super::network::{LaneChangeOption, RouteSpec, Turn};
use super::{Entry, LayoutMap, MapBuilder, line_points};
use crate::synthetic::Layout;
use scene::PolylineKind;

/// Speed limit, m/s (60 km/h).
const SPEED_LIMIT: f64 = 16.7;

const X0: f64 = -110.0;
const X1: f64 = 110.0;
/// Where the ramp joins the acceleration lane.
const JOIN_X: f64 = -20.0;
/// Where the acceleration lane's centre line ends.
const DROP_X: f64 = 65.0;
/// Where the taper of the dropped lane starts and ends.
const TAPER: (f64, f64) = (50.0, 80.0);

pub(super) fn build() -> LayoutMap {
    let mut b = MapBuilder::new();
    let east = V2::new(1.0, 0.0);
    let e_left = b.lane(straight(V2::new(X0, -1.75), V2::new(X1, -1.75)));
    let e_right = b.lane(straight(V2::new(X0, -5.25), V2::new(X1, -5.25)));
    let w_left = b.lane(straight(V2::new(X1, 1.75), V2::new(X0, 1.75)));
    let w_right = b.lane(straight(V2::new(X1, 5.25), V2::new(X0, 5.25)));
    // The ramp: a straight at 10° into a gentle bend that meets the acceleration lane tangentially.
    let dir = V2::from_angle(10f64.to_radians());
    let corner = V2::new(JOIN_X - 25.0, -8.75);
    let bend_start = corner - dir * 25.0;
    let ramp_start = bend_start - dir * ((bend_start.x - X0) / dir.x);
    let ramp_path = PathBuilder::new(ramp_start, dir).line_to(bend_start).turn_to(V2::new(JOIN_X, -8.75), east).build();
    let ramp_len = ramp_path.len();
    let ramp = b.lane(ramp_path.clone());
    let accel = b.lane(straight(V2::new(JOIN_X, -8.75), V2::new(DROP_X, -8.75)));

    let route = |b: &mut MapBuilder, segs: Vec<usize>, arm: usize, cyclists: bool, dead_end: bool| {
        b.net.add_route(RouteSpec { segs, turn: Turn::Straight, arm, weight: 1.0, cyclists, curb: None, dead_end })
    };
    let r_el = route(&mut b, vec![e_left], 0, false, false);
    let r_er = route(&mut b, vec![e_right], 0, false, false);
    let r_wl = route(&mut b, vec![w_left], 1, false, false);
    let r_wr = route(&mut b, vec![w_right], 1, true, false);
    let r_ramp = route(&mut b, vec![ramp, accel], 2, false, true);
    let main_len = X1 - X0;
    for (from, to) in [(r_el, r_er), (r_er, r_el), (r_wl, r_wr), (r_wr, r_wl)] {
        b.net.add_lane_change(
            from,
            LaneChangeOption { target: to, delta: 0.0, from: 15.0, to: main_len - 50.0, mandatory: false },
        );
    }
    // Acceleration lane coordinate s_a (from JOIN_X) is main-lane coordinate s_a + (JOIN_X - X0).
    b.net.add_lane_change(
        r_ramp,
        LaneChangeOption {
            target: r_er,
            delta: (JOIN_X - X0) - ramp_len,
            from: ramp_len + 3.0,
            to: ramp_len + (DROP_X - JOIN_X) - 1.0,
            mandatory: true,
        },
    );

    // Road lines and edges.
    b.add_feature(PolylineKind::RoadLineSolidDoubleYellow, &line_points(V2::new(X0, 0.0), V2::new(X1, 0.0), 2.0));
    b.add_feature(PolylineKind::RoadLineBrokenSingleWhite, &line_points(V2::new(X0, -3.5), V2::new(X1, -3.5), 2.0));
    b.add_feature(PolylineKind::RoadLineBrokenSingleWhite, &line_points(V2::new(X1, 3.5), V2::new(X0, 3.5), 2.0));
    b.add_feature(
        PolylineKind::RoadLineSolidSingleWhite,
        &line_points(V2::new(JOIN_X - 5.0, -7.0), V2::new(JOIN_X + 10.0, -7.0), 2.0),
    );
    b.add_feature(
        PolylineKind::RoadLineBrokenSingleWhite,
        &line_points(V2::new(JOIN_X + 10.0, -7.0), V2::new(DROP_X, -7.0), 2.0),
    );
    b.add_feature(PolylineKind::RoadEdgeBoundary, &line_points(V2::new(X1, 7.0), V2::new(X0, 7.0), 2.0));
    b.add_feature(PolylineKind::RoadEdgeBoundary, &line_points(V2::new(X0, -7.0), V2::new(JOIN_X - 5.0, -7.0), 2.0));
    // The ramp's left edge until it meets the main road's edge, its right edge, then the
    // acceleration lane's outer edge and its taper back to the main road.
    let left_edge: Vec<V2> =
        ramp_path.sample(2.0, 1.75).into_iter().take_while(|p| p.y < -7.0 && p.x < JOIN_X - 5.0).collect();
    b.add_feature(PolylineKind::RoadEdgeBoundary, &left_edge);
    let mut right_edge = ramp_path.sample(2.0, -1.75);
    right_edge.extend(line_points(V2::new(JOIN_X, -10.5), V2::new(TAPER.0, -10.5), 2.0).into_iter().skip(1));
    right_edge.extend(line_points(V2::new(TAPER.0, -10.5), V2::new(TAPER.1, -7.0), 2.0).into_iter().skip(1));
    right_edge.extend(line_points(V2::new(TAPER.1, -7.0), V2::new(X1, -7.0), 2.0).into_iter().skip(1));
    b.add_feature(PolylineKind::RoadEdgeBoundary, &right_edge);

    // Sidewalks: two directions on each side, 1.2 m apart.
    let mut entries = vec![
        Entry { routes: vec![r_el], rate: (0.1, 0.24), walk: false, arm: 0 },
        Entry { routes: vec![r_er], rate: (0.1, 0.24), walk: false, arm: 0 },
        Entry { routes: vec![r_ramp], rate: (0.14, 0.3), walk: false, arm: 2 },
        Entry { routes: vec![r_wl], rate: (0.06, 0.18), walk: false, arm: 1 },
        Entry { routes: vec![r_wr], rate: (0.06, 0.18), walk: false, arm: 1 },
    ];
    let walks = [
        (V2::new(X0, 8.9), V2::new(X1, 8.9)),
        (V2::new(X1, 10.1), V2::new(X0, 10.1)),
        (V2::new(-10.0, -13.6), V2::new(X1, -13.6)),
        (V2::new(X1, -12.4), V2::new(-10.0, -12.4)),
    ];
    for (a, z) in walks {
        let seg = b.walkway(straight(a, z));
        let r = b.net.add_route(RouteSpec {
            segs: vec![seg],
            turn: Turn::Walk,
            arm: 3,
            weight: 1.0,
            cyclists: false,
            curb: None,
            dead_end: false,
        });
        entries.push(Entry { routes: vec![r], rate: (0.01, 0.04), walk: true, arm: 3 });
    }

    LayoutMap {
        layout: Layout::Merge,
        net: b.net,
        polylines: b.polylines,
        entries,
        signal_lanes: Vec::new(),
        variants: vec![super::ControlVariant {
            name: "lane-drop",
            weight: 1.0,
            controls: Vec::new(),
            major: [true; 4],
            arm_rate: [1.0; 4],
            polylines: Vec::new(),
        }],
        centre: V2::new(20.0, -5.0),
        speed_limit: SPEED_LIMIT,
        merge_sources: Vec::new(),
    }
}
