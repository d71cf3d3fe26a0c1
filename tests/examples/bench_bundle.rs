//! Benchmark of what a first visit costs (not a test): a cold Chromium profile opens the app
//! from the server and waits for the first prediction. It prints, per round, the bytes that
//! crossed the wire (counted by a TCP proxy between browser and server: headers, bodies and the
//! worker's requests included), the browser's own `transferSize` sum (navigation and resources)
//! with each resource, and the time from navigation to the first prediction drawn, on a link
//! throttled to 50 Mbit/s with 20 ms latency (Chrome DevTools network emulation through
//! ChromeDriver), then the medians.
//!
//! ```sh
//! scripts/bench-bundle.sh          # builds the release bundle first, then runs this
//! cargo run -p e2e --example bench_bundle -- [--app DIR] [--models DIR] [--rounds N] [--no-throttle] [--mbit M] [--latency-ms L]
//! ```
//! `--app` defaults to `dist-release`; `--models DIR` serves only that directory's models (the
//! release bundle's `static/models-f16`), without it the server's embedded models.

#[path = "../tests/support/mod.rs"]
mod support;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use support::{BrowserOptions, Cdp, js, start_browser, start_server_serving, workspace_root};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

struct Args {
    app: PathBuf,
    models: Option<PathBuf>,
    rounds: usize,
    /// Link speed (Mbit/s) and latency (ms); `None` = no emulation.
    throttle: Option<(f64, f64)>,
}

fn args() -> Args {
    let mut a =
        Args { app: workspace_root().join("dist-release"), models: None, rounds: 3, throttle: Some((50.0, 20.0)) };
    let mut it = std::env::args().skip(1);
    while let Some(x) = it.next() {
        let mut value = |what: &str| it.next().unwrap_or_else(|| panic!("{x} needs {what}"));
        match x.as_str() {
            "--app" => a.app = value("a directory").into(),
            "--models" => a.models = Some(value("a directory").into()),
            "--rounds" => a.rounds = value("a number").parse().expect("--rounds N"),
            "--no-throttle" => a.throttle = None,
            "--mbit" => {
                a.throttle = Some((value("Mbit/s").parse().expect("--mbit M"), a.throttle.map_or(20.0, |t| t.1)))
            }
            "--latency-ms" => {
                a.throttle = Some((a.throttle.map_or(50.0, |t| t.0), value("ms").parse().expect("--latency-ms L")))
            }
            other => panic!("unknown argument {other}; see the header of tests/examples/bench_bundle.rs"),
        }
    }
    assert!(a.rounds > 0, "--rounds must be at least 1");
    a
}

/// A TCP proxy on a free loopback port in front of `target`, counting the bytes it passes from
/// the server to the browser.
async fn counting_proxy(target: String) -> (String, Arc<AtomicU64>) {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind the proxy");
    let url = format!("http://{}", listener.local_addr().expect("proxy address"));
    let down = Arc::new(AtomicU64::new(0));
    let counter = down.clone();
    tokio::spawn(async move {
        loop {
            let Ok((browser, _)) = listener.accept().await else { continue };
            let Ok(server) = tokio::net::TcpStream::connect(&target).await else { continue };
            let (mut from_browser, mut to_browser) = browser.into_split();
            let (mut from_server, mut to_server) = server.into_split();
            tokio::spawn(async move {
                let _ = tokio::io::copy(&mut from_browser, &mut to_server).await;
                let _ = to_server.shutdown().await;
            });
            let counter = counter.clone();
            tokio::spawn(async move {
                let mut buf = vec![0u8; 64 * 1024];
                while let Ok(n) = from_server.read(&mut buf).await {
                    if n == 0 || to_browser.write_all(&buf[..n]).await.is_err() {
                        break;
                    }
                    counter.fetch_add(n as u64, Ordering::Relaxed);
                }
                let _ = to_browser.shutdown().await;
            });
        }
    });
    (url, down)
}

/// Resolves with `performance.now()` (ms since the navigation started) once the first
/// prediction is drawn.
const FIRST_PREDICTION: &str = "
const done = arguments[arguments.length - 1];
const check = () => {
  const p = document.getElementById('predictions');
  if (p && Number(p.dataset.generation) > 0) requestAnimationFrame(() => done(performance.now()));
  else setTimeout(check, 5);
};
check();";

/// The navigation's and every resource's transfer size (bytes over the wire, headers included).
const TRANSFERS: &str = "
const rows = performance.getEntriesByType('navigation').concat(performance.getEntriesByType('resource'));
return rows.map((e) => [new URL(e.name).pathname, e.transferSize, e.encodedBodySize, e.decodedBodySize]);";

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let args = args();
    assert!(
        args.app.join("index.html").is_file(),
        "{} has no index.html: build the release bundle first (scripts/build-release.sh)",
        args.app.display()
    );
    let models = match &args.models {
        Some(dir) => server::ModelStore::load_with(std::slice::from_ref(dir), false),
        None => server::ModelStore::load(&[]),
    };
    assert!(models.rejected().is_empty(), "models rejected: {:?}", models.rejected());
    let weights: u64 = models.iter().map(|m| m.weights.len() as u64).sum();
    let model_list: Vec<String> = models.iter().map(|m| format!("{} {} B", m.id(), m.weights.len())).collect();
    let server = start_server_serving(models, &args.app).await;
    let (url, down) = counting_proxy(server.url.trim_start_matches("http://").to_string()).await;
    println!(
        "app {}; models: {}; link: {}",
        args.app.display(),
        model_list.join(", "),
        match args.throttle {
            Some((mbit, ms)) => format!("{mbit} Mbit/s, {ms} ms latency (DevTools emulation)"),
            None => "not throttled".into(),
        }
    );
    let (mut wire, mut browser, mut first) = (Vec::new(), Vec::new(), Vec::new());
    for round in 0..args.rounds {
        let (_driver, client) = start_browser(BrowserOptions::default()).await;
        if let Some((mbit, latency)) = args.throttle {
            let bytes_per_s = mbit * 1e6 / 8.0;
            client.issue_cmd(Cdp("Network.enable", serde_json::json!({}))).await.expect("Network.enable");
            let conditions = serde_json::json!({
                "offline": false, "latency": latency,
                "downloadThroughput": bytes_per_s, "uploadThroughput": bytes_per_s,
            });
            client.issue_cmd(Cdp("Network.emulateNetworkConditions", conditions)).await.expect("throttle the link");
        }
        down.store(0, Ordering::Relaxed);
        client.goto(&format!("{url}/")).await.expect("open the app");
        let shown = client.execute_async(FIRST_PREDICTION, vec![]).await.expect("the first prediction");
        let ms = shown.as_f64().expect("ms");
        // What a first visit fetches after its first prediction counts too (nothing, ideally).
        tokio::time::sleep(Duration::from_secs(2)).await;
        let rows = js(&client, TRANSFERS).await;
        let rows = rows.as_array().cloned().unwrap_or_default();
        let total: f64 = rows.iter().map(|r| r[1].as_f64().unwrap_or(0.0)).sum();
        let over_wire = down.load(Ordering::Relaxed) as f64;
        println!(
            "round {}: first prediction {:.0} ms after navigation; {:.0} B over the wire (proxy), {:.0} B transferSize (browser)",
            round + 1,
            ms,
            over_wire,
            total
        );
        if round == 0 {
            println!("  | resource | transferSize | encoded body | decoded body |");
            for r in &rows {
                println!("  | {} | {} | {} | {} |", r[0].as_str().unwrap_or("?"), r[1], r[2], r[3]);
            }
        }
        wire.push(over_wire);
        browser.push(total);
        first.push(ms);
        client.close().await.expect("close the session");
    }
    println!(
        "median of {} rounds: {:.2} MB over the wire (proxy), {:.2} MB transferSize (browser), first prediction {:.2} s; all served weights together {:.2} MB",
        args.rounds,
        median(wire) / 1e6,
        median(browser) / 1e6,
        median(first) / 1e3,
        weights as f64 / 1e6
    );
}
