//! Benchmark of the analysis app in headless Chromium (not a test): for each model and backend,
//! page load → first prediction, goal release → redrawn futures (median of several drags), the
//! frame rate of a drag while inference runs, and the weights size.
//!
//! ```sh
//! trunk build && cargo run -p e2e --example bench_app -- [--models DIR]... [--scene ID] [--drags N] [--backend cpu|webgpu|both] [--page-thread]
//! ```
//! `--page-thread` opens the app with `?worker=off`: the CPU forward pass on the page's thread
//! instead of the inference worker. `BENCH_TIMELINE=1` prints each drag's timeline (the app's
//! spans and the long animation frames, in ms from the pointer's release).
//! Without `--models` it measures the models the server embeds (`static/models`);
//! `--no-default-models` serves only those of `--models` (the release bundle's
//! `static/models-f16`, under the default ids). The app is `dist/`, or `SCENE_TRANSFORMER_APP`. The CPU runs
//! start Chromium without `--enable-unsafe-webgpu` (the app falls back by itself); the WebGPU runs
//! with it (SwiftShader here).

#[path = "../tests/support/mod.rs"]
mod support;

use fantoccini::Client;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use support::{BrowserOptions, Cdp, js, start_browser, start_server_serving, wait_for};

struct Args {
    models: Vec<PathBuf>,
    scene: Option<String>,
    drags: usize,
    /// Which backends: `false` = CPU (no WebGPU flag), `true` = WebGPU.
    backends: Vec<bool>,
    /// Open the page with `?worker=off`: the CPU forward pass on the page's thread.
    page_thread: bool,
    /// Serve only the models of `--models`, not the embedded ones.
    no_default_models: bool,
    /// Record the page thread's CPU profile (Chrome DevTools protocol) over one more drag and
    /// print the functions with the most self time.
    profile: bool,
}

/// Self time per function name (ms) of a `Profiler.stop` profile, largest first.
fn self_times(profile: &serde_json::Value) -> Vec<(String, f64)> {
    let nodes = profile["nodes"].as_array().cloned().unwrap_or_default();
    let names: std::collections::HashMap<u64, String> = nodes
        .iter()
        .map(|n| {
            let f = &n["callFrame"];
            let name = f["functionName"].as_str().filter(|s| !s.is_empty()).unwrap_or("(anonymous)");
            (n["id"].as_u64().unwrap_or(0), name.to_string())
        })
        .collect();
    let samples = profile["samples"].as_array().cloned().unwrap_or_default();
    let deltas = profile["timeDeltas"].as_array().cloned().unwrap_or_default();
    let mut totals: std::collections::HashMap<String, f64> = Default::default();
    // Each sample's time is the delta to the next one.
    for (i, s) in samples.iter().enumerate() {
        let dt = deltas.get(i + 1).and_then(|d| d.as_f64()).unwrap_or(0.0) / 1000.0;
        let name = names.get(&s.as_u64().unwrap_or(0)).cloned().unwrap_or_default();
        *totals.entry(name).or_default() += dt;
    }
    let mut v: Vec<(String, f64)> = totals.into_iter().collect();
    v.sort_by(|a, b| b.1.total_cmp(&a.1));
    v
}

fn args() -> Args {
    let mut a = Args {
        models: Vec::new(),
        scene: None,
        drags: 5,
        backends: vec![false, true],
        page_thread: false,
        no_default_models: false,
        profile: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(x) = it.next() {
        match x.as_str() {
            "--models" => a.models.push(it.next().expect("--models DIR").into()),
            "--scene" => a.scene = Some(it.next().expect("--scene ID")),
            "--page-thread" => a.page_thread = true,
            "--no-default-models" => a.no_default_models = true,
            "--profile" => a.profile = true,
            "--drags" => a.drags = it.next().expect("--drags N").parse().expect("a number"),
            "--backend" => {
                a.backends = match it.next().as_deref() {
                    Some("cpu") => vec![false],
                    Some("webgpu") => vec![true],
                    Some("both") => vec![false, true],
                    _ => panic!("--backend cpu|webgpu|both"),
                }
            }
            other => panic!("unknown argument {other}; see the header of tests/examples/bench_app.rs"),
        }
    }
    a
}

async fn generation(client: &Client) -> u64 {
    js(client, "const p = document.getElementById('predictions'); return p ? Number(p.dataset.generation) : 0;")
        .await
        .as_u64()
        .unwrap_or(0)
}

/// Drags the AV's star by (dx, dy) pixels; resolves with the ms from pointerup to the frame
/// after the page reports the new round (the futures are redrawn in that flush), and the app's
/// performance spans (`app/src/perf.rs`) in that time: name → [total ms, count].
const DRAG_AND_TIME: &str = "
const [dx, dy, done] = [arguments[0], arguments[1], arguments[arguments.length - 1]];
performance.clearMeasures();
// Long animation frames (> 50 ms) in the same time: where the page's thread was busy.
const loaf = [];
const observer = new PerformanceObserver((l) => loaf.push(...l.getEntries()));
try { observer.observe({ type: 'long-animation-frame' }); } catch (e) {}
const timeline = () => {
  const rows = loaf.map((f) => ['long frame (scripts ' + f.scripts.reduce((s, x) => s + x.duration, 0).toFixed(0) + ' ms)', f.startTime - t0, f.duration]);
  for (const f of loaf) for (const x of f.scripts) rows.push(['script ' + x.invoker + ' ' + (x.sourceFunctionName || ''), x.startTime - t0, x.duration]);
  for (const e of performance.getEntriesByType('measure')) if (e.name.startsWith('st:')) rows.push([e.name, e.startTime - t0, e.duration]);
  rows.sort((a, b) => a[1] - b[1]);
  return rows.map((r) => r[0] + ' @' + r[1].toFixed(0) + ' +' + r[2].toFixed(0)).join('; ');
};
const spans = () => {
  observer.disconnect();
  const out = {};
  for (const f of loaf) {
    const script = f.scripts.reduce((s, x) => s + x.duration, 0);
    const render = f.renderStart > 0 ? f.startTime + f.duration - f.renderStart : 0;
    const layout = f.styleAndLayoutStart > 0 ? f.startTime + f.duration - f.styleAndLayoutStart : 0;
    for (const [k, v] of [['frame:long', f.duration], ['frame:scripts', script], ['frame:render', render], ['frame:style+layout+paint', layout]]) {
      const s = out[k] || [0, 0]; s[0] += v; s[1] += 1; out[k] = s;
    }
  }
  for (const e of performance.getEntriesByType('measure')) {
    if (!e.name.startsWith('st:')) continue;
    const s = out[e.name] || [0, 0]; s[0] += e.duration; s[1] += 1; out[e.name] = s;
  }
  return out;
};
const map = document.getElementById('map'); const c = map.querySelector('canvas');
const r = c.getBoundingClientRect(); const [sx, sy] = map.dataset.goalStar.split(',').map(Number);
const p = document.getElementById('predictions'); const g0 = Number(p.dataset.generation);
const ev = (type, x, y) => c.dispatchEvent(new PointerEvent(type, { pointerId: 1, isPrimary: true,
  clientX: r.left + x, clientY: r.top + y, bubbles: true, cancelable: true }));
ev('pointerdown', sx, sy); ev('pointermove', sx + dx / 2, sy + dy / 2); ev('pointerup', sx + dx, sy + dy);
const t0 = performance.now();
const check = () => {
  if (Number(p.dataset.generation) > g0 && document.getElementById('backend').dataset.busy === 'false') {
    requestAnimationFrame(() => done([performance.now() - t0, spans(), timeline()]));
  } else { setTimeout(check, 1); }
};
check();";

/// Drags the star for `ms`: moving every animation frame for 400 ms, then resting 250 ms (the
/// model reruns in each rest), and so on. Resolves with the frame rate, the longest frame and
/// the rounds finished during the drag.
const DRAG_FPS: &str = "
const [ms, done] = [arguments[0], arguments[arguments.length - 1]];
const map = document.getElementById('map'); const c = map.querySelector('canvas');
const r = c.getBoundingClientRect(); const [sx, sy] = map.dataset.goalStar.split(',').map(Number);
const p = document.getElementById('predictions'); const g0 = Number(p.dataset.generation);
const ev = (type, x, y) => c.dispatchEvent(new PointerEvent(type, { pointerId: 1, isPrimary: true,
  clientX: r.left + x, clientY: r.top + y, bubbles: true, cancelable: true }));
ev('pointerdown', sx, sy);
const t0 = performance.now(); let frames = 0; let last = t0; let worst = 0;
const step = (t) => {
  frames++; worst = Math.max(worst, t - last); last = t;
  const k = (t - t0) / ms;
  if ((t - t0) % 650 < 400) ev('pointermove', sx + 40 * Math.sin(6.28 * k), sy + 25 * Math.cos(6.28 * k));
  if (t - t0 < ms) requestAnimationFrame(step);
  else { ev('pointerup', sx, sy); done([frames * 1000 / (t - t0), worst, Number(p.dataset.generation) - g0]); }
};
requestAnimationFrame(step);";

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let args = args();
    let store = server::ModelStore::load_with(&args.models, !args.no_default_models);
    assert!(store.rejected().is_empty(), "models rejected: {:?}", store.rejected());
    let models: Vec<(String, u64)> = store.iter().map(|m| (m.id().to_string(), m.weights.len() as u64)).collect();
    let server = start_server_serving(store, &support::dist_dir()).await;
    assert!(!models.is_empty(), "no models to measure: pass --models DIR or add static/models");
    let scene = args.scene.clone().unwrap_or_else(|| server.scenes.iter().next().expect("a scene").summary.id.clone());
    println!(
        "scene {scene}; {} drags per run; machine: {} CPUs",
        args.drags,
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    println!(
        "| model | weights | backend | load → first prediction | goal release → redrawn (median) | inference (median) | 3 s drag: frames/s, longest frame, reruns |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (id, size) in &models {
        for &webgpu in &args.backends {
            let (_driver, client) = start_browser(BrowserOptions { webgpu }).await;
            let start = Instant::now();
            // `perf=1` turns the app's spans on (app/src/perf.rs).
            let search = if args.page_thread { "?perf=1&worker=off" } else { "?perf=1" };
            client.goto(&format!("{}/{search}#v=1&scene={scene}&models={id}", server.url)).await.expect("open");
            wait_for(Duration::from_secs(600), "the first prediction", || async {
                (generation(&client).await > 0).then_some(())
            })
            .await;
            let first = start.elapsed().as_secs_f64();
            // With WebGPU the CPU answers first; WebGPU warms up in the background (its first run
            // compiles every kernel) and takes over only where it is faster. Wait for the warm-up,
            // pick WebGPU in the menu and measure from then on.
            let mut first = format!("{first:.1} s");
            if webgpu {
                wait_for(Duration::from_secs(600), "the WebGPU warm-up", || async {
                    let s = js(&client, "return document.getElementById('backend').dataset.gpuWarmup;").await;
                    matches!(s.as_str(), Some("done") | Some("failed")).then_some(())
                })
                .await;
                let warm = start.elapsed().as_secs_f64();
                js(&client, "const s = document.getElementById('backend-select'); s.value = 'webgpu'; s.dispatchEvent(new Event('change')); return true;").await;
                wait_for(Duration::from_secs(600), "a round on WebGPU", || async {
                    let s = js(&client, "const p = document.getElementById('predictions'); return p && p.dataset.summary ? JSON.parse(p.dataset.summary).models[0].backend : null;").await;
                    (s.as_str() == Some("WebGPU")).then_some(())
                })
                .await;
                first.push_str(&format!(" (CPU), WebGPU warm at {warm:.1} s"));
                let note = js(&client, "return (document.getElementById('gpu-note') || {}).textContent || '';").await;
                println!("WebGPU note: {}", note.as_str().unwrap_or(""));
            }
            let backend = js(&client, "return document.getElementById('backend').dataset.backend;").await;
            let mut release = Vec::new();
            let mut inference = Vec::new();
            // The forward pass alone, where it ran (the worker or the page).
            let mut forward = Vec::new();
            let mut thread = String::new();
            // Span name → (total ms per drag, most spans in one drag).
            let mut breakdown: std::collections::BTreeMap<String, (Vec<f64>, u64)> = Default::default();
            for i in 0..args.drags {
                let (dx, dy) = if i % 2 == 0 { (40.0, -25.0) } else { (-40.0, 25.0) };
                let answer = client.execute_async(DRAG_AND_TIME, vec![dx.into(), dy.into()]).await.expect("drag");
                release.push(answer[0].as_f64().expect("ms"));
                if std::env::var_os("BENCH_TIMELINE").is_some() {
                    println!(
                        "timeline of drag {i} ({:.0} ms), ms from pointerup: {}",
                        answer[0].as_f64().unwrap_or(0.0),
                        answer[2].as_str().unwrap_or("")
                    );
                }
                if let Some(spans) = answer[1].as_object() {
                    for (name, v) in spans {
                        let entry = breakdown.entry(name.clone()).or_default();
                        entry.0.push(v[0].as_f64().unwrap_or(0.0));
                        entry.1 = entry.1.max(v[1].as_u64().unwrap_or(0));
                    }
                }
                let s = js(
                    &client,
                    "const m = JSON.parse(document.getElementById('predictions').dataset.summary).models[0]; return [m.ms, m.forward_ms, m.thread];",
                )
                .await;
                inference.push(s[0].as_f64().expect("ms"));
                forward.push(s[1].as_f64().unwrap_or(0.0));
                thread = s[2].as_str().unwrap_or("?").to_string();
            }
            if args.profile {
                client.issue_cmd(Cdp("Profiler.enable", serde_json::json!({}))).await.expect("Profiler.enable");
                client
                    .issue_cmd(Cdp("Profiler.setSamplingInterval", serde_json::json!({ "interval": 200 })))
                    .await
                    .expect("Profiler.setSamplingInterval");
                client.issue_cmd(Cdp("Profiler.start", serde_json::json!({}))).await.expect("Profiler.start");
                client.execute_async(DRAG_AND_TIME, vec![40.0.into(), (-25.0).into()]).await.expect("drag");
                let stopped = client.issue_cmd(Cdp("Profiler.stop", serde_json::json!({}))).await.expect("stop");
                let top: Vec<String> = self_times(&stopped["profile"])
                    .into_iter()
                    .filter(|(name, _)| name != "(idle)" && name != "(program)")
                    .take(25)
                    .map(|(name, ms)| format!("{name} {ms:.1}"))
                    .collect();
                println!("page thread, one drag, self time in ms: {}", top.join("; "));
            }
            let fps = client.execute_async(DRAG_FPS, vec![3000.into()]).await.expect("fps");
            println!(
                "| {id} | {:.2} MB | {} | {first} | {:.0} ms | {:.0} ms | {:.1} frames/s, {:.0} ms, {} |",
                *size as f64 / 1e6,
                backend.as_str().unwrap_or("?"),
                median(&mut release),
                median(&mut inference),
                fps[0].as_f64().unwrap_or(0.0),
                fps[1].as_f64().unwrap_or(0.0),
                fps[2].as_u64().unwrap_or(0),
            );
            let parts: Vec<String> = breakdown
                .iter_mut()
                .map(|(name, (ms, n))| format!("{} {:.0} ms ×{n}", name.trim_start_matches("st:"), median(ms)))
                .collect();
            println!(
                "|  | forward pass and read-back alone, in the {thread}: {:.0} ms (median) |||||",
                median(&mut forward)
            );
            println!(
                "|  | where the release time went (median per drag, spans in app/src/perf.rs): {} |||||",
                parts.join(", ")
            );
            let _ = client.close().await;
        }
    }
}
