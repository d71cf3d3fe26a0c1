//! Angles, wrapped one way everywhere: to `(-π, π]`, exactly (an angle already in range comes
//! back unchanged, bit for bit).

use std::f64::consts::{PI, TAU};

/// `a` wrapped to `(-π, π]`.
pub fn wrap(a: f64) -> f64 {
    let r = a % TAU;
    if r > PI {
        r - TAU
    } else if r <= -PI {
        r + TAU
    } else {
        r
    }
}

/// `a` wrapped to `(-π, π]`, in `f32`.
pub fn wrap_f32(a: f32) -> f32 {
    use std::f32::consts::{PI, TAU};
    let r = a % TAU;
    if r > PI {
        r - TAU
    } else if r <= -PI {
        r + TAU
    } else {
        r
    }
}

/// The signed difference `a − b`, wrapped to `(-π, π]`.
pub fn difference(a: f32, b: f32) -> f32 {
    wrap_f32(a - b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wraps_into_the_half_open_interval() {
        assert_eq!(wrap(PI), PI);
        assert!((wrap(-PI) - PI).abs() < 1e-12);
        assert!((wrap(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap(-7.0) - (-7.0 + TAU)).abs() < 1e-12);
        assert_eq!(wrap(0.25), 0.25);
        assert_eq!(wrap(-0.3), -0.3);
        assert_eq!(wrap_f32(-2.9), -2.9);
        assert!((wrap_f32(7.0) - (7.0 - std::f32::consts::TAU)).abs() < 1e-6);
        assert!((difference(3.0, -3.0) - (6.0 - std::f32::consts::TAU)).abs() < 1e-6);
    }
}
