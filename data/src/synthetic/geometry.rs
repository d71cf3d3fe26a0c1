//! Plane geometry shared by the layouts, the simulator and the statistics: 2-D vectors, paths
//! parameterised by arc length (straight lines and quintic Bézier curves whose curvature is
//! continuous and zero at both ends, so that vehicles never see a jump in lateral acceleration),
//! and the overlap test of oriented boxes.
//!
//! Every transcendental function comes from `libm` and everything else is plain IEEE arithmetic,
//! so results are bit-identical on every platform.

use std::ops::{Add, Mul, Neg, Sub};

/// A point or vector of the plane, metres.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct V2 {
    pub x: f64,
    pub y: f64,
}

impl V2 {
    pub const fn new(x: f64, y: f64) -> Self {
        V2 { x, y }
    }

    /// The unit vector at `angle` radians counter-clockwise from +x.
    pub fn from_angle(angle: f64) -> Self {
        V2::new(libm::cos(angle), libm::sin(angle))
    }

    pub fn dot(self, o: V2) -> f64 {
        self.x * o.x + self.y * o.y
    }

    /// The z component of the cross product: positive when `o` is counter-clockwise of `self`.
    pub fn cross(self, o: V2) -> f64 {
        self.x * o.y - self.y * o.x
    }

    pub fn norm(self) -> f64 {
        (self.x * self.x + self.y * self.y).sqrt()
    }

    pub fn dist(self, o: V2) -> f64 {
        (self - o).norm()
    }

    /// The vector scaled to length 1 (+x for the zero vector).
    pub fn normalized(self) -> V2 {
        let n = self.norm();
        if n > 0.0 { self * (1.0 / n) } else { V2::new(1.0, 0.0) }
    }

    /// The vector turned a quarter counter-clockwise (the left normal of a direction).
    pub fn left(self) -> V2 {
        V2::new(-self.y, self.x)
    }

    /// Angle counter-clockwise from +x, radians in (-π, π].
    pub fn angle(self) -> f64 {
        libm::atan2(self.y, self.x)
    }

    /// Exact rotation by a multiple of a quarter turn counter-clockwise.
    pub fn rot90(self, quarters: usize) -> V2 {
        match quarters % 4 {
            0 => self,
            1 => V2::new(-self.y, self.x),
            2 => V2::new(-self.x, -self.y),
            _ => V2::new(self.y, -self.x),
        }
    }
}

impl Add for V2 {
    type Output = V2;
    fn add(self, o: V2) -> V2 {
        V2::new(self.x + o.x, self.y + o.y)
    }
}

impl Sub for V2 {
    type Output = V2;
    fn sub(self, o: V2) -> V2 {
        V2::new(self.x - o.x, self.y - o.y)
    }
}

impl Mul<f64> for V2 {
    type Output = V2;
    fn mul(self, k: f64) -> V2 {
        V2::new(self.x * k, self.y * k)
    }
}

impl Neg for V2 {
    type Output = V2;
    fn neg(self) -> V2 {
        V2::new(-self.x, -self.y)
    }
}

/// Wraps an angle to (-π, π] (the workspace's one wrapping).
pub(crate) use scene::angle::wrap as wrap_angle;

/// A point of a path: position, unit tangent and signed curvature (positive turning left).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct CurvePoint {
    pub p: V2,
    pub t: V2,
    pub kappa: f64,
}

/// Knot of the arc-length table of a Bézier curve: arc length, curve parameter and du/ds.
#[derive(Clone, Copy, Debug)]
struct Knot {
    s: f64,
    u: f64,
    du: f64,
}

/// Knots of the arc-length table of a Bézier curve (uniform in the curve parameter).
const BEZIER_KNOTS: usize = 64;

/// Five-point Gauss–Legendre nodes and weights on [-1, 1].
const GL_NODES: [f64; 5] =
    [0.0, -0.538_469_310_105_683_1, 0.538_469_310_105_683_1, -0.906_179_845_938_664, 0.906_179_845_938_664];
const GL_WEIGHTS: [f64; 5] = [
    0.568_888_888_888_888_9,
    0.478_628_670_499_366_5,
    0.478_628_670_499_366_5,
    0.236_926_885_056_189_1,
    0.236_926_885_056_189_1,
];

/// A quintic Bézier curve with an arc-length table. The inverse map s → u is a cubic Hermite
/// interpolation with exact derivatives at the knots, so that speed along the curve is smooth.
#[derive(Clone, Debug)]
pub(crate) struct Bezier5 {
    ctrl: [V2; 6],
    knots: Vec<Knot>,
    len: f64,
}

impl Bezier5 {
    pub fn new(ctrl: [V2; 6]) -> Self {
        let mut b = Bezier5 { ctrl, knots: Vec::with_capacity(BEZIER_KNOTS + 1), len: 0.0 };
        let mut s = 0.0;
        for k in 0..=BEZIER_KNOTS {
            let u = k as f64 / BEZIER_KNOTS as f64;
            if k > 0 {
                let u0 = (k - 1) as f64 / BEZIER_KNOTS as f64;
                let half = 0.5 * (u - u0);
                let mid = 0.5 * (u + u0);
                let mut acc = 0.0;
                for (x, w) in GL_NODES.iter().zip(GL_WEIGHTS.iter()) {
                    acc += w * b.d1(mid + half * x).norm();
                }
                s += acc * half;
            }
            let speed = b.d1(u).norm().max(1e-9);
            b.knots.push(Knot { s, u, du: 1.0 / speed });
        }
        b.len = s;
        b
    }

    fn point(&self, u: f64) -> V2 {
        let m = 1.0 - u;
        let (u2, m2) = (u * u, m * m);
        let w =
            [m2 * m2 * m, 5.0 * u * m2 * m2, 10.0 * u2 * m2 * m, 10.0 * u2 * u * m2, 5.0 * u2 * u2 * m, u2 * u2 * u];
        let p = &self.ctrl;
        let mut r = V2::default();
        for i in 0..6 {
            r = r + p[i] * w[i];
        }
        r
    }

    fn d1(&self, u: f64) -> V2 {
        let m = 1.0 - u;
        let w = [m * m * m * m, 4.0 * u * m * m * m, 6.0 * u * u * m * m, 4.0 * u * u * u * m, u * u * u * u];
        let p = &self.ctrl;
        let mut r = V2::default();
        for i in 0..5 {
            r = r + (p[i + 1] - p[i]) * (5.0 * w[i]);
        }
        r
    }

    fn d2(&self, u: f64) -> V2 {
        let m = 1.0 - u;
        let w = [m * m * m, 3.0 * u * m * m, 3.0 * u * u * m, u * u * u];
        let p = &self.ctrl;
        let mut r = V2::default();
        for i in 0..4 {
            r = r + (p[i + 2] - p[i + 1] * 2.0 + p[i]) * (20.0 * w[i]);
        }
        r
    }

    fn u_at(&self, s: f64) -> f64 {
        let s = s.clamp(0.0, self.len);
        let k = self.knots.partition_point(|kn| kn.s <= s).clamp(1, self.knots.len() - 1);
        let (a, b) = (self.knots[k - 1], self.knots[k]);
        let h = b.s - a.s;
        if h <= 0.0 {
            return a.u;
        }
        let t = (s - a.s) / h;
        let (t2, t3) = (t * t, t * t * t);
        let h00 = 2.0 * t3 - 3.0 * t2 + 1.0;
        let h10 = t3 - 2.0 * t2 + t;
        let h01 = -2.0 * t3 + 3.0 * t2;
        let h11 = t3 - t2;
        h00 * a.u + h10 * h * a.du + h01 * b.u + h11 * h * b.du
    }

    fn eval(&self, s: f64) -> CurvePoint {
        let u = self.u_at(s);
        let d1 = self.d1(u);
        let d2 = self.d2(u);
        let n = d1.norm().max(1e-9);
        CurvePoint { p: self.point(u), t: d1 * (1.0 / n), kappa: d1.cross(d2) / (n * n * n) }
    }
}

/// One piece of a path.
#[derive(Clone, Debug)]
enum Piece {
    Line { a: V2, t: V2, len: f64 },
    Bezier(Box<Bezier5>),
}

impl Piece {
    fn len(&self) -> f64 {
        match self {
            Piece::Line { len, .. } => *len,
            Piece::Bezier(b) => b.len,
        }
    }

    fn eval(&self, s: f64) -> CurvePoint {
        match self {
            Piece::Line { a, t, .. } => CurvePoint { p: *a + *t * s, t: *t, kappa: 0.0 },
            Piece::Bezier(b) => b.eval(s),
        }
    }
}

/// A continuous path of lines and Bézier curves, evaluated by arc length. Beyond its ends it is
/// extended along the end tangents.
#[derive(Clone, Debug)]
pub(crate) struct Path {
    pieces: Vec<Piece>,
    starts: Vec<f64>,
    len: f64,
}

impl Path {
    pub fn len(&self) -> f64 {
        self.len
    }

    pub fn eval(&self, s: f64) -> CurvePoint {
        if s <= 0.0 {
            let c = self.pieces[0].eval(0.0);
            return CurvePoint { p: c.p + c.t * s, t: c.t, kappa: if s == 0.0 { c.kappa } else { 0.0 } };
        }
        if s >= self.len {
            let last = self.pieces.len() - 1;
            let c = self.pieces[last].eval(self.pieces[last].len());
            let extra = s - self.len;
            return CurvePoint { p: c.p + c.t * extra, t: c.t, kappa: if extra == 0.0 { c.kappa } else { 0.0 } };
        }
        let k = self.starts.partition_point(|&st| st <= s).saturating_sub(1);
        self.pieces[k].eval(s - self.starts[k])
    }

    pub fn start(&self) -> CurvePoint {
        self.eval(0.0)
    }

    pub fn end(&self) -> CurvePoint {
        self.eval(self.len)
    }

    /// The path turned by `quarters` quarter turns counter-clockwise about the origin (exact:
    /// arc lengths and curve parameters do not change).
    pub fn rotated(&self, quarters: usize) -> Path {
        let pieces = self
            .pieces
            .iter()
            .map(|p| match p {
                Piece::Line { a, t, len } => Piece::Line { a: a.rot90(quarters), t: t.rot90(quarters), len: *len },
                Piece::Bezier(b) => {
                    let mut r = (**b).clone();
                    for c in &mut r.ctrl {
                        *c = c.rot90(quarters);
                    }
                    Piece::Bezier(Box::new(r))
                }
            })
            .collect();
        Path { pieces, starts: self.starts.clone(), len: self.len }
    }

    /// Points every `step` metres or less (both ends included), shifted `offset` metres to the left.
    pub fn sample(&self, step: f64, offset: f64) -> Vec<V2> {
        let n = ((self.len / step).ceil() as usize).max(1);
        (0..=n)
            .map(|i| {
                let c = self.eval(self.len * i as f64 / n as f64);
                c.p + c.t.left() * offset
            })
            .collect()
    }
}

/// Builds a [`Path`] piece by piece from a start point and direction.
pub(crate) struct PathBuilder {
    pieces: Vec<Piece>,
    pos: V2,
    dir: V2,
}

impl PathBuilder {
    pub fn new(start: V2, dir: V2) -> Self {
        PathBuilder { pieces: Vec::new(), pos: start, dir: dir.normalized() }
    }

    /// A straight piece to `p` (which should lie ahead along the current direction).
    pub fn line_to(mut self, p: V2) -> Self {
        let d = p - self.pos;
        let len = d.norm();
        if len > 1e-9 {
            let t = d * (1.0 / len);
            self.pieces.push(Piece::Line { a: self.pos, t, len });
            self.pos = p;
            self.dir = t;
        }
        self
    }

    /// A turn to `end`, arriving along `end_dir`, around the corner where the two tangent lines
    /// meet. Curvature is zero at both ends.
    pub fn turn_to(mut self, end: V2, end_dir: V2) -> Self {
        let e = end_dir.normalized();
        let den = self.dir.cross(e);
        let d = end - self.pos;
        let ctrl = if den.abs() < 1e-6 {
            let c = d.norm();
            [
                self.pos,
                self.pos + self.dir * (0.2 * c),
                self.pos + self.dir * (0.4 * c),
                end - e * (0.4 * c),
                end - e * (0.2 * c),
                end,
            ]
        } else {
            let a = d.cross(e) / den;
            let b = self.dir.cross(d) / den;
            let (alpha, beta) = (1.0 / 3.0, 0.8);
            [
                self.pos,
                self.pos + self.dir * (a * alpha),
                self.pos + self.dir * (a * beta),
                end - e * (b * beta),
                end - e * (b * alpha),
                end,
            ]
        };
        self.pieces.push(Piece::Bezier(Box::new(Bezier5::new(ctrl))));
        self.pos = end;
        self.dir = e;
        self
    }

    pub fn build(self) -> Path {
        let mut starts = Vec::with_capacity(self.pieces.len());
        let mut len = 0.0;
        for p in &self.pieces {
            starts.push(len);
            len += p.len();
        }
        assert!(!self.pieces.is_empty(), "a path needs at least one piece");
        Path { pieces: self.pieces, starts, len }
    }
}

/// A straight path from `a` to `b`.
pub(crate) fn straight(a: V2, b: V2) -> Path {
    PathBuilder::new(a, b - a).line_to(b).build()
}

/// An oriented box: centre, unit heading and half extents.
#[derive(Clone, Copy, Debug)]
pub(crate) struct OrientedBox {
    pub c: V2,
    pub ax: V2,
    pub half_len: f64,
    pub half_wid: f64,
}

impl OrientedBox {
    pub fn new(c: V2, heading: f64, length: f64, width: f64) -> Self {
        OrientedBox { c, ax: V2::from_angle(heading), half_len: 0.5 * length, half_wid: 0.5 * width }
    }

    fn radius(&self) -> f64 {
        (self.half_len * self.half_len + self.half_wid * self.half_wid).sqrt()
    }

    fn extent(&self, n: V2) -> f64 {
        self.half_len * self.ax.dot(n).abs() + self.half_wid * self.ax.left().dot(n).abs()
    }

    /// Whether the interiors overlap (separating axis test; touching boxes do not overlap).
    pub fn overlaps(&self, o: &OrientedBox) -> bool {
        let d = o.c - self.c;
        let r = self.radius() + o.radius();
        if d.dot(d) >= r * r {
            return false;
        }
        for n in [self.ax, self.ax.left(), o.ax, o.ax.left()] {
            if d.dot(n).abs() >= self.extent(n) + o.extent(n) {
                return false;
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_path_is_exact() {
        let p = straight(V2::new(0.0, 0.0), V2::new(3.0, 4.0));
        assert_eq!(p.len(), 5.0);
        let c = p.eval(2.5);
        assert!((c.p.x - 1.5).abs() < 1e-12 && (c.p.y - 2.0).abs() < 1e-12);
        // Extrapolation beyond the end keeps the direction.
        let e = p.eval(6.0);
        assert!((e.p.x - 3.6).abs() < 1e-12 && (e.p.y - 4.8).abs() < 1e-12);
    }

    #[test]
    fn quarter_turn_is_smooth_and_arc_length_parameterised() {
        let p = PathBuilder::new(V2::new(0.0, -10.0), V2::new(0.0, 1.0))
            .turn_to(V2::new(-10.0, 0.0), V2::new(-1.0, 0.0))
            .build();
        // Curvature vanishes at the ends and is positive (left turn) in between.
        assert!(p.eval(0.0).kappa.abs() < 1e-9);
        assert!(p.end().kappa.abs() < 1e-9);
        assert!(p.eval(p.len() / 2.0).kappa > 0.05);
        assert!((p.end().p.x + 10.0).abs() < 1e-9);
        // Consecutive samples 0.1 m apart along s are 0.1 m apart in the plane.
        let mut s = 0.0;
        while s + 0.1 <= p.len() {
            let d = p.eval(s).p.dist(p.eval(s + 0.1).p);
            assert!((d - 0.1).abs() < 1e-4, "step at s={s} is {d}");
            s += 0.1;
        }
    }

    #[test]
    fn boxes_overlap_only_when_they_do() {
        let a = OrientedBox::new(V2::new(0.0, 0.0), 0.0, 4.0, 2.0);
        assert!(a.overlaps(&OrientedBox::new(V2::new(3.9, 0.0), 0.0, 4.0, 2.0)));
        assert!(!a.overlaps(&OrientedBox::new(V2::new(4.1, 0.0), 0.0, 4.0, 2.0)));
        // A box rotated 45° beyond the corner, and one that cuts into it.
        let b = OrientedBox::new(V2::new(3.2, 2.2), std::f64::consts::FRAC_PI_4, 2.0, 1.0);
        assert!(!a.overlaps(&b));
        let c = OrientedBox::new(V2::new(2.6, 1.6), std::f64::consts::FRAC_PI_4, 2.0, 1.0);
        assert!(a.overlaps(&c));
    }

    #[test]
    fn wrap_angle_stays_in_range() {
        for a in [-7.0, -3.2, 0.0, 3.1, 3.2, 6.5, 13.0] {
            let w = wrap_angle(a);
            assert!(w > -std::f64::consts::PI - 1e-12 && w <= std::f64::consts::PI + 1e-12);
            assert!(((a - w) / (2.0 * std::f64::consts::PI)).round() * 2.0 * std::f64::consts::PI - (a - w) < 1e-9);
        }
    }
}
