//! Shared harness of the browser tests: the real server on a free loopback port, ChromeDriver
//! or geckodriver, and a headless Chromium or Firefox session driven through WebDriver
//! (fantoccini).
//! Each test crate uses part of it.
#![allow(dead_code)]

use fantoccini::{Client, ClientBuilder};
use server::{AppState, ModelStore, SceneStore};
use std::net::TcpListener as StdListener;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The workspace root (this crate lives in `tests/`).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ has a parent").to_path_buf()
}

/// Where screenshots go; CI keeps them as artefacts.
pub fn artifacts_dir() -> PathBuf {
    let dir = workspace_root().join("tests").join("artifacts");
    std::fs::create_dir_all(&dir).expect("cannot create tests/artifacts");
    dir
}

/// The built app. The test command builds it with Trunk before the tests run.
pub fn dist_dir() -> PathBuf {
    let dist =
        std::env::var_os("SCENE_TRANSFORMER_APP").map(PathBuf::from).unwrap_or_else(|| workspace_root().join("dist"));
    assert!(
        dist.join("index.html").is_file(),
        "{} has no index.html: build the app first with `trunk build` (scripts/test.sh does)",
        dist.display()
    );
    dist
}

/// The server, serving the embedded default scenes and the built app on 127.0.0.1.
pub struct TestServer {
    pub url: String,
    pub scenes: Arc<SceneStore>,
}

pub async fn start_server() -> TestServer {
    start_server_with(ModelStore::empty()).await
}

/// The server with the models of `dirs` (and the embedded defaults, if any).
pub async fn start_server_with_models(dirs: &[PathBuf]) -> TestServer {
    let models = ModelStore::load(dirs);
    assert!(models.rejected().is_empty(), "test models rejected: {:?}", models.rejected());
    start_server_with(models).await
}

async fn start_server_with(models: ModelStore) -> TestServer {
    start_server_serving(models, &dist_dir()).await
}

/// The server with the models of `dirs`, serving the app from `app` instead of `dist/`.
pub async fn start_server_with_app(dirs: &[PathBuf], app: &Path) -> TestServer {
    let models = ModelStore::load(dirs);
    assert!(models.rejected().is_empty(), "test models rejected: {:?}", models.rejected());
    start_server_serving(models, app).await
}

/// The server with exactly `models`, serving the app from `app_dir`.
pub async fn start_server_serving(models: ModelStore, app_dir: &Path) -> TestServer {
    start_server_reporting(models, server::ReportStore::default(), app_dir).await
}

/// The server with the embedded defaults and the evaluation report in `report` (`--reports`).
pub async fn start_server_with_report(report: &Path) -> TestServer {
    let reports = server::ReportStore::load(Some(report)).expect("the report loads");
    assert!(reports.rejected().is_empty(), "report entries rejected: {:?}", reports.rejected());
    start_server_reporting(ModelStore::load(&[]), reports, &dist_dir()).await
}

async fn start_server_reporting(models: ModelStore, reports: server::ReportStore, app_dir: &Path) -> TestServer {
    let mut scenes = SceneStore::load(&[]);
    if let Some(dir) = reports.scenes_dir() {
        scenes.load_dir_beside(dir);
    }
    let scenes = Arc::new(scenes);
    assert!(scenes.rejected().is_empty(), "embedded scenes rejected: {:?}", scenes.rejected());
    let state = AppState { scenes: scenes.clone(), models: Arc::new(models), reports: Arc::new(reports) };
    let app = server::router(state, app_dir);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind a loopback port");
    let url = format!("http://{}", listener.local_addr().expect("bound address"));
    tokio::spawn(async move { axum::serve(listener, app).await.expect("server runs") });
    TestServer { url, scenes }
}

/// A WebDriver process (ChromeDriver or geckodriver), killed on drop.
pub struct WebDriver {
    child: Child,
    pub url: String,
    /// Fresh browser profile of the session.
    profile: TempDir,
}

impl Drop for WebDriver {
    fn drop(&mut self) {
        // The driver runs in its own process group with the browser it started: kill them all,
        // so that a test that fails (or forgets to close its session) leaves no browser behind.
        // (A direct kill(2) of the group: procps-ng 4.0.2's `kill -KILL -PGID` kills every process.)
        if let Ok(group) = i32::try_from(self.child.id())
            && group > 1
        {
            // SAFETY: kill(2) with a negative pid signals that process group only; `group` is the
            // driver's own pid, which `process_group(0)` made its group id.
            unsafe {
                libc::kill(-group, libc::SIGKILL);
            }
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A directory removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("scene-transformer-{tag}-{}-{}", std::process::id(), nanos()));
        std::fs::create_dir_all(&dir).expect("create temp dir");
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn nanos() -> u128 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos())
}

fn free_port() -> u16 {
    StdListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("free port")
}

/// Options of one browser session.
#[derive(Clone, Copy, Debug, Default)]
pub struct BrowserOptions {
    /// Start Chromium with `--enable-unsafe-webgpu` (WebGPU on SwiftShader).
    pub webgpu: bool,
}

/// Starts ChromeDriver and opens a headless Chromium session with a fresh profile.
pub async fn start_browser(options: BrowserOptions) -> (WebDriver, Client) {
    let chromedriver = std::env::var("CHROMEDRIVER").unwrap_or_else(|_| "/usr/bin/chromedriver".into());
    let port = free_port();
    let child = Command::new(&chromedriver)
        .arg(format!("--port={port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {chromedriver} ({e}); scripts/install-tools.sh installs it"));
    let driver =
        WebDriver { child, url: format!("http://127.0.0.1:{port}"), profile: TempDir::new("chromium-profile") };

    let mut args = vec![
        "--headless=new".to_string(),
        "--no-sandbox".into(),
        "--disable-dev-shm-usage".into(),
        "--disable-background-networking".into(),
        "--disable-component-update".into(),
        "--disable-sync".into(),
        "--no-first-run".into(),
        "--disable-quic".into(),
        "--window-size=1280,800".into(),
        format!("--user-data-dir={}", driver.profile.0.display()),
    ];
    if options.webgpu {
        args.push("--enable-unsafe-webgpu".into());
    }
    let mut caps = serde_json::Map::new();
    caps.insert("browserName".into(), "chrome".into());
    caps.insert("goog:chromeOptions".into(), serde_json::json!({ "args": args }));

    connect(driver, caps, &chromedriver).await
}

/// Opens a session on `driver`, retrying while it starts to listen.
async fn connect(
    driver: WebDriver,
    caps: serde_json::Map<String, serde_json::Value>,
    what: &str,
) -> (WebDriver, Client) {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        match ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
            .capabilities(caps.clone())
            .connect(&driver.url)
            .await
        {
            Ok(client) => return (driver, client),
            // The driver takes a moment to listen.
            Err(_) if Instant::now() < deadline => tokio::time::sleep(Duration::from_millis(200)).await,
            Err(e) => panic!("cannot open a browser session through {what}: {e}"),
        }
    }
}

/// geckodriver (`GECKODRIVER`, else `geckodriver` from cargo's bin directory) and the Firefox it
/// drives (`FIREFOX`, else `/usr/bin/firefox-esr`), both installed by `scripts/install-tools.sh`.
pub fn firefox_paths() -> (PathBuf, PathBuf) {
    let cargo_bin = std::env::var_os("CARGO_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cargo")))
        .unwrap_or_default()
        .join("bin");
    let gecko = std::env::var_os("GECKODRIVER").map(PathBuf::from).unwrap_or_else(|| cargo_bin.join("geckodriver"));
    let firefox = std::env::var_os("FIREFOX").map(PathBuf::from).unwrap_or_else(|| "/usr/bin/firefox-esr".into());
    (gecko, firefox)
}

/// Starts geckodriver and opens a headless Firefox session with a fresh profile.
pub async fn start_firefox() -> (WebDriver, Client) {
    let (gecko, firefox) = firefox_paths();
    for (path, what) in [(&gecko, "geckodriver"), (&firefox, "Firefox")] {
        assert!(path.is_file(), "{what} not found at {}: scripts/install-tools.sh installs it", path.display());
    }
    let port = free_port();
    let profile = TempDir::new("firefox-profile");
    let child = Command::new(&gecko)
        .arg(format!("--port={port}"))
        .arg("--marionette-port=0")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {} ({e})", gecko.display()));
    let driver = WebDriver { child, url: format!("http://127.0.0.1:{port}"), profile };
    let mut caps = serde_json::Map::new();
    caps.insert("browserName".into(), "firefox".into());
    caps.insert(
        "moz:firefoxOptions".into(),
        serde_json::json!({
            "binary": firefox,
            "args": ["-headless", "-profile", driver.profile.0, "--width=1280", "--height=800"],
        }),
    );
    let what = gecko.display().to_string();
    connect(driver, caps, &what).await
}

/// Polls `check` until it gives `Some`, or fails after `timeout` with `what`.
pub async fn wait_for<T, F, Fut>(timeout: Duration, what: &str, mut check: F) -> T
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Option<T>>,
{
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = check().await {
            return v;
        }
        assert!(Instant::now() < deadline, "timed out after {timeout:?} waiting for {what}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Runs `script` in the page and returns its JSON result.
pub async fn js(client: &Client, script: &str) -> serde_json::Value {
    client.execute(script, vec![]).await.unwrap_or_else(|e| panic!("script failed: {e}\n{script}"))
}

/// Saves a PNG screenshot under `tests/artifacts/`.
pub async fn screenshot(client: &Client, name: &str) -> PathBuf {
    let png = client.screenshot().await.expect("screenshot");
    let path = artifacts_dir().join(format!("{name}.png"));
    std::fs::write(&path, png).expect("write screenshot");
    path
}

// ---- The analysis page: its rounds and the goal star -------------------------------------------

/// The round the page reports once its generation passes `after`.
pub async fn round_after(client: &Client, after: u64, what: &str) -> serde_json::Value {
    wait_for(Duration::from_secs(120), what, || async {
        let v = js(client, "const p = document.getElementById('predictions'); return p ? [p.dataset.generation, p.dataset.summary] : null;").await;
        let a = v.as_array()?;
        let g: u64 = a[0].as_str()?.parse().ok()?;
        (g > after).then(|| serde_json::from_str(a[1].as_str()?).ok()).flatten()
    })
    .await
}

/// Drags from canvas point `from` to `to` (CSS pixels in the canvas) with pointer events.
pub async fn drag(client: &Client, from: (f64, f64), to: (f64, f64)) {
    let script = format!(
        "const c = document.querySelector('#map canvas'); const r = c.getBoundingClientRect();
         const ev = (type, x, y) => c.dispatchEvent(new PointerEvent(type, {{ pointerId: 1, isPrimary: true, button: 0,
           clientX: r.left + x, clientY: r.top + y, bubbles: true, cancelable: true }}));
         const [x0, y0, x1, y1] = [{}, {}, {}, {}];
         ev('pointerdown', x0, y0);
         for (let i = 1; i <= 8; i++) ev('pointermove', x0 + (x1 - x0) * i / 8, y0 + (y1 - y0) * i / 8);
         ev('pointerup', x1, y1); return true;",
        from.0, from.1, to.0, to.1
    );
    js(client, &script).await;
}

/// The AV's goal star on the canvas, as the map reports it.
pub async fn star(client: &Client) -> (f64, f64) {
    wait_for(Duration::from_secs(30), "the goal star", || async {
        let s = js(client, "return document.getElementById('map').dataset.goalStar;").await;
        let s = s.as_str()?.to_string();
        let p: Vec<f64> = s.split(',').filter_map(|x| x.parse().ok()).collect();
        (p.len() == 2).then(|| (p[0], p[1]))
    })
    .await
}

/// A Chrome DevTools protocol command through ChromeDriver's `goog/cdp/execute` endpoint.
#[derive(Debug)]
pub struct Cdp(pub &'static str, pub serde_json::Value);

impl fantoccini::wd::WebDriverCompatibleCommand for Cdp {
    fn endpoint(&self, base: &url::Url, session: Option<&str>) -> Result<url::Url, url::ParseError> {
        base.join(&format!("session/{}/goog/cdp/execute", session.unwrap_or_default()))
    }

    fn method_and_body(&self, _: &url::Url) -> (http::Method, Option<String>) {
        (http::Method::POST, Some(serde_json::json!({ "cmd": self.0, "params": self.1 }).to_string()))
    }
}
