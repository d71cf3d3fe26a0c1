//! Scenes and helpers shared by the model's property tests.
#![allow(dead_code)]

use burn::tensor::{Device, Tensor};
use model::ModelConfig;
use model::input::InputConfig;
use model::input::batch::{Batch, batch};
use model::input::features::{FeatureError, scene_features};
use model::input::masks::TaskMask;
use scene::{
    Agent, AgentKind, Polyline, PolylineKind, RoadGraph, SCENE_FORMAT_VERSION, Scene, SceneMetadata, SceneSource,
    SignalState, Timing, Track, TrafficSignal,
};

/// A short time axis so the tests run in seconds.
pub const TIMING: Timing = Timing { dt: 0.1, num_steps: 8, current_step: 3 };

/// A tiny model: D = 16, 2 heads, k = 2, 3 futures, embeddings of width 8.
pub fn tiny() -> ModelConfig {
    ModelConfig::new(16, 2, 8).with_num_futures(3).with_ff_multiplier(2)
}

/// [`tiny`] with the small preset's anchored outputs (spread anchors that follow lanes,
/// agent-frame offsets).
pub fn tiny_anchored() -> ModelConfig {
    tiny()
        .with_anchored_outputs(true)
        .with_input(InputConfig::new().with_anchor_speed_min(0.2).with_anchor_speed_max(1.5).with_lane_anchors(true))
}

/// The models the properties are checked on: [`tiny`] and [`tiny_anchored`], the latter with a
/// random trajectory head (an anchored one starts with zero position outputs, which would hide
/// what reaches them).
#[allow(dead_code)]
pub fn property_models(device: &burn::tensor::Device) -> Vec<(&'static str, model::SceneTransformer)> {
    use burn::module::Param;
    use burn::tensor::{Distribution, Tensor};
    let mut anchored = tiny_anchored().init(device);
    let dims = anchored.decoder.trajectory_head.weight.val().dims();
    anchored.decoder.trajectory_head.weight =
        Param::from_tensor(Tensor::random(dims, Distribution::Normal(0.0, 0.5), device));
    vec![("scene-frame outputs", tiny().init(device)), ("anchored outputs", anchored)]
}

/// `num_agents` agents on arcs around `(x0, y0)`, polylines of 25 points (so they are split),
/// and signals that change state.
pub fn scene(num_agents: usize, num_polylines: usize, num_signals: usize, (x0, y0): (f64, f64)) -> Scene {
    let n = TIMING.num_steps;
    let agents = (0..num_agents)
        .map(|a| {
            let mut track = Track::invalid(n);
            let (ax, ay) = (x0 + 4.0 * a as f64 - 3.0, y0 + 1.5 * (a * a % 7) as f64);
            let speed = 2.0 + a as f64;
            let h = 0.4 * a as f64 - 0.3;
            for t in 0..n {
                if (a + t) % 5 == 4 {
                    continue;
                }
                let s = speed * 0.1 * t as f64;
                let hh = h + 0.05 * t as f64;
                track.set(
                    t,
                    ax + s * hh.cos(),
                    ay + s * hh.sin(),
                    0.5,
                    hh as f32,
                    (speed * hh.cos()) as f32,
                    (speed * hh.sin()) as f32,
                );
            }
            Agent { id: format!("a{a}"), kind: AgentKind::ALL[a % 4], length: 4.5, width: 1.9, height: 1.6, track }
        })
        .collect();
    let polylines = (0..num_polylines)
        .map(|p| Polyline {
            id: p as i64,
            kind: PolylineKind::ALL[(3 * p) % PolylineKind::ALL.len()],
            points: (0..25).map(|i| [x0 - 20.0 + 1.5 * i as f64, y0 + 3.0 * p as f64 - 5.0, 0.0]).collect(),
        })
        .collect();
    let signals = (0..num_signals)
        .map(|g| TrafficSignal {
            lane_id: g as i64,
            stop_point: [x0 + 10.0, y0 + 2.0 * g as f64, 0.0],
            states: (0..n).map(|t| Some(SignalState::ALL[(t / 3 + g) % 9])).collect(),
        })
        .collect();
    Scene {
        version: SCENE_FORMAT_VERSION,
        id: "test".into(),
        timing: TIMING,
        agents,
        av: Some(0),
        to_predict: (0..num_agents.min(3)).collect(),
        interacting_pair: None,
        road_graph: RoadGraph { polylines },
        signals,
        metadata: SceneMetadata::new(SceneSource::Synthetic),
    }
}

/// Features and batch of `scenes` under their MP masks.
pub fn mp_batch(config: &ModelConfig, scenes: &[Scene], device: &Device) -> Result<Batch, FeatureError> {
    let features = config.features();
    let feats = scenes
        .iter()
        .map(|s| scene_features(s, &TaskMask::motion_prediction(s), &features))
        .collect::<Result<Vec<_>, _>>()?;
    batch(&feats, config.embedding_dim, device)
}

/// Largest absolute difference.
pub fn max_diff<const D: usize>(a: Tensor<D>, b: Tensor<D>) -> f32 {
    a.sub(b).abs().max().into_scalar::<f32>()
}

/// Whether every value is finite.
pub fn all_finite<const D: usize>(t: Tensor<D>) -> bool {
    let values = t.into_data().try_to_vec::<f32>().unwrap_or_default();
    !values.is_empty() && values.iter().all(|v| v.is_finite())
}
