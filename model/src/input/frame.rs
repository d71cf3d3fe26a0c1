//! The scene frame (the paper's scene-centric representation): every input and output is
//! centred and rotated on the agent of interest ([`Scene::agent_of_interest`]) at the current
//! step. [`SceneFrame`] converts both ways, world → frame for the inputs and frame → world for
//! drawing and exporting the futures.

use scene::Scene;

/// The scene frame: the origin and heading of the agent of interest at the current step.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SceneFrame {
    /// World position of the origin.
    pub origin: [f64; 3],
    /// World heading of the frame's x axis.
    pub heading: f64,
}

impl SceneFrame {
    /// World → frame position.
    pub fn to_frame(&self, p: [f64; 3]) -> [f32; 3] {
        let (s, c) = self.heading.sin_cos();
        let (dx, dy) = (p[0] - self.origin[0], p[1] - self.origin[1]);
        [(c * dx + s * dy) as f32, (-s * dx + c * dy) as f32, (p[2] - self.origin[2]) as f32]
    }

    /// World → frame vector (velocity).
    pub fn rotate(&self, v: [f32; 2]) -> [f32; 2] {
        let (s, c) = self.heading.sin_cos();
        let (x, y) = (v[0] as f64, v[1] as f64);
        [(c * x + s * y) as f32, (-s * x + c * y) as f32]
    }

    /// World → frame heading, wrapped to `(-π, π]`.
    pub fn heading_to_frame(&self, h: f32) -> f32 {
        scene::angle::wrap(h as f64 - self.heading) as f32
    }

    /// Frame → world position (x, y).
    pub fn to_world(&self, p: [f32; 3]) -> [f64; 2] {
        let (s, c) = self.heading.sin_cos();
        let (x, y) = (p[0] as f64, p[1] as f64);
        [self.origin[0] + c * x - s * y, self.origin[1] + s * x + c * y]
    }

    /// Frame → world heading (not wrapped).
    pub fn heading_to_world(&self, h: f32) -> f64 {
        h as f64 + self.heading
    }
}

/// Where the agent was last seen: its last valid step at or before the current one. An agent
/// seen only after the current step has none — its future is what is predicted, so nothing
/// about the input (the frame, which agents are kept) may depend on it.
pub(crate) fn reference_step(scene: &Scene, a: usize) -> Option<usize> {
    let track = &scene.agents.get(a)?.track;
    let c = scene.timing.current_step;
    (0..=c.min(track.len().saturating_sub(1))).rev().find(|&s| track.valid.get(s).copied().unwrap_or(false))
}

/// World position of agent `a` at step `s`, where the track has one.
pub(crate) fn world_position(scene: &Scene, a: usize, s: usize) -> Option<[f64; 3]> {
    let t = &scene.agents.get(a)?.track;
    Some([*t.x.get(s)?, *t.y.get(s)?, *t.z.get(s)?])
}

/// The scene frame: the agent of interest ([`Scene::agent_of_interest`]) where it was last seen
/// ([`reference_step`]); if it was never seen up to the current step, the first agent that was;
/// the world's axes if none was.
pub fn scene_frame(scene: &Scene) -> SceneFrame {
    let seen = std::iter::once(scene.agent_of_interest())
        .chain(0..scene.agents.len())
        .find_map(|a| reference_step(scene, a).map(|s| (a, s)));
    let (a, step) = match seen {
        Some((a, s)) => (a, Some(s)),
        None => (0, None),
    };
    let origin = step.and_then(|s| world_position(scene, a, s)).unwrap_or([0.0; 3]);
    let heading = step.and_then(|s| scene.agents[a].track.heading.get(s).copied()).unwrap_or(0.0) as f64;
    SceneFrame { origin, heading }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn world_and_frame_convert_both_ways() {
        let frame = SceneFrame { origin: [10.0, -5.0, 1.0], heading: 0.7 };
        let world = [13.0, -1.0, 2.0];
        let local = frame.to_frame(world);
        let back = frame.to_world(local);
        assert!((back[0] - world[0]).abs() < 1e-5 && (back[1] - world[1]).abs() < 1e-5, "{back:?}");
        assert!((local[2] - 1.0).abs() < 1e-6);
        let h = frame.heading_to_frame(2.0);
        assert!((frame.heading_to_world(h) - 2.0).abs() < 1e-6);
        assert!((frame.heading_to_frame(0.7 + 2.0 * std::f32::consts::PI) - 0.0).abs() < 1e-5);
    }
}
