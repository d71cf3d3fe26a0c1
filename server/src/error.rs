//! [`AppError`]: every way a request can fail, answered as JSON `{"error": "..."}` with the
//! right status and no internal details (no file paths of the machine, no backtraces).

use axum::Json;
use axum::extract::rejection::{PathRejection, QueryRejection};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde_json::json;

#[derive(Debug, thiserror::Error)]
pub enum AppError {
    #[error("no scene with id {0:?}")]
    SceneNotFound(String),
    #[error("no model with id {0:?}")]
    ModelNotFound(String),
    #[error("{kind} {id:?} is not served in version {requested:?} (the current version is {current:?})")]
    VersionNotFound { kind: &'static str, id: String, requested: String, current: String },
    #[error("no API route {0}")]
    RouteNotFound(String),
    #[error("not found: {0}")]
    FileNotFound(String),
    #[error("the app is not built: {0}")]
    AppNotBuilt(String),
    #[error("invalid request path: {0}")]
    BadPath(String),
    #[error("{0} resolves outside the served directory")]
    OutsideRoot(String),
    #[error("invalid query: {0}")]
    BadQuery(String),
    #[error("method {0} is not allowed: this server is read-only (GET and HEAD)")]
    MethodNotAllowed(String),
    #[error("request body of {0} bytes is over the limit of {1} bytes")]
    BodyTooLarge(u64, usize),
    #[error("request URI of {0} bytes is over the limit of {1} bytes")]
    UriTooLong(usize, usize),
    #[error("request headers are over the limit: {0}")]
    HeadersTooLarge(String),
    #[error("range not satisfiable: {reason}")]
    RangeNotSatisfiable { reason: String, length: usize },
    #[error("cannot re-run: {0}")]
    Unprocessable(String),
    #[error("the request took longer than {0} ms")]
    Timeout(u128),
    #[error("internal error")]
    Internal,
}

impl AppError {
    pub fn status(&self) -> StatusCode {
        match self {
            AppError::SceneNotFound(_)
            | AppError::ModelNotFound(_)
            | AppError::VersionNotFound { .. }
            | AppError::RouteNotFound(_)
            | AppError::FileNotFound(_) => StatusCode::NOT_FOUND,
            AppError::AppNotBuilt(_) | AppError::Timeout(_) => StatusCode::SERVICE_UNAVAILABLE,
            AppError::BadPath(_) | AppError::BadQuery(_) => StatusCode::BAD_REQUEST,
            AppError::Unprocessable(_) => StatusCode::UNPROCESSABLE_ENTITY,
            AppError::OutsideRoot(_) => StatusCode::FORBIDDEN,
            AppError::MethodNotAllowed(_) => StatusCode::METHOD_NOT_ALLOWED,
            AppError::BodyTooLarge(..) => StatusCode::PAYLOAD_TOO_LARGE,
            AppError::UriTooLong(..) => StatusCode::URI_TOO_LONG,
            AppError::HeadersTooLarge(_) => StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE,
            AppError::RangeNotSatisfiable { .. } => StatusCode::RANGE_NOT_SATISFIABLE,
            AppError::Internal => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }
}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        let status = self.status();
        let mut response = (status, Json(json!({ "error": self.to_string() }))).into_response();
        let headers = response.headers_mut();
        match &self {
            AppError::RangeNotSatisfiable { length, .. } => {
                if let Ok(v) = HeaderValue::from_str(&format!("bytes */{length}")) {
                    headers.insert(header::CONTENT_RANGE, v);
                }
            }
            AppError::MethodNotAllowed(_) => {
                headers.insert(header::ALLOW, HeaderValue::from_static("GET, HEAD"));
            }
            // The rest of a refused oversized request is not read: the connection cannot be reused.
            AppError::BodyTooLarge(..) | AppError::HeadersTooLarge(_) | AppError::UriTooLong(..) => {
                headers.insert(header::CONNECTION, HeaderValue::from_static("close"));
            }
            _ => {}
        }
        response
    }
}

impl From<PathRejection> for AppError {
    fn from(rejection: PathRejection) -> Self {
        AppError::BadPath(rejection.body_text())
    }
}

impl From<QueryRejection> for AppError {
    fn from(rejection: QueryRejection) -> Self {
        AppError::BadQuery(rejection.body_text())
    }
}
