//! The cross-backend fixture (`app/tests/fixtures`, written by
//! `cargo run -p model --example cross_backend_fixture`) still matches the native model: its
//! weights load, and the native forward pass on its scene and queries gives the recorded outputs.
//! The app's browser tests compare the wasm CPU and WebGPU backends with the same file, so the
//! three agree through it.

use burn::tensor::Device;
use model::artifact::weights;
use model::input::batch::batch;
use model::input::masks::{Goal, TaskKind, TaskMask};
use scene::Scene;
use serde_json::Value;

const WEIGHTS: &[u8] = include_bytes!("../../app/tests/fixtures/tiny.stw");
const EXPECTED: &str = include_str!("../../app/tests/fixtures/expected.json");
const SCENE: &[u8] = include_bytes!("../../static/scenes/synthetic-signalised-0.scene");

fn floats(v: &Value) -> Vec<f32> {
    v.as_array().expect("array").iter().map(|x| x.as_f64().expect("number") as f32).collect()
}

fn indices(v: &Value) -> Vec<usize> {
    v.as_array().expect("array").iter().map(|x| x.as_u64().expect("index") as usize).collect()
}

fn assert_close(name: &str, what: &str, got: &[f32], want: &[f32], tol: f32) {
    assert_eq!(got.len(), want.len(), "{name}: {what} length");
    let worst = got.iter().zip(want).map(|(g, w)| (g - w).abs()).fold(0.0f32, f32::max);
    assert!(worst <= tol, "{name}: {what} differs by up to {worst} (tolerance {tol})");
}

#[test]
fn native_forward_matches_the_recorded_fixture() {
    let device = Device::flex();
    let (config, net) = weights::from_bytes(WEIGHTS, &device).expect("fixture weights load");
    let expected: Value = serde_json::from_str(EXPECTED).expect("expected.json parses");
    let scene = Scene::from_binary(SCENE).expect("default scene");
    assert_eq!(expected["scene"], scene.id.as_str());
    let prepared = config.prepare(&scene);
    let last = prepared.timing.num_steps - 1;
    let c = prepared.timing.current_step;
    let queries = expected["queries"].as_array().expect("queries");
    assert_eq!(queries.len(), 2);
    for q in queries {
        let name = q["name"].as_str().expect("name");
        let mut mask = TaskMask::motion_prediction(&prepared);
        if let Some(goal) = q["goal"].as_object() {
            let agent = goal["agent"].as_u64().expect("agent") as usize;
            let track = &prepared.agents[agent].track;
            let z = (0..=c).rev().find(|&s| track.valid[s]).map_or(0.0, |s| track.z[s]);
            let position = [goal["x"].as_f64().expect("x"), goal["y"].as_f64().expect("y"), z];
            mask = TaskMask::with_goals(&prepared, vec![Goal { agent, step: last, position, heading: None }]);
        }
        for a in indices(&q["condition"]) {
            mask.hidden[a].iter_mut().for_each(|h| *h = false);
        }
        let removed = indices(&q["remove"]);
        if !removed.is_empty() {
            mask.drop_agents(&removed);
            mask.kind = TaskKind::Custom;
        }
        let features = model::input::features::scene_features(&prepared, &mask, &config.features()).expect("features");
        assert_eq!(features.agent_indices, indices(&q["agent_indices"]), "{name}: agent selection");
        let input = batch(std::slice::from_ref(&features), config.embedding_dim, &device).expect("batch");
        let output = net.forward(input.input);
        let dims: Vec<usize> = output.trajectories.dims().to_vec();
        assert_eq!(dims, indices(&q["dims"]), "{name}: output dims");
        let read = |d: burn::tensor::TensorData| d.convert::<f32>().try_into_vec::<f32>().expect("f32");
        assert_close(name, "trajectories", &read(output.trajectories.into_data()), &floats(&q["trajectories"]), 1e-4);
        assert_close(name, "joint logits", &read(output.joint_logits.into_data()), &floats(&q["joint_logits"]), 1e-4);
        assert_close(
            name,
            "marginal logits",
            &read(output.marginal_logits.into_data()),
            &floats(&q["marginal_logits"]),
            1e-4,
        );
    }
}
