//! The road loss (`train --road-weight W`): predicted vehicle centres that leave the road are
//! pulled back toward the nearest lane centre line.
//!
//! The minimum-over-futures loss trains only the best future of a scene; the other futures, and
//! the most likely one where the model picks the wrong mode, are free to cross a central island
//! or leave the map (measured: training triples the anchors' off-road rate on INTERACTION). This
//! term asks every future to stay on the road: for every predicted vehicle, every step the task
//! hides and whose ground truth exists, and **every** future `k`,
//!
//! `(1/F) Σ_k max(0, |p_k − q(p_k)| − m)`, with `m = max(ROAD_MARGIN_M, d(truth))`,
//!
//! where `q(p)` is the point of the scene's vehicle lane centre lines nearest to `p` (held fixed:
//! the gradient moves `p` straight toward it) and `d(truth)` the recorded position's own distance
//! to them, so that a vehicle recorded off a lane (a parking lot, a shoulder) is never asked to be
//! closer to one than it really was. Measured in the scene frame, in metres; a map without lanes
//! adds nothing. What it teaches is learned: the anchors follow lanes where their matching works,
//! the learned offsets are what this term constrains.

use burn::tensor::{Device, Tensor, TensorData};
use model::input::features::SceneFeatures;
use model::output::offroad::LaneCentres;
use scene::{AgentKind, Scene};

/// How far from every lane centre line a predicted vehicle centre may be before the road loss
/// counts it (metres): about half a lane width.
pub const ROAD_MARGIN_M: f64 = 2.0;

/// What the road loss needs of one sample beside its features: its map's lane centre lines and
/// which agent slots are vehicles.
#[derive(Debug, Clone, PartialEq)]
pub struct RoadSample {
    lanes: LaneCentres,
    /// `[agents]`: the slot's agent is a vehicle.
    vehicle: Vec<bool>,
}

impl RoadSample {
    /// The road sample of `scene` as `features` show it (the slots of `features.agent_indices`).
    pub fn new(scene: &Scene, features: &SceneFeatures) -> RoadSample {
        RoadSample {
            lanes: LaneCentres::of(scene),
            vehicle: features.agent_indices.iter().map(|&i| scene.agents[i].kind == AgentKind::Vehicle).collect(),
        }
    }
}

/// The road loss of a batch, summed over its samples (the caller averages over the batch like the
/// other terms), and the number of (future, agent, step) points it counted off the road.
///
/// # Shapes
/// - `trajectories`: `[batch, futures, agents, time, 7]`, in the batch order of `features`
/// - `roads`: one per sample (`None`: the sample adds nothing)
/// - output: `[1]`
pub fn road_loss(
    trajectories: &Tensor<5>,
    features: &[SceneFeatures],
    roads: &[Option<RoadSample>],
    device: &Device,
) -> (Tensor<1>, usize) {
    let [b, f, a, t, _] = trajectories.dims();
    let positions = trajectories.clone().slice([0..b, 0..f, 0..a, 0..t, 0..2]);
    let xy: Vec<f32> = positions
        .clone()
        .detach()
        .into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .expect("trajectories convert to f32");
    let mut target = vec![0.0f32; b * f * a * t * 2];
    let mut weight = vec![0.0f32; b * f * a * t];
    let mut margin = vec![0.0f32; b * f * a * t];
    let mut off = 0;
    for (bi, (feat, road)) in features.iter().zip(roads).enumerate().take(b) {
        let Some(road) = road else { continue };
        if road.lanes.is_empty() || feat.num_steps != t {
            continue;
        }
        let slots = feat.agent_indices.len().min(a);
        for ai in (0..slots).filter(|&ai| feat.predicted[ai] && road.vehicle[ai]) {
            for ti in 0..t {
                let s = ai * t + ti;
                if !(feat.hidden[s] && feat.ground_truth_valid[s]) {
                    continue;
                }
                let g = &feat.ground_truth[s * 4..s * 4 + 3];
                let mut truth_margin = None;
                for k in 0..f {
                    let i = ((bi * f + k) * a + ai) * t + ti;
                    let p = feat.frame.to_world([xy[2 * i], xy[2 * i + 1], 0.0]);
                    if road.lanes.within(p, ROAD_MARGIN_M) {
                        continue;
                    }
                    let m = *truth_margin.get_or_insert_with(|| {
                        let truth = feat.frame.to_world([g[0], g[1], g[2]]);
                        road.lanes.nearest(truth).map_or(f64::INFINITY, |(_, d)| d).max(ROAD_MARGIN_M)
                    });
                    let Some((q, d)) = road.lanes.nearest(p) else { continue };
                    if d <= m {
                        continue;
                    }
                    let q = feat.frame.to_frame([q[0], q[1], feat.frame.origin[2]]);
                    target[2 * i] = q[0];
                    target[2 * i + 1] = q[1];
                    weight[i] = 1.0;
                    margin[i] = m as f32;
                    off += 1;
                }
            }
        }
    }
    if off == 0 {
        return (Tensor::<1>::zeros([1], device), 0);
    }
    let shape = [b, f, a, t];
    let target = Tensor::<5>::from_data(TensorData::new(target, [b, f, a, t, 2]), device);
    let weight = Tensor::<4>::from_data(TensorData::new(weight, shape), device);
    let margin = Tensor::<4>::from_data(TensorData::new(margin, shape), device);
    let distance = positions.sub(target).powi_scalar(2).sum_dim(4).reshape(shape).add_scalar(1e-6).sqrt();
    let loss = distance.sub(margin).mul(weight).sum().div_scalar(f as f64);
    (loss, off)
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::ModelConfig;
    use model::input::features::scene_features;
    use model::input::masks::TaskMask;

    /// A synthetic scene's features and road sample, with trajectories made of its ground truth
    /// (every future the recorded one) shifted sideways by `shift` metres in the frame.
    fn case(shift: f32) -> (Tensor<5>, Vec<SceneFeatures>, Vec<Option<RoadSample>>, Device) {
        let device = Device::flex();
        let config = ModelConfig::small();
        let generator = data::synthetic::GeneratorConfig::default();
        let scene = config.prepare(&data::synthetic::generate(&generator, 5, data::synthetic::Split::Train, 2));
        let features = scene_features(&scene, &TaskMask::motion_prediction(&scene), &config.features()).unwrap();
        let road = RoadSample::new(&scene, &features);
        let (f, a, t) = (config.num_futures, features.agent_indices.len(), features.num_steps);
        let mut values = vec![0.0f32; f * a * t * 7];
        for k in 0..f {
            for s in 0..a * t {
                let i = k * a * t + s;
                values[i * 7] = features.ground_truth[s * 4];
                values[i * 7 + 1] = features.ground_truth[s * 4 + 1] + shift;
            }
        }
        let trajectories = Tensor::<5>::from_data(TensorData::new(values, [1, f, a, t, 7]), &device);
        (trajectories, vec![features], vec![Some(road)], device)
    }

    #[test]
    fn the_recorded_futures_cost_nothing_and_futures_off_the_road_pay_by_their_distance() {
        let (on_road, features, roads, device) = case(0.0);
        let (loss, off) = road_loss(&on_road, &features, &roads, &device);
        assert_eq!((loss.into_scalar::<f32>(), off), (0.0, 0), "the recorded futures stay on the road");
        assert!(roads[0].as_ref().unwrap().vehicle.iter().any(|&v| v), "the scene has vehicles");

        // 40 m sideways puts every predicted vehicle far from every lane of a synthetic map
        // (lanes of one road are at most a few lane widths apart, roads far more): each point
        // pays at least 40 − (the truth's lane distance) − ROAD_MARGIN… and far less than 40.
        let (shifted, features, roads, device) = case(40.0);
        let (loss, off) = road_loss(&shifted, &features, &roads, &device);
        let loss = loss.into_scalar::<f32>();
        assert!(off > 0, "points 40 m off count");
        let per_point = loss * ModelConfig::small().num_futures as f32 / off as f32;
        assert!(per_point > 1.0 && per_point < 40.0, "per point {per_point} m beyond the margin");

        // Without its road sample, a sample adds nothing.
        let (loss, off) = road_loss(&shifted, &features, &[None], &device);
        assert_eq!((loss.into_scalar::<f32>(), off), (0.0, 0));
    }

    #[test]
    fn the_gradient_moves_an_offroad_point_toward_the_road() {
        let (shifted, features, roads, _) = case(40.0);
        let device = Device::flex().autodiff();
        let param = Tensor::<5>::from_data(shifted.into_data(), &device).require_grad();
        let (loss, off) = road_loss(&param, &features, &roads, &device);
        assert!(off > 0);
        let grads = loss.backward();
        let g = param.grad(&grads).expect("a gradient").into_data().convert::<f32>().try_to_vec::<f32>().unwrap();
        // Gradient descent moves y by −g: back toward the road, i.e. the shift (+40 m in y) is
        // undone where the loss counts — the y gradients that are not 0 are mostly positive.
        let ys: Vec<f32> = g.chunks(7).map(|c| c[1]).filter(|v| *v != 0.0).collect();
        let positive = ys.iter().filter(|v| **v > 0.0).count();
        assert!(!ys.is_empty() && positive * 10 >= ys.len() * 8, "{positive} of {} y gradients point back", ys.len());
    }
}
