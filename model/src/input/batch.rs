//! Batching scenes with different numbers of agents and road-graph elements: every axis is
//! padded to the largest scene of the batch (road-graph axes to at least one element, so a batch
//! without a road graph or signals still has well-formed, fully padded tensors).

use crate::input::features::{AGENT_EXTRA_FEATURES, DYNAMIC_EXTRA_FEATURES, STATIC_EXTRA_FEATURES};
use crate::input::features::{FeatureError, MAX_POLYLINE_POINTS, SceneFeatures};
use crate::nn::encoder::{ANCHOR_CHANNELS, EncoderInput};
use burn::tensor::{Device, Tensor, TensorData};

/// A batch of scenes: the model input and the training targets.
#[derive(Debug, Clone)]
pub struct Batch {
    /// The model input.
    pub input: EncoderInput,
    /// Ground truth `[batch, agents, time, 4]`: x, y, z, heading in each scene's frame.
    pub ground_truth: Tensor<4>,
    /// `[batch, agents, time]`: 1 where the ground truth exists and the agent slot is real.
    pub ground_truth_valid: Tensor<3>,
    /// `[batch, agents]`: 1 for real agents the scene asks to predict.
    pub predicted: Tensor<2>,
    /// `[batch, agents, time]`: 1 where the task hid the step (or it is padded).
    pub hidden: Tensor<3>,
}

fn float(values: &[bool]) -> Vec<f32> {
    values.iter().map(|&v| if v { 1.0 } else { 0.0 }).collect()
}

/// Copies `src` into `dst` at `offset`.
fn place(dst: &mut [f32], src: &[f32], offset: usize) {
    dst[offset..offset + src.len()].copy_from_slice(src);
}

/// Pads and stacks scene features into tensors on `device`.
pub fn batch(scenes: &[SceneFeatures], embedding_dim: usize, device: &Device) -> Result<Batch, FeatureError> {
    let first = scenes.first().ok_or(FeatureError::EmptyBatch)?;
    let t = first.num_steps;
    if let Some(other) = scenes.iter().find(|s| s.num_steps != t) {
        return Err(FeatureError::StepsDiffer(t, other.num_steps));
    }
    let f = first.num_futures;
    if let Some(other) = scenes.iter().find(|s| s.num_futures != f) {
        return Err(FeatureError::FuturesDiffer(f, other.num_futures));
    }
    let e = embedding_dim;
    let (fa, fd, fs) = (4 * e + AGENT_EXTRA_FEATURES, 4 * e + DYNAMIC_EXTRA_FEATURES, 3 * e + STATIC_EXTRA_FEATURES);
    let b = scenes.len();
    let a = scenes.iter().map(|s| s.agent_indices.len()).max().unwrap_or(1).max(1);
    let gs = scenes.iter().map(|s| s.num_polylines).max().unwrap_or(0).max(1);
    let gd = scenes.iter().map(|s| s.num_signals).max().unwrap_or(0).max(1);
    let p = MAX_POLYLINE_POINTS;
    let consistent = |s: &SceneFeatures| {
        let n = s.agent_indices.len();
        s.agents.len() == n * t * fa
            && s.agent_present.len() == n
            && s.hidden.len() == n * t
            && s.ground_truth.len() == n * t * 4
            && s.ground_truth_valid.len() == n * t
            && s.predicted.len() == n
            && s.kinds.len() == n
            && s.anchors.len() == s.num_futures * n * t * 4
            && s.anchor_gap.len() == n * t
            && s.static_points.len() == s.num_polylines * p * fs
            && s.static_point_mask.len() == s.num_polylines * p
            && s.dynamic.len() == s.num_signals * t * fd
            && s.dynamic_present.len() == s.num_signals
    };
    if !scenes.iter().all(consistent) {
        return Err(FeatureError::EmbeddingMismatch(e));
    }

    let mut agents = vec![0.0f32; b * a * t * fa];
    let mut agent_mask = vec![0.0f32; b * a];
    let mut gt = vec![0.0f32; b * a * t * 4];
    let mut gt_valid = vec![0.0f32; b * a * t];
    let mut predicted = vec![0.0f32; b * a];
    let mut anchors = vec![0.0f32; b * f * a * t * ANCHOR_CHANNELS];
    let mut hidden = vec![1.0f32; b * a * t];
    let mut statics = vec![0.0f32; b * gs * p * fs];
    let mut point_mask = vec![0.0f32; b * gs * p];
    let mut dynamic = vec![0.0f32; b * gd * t * fd];
    let mut dynamic_mask = vec![0.0f32; b * gd];
    for (i, s) in scenes.iter().enumerate() {
        let n = s.agent_indices.len();
        place(&mut agents, &s.agents, i * a * t * fa);
        place(&mut agent_mask, &float(&s.agent_present), i * a);
        place(&mut gt, &s.ground_truth, i * a * t * 4);
        let valid: Vec<f32> =
            (0..n * t).map(|k| if s.ground_truth_valid[k] && s.agent_present[k / t] { 1.0 } else { 0.0 }).collect();
        place(&mut gt_valid, &valid, i * a * t);
        let pred: Vec<f32> = (0..n).map(|k| if s.predicted[k] && s.agent_present[k] { 1.0 } else { 0.0 }).collect();
        place(&mut predicted, &pred, i * a);
        for k in 0..f {
            for slot in 0..n {
                for step in 0..t {
                    let from = ((k * n + slot) * t + step) * 4;
                    let to = ((((i * f + k) * a + slot) * t) + step) * ANCHOR_CHANNELS;
                    anchors[to..to + 4].copy_from_slice(&s.anchors[from..from + 4]);
                    anchors[to + 4] = s.anchor_gap[slot * t + step];
                }
            }
        }
        place(&mut hidden, &float(&s.hidden), i * a * t);
        place(&mut statics, &s.static_points, i * gs * p * fs);
        place(&mut point_mask, &float(&s.static_point_mask), i * gs * p);
        place(&mut dynamic, &s.dynamic, i * gd * t * fd);
        place(&mut dynamic_mask, &float(&s.dynamic_present), i * gd);
    }
    let t4 = |v: Vec<f32>, shape: [usize; 4]| Tensor::<4>::from_data(TensorData::new(v, shape), device);
    let t3 = |v: Vec<f32>, shape: [usize; 3]| Tensor::<3>::from_data(TensorData::new(v, shape), device);
    let t2 = |v: Vec<f32>, shape: [usize; 2]| Tensor::<2>::from_data(TensorData::new(v, shape), device);
    Ok(Batch {
        input: EncoderInput {
            agents: t4(agents, [b, a, t, fa]),
            agent_mask: t2(agent_mask, [b, a]),
            dynamic_road_graph: t4(dynamic, [b, gd, t, fd]),
            dynamic_mask: t2(dynamic_mask, [b, gd]),
            static_road_graph: t4(statics, [b, gs, p, fs]),
            static_point_mask: t3(point_mask, [b, gs, p]),
            anchors: Tensor::<5>::from_data(TensorData::new(anchors, [b, f, a, t, ANCHOR_CHANNELS]), device),
        },
        ground_truth: t4(gt, [b, a, t, 4]),
        ground_truth_valid: t3(gt_valid, [b, a, t]),
        predicted: t2(predicted, [b, a]),
        hidden: t3(hidden, [b, a, t]),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::features::{FeatureConfig, scene_features};
    use crate::input::masks::TaskMask;
    use scene::{Agent, AgentKind, RoadGraph, SCENE_FORMAT_VERSION, Scene, SceneMetadata, SceneSource, Timing, Track};

    fn scene(agents: usize) -> Scene {
        let mut track = Track::invalid(3);
        track.set(0, 1.0, 2.0, 0.0, 0.0, 1.0, 0.0);
        track.set(1, 1.1, 2.0, 0.0, 0.0, 1.0, 0.0);
        track.set(2, 1.2, 2.0, 0.0, 0.0, 1.0, 0.0);
        let agent = Agent { id: "a".into(), kind: AgentKind::Vehicle, length: 4.0, width: 2.0, height: 1.5, track };
        Scene {
            version: SCENE_FORMAT_VERSION,
            id: "b".into(),
            timing: Timing { dt: 0.1, num_steps: 3, current_step: 1 },
            agents: vec![agent; agents],
            av: Some(0),
            to_predict: vec![0],
            interacting_pair: None,
            road_graph: RoadGraph::default(),
            signals: Vec::new(),
            metadata: SceneMetadata::new(SceneSource::Synthetic),
        }
    }

    #[test]
    fn pads_agents_and_empty_road_graph() {
        let d = Device::flex();
        let config = FeatureConfig::new(4);
        let feats: Vec<_> = [1, 3]
            .iter()
            .map(|&n| {
                let s = scene(n);
                scene_features(&s, &TaskMask::motion_prediction(&s), &config).expect("features")
            })
            .collect();
        let b = batch(&feats, 4, &d).expect("batch");
        assert_eq!(b.input.agents.dims(), [2, 3, 3, 4 * 4 + AGENT_EXTRA_FEATURES]);
        assert_eq!(b.input.static_road_graph.dims(), [2, 1, MAX_POLYLINE_POINTS, 3 * 4 + STATIC_EXTRA_FEATURES]);
        assert_eq!(b.input.dynamic_road_graph.dims(), [2, 1, 3, 4 * 4 + DYNAMIC_EXTRA_FEATURES]);
        let mask = b.input.agent_mask.into_data().try_to_vec::<f32>().unwrap_or_default();
        assert_eq!(mask, vec![1.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
        assert_eq!(b.input.static_point_mask.sum().into_scalar::<f32>(), 0.0);
        assert_eq!(batch(&feats, 8, &d).err(), Some(FeatureError::EmbeddingMismatch(8)));
        assert_eq!(batch(&[], 4, &d).err(), Some(FeatureError::EmptyBatch));
    }
}
