//! Request handlers, one free async function per operation.

use crate::AppState;
use crate::error::AppError;
use axum::Json;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, HeaderValue, Uri, header};
use axum::response::{IntoResponse, Response};
use model::scene::SceneSummary;
use serde::Serialize;
use serde_json::json;

/// Media type of the binary scene encoding.
pub const SCENE_MEDIA_TYPE: &str = "application/vnd.scene-transformer.scene";

pub async fn health_get(State(state): State<AppState>) -> impl IntoResponse {
    Json(json!({
        "status": "ok",
        "version": env!("CARGO_PKG_VERSION"),
        "scenes": state.scenes.len(),
        "rejected": state.scenes.rejected().len(),
    }))
}

#[derive(Serialize)]
pub struct SceneListItem {
    #[serde(flatten)]
    pub summary: SceneSummary,
    pub origin: crate::scenes::Origin,
    pub binary_bytes: usize,
}

#[derive(Serialize)]
pub struct SceneList {
    pub scenes: Vec<SceneListItem>,
    pub rejected: Vec<crate::scenes::Rejected>,
}

pub async fn scenes_list(State(state): State<AppState>) -> Json<SceneList> {
    Json(SceneList {
        scenes: state
            .scenes
            .iter()
            .map(|e| SceneListItem {
                summary: e.summary.clone(),
                origin: e.origin.clone(),
                binary_bytes: e.binary.len(),
            })
            .collect(),
        rejected: state.scenes.rejected().to_vec(),
    })
}

/// `GET /api/scenes/{id}`: JSON when the client accepts `application/json` and not the binary
/// type, the binary encoding otherwise.
pub async fn scene_get(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    let entry = state.scenes.get(&id).ok_or(AppError::SceneNotFound(id))?;
    let accept = headers.get(header::ACCEPT).and_then(|v| v.to_str().ok()).unwrap_or("");
    let wants_json = accept.contains("application/json") && !accept.contains(SCENE_MEDIA_TYPE);
    let mut response = if wants_json {
        ([(header::CONTENT_TYPE, "application/json")], entry.scene.to_json()).into_response()
    } else {
        ([(header::CONTENT_TYPE, SCENE_MEDIA_TYPE)], entry.binary.clone()).into_response()
    };
    response.headers_mut().insert(header::VARY, HeaderValue::from_static("accept"));
    Ok(response)
}

pub async fn api_not_found(uri: Uri) -> AppError {
    AppError::RouteNotFound(uri.path().to_string())
}
