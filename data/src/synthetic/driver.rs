//! Hidden per-agent parameters: how each driver, cyclist or pedestrian behaves. They are drawn
//! per agent and never written into the scene, so that one observed past admits several
//! plausible futures (an aggressive driver accepts a shorter gap, runs an amber, does not let a
//! merger in; a cautious one waits).

use super::rng::SceneRng;
use scene::AgentKind;

/// Behaviour parameters of one agent.
#[derive(Clone, Copy, Debug)]
pub(crate) struct DriverParams {
    /// Desired speed on a free road, m/s.
    pub v_des: f64,
    /// Desired time headway to the leader, s.
    pub headway: f64,
    /// Minimum bumper-to-bumper gap at standstill, m.
    pub min_gap: f64,
    /// Maximum acceleration, m/s².
    pub a_max: f64,
    /// Comfortable deceleration, m/s² (positive).
    pub b_comf: f64,
    /// Extra time, beyond its own clearing time, that an agent wants before a priority agent
    /// arrives, to accept a gap, s.
    pub gap_accept: f64,
    /// Delay before moving off from standstill once free to go, s.
    pub reaction: f64,
    /// 0 (cautious) … 1 (aggressive): amber decisions, merging, lane changes.
    pub aggressiveness: f64,
    /// 0 … 1: willingness to slow down or change lanes to let a merging vehicle in.
    pub courtesy: f64,
    /// Largest lateral acceleration accepted in curves, m/s².
    pub a_lat: f64,
    /// Time spent at standstill at a stop sign, s.
    pub stop_dwell: f64,
}

impl DriverParams {
    /// A middle-of-the-road driver, for tests that vary one parameter at a time.
    #[cfg(test)]
    pub fn typical() -> Self {
        DriverParams {
            v_des: 14.0,
            headway: 1.5,
            min_gap: 2.0,
            a_max: 1.5,
            b_comf: 2.0,
            gap_accept: 2.0,
            reaction: 0.5,
            aggressiveness: 0.5,
            courtesy: 0.5,
            a_lat: 2.5,
            stop_dwell: 0.5,
        }
    }

    /// The parameters of an agent of `kind` drawn from that kind's prior (a pedestrian's for any
    /// kind that is neither a vehicle nor a cyclist).
    pub fn of_kind(kind: AgentKind, rng: &mut SceneRng, speed_limit: f64) -> Self {
        match kind {
            AgentKind::Vehicle => DriverParams::vehicle(rng, speed_limit),
            AgentKind::Cyclist => DriverParams::cyclist(rng),
            _ => DriverParams::pedestrian(rng),
        }
    }

    /// A driver of a car, van or truck on a road with the given speed limit.
    pub fn vehicle(rng: &mut SceneRng, speed_limit: f64) -> Self {
        let aggr = rng.unit();
        DriverParams {
            v_des: speed_limit * rng.normal_in(0.92 + 0.16 * aggr, 0.05, 0.78, 1.2),
            headway: rng.normal_in(1.7 - 0.7 * aggr, 0.15, 0.8, 2.2),
            min_gap: rng.normal_in(2.4 - 0.9 * aggr, 0.3, 1.2, 3.2),
            a_max: rng.normal_in(1.3 + 0.9 * aggr, 0.2, 0.9, 2.6),
            b_comf: rng.normal_in(1.8 + 0.9 * aggr, 0.25, 1.3, 3.2),
            gap_accept: rng.normal_in(2.4 - 1.4 * aggr, 0.3, 0.7, 3.2),
            reaction: rng.uniform(0.3, 1.1),
            aggressiveness: aggr,
            courtesy: rng.unit() * (1.0 - 0.5 * aggr),
            a_lat: rng.uniform(1.8, 2.8),
            stop_dwell: rng.uniform(0.3, 1.2),
        }
    }

    /// A cyclist: slow, gentle, keeps to the right edge of the lane.
    pub fn cyclist(rng: &mut SceneRng) -> Self {
        let aggr = rng.unit();
        DriverParams {
            v_des: rng.uniform(4.0, 6.5),
            headway: rng.uniform(0.9, 1.4),
            min_gap: rng.uniform(1.0, 1.8),
            a_max: rng.uniform(0.7, 1.1),
            b_comf: rng.uniform(1.5, 2.3),
            gap_accept: rng.uniform(1.5, 3.0),
            reaction: rng.uniform(0.4, 1.0),
            aggressiveness: aggr,
            courtesy: rng.unit(),
            a_lat: rng.uniform(1.5, 2.2),
            stop_dwell: rng.uniform(0.3, 1.0),
        }
    }

    /// A pedestrian.
    pub fn pedestrian(rng: &mut SceneRng) -> Self {
        DriverParams {
            v_des: rng.normal_in(1.35, 0.18, 0.9, 1.85),
            headway: rng.uniform(0.6, 1.0),
            min_gap: rng.uniform(0.5, 0.9),
            a_max: rng.uniform(0.8, 1.3),
            b_comf: rng.uniform(1.2, 2.0),
            gap_accept: rng.uniform(2.0, 4.5),
            reaction: rng.uniform(0.2, 0.8),
            aggressiveness: rng.unit(),
            courtesy: rng.unit(),
            a_lat: 10.0,
            stop_dwell: 0.0,
        }
    }
}

/// Size of an agent's box, metres.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Body {
    pub length: f64,
    pub width: f64,
    pub height: f64,
}

impl Body {
    /// A box for an agent of `kind`: mostly cars, some vans and pick-ups, a few short trucks.
    pub fn random(rng: &mut SceneRng, kind: AgentKind) -> Self {
        match kind {
            AgentKind::Vehicle => match rng.weighted(&[0.8, 0.15, 0.05]) {
                0 => Body {
                    length: rng.uniform(4.2, 5.0),
                    width: rng.uniform(1.75, 1.95),
                    height: rng.uniform(1.4, 1.65),
                },
                1 => {
                    Body { length: rng.uniform(5.0, 5.8), width: rng.uniform(1.9, 2.05), height: rng.uniform(1.8, 2.3) }
                }
                _ => {
                    Body { length: rng.uniform(6.5, 8.0), width: rng.uniform(2.2, 2.45), height: rng.uniform(2.8, 3.3) }
                }
            },
            AgentKind::Cyclist => {
                Body { length: rng.uniform(1.65, 1.9), width: rng.uniform(0.55, 0.75), height: rng.uniform(1.6, 1.85) }
            }
            AgentKind::Pedestrian | AgentKind::Other => {
                Body { length: rng.uniform(0.5, 0.8), width: rng.uniform(0.5, 0.8), height: rng.uniform(1.5, 1.9) }
            }
        }
    }
}
