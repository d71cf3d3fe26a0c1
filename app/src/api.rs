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
