//! World-to-screen mapping of the map view: pan, zoom about a point, fit to a scene.
//! World coordinates are metres with y up; screen coordinates are CSS pixels with y down.

use scene::Scene;

/// An axis-aligned box in world coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    pub min_x: f64,
    pub min_y: f64,
    pub max_x: f64,
    pub max_y: f64,
}

impl Bounds {
    fn around(&mut self, x: f64, y: f64) {
        self.min_x = self.min_x.min(x);
        self.min_y = self.min_y.min(y);
        self.max_x = self.max_x.max(x);
        self.max_y = self.max_y.max(y);
    }
}

/// Bounds of every valid agent position and every road graph point, `None` for an empty scene.
pub fn scene_bounds(scene: &Scene) -> Option<Bounds> {
    let mut b: Option<Bounds> = None;
    let mut add = |x: f64, y: f64| match &mut b {
        Some(b) => b.around(x, y),
        None => b = Some(Bounds { min_x: x, min_y: y, max_x: x, max_y: y }),
    };
    for a in &scene.agents {
        for t in a.track.valid_steps() {
            add(a.track.x[t], a.track.y[t]);
        }
    }
    for p in &scene.road_graph.polylines {
        for pt in &p.points {
            add(pt[0], pt[1]);
        }
    }
    b
}

/// The current view: which world point is at the canvas centre, and how many pixels a metre is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewTransform {
    pub center_x: f64,
    pub center_y: f64,
    /// CSS pixels per metre.
    pub scale: f64,
    /// Canvas size in CSS pixels.
    pub width: f64,
    pub height: f64,
}

impl ViewTransform {
    /// Smallest and largest zoom, pixels per metre.
    pub const MIN_SCALE: f64 = 0.05;
    pub const MAX_SCALE: f64 = 200.0;

    /// A view of `bounds` with a margin, on a canvas of `width` × `height` CSS pixels.
    pub fn fit(bounds: Bounds, width: f64, height: f64) -> ViewTransform {
        let w = (bounds.max_x - bounds.min_x).max(1.0);
        let h = (bounds.max_y - bounds.min_y).max(1.0);
        let scale = (0.92 * (width / w).min(height / h)).clamp(Self::MIN_SCALE, Self::MAX_SCALE);
        ViewTransform {
            center_x: 0.5 * (bounds.min_x + bounds.max_x),
            center_y: 0.5 * (bounds.min_y + bounds.max_y),
            scale,
            width,
            height,
        }
    }

    pub fn to_screen(&self, x: f64, y: f64) -> (f64, f64) {
        (0.5 * self.width + (x - self.center_x) * self.scale, 0.5 * self.height - (y - self.center_y) * self.scale)
    }

    pub fn to_world(&self, sx: f64, sy: f64) -> (f64, f64) {
        (self.center_x + (sx - 0.5 * self.width) / self.scale, self.center_y - (sy - 0.5 * self.height) / self.scale)
    }

    /// Moves the view by a drag of `dx`, `dy` CSS pixels (the world follows the pointer).
    pub fn pan(&mut self, dx: f64, dy: f64) {
        self.center_x -= dx / self.scale;
        self.center_y += dy / self.scale;
    }

    /// Zooms by `factor`, keeping the world point under screen point (`sx`, `sy`) in place.
    pub fn zoom_at(&mut self, sx: f64, sy: f64, factor: f64) {
        let (wx, wy) = self.to_world(sx, sy);
        self.scale = (self.scale * factor).clamp(Self::MIN_SCALE, Self::MAX_SCALE);
        let (nx, ny) = self.to_world(sx, sy);
        self.center_x += wx - nx;
        self.center_y += wy - ny;
    }

    /// Keeps the world centre and scale, adopting a new canvas size.
    pub fn resized(mut self, width: f64, height: f64) -> ViewTransform {
        self.width = width;
        self.height = height;
        self
    }
}
