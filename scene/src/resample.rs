//! Temporal subsampling: every `stride`-th step, aligned so the current step is kept. The small
//! preset runs on WOMD scenes at stride 5 (0.5 s steps: 19 steps, current step 2), a fifth of the
//! tokens, which is what lets it answer within the browser's latency budget.

use super::{Scene, Timing, Track};

/// How the steps of a scene subsampled by [`Scene::subsample`] line up with the original's: the
/// one place the stride arithmetic lives. The kept steps are `c % stride + k·stride` for the
/// original current step `c`, so the current step is kept and becomes step `c / stride`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stride {
    /// Every `stride`-th step is kept (at least 1).
    pub stride: usize,
    /// The original scene's current step.
    pub current_step: usize,
}

impl Stride {
    /// The alignment of `timing` subsampled by `stride` (0 counts as 1).
    pub fn new(stride: usize, timing: &Timing) -> Stride {
        Stride { stride: stride.max(1), current_step: timing.current_step }
    }

    /// The original step of prepared step `k`.
    pub fn original_step(&self, k: usize) -> usize {
        self.current_step % self.stride + k * self.stride
    }

    /// The prepared scene's current step.
    pub fn prepared_current_step(&self) -> usize {
        self.current_step / self.stride
    }

    /// The original steps kept out of `num_steps`, in order.
    pub fn kept_steps(&self, num_steps: usize) -> impl Iterator<Item = usize> + use<> {
        (self.current_step % self.stride..num_steps).step_by(self.stride)
    }

    /// The original future steps kept (after the current step) out of `num_steps`, in order:
    /// the steps a prediction has.
    pub fn future_steps(&self, num_steps: usize) -> impl Iterator<Item = usize> + use<> {
        (self.current_step + self.stride..num_steps).step_by(self.stride)
    }

    /// Number of prepared future steps out of `num_steps` original steps.
    pub fn num_future_steps(&self, num_steps: usize) -> usize {
        self.future_steps(num_steps).count()
    }

    /// Seconds between prepared steps for original steps of `dt` seconds.
    pub fn seconds_per_step(&self, dt: f32) -> f32 {
        dt * self.stride as f32
    }

    /// Prepared step position of original step `step` (fractional between kept steps), counted
    /// from the prepared current step: 0 at the current step, 1 at the first future step.
    pub fn steps_after_current(&self, step: usize) -> f64 {
        (step as f64 - self.current_step as f64) / self.stride as f64
    }
}

impl Scene {
    /// The scene at every `stride`-th step, keeping the current step (and every step
    /// `current ± k·stride`). `stride` 0 or 1 returns the scene unchanged.
    pub fn subsample(&self, stride: usize) -> Scene {
        if stride <= 1 {
            return self.clone();
        }
        let alignment = Stride::new(stride, &self.timing);
        let steps: Vec<usize> = alignment.kept_steps(self.timing.num_steps).collect();
        let pick = |v: &[f64]| steps.iter().map(|&s| v[s]).collect::<Vec<_>>();
        let pick32 = |v: &[f32]| steps.iter().map(|&s| v[s]).collect::<Vec<_>>();
        let mut scene = self.clone();
        scene.timing.dt = alignment.seconds_per_step(self.timing.dt);
        scene.timing.num_steps = steps.len();
        scene.timing.current_step = alignment.prepared_current_step();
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
    use crate::{Agent, AgentKind, RoadGraph, SCENE_FORMAT_VERSION, SceneMetadata, SceneSource, Timing, Track};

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
            signals: vec![crate::TrafficSignal { lane_id: 1, stop_point: [0.0; 3], states: vec![None; 91] }],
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

    #[test]
    fn stride_maps_prepared_steps_to_the_original_ones() {
        let stride = super::Stride::new(5, &Timing::WOMD);
        assert_eq!(stride.prepared_current_step(), 2);
        assert_eq!(stride.original_step(0), 0);
        assert_eq!(stride.original_step(2), 10);
        assert_eq!(stride.original_step(18), 90);
        assert_eq!(stride.kept_steps(91).count(), 19);
        assert_eq!(stride.future_steps(91).collect::<Vec<_>>()[..2], [15, 20]);
        assert_eq!(stride.num_future_steps(91), 16);
        assert_eq!(stride.seconds_per_step(0.1), 0.5);
        assert_eq!(stride.steps_after_current(20), 2.0);
        let unit = super::Stride::new(0, &Timing::WOMD);
        assert_eq!((unit.stride, unit.original_step(7), unit.num_future_steps(91)), (1, 7, 80));
    }
}
