//! Writes the cross-backend fixture the app's browser tests and `model/tests/cross_backend.rs`
//! check against: a tiny model's weights (`app/tests/fixtures/tiny.stw`) and its native outputs
//! on a default scene under two queries (`app/tests/fixtures/expected.json`): motion prediction,
//! and a goal for the AV with one agent conditioned and one removed.
//!
//! ```sh
//! cargo run -p model --example cross_backend_fixture
//! ```
//! Rerun it only when the weights format or the model changes on purpose; the tests then say
//! whether the browser backends still agree with the native one.

use burn::tensor::Device;
use model::ModelConfig;
use model::artifact::weights::{self, Precision};
use model::input::InputConfig;
use model::input::batch::batch;
use model::input::masks::{Goal, TaskKind, TaskMask};
use scene::Scene;
use serde_json::json;
use std::path::Path;

/// The tiny model of the fixture: D = 16, 2 heads, 2 futures, the small preset's stride and
/// agent limit.
fn tiny() -> ModelConfig {
    ModelConfig::new(16, 2, 8)
        .with_num_futures(2)
        .with_ff_multiplier(2)
        .with_input(InputConfig::new().with_time_stride(5).with_max_agents(Some(16)))
}

const SCENE: &[u8] = include_bytes!("../../static/scenes/synthetic-signalised-0.scene");

fn read(data: burn::tensor::TensorData) -> Vec<f32> {
    data.convert::<f32>().try_into_vec::<f32>().expect("f32 data")
}

fn main() {
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("../app/tests/fixtures");
    std::fs::create_dir_all(&out).expect("create app/tests/fixtures");
    let device = Device::flex();
    let config = tiny();
    let bytes = weights::to_bytes(&config.init(&device), &config, Precision::F32).expect("serialise");
    // Run the model as it is loaded from the file, exactly as the browser does.
    let (config, net) = weights::from_bytes(&bytes, &device).expect("load");
    let scene = Scene::from_binary(SCENE).expect("default scene");
    let prepared = config.prepare(&scene);
    let av = prepared.av.expect("the default scene has an AV");
    let others: Vec<usize> = prepared.to_predict.iter().copied().filter(|&a| a != av).collect();
    let (condition, remove) = (others[0], others[1]);
    let c = prepared.timing.current_step;
    let last = prepared.timing.num_steps - 1;
    let track = &prepared.agents[av].track;
    let end = track.valid_steps().last().expect("AV has a valid step");
    let goal_xy = [((track.x[end] + 6.0) * 100.0).round() / 100.0, ((track.y[end] - 4.0) * 100.0).round() / 100.0];
    let z = (0..=c).rev().find(|&s| track.valid[s]).map_or(0.0, |s| track.z[s]);

    let mut queries = Vec::new();
    let mp = TaskMask::motion_prediction(&prepared);
    let goal = Goal { agent: av, step: last, position: [goal_xy[0], goal_xy[1], z], heading: None };
    let mut mixed = TaskMask::with_goals(&prepared, vec![goal]);
    mixed.hidden[condition].iter_mut().for_each(|h| *h = false);
    mixed.drop_agents(&[remove]);
    mixed.kind = TaskKind::Custom;
    let goal_json = json!({ "agent": av, "x": goal_xy[0], "y": goal_xy[1] });
    for (name, mask, goal, cond, rem) in [
        ("mp", mp, serde_json::Value::Null, vec![], vec![]),
        ("goal_condition_remove", mixed, goal_json, vec![condition], vec![remove]),
    ] {
        let features = model::input::features::scene_features(&prepared, &mask, &config.features()).expect("features");
        let input = batch(std::slice::from_ref(&features), config.embedding_dim, &device).expect("batch");
        let output = net.forward(input.input);
        let dims = output.trajectories.dims();
        queries.push(json!({
            "name": name,
            "goal": goal,
            "condition": cond,
            "remove": rem,
            "agent_indices": features.agent_indices,
            "dims": dims,
            "trajectories": read(output.trajectories.into_data()),
            "joint_logits": read(output.joint_logits.into_data()),
            "marginal_logits": read(output.marginal_logits.into_data()),
        }));
    }
    let expected = json!({
        "scene": scene.id,
        "backend": "flex (native)",
        "config": config,
        "queries": queries,
    });
    std::fs::write(out.join("tiny.stw"), &bytes).expect("write tiny.stw");
    std::fs::write(out.join("expected.json"), serde_json::to_string(&expected).expect("json")).expect("write");
    println!("wrote {} ({} bytes) and expected.json", out.join("tiny.stw").display(), bytes.len());
}
