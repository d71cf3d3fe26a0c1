//! Unsignalised four-way intersection of two two-lane roads, in one of several control variants
//! drawn per scene: an all-way stop (first come, first served), a two-way stop on a priority
//! road, or a two-way yield on a priority road. Stop-controlled approaches have a stop line and
//! a stop sign; yield-controlled ones a give-way line.

use super::super::geometry::V2;
use super::super::network::Turn;
use super::intersection::{self, Dims, Movement};
use super::{Control, ControlVariant, LayoutMap, MapBuilder};
use crate::synthetic::Layout;
use scene::PolylineKind;

/// Speed limit, m/s (40 km/h).
const SPEED_LIMIT: f64 = 11.1;

pub(crate) const DIMS: Dims =
    Dims { lanes: 1, lane_w: 3.5, corner_r: 6.0, arm_len: 60.0, crosswalk_w: 3.0, stop_setback: 1.0, sidewalk: 2.0 };

pub(super) fn build() -> LayoutMap {
    let mut b = MapBuilder::new();
    let movements = |_lane: usize| {
        vec![
            Movement { turn: Turn::Left, exit_lane: 0, weight: 0.27, cyclists: false },
            Movement { turn: Turn::Straight, exit_lane: 0, weight: 0.46, cyclists: true },
            Movement { turn: Turn::Right, exit_lane: 0, weight: 0.27, cyclists: true },
        ]
    };
    let rates = |_lane: usize| (0.05, 0.11);
    let x = intersection::build(&mut b, &DIMS, &movements, &rates, false);

    let stop = DIMS.stop();
    let hw = DIMS.half_width();
    let mut variants = Vec::new();
    // (name, weight, control of arms 0/2, control of arms 1/3)
    let specs: [(&'static str, f64, Control, Control); 5] = [
        ("all-way-stop", 0.4, Control::Stop, Control::Stop),
        ("two-way-stop-ns-priority", 0.2, Control::None, Control::Stop),
        ("two-way-stop-ew-priority", 0.2, Control::Stop, Control::None),
        ("two-way-yield-ns-priority", 0.1, Control::None, Control::Yield),
        ("two-way-yield-ew-priority", 0.1, Control::Yield, Control::None),
    ];
    for (name, weight, ns, ew) in specs {
        let mut controls = Vec::new();
        let mut polylines = Vec::new();
        let mut major = [false; 4];
        let mut arm_rate = [1.0; 4];
        for arm in 0..4 {
            let c = if arm % 2 == 0 { ns } else { ew };
            let two_way = ns != ew;
            major[arm] = two_way && c == Control::None;
            if two_way {
                arm_rate[arm] = if major[arm] { 1.35 } else { 0.7 };
            }
            if c == Control::None {
                continue;
            }
            controls.push((x.inbound[arm][0], c));
            let line = [V2::new(0.0, -stop).rot90(arm), V2::new(hw, -stop).rot90(arm)];
            polylines.push(b.feature(PolylineKind::StopLine, &line));
            if c == Control::Stop {
                polylines.push(b.feature(PolylineKind::StopSign, &[V2::new(hw + 1.0, -stop - 0.5).rot90(arm)]));
            }
        }
        variants.push(ControlVariant { name, weight, controls, major, arm_rate, polylines });
    }
    LayoutMap {
        layout: Layout::UnsignalisedIntersection,
        net: b.net,
        polylines: b.polylines,
        entries: x.entries,
        signal_lanes: Vec::new(),
        variants,
        centre: V2::new(0.0, 0.0),
        speed_limit: SPEED_LIMIT,
        merge_sources: Vec::new(),
    }
}
