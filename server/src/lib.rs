//! The Scene Transformer server.
//!
//! Routes (GET and HEAD only; any other method is a 405):
//! - `GET /api/health` — liveness and counts;
//! - `GET /api/scenes?offset=&limit=&source=&min_agents=` — one page (default 100, at most
//!   1000) of the served scenes' summaries in id order, filtered by source (comma-separated) and
//!   minimum agent count, with the total, the next page's offset and the files rejected at
//!   start-up with their reasons;
//! - `GET /api/scenes/{id}[?v=<sha256>]` — one scene, binary (`application/vnd.scene-transformer.scene`)
//!   or JSON by `Accept`, with a strong `ETag`, 304 and byte ranges;
//! - `GET /api/scenes/{id}/counterfactual?agent=&path=x,y;…` (or `&intervention=stop`, …) — the
//!   simulator's re-run of a synthetic scene with the agent's future imposed or its behaviour
//!   changed: every agent's re-run future and how far it moved ([`counterfactual`]);
//! - `GET /api/reports` — the evaluation report served with `--reports DIR` (`eval --report`):
//!   model, task and every scene's figures, worst first; 404 without one ([`reports`]);
//! - `GET /api/reports/{scene}` — one scene's report: metrics, the task's query, the futures;
//! - `GET /api/models` — every served model's card, size, content hash and weights URL, and the
//!   model files rejected at start-up;
//! - `GET /api/models/{id}` — one model's entry;
//! - `GET /api/models/{id}/weights[?v=<sha256>]` — the weights file, strong `ETag` from its
//!   SHA-256, `Cache-Control: immutable` when the URL names the version, 304, byte ranges;
//! - any other `/api/...` — 404 with a JSON error;
//! - everything else — the built app (`--static DIR`, Trunk's `dist/`), with `index.html` for
//!   paths that name no file so that the app's own routes and share links load.
//!
//! Scene and model bodies come from memory, never from a path in the request; app files are read
//! only below the canonical app directory ([`static_files`]). Every error is JSON
//! ([`AppError`]); the middleware ([`limits::harden`]) logs every request with its latency and
//! enforces the [`Limits`].

pub mod config;
mod counterfactual;
mod error;
pub mod http_cache;
pub mod limits;
mod listen;
pub mod models;
pub mod reports;
mod routes;
pub mod scenes;
mod source;
pub mod static_files;

pub use config::{Limits, LogFormat, ServerConfig};
pub use error::AppError;
pub use listen::{serve_until, shutdown_signal};
pub use models::ModelStore;
pub use reports::ReportStore;
pub use routes::{DEFAULT_PAGE, MAX_PAGE};
pub use scene::listing::{SCENE_MEDIA_TYPE, WEIGHTS_MEDIA_TYPE};
pub use scenes::SceneStore;
pub use source::{Origin, Rejected, sha256_hex};

use axum::Router;
use axum::routing::get;
use static_files::StaticFiles;
use std::path::Path;
use std::sync::Arc;

/// What every handler shares.
#[derive(Clone, Debug)]
pub struct AppState {
    pub scenes: Arc<SceneStore>,
    pub models: Arc<ModelStore>,
    /// The evaluation report of `--reports DIR` (empty without one).
    pub reports: Arc<ReportStore>,
}

impl AppState {
    /// Every file and directory rejected while loading, scenes first.
    pub fn rejected(&self) -> Vec<Rejected> {
        self.scenes.rejected().iter().chain(self.models.rejected()).chain(self.reports.rejected()).cloned().collect()
    }
}

/// The whole application with the default [`Limits`]: API plus the built app from `static_dir`.
pub fn router(state: AppState, static_dir: &Path) -> Router {
    router_with_limits(state, static_dir, &Limits::default())
}

/// The whole application: API plus the built app from `static_dir`, inside the middleware that
/// enforces `limits`.
pub fn router_with_limits(state: AppState, static_dir: &Path, limits: &Limits) -> Router {
    let api = Router::new()
        .route("/health", get(routes::health_get))
        .route("/scenes", get(routes::scenes_list))
        .route("/scenes/{id}", get(routes::scene_get))
        .route("/scenes/{id}/counterfactual", get(counterfactual::counterfactual_get))
        .route("/reports", get(routes::reports_index_get))
        .route("/reports/{id}", get(routes::report_scene_get))
        .route("/models", get(routes::models_list))
        .route("/models/{id}", get(routes::model_get))
        .route("/models/{id}/weights", get(routes::model_weights_get))
        .fallback(routes::api_not_found)
        .with_state(state);
    let files = StaticFiles::new(static_dir);
    if let StaticFiles::NotBuilt(message) = &files {
        tracing::warn!("{message}");
    }
    let app = Router::new().fallback(static_files::static_get).with_state(Arc::new(files));
    limits::harden(Router::new().nest("/api", api).merge(app), limits)
}

/// Why the server refused to start.
#[derive(Debug, thiserror::Error)]
pub enum StartupError {
    #[error("--strict: {} file(s) or directories rejected:\n{}", .0.len(), list(.0))]
    Rejected(Vec<Rejected>),
    #[error(transparent)]
    Report(#[from] reports::ReportLoadError),
}

fn list(rejected: &[Rejected]) -> String {
    rejected.iter().map(|r| format!("  {}: {}", r.path, r.reason)).collect::<Vec<_>>().join("\n")
}

/// Loads the scenes and models `config` names (embedded defaults included); with `--strict`,
/// any rejection is an error.
pub fn load(config: &ServerConfig) -> Result<AppState, StartupError> {
    let reports = ReportStore::load(config.reports.as_deref())?;
    let mut scenes = SceneStore::load(&config.scenes);
    if let Some(dir) = reports.scenes_dir() {
        scenes.load_dir_beside(dir);
    }
    let state = AppState {
        scenes: Arc::new(scenes),
        models: Arc::new(ModelStore::load_with(&config.models, !config.no_default_models)),
        reports: Arc::new(reports),
    };
    let rejected = state.rejected();
    if config.strict && !rejected.is_empty() {
        return Err(StartupError::Rejected(rejected));
    }
    tracing::info!(
        scenes = state.scenes.len(),
        models = state.models.len(),
        report_scenes = state.reports.len(),
        rejected = rejected.len(),
        "scenes, models and report loaded"
    );
    Ok(state)
}

/// Serves `state` as `config` says on `listener` until Ctrl-C or SIGTERM, finishing in-flight
/// requests before returning.
pub async fn serve(config: &ServerConfig, state: AppState, listener: tokio::net::TcpListener) -> std::io::Result<()> {
    let app = router_with_limits(state, &config.static_dir, &config.limits);
    serve_until(listener, app, &config.limits, shutdown_signal()).await
}
