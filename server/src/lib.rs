//! The Scene Transformer server.
//!
//! Routes:
//! - `GET /api/health` — liveness and counts;
//! - `GET /api/scenes` — every served scene's summary (id, source, agents, duration, …) and the
//!   files rejected at start-up with their reasons;
//! - `GET /api/scenes/{id}` — one scene, binary (`application/vnd.scene-transformer.scene`) or
//!   JSON by `Accept`;
//! - any other `/api/...` — 404 with a JSON error;
//! - everything else — the built app (`--app DIR`, Trunk's `dist/`), with `index.html` for
//!   unknown paths so that the app's own routes load.
//!
//! Files are only ever served by `tower_http::services::ServeDir` below the app directory; scene
//! bodies come from memory, never from a path in the request.

pub mod config;
mod error;
mod routes;
pub mod scenes;

pub use config::ServerConfig;
pub use error::AppError;
pub use routes::SCENE_MEDIA_TYPE;
pub use scenes::SceneStore;

use axum::Router;
use axum::routing::get;
use std::path::Path;
use std::sync::Arc;
use tower_http::services::{ServeDir, ServeFile};
use tower_http::trace::TraceLayer;

/// What every handler shares.
#[derive(Clone)]
pub struct AppState {
    pub scenes: Arc<SceneStore>,
}

/// The whole application: API plus the built app from `app_dir`.
pub fn router(state: AppState, app_dir: &Path) -> Router {
    let api = Router::new()
        .route("/health", get(routes::health_get))
        .route("/scenes", get(routes::scenes_list))
        .route("/scenes/{id}", get(routes::scene_get))
        .fallback(routes::api_not_found)
        .with_state(state);
    let index = app_dir.join("index.html");
    let app = if index.is_file() {
        Router::new().fallback_service(ServeDir::new(app_dir).fallback(ServeFile::new(index)))
    } else {
        let message = format!("{} has no index.html; build it with `trunk build` (see README.md)", app_dir.display());
        tracing::warn!("{message}");
        Router::new().fallback(move || {
            let message = message.clone();
            async move { AppError::AppNotBuilt(message) }
        })
    };
    Router::new().nest("/api", api).merge(app).layer(TraceLayer::new_for_http())
}

/// Loads the scenes named by `config` and serves until Ctrl-C or SIGTERM, finishing in-flight
/// requests before returning.
pub async fn serve(config: &ServerConfig, listener: tokio::net::TcpListener) -> std::io::Result<()> {
    let scenes = Arc::new(SceneStore::load(&config.scenes));
    tracing::info!(scenes = scenes.len(), rejected = scenes.rejected().len(), "scenes loaded");
    let app = router(AppState { scenes }, &config.app);
    axum::serve(listener, app).with_graceful_shutdown(shutdown_signal()).await
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(e) => {
                tracing::error!("cannot listen for SIGTERM: {e}");
                std::future::pending::<()>().await
            }
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = terminate => {},
    }
    tracing::info!("shutting down, finishing in-flight requests");
}
