//! [`AppError`]: every way a request can fail, answered as JSON `{"error": "..."}` with the
//! right status and no internal details.

use axum::Json;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde_json::json;

#[derive(Debug, thiserror::Error)]
pub enum AppError {
    #[error("no scene with id {0:?}")]
    SceneNotFound(String),
    #[error("no API route {0}")]
    RouteNotFound(String),
    #[error("the app is not built: {0}")]
    AppNotBuilt(String),
}

impl AppError {
    fn status(&self) -> StatusCode {
        match self {
            AppError::SceneNotFound(_) | AppError::RouteNotFound(_) => StatusCode::NOT_FOUND,
            AppError::AppNotBuilt(_) => StatusCode::SERVICE_UNAVAILABLE,
        }
    }
}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        (self.status(), Json(json!({ "error": self.to_string() }))).into_response()
    }
}
