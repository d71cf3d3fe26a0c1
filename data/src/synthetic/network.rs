//! The network the simulator moves agents on: segments (lane centre lines and walkways), the
//! conflict zones where two segments come close, and route plans (chains of segments with
//! their zones, curvature and lane-change options precomputed).
//!
//! A conflict zone is a stretch of two segments whose centre lines pass within a threshold of
//! each other (wide enough that two agents abreast there could touch). It is a *crossing* (only
//! one agent at a time, decided by right of way), a *merge* (two segments that end at the same
//! point: decided like a crossing, then the second follows the first) or a *diverge* (two
//! segments that start at the same point: the order is already fixed on the shared upstream
//! lane, and followers keep following through it).

use super::geometry::{Path, V2};

/// Index of a segment in [`Network::segs`].
pub(crate) type SegId = usize;

/// Who moves along a segment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum SegClass {
    /// A lane centre line (vehicles and cyclists); emitted as a lane polyline.
    Lane,
    /// A pedestrian path along sidewalks and across crosswalks; not emitted.
    Walkway,
}

/// How a conflict zone is resolved.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ZoneKind {
    Crossing,
    Merge,
    Diverge,
}

/// One conflict zone seen from one of its segments: the stretch `[s0, s1]` of this segment and
/// `[o0, o1]` of the other one.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ZoneRef {
    pub id: usize,
    pub kind: ZoneKind,
    pub s0: f64,
    pub s1: f64,
    pub other: SegId,
    pub o0: f64,
    pub o1: f64,
}

/// A segment of the network.
#[derive(Clone, Debug)]
pub(crate) struct Segment {
    /// Polyline id of the lane in the road graph (unique in the scene; walkways get ids too).
    pub id: i64,
    pub class: SegClass,
    pub path: Path,
    /// Conflict zones with other segments, ordered by their start on this segment.
    pub zones: Vec<ZoneRef>,
}

/// Kind of movement of a route, for the rules of right of way.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Turn {
    Left,
    Straight,
    Right,
    Walk,
}

/// A conflict zone along a route, in route coordinates.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RouteZone {
    pub z: ZoneRef,
    pub entry: f64,
    pub exit: f64,
    /// Largest curvature inside the zone (for the speed an agent crosses it at).
    pub kappa: f64,
}

/// A lane change a route may make onto another, parallel route.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LaneChangeOption {
    /// Route plan of the target lane.
    pub target: usize,
    /// Position on the target route = position on this route + `delta`.
    pub delta: f64,
    /// Stretch of this route (route coordinates) where the change may start.
    pub from: f64,
    pub to: f64,
    /// Whether the change is required (the lane ends) or discretionary.
    pub mandatory: bool,
}

/// Where a walkway crosses a road: the kerb positions along the route where it steps onto and
/// off the carriageway, and the signal axis whose walk phase lets pedestrians start (`None`
/// where there is no signal).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Curb {
    pub s: f64,
    pub end: f64,
    pub axis: Option<usize>,
}

/// What a layout declares of a route.
#[derive(Clone, Debug)]
pub(crate) struct RouteSpec {
    pub segs: Vec<SegId>,
    pub turn: Turn,
    /// Approach arm (intersections) or lane group; used for the priority road and signals.
    pub arm: usize,
    /// Relative demand among the routes of the same entry.
    pub weight: f64,
    /// Whether cyclists may take it.
    pub cyclists: bool,
    pub curb: Option<Curb>,
    /// Whether the last segment ends in a lane drop (agents must leave it before its end).
    pub dead_end: bool,
}

/// A route with everything the simulator needs precomputed.
#[derive(Clone, Debug)]
pub(crate) struct RoutePlan {
    pub spec: RouteSpec,
    /// Route coordinate of the start of each segment.
    pub base: Vec<f64>,
    pub len: f64,
    pub zones: Vec<RouteZone>,
    /// Largest |curvature| over each metre of the route.
    pub kappa: Vec<f64>,
    pub lane_changes: Vec<LaneChangeOption>,
}

impl RoutePlan {
    /// Index of the segment at route coordinate `s` (clamped to the route).
    pub fn seg_index(&self, s: f64) -> usize {
        self.base.partition_point(|&b| b <= s).saturating_sub(1)
    }

    /// Largest |curvature| on the metre containing `s` (0 beyond the route).
    pub fn kappa_at(&self, s: f64) -> f64 {
        if s < 0.0 {
            return 0.0;
        }
        self.kappa.get(s as usize).copied().unwrap_or(0.0)
    }
}

/// Distance under which two segments conflict, by classes.
fn conflict_threshold(a: SegClass, b: SegClass) -> f64 {
    match (a, b) {
        (SegClass::Lane, SegClass::Lane) => 3.0,
        (SegClass::Walkway, SegClass::Walkway) => 0.9,
        _ => 2.2,
    }
}

/// Sampling step of segments when looking for zones, metres.
const ZONE_SAMPLE: f64 = 0.5;

/// The segments, zones and routes of a layout.
#[derive(Clone, Debug, Default)]
pub(crate) struct Network {
    pub segs: Vec<Segment>,
    pub routes: Vec<RoutePlan>,
    pub zone_count: usize,
}

impl Network {
    pub fn add_segment(&mut self, id: i64, class: SegClass, path: Path) -> SegId {
        self.segs.push(Segment { id, class, path, zones: Vec::new() });
        self.segs.len() - 1
    }

    /// Adds a route; its plan is completed by [`Network::finish`].
    pub fn add_route(&mut self, spec: RouteSpec) -> usize {
        self.routes.push(RoutePlan {
            spec,
            base: Vec::new(),
            len: 0.0,
            zones: Vec::new(),
            kappa: Vec::new(),
            lane_changes: Vec::new(),
        });
        self.routes.len() - 1
    }

    pub fn add_lane_change(&mut self, route: usize, option: LaneChangeOption) {
        self.routes[route].lane_changes.push(option);
    }

    /// Computes the conflict zones and completes every route plan.
    pub fn finish(&mut self) {
        self.compute_zones();
        for r in 0..self.routes.len() {
            self.plan_route(r);
        }
    }

    fn compute_zones(&mut self) {
        let samples: Vec<Vec<(f64, V2)>> = self
            .segs
            .iter()
            .map(|seg| {
                let n = ((seg.path.len() / ZONE_SAMPLE).ceil() as usize).max(1);
                (0..=n)
                    .map(|i| {
                        let s = seg.path.len() * i as f64 / n as f64;
                        (s, seg.path.eval(s).p)
                    })
                    .collect()
            })
            .collect();
        let bbox: Vec<(V2, V2)> = samples
            .iter()
            .map(|pts| {
                let mut lo = V2::new(f64::INFINITY, f64::INFINITY);
                let mut hi = V2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
                for (_, p) in pts {
                    lo = V2::new(lo.x.min(p.x), lo.y.min(p.y));
                    hi = V2::new(hi.x.max(p.x), hi.y.max(p.y));
                }
                (lo, hi)
            })
            .collect();
        let n = self.segs.len();
        let mut next_id = 0;
        for a in 0..n {
            for b in (a + 1)..n {
                let (sa, sb) = (&self.segs[a], &self.segs[b]);
                let thr = conflict_threshold(sa.class, sb.class);
                let ((alo, ahi), (blo, bhi)) = (bbox[a], bbox[b]);
                if alo.x > bhi.x + thr || blo.x > ahi.x + thr || alo.y > bhi.y + thr || blo.y > ahi.y + thr {
                    continue;
                }
                let (a_start, a_end) = (sa.path.start().p, sa.path.end().p);
                let (b_start, b_end) = (sb.path.start().p, sb.path.end().p);
                // Consecutive segments of one lane are handled by following, not as a conflict.
                if a_end.dist(b_start) < 0.05 || b_end.dist(a_start) < 0.05 {
                    continue;
                }
                let mut close: Vec<(f64, f64)> = Vec::new();
                for &(s, p) in &samples[a] {
                    for &(t, q) in &samples[b] {
                        if p.dist(q) < thr {
                            close.push((s, t));
                        }
                    }
                }
                if close.is_empty() {
                    continue;
                }
                // Clusters of close samples along `a` (a gap over 2 m starts a new zone).
                let mut clusters: Vec<(f64, f64, f64, f64)> = Vec::new();
                let mut last_s = f64::NEG_INFINITY;
                for (s, t) in close {
                    match clusters.last_mut() {
                        Some(c) if s - last_s <= 2.0 => {
                            c.1 = c.1.max(s);
                            c.2 = c.2.min(t);
                            c.3 = c.3.max(t);
                        }
                        _ => clusters.push((s, s, t, t)),
                    }
                    last_s = s;
                }
                let (alen, blen) = (sa.path.len(), sb.path.len());
                for (a0, a1, b0, b1) in clusters {
                    let pad = ZONE_SAMPLE;
                    let (a0, a1) = ((a0 - pad).max(0.0), (a1 + pad).min(alen));
                    let (b0, b1) = ((b0 - pad).max(0.0), (b1 + pad).min(blen));
                    let kind = if a_start.dist(b_start) < 0.05 && a0 < 1.0 && b0 < 1.0 {
                        ZoneKind::Diverge
                    } else if a_end.dist(b_end) < 0.05 && a1 > alen - 1.0 && b1 > blen - 1.0 {
                        ZoneKind::Merge
                    } else {
                        ZoneKind::Crossing
                    };
                    let id = next_id;
                    next_id += 1;
                    self.segs[a].zones.push(ZoneRef { id, kind, s0: a0, s1: a1, other: b, o0: b0, o1: b1 });
                    self.segs[b].zones.push(ZoneRef { id, kind, s0: b0, s1: b1, other: a, o0: a0, o1: a1 });
                }
            }
        }
        for seg in &mut self.segs {
            seg.zones.sort_by(|x, y| x.s0.total_cmp(&y.s0).then(x.id.cmp(&y.id)));
        }
        self.zone_count = next_id;
    }

    fn plan_route(&mut self, r: usize) {
        let segs = self.routes[r].spec.segs.clone();
        let mut base = Vec::with_capacity(segs.len());
        let mut len = 0.0;
        for &s in &segs {
            base.push(len);
            len += self.segs[s].path.len();
        }
        let curvature = |s: f64| -> f64 {
            let k = base.partition_point(|&b| b <= s).saturating_sub(1);
            let seg = &self.segs[segs[k]];
            seg.path.eval((s - base[k]).min(seg.path.len())).kappa.abs()
        };
        let bins = len.ceil() as usize + 1;
        let kappa: Vec<f64> = (0..bins)
            .map(|k| (0..=4).map(|q| curvature((k as f64 + q as f64 * 0.25).min(len))).fold(0.0_f64, f64::max))
            .collect();
        let mut zones = Vec::new();
        for (k, &s) in segs.iter().enumerate() {
            for z in &self.segs[s].zones {
                let (entry, exit) = (base[k] + z.s0, base[k] + z.s1);
                let lo = entry.floor().max(0.0) as usize;
                let hi = (exit.ceil() as usize).min(bins - 1);
                let zk = kappa[lo..=hi].iter().copied().fold(0.0_f64, f64::max);
                zones.push(RouteZone { z: *z, entry, exit, kappa: zk });
            }
        }
        zones.sort_by(|x, y| x.entry.total_cmp(&y.entry).then(x.z.id.cmp(&y.z.id)));
        let plan = &mut self.routes[r];
        plan.base = base;
        plan.len = len;
        plan.kappa = kappa;
        plan.zones = zones;
    }

    /// Position, unit tangent and curvature on route `r` at route coordinate `s`.
    pub fn route_point(&self, r: usize, s: f64) -> super::geometry::CurvePoint {
        let plan = &self.routes[r];
        let k = plan.seg_index(s);
        self.segs[plan.spec.segs[k]].path.eval(s - plan.base[k])
    }
}

#[cfg(test)]
mod tests {
    use super::super::geometry::{PathBuilder, straight};
    use super::*;

    #[test]
    fn crossing_diverge_and_merge_zones_are_found() {
        let mut net = Network::default();
        let north = net.add_segment(1, SegClass::Lane, straight(V2::new(0.0, -20.0), V2::new(0.0, 20.0)));
        let east = net.add_segment(2, SegClass::Lane, straight(V2::new(-20.0, 0.0), V2::new(20.0, 0.0)));
        // Two segments from one point: a diverge; two into one point: a merge.
        let a = net.add_segment(3, SegClass::Lane, straight(V2::new(50.0, 0.0), V2::new(70.0, 0.0)));
        let b = net.add_segment(
            4,
            SegClass::Lane,
            PathBuilder::new(V2::new(50.0, 0.0), V2::new(1.0, 0.0))
                .turn_to(V2::new(60.0, -10.0), V2::new(0.0, -1.0))
                .build(),
        );
        let c = net.add_segment(5, SegClass::Lane, straight(V2::new(50.0, 30.0), V2::new(70.0, 30.0)));
        let d = net.add_segment(
            6,
            SegClass::Lane,
            PathBuilder::new(V2::new(60.0, 40.0), V2::new(0.0, -1.0))
                .turn_to(V2::new(70.0, 30.0), V2::new(1.0, 0.0))
                .build(),
        );
        net.finish();
        let z = &net.segs[north].zones;
        assert_eq!(z.len(), 1);
        assert_eq!(z[0].kind, ZoneKind::Crossing);
        assert_eq!(z[0].other, east);
        assert!(z[0].s0 > 16.0 && z[0].s1 < 24.0, "{:?}", z[0]);
        assert_eq!(net.segs[a].zones[0].kind, ZoneKind::Diverge);
        assert_eq!(net.segs[a].zones[0].other, b);
        assert_eq!(net.segs[c].zones[0].kind, ZoneKind::Merge);
        assert_eq!(net.segs[c].zones[0].other, d);
    }

    #[test]
    fn route_plans_carry_zones_and_curvature() {
        let mut net = Network::default();
        let s1 = net.add_segment(1, SegClass::Lane, straight(V2::new(0.0, -30.0), V2::new(0.0, -10.0)));
        let s2 = net.add_segment(
            2,
            SegClass::Lane,
            PathBuilder::new(V2::new(0.0, -10.0), V2::new(0.0, 1.0))
                .turn_to(V2::new(-10.0, 0.0), V2::new(-1.0, 0.0))
                .build(),
        );
        let _cross = net.add_segment(3, SegClass::Lane, straight(V2::new(-5.0, -30.0), V2::new(-5.0, 30.0)));
        let r = net.add_route(RouteSpec {
            segs: vec![s1, s2],
            turn: Turn::Left,
            arm: 0,
            weight: 1.0,
            cyclists: false,
            curb: None,
            dead_end: false,
        });
        net.finish();
        let plan = &net.routes[r];
        assert_eq!(plan.base, vec![0.0, 20.0]);
        assert_eq!(plan.zones.len(), 1);
        assert!(plan.zones[0].entry > 20.0);
        assert!(plan.kappa_at(5.0) == 0.0 && plan.kappa_at(plan.len - 8.0) > 0.0);
        assert_eq!(plan.seg_index(19.9), 0);
        assert_eq!(plan.seg_index(20.5), 1);
        let end = net.route_point(r, plan.len);
        assert!((end.p.x + 10.0).abs() < 1e-9);
    }
}
