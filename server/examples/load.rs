//! Load benchmark: N concurrent clients on loopback against the scene list, scene bodies and
//! weights, one endpoint after the other for a bounded time each; prints requests/s, throughput,
//! p50/p99/max latency and errors per endpoint.
//!
//! ```sh
//! cargo run --release -p server --example load -- --clients 64 --seconds 10
//! cargo run --release -p server --example load -- --url http://127.0.0.1:8080 --clients 64 --seconds 10
//! ```
//!
//! Without `--url` it starts the real server in-process (production router, middleware and
//! accept loop) on the embedded scenes plus one freshly initialised model of `--preset` written
//! to a temporary directory (`--keep-models DIR` writes it there instead and keeps it).

use burn::tensor::Device;
use clap::Parser;
use model::ModelConfig;
use model::artifact::model_card::ModelCard;
use model::artifact::weights::Precision;
use model::nn::loss::LossFormulation;
use server::{AppState, Limits, ModelStore, SceneStore};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Parser, Debug)]
struct Args {
    /// Concurrent clients, each with its own connection.
    #[arg(long, default_value_t = 64)]
    clients: usize,
    /// Seconds per endpoint.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// A running server to target instead of an in-process one.
    #[arg(long)]
    url: Option<String>,
    /// Endpoints to drive, in order.
    #[arg(long, value_delimiter = ',', default_value = "list,body,weights")]
    endpoints: Vec<String>,
    /// The model served in-process: `small` (D=64) or `tiny` (D=16).
    #[arg(long, default_value = "small")]
    preset: String,
    /// Storage precision of the in-process model.
    #[arg(long, default_value = "f32")]
    precision: Precision,
    /// Write the in-process model here (and keep it) instead of a temporary directory.
    #[arg(long)]
    keep_models: Option<PathBuf>,
}

#[derive(Default)]
struct Tally {
    latencies_us: Vec<u64>,
    bytes: u64,
    errors: u64,
    first_error: Option<String>,
}

fn write_model(dir: &std::path::Path, preset: &str, precision: Precision) -> anyhow::Result<()> {
    let config = match preset {
        "small" => ModelConfig::small(),
        "tiny" => ModelConfig::new(16, 2, 8).with_num_futures(2).with_ff_multiplier(2),
        other => anyhow::bail!("unknown preset {other:?}: small or tiny"),
    };
    let model = config.init(&Device::flex());
    let bytes = model::artifact::weights::to_bytes(&model, &config, precision)?;
    let header = model::artifact::weights::read_header(&bytes)?;
    let data = "none: freshly initialised for the load benchmark";
    let card = ModelCard::untrained(
        "bench",
        LossFormulation::Joint,
        preset,
        &header,
        data,
        "cargo run --release -p server --example load",
    );
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join("bench.stw"), bytes)?;
    std::fs::write(dir.join("bench.card.json"), card.to_json())?;
    Ok(())
}

async fn drive(
    urls: Arc<Vec<String>>,
    headers: &'static [(&'static str, &'static str)],
    clients: usize,
    seconds: f64,
) -> (Tally, Duration) {
    let deadline = Instant::now() + Duration::from_secs_f64(seconds);
    let started = Instant::now();
    let tasks: Vec<_> = (0..clients)
        .map(|c| {
            let urls = urls.clone();
            tokio::spawn(async move {
                let client = reqwest::Client::builder().pool_max_idle_per_host(1).build().expect("client");
                let mut tally = Tally::default();
                let mut i = c;
                while Instant::now() < deadline {
                    let url = &urls[i % urls.len()];
                    i += 1;
                    let t = Instant::now();
                    let mut request = client.get(url);
                    for (k, v) in headers {
                        request = request.header(*k, *v);
                    }
                    let outcome = match request.send().await {
                        Ok(r) if r.status().is_success() => r.bytes().await.map(|b| b.len()).map_err(|e| e.to_string()),
                        Ok(r) => Err(format!("HTTP {}", r.status())),
                        Err(e) => Err(e.to_string()),
                    };
                    tally.latencies_us.push(t.elapsed().as_micros() as u64);
                    match outcome {
                        Ok(n) => tally.bytes += n as u64,
                        Err(e) => {
                            tally.errors += 1;
                            tally.first_error.get_or_insert(e);
                        }
                    }
                }
                tally
            })
        })
        .collect();
    let mut all = Tally::default();
    for t in tasks {
        let t = t.await.expect("client task");
        all.latencies_us.extend(t.latencies_us);
        all.bytes += t.bytes;
        all.errors += t.errors;
        if all.first_error.is_none() {
            all.first_error = t.first_error;
        }
    }
    (all, started.elapsed())
}

fn percentile(sorted: &[u64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i] as f64 / 1000.0
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let (base, _server) = match &args.url {
        Some(url) => (url.trim_end_matches('/').to_string(), None),
        None => {
            let dir = match &args.keep_models {
                Some(dir) => dir.clone(),
                None => std::env::temp_dir().join(format!("server-load-{}", std::process::id())),
            };
            write_model(&dir, &args.preset, args.precision)?;
            let models = ModelStore::load(std::slice::from_ref(&dir));
            anyhow::ensure!(models.rejected().is_empty(), "bench model rejected: {:?}", models.rejected());
            let state = AppState {
                scenes: Arc::new(SceneStore::load(&[])),
                models: Arc::new(models),
                reports: Default::default(),
            };
            if args.keep_models.is_none() {
                let _ = std::fs::remove_dir_all(&dir);
            }
            let limits = Limits::default();
            let router = server::router_with_limits(state, std::path::Path::new("/nonexistent"), &limits);
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
            let addr = listener.local_addr()?;
            let (tx, rx) = tokio::sync::oneshot::channel::<()>();
            let task = tokio::spawn(async move {
                server::serve_until(listener, router, &limits, async {
                    let _ = rx.await;
                })
                .await
            });
            (format!("http://{addr}"), Some((tx, task)))
        }
    };

    let list: serde_json::Value = reqwest::get(format!("{base}/api/scenes")).await?.json().await?;
    let scene_urls: Vec<String> = list["scenes"]
        .as_array()
        .map(|a| a.iter().filter_map(|s| s["id"].as_str()).map(|id| format!("{base}/api/scenes/{id}")).collect())
        .unwrap_or_default();
    let models: serde_json::Value = reqwest::get(format!("{base}/api/models")).await?.json().await?;
    let weights_urls: Vec<String> = models["models"]
        .as_array()
        .map(|a| a.iter().filter_map(|m| m["weights_url"].as_str()).map(|u| format!("{base}{u}")).collect())
        .unwrap_or_default();
    let weights_bytes: u64 =
        models["models"].as_array().and_then(|a| a.first()).and_then(|m| m["size_bytes"].as_u64()).unwrap_or(0);

    println!(
        "target {base}: {} clients, {} s per endpoint, {} scenes, {} models (first {} bytes)",
        args.clients,
        args.seconds,
        scene_urls.len(),
        weights_urls.len(),
        weights_bytes
    );
    println!(
        "{:<8} {:>9} {:>10} {:>10} {:>9} {:>9} {:>9} {:>7}",
        "endpoint", "requests", "req/s", "MB/s", "p50 ms", "p99 ms", "max ms", "errors"
    );
    for endpoint in &args.endpoints {
        let (urls, headers): (Vec<String>, &'static [(&str, &str)]) = match endpoint.as_str() {
            // As a browser asks for it: JSON, gzip accepted.
            "list" => (vec![format!("{base}/api/scenes")], &[("accept-encoding", "gzip")]),
            "body" => (scene_urls.clone(), &[("accept", server::SCENE_MEDIA_TYPE)]),
            "weights" => (weights_urls.clone(), &[]),
            other => anyhow::bail!("unknown endpoint {other:?}: list, body or weights"),
        };
        if urls.is_empty() {
            println!("{endpoint:<8} (nothing to request)");
            continue;
        }
        let (mut tally, elapsed) = drive(Arc::new(urls), headers, args.clients, args.seconds).await;
        tally.latencies_us.sort_unstable();
        let n = tally.latencies_us.len();
        let secs = elapsed.as_secs_f64();
        println!(
            "{:<8} {:>9} {:>10.0} {:>10.1} {:>9.2} {:>9.2} {:>9.2} {:>7}",
            endpoint,
            n,
            n as f64 / secs,
            tally.bytes as f64 / secs / 1e6,
            percentile(&tally.latencies_us, 0.50),
            percentile(&tally.latencies_us, 0.99),
            percentile(&tally.latencies_us, 1.0),
            tally.errors
        );
        if let Some(e) = tally.first_error {
            println!("         first error: {e}");
        }
    }
    if let Some((tx, task)) = _server {
        let _ = tx.send(());
        task.await??;
    }
    Ok(())
}
