//! The server API as the app uses it: list scenes and models (the wire types of
//! [`scene::listing`] and [`model::artifact::listing`], the ones the server serialises), fetch a
//! scene in the binary encoding by its content-addressed URL, download weights, read the served
//! evaluation report.

use model::artifact::listing::{CardSummary, ModelListing};
use scene::Scene;
use scene::listing::{ModelList, SCENE_MEDIA_TYPE, SceneList, SceneListItem, WEIGHTS_MEDIA_TYPE};
use wasm_bindgen::JsCast;
use wasm_bindgen_futures::JsFuture;

/// Why a request failed, in words for the user.
pub type ApiError = String;

async fn fetch(url: &str, accept: &str) -> Result<web_sys::Response, ApiError> {
    let window = web_sys::window().ok_or("no window")?;
    let init = web_sys::RequestInit::new();
    init.set_method("GET");
    let request = web_sys::Request::new_with_str_and_init(url, &init).map_err(js_error)?;
    request.headers().set("Accept", accept).map_err(js_error)?;
    let response: web_sys::Response =
        JsFuture::from(window.fetch_with_request(&request)).await.map_err(js_error)?.dyn_into().map_err(js_error)?;
    if !response.ok() {
        let body = match response.text() {
            Ok(p) => JsFuture::from(p).await.ok().and_then(|v| v.as_string()).unwrap_or_default(),
            Err(_) => String::new(),
        };
        return Err(format!("GET {url}: HTTP {} {}", response.status(), body));
    }
    Ok(response)
}

fn js_error(e: wasm_bindgen::JsValue) -> ApiError {
    e.as_string()
        .or_else(|| js_sys::JSON::stringify(&e).ok().and_then(|s| s.as_string()))
        .unwrap_or_else(|| format!("{e:?}"))
}

async fn get_json<T: for<'de> serde::Deserialize<'de>>(url: &str, what: &str) -> Result<T, ApiError> {
    let response = fetch(url, "application/json").await?;
    let text = JsFuture::from(response.text().map_err(js_error)?).await.map_err(js_error)?;
    let text = text.as_string().ok_or_else(|| format!("{what} is not text"))?;
    serde_json::from_str(&text).map_err(|e| format!("{what}: {e}"))
}

/// `GET /api/scenes` (its first page).
pub async fn list_scenes() -> Result<Vec<SceneListItem>, ApiError> {
    let list: SceneList = get_json("/api/scenes", "scene list").await?;
    Ok(list.scenes)
}

/// The scene of a listing item, fetched by its content-addressed URL ([`SceneListItem::url`],
/// `/api/scenes/{id}?v=<sha256>`, served immutable) in the binary encoding, decoded and validated.
pub async fn fetch_scene(item: &SceneListItem) -> Result<Scene, ApiError> {
    let response = fetch(&item.url, SCENE_MEDIA_TYPE).await?;
    let buffer = JsFuture::from(response.array_buffer().map_err(js_error)?).await.map_err(js_error)?;
    let bytes = js_sys::Uint8Array::new(&buffer).to_vec();
    Scene::from_binary(&bytes).map_err(|e| format!("scene {}: {e}", item.summary.id))
}

/// `GET /api/scenes/{id}` (no version named: the server's current one), binary, decoded and
/// validated: a scene known by id only (an evaluation report's).
pub async fn fetch_scene_by_id(id: &str) -> Result<Scene, ApiError> {
    let url = format!("/api/scenes/{}", crate::share::encode_component(id));
    let response = fetch(&url, SCENE_MEDIA_TYPE).await?;
    let buffer = JsFuture::from(response.array_buffer().map_err(js_error)?).await.map_err(js_error)?;
    let bytes = js_sys::Uint8Array::new(&buffer).to_vec();
    Scene::from_binary(&bytes).map_err(|e| format!("scene {id}: {e}"))
}

/// `GET /api/scenes/{id}/counterfactual`: the simulator's re-run of synthetic scene `scene_id`
/// with agent `agent_id` following `path` (world positions, one per scene step after the
/// current one, sent to the centimetre).
pub async fn fetch_rerun(scene_id: &str, agent_id: &str, path: &[[f64; 2]]) -> Result<scene::listing::Rerun, ApiError> {
    let points: Vec<String> = path.iter().map(|p| format!("{:.2},{:.2}", p[0], p[1])).collect();
    let url = format!(
        "/api/scenes/{}/counterfactual?agent={}&path={}",
        crate::share::encode_component(scene_id),
        crate::share::encode_component(agent_id),
        crate::share::encode_component(&points.join(";"))
    );
    get_json(&url, "the simulator's re-run").await
}

/// `GET /api/reports`: the evaluation report the server serves (`server --reports DIR`), `None`
/// when it serves none (404).
pub async fn fetch_report_index() -> Result<Option<model::artifact::report::ReportIndex>, ApiError> {
    let window = web_sys::window().ok_or("no window")?;
    let response: web_sys::Response =
        JsFuture::from(window.fetch_with_str("/api/reports")).await.map_err(js_error)?.dyn_into().map_err(js_error)?;
    if response.status() == 404 {
        return Ok(None);
    }
    get_json("/api/reports", "the evaluation report").await.map(Some)
}

/// `GET /api/reports/{id}`: one scene's stored report.
pub async fn fetch_scene_report(scene_id: &str) -> Result<model::artifact::report::SceneReport, ApiError> {
    let url = format!("/api/reports/{}", crate::share::encode_component(scene_id));
    get_json(&url, &format!("the report of scene {scene_id}")).await
}

/// `GET /api/models`.
pub async fn list_models() -> Result<Vec<ModelListing>, ApiError> {
    let list: ModelList<CardSummary> = get_json("/api/models", "model list").await?;
    Ok(list.models)
}

/// Name of the Cache API cache holding weights files (keyed by their content-addressed URL).
pub const WEIGHTS_CACHE: &str = "scene-transformer-weights-v1";

/// Where a weights file came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WeightsSource {
    /// The browser's Cache API (no download).
    Cache,
    /// Downloaded from the server (and stored in the cache when it is available).
    Network,
}

async fn open_cache() -> Option<web_sys::Cache> {
    let window = web_sys::window()?;
    let caches = window.caches().ok()?;
    JsFuture::from(caches.open(WEIGHTS_CACHE)).await.ok()?.dyn_into().ok()
}

/// The weights at `url` (content-addressed: `?v=<sha256>`), from the Cache API when it holds
/// them, else downloaded with `progress(bytes, total)` after each chunk and put in the cache.
/// The bytes' SHA-256 is not recomputed here; the weights header's CRC-32 is checked on load.
pub async fn fetch_weights(
    url: &str,
    expected_bytes: usize,
    progress: impl Fn(usize, usize),
) -> Result<(Vec<u8>, WeightsSource), ApiError> {
    let cache = open_cache().await;
    if let Some(cache) = &cache
        && let Ok(hit) = JsFuture::from(cache.match_with_str(url)).await
        && let Ok(response) = hit.dyn_into::<web_sys::Response>()
    {
        let buffer = JsFuture::from(response.array_buffer().map_err(js_error)?).await.map_err(js_error)?;
        let bytes = js_sys::Uint8Array::new(&buffer).to_vec();
        if bytes.len() == expected_bytes {
            progress(bytes.len(), expected_bytes);
            return Ok((bytes, WeightsSource::Cache));
        }
        // A cached body of the wrong size: drop it and download again.
        let _ = JsFuture::from(cache.delete_with_str(url)).await;
    }
    let response = fetch(url, WEIGHTS_MEDIA_TYPE).await?;
    let total =
        response.headers().get("Content-Length").ok().flatten().and_then(|v| v.parse().ok()).unwrap_or(expected_bytes);
    let mut bytes = Vec::with_capacity(total);
    match response.body() {
        Some(body) => {
            let reader: web_sys::ReadableStreamDefaultReader = body.get_reader().unchecked_into();
            loop {
                let chunk = JsFuture::from(reader.read()).await.map_err(js_error)?;
                let done = js_sys::Reflect::get(&chunk, &"done".into()).map_err(js_error)?.is_truthy();
                if done {
                    break;
                }
                let value = js_sys::Reflect::get(&chunk, &"value".into()).map_err(js_error)?;
                bytes.extend_from_slice(&js_sys::Uint8Array::new(&value).to_vec());
                progress(bytes.len(), total);
            }
        }
        None => {
            let buffer = JsFuture::from(response.array_buffer().map_err(js_error)?).await.map_err(js_error)?;
            bytes = js_sys::Uint8Array::new(&buffer).to_vec();
            progress(bytes.len(), total);
        }
    }
    if bytes.len() != expected_bytes {
        return Err(format!("{url}: {} bytes received, the model list says {expected_bytes}", bytes.len()));
    }
    if let Some(cache) = &cache {
        let body = js_sys::Uint8Array::from(bytes.as_slice());
        if let Ok(stored) = web_sys::Response::new_with_opt_buffer_source(Some(&body)) {
            let _ = JsFuture::from(cache.put_with_str(url, &stored)).await;
        }
    }
    Ok((bytes, WeightsSource::Network))
}

/// Reads a scene file the user opened: the binary encoding or JSON, validated.
pub fn decode_scene_file(name: &str, bytes: &[u8]) -> Result<Scene, ApiError> {
    Scene::from_bytes(bytes).map_err(|e| format!("{name}: {e}"))
}
