//! Shared by the server's integration tests: a real server on a loopback port (the production
//! router, middleware and accept loop), temporary directories, real model files, and a raw
//! HTTP/1.1 client for requests that `reqwest` would normalise or refuse to send.

#![allow(dead_code)]

use burn::tensor::Device;
use model::ModelConfig;
use model::artifact::model_card::ModelCard;
use model::artifact::weights::Precision;
use model::nn::loss::LossFormulation;
use server::{AppState, Limits, ModelStore, SceneStore};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

pub struct Running {
    pub url: String,
    pub addr: SocketAddr,
    pub state: AppState,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    pub task: Option<tokio::task::JoinHandle<std::io::Result<()>>>,
}

impl Running {
    /// Asks the server to shut down gracefully and waits until it has.
    pub async fn shut_down(&mut self) {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
        if let Some(task) = self.task.take() {
            task.await.expect("server task").expect("server returns Ok");
        }
    }

    pub fn trigger_shutdown(&mut self) {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
    }
}

/// Serves `router` on a fresh loopback port through the production accept loop.
pub async fn serve_router(router: axum::Router, state: AppState, limits: &Limits) -> Running {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let limits = limits.clone();
    let task = tokio::spawn(async move {
        server::serve_until(listener, router, &limits, async {
            let _ = rx.await;
        })
        .await
    });
    Running { url: format!("http://{addr}"), addr, state, shutdown: Some(tx), task: Some(task) }
}

/// The production router over `scene_dirs` and `model_dirs` (embedded defaults included).
pub async fn start_with(scene_dirs: &[PathBuf], model_dirs: &[PathBuf], static_dir: &Path, limits: &Limits) -> Running {
    let state = AppState {
        scenes: Arc::new(SceneStore::load(scene_dirs)),
        models: Arc::new(ModelStore::load(model_dirs)),
        reports: Default::default(),
    };
    let router = server::router_with_limits(state.clone(), static_dir, limits);
    serve_router(router, state, limits).await
}

pub async fn start(static_dir: &Path) -> Running {
    start_with(&[], &[], static_dir, &Limits::default()).await
}

/// A fresh, empty directory under the system temp dir.
pub fn temp_dir(tag: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    let dir = std::env::temp_dir().join(format!("server-test-{tag}-{}-{nanos}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create temp dir");
    dir
}

pub fn tiny_config() -> ModelConfig {
    ModelConfig::new(16, 2, 8).with_num_futures(2).with_ff_multiplier(2)
}

/// A real weights file of a freshly initialised tiny model, and the card that matches it.
pub fn model_files(id: &str, config: &ModelConfig, precision: Precision) -> (Vec<u8>, ModelCard) {
    let model = config.init(&Device::flex());
    let bytes = model::artifact::weights::to_bytes(&model, config, precision).expect("weights");
    let header = model::artifact::weights::read_header(&bytes).expect("header");
    let mut card = ModelCard::untrained(
        id,
        LossFormulation::Joint,
        "tiny",
        &header,
        "none: freshly initialised for a test",
        "server tests",
    );
    card.validation.insert("minADE".to_string(), 1.25);
    (bytes, card)
}

/// Writes `<id>.stw` and `<id>.card.json` into `dir`.
pub fn write_model(dir: &Path, id: &str, weights: &[u8], card: &ModelCard) {
    std::fs::write(dir.join(format!("{id}.stw")), weights).expect("write weights");
    std::fs::write(dir.join(format!("{id}.card.json")), card.to_json()).expect("write card");
}

/// A response read off the wire.
#[derive(Debug)]
pub struct RawResponse {
    pub status: u16,
    pub head: String,
    pub body: Vec<u8>,
}

impl RawResponse {
    pub fn header(&self, name: &str) -> Option<String> {
        self.head.lines().skip(1).find_map(|l| {
            let (k, v) = l.split_once(':')?;
            k.trim().eq_ignore_ascii_case(name).then(|| v.trim().to_string())
        })
    }

    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }

    pub fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| panic!("not JSON ({e}): {}", self.text()))
    }
}

/// Sends `request` as is and reads until the server closes the connection (at most 10 s).
/// `None` when the server closed without a response.
pub async fn raw(addr: SocketAddr, request: &[u8]) -> Option<RawResponse> {
    let mut stream = tokio::net::TcpStream::connect(addr).await.expect("connect");
    stream.write_all(request).await.expect("write");
    read_response(&mut stream).await
}

pub async fn read_response(stream: &mut tokio::net::TcpStream) -> Option<RawResponse> {
    let mut bytes = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut buf = [0u8; 65536];
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match tokio::time::timeout(left, stream.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) | Err(_) => break,
            Ok(Ok(n)) => bytes.extend_from_slice(&buf[..n]),
        }
    }
    let split = bytes.windows(4).position(|w| w == b"\r\n\r\n")?;
    let head = String::from_utf8_lossy(&bytes[..split]).into_owned();
    let status = head.split_whitespace().nth(1)?.parse().ok()?;
    let mut body = bytes[split + 4..].to_vec();
    if head.to_ascii_lowercase().contains("transfer-encoding: chunked") {
        body = dechunk(&body);
    }
    Some(RawResponse { status, head, body })
}

fn dechunk(mut data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    while let Some(line_end) = data.windows(2).position(|w| w == b"\r\n") {
        let size = usize::from_str_radix(String::from_utf8_lossy(&data[..line_end]).trim(), 16).unwrap_or(0);
        if size == 0 {
            break;
        }
        let start = line_end + 2;
        out.extend_from_slice(&data[start..(start + size).min(data.len())]);
        data = &data[(start + size + 2).min(data.len())..];
    }
    out
}

/// `GET path` with `Connection: close` and the extra header lines given.
pub async fn raw_get(addr: SocketAddr, path: &str, extra_headers: &str) -> Option<RawResponse> {
    let request = format!("GET {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n{extra_headers}\r\n");
    raw(addr, request.as_bytes()).await
}
