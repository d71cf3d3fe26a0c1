//! Temporal subsampling: every `stride`-th step, aligned so the current step is kept. The small
//! preset runs on WOMD scenes at stride 5 (0.5 s steps: 19 steps, current step 2), a fifth of the
//! tokens, which is what lets it answer within the browser's latency budget.

use super::{Scene, Track};

impl Scene {
    /// The scene at every `stride`-th step, keeping the current step (and every step
    /// `current ± k·stride`). `stride` 0 or 1 returns the scene unchanged.
    pub fn subsample(&self, stride: usize) -> Scene {
        if stride <= 1 {
            return self.clone();
        }
        let c = self.timing.current_step;
        let steps: Vec<usize> = (c % stride..self.timing.num_steps).step_by(stride).collect();
        let pick = |v: &[f64]| steps.iter().map(|&s| v[s]).collect::<Vec<_>>();
        let pick32 = |v: &[f32]| steps.iter().map(|&s| v[s]).collect::<Vec<_>>();
        let mut scene = self.clone();
        scene.timing.dt = self.timing.dt * stride as f32;
        scene.timing.num_steps = steps.len();
        scene.timing.current_step = c / stride;
        for agent in &mut scene.agents {
            let t = &agent.track;
            agent.track = Track {
                x: pick(&t.x),
                y: pick(&t.y),
                z: pick(&t.z),
                heading: pick32(&t.heading),
                vx: pick32(&t.vx),
                vy: pick32(&t.vy),
                valid: steps.iter().map(|&s| t.valid[s]).collect(),
            };
        }
        for signal in &mut scene.signals {
            signal.states = steps.iter().map(|&s| signal.states[s]).collect();
        }
        scene
    }
}

#[cfg(test)]
mod tests {
    use crate::Scene;
    use crate::scene::{Agent, AgentKind, RoadGraph, SCENE_FORMAT_VERSION, SceneMetadata, SceneSource, Timing, Track};

    #[test]
    fn womd_timing_at_stride_five_keeps_the_current_step() {
        let mut track = Track::invalid(91);
        for t in 0..91 {
            track.set(t, t as f64, 0.0, 0.0, 0.0, 10.0, 0.0);
        }
        track.valid[45] = false;
        let scene = Scene {
            version: SCENE_FORMAT_VERSION,
            id: "s".into(),
            timing: Timing::WOMD,
            agents: vec![Agent {
                id: "a".into(),
                kind: AgentKind::Vehicle,
                length: 4.0,
                width: 2.0,
                height: 1.5,
                track,
            }],
            av: Some(0),
            to_predict: vec![0],
            interacting_pair: None,
            road_graph: RoadGraph::default(),
            signals: vec![crate::scene::TrafficSignal { lane_id: 1, stop_point: [0.0; 3], states: vec![None; 91] }],
            metadata: SceneMetadata::new(SceneSource::Synthetic),
        };
        let s = scene.subsample(5);
        assert_eq!(s.timing, Timing { dt: 0.5, num_steps: 19, current_step: 2 });
        assert_eq!(s.agents[0].track.x[2], 10.0);
        assert_eq!(s.agents[0].track.x[18], 90.0);
        assert!(!s.agents[0].track.valid[9]);
        assert_eq!(s.signals[0].states.len(), 19);
        assert!(s.validate().is_ok());
        assert_eq!(scene.subsample(1), scene);
    }
}
