//! Browser tests (wasm-pack test --headless --chrome): the scene format decodes in the browser
//! exactly as natively, burn runs on the CPU backend (ndarray) and on burn-wgpu over WebGPU, and
//! the view mapping is consistent.

use app::view::{Bounds, ViewTransform, scene_bounds};
use burn::tensor::{Device, Tensor};
use scene::Scene;
use wasm_bindgen_test::*;

wasm_bindgen_test_configure!(run_in_browser);

/// A default scene as the server embeds it, written natively by `scene-transformer generate --defaults`.
const DEFAULT_SCENE: &[u8] = include_bytes!("../../static/scenes/synthetic-signalised-0.scene");

#[wasm_bindgen_test]
fn decodes_a_default_scene_in_the_browser_bit_for_bit() {
    let scene = Scene::from_binary(DEFAULT_SCENE).expect("the default scene decodes and validates");
    assert_eq!(scene.timing, scene::Timing::WOMD);
    assert!(scene.av.is_some());
    assert!(!scene.agents.is_empty() && !scene.road_graph.polylines.is_empty());
    // The browser's encoder gives the very bytes the native one wrote, and JSON round-trips.
    assert_eq!(scene.to_binary(), DEFAULT_SCENE);
    assert_eq!(Scene::from_json(&scene.to_json()).expect("JSON decodes"), scene);
    // Corruption is an error, not a panic, in the browser too.
    assert!(Scene::from_binary(&DEFAULT_SCENE[..DEFAULT_SCENE.len() / 2]).is_err());
}

fn matmul_inputs(device: &Device) -> (Tensor<2>, Tensor<2>) {
    let a = Tensor::<2>::from_floats([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], device);
    let b = Tensor::<2>::from_floats([[7.0, 8.0], [9.0, 10.0], [11.0, 12.0]], device);
    (a, b)
}

/// [[1,2,3],[4,5,6]] × [[7,8],[9,10],[11,12]], by hand.
const EXPECTED: [f32; 4] = [58.0, 64.0, 139.0, 154.0];

#[wasm_bindgen_test]
async fn burn_matmul_on_the_cpu_backend() {
    let device = Device::flex();
    let (a, b) = matmul_inputs(&device);
    let out = (a.matmul(b) + 0.0).into_data_async().await.expect("CPU readback");
    assert_eq!(out.try_to_vec::<f32>().expect("f32 data"), EXPECTED);
}

#[wasm_bindgen_test]
async fn burn_matmul_on_webgpu() {
    let navigator = web_sys::window().expect("window").navigator();
    let gpu = js_sys::Reflect::get(&navigator, &"gpu".into()).expect("navigator is an object");
    assert!(
        !gpu.is_undefined(),
        "navigator.gpu is missing: start Chromium with --enable-unsafe-webgpu (app/webdriver.json)"
    );
    // The page's one WebGPU device (burn-wgpu refuses a second registration in the same page).
    let device = app::inference::webgpu_device().await.expect("a WebGPU adapter (SwiftShader in headless Chromium)");
    let (a, b) = matmul_inputs(&device);
    // A chain of kernels (fused by burn), not just one matmul.
    let out = ((a.matmul(b) / 100.0).exp().log() * 100.0).into_data_async().await.expect("GPU readback");
    let got = out.try_to_vec::<f32>().expect("f32 data");
    for (g, e) in got.iter().zip(EXPECTED) {
        assert!((g - e).abs() < 1e-3 * e, "WebGPU gave {got:?}, expected {EXPECTED:?}");
    }
}

#[wasm_bindgen_test]
fn view_transform_round_trips_and_zooms_about_the_pointer() {
    let scene = Scene::from_binary(DEFAULT_SCENE).expect("decodes");
    let bounds = scene_bounds(&scene).expect("scene has content");
    let mut tf = ViewTransform::fit(bounds, 800.0, 600.0);
    // Fitting puts the whole scene on the canvas.
    for (x, y) in [(bounds.min_x, bounds.min_y), (bounds.max_x, bounds.max_y)] {
        let (sx, sy) = tf.to_screen(x, y);
        assert!((0.0..=800.0).contains(&sx) && (0.0..=600.0).contains(&sy), "({x}, {y}) → ({sx}, {sy})");
    }
    let (wx, wy) = tf.to_world(123.0, 456.0);
    tf.zoom_at(123.0, 456.0, 2.5);
    let (sx, sy) = tf.to_screen(wx, wy);
    assert!((sx - 123.0).abs() < 1e-9 && (sy - 456.0).abs() < 1e-9, "the point under the pointer stays put");
    let before = tf.to_world(10.0, 10.0);
    tf.pan(30.0, -20.0);
    let after = tf.to_world(40.0, -10.0);
    assert!((before.0 - after.0).abs() < 1e-9 && (before.1 - after.1).abs() < 1e-9, "the world follows the drag");
    let degenerate = ViewTransform::fit(Bounds { min_x: 5.0, min_y: 5.0, max_x: 5.0, max_y: 5.0 }, 800.0, 600.0);
    assert!(degenerate.scale.is_finite() && degenerate.scale <= ViewTransform::MAX_SCALE);
}

// ---- Share links ---------------------------------------------------------------------------

use app::query::{AgentMode, Query, mask_for};
use app::share::{Layout, ShareState, SharedView, decode_component, encode_component};
use model::input::masks::{Goal, TaskKind, TaskMask};

#[wasm_bindgen_test]
fn share_link_round_trips_every_field() {
    for s in ["plain", "with space", "a:b;c,d&e=f#g%h", "ünïcødé"] {
        assert_eq!(decode_component(&encode_component(s)).as_deref(), Some(s));
    }
    let mut state = ShareState::new();
    state.scene = Some("synthetic signalised/0".into());
    state.file = Some("training.tfrecord-00000-of-01000".into());
    state.models = vec!["joint".into(), "marginal".into()];
    state.layout = Layout::SideBySide;
    state.modes.insert("vehicle-3".into(), AgentMode::Condition);
    state.modes.insert("ped;1".into(), AgentMode::Remove);
    state.goals.insert("vehicle-33".into(), [12.34, -5.678_901_234_5]);
    state.edited.insert("vehicle-7".into(), vec![[1.0, 2.0], [3.5, -4.25], [0.1 + 0.2, 1e-7]]);
    state.selected_agent = Some("vehicle-7".into());
    state.selected_future = Some(3);
    state.step = Some(42);
    state.view = Some(SharedView { center_x: -3.25, center_y: 1.0 / 3.0, scale: 7.5 });
    state.show_truth = false;
    state.show_uncertainty = true;
    state.show_rerun = true;
    let fragment = state.to_fragment();
    assert!(fragment.contains("rerun=1"), "{fragment}");
    let (back, problems) = ShareState::parse(&format!("#{fragment}"));
    assert!(problems.is_empty(), "{problems:?}");
    assert_eq!(back, state, "every field, every float bit for bit");
    // The empty fragment is the default state, silently.
    assert_eq!(ShareState::parse(""), (ShareState::new(), vec![]));
}

#[wasm_bindgen_test]
fn a_broken_link_restores_what_it_can_and_names_the_rest() {
    let (state, problems) =
        ShareState::parse("#v=1&scene=s1&step=abc&goal=av:1,2;bad&mask=x:q&view=1,2&zzz=1&models=joint");
    assert_eq!(state.scene.as_deref(), Some("s1"));
    assert_eq!(state.models, vec!["joint".to_string()]);
    assert_eq!(state.goals.get("av"), Some(&[1.0, 2.0]));
    assert_eq!(state.step, None);
    let text = problems.join("\n");
    for needle in ["step", "goal: “bad”", "mask: “x:q”", "view", "unknown field “zzz”"] {
        assert!(text.contains(needle), "{needle} missing from {text}");
    }
    assert_eq!(problems.len(), 5, "{text}");
    let (_, problems) = ShareState::parse("#garbage%%%");
    assert!(!problems.is_empty(), "garbage is reported");
    let (_, problems) = ShareState::parse("#v=7&scene=a");
    assert!(problems.iter().any(|p| p.contains("version 7")), "{problems:?}");
    // Stale: agents the scene does not have are left out, by name.
    let scene = Scene::from_binary(DEFAULT_SCENE).expect("decodes");
    let mut link = ShareState::new();
    link.goals.insert("no-such-agent".into(), [0.0, 0.0]);
    link.modes.insert(scene.agents[2].id.clone(), AgentMode::Condition);
    let (query, _, problems) = link.resolve(&scene, Some(16));
    assert_eq!(query.mode(2), AgentMode::Condition);
    assert!(query.goals.is_empty());
    assert!(problems.len() == 1 && problems[0].contains("no-such-agent"), "{problems:?}");
}

// ---- Masks from UI state -------------------------------------------------------------------

/// The tiny model of the cross-backend fixture (`model/examples/cross_backend_fixture.rs`).
const TINY_WEIGHTS: &[u8] = include_bytes!("fixtures/tiny.stw");
const FIXTURE_OUTPUTS: &str = include_str!("fixtures/expected.json");

#[wasm_bindgen_test]
fn the_imposed_future_of_a_rerun_is_the_models_path_at_every_scene_step() {
    use app::analysis::rerun::{base_query, can_rerun, intervened, to_scene_steps};
    let scene = Scene::from_binary(DEFAULT_SCENE).expect("default scene");
    let av = scene.av.expect("AV");
    let c = scene.timing.current_step;
    let n = scene.timing.num_steps;
    let t = &scene.agents[av].track;
    let here = [t.x[c], t.y[c]];
    // A path at the small preset's steps (every 5th): 10 m east of the AV per kept step.
    let stride = scene::Stride::new(5, &scene.timing);
    let steps: Vec<usize> = stride.future_steps(n).collect();
    let path: Vec<[f64; 2]> = (1..=steps.len()).map(|k| [here[0] + 10.0 * k as f64, here[1]]).collect();
    let full = to_scene_steps(&scene, av, stride, &path).expect("a path");
    assert_eq!(full.len(), n - c - 1, "one point per scene step after the current one");
    // Step c + 2 is 2/5 of the way to the first kept step; a kept step is the path's point.
    assert!((full[1][0] - (here[0] + 4.0)).abs() < 1e-9, "{:?}", full[1]);
    assert_eq!(full[steps[0] - c - 1], path[0]);
    assert_eq!(*full.last().unwrap(), *path.last().unwrap());
    // Which agent is intervened on, and the query its change is measured from.
    let mut q = Query::default();
    assert_eq!(intervened(&scene, &q), None);
    q.set_goal(av, [1.0, 2.0]);
    let other = scene.to_predict.iter().copied().find(|&a| a != av).expect("another agent");
    q.edited.insert(other, vec![[0.0, 0.0]; steps.len()]);
    assert_eq!(intervened(&scene, &q), Some(av), "the AV first");
    let base = base_query(&q, av);
    assert!(!base.goals.contains_key(&av));
    assert_eq!(base.mode(av), AgentMode::Condition, "its recorded future shown");
    assert_eq!(base.edited.get(&other), q.edited.get(&other), "the rest of the query kept");
    assert!(can_rerun(&scene));
    let mut imported = scene.clone();
    imported.metadata.extra.remove("generator");
    assert!(!can_rerun(&imported));
}

fn tiny_config() -> model::ModelConfig {
    model::artifact::weights::read_header(TINY_WEIGHTS).expect("fixture header").config
}

#[wasm_bindgen_test]
fn masks_built_from_ui_state_follow_the_model_rules() {
    let scene = Scene::from_binary(DEFAULT_SCENE).expect("decodes");
    let prepared = tiny_config().prepare(&scene);
    let av = prepared.av.expect("AV");
    let others: Vec<usize> = prepared.to_predict.iter().copied().filter(|&a| a != av).collect();
    let (p0, p1) = (others[0], others[1]);
    let last = prepared.timing.num_steps - 1;
    let c = prepared.timing.current_step;

    // Nothing set: motion prediction.
    assert_eq!(mask_for(&prepared, &Query::default()), TaskMask::motion_prediction(&prepared));
    // Condition: CMP on exactly those agents.
    let mut q = Query::default();
    q.set_mode(p0, AgentMode::Condition);
    assert_eq!(mask_for(&prepared, &q), TaskMask::conditional(&prepared, &[p0]));
    // A goal: GCP with a position-only goal at the last step, at the agent's current height.
    let mut q = Query::default();
    q.set_goal(av, [10.5, -3.25]);
    let z = prepared.agents[av].track.z[c];
    let want = TaskMask::with_goals(
        &prepared,
        vec![Goal { agent: av, step: last, position: [10.5, -3.25, z], heading: None }],
    );
    assert_eq!(mask_for(&prepared, &q), want);
    // Remove: the agent becomes padding, as the model's agent dropout.
    let mut q = Query::default();
    q.set_mode(p1, AgentMode::Remove);
    let mut want = TaskMask::motion_prediction(&prepared);
    want.drop_agents(&[p1]);
    assert_eq!(mask_for(&prepared, &q), want);
    // All three: the goal, the CMP row and the dropped agent, as a custom task.
    let mut q = Query::default();
    q.set_goal(av, [10.5, -3.25]);
    q.set_mode(p0, AgentMode::Condition);
    q.set_mode(p1, AgentMode::Remove);
    let m = mask_for(&prepared, &q);
    assert_eq!(m.kind, TaskKind::Custom);
    assert_eq!(m.goals.len(), 1);
    assert!(m.hidden[p0].iter().all(|h| !h));
    assert!(m.hidden[p1].iter().all(|h| *h));
    assert_eq!(m.hidden[av], TaskMask::motion_prediction(&prepared).hidden[av]);
    // Cycling the mode of an agent with a goal drops the goal; a goal sets predict again.
    q.set_mode(av, AgentMode::Condition);
    assert!(q.goals.is_empty());
    q.set_goal(av, [1.0, 1.0]);
    assert_eq!(q.mode(av), AgentMode::Predict);
    // An edited future is written into the prepared scene and shown to the model.
    let mut q = Query::default();
    let horizon = last - c;
    let edit: Vec<[f64; 2]> = (0..horizon).map(|k| [100.0 + k as f64, 50.0]).collect();
    q.edited.insert(p0, edit.clone());
    q.modes.insert(p0, AgentMode::Condition);
    let (edited_scene, mask) = app::query::build(&scene, &tiny_config(), &q);
    let t = &edited_scene.agents[p0].track;
    for (k, p) in edit.iter().enumerate() {
        let s = c + 1 + k;
        assert_eq!([t.x[s], t.y[s]], *p);
        assert!(t.valid[s]);
    }
    assert!((t.heading[c + 2] - 0.0).abs() < 1e-6, "heading along the edit (+x)");
    assert_eq!(mask, TaskMask::conditional(&edited_scene, &[p0]));
}

// ---- Inference on both backends against the native fixture --------------------------------

use app::inference::{Backend, GpuStatus, InferenceService};
use model::nn::loss::LossFormulation;

fn fixture_query(q: &serde_json::Value) -> Query {
    let mut query = Query::default();
    if let Some(goal) = q["goal"].as_object() {
        let a = goal["agent"].as_u64().expect("agent") as usize;
        query.set_goal(a, [goal["x"].as_f64().expect("x"), goal["y"].as_f64().expect("y")]);
    }
    for a in q["condition"].as_array().expect("condition") {
        query.set_mode(a.as_u64().expect("index") as usize, AgentMode::Condition);
    }
    for a in q["remove"].as_array().expect("remove") {
        query.set_mode(a.as_u64().expect("index") as usize, AgentMode::Remove);
    }
    query
}

fn softmax(v: &[f32]) -> Vec<f32> {
    let m = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let e: Vec<f32> = v.iter().map(|x| (x - m).exp()).collect();
    let s: f32 = e.iter().sum();
    e.iter().map(|x| x / s).collect()
}

/// Runs the fixture's queries on `backends` and checks every future position and score against
/// the native outputs (1e-3), and the backends against each other. Returns the largest difference.
async fn check_against_native(backends: &[Backend]) -> f32 {
    let scene = Scene::from_binary(DEFAULT_SCENE).expect("decodes");
    let expected: serde_json::Value = serde_json::from_str(FIXTURE_OUTPUTS).expect("fixture JSON");
    let service = InferenceService::new();
    if backends.contains(&Backend::WebGpu) {
        assert_eq!(service.init_webgpu().await, GpuStatus::Ready, "WebGPU (SwiftShader) starts in headless Chromium");
    }
    service.add_weights("tiny", TINY_WEIGHTS.to_vec());
    let prepared = tiny_config().prepare(&scene);
    let c = prepared.timing.current_step;
    let mut worst = 0.0f32;
    for q in expected["queries"].as_array().expect("queries") {
        let name = q["name"].as_str().expect("name");
        let query = fixture_query(q);
        let slots: Vec<usize> =
            q["agent_indices"].as_array().expect("slots").iter().map(|x| x.as_u64().expect("i") as usize).collect();
        let dims: Vec<usize> =
            q["dims"].as_array().expect("dims").iter().map(|x| x.as_u64().expect("d") as usize).collect();
        let traj: Vec<f32> =
            q["trajectories"].as_array().expect("t").iter().map(|x| x.as_f64().expect("f") as f32).collect();
        let joint = softmax(
            &q["joint_logits"].as_array().expect("j").iter().map(|x| x.as_f64().expect("f") as f32).collect::<Vec<_>>(),
        );
        let marginal_logits: Vec<f32> =
            q["marginal_logits"].as_array().expect("m").iter().map(|x| x.as_f64().expect("f") as f32).collect();
        let (nf, na, nt, nc) = (dims[1], dims[2], dims[3], dims[4]);
        let shown: Vec<usize> = scene.av.into_iter().chain(scene.to_predict.iter().copied()).collect();
        let mut per_backend = Vec::new();
        for &backend in backends {
            let p = service
                .predict("tiny", LossFormulation::Joint, backend, &scene, &query, &shown)
                .await
                .expect("prediction");
            assert_eq!(p.slots, slots, "{name}: the same agents kept");
            assert!(!p.forecast.agents.is_empty());
            for (ag, marginal) in p.forecast.agents.iter().zip(&p.marginal.agents) {
                let slot = slots.iter().position(|&s| s == ag.agent).expect("shown agent has a slot");
                for f in 0..nf {
                    for (k, pos) in ag.positions[f].iter().enumerate() {
                        let t = c + 1 + k;
                        for d in 0..3 {
                            let want = traj[(((f * na) + slot) * nt + t) * nc + d];
                            let diff = (pos[d] - want).abs();
                            worst = worst.max(diff);
                            assert!(
                                diff <= 1e-3,
                                "{name} {backend:?}: agent {} future {f} step {t}: {} vs native {want}",
                                ag.agent,
                                pos[d]
                            );
                        }
                    }
                }
                let want_marginal = softmax(&(0..nf).map(|f| marginal_logits[f * na + slot]).collect::<Vec<_>>());
                for (got, want) in [(&ag.probabilities, &joint), (&marginal.probabilities, &want_marginal)] {
                    for (g, w) in got.iter().zip(want) {
                        assert!((g - w).abs() <= 1e-3, "{name} {backend:?}: probabilities {got:?} vs native {want:?}");
                    }
                }
            }
            let removed = query.removed();
            assert!(!p.forecast.agents.iter().any(|a| removed.contains(&a.agent)), "removed agents are not shown");
            per_backend.push(p);
        }
        // The backends agree with each other as well.
        let (first, last) = (&per_backend[0], &per_backend[per_backend.len() - 1]);
        for (a, b) in first.forecast.agents.iter().zip(&last.forecast.agents) {
            for (fa, fb) in a.positions.iter().zip(&b.positions) {
                for (pa, pb) in fa.iter().zip(fb) {
                    assert!((pa[0] - pb[0]).abs() <= 1e-3 && (pa[1] - pb[1]).abs() <= 1e-3);
                }
            }
        }
    }
    web_sys::console::log_1(&format!("{backends:?}: largest difference from the native fixture: {worst:e}").into());
    worst
}

#[wasm_bindgen_test]
async fn inference_on_the_cpu_gives_the_native_futures() {
    check_against_native(&[Backend::Cpu]).await;
}

/// The first WebGPU run compiles every kernel on SwiftShader: tens of seconds on this machine
/// (scripts/test.sh raises WASM_BINDGEN_TEST_TIMEOUT).
#[wasm_bindgen_test]
async fn inference_on_webgpu_gives_the_native_futures_and_the_cpu_ones() {
    check_against_native(&[Backend::Cpu, Backend::WebGpu]).await;
}

use app::plots::{error_svg, scores_svg, speed_svg};
use model::output::forecast::{AgentForecast, AgentTruth};

/// An agent whose future 0 drives 10 m/s east and future 1 stands still; the recording drives
/// 10 m/s east for 3 steps of 0.5 s.
fn plotted_agent() -> (AgentForecast, AgentTruth) {
    let east: Vec<[f32; 3]> = (1..=3).map(|i| [5.0 * i as f32, 0.0, 0.0]).collect();
    let still = vec![[0.0f32; 3]; 3];
    let forecast = AgentForecast {
        agent: 0,
        positions: vec![east.clone(), still],
        headings: vec![vec![0.0; 3]; 2],
        scales: vec![vec![[1.0, 1.0]; 3]; 2],
        probabilities: vec![0.7, 0.3],
    };
    let truth = AgentTruth {
        agent: 0,
        kind: scene::AgentKind::Vehicle,
        size: [4.5, 2.0, 1.5],
        positions: east,
        headings: vec![0.0; 3],
        speeds: vec![10.0; 3],
        valid: vec![true; 3],
        current_speed: 10.0,
        current: Some(([0.0; 3], 0.0, 10.0)),
    };
    (forecast, truth)
}

#[wasm_bindgen_test]
fn plots_of_the_selected_agent_draw_their_data() {
    let (forecast, truth) = plotted_agent();
    let scores = scores_svg(&forecast.probabilities, Some(0)).expect("scores");
    assert!(scores.starts_with("<svg") && scores.contains("scores of the futures"));
    // One bar per future in the futures' colours (plotters writes upper-case hex).
    assert!(scores.contains("#00D5FF") && scores.contains("#FF7AD9"), "both futures' bars");
    let error = error_svg(&forecast, &truth, 0.5, 0).expect("error");
    for colour in ["#00D5FF", "#FF7AD9"] {
        let curve = format!("<polyline fill=\"none\" opacity=\"1\" stroke=\"{colour}\"");
        assert!(error.contains(&curve), "an error curve in {colour}: {error}");
    }
    let speed = speed_svg(&forecast, &truth, 0.5, 0).expect("speed");
    assert!(speed.contains("speed of future 0"));
    // The still future has a speed profile too (all zero); an unknown future is an error.
    assert!(speed_svg(&forecast, &truth, 0.5, 1).is_ok());
    assert!(speed_svg(&forecast, &truth, 0.5, 5).is_err());
    assert!(scores_svg(&[], None).is_err());
    let mut unrecorded = truth.clone();
    unrecorded.valid = vec![false; 3];
    assert!(error_svg(&forecast, &unrecorded, 0.5, 0).is_err(), "nothing recorded to compare with");
}
