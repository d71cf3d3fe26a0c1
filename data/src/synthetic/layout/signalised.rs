//! Signalised four-way intersection of two four-lane roads. Each approach has a left-turn lane
//! (inner) and a through-and-right lane (outer), each under its own signal; left turns are
//! protected (green arrow) in some phases and permissive (green ball: yield to oncoming
//! traffic) in others. Stop lines sit behind the crosswalks.

use super::super::geometry::V2;
use super::super::network::Turn;
use super::intersection::{self, Dims, Movement};
use super::{Control, ControlVariant, LayoutMap, MapBuilder, SignalLane};
use crate::synthetic::Layout;
use scene::PolylineKind;

/// Speed limit, m/s (50 km/h).
const SPEED_LIMIT: f64 = 13.9;

pub(crate) const DIMS: Dims =
    Dims { lanes: 2, lane_w: 3.5, corner_r: 6.0, arm_len: 60.0, crosswalk_w: 3.0, stop_setback: 1.0, sidewalk: 2.0 };

pub(super) fn build() -> LayoutMap {
    let mut b = MapBuilder::new();
    let movements = |lane: usize| {
        if lane == 0 {
            vec![Movement { turn: Turn::Left, exit_lane: 0, weight: 1.0, cyclists: false }]
        } else {
            vec![
                Movement { turn: Turn::Straight, exit_lane: 1, weight: 0.7, cyclists: true },
                Movement { turn: Turn::Right, exit_lane: 1, weight: 0.3, cyclists: true },
            ]
        }
    };
    let rates = |lane: usize| if lane == 0 { (0.03, 0.08) } else { (0.07, 0.17) };
    let x = intersection::build(&mut b, &DIMS, &movements, &rates, true);

    let mut signal_lanes = Vec::new();
    let mut controls = Vec::new();
    let stop = DIMS.stop();
    let hw = DIMS.half_width();
    for arm in 0..4 {
        for (lane, &seg) in x.inbound[arm].iter().enumerate() {
            controls.push((seg, Control::Signal(signal_lanes.len())));
            signal_lanes.push(SignalLane { seg, axis: arm % 2, left: lane == 0 });
        }
        let line = [V2::new(0.0, -stop).rot90(arm), V2::new(hw, -stop).rot90(arm)];
        b.add_feature(PolylineKind::StopLine, &line);
    }
    let variant = ControlVariant {
        name: "signalised",
        weight: 1.0,
        controls,
        major: [true; 4],
        arm_rate: [1.0; 4],
        polylines: Vec::new(),
    };
    LayoutMap {
        layout: Layout::SignalisedIntersection,
        net: b.net,
        polylines: b.polylines,
        entries: x.entries,
        signal_lanes,
        variants: vec![variant],
        centre: V2::new(0.0, 0.0),
        speed_limit: SPEED_LIMIT,
        merge_sources: Vec::new(),
    }
}
