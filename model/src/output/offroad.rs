//! Road compliance: whether a vehicle's centre is on the drivable area of a scene's map.
//!
//! Definition (the off-road rate of `eval`: the share of the predicted vehicle centres of the
//! most likely future, at every future step, that are off the road; the recorded futures' own
//! rate on the same agents and steps beside it):
//!
//! * where the road graph has drivable-area outlines ([`PolylineKind::DrivableArea`]: lanelet
//!   outlines of INTERACTION maps, Argoverse 2's drivable areas), a point is **on the road if it
//!   lies inside at least one outline** (even-odd rule);
//! * otherwise, where it has lane centre lines (WOMD, the synthetic maps), a point is on the road
//!   if it lies within [`LANE_DISTANCE_M`] of a lane centre line — a full lane width, so that a
//!   vehicle a lane off a centre line, on a shoulder or cutting a corner in a junction still
//!   counts as on the road;
//! * a map with neither has no drivable area: its points are not counted.

use scene::{PolylineFamily, PolylineKind, Scene};

/// Farthest a point may be from every lane centre line and count as on the road, where a map
/// has no drivable-area outlines (metres).
pub const LANE_DISTANCE_M: f64 = 3.5;

/// How a scene's drivable area is known.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Definition {
    /// Inside a drivable-area outline.
    Outlines,
    /// Within [`LANE_DISTANCE_M`] of a lane centre line.
    LaneDistance,
}

/// A polygon or polyline with its bounding box, for quick rejection.
#[derive(Debug, Clone, PartialEq)]
struct Shape {
    points: Vec<[f64; 2]>,
    min: [f64; 2],
    max: [f64; 2],
}

impl Shape {
    fn new(points: Vec<[f64; 2]>, margin: f64) -> Shape {
        let mut min = [f64::INFINITY; 2];
        let mut max = [f64::NEG_INFINITY; 2];
        for p in &points {
            for d in 0..2 {
                min[d] = min[d].min(p[d] - margin);
                max[d] = max[d].max(p[d] + margin);
            }
        }
        Shape { points, min, max }
    }

    fn near(&self, p: [f64; 2]) -> bool {
        p[0] >= self.min[0] && p[0] <= self.max[0] && p[1] >= self.min[1] && p[1] <= self.max[1]
    }

    /// Even-odd point-in-polygon (the outline closed from its last point to its first).
    fn contains(&self, p: [f64; 2]) -> bool {
        let n = self.points.len();
        let mut inside = false;
        for i in 0..n {
            let (a, b) = (self.points[i], self.points[(i + n - 1) % n]);
            if (a[1] > p[1]) != (b[1] > p[1]) && p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0] {
                inside = !inside;
            }
        }
        inside
    }

    fn distance(&self, p: [f64; 2]) -> f64 {
        self.nearest(p).1
    }

    /// The point of the polyline nearest to `p`, and its distance.
    fn nearest(&self, p: [f64; 2]) -> ([f64; 2], f64) {
        if self.points.len() == 1 {
            let q = self.points[0];
            return (q, (q[0] - p[0]).hypot(q[1] - p[1]));
        }
        self.points
            .windows(2)
            .map(|w| {
                let (a, b) = (w[0], w[1]);
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let len2 = dx * dx + dy * dy;
                let t =
                    if len2 > 0.0 { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
                let q = [a[0] + t * dx, a[1] + t * dy];
                (q, (q[0] - p[0]).hypot(q[1] - p[1]))
            })
            .fold(([f64::NAN; 2], f64::INFINITY), |best, c| if c.1 < best.1 { c } else { best })
    }
}

/// The vehicle lane centre lines of one scene's map (world coordinates; bike lanes left out),
/// for the distance from a point to the nearest of them: the training's road loss
/// (`training::road_loss`) pulls predicted vehicle centres back toward them.
#[derive(Debug, Clone, PartialEq)]
pub struct LaneCentres {
    shapes: Vec<Shape>,
}

impl LaneCentres {
    /// The lane centre lines of `scene`.
    pub fn of(scene: &Scene) -> LaneCentres {
        let shapes = scene
            .road_graph
            .polylines
            .iter()
            .filter(|p| p.kind.family() == PolylineFamily::Lane && p.kind != PolylineKind::LaneBike)
            .map(|p| Shape::new(p.points.iter().map(|q| [q[0], q[1]]).collect(), 0.0))
            .collect();
        LaneCentres { shapes }
    }

    /// Whether the map has no lane.
    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }

    /// Whether some lane centre line passes within `radius` of `p` (cheap: bounding boxes first).
    pub fn within(&self, p: [f64; 2], radius: f64) -> bool {
        self.shapes.iter().any(|s| {
            p[0] >= s.min[0] - radius
                && p[0] <= s.max[0] + radius
                && p[1] >= s.min[1] - radius
                && p[1] <= s.max[1] + radius
                && s.distance(p) <= radius
        })
    }

    /// The point on the lane centre lines nearest to `p` and its distance; `None` without lanes.
    pub fn nearest(&self, p: [f64; 2]) -> Option<([f64; 2], f64)> {
        self.shapes.iter().map(|s| s.nearest(p)).reduce(|best, c| if c.1 < best.1 { c } else { best })
    }
}

/// The drivable area of one scene's map (world coordinates).
#[derive(Debug, Clone)]
pub struct DrivableArea {
    definition: Option<Definition>,
    shapes: Vec<Shape>,
}

impl DrivableArea {
    /// The drivable area of `scene` by the definition in the module docs.
    pub fn of(scene: &Scene) -> DrivableArea {
        let xy = |pts: &[[f64; 3]]| pts.iter().map(|p| [p[0], p[1]]).collect::<Vec<_>>();
        let polylines = &scene.road_graph.polylines;
        let outlines: Vec<Shape> = polylines
            .iter()
            .filter(|p| p.kind == PolylineKind::DrivableArea && p.points.len() >= 3)
            .map(|p| Shape::new(xy(&p.points), 0.0))
            .collect();
        if !outlines.is_empty() {
            return DrivableArea { definition: Some(Definition::Outlines), shapes: outlines };
        }
        let lanes: Vec<Shape> = polylines
            .iter()
            .filter(|p| p.kind.family() == PolylineFamily::Lane && p.kind != PolylineKind::LaneBike)
            .map(|p| Shape::new(xy(&p.points), LANE_DISTANCE_M))
            .collect();
        let definition = (!lanes.is_empty()).then_some(Definition::LaneDistance);
        DrivableArea { definition, shapes: lanes }
    }

    /// How the area is known; `None` for a map with neither outlines nor lanes.
    pub fn definition(&self) -> Option<Definition> {
        self.definition
    }

    /// Whether the world point `p` is off the road; `None` where the map has no drivable area.
    pub fn is_offroad(&self, p: [f64; 2]) -> Option<bool> {
        match self.definition? {
            Definition::Outlines => Some(!self.shapes.iter().any(|s| s.near(p) && s.contains(p))),
            Definition::LaneDistance => {
                Some(!self.shapes.iter().any(|s| s.near(p) && s.distance(p) <= LANE_DISTANCE_M))
            }
        }
    }
}

/// Off-road points and points counted.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct OffroadCount {
    pub offroad: usize,
    pub points: usize,
}

impl OffroadCount {
    pub fn add(&mut self, area: &DrivableArea, p: [f64; 2]) {
        if let Some(off) = area.is_offroad(p) {
            self.points += 1;
            self.offroad += usize::from(off);
        }
    }

    /// `offroad / points`; `None` with no points.
    pub fn rate(&self) -> Option<f64> {
        (self.points > 0).then(|| self.offroad as f64 / self.points as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use scene::{Polyline, RoadGraph, SCENE_FORMAT_VERSION, SceneMetadata, SceneSource, Timing};

    fn scene_with(polylines: Vec<Polyline>) -> Scene {
        Scene {
            version: SCENE_FORMAT_VERSION,
            id: "map".into(),
            timing: Timing::WOMD,
            agents: Vec::new(),
            av: None,
            to_predict: Vec::new(),
            interacting_pair: None,
            road_graph: RoadGraph { polylines },
            signals: Vec::new(),
            metadata: SceneMetadata::new(SceneSource::Synthetic),
        }
    }

    fn line(id: i64, kind: PolylineKind, points: &[[f64; 2]]) -> Polyline {
        Polyline { id, kind, points: points.iter().map(|p| [p[0], p[1], 0.0]).collect() }
    }

    #[test]
    fn outlines_decide_where_there_are_outlines() {
        // A 10 × 4 m lanelet outline and a lane centre line far away (ignored: outlines win).
        let s = scene_with(vec![
            line(1, PolylineKind::DrivableArea, &[[0.0, 0.0], [10.0, 0.0], [10.0, 4.0], [0.0, 4.0]]),
            line(2, PolylineKind::LaneSurfaceStreet, &[[100.0, 0.0], [200.0, 0.0]]),
        ]);
        let area = DrivableArea::of(&s);
        assert_eq!(area.definition(), Some(Definition::Outlines));
        assert_eq!(area.is_offroad([5.0, 2.0]), Some(false));
        assert_eq!(area.is_offroad([5.0, 4.5]), Some(true));
        assert_eq!(area.is_offroad([150.0, 0.0]), Some(true));
        let mut c = OffroadCount::default();
        for p in [[5.0, 2.0], [5.0, 4.5], [1.0, 1.0], [-1.0, 1.0]] {
            c.add(&area, p);
        }
        assert_eq!((c.offroad, c.points, c.rate()), (2, 4, Some(0.5)));
    }

    #[test]
    fn lanes_decide_without_outlines_and_bike_lanes_do_not_count() {
        let s = scene_with(vec![
            line(1, PolylineKind::LaneSurfaceStreet, &[[0.0, 0.0], [50.0, 0.0]]),
            line(2, PolylineKind::LaneBike, &[[0.0, 20.0], [50.0, 20.0]]),
            line(3, PolylineKind::RoadEdgeBoundary, &[[0.0, 10.0], [50.0, 10.0]]),
        ]);
        let area = DrivableArea::of(&s);
        assert_eq!(area.definition(), Some(Definition::LaneDistance));
        assert_eq!(area.is_offroad([25.0, 3.4]), Some(false));
        assert_eq!(area.is_offroad([25.0, 3.6]), Some(true));
        assert_eq!(area.is_offroad([53.0, 0.0]), Some(false), "within 3.5 m of the end");
        assert_eq!(area.is_offroad([25.0, 20.0]), Some(true), "a bike lane is not for vehicles");
        let none = DrivableArea::of(&scene_with(vec![line(1, PolylineKind::Crosswalk, &[[0.0, 0.0], [1.0, 1.0]])]));
        assert_eq!(none.definition(), None);
        assert_eq!(none.is_offroad([0.0, 0.0]), None);
    }

    #[test]
    fn the_nearest_lane_point_is_on_the_nearest_vehicle_lane() {
        let s = scene_with(vec![
            line(1, PolylineKind::LaneSurfaceStreet, &[[0.0, 0.0], [50.0, 0.0]]),
            line(2, PolylineKind::LaneSurfaceStreet, &[[0.0, 10.0], [0.0, 60.0]]),
            line(3, PolylineKind::LaneBike, &[[0.0, 4.0], [50.0, 4.0]]),
        ]);
        let lanes = LaneCentres::of(&s);
        let (q, d) = lanes.nearest([20.0, 3.0]).expect("lanes");
        assert_eq!((q, d), ([20.0, 0.0], 3.0), "the street lane, not the nearer bike lane");
        let (q, d) = lanes.nearest([3.0, 30.0]).expect("lanes");
        assert_eq!((q, d), ([0.0, 30.0], 3.0));
        let (q, d) = lanes.nearest([53.0, -4.0]).expect("lanes");
        assert_eq!((q, d), ([50.0, 0.0], 5.0), "past its end: the end point");
        assert!(lanes.within([20.0, 3.0], 3.0) && !lanes.within([20.0, 3.0], 2.9));
        assert!(!lanes.within([200.0, 200.0], 10.0));
        let none = LaneCentres::of(&scene_with(vec![line(1, PolylineKind::Crosswalk, &[[0.0, 0.0], [1.0, 1.0]])]));
        assert!(none.is_empty() && none.nearest([0.0, 0.0]).is_none());
    }
}
