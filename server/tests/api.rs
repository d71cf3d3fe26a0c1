//! The API against a real server bound to a loopback port.

use model::Scene;
use server::{AppState, SCENE_MEDIA_TYPE, SceneStore};
use std::path::{Path, PathBuf};
use std::sync::Arc;

struct Running {
    url: String,
    scenes: Arc<SceneStore>,
}

async fn start(scene_dirs: &[PathBuf], app_dir: &Path) -> Running {
    let scenes = Arc::new(SceneStore::load(scene_dirs));
    let app = server::router(AppState { scenes: scenes.clone() }, app_dir);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    tokio::spawn(async move { axum::serve(listener, app).await.unwrap() });
    Running { url, scenes }
}

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("server-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[tokio::test]
async fn lists_the_embedded_default_scenes() {
    let s = start(&[], Path::new("/nonexistent")).await;
    assert!(!s.scenes.is_empty(), "defaults are embedded");
    assert!(s.scenes.rejected().is_empty(), "{:?}", s.scenes.rejected());
    let body: serde_json::Value = reqwest::get(format!("{}/api/scenes", s.url)).await.unwrap().json().await.unwrap();
    let list = body["scenes"].as_array().unwrap();
    assert_eq!(list.len(), s.scenes.len());
    for item in list {
        let id = item["id"].as_str().unwrap();
        let entry = s.scenes.get(id).unwrap();
        assert_eq!(item["source"], "synthetic");
        assert_eq!(item["num_agents"].as_u64().unwrap() as usize, entry.scene.agents.len());
        assert!((item["duration_s"].as_f64().unwrap() - 9.0).abs() < 1e-3);
    }
}

#[tokio::test]
async fn serves_a_scene_in_binary_and_json_by_accept() {
    let s = start(&[], Path::new("/nonexistent")).await;
    let entry = s.scenes.iter().next().unwrap().clone();
    let client = reqwest::Client::new();
    let url = format!("{}/api/scenes/{}", s.url, entry.summary.id);

    let bin = client.get(&url).header("accept", SCENE_MEDIA_TYPE).send().await.unwrap();
    assert_eq!(bin.status(), 200);
    assert_eq!(bin.headers()["content-type"], SCENE_MEDIA_TYPE);
    let bytes = bin.bytes().await.unwrap();
    assert_eq!(Scene::from_binary(&bytes).unwrap(), entry.scene);

    let json = client.get(&url).header("accept", "application/json").send().await.unwrap();
    assert_eq!(json.status(), 200);
    assert_eq!(json.headers()["content-type"], "application/json");
    assert_eq!(Scene::from_json(&json.text().await.unwrap()).unwrap(), entry.scene);

    // No Accept: binary, the compact default.
    let plain = client.get(&url).send().await.unwrap();
    assert_eq!(plain.headers()["content-type"], SCENE_MEDIA_TYPE);
}

#[tokio::test]
async fn unknown_ids_and_routes_are_json_404s() {
    let s = start(&[], Path::new("/nonexistent")).await;
    for path in ["/api/scenes/no-such-scene", "/api/nothing-here", "/api/scenes/..%2F..%2Fetc%2Fpasswd"] {
        let r = reqwest::get(format!("{}{path}", s.url)).await.unwrap();
        assert_eq!(r.status(), 404, "{path}");
        assert_eq!(r.headers()["content-type"], "application/json", "{path}");
        let body: serde_json::Value = r.json().await.unwrap();
        assert!(body["error"].as_str().is_some_and(|e| !e.is_empty()), "{path}: {body}");
    }
}

#[tokio::test]
async fn serves_the_app_with_spa_fallback_and_never_a_file_outside_it() {
    let root = temp_dir("app");
    let app = root.join("dist");
    std::fs::create_dir_all(&app).unwrap();
    std::fs::write(app.join("index.html"), "<html>app</html>").unwrap();
    std::fs::write(app.join("app.js"), "// js").unwrap();
    std::fs::write(root.join("secret.txt"), "do not serve").unwrap();
    let s = start(&[], &app).await;

    let index = reqwest::get(format!("{}/", s.url)).await.unwrap();
    assert_eq!(index.status(), 200);
    assert_eq!(index.text().await.unwrap(), "<html>app</html>");
    let js = reqwest::get(format!("{}/app.js", s.url)).await.unwrap();
    assert_eq!(js.text().await.unwrap(), "// js");
    // An app route (a share link) loads the app.
    let route = reqwest::get(format!("{}/scene/abc?step=3", s.url)).await.unwrap();
    assert_eq!(route.status(), 200);
    assert_eq!(route.text().await.unwrap(), "<html>app</html>");

    for path in ["/../secret.txt", "/%2e%2e/secret.txt", "/..%2fsecret.txt", "/%2e%2e%2fsecret.txt", "/..%5csecret.txt"]
    {
        let r = reqwest::get(format!("{}{path}", s.url)).await.unwrap();
        let body = r.text().await.unwrap();
        assert!(!body.contains("do not serve"), "{path} leaked a file outside the app directory");
    }
}

#[tokio::test]
async fn without_a_built_app_the_page_says_how_to_build_it() {
    let s = start(&[], Path::new("/nonexistent/dist")).await;
    let r = reqwest::get(format!("{}/", s.url)).await.unwrap();
    assert_eq!(r.status(), 503);
    let body: serde_json::Value = r.json().await.unwrap();
    assert!(body["error"].as_str().unwrap().contains("trunk build"), "{body}");
}

#[tokio::test]
async fn scene_directories_are_served_beside_the_defaults_and_bad_files_are_reported() {
    let dir = temp_dir("scenes");
    let mut scene = SceneStore::load(&[]).iter().next().unwrap().scene.clone();
    scene.id = "extra-scene".into();
    std::fs::write(dir.join("extra.json"), scene.to_json()).unwrap();
    std::fs::write(dir.join("broken.scene"), b"STSC\x01\x00\x00\x00garbage").unwrap();
    let missing = dir.join("missing");
    let s = start(&[dir.clone(), missing.clone()], Path::new("/nonexistent")).await;

    assert_eq!(s.scenes.get("extra-scene").unwrap().scene, scene);
    let rejected = s.scenes.rejected();
    assert!(rejected.iter().any(|r| r.path.ends_with("broken.scene") && r.reason.contains("corrupt")), "{rejected:?}");
    assert!(
        rejected.iter().any(|r| r.path == missing.display().to_string() && r.reason.contains("cannot read")),
        "{rejected:?}"
    );

    let bin = reqwest::get(format!("{}/api/scenes/extra-scene", s.url)).await.unwrap().bytes().await.unwrap();
    assert_eq!(Scene::from_binary(&bin).unwrap(), scene);
}
