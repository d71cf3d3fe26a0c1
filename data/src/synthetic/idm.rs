//! Longitudinal control: the Intelligent Driver Model (Treiber, Hennecke & Helbing 2000) for
//! following a leader, a kinematic cap on braking for stationary stop points (IDM brakes harder
//! than needed when a stop point appears inside its comfortable distance), and a jerk-limited
//! actuator that turns the commanded acceleration into the applied one.

use super::driver::DriverParams;

/// Hardest braking any agent applies, m/s².
pub(crate) const B_MAX: f64 = 7.0;

/// Free-road acceleration towards `v0` (IDM with acceleration exponent 4; never below -`b_comf`
/// when faster than `v0`, so that a lower speed limit ahead is approached comfortably).
pub(crate) fn free_accel(v: f64, v0: f64, p: &DriverParams) -> f64 {
    let v0 = v0.max(0.1);
    let r = v / v0;
    let r2 = r * r;
    let a = p.a_max * (1.0 - r2 * r2);
    if v > v0 { a.max(-p.b_comf) } else { a }
}

/// IDM acceleration behind a leader `gap` metres ahead (bumper to bumper) moving at `v_lead`.
pub(crate) fn follow_accel(v: f64, v0: f64, gap: f64, v_lead: f64, p: &DriverParams) -> f64 {
    let free = free_accel(v, v0, p);
    if gap <= 0.05 {
        return -B_MAX;
    }
    let dv = v - v_lead;
    let s_star = p.min_gap + (v * p.headway + v * dv / (2.0 * (p.a_max * p.b_comf).sqrt())).max(0.0);
    let q = s_star / gap;
    (free.min(p.a_max) - p.a_max * q * q).max(-B_MAX)
}

/// Standstill gap an agent keeps to a stop point (stop line, yield point), metres.
pub(crate) const STOP_GAP: f64 = 0.5;

/// Acceleration to stop with the front `dist` metres before a stationary stop point: IDM with a
/// short standstill gap, but never braking harder than 1.3 times the constant deceleration that
/// would stop exactly there (plus a little), as long as that is below [`B_MAX`]. An agent that
/// is already at (or slightly past) its standstill position brakes just hard enough to stop
/// before the stop point itself.
pub(crate) fn stop_accel(v: f64, v0: f64, dist: f64, p: &DriverParams) -> f64 {
    let room = dist - STOP_GAP;
    if room <= 0.05 {
        if v <= 0.05 {
            return -0.5;
        }
        let needed = v * v / (2.0 * dist.max(0.1));
        return -(1.2 * needed).clamp(0.5, B_MAX);
    }
    let mut q = *p;
    q.min_gap = STOP_GAP;
    let idm = follow_accel(v, v0, dist, 0.0, &q);
    let needed = v * v / (2.0 * room);
    if needed >= B_MAX {
        return -B_MAX;
    }
    idm.max(-(1.3 * needed + 0.2).min(B_MAX))
}

/// Acceleration that brings the speed down to `v_target` by `dist` metres ahead (at a constant
/// deceleration a little above the one needed); unbounded above when already slow enough.
pub(crate) fn speed_limit_accel(v: f64, v_target: f64, dist: f64) -> f64 {
    if v <= v_target {
        return f64::INFINITY;
    }
    (1.2 * (v_target * v_target - v * v) / (2.0 * dist.max(1.0))).max(-B_MAX)
}

/// Stopping distance at deceleration `b`, metres.
pub(crate) fn braking_distance(v: f64, b: f64) -> f64 {
    v * v / (2.0 * b)
}

/// Time to cover `d` metres starting at `v`, accelerating at `a` up to `vmax` (then cruising).
pub(crate) fn time_to_cover(d: f64, v: f64, a: f64, vmax: f64) -> f64 {
    if d <= 0.0 {
        return 0.0;
    }
    let v = v.max(0.0);
    let vmax = vmax.max(0.5);
    if v >= vmax {
        return d / v;
    }
    let da = (vmax * vmax - v * v) / (2.0 * a);
    if d <= da { (-v + (v * v + 2.0 * a * d).sqrt()) / a } else { (vmax - v) / a + (d - da) / vmax }
}

/// Jerk limit while accelerating or easing off the brake, m/s³.
const JERK_UP: f64 = 5.0;
/// Jerk limit when braking normally, m/s³.
const JERK_DOWN: f64 = 9.0;
/// Jerk limit when braking hard (command below -4 m/s²), m/s³.
const JERK_EMERGENCY: f64 = 25.0;

/// The applied acceleration after one step of `dt` from `a_prev` towards `a_cmd`, and the speed
/// and distance travelled in that step (never reversing: an agent that would stop mid-step stops).
pub(crate) fn actuate(v: f64, a_prev: f64, a_cmd: f64, dt: f64) -> (f64, f64, f64) {
    let mut a_cmd = a_cmd;
    // Near standstill, ease the brake off in proportion to the speed (no jolt when stopping;
    // it costs at most a few centimetres of stopping distance).
    let mut up = JERK_UP;
    if a_cmd < 0.0 && v < 2.0 {
        a_cmd = a_cmd.max(-(2.5 * v + 0.3));
        up = JERK_EMERGENCY;
    }
    let down = if a_cmd < -4.0 { JERK_EMERGENCY } else { JERK_DOWN };
    let a = a_prev + (a_cmd - a_prev).clamp(-down * dt, up * dt);
    let v_new = v + a * dt;
    if v_new >= 0.0 {
        (a, v_new, v * dt + 0.5 * a * dt * dt)
    } else {
        // Stops within the step.
        let t_stop = v / -a;
        (0.0, 0.0, 0.5 * v * t_stop)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> DriverParams {
        DriverParams::typical()
    }

    #[test]
    fn free_road_accelerates_then_settles() {
        let p = params();
        assert!((free_accel(0.0, 14.0, &p) - 1.5).abs() < 1e-12);
        assert!(free_accel(14.0, 14.0, &p).abs() < 1e-12);
        assert!(free_accel(20.0, 14.0, &p) >= -p.b_comf);
    }

    #[test]
    fn follower_settles_behind_a_standing_car_without_touching() {
        let p = params();
        let (mut x, mut v, mut a) = (0.0, 14.0, 0.0);
        let obstacle = 150.0;
        let mut min_gap = f64::INFINITY;
        for _ in 0..600 {
            let cmd = follow_accel(v, p.v_des, obstacle - x, 0.0, &p);
            let (na, nv, dx) = actuate(v, a, cmd, 0.1);
            a = na;
            v = nv;
            x += dx;
            min_gap = min_gap.min(obstacle - x);
            assert!(a >= -B_MAX - 1e-9);
        }
        assert!(v < 0.05, "still moving at {v}");
        assert!(min_gap > 0.5 && min_gap < 3.0, "gap {min_gap}");
    }

    #[test]
    fn stop_point_is_approached_smoothly() {
        let p = params();
        let (mut x, mut v, mut a) = (0.0, 12.0, 0.0);
        let line = 45.0;
        let mut max_jerk: f64 = 0.0;
        let mut min_a: f64 = 0.0;
        for _ in 0..400 {
            let cmd = stop_accel(v, p.v_des, line - x, &p);
            let (na, nv, dx) = actuate(v, a, cmd, 0.1);
            max_jerk = max_jerk.max((na - a).abs() / 0.1);
            min_a = min_a.min(na);
            a = na;
            v = nv;
            x += dx;
        }
        assert!(x < line && x > line - 3.0, "stopped at {x}");
        assert!(min_a > -4.5, "braked at {min_a}");
        assert!(max_jerk <= JERK_DOWN + 1e-9, "jerk {max_jerk}");
    }

    #[test]
    fn time_to_cover_matches_kinematics() {
        assert_eq!(time_to_cover(0.0, 3.0, 1.0, 10.0), 0.0);
        assert!((time_to_cover(20.0, 10.0, 1.0, 10.0) - 2.0).abs() < 1e-12);
        // From rest at 2 m/s²: 4 m takes 2 s.
        assert!((time_to_cover(4.0, 0.0, 2.0, 10.0) - 2.0).abs() < 1e-12);
        // Accelerate to 4 m/s (4 m in 2 s), then 8 m more at 4 m/s.
        assert!((time_to_cover(12.0, 0.0, 2.0, 4.0) - 4.0).abs() < 1e-12);
    }
}
