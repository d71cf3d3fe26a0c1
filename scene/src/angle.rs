//! Angles, wrapped to one range everywhere: `(-π, π]`.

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

/// `a` wrapped to `(-π, π]`, in `f32`, through `rem_euclid`: unlike [`wrap`] a negative angle
/// already in range can come back an `f32` ulp off. Kept in this form because the lane-following
/// anchors are built with it: the shipped models' futures stay bit for bit what they were
/// trained and measured with (the exact form moves the vehicles' minADE@8s by 1.5 mm).
pub fn wrap_f32(a: f32) -> f32 {
    use std::f32::consts::{PI, TAU};
    let d = a.rem_euclid(TAU);
    if d > PI { d - TAU } else { d }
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
        assert!((wrap_f32(-2.9) + 2.9).abs() < 1e-6);
        assert!((wrap_f32(7.0) - (7.0 - std::f32::consts::TAU)).abs() < 1e-6);
        assert!((difference(3.0, -3.0) - (6.0 - std::f32::consts::TAU)).abs() < 1e-6);
    }
}
