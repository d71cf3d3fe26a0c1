//! The server API as the app uses it: list scenes, fetch one in the binary encoding.

use model::Scene;
use model::scene::SceneSummary;
use serde::Deserialize;
use wasm_bindgen::JsCast;
use wasm_bindgen_futures::JsFuture;

/// Media type of the binary scene encoding (the server's `SCENE_MEDIA_TYPE`).
pub const SCENE_MEDIA_TYPE: &str = "application/vnd.scene-transformer.scene";

/// One entry of `GET /api/scenes`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct SceneListItem {
    #[serde(flatten)]
    pub summary: SceneSummary,
    pub binary_bytes: usize,
}

#[derive(Deserialize)]
struct SceneList {
    scenes: Vec<SceneListItem>,
}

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

/// `GET /api/scenes`.
pub async fn list_scenes() -> Result<Vec<SceneListItem>, ApiError> {
    let response = fetch("/api/scenes", "application/json").await?;
    let text = JsFuture::from(response.text().map_err(js_error)?).await.map_err(js_error)?;
    let text = text.as_string().ok_or("scene list is not text")?;
    let list: SceneList = serde_json::from_str(&text).map_err(|e| format!("scene list: {e}"))?;
    Ok(list.scenes)
}

/// `GET /api/scenes/{id}` in the binary encoding, decoded and validated.
pub async fn fetch_scene(id: &str) -> Result<Scene, ApiError> {
    let url = format!("/api/scenes/{}", js_sys::encode_uri_component(id));
    let response = fetch(&url, SCENE_MEDIA_TYPE).await?;
    let buffer = JsFuture::from(response.array_buffer().map_err(js_error)?).await.map_err(js_error)?;
    let bytes = js_sys::Uint8Array::new(&buffer).to_vec();
    Scene::from_binary(&bytes).map_err(|e| format!("scene {id}: {e}"))
}

/// One entry of `GET /api/models` (the fields the app reads).
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct ModelListItem {
    pub id: String,
    pub loss: model::loss::LossFormulation,
    pub preset: String,
    pub parameters: usize,
    pub size_bytes: usize,
    pub sha256: String,
    pub weights_url: String,
    /// What the app reads of the card's configuration before the weights arrive (the weights
    /// header, read by `model::weights`, is the authority).
    pub config: CardConfig,
    #[serde(default)]
    pub validation: std::collections::BTreeMap<String, f64>,
}

/// The part of a model card's configuration the app needs up front; other fields are ignored, so
/// a card from a newer or older model version still lists.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct CardConfig {
    #[serde(default = "one")]
    pub time_stride: usize,
}

fn one() -> usize {
    1
}

#[derive(Deserialize)]
struct ModelList {
    models: Vec<ModelListItem>,
}

/// `GET /api/models`.
pub async fn list_models() -> Result<Vec<ModelListItem>, ApiError> {
    let response = fetch("/api/models", "application/json").await?;
    let text = JsFuture::from(response.text().map_err(js_error)?).await.map_err(js_error)?;
    let text = text.as_string().ok_or("model list is not text")?;
    let list: ModelList = serde_json::from_str(&text).map_err(|e| format!("model list: {e}"))?;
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
    let response = fetch(url, "application/vnd.scene-transformer.weights").await?;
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
