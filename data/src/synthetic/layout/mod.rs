//! The road geometry of each layout: the network the simulator drives on, the static road graph
//! written into scenes, where traffic enters, and the traffic control variants.
//!
//! Geometry is fixed per layout (the scene's `map_id` names it), so each map is built once per
//! process and shared. What varies per scene (signal timing, which approaches must stop,
//! demand) is drawn by the simulator.

mod intersection;
mod merge;
mod signalised;
mod unsignalised;

use super::Layout;
use super::geometry::{Path, V2};
use super::network::{Network, SegClass, SegId};
use scene::{Polyline, PolylineKind};
use std::sync::OnceLock;

/// Traffic control at the end of a segment (its stop line).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Control {
    None,
    /// Controlled by signal `k` of [`LayoutMap::signal_lanes`].
    Signal(usize),
    /// Stop sign: come to a full stop, then go by right of way.
    Stop,
    /// Yield sign: slow down and give way.
    Yield,
}

/// Where agents enter the map.
#[derive(Clone, Debug)]
pub(crate) struct Entry {
    /// Route plans starting here (all start with the same segment).
    pub routes: Vec<usize>,
    /// Range of arrival rates (agents per second) a scene draws from.
    pub rate: (f64, f64),
    /// Pedestrians (walkways) rather than vehicles.
    pub walk: bool,
    /// Approach arm, for demand scaling by variant.
    pub arm: usize,
}

/// A signalised lane: its segment (the lane ending at the stop line), the axis of the signal
/// group and whether it is a left-turn lane.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SignalLane {
    pub seg: SegId,
    pub axis: usize,
    pub left: bool,
}

/// One way the intersection is controlled (e.g. all-way stop, or two-way stop with a priority
/// road). The road graph differs only in its stop signs and stop lines.
#[derive(Clone, Debug)]
pub(crate) struct ControlVariant {
    pub name: &'static str,
    pub weight: f64,
    /// Controls that differ from [`Control::None`].
    pub controls: Vec<(SegId, Control)>,
    /// Whether each arm belongs to the priority road (two-way control).
    pub major: [bool; 4],
    /// Demand factor per arm.
    pub arm_rate: [f64; 4],
    /// Stop signs and stop lines of this variant.
    pub polylines: Vec<Polyline>,
}

/// Everything fixed about a layout.
#[derive(Clone, Debug)]
pub(crate) struct LayoutMap {
    pub layout: Layout,
    pub net: Network,
    /// Road graph common to all variants.
    pub polylines: Vec<Polyline>,
    pub entries: Vec<Entry>,
    pub signal_lanes: Vec<SignalLane>,
    pub variants: Vec<ControlVariant>,
    /// Centre of the interesting area (the intersection, the merge).
    pub centre: V2,
    pub speed_limit: f64,
    /// For each route, the routes whose mandatory lane changes end on it (merging sources).
    pub merge_sources: Vec<Vec<usize>>,
}

impl LayoutMap {
    /// The map of `layout`, built on first use.
    pub fn get(layout: Layout) -> &'static LayoutMap {
        static MAPS: [OnceLock<LayoutMap>; 3] = [OnceLock::new(), OnceLock::new(), OnceLock::new()];
        let k = match layout {
            Layout::SignalisedIntersection => 0,
            Layout::UnsignalisedIntersection => 1,
            Layout::Merge => 2,
        };
        MAPS[k].get_or_init(|| {
            let mut map = match layout {
                Layout::SignalisedIntersection => signalised::build(),
                Layout::UnsignalisedIntersection => unsignalised::build(),
                Layout::Merge => merge::build(),
            };
            map.net.finish();
            let mut sources = vec![Vec::new(); map.net.routes.len()];
            for (r, plan) in map.net.routes.iter().enumerate() {
                for opt in &plan.lane_changes {
                    if opt.mandatory && !sources[opt.target].contains(&r) {
                        sources[opt.target].push(r);
                    }
                }
            }
            map.merge_sources = sources;
            map
        })
    }
}

/// Collects road graph polylines and hands out unique ids: lanes from 100, other features from
/// 10 000, walkways (not emitted) from 1 000 000.
pub(crate) struct MapBuilder {
    pub net: Network,
    pub polylines: Vec<Polyline>,
    next_lane: i64,
    next_feature: i64,
    next_walkway: i64,
}

impl MapBuilder {
    pub fn new() -> Self {
        MapBuilder {
            net: Network::default(),
            polylines: Vec::new(),
            next_lane: 100,
            next_feature: 10_000,
            next_walkway: 1_000_000,
        }
    }

    /// A lane centre line: a network segment and a lane polyline sampled every metre.
    pub fn lane(&mut self, path: Path) -> SegId {
        let id = self.next_lane;
        self.next_lane += 1;
        let points = to_points(&path.sample(1.0, 0.0));
        self.polylines.push(Polyline { id, kind: PolylineKind::LaneSurfaceStreet, points });
        self.net.add_segment(id, SegClass::Lane, path)
    }

    /// A pedestrian walkway (a network segment only).
    pub fn walkway(&mut self, path: Path) -> SegId {
        let id = self.next_walkway;
        self.next_walkway += 1;
        self.net.add_segment(id, SegClass::Walkway, path)
    }

    /// A road graph feature (road line, edge, crosswalk, stop sign…); returns it.
    pub fn feature(&mut self, kind: PolylineKind, points: &[V2]) -> Polyline {
        let id = self.next_feature;
        self.next_feature += 1;
        Polyline { id, kind, points: to_points(points) }
    }

    /// Adds a road graph feature to the common road graph.
    pub fn add_feature(&mut self, kind: PolylineKind, points: &[V2]) {
        let p = self.feature(kind, points);
        self.polylines.push(p);
    }
}

/// Points on the ground plane.
pub(crate) fn to_points(points: &[V2]) -> Vec<[f64; 3]> {
    points.iter().map(|p| [p.x, p.y, 0.0]).collect()
}

/// A straight line from `a` to `b` with points every `step` metres or less.
pub(crate) fn line_points(a: V2, b: V2, step: f64) -> Vec<V2> {
    let n = ((a.dist(b) / step).ceil() as usize).max(1);
    (0..=n).map(|i| a + (b - a) * (i as f64 / n as f64)).collect()
}

#[cfg(test)]
mod tests {
    use super::super::network::{SegClass, ZoneKind};
    use super::*;
    use std::collections::BTreeSet;

    #[test]
    fn every_layout_has_a_complete_unique_road_graph() {
        for layout in Layout::ALL {
            let map = LayoutMap::get(layout);
            let mut ids = BTreeSet::new();
            for p in map.polylines.iter().chain(map.variants.iter().flat_map(|v| v.polylines.iter())) {
                assert!(ids.insert(p.id), "{layout:?}: duplicate polyline id {}", p.id);
                assert!(!p.points.is_empty());
                if p.kind == PolylineKind::LaneSurfaceStreet {
                    for w in p.points.windows(2) {
                        let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
                        assert!(d <= 1.0 + 1e-9 && d > 0.2, "{layout:?}: lane {} spacing {d}", p.id);
                    }
                }
            }
            let kinds: BTreeSet<PolylineKind> = map.polylines.iter().map(|p| p.kind).collect();
            for k in [
                PolylineKind::LaneSurfaceStreet,
                PolylineKind::RoadEdgeBoundary,
                PolylineKind::RoadLineSolidDoubleYellow,
            ] {
                assert!(kinds.contains(&k), "{layout:?} lacks {k:?}");
            }
            // Lane segments are emitted with their own ids.
            for seg in map.net.segs.iter().filter(|s| s.class == SegClass::Lane) {
                assert!(map.polylines.iter().any(|p| p.id == seg.id && p.kind == PolylineKind::LaneSurfaceStreet));
            }
            assert!(!map.entries.is_empty());
            for e in &map.entries {
                let first = map.net.routes[e.routes[0]].spec.segs[0];
                assert!(e.routes.iter().all(|&r| map.net.routes[r].spec.segs[0] == first));
            }
        }
    }

    #[test]
    fn intersections_have_crossings_crosswalks_and_controls() {
        for layout in [Layout::SignalisedIntersection, Layout::UnsignalisedIntersection] {
            let map = LayoutMap::get(layout);
            let crossings =
                map.net.segs.iter().flat_map(|s| s.zones.iter()).filter(|z| z.kind == ZoneKind::Crossing).count();
            let merges = map.net.segs.iter().flat_map(|s| s.zones.iter()).filter(|z| z.kind == ZoneKind::Merge).count();
            let diverges =
                map.net.segs.iter().flat_map(|s| s.zones.iter()).filter(|z| z.kind == ZoneKind::Diverge).count();
            assert!(crossings > 20 && merges > 0 && diverges > 0, "{layout:?}: {crossings} {merges} {diverges}");
            assert_eq!(map.polylines.iter().filter(|p| p.kind == PolylineKind::Crosswalk).count(), 4);
            // Walkways conflict with lanes (crosswalks), never with sidewalks of other arms.
            let ped_lane = map
                .net
                .segs
                .iter()
                .filter(|s| s.class == SegClass::Walkway)
                .all(|s| s.zones.iter().all(|z| map.net.segs[z.other].class == SegClass::Lane));
            assert!(ped_lane, "{layout:?}: walkways conflict with each other");
        }
        let sig = LayoutMap::get(Layout::SignalisedIntersection);
        assert_eq!(sig.signal_lanes.len(), 8);
        assert!(sig.polylines.iter().any(|p| p.kind == PolylineKind::StopLine));
        let uns = LayoutMap::get(Layout::UnsignalisedIntersection);
        assert!(uns.variants.len() >= 2);
        for v in &uns.variants {
            assert!(v.polylines.iter().any(|p| p.kind == PolylineKind::StopSign) || v.name.contains("yield"));
        }
    }

    #[test]
    fn merge_has_a_mandatory_lane_change_and_no_lane_conflicts() {
        let map = LayoutMap::get(Layout::Merge);
        assert!(map.net.routes.iter().any(|r| r.lane_changes.iter().any(|o| o.mandatory)));
        assert!(map.net.routes.iter().any(|r| r.spec.dead_end));
        assert!(map.merge_sources.iter().any(|s| !s.is_empty()));
        assert!(map.net.segs.iter().all(|s| s.zones.is_empty()), "parallel lanes must not conflict");
    }
}
