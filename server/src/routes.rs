//! Request handlers, one free async function per operation, and the extractors that reject
//! through [`AppError`].

use crate::AppState;
use crate::error::AppError;
use crate::http_cache::{self, CachePolicy, Representation};
use crate::models::ModelEntry;
use crate::scenes::{SceneEntry, SceneFilter};
use axum::Json;
use axum::body::Bytes;
use axum::extract::{FromRequestParts, State};
use axum::http::request::Parts;
use axum::http::{HeaderMap, HeaderValue, Uri, header};
use axum::response::{IntoResponse, Response};
use model::artifact::model_card::ModelCard;
use scene::SceneSource;
use scene::listing::{SCENE_MEDIA_TYPE, SceneList, SceneListItem, WEIGHTS_MEDIA_TYPE, scene_url};
use serde::Deserialize;
use serde::de::DeserializeOwned;
use serde_json::json;

/// One entry of `GET /api/models`: the whole model card.
pub type ModelListItem = scene::listing::ModelListItem<ModelCard>;
/// `GET /api/models`.
pub type ModelList = scene::listing::ModelList<ModelCard>;
/// Scenes in a listing page when the request names no `limit`.
pub const DEFAULT_PAGE: usize = 100;
/// Most scenes in one listing page.
pub const MAX_PAGE: usize = 1000;

/// `axum::extract::Path`, rejecting through [`AppError`] (a 400 JSON).
pub struct ApiPath<T>(pub T);

impl<T: DeserializeOwned + Send, S: Send + Sync> FromRequestParts<S> for ApiPath<T> {
    type Rejection = AppError;
    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, AppError> {
        let axum::extract::Path(value) = axum::extract::Path::<T>::from_request_parts(parts, state).await?;
        Ok(ApiPath(value))
    }
}

/// `axum::extract::Query`, rejecting through [`AppError`] (a 400 JSON).
pub struct ApiQuery<T>(pub T);

impl<T: DeserializeOwned, S: Send + Sync> FromRequestParts<S> for ApiQuery<T> {
    type Rejection = AppError;
    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, AppError> {
        let axum::extract::Query(value) = axum::extract::Query::<T>::from_request_parts(parts, state).await?;
        Ok(ApiQuery(value))
    }
}

/// `GET /api/health`.
pub async fn health_get(State(state): State<AppState>) -> impl IntoResponse {
    let mut response = Json(json!({
        "status": "ok",
        "version": env!("CARGO_PKG_VERSION"),
        "scenes": state.scenes.len(),
        "models": state.models.len(),
        "report_scenes": state.reports.len(),
        "rejected": state.rejected().len(),
    }))
    .into_response();
    response.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    response
}

/// `?offset=&limit=&source=&min_agents=` of `GET /api/scenes`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneListQuery {
    pub offset: Option<usize>,
    pub limit: Option<usize>,
    /// One source or several separated by commas (`womd,argoverse2`).
    pub source: Option<String>,
    pub min_agents: Option<usize>,
}

fn parse_sources(text: &str) -> Result<Vec<SceneSource>, AppError> {
    text.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| {
            serde_json::from_value::<SceneSource>(serde_json::Value::String(s.to_string())).map_err(|_| {
                AppError::BadQuery(format!(
                    "unknown source {s:?}: expected one of synthetic, womd, argoverse2, interaction, eth-ucy, other"
                ))
            })
        })
        .collect()
}

pub async fn scenes_list(
    State(state): State<AppState>,
    ApiQuery(query): ApiQuery<SceneListQuery>,
) -> Result<Json<SceneList>, AppError> {
    let limit = query.limit.unwrap_or(DEFAULT_PAGE);
    if limit > MAX_PAGE {
        return Err(AppError::BadQuery(format!("limit {limit} is over the maximum page of {MAX_PAGE}")));
    }
    let offset = query.offset.unwrap_or(0);
    let filter = SceneFilter {
        sources: query.source.as_deref().map(parse_sources).transpose()?.unwrap_or_default(),
        min_agents: query.min_agents,
    };
    let mut total = 0;
    let mut scenes = Vec::new();
    for entry in state.scenes.filtered(&filter) {
        if total >= offset && scenes.len() < limit {
            scenes.push(scene_item(entry));
        }
        total += 1;
    }
    let next_offset = (offset.saturating_add(scenes.len()) < total && limit > 0).then(|| offset + scenes.len());
    Ok(Json(SceneList { scenes, total, offset, limit, next_offset, rejected: state.scenes.rejected().to_vec() }))
}

fn scene_item(entry: &SceneEntry) -> SceneListItem {
    SceneListItem {
        summary: entry.summary.clone(),
        origin: entry.origin.clone(),
        binary_bytes: entry.binary.len(),
        sha256: entry.sha256.clone(),
        url: scene_url(&entry.summary.id, &entry.sha256),
    }
}

/// `?v=<sha256>`: the content a URL names.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VersionQuery {
    pub v: Option<String>,
}

/// Immutable when the request names the current version, revalidated when it names none, and
/// an error when it names another.
fn cache_policy(kind: &'static str, id: &str, current: &str, query: &VersionQuery) -> Result<CachePolicy, AppError> {
    match query.v.as_deref() {
        None => Ok(CachePolicy::Revalidate),
        Some(v) if v == current => Ok(CachePolicy::Immutable),
        Some(v) => Err(AppError::VersionNotFound {
            kind,
            id: id.to_string(),
            requested: v.to_string(),
            current: current.to_string(),
        }),
    }
}

/// `GET /api/scenes/{id}`: JSON when the client accepts `application/json` and not the binary
/// type, the binary encoding otherwise.
pub async fn scene_get(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
    ApiQuery(version): ApiQuery<VersionQuery>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    let entry = state.scenes.get(&id).ok_or(AppError::SceneNotFound(id))?;
    let cache = cache_policy("scene", &entry.summary.id, &entry.sha256, &version)?;
    let accept = headers.get(header::ACCEPT).and_then(|v| v.to_str().ok()).unwrap_or("");
    let wants_json = accept.contains("application/json") && !accept.contains(SCENE_MEDIA_TYPE);
    if wants_json {
        let rep = Representation {
            etag: format!("{}.json", entry.sha256),
            content_type: "application/json",
            cache,
            vary_accept: true,
        };
        http_cache::respond(&headers, rep, || Bytes::from(entry.scene.to_json()))
    } else {
        let rep =
            Representation { etag: entry.sha256.clone(), content_type: SCENE_MEDIA_TYPE, cache, vary_accept: true };
        http_cache::respond(&headers, rep, || entry.binary.clone())
    }
}

fn model_item(entry: &ModelEntry) -> ModelListItem {
    ModelListItem {
        card: entry.card.clone(),
        size_bytes: entry.weights.len(),
        sha256: entry.sha256.clone(),
        weights_url: format!("/api/models/{}/weights?v={}", entry.id(), entry.sha256),
        origin: entry.origin.clone(),
    }
}

/// `GET /api/models`.
pub async fn models_list(State(state): State<AppState>) -> Json<ModelList> {
    Json(ModelList {
        models: state.models.iter().map(|e| model_item(e)).collect(),
        rejected: state.models.rejected().to_vec(),
    })
}

/// `GET /api/models/{id}`.
pub async fn model_get(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<ModelListItem>, AppError> {
    let entry = state.models.get(&id).ok_or(AppError::ModelNotFound(id))?;
    Ok(Json(model_item(&entry)))
}

/// `GET /api/models/{id}/weights`: the weights file as is.
pub async fn model_weights_get(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
    ApiQuery(version): ApiQuery<VersionQuery>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    let entry = state.models.get(&id).ok_or(AppError::ModelNotFound(id))?;
    let cache = cache_policy("model", entry.id(), &entry.sha256, &version)?;
    let rep =
        Representation { etag: entry.sha256.clone(), content_type: WEIGHTS_MEDIA_TYPE, cache, vary_accept: false };
    let mut response = http_cache::respond(&headers, rep, || entry.weights.clone())?;
    // Ids are restricted to URL-safe characters at start-up, so this is a valid header value.
    if let Ok(value) = HeaderValue::from_str(&format!("attachment; filename=\"{}.stw\"", entry.id())) {
        response.headers_mut().insert(header::CONTENT_DISPOSITION, value);
    }
    Ok(response)
}

fn json_body(bytes: Bytes) -> Response {
    let mut response = bytes.into_response();
    let headers = response.headers_mut();
    headers.insert(header::CONTENT_TYPE, HeaderValue::from_static("application/json"));
    // The report may be rewritten and the server restarted on the same port: revalidate.
    headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    response
}

/// `GET /api/reports`: the served evaluation report's index (scenes worst first).
pub async fn reports_index_get(State(state): State<AppState>) -> Result<Response, AppError> {
    let index = state.reports.index().ok_or_else(|| {
        AppError::FileNotFound("this server serves no evaluation report (start it with --reports DIR, written by `scene-transformer eval --report DIR`)".into())
    })?;
    Ok(json_body(index))
}

/// `GET /api/reports/{id}`: one scene's report (metrics, the task's query, the stored futures).
pub async fn report_scene_get(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, AppError> {
    let path = state
        .reports
        .futures_path(&id)
        .ok_or_else(|| AppError::FileNotFound(format!("the served report has no scene {id:?}")))?
        .to_path_buf();
    let bytes = tokio::fs::read(&path).await.map_err(|e| {
        tracing::error!(path = %path.display(), error = %e, "report file unreadable");
        AppError::Internal
    })?;
    Ok(json_body(Bytes::from(bytes)))
}

pub async fn api_not_found(uri: Uri) -> AppError {
    AppError::RouteNotFound(uri.path().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sources_parse_by_their_listing_names() {
        assert_eq!(parse_sources("womd, eth-ucy").unwrap(), [SceneSource::Womd, SceneSource::EthUcy]);
        assert!(matches!(parse_sources("waymo"), Err(AppError::BadQuery(_))));
    }
}
