//! Pedestrians: they walk along sidewalks and cross at crosswalks. Vehicles give way to them on
//! crosswalks on their path; a pedestrian still waits at the kerb (or between lanes) for a
//! vehicle that is fast and close, since it may not stop, and at a signalised intersection for
//! the walk phase parallel to its crossing.

use super::network::Curb;
use super::right_of_way::ZoneView;
use super::rng::SceneRng;

/// Speed above which a pedestrian does not trust an approaching vehicle to stop, m/s.
const TRUSTED_SPEED: f64 = 4.0;

/// Whether a vehicle goes before a pedestrian at a crosswalk zone: only when it moves faster than
/// a pedestrian trusts and would arrive within the pedestrian's accepted gap.
pub(crate) fn vehicle_goes_first(vehicle: &ZoneView, pedestrian_gap: f64) -> bool {
    vehicle.v > TRUSTED_SPEED && vehicle.t_arr < pedestrian_gap
}

/// Distance a vehicle keeps from a crosswalk it yields at, metres.
pub(crate) const VEHICLE_MARGIN: f64 = 1.0;
/// Distance a pedestrian keeps from a lane it waits to cross, metres.
pub(crate) const PEDESTRIAN_MARGIN: f64 = 0.3;

/// A starting position for a pedestrian already on its walkway when the simulation starts: on
/// the sidewalk, before or after the crossing (never on the carriageway).
pub(crate) fn initial_position(rng: &mut SceneRng, len: f64, curb: Option<Curb>, body_len: f64) -> f64 {
    let margin = body_len + 1.0;
    match curb {
        Some(c) => {
            let before = (c.s - margin).max(0.0);
            let after = (len - (c.end + margin)).max(0.0);
            if rng.uniform(0.0, before + after) < before {
                rng.uniform(0.5 * body_len, (c.s - margin).max(0.5 * body_len))
            } else {
                rng.uniform(c.end + margin, len.max(c.end + margin))
            }
        }
        None => rng.uniform(0.5 * body_len, (len - margin).max(0.5 * body_len)),
    }
}

#[cfg(test)]
mod tests {
    use super::super::right_of_way::{Motion, ZoneView};
    use super::*;

    #[test]
    fn fast_close_vehicles_go_first_slow_or_far_ones_do_not() {
        let view = |s: f64, v: f64| {
            let m = Motion {
                s,
                length: 4.5,
                v,
                a_max: 1.5,
                v_cross: 12.0,
                b_commit: 3.5,
                reaction: 0.5,
                stop_s: f64::INFINITY,
            };
            ZoneView::new(40.0, 44.0, &m)
        };
        assert!(vehicle_goes_first(&view(20.0, 12.0), 3.0));
        assert!(!vehicle_goes_first(&view(-40.0, 12.0), 3.0));
        assert!(!vehicle_goes_first(&view(33.0, 2.0), 3.0));
    }

    #[test]
    fn initial_positions_avoid_the_carriageway() {
        let mut rng = SceneRng::new(3, 1, 4, 0);
        let curb = Curb { s: 27.0, end: 41.0, axis: None };
        for _ in 0..500 {
            let s = initial_position(&mut rng, 70.0, Some(curb), 0.6);
            assert!(s <= 27.0 - 1.6 || s >= 41.0 + 1.6, "{s}");
            assert!((0.3..=70.0).contains(&s));
        }
    }
}
