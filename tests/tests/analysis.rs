//! The analysis app end to end: the real server with small models and the built app in headless
//! Chromium (and once in headless Firefox). Without `--enable-unsafe-webgpu` the app falls back to the CPU by itself; the goal
//! star is dragged with pointer events and the AV's futures become the goal-conditioned ones; an agent is conditioned
//! and its recorded future is what is drawn; the joint and the marginal model run side by side
//! with both overlap figures; a share link restores the same state and predictions in a new
//! session; a corrupted link says what it could not restore; the simulator's re-run of the AV
//! stopped shows its follower stopping too, and the shipped joint model's follower with it, and
//! a yielding AV's partner going on, in the re-run and in the model's prediction; a link pasted
//! into the open tab and Back/Forward restore in place; the view saved as an SVG figure has one path per drawn future, and as a PNG twice the
//! canvas' size; the timeline recorded as WebM lasts as long as asked. Screenshots go to `tests/artifacts/`.
//!
//! The model is the committed cross-backend fixture (`app/tests/fixtures/tiny.stw`, random
//! weights), written to a temporary directory with model cards as a joint and a marginal model;
//! the goal test compares the browser's futures with the same model run natively.

mod support;

use fantoccini::Client;
use model::artifact::model_card::ModelCard;
use model::artifact::weights;
use serde_json::Value;
use std::path::Path;
use std::time::Duration;
use support::{
    BrowserOptions, TempDir, TestServer, dist_dir, drag, js, round_after, screenshot, star, start_browser,
    start_firefox, start_server_with_app, start_server_with_models, wait_for,
};

const TINY: &[u8] = include_bytes!("../../app/tests/fixtures/tiny.stw");

/// Writes `<id>.stw` and its card into `dir`.
fn write_model(dir: &Path, id: &str, bytes: &[u8], loss: model::nn::loss::LossFormulation, note: &str) {
    let header = weights::read_header(bytes).expect("fixture weights header");
    let card = ModelCard::untrained(id, loss, "tiny", &header, note, "test fixture");
    std::fs::write(dir.join(format!("{id}.stw")), bytes).expect("write weights");
    std::fs::write(dir.join(format!("{id}.card.json")), card.to_json()).expect("write card");
}

fn models_dir() -> TempDir {
    use model::nn::loss::LossFormulation::{Joint, Marginal};
    let dir = TempDir::new("e2e-models");
    write_model(&dir.0, "tiny-joint", TINY, Joint, "random weights (app/tests/fixtures/tiny.stw)");
    write_model(&dir.0, "tiny-marginal", TINY, Marginal, "random weights, scored as a marginal model");
    dir
}

/// Opens `scene_id` with `models` (a share-link fragment); gives the server's scene and its AV's id.
async fn open_scene(client: &Client, server: &TestServer, scene_id: &str, models: &str) -> (scene::Scene, String) {
    let entry = server.scenes.get(scene_id).expect("default scene");
    let av_id = entry.scene.agents[entry.scene.av.expect("AV")].id.clone();
    client.goto(&format!("{}/#v=1&scene={scene_id}&models={models}", server.url)).await.expect("open the app");
    (entry.scene.clone(), av_id)
}

fn generation(round: &Value) -> u64 {
    round["generation"].as_u64().expect("generation")
}

fn agent<'a>(round: &'a Value, model: usize, id: &str) -> &'a Value {
    round["models"][model]["agents"]
        .as_array()
        .expect("agents")
        .iter()
        .find(|a| a["id"] == id)
        .unwrap_or_else(|| panic!("agent {id} in {round}"))
}

fn point(v: &Value) -> [f64; 2] {
    [v[0].as_f64().expect("x"), v[1].as_f64().expect("y")]
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The end point of every future of the AV in `round` (first model).
fn ends(round: &Value, id: &str) -> Vec<[f64; 2]> {
    agent(round, 0, id)["ends"].as_array().expect("ends").iter().map(point).collect()
}

fn assert_close(got: &[[f64; 2]], want: &[[f64; 2]], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: number of futures");
    for (g, w) in got.iter().zip(want) {
        assert!(dist(*g, *w) < 1e-3, "{what}: {got:?} vs {want:?}");
    }
}

/// The AV's future end points (world) from the fixture model run natively on the CPU, as the
/// app runs it: the scene prepared by the model's stride, motion prediction or a position-only
/// goal at the last step at the AV's current height, joint scores.
fn native_av_ends(scene: &scene::Scene, goal: Option<[f64; 2]>) -> Vec<[f64; 2]> {
    use model::input::masks::{Goal, TaskMask};
    let device = burn::tensor::Device::flex();
    let (config, net) = weights::from_bytes(TINY, &device).expect("fixture weights");
    let prepared = config.prepare(scene);
    let av = prepared.av.expect("AV");
    let mask = match goal {
        None => TaskMask::motion_prediction(&prepared),
        Some(g) => {
            let track = &prepared.agents[av].track;
            let c = prepared.timing.current_step;
            let z = (0..=c).rev().find(|&s| track.valid[s]).map_or(0.0, |s| track.z[s]);
            let step = prepared.timing.num_steps - 1;
            TaskMask::with_goals(&prepared, vec![Goal { agent: av, step, position: [g[0], g[1], z], heading: None }])
        }
    };
    let features = model::predict::features(&config, &prepared, &mask).expect("features");
    let raw = model::predict::forward(&net, &config, std::slice::from_ref(&features), &device).expect("forward");
    let p = model::predict::Prediction::from_output(&raw, 0, features, prepared.timing.current_step, &[av]);
    p.joint.agents[0].positions.iter().map(|f| p.features.frame.to_world(*f.last().expect("a future step"))).collect()
}

/// The map's view: centre x, centre y, scale.
async fn view(client: &Client) -> (f64, f64, f64) {
    let v = js(client, "return document.getElementById('map').dataset.view;").await;
    let p: Vec<f64> = v.as_str().expect("data-view").split(',').map(|x| x.parse().expect("number")).collect();
    (p[0], p[1], p[2])
}

async fn canvas_size(client: &Client) -> (f64, f64) {
    let v = js(
        client,
        "const r = document.querySelector('#map canvas').getBoundingClientRect(); return [r.width, r.height];",
    )
    .await;
    (v[0].as_f64().expect("w"), v[1].as_f64().expect("h"))
}

/// World → canvas CSS pixels with the page's view.
async fn to_screen(client: &Client, p: [f64; 2]) -> (f64, f64) {
    let (cx, cy, s) = view(client).await;
    let (w, h) = canvas_size(client).await;
    (0.5 * w + (p[0] - cx) * s, 0.5 * h - (p[1] - cy) * s)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_webgpu_the_cpu_predicts_and_the_goal_star_conditions_the_av() {
    let models = models_dir();
    let server = start_server_with_models(std::slice::from_ref(&models.0)).await;
    let (_driver, client) = start_browser(BrowserOptions { webgpu: false }).await;
    cpu_goal_star_round_trip(client, &server, "").await;
}

/// The same in headless Firefox (ESR, from apt; geckodriver from cargo): the app runs there,
/// its CPU forward pass runs in the inference worker, the star conditions the AV exactly as
/// natively, and a reload takes the weights from the cache.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn in_firefox_the_cpu_predicts_and_the_goal_star_conditions_the_av() {
    let models = models_dir();
    let server = start_server_with_models(std::slice::from_ref(&models.0)).await;
    let (_driver, client) = start_firefox().await;
    cpu_goal_star_round_trip(client, &server, "firefox-").await;
}

/// Without the inference worker's files (a deployment that lost them) the page falls back to
/// the CPU on its own thread by itself, says why, and still predicts what the model gives natively.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_the_worker_the_cpu_runs_on_the_page_and_says_why() {
    let models = models_dir();
    let app = TempDir::new("app-without-worker");
    for entry in std::fs::read_dir(dist_dir()).expect("dist/") {
        let path = entry.expect("dist entry").path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
        if path.is_file() && !name.starts_with("inference_worker") {
            std::fs::copy(&path, app.0.join(&name)).expect("copy the app");
        }
    }
    let server = start_server_with_app(std::slice::from_ref(&models.0), &app.0).await;
    let (_driver, client) = start_browser(BrowserOptions { webgpu: false }).await;
    let scene_id = "synthetic-merge-0";
    let (scene, av_id) = open_scene(&client, &server, scene_id, "tiny-joint").await;
    let first = round_after(&client, 0, "the first prediction without the worker").await;
    assert_eq!(first["models"][0]["backend"], "CPU");
    assert_eq!(first["models"][0]["thread"], "page", "the forward pass ran on the page's thread");
    let text = js(&client, "return document.getElementById('backend').textContent;").await;
    let text = text.as_str().unwrap_or_default().to_string();
    println!("backend line without the worker: {text}");
    assert!(text.contains("on the page's thread") && text.contains("the worker failed"), "says why: {text}");
    assert_close(&ends(&first, &av_id), &native_av_ends(&scene, None), "page-thread CPU vs native");
    client.close().await.expect("close");
}

/// Opens the default scene with the tiny joint model on the CPU, checks the motion prediction
/// and the goal-conditioned one after a star drag against the native model, then reloads.
/// Screenshots are named with `prefix`.
async fn cpu_goal_star_round_trip(client: Client, server: &TestServer, prefix: &str) {
    let scene_id = "synthetic-merge-0";
    let (scene, av_id) = open_scene(&client, server, scene_id, "tiny-joint").await;

    let mut first = round_after(&client, 0, "the first prediction").await;
    let backend = js(&client, "return [document.getElementById('backend').dataset.backend, (document.getElementById('gpu-note') || {}).textContent || ''];").await;
    if backend[0] == "WebGPU" {
        // A browser with WebGPU starts on it: switch to the CPU, the path under test here.
        println!("{prefix}: the browser has WebGPU; switching to the CPU");
        js(&client, "const s = document.getElementById('backend-select'); s.value = 'cpu'; s.dispatchEvent(new Event('change')); return true;").await;
        first = round_after(&client, generation(&first), "the first prediction on the CPU").await;
    } else {
        assert_eq!(backend[0], "CPU", "without WebGPU the app runs on the CPU");
        assert!(backend[1].as_str().is_some_and(|n| n.contains("WebGPU unavailable")), "and says why: {backend}");
    }
    assert_eq!(first["models"][0]["backend"], "CPU");
    assert_eq!(first["models"][0]["thread"], "worker", "the CPU forward pass runs in the inference worker");
    // The scene came by its content-addressed URL (served immutable), not the unversioned one.
    let fetched = js(
        &client,
        "return performance.getEntriesByType('resource').map(e => e.name).filter(n => n.includes('/api/scenes/'));",
    )
    .await;
    let versioned = format!("/api/scenes/{scene_id}?v={}", server.scenes.get(scene_id).expect("scene").sha256);
    let fetched: Vec<&str> = fetched.as_array().expect("names").iter().filter_map(|n| n.as_str()).collect();
    assert!(
        !fetched.is_empty() && fetched.iter().all(|n| n.ends_with(&versioned)),
        "{prefix}: scene bodies fetched {fetched:?}, expected {versioned}"
    );
    let text = js(&client, "return document.getElementById('backend').textContent;").await;
    assert!(text.as_str().is_some_and(|t| t.contains("in a Web Worker")), "the page says where it runs: {text}");
    screenshot(&client, &format!("analysis-{prefix}cpu-first-prediction")).await;

    // Drag the AV's star 15 m from its predicted end point (pointer events). The page reruns as
    // goal-conditioned prediction: the AV's futures are then exactly what the model gives natively
    // for that goal, and not the motion-prediction ones. (Whether they move *toward* the goal
    // depends on training; these weights are random.)
    let end0 = point(&agent(&first, 0, &av_id)["best_end"]);
    let native_mp = native_av_ends(&scene, None);
    assert_close(&ends(&first, &av_id), &native_mp, "motion prediction, browser vs native");
    let aim = [end0[0] + 12.0, end0[1] - 9.0];
    let from = star(&client).await;
    let to = to_screen(&client, aim).await;
    drag(&client, from, to).await;
    let round = round_after(&client, generation(&first), "the goal-conditioned prediction").await;
    let hash = js(&client, "return location.hash;").await;
    let set = hash
        .as_str()
        .expect("hash")
        .split('&')
        .find_map(|p| p.strip_prefix("goal="))
        .expect("the URL has the goal")
        .to_string();
    let (who, xy) = set.split_once(':').expect("agent:x,y");
    assert_eq!(who, av_id, "the goal is the AV's");
    let xy: Vec<f64> = xy.split(',').map(|v| v.parse().expect("number")).collect();
    let goal = [xy[0], xy[1]];
    assert!(dist(goal, aim) < 0.5, "the goal landed where the star was dropped: {goal:?} vs {aim:?}");
    let native_gcp = native_av_ends(&scene, Some(goal));
    assert_close(&ends(&round, &av_id), &native_gcp, "goal-conditioned prediction, browser vs native");
    let moved = native_gcp.iter().zip(&native_mp).map(|(a, b)| dist(*a, *b)).fold(0.0, f64::max);
    assert!(moved > 1e-3, "the goal changes the AV's futures (by {moved} m)");
    let star_now = star(&client).await;
    assert!((star_now.0 - to.0).hypot(star_now.1 - to.1) < 2.0, "the star stays where it was dropped");
    screenshot(&client, &format!("analysis-{prefix}goal-dragged")).await;

    // A reload takes the weights from the Cache API, not the network, and restores the goal.
    let weights_state = "const l = document.querySelector(\"#model-list li[data-model-id='tiny-joint']\"); return l ? l.dataset.weights : null;";
    assert_eq!(js(&client, weights_state).await, "network");
    client.refresh().await.expect("reload");
    let reloaded = round_after(&client, 0, "the prediction after a reload").await;
    assert_eq!(js(&client, weights_state).await, "cache", "the weights come from the browser cache");
    assert_close(&ends(&reloaded, &av_id), &native_gcp, "after a reload, the same goal and futures");
    client.close().await.expect("close");
}

/// With the shipped joint model (embedded in the server), dragging the AV's goal star brings
/// the AV's most likely end point to the goal. The small preset reproduces a goal exactly, so
/// this checks the whole path from the star to the drawn futures; the figures are printed.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_shipped_joint_model_brings_the_av_to_the_dragged_goal() {
    let server = start_server_with_models(&[]).await;
    let (_driver, client) = start_browser(BrowserOptions { webgpu: false }).await;
    let scene_id = "synthetic-signalised-0";
    let (scene, av_id) = open_scene(&client, &server, scene_id, "joint").await;
    let first = round_after(&client, 0, "the shipped joint model's first prediction").await;
    let end0 = point(&agent(&first, 0, &av_id)["best_end"]);
    let aim = [end0[0] + 12.0, end0[1] - 9.0];
    let from = star(&client).await;
    let to = to_screen(&client, aim).await;
    drag(&client, from, to).await;
    let round = round_after(&client, generation(&first), "the goal-conditioned prediction").await;
    let end1 = point(&agent(&round, 0, &av_id)["best_end"]);
    let (before, after) = (dist(end0, aim), dist(end1, aim));
    println!("AV's most likely end point: {before:.2} m from the goal before the drag, {after:.2} m after");
    assert!(after < 0.25 * before, "the AV's end point moved to the goal: {before:.2} m → {after:.2} m");
    screenshot(&client, "analysis-shipped-goal").await;

    // Edit another predicted agent's future by dragging its last waypoint 6 m east, 4 m north:
    // the agent is conditioned on the edited future, which the page shows and the link keeps.
    let av = scene.av.expect("AV");
    let other = *scene.to_predict.iter().find(|&&x| x != av).expect("a predicted agent besides the AV");
    let other_id = scene.agents[other].id.clone();
    let select = format!(
        "const li = document.querySelector(\"#agents li[data-agent-id='{other_id}']\"); if (li) li.click(); return !!li;"
    );
    assert_eq!(js(&client, &select).await, true, "{other_id} is in the agent list");
    // The edit button enables once the selection has rendered; one click starts editing.
    let enabled = "const b = document.getElementById('edit-future'); return b && !b.disabled ? true : null;";
    wait_for(Duration::from_secs(10), "the edit button", || async { js(&client, enabled).await.as_bool() }).await;
    js(&client, "document.getElementById('edit-future').click(); return true;").await;
    let editing = "return document.getElementById('edit-future').textContent.includes('Stop') ? true : null;";
    wait_for(Duration::from_secs(10), "the waypoint editor", || async { js(&client, editing).await.as_bool() }).await;
    // The editor's waypoints: the recorded future at the shipped (small) model's stride, held
    // where the record ends.
    let stride = model::ModelConfig::small().input.time_stride;
    let t = &scene.agents[other].track;
    let c = scene.timing.current_step;
    let mut held = [t.x[c], t.y[c]];
    let waypoints: Vec<[f64; 2]> = (c + stride..scene.timing.num_steps)
        .step_by(stride)
        .map(|s| {
            if t.valid[s] {
                held = [t.x[s], t.y[s]];
            }
            held
        })
        .collect();
    let last = *waypoints.last().expect("waypoints");
    let moved_to = [last[0] + 6.0, last[1] + 4.0];
    let (from, to) = (to_screen(&client, last).await, to_screen(&client, moved_to).await);
    drag(&client, from, to).await;
    // The goal drag may still have a round in flight (one while dragging, one on release): wait
    // for the round that has the edit.
    let mut edited = round_after(&client, generation(&round), "the prediction with the edited future").await;
    for _ in 0..3 {
        if agent(&edited, 0, &other_id)["mode"] == "condition" {
            break;
        }
        edited = round_after(&client, generation(&edited), "the prediction with the edited future").await;
    }
    let entry_other = agent(&edited, 0, &other_id);
    assert_eq!(entry_other["mode"], "condition", "editing a future conditions the agent on it");
    let shown: Vec<[f64; 2]> =
        entry_other["shown_future"].as_array().expect("shown future").iter().map(point).collect();
    let end = *shown.last().expect("a shown future");
    assert!(
        dist(end, moved_to) < 0.3,
        "the edited future ends where the waypoint was dropped: {end:?} vs {moved_to:?}"
    );
    let hash = js(&client, "return location.hash;").await;
    assert!(hash.as_str().is_some_and(|h| h.contains("edit=")), "the share link keeps the edit: {hash}");
    screenshot(&client, "analysis-waypoint-edited").await;
    client.close().await.expect("close");
}

/// The nearest agent behind `av` in its lane at the current step (within 2 m of the line along
/// its heading), with the AV's position and unit heading.
fn follower(scene: &scene::Scene, av: usize) -> (usize, [f64; 2], [f64; 2]) {
    let c = scene.timing.current_step;
    let t = &scene.agents[av].track;
    let (p, h) = ([t.x[c], t.y[c]], [(t.heading[c] as f64).cos(), (t.heading[c] as f64).sin()]);
    let behind = (0..scene.agents.len())
        .filter(|&i| i != av && scene.agents[i].track.valid[c])
        .filter_map(|i| {
            let q = &scene.agents[i].track;
            let d = [q.x[c] - p[0], q.y[c] - p[1]];
            let along = d[0] * h[0] + d[1] * h[1];
            let lateral = (d[0] * h[1] - d[1] * h[0]).abs();
            (along < 0.0 && lateral < 2.0).then_some((-along, i))
        })
        .min_by(|a, b| a.0.total_cmp(&b.0));
    (behind.expect("the AV has a follower").1, p, h)
}

/// Drags the AV's star to the world point `to`, waits for the prediction after `first` and for
/// the simulator's re-run of the edit, and returns the re-run's summary.
async fn drag_star_to_rerun(client: &Client, to: [f64; 2], first: &Value, what: &str) -> Value {
    let from = star(client).await;
    let to = to_screen(client, to).await;
    drag(client, from, to).await;
    let _ = round_after(client, generation(first), what).await;
    wait_for(Duration::from_secs(60), "the simulator's re-run", || async {
        let v = js(client, "const r = document.getElementById('rerun'); return [r.dataset.state, r.dataset.summary];")
            .await;
        let a = v.as_array()?;
        (a[0] == "ready").then(|| serde_json::from_str(a[1].as_str()?).ok()).flatten()
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stopping_the_av_shows_the_simulators_rerun_in_which_its_follower_stops() {
    let server = start_server_with_models(&[]).await;
    let (_driver, client) = start_browser(BrowserOptions { webgpu: false }).await;
    let (scene, av_id) = open_scene(&client, &server, "synthetic-signalised-0", "joint").await;
    let first = round_after(&client, 0, "the shipped joint model's first prediction").await;
    let state = "return document.getElementById('rerun').dataset.state;";
    assert_eq!(js(&client, state).await, "off");
    js(&client, "document.getElementById('show-rerun').click(); return true;").await;
    wait_for(Duration::from_secs(30), "the re-run waiting for an edit", || async {
        (js(&client, state).await == "idle").then_some(())
    })
    .await;
    // Drag the AV's star onto the AV: it stops where it stands.
    let av = scene.av.expect("AV");
    let (follower, here, heading) = follower(&scene, av);
    let follower_id = scene.agents[follower].id.clone();
    let summary = drag_star_to_rerun(&client, here, &first, "the prediction with the AV stopped").await;
    assert_eq!(summary["agent"], av_id.as_str(), "{summary}");
    let row = summary["rows"]
        .as_array()
        .expect("rows")
        .iter()
        .find(|r| r["id"] == follower_id.as_str())
        .unwrap_or_else(|| panic!("the follower {follower_id} in {summary}"));
    let end = point(&row["end"]);
    let ahead_of_av = (end[0] - here[0]) * heading[0] + (end[1] - here[1]) * heading[1];
    println!(
        "re-run {:.0} ms after the release (its request {:.1} ms); follower {follower_id}: moved up to {:.1} m from its recorded future, ends {:.1} m behind the AV at {:.2} m/s; reaction error {} m against {} m without reaction",
        summary["ms_after_release"].as_f64().unwrap_or(f64::NAN),
        summary["fetch_ms"].as_f64().unwrap_or(f64::NAN),
        row["max_shift_m"].as_f64().unwrap_or(f64::NAN),
        -ahead_of_av,
        row["end_speed"].as_f64().unwrap_or(f64::NAN),
        summary["reaction_error_m"],
        summary["no_reaction_error_m"]
    );
    println!(
        "the model's most likely future for the follower moves up to {} m; its reaction error {} m against {} m without reaction",
        row["predicted_change_m"], row["reaction_error_m"], row["no_reaction_error_m"]
    );
    assert!(row["max_shift_m"].as_f64().expect("shift") > 3.0, "the follower reacts: {row}");
    assert!(row["end_speed"].as_f64().expect("speed") < 0.5, "the follower stops too: {row}");
    assert!(ahead_of_av < 0.0, "it stops behind the AV: {row}");
    // Issue 18: the shipped joint model reacts too — its most likely future for the follower
    // moves by more than 3 m, toward the re-run (a reaction error below not reacting).
    let change = row["predicted_change_m"].as_f64().expect("the model predicts the follower");
    assert!(change > 3.0, "the model's follower moves more than 3 m: {row}");
    let (error, none) =
        (row["reaction_error_m"].as_f64().expect("error"), row["no_reaction_error_m"].as_f64().expect("none"));
    assert!(error < none, "the model's change is toward the re-run: {row}");
    assert!(summary["reaction_error_m"].as_f64().is_some(), "the reaction error is shown: {summary}");
    let hash = js(&client, "return location.hash;").await;
    assert!(hash.as_str().is_some_and(|h| h.contains("rerun=1")), "the share link keeps the toggle: {hash}");
    screenshot(&client, "analysis-rerun-av-stopped").await;
    client.close().await.expect("close");
}

/// A default scene whose AV can yield to its interacting partner with the partner reacting: the
/// simulator's own yield re-run (`data::synthetic::counterfactual`, intervention yield) moves the
/// partner's future by more than 2 m. Returns the scene id, the partner and where the AV waits in
/// that re-run (its slowest future step): the star dragged there stops the AV at its yield.
fn yield_case(server: &TestServer) -> Option<(&'static str, usize, [f64; 2])> {
    use data::synthetic::counterfactual::{Intervention, counterfactual};
    let ids = [
        "synthetic-unsignalised-0",
        "synthetic-unsignalised-1",
        "synthetic-signalised-0",
        "synthetic-signalised-1",
        "synthetic-merge-0",
        "synthetic-merge-1",
    ];
    ids.into_iter().find_map(|id| {
        let scene = &server.scenes.get(id).expect("default scene").scene;
        let av = scene.av?;
        let [p, q] = scene.interacting_pair?;
        let partner = if p == av {
            q
        } else if q == av {
            p
        } else {
            return None;
        };
        let cf = counterfactual(scene, av, &Intervention::Yield).ok()?;
        let c = scene.timing.current_step;
        let (t, r) = (&scene.agents[partner].track, &cf.scene.agents[partner].track);
        let shift = (c + 1..scene.timing.num_steps)
            .filter(|&s| t.valid[s] && r.valid[s])
            .map(|s| (t.x[s] - r.x[s]).hypot(t.y[s] - r.y[s]))
            .fold(0.0, f64::max);
        let a = &cf.scene.agents[cf.agent].track;
        let wait = (c + 1..scene.timing.num_steps)
            .filter(|&s| a.valid[s])
            .min_by(|&i, &j| a.vx[i].hypot(a.vy[i]).total_cmp(&a.vx[j].hypot(a.vy[j])))?;
        println!("{id}: the AV's yield re-run moves its partner up to {shift:.1} m; the AV waits at step {wait}");
        (shift > 2.0).then_some((id, partner, [a.x[wait], a.y[wait]]))
    })
}

/// The app half of issue 18's second target: the AV's star dragged to where the AV waits when
/// it yields to its interacting partner ([`yield_case`]), the partner's predicted future changes
/// by more than 1 m and toward the simulator's re-run (`synthetic-unsignalised-1`, the joint
/// model shipped with goal-conditioned pairs: 2.06 m, reaction error 4.20 m against 4.82 m
/// without reaction; the model shipped before it moved the partner 0.23 m).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_yielding_av_lets_its_partner_go_and_the_model_predicts_it() {
    let server = start_server_with_models(&[]).await;
    let (_driver, client) = start_browser(BrowserOptions { webgpu: false }).await;
    let (scene_id, partner, goal) =
        yield_case(&server).expect("a default scene whose AV's yield makes its partner react");
    let (scene, _) = open_scene(&client, &server, scene_id, "joint").await;
    let partner_id = scene.agents[partner].id.clone();
    let first = round_after(&client, 0, "the shipped joint model's first prediction").await;
    let state = "return document.getElementById('rerun').dataset.state;";
    js(&client, "document.getElementById('show-rerun').click(); return true;").await;
    wait_for(Duration::from_secs(30), "the re-run waiting for an edit", || async {
        (js(&client, state).await == "idle").then_some(())
    })
    .await;
    let summary = drag_star_to_rerun(&client, goal, &first, "the prediction with the AV yielding").await;
    let row = summary["rows"]
        .as_array()
        .expect("rows")
        .iter()
        .find(|r| r["id"] == partner_id.as_str())
        .unwrap_or_else(|| panic!("the partner {partner_id} in {summary}"))
        .clone();
    println!(
        "{scene_id}: the AV's goal {goal:?} (where it waits in its yield re-run); partner {partner_id} really moves up to {} m; the model's most likely future for it moves up to {} m, reaction error {} m against {} m without reaction",
        row["max_shift_m"], row["predicted_change_m"], row["reaction_error_m"], row["no_reaction_error_m"]
    );
    assert!(row["max_shift_m"].as_f64().expect("shift") > 2.0, "the partner reacts in the re-run: {row}");
    let change = row["predicted_change_m"].as_f64().expect("the model predicts the partner");
    assert!(change > 1.0, "the model's partner moves more than 1 m: {row}");
    let (error, none) =
        (row["reaction_error_m"].as_f64().expect("error"), row["no_reaction_error_m"].as_f64().expect("none"));
    assert!(error < none, "the change is toward the re-run: {row}");
    screenshot(&client, "analysis-rerun-av-yields").await;
    client.close().await.expect("close");
}

/// The page's URL fragment.
async fn hash(client: &Client) -> String {
    js(client, "return location.hash;").await.as_str().unwrap_or_default().to_string()
}

/// Waits for a round of `scene_id` whose URL fragment satisfies `fragment`.
async fn restored(client: &Client, scene_id: &str, what: &str, fragment: impl Fn(&str) -> bool) -> Value {
    wait_for(Duration::from_secs(120), what, || async {
        let v = js(
            client,
            "const p = document.getElementById('predictions'); return [p ? p.dataset.summary : null, location.hash];",
        )
        .await;
        let a = v.as_array()?;
        let round: Value = serde_json::from_str(a[0].as_str()?).ok()?;
        (round["scene"] == scene_id && fragment(a[1].as_str()?)).then_some(round)
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_link_pasted_into_the_open_tab_and_back_and_forward_restore_in_place() {
    let server = start_server_with_models(&[]).await;
    let (_driver, client) = start_browser(BrowserOptions { webgpu: false }).await;
    let _ = open_scene(&client, &server, "synthetic-signalised-0", "joint").await;
    let first = round_after(&client, 0, "the first prediction").await;
    // A goal drag is a new exploration step: a history entry of its own.
    let from = star(&client).await;
    drag(&client, from, (from.0 + 40.0, from.1 + 25.0)).await;
    let _ = round_after(&client, generation(&first), "the goal-conditioned prediction").await;
    let with_goal = wait_for(Duration::from_secs(30), "the goal in the link", || async {
        let h = hash(&client).await;
        h.contains("goal=").then_some(h)
    })
    .await;
    // A link to another scene pasted into the address bar changes only the fragment: the page
    // restores it in place, and names what it cannot restore as a fresh load would.
    js(&client, "location.hash = '#v=1&scene=synthetic-merge-0&models=joint&zzz=1'; return true;").await;
    let _ = restored(&client, "synthetic-merge-0", "the pasted link's scene", |_| true).await;
    let problems = wait_for(Duration::from_secs(30), "the pasted link's problem", || async {
        let t = js(&client, "const e = document.getElementById('link-error'); return e ? e.textContent : null;").await;
        t.as_str().map(str::to_string)
    })
    .await;
    assert!(problems.contains("zzz"), "{problems}");
    // Back: the signalised scene with the goal; back again: before the goal; forward: the goal.
    js(&client, "history.back(); return true;").await;
    let _ = restored(&client, "synthetic-signalised-0", "Back to the goal", |h| h.contains("goal=")).await;
    assert_eq!(hash(&client).await, with_goal, "Back restores the link of that step");
    js(&client, "history.back(); return true;").await;
    let _ = restored(&client, "synthetic-signalised-0", "Back to before the goal", |h| !h.contains("goal=")).await;
    js(&client, "history.forward(); return true;").await;
    let _ = restored(&client, "synthetic-signalised-0", "Forward to the goal", |h| h.contains("goal=")).await;
    screenshot(&client, "analysis-link-history").await;
    client.close().await.expect("close");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn conditioning_side_by_side_and_a_share_link_in_a_new_session() {
    let models = models_dir();
    let server = start_server_with_models(std::slice::from_ref(&models.0)).await;
    let scene_id = "synthetic-signalised-0";
    let entry = server.scenes.get(scene_id).expect("default scene");
    let scene = &entry.scene;
    let av = scene.av.expect("AV");
    let target = *scene.to_predict.iter().find(|&&a| a != av).expect("a predicted agent besides the AV");
    let target_id = scene.agents[target].id.clone();

    let (driver, client) = start_browser(BrowserOptions { webgpu: false }).await;
    client
        .goto(&format!("{}/#v=1&scene={scene_id}&models=tiny-joint,tiny-marginal&layout=side", server.url))
        .await
        .expect("open the app");
    let first = round_after(&client, 0, "both models' first prediction").await;
    let models: Vec<&str> =
        first["models"].as_array().expect("models").iter().map(|m| m["model"].as_str().expect("id")).collect();
    assert_eq!(models, ["tiny-joint", "tiny-marginal"]);
    assert_eq!(first["models"][0]["loss"], "Joint");
    assert_eq!(first["models"][1]["loss"], "Marginal");
    assert!(
        first["models"][0]["joint"].is_array() && first["models"][1]["joint"].is_null(),
        "joint vs per-agent scores"
    );
    // Both overlap figures are shown, and they are the page's own numbers.
    let cells = js(
        &client,
        "return [...document.querySelectorAll('.overlap-rate')].map(c => [c.dataset.model, c.textContent]);",
    )
    .await;
    let cells = cells.as_array().expect("cells");
    assert_eq!(cells.len(), 2, "{cells:?}");
    for (i, cell) in cells.iter().enumerate() {
        let rate = first["models"][i]["overlap_rate"].as_f64().expect("an overlap rate");
        assert!((0.0..=1.0).contains(&rate));
        assert_eq!(cell[1].as_str().expect("text"), format!("{:.1} %", 100.0 * rate));
    }
    assert!(js(&client, "return !!document.getElementById('map-2');").await.as_bool().unwrap_or(false), "side by side");
    screenshot(&client, "analysis-joint-vs-marginal-side-by-side").await;

    // Condition an agent: the mode button cycles predict → condition, and its recorded future is
    // what the map shows for it.
    let button = format!("#agents li[data-agent-id='{target_id}'] button.mode");
    client.find(fantoccini::Locator::Css(&button)).await.expect("mode button").click().await.expect("click");
    let conditioned = round_after(&client, generation(&first), "the conditioned prediction").await;
    assert_eq!(agent(&conditioned, 0, &target_id)["mode"], "condition");
    let shown = agent(&conditioned, 0, &target_id)["shown_future"].as_array().expect("the drawn future").clone();
    let track = &scene.agents[target].track;
    let recorded: Vec<[f64; 2]> = (scene.timing.current_step..scene.timing.num_steps)
        .filter(|&s| track.valid[s])
        .map(|s| [track.x[s], track.y[s]])
        .collect();
    assert_eq!(shown.len(), recorded.len());
    for (s, r) in shown.iter().zip(&recorded) {
        assert!(dist(point(s), *r) < 1e-9, "the recorded future is drawn: {s} vs {r:?}");
    }
    let moved: Vec<Value> =
        js(&client, "return [...document.querySelectorAll('#influence li')].map(li => li.textContent);")
            .await
            .as_array()
            .cloned()
            .unwrap_or_default();
    assert!(!moved.is_empty(), "the influence view lists how the other agents' predictions moved");
    screenshot(&client, "analysis-conditioned").await;

    // The share link, in a new session: same state, same predictions.
    let link =
        js(&client, "return document.getElementById('share-link').value;").await.as_str().expect("link").to_string();
    assert!(link.contains(&format!("mask={}:c", target_id)), "{link}");
    client.close().await.expect("close");
    drop(driver);
    let (_driver2, client2) = start_browser(BrowserOptions { webgpu: false }).await;
    client2.goto(&link).await.expect("open the link");
    let restored = round_after(&client2, 0, "the restored prediction").await;
    let link2 = js(&client2, "return document.getElementById('share-link').value;").await;
    let frag = |l: &str| l.split_once('#').map(|(_, f)| f.to_string()).unwrap_or_default();
    assert_eq!(frag(link2.as_str().expect("link")), frag(&link), "the same state");
    assert!(
        js(&client2, "return !document.getElementById('link-error');").await.as_bool().unwrap_or(false),
        "no link problem"
    );
    for m in 0..2 {
        for (a, b) in conditioned["models"][m]["agents"]
            .as_array()
            .expect("agents")
            .iter()
            .zip(restored["models"][m]["agents"].as_array().expect("agents"))
        {
            assert_eq!(a["id"], b["id"]);
            assert_eq!(a["mode"], b["mode"]);
            assert_eq!(a["ends"], b["ends"], "the same futures for {}", a["id"]);
            assert_eq!(a["probabilities"], b["probabilities"]);
        }
        assert_eq!(conditioned["models"][m]["overlap_rate"], restored["models"][m]["overlap_rate"]);
    }
    screenshot(&client2, "analysis-share-link-restored").await;
    client2.close().await.expect("close");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_corrupted_link_says_what_it_could_not_restore() {
    let models = models_dir();
    let server = start_server_with_models(std::slice::from_ref(&models.0)).await;
    let (_driver, client) = start_browser(BrowserOptions { webgpu: false }).await;
    client
        .goto(&format!("{}/#v=1&scene=no-such-scene&models=tiny-joint,gone&step=abc&goal=nobody:1,2&zz%", server.url))
        .await
        .expect("open the app");
    let text = wait_for(Duration::from_secs(60), "the link message", || async {
        let v = js(&client, "const e = document.getElementById('link-error'); return e ? e.textContent : null;").await;
        let t = v.as_str()?.to_string();
        // Scene and model problems arrive with the lists; wait for both.
        (t.contains("no-such-scene") && t.contains("gone")).then_some(t)
    })
    .await;
    for needle in ["could not be restored", "step", "no-such-scene", "gone", "zz%"] {
        assert!(text.contains(needle), "{needle:?} missing from the message: {text}");
    }
    // The scene still opens with what could be restored, and predicts.
    let round = round_after(&client, 0, "a prediction despite the link").await;
    assert_eq!(round["models"][0]["model"], "tiny-joint");
    let first_scene = server.scenes.iter().next().expect("a scene").summary.id.clone();
    assert_eq!(round["scene"], first_scene.as_str());
    screenshot(&client, "analysis-corrupted-link").await;
    client.close().await.expect("close");
}

/// From now on, a link's click on the page records the download it offers (its file name and
/// URL) instead of saving a file.
async fn capture_downloads(client: &Client) {
    js(
        client,
        "window.__downloads = []; HTMLAnchorElement.prototype.click = function () { window.__downloads.push([this.download, this.href]); }; return true;",
    )
    .await;
}

/// The page's download `k` (in the order offered): its file name and its bytes, fetched in the
/// page from its blob or data URL.
async fn download(client: &Client, k: usize) -> (String, Vec<u8>) {
    let v = client
        .execute_async(
            "const [k, done] = arguments; const [name, url] = window.__downloads[k];
             fetch(url).then(r => r.arrayBuffer()).then(b => {
               let s = ''; const u = new Uint8Array(b); for (let i = 0; i < u.length; i++) s += String.fromCharCode(u[i]);
               done([name, btoa(s)]);
             }, e => done([name, 'error: ' + e]));",
            vec![Value::from(k)],
        )
        .await
        .expect("read the download");
    use base64::Engine;
    let bytes = base64::engine::general_purpose::STANDARD.decode(v[1].as_str().expect("base64")).expect("base64");
    (v[0].as_str().expect("file name").to_string(), bytes)
}

/// The numbers of an SVG path's data, as (x, y) pairs of its points (arc commands give their
/// radii, rotation and flags too: only `M`/`L` paths are read here).
fn path_points(d: &str) -> Vec<(f64, f64)> {
    let numbers: Vec<f64> =
        d.split(|c: char| c.is_ascii_alphabetic() || c.is_whitespace()).filter_map(|t| t.parse().ok()).collect();
    numbers.chunks(2).filter(|c| c.len() == 2).map(|c| (c[0], c[1])).collect()
}

/// The elements of an SVG document: (name, attributes), in document order.
fn svg_elements(svg: &str) -> Vec<(String, std::collections::BTreeMap<String, String>)> {
    use quick_xml::events::Event;
    let mut reader = quick_xml::Reader::from_str(svg);
    let mut out = Vec::new();
    loop {
        match reader.read_event().expect("the exported SVG parses") {
            Event::Start(e) | Event::Empty(e) => {
                let name = String::from_utf8_lossy(e.name().as_ref()).to_string();
                let attributes = e
                    .attributes()
                    .map(|a| {
                        let a = a.expect("attribute");
                        let value = a.unescape_value().expect("attribute value").to_string();
                        (String::from_utf8_lossy(a.key.as_ref()).to_string(), value)
                    })
                    .collect();
                out.push((name, attributes));
            }
            Event::Eof => break,
            _ => {}
        }
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_view_exports_as_an_svg_figure_with_one_path_per_future_and_as_a_png() {
    let server = start_server_with_models(&[]).await;
    let (_driver, client) = start_browser(BrowserOptions { webgpu: false }).await;
    let (_, av_id) = open_scene(&client, &server, "synthetic-signalised-0", "joint").await;
    let round = round_after(&client, 0, "the shipped joint model's first prediction").await;
    capture_downloads(&client).await;
    js(&client, "document.getElementById('map-export-svg').click(); return true;").await;
    let state = wait_for(Duration::from_secs(30), "the SVG export", || async {
        let s = js(&client, "return document.getElementById('map').dataset.export;").await;
        s.as_str().filter(|s| s.starts_with("svg")).map(str::to_string)
    })
    .await;
    let (name, bytes) = download(&client, 0).await;
    assert!(name.starts_with("synthetic-signalised-0-step") && name.ends_with("-joint.svg"), "{name}");
    let svg = String::from_utf8(bytes).expect("SVG text");
    let svg = svg.as_str();
    let elements = svg_elements(svg);
    assert_eq!(elements.first().map(|e| e.0.as_str()), Some("svg"), "an SVG document");
    // One path per drawn future: every future of every agent the model predicts.
    let agents = round["models"][0]["agents"].as_array().expect("agents");
    let expected: usize = agents.iter().map(|a| a["ends"].as_array().map_or(0, Vec::len)).sum();
    let futures: Vec<&std::collections::BTreeMap<String, String>> = elements
        .iter()
        .filter(|(n, a)| n == "path" && a.get("class").map(String::as_str) == Some("future"))
        .map(|(_, a)| a)
        .collect();
    assert!(expected >= 6, "{round}");
    assert_eq!(futures.len(), expected, "one path per future ({state})");
    assert_eq!(state, format!("svg: {expected} futures"));
    // Each of the AV's futures ends where the page draws its end point.
    let drawn_ends: Vec<(f64, f64)> = futures.iter().filter_map(|a| path_points(&a["d"]).last().copied()).collect();
    for end in ends(&round, &av_id) {
        let (sx, sy) = to_screen(&client, end).await;
        let nearest = drawn_ends.iter().map(|&(x, y)| (x - sx).hypot(y - sy)).fold(f64::INFINITY, f64::min);
        assert!(
            nearest < 0.05,
            "an AV future ends at ({sx:.2}, {sy:.2}) on the page; nearest in the SVG {nearest:.3} px"
        );
    }
    // The legend gives the joint scores and the scale bar its length.
    let texts: Vec<&str> = svg.split("<text").skip(1).filter_map(|t| t.split('>').nth(1)?.split('<').next()).collect();
    assert!(texts.iter().any(|t| t.starts_with("future 0: ")), "{texts:?}");
    assert!(texts.iter().any(|t| t.contains("joint scores")), "{texts:?}");
    assert!(texts.iter().any(|t| t.ends_with(" m") && t[..t.len() - 2].parse::<f64>().is_ok()), "{texts:?}");
    assert!(elements.iter().any(|(n, a)| n == "path" && a.get("class").map(String::as_str) == Some("scale-bar")));

    // PNG: twice the canvas' size.
    js(&client, "document.getElementById('map-export-png').click(); return true;").await;
    let state = wait_for(Duration::from_secs(30), "the PNG export", || async {
        let s = js(&client, "return document.getElementById('map').dataset.export;").await;
        s.as_str().filter(|s| s.starts_with("png")).map(str::to_string)
    })
    .await;
    let (name, bytes) = download(&client, 1).await;
    assert!(name.ends_with(".png"), "{name} ({state})");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let be = |k: usize| u32::from_be_bytes(bytes[k..k + 4].try_into().expect("4 bytes")) as f64;
    let (w, h) = canvas_size(&client).await;
    assert!((be(16) - 2.0 * w).abs() <= 1.0 && (be(20) - 2.0 * h).abs() <= 1.0, "{}×{} for {w}×{h}", be(16), be(20));
    std::fs::write(support::artifacts_dir().join("figure-export.svg"), svg).expect("write the SVG");
    client.close().await.expect("close");
}

/// An EBML variable-length integer at `bytes[at..]`: its value (marker bit kept for an id, removed
/// for a size; `None` for a size of all ones: unknown) and its length.
fn vint(bytes: &[u8], at: usize, keep_marker: bool) -> (Option<u64>, usize) {
    let first = bytes[at];
    let len = first.leading_zeros() as usize + 1;
    assert!(len <= 8, "a valid EBML integer at byte {at}");
    let mut v = if keep_marker { first as u64 } else { (first as u64) & ((1u64 << (8 - len)) - 1) };
    for k in 1..len {
        v = (v << 8) | bytes[at + k] as u64;
    }
    let all_ones = !keep_marker && v == (1u64 << (7 * len)) - 1;
    ((!all_ones).then_some(v), len)
}

/// A WebM file's doc type and the time of its last frame in seconds (cluster time plus the block's
/// relative time, in the segment's timecode scale): MediaRecorder writes no duration, so the
/// blocks say how long the video is.
fn webm_last_frame(bytes: &[u8]) -> (String, f64, usize) {
    let (mut at, mut doc_type, mut scale, mut cluster, mut last, mut blocks) = (0, String::new(), 1e6, 0i64, 0i64, 0);
    while at < bytes.len() {
        let (id, n) = vint(bytes, at, true);
        let (size, m) = vint(bytes, at + n, false);
        let body = at + n + m;
        let id = id.expect("an element id");
        let end = size.map(|s| body + s as usize);
        let uint = |end: usize| bytes[body..end].iter().fold(0u64, |v, b| (v << 8) | *b as u64);
        match id {
            // Masters: EBML header, Segment, Info, Cluster, BlockGroup: read their children in place.
            0x1A45DFA3 | 0x18538067 | 0x1549A966 | 0x1F43B675 | 0xA0 => at = body,
            0x4282 => {
                doc_type = String::from_utf8_lossy(&bytes[body..end.expect("sized")]).to_string();
                at = end.expect("sized");
            }
            0x2AD7B1 => {
                scale = uint(end.expect("sized")) as f64;
                at = end.expect("sized");
            }
            0xE7 => {
                cluster = uint(end.expect("sized")) as i64;
                at = end.expect("sized");
            }
            0xA3 | 0xA1 => {
                let (_, t) = vint(bytes, body, false);
                let relative = i16::from_be_bytes([bytes[body + t], bytes[body + t + 1]]) as i64;
                last = last.max(cluster + relative);
                blocks += 1;
                at = end.expect("sized");
            }
            _ => at = end.unwrap_or(bytes.len()),
        }
    }
    (doc_type, last as f64 * scale / 1e9, blocks)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_timeline_records_as_a_webm_video_of_the_length_asked_for() {
    let server = start_server_with_models(&[]).await;
    let (_driver, client) = start_browser(BrowserOptions { webgpu: false }).await;
    open_scene(&client, &server, "synthetic-signalised-0", "joint").await;
    let _ = round_after(&client, 0, "the shipped joint model's first prediction").await;
    let step = js(&client, "return document.getElementById('map').dataset.step;").await;
    capture_downloads(&client).await;
    js(
        &client,
        "for (const [id, v] of [['record-fps', '10'], ['record-seconds', '2']]) {
           const e = document.getElementById(id); e.value = v; e.dispatchEvent(new Event('change', { bubbles: true }));
         }
         document.getElementById('record-webm').click(); return true;",
    )
    .await;
    // The recording ends in "done" or in an error naming what the browser's recorder did; the
    // page's state goes into the failure if neither comes.
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    let summary: Value = loop {
        let v = js(
            &client,
            "const r = document.getElementById('record');
             return [r.dataset.state, r.dataset.summary, document.getElementById('map').dataset.step, document.visibilityState];",
        )
        .await;
        let a = v.as_array().expect("an array");
        assert!(!a[0].as_str().unwrap_or_default().starts_with("error"), "{a:?}");
        if a[0] == "done"
            && let Some(summary) = a[1].as_str().and_then(|s| serde_json::from_str(s).ok())
        {
            break summary;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "no recorded video after 60 s; the page's [state, summary, step, visibility]: {v}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert_eq!(summary["frames"], 20, "{summary}");
    let (name, bytes) = download(&client, 0).await;
    assert!(name.starts_with("synthetic-signalised-0-steps") && name.ends_with(".webm"), "{name}");
    assert_eq!(&bytes[..4], &[0x1A, 0x45, 0xDF, 0xA3], "an EBML header");
    let (doc_type, last, blocks) = webm_last_frame(&bytes);
    assert_eq!(doc_type, "webm");
    // The last frame starts one frame before the end.
    let duration = last + 0.1;
    println!(
        "{} bytes, {blocks} frames ({} of the 20 steps drawn), {duration:.2} s (asked for 2 s at 10 fps)",
        bytes.len(),
        summary["drawn"]
    );
    assert!(summary["drawn"].as_u64().is_some_and(|d| (1..=20).contains(&d)), "{summary}");
    assert!((duration - 2.0).abs() <= 0.2, "{duration:.3} s, {blocks} blocks");
    // The step is back where it was.
    assert_eq!(js(&client, "return document.getElementById('map').dataset.step;").await, step);
    client.close().await.expect("close");
}

/// `eval --report`'s output served with `--reports`: the app lists the report's scenes worst
/// first and opens one with the futures the report stored — under the task's query (CMP: the AV's
/// future shown), drawn exactly, with nothing run.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_served_report_lists_its_scenes_worst_first_and_opens_one_with_its_stored_futures() {
    use model::nn::loss::LossFormulation::Joint;
    use training::evaluate::{EvalOptions, EvalTask, evaluate_views_into};
    use training::report::ReportWriter;
    // The report: the shipped joint model on the default scenes, the AV's future shown.
    let dir = TempDir::new("e2e-report");
    let bytes = std::fs::read(support::workspace_root().join("static/models/joint.stw")).expect("shipped weights");
    let device = burn::tensor::Device::flex();
    let (config, model) = weights::from_bytes(&bytes, &device).expect("weights");
    let scenes: Vec<scene::Scene> = server::SceneStore::load(&[]).iter().map(|e| e.scene.clone()).collect();
    let set = training::SceneSet::Loaded { scenes, description: "the default scenes".into() };
    let task = EvalTask::CmpOthers;
    let options = EvalOptions { task, ..EvalOptions::default() };
    let mut writer = ReportWriter::create(&dir.0, "joint", task, Joint, &config, &options).expect("report dir");
    evaluate_views_into(&model, &config, Joint, &set, &options, &[task], &device, &mut |v| writer.add(v))
        .expect("eval");
    let index = writer.finish("the e2e test").expect("index");
    assert_eq!(index.scenes.len(), set.len());

    let server = support::start_server_with_report(&dir.0).await;
    let (_driver, client) = start_browser(BrowserOptions { webgpu: false }).await;
    client.goto(&format!("{}/#v=1&models=joint", server.url)).await.expect("open the app");
    let listed: Vec<(String, f64)> = wait_for(Duration::from_secs(60), "the report's list", || async {
        let v = js(&client, "return [...document.querySelectorAll('#report-list li')].map(li => [li.dataset.sceneId, li.dataset.minAde]);").await;
        let rows = v.as_array()?;
        (rows.len() == index.scenes.len()).then(|| {
            rows.iter().map(|r| (r[0].as_str().unwrap_or_default().to_string(), r[1].as_str().unwrap_or_default().parse().unwrap_or(f64::NAN))).collect()
        })
    })
    .await;
    let ids: Vec<&str> = listed.iter().map(|(id, _)| id.as_str()).collect();
    assert_eq!(ids, index.scenes.iter().map(|e| e.scene.as_str()).collect::<Vec<_>>(), "the index's order");
    assert!(listed.windows(2).all(|w| w[0].1 >= w[1].1), "worst first: {listed:?}");
    println!("report list, worst first: {listed:?}");

    // Open the worst: its stored futures, the AV conditioned, nothing run.
    let worst = &index.scenes[0];
    let click =
        format!("document.querySelector(\"#report-list li[data-scene-id='{}']\").click(); return true;", worst.scene);
    js(&client, &click).await;
    let round = wait_for(Duration::from_secs(60), "the report scene's stored round", || async {
        let v =
            js(&client, "const p = document.getElementById('predictions'); return p ? p.dataset.summary : null;").await;
        let round: Value = serde_json::from_str(v.as_str()?).ok()?;
        (round["scene"] == worst.scene.as_str() && round["models"][0]["stored"] == true).then_some(round)
    })
    .await;
    assert_eq!(round["models"][0]["model"], "report: joint");
    let text = std::fs::read_to_string(dir.0.join(&worst.futures)).expect("scene report");
    let stored: model::artifact::report::SceneReport = serde_json::from_str(&text).expect("parse");
    let frame = stored.futures.frame;
    let scene = server.scenes.get(&worst.scene).expect("served").scene.clone();
    let av_id = &scene.agents[scene.av.expect("AV")].id;
    assert_eq!(stored.conditioned, std::slice::from_ref(av_id));
    for a in &stored.futures.joint.agents {
        let id = &scene.agents[a.agent].id;
        let want: Vec<[f64; 2]> = a.positions.iter().map(|f| frame.to_world(*f.last().expect("steps"))).collect();
        assert_close(&ends(&round, id), &want, &format!("{id}'s stored end points"));
    }
    let status = js(&client, "return document.getElementById('report-status').textContent;").await;
    assert!(status.as_str().unwrap_or_default().contains("nothing run"), "{status}");
    let mode = js(
        &client,
        &format!("return document.querySelector(\"#agents li[data-agent-id='{av_id}']\")?.dataset.mode ?? null;"),
    )
    .await;
    assert_eq!(mode, "condition", "the AV is conditioned");
    screenshot(&client, "analysis-report").await;
}
