//! The constant-velocity baseline every model figure is reported beside (the only one: the
//! anchors' straight extrapolation, `AnchorConfig::straight`, is an input of the model, not a
//! baseline).

use crate::input::frame::SceneFrame;
use crate::output::forecast::{AgentForecast, Forecast};
use scene::Scene;

/// The constant-velocity baseline: one future per agent continuing its velocity at the current
/// step (or at its last valid past step), heading held; probability 1.
pub fn constant_velocity(scene: &Scene, frame: &SceneFrame, agents: &[usize]) -> Forecast {
    let c = scene.timing.current_step;
    let dt = scene.timing.dt;
    let horizon = scene.timing.num_steps - c - 1;
    let agents = agents
        .iter()
        .map(|&a| {
            let track = &scene.agents[a].track;
            let last = (0..=c.min(track.len().saturating_sub(1))).rev().find(|&s| track.valid[s]);
            let (p, v, h, s0) = match last {
                Some(s) => (
                    frame.to_frame([track.x[s], track.y[s], track.z[s]]),
                    frame.rotate([track.vx[s], track.vy[s]]),
                    frame.heading_to_frame(track.heading[s]),
                    s,
                ),
                None => ([0.0; 3], [0.0; 2], 0.0, c),
            };
            let positions = (1..=horizon)
                .map(|k| {
                    let elapsed = (c + k - s0) as f32 * dt;
                    [p[0] + v[0] * elapsed, p[1] + v[1] * elapsed, p[2]]
                })
                .collect();
            AgentForecast::certain(a, positions, vec![h; horizon])
        })
        .collect();
    Forecast::certain(agents)
}
