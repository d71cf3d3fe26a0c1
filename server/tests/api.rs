//! The API against a real server bound to a loopback port: every endpoint, conditional and range
//! requests, compression, scene and model sources, and what is rejected at start-up.

mod support;

use model::artifact::weights::Precision;
use scene::Scene;
use server::{Limits, SCENE_MEDIA_TYPE, SceneStore, ServerConfig, WEIGHTS_MEDIA_TYPE, sha256_hex};
use std::path::{Path, PathBuf};
use support::*;

fn no_app() -> &'static Path {
    Path::new("/nonexistent")
}

async fn json(url: String) -> serde_json::Value {
    let r = reqwest::get(&url).await.unwrap();
    assert_eq!(r.status(), 200, "{url}");
    r.json().await.unwrap()
}

#[tokio::test]
async fn health_reports_counts() {
    let s = start(no_app()).await;
    let r = reqwest::get(format!("{}/api/health", s.url)).await.unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["cache-control"], "no-store");
    let body: serde_json::Value = r.json().await.unwrap();
    assert_eq!(body["status"], "ok");
    assert_eq!(body["scenes"].as_u64().unwrap() as usize, s.state.scenes.len());
    assert_eq!(body["models"].as_u64().unwrap() as usize, s.state.models.len());
}

#[tokio::test]
async fn lists_the_embedded_default_scenes() {
    let s = start(no_app()).await;
    assert!(!s.state.scenes.is_empty(), "defaults are embedded");
    assert!(s.state.scenes.rejected().is_empty(), "{:?}", s.state.scenes.rejected());
    let body = json(format!("{}/api/scenes", s.url)).await;
    let list = body["scenes"].as_array().unwrap();
    assert_eq!(list.len(), s.state.scenes.len());
    assert_eq!(body["total"].as_u64().unwrap() as usize, s.state.scenes.len());
    assert_eq!(body["next_offset"], serde_json::Value::Null);
    for item in list {
        let id = item["id"].as_str().unwrap();
        let entry = s.state.scenes.get(id).unwrap();
        assert_eq!(item["source"], "synthetic");
        assert_eq!(item["num_agents"].as_u64().unwrap() as usize, entry.scene.agents.len());
        assert!((item["duration_s"].as_f64().unwrap() - 9.0).abs() < 1e-3);
        assert_eq!(item["sha256"], sha256_hex(&entry.binary));
        assert_eq!(item["url"], format!("/api/scenes/{id}?v={}", entry.sha256));
        assert_eq!(item["origin"]["kind"], "embedded");
    }
}

#[tokio::test]
async fn scene_listing_pages_and_filters() {
    let s = start(no_app()).await;
    let all: Vec<String> = s.state.scenes.iter().map(|e| e.summary.id.clone()).collect();
    assert!(all.len() >= 3);
    let ids = |v: &serde_json::Value| -> Vec<String> {
        v["scenes"].as_array().unwrap().iter().map(|i| i["id"].as_str().unwrap().to_string()).collect()
    };

    // Pages of two walk the whole list in id order.
    let mut walked = Vec::new();
    let mut offset = Some(0u64);
    while let Some(o) = offset {
        let page = json(format!("{}/api/scenes?offset={o}&limit=2", s.url)).await;
        assert_eq!(page["limit"], 2);
        assert_eq!(page["total"].as_u64().unwrap() as usize, all.len());
        walked.extend(ids(&page));
        offset = page["next_offset"].as_u64();
    }
    assert_eq!(walked, all);
    let past = json(format!("{}/api/scenes?offset=1000", s.url)).await;
    assert!(ids(&past).is_empty());

    let threshold = 30;
    let expected: Vec<String> =
        s.state.scenes.iter().filter(|e| e.summary.num_agents >= threshold).map(|e| e.summary.id.clone()).collect();
    assert!(!expected.is_empty() && expected.len() < all.len(), "the threshold splits the defaults");
    let filtered = json(format!("{}/api/scenes?min_agents={threshold}", s.url)).await;
    assert_eq!(ids(&filtered), expected);
    assert_eq!(filtered["total"].as_u64().unwrap() as usize, expected.len());

    assert_eq!(ids(&json(format!("{}/api/scenes?source=synthetic", s.url)).await), all);
    assert_eq!(ids(&json(format!("{}/api/scenes?source=womd,argoverse2", s.url)).await), Vec::<String>::new());

    for bad in ["source=waymo", "min_agents=many", "limit=-1", "limit=1001", "offset=x", "colour=red"] {
        let r = reqwest::get(format!("{}/api/scenes?{bad}", s.url)).await.unwrap();
        assert_eq!(r.status(), 400, "{bad}");
        assert_eq!(r.headers()["content-type"], "application/json", "{bad}");
        let body: serde_json::Value = r.json().await.unwrap();
        assert!(body["error"].as_str().is_some_and(|e| e.starts_with("invalid query")), "{bad}: {body}");
    }
}

#[tokio::test]
async fn serves_a_scene_in_binary_and_json_by_accept() {
    let s = start(no_app()).await;
    let entry = s.state.scenes.iter().next().unwrap().clone();
    let client = reqwest::Client::new();
    let url = format!("{}/api/scenes/{}", s.url, entry.summary.id);

    let bin = client.get(&url).header("accept", SCENE_MEDIA_TYPE).send().await.unwrap();
    assert_eq!(bin.status(), 200);
    assert_eq!(bin.headers()["content-type"], SCENE_MEDIA_TYPE);
    assert_eq!(bin.headers()["etag"], format!("\"{}\"", entry.sha256));
    assert_eq!(bin.headers()["cache-control"], "public, no-cache");
    assert_eq!(bin.headers()["vary"], "accept");
    let bytes = bin.bytes().await.unwrap();
    assert_eq!(Scene::from_binary(&bytes).unwrap(), entry.scene);

    let json = client.get(&url).header("accept", "application/json").send().await.unwrap();
    assert_eq!(json.status(), 200);
    assert_eq!(json.headers()["content-type"], "application/json");
    assert_eq!(json.headers()["etag"], format!("\"{}.json\"", entry.sha256));
    assert_eq!(Scene::from_json(&json.text().await.unwrap()).unwrap(), entry.scene);

    // No Accept: binary, the compact default.
    let plain = client.get(&url).send().await.unwrap();
    assert_eq!(plain.headers()["content-type"], SCENE_MEDIA_TYPE);

    // HEAD: the headers of GET, no body.
    let head = client.head(&url).send().await.unwrap();
    assert_eq!(head.status(), 200);
    assert_eq!(head.headers()["content-length"], entry.binary.len().to_string());
    assert!(head.bytes().await.unwrap().is_empty());
}

#[tokio::test]
async fn scene_bodies_revalidate_by_etag_and_are_immutable_by_version() {
    let s = start(no_app()).await;
    let entry = s.state.scenes.iter().next().unwrap().clone();
    let client = reqwest::Client::new();
    let url = format!("{}/api/scenes/{}", s.url, entry.summary.id);
    let tag = format!("\"{}\"", entry.sha256);

    let r = client.get(&url).header("if-none-match", &tag).send().await.unwrap();
    assert_eq!(r.status(), 304);
    assert_eq!(r.headers()["etag"], tag.as_str());
    assert!(r.bytes().await.unwrap().is_empty());
    // Weak comparison, lists, and `*` match; another tag does not.
    for value in [format!("W/{tag}"), format!("\"other\", {tag}"), "*".to_string()] {
        assert_eq!(
            client.get(&url).header("if-none-match", value.as_str()).send().await.unwrap().status(),
            304,
            "{value}"
        );
    }
    assert_eq!(client.get(&url).header("if-none-match", "\"other\"").send().await.unwrap().status(), 200);
    // The JSON representation has its own tag.
    let r = client.get(&url).header("accept", "application/json").header("if-none-match", &tag).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let json_tag = format!("\"{}.json\"", entry.sha256);
    let r =
        client.get(&url).header("accept", "application/json").header("if-none-match", &json_tag).send().await.unwrap();
    assert_eq!(r.status(), 304);

    let versioned = client.get(format!("{url}?v={}", entry.sha256)).send().await.unwrap();
    assert_eq!(versioned.status(), 200);
    assert_eq!(versioned.headers()["cache-control"], "public, max-age=31536000, immutable");
    let stale = client.get(format!("{url}?v=0000")).send().await.unwrap();
    assert_eq!(stale.status(), 404);
    let body: serde_json::Value = stale.json().await.unwrap();
    assert!(body["error"].as_str().unwrap().contains("current version"), "{body}");

    let part = client.get(&url).header("range", "bytes=0-3").send().await.unwrap();
    assert_eq!(part.status(), 206);
    assert_eq!(part.headers()["content-range"], format!("bytes 0-3/{}", entry.binary.len()));
    assert_eq!(&part.bytes().await.unwrap()[..], b"STSC");
}

#[tokio::test]
async fn unknown_ids_and_routes_are_json_404s() {
    let s = start(no_app()).await;
    for path in [
        "/api/scenes/no-such-scene",
        "/api/nothing-here",
        "/api/scenes/..%2F..%2Fetc%2Fpasswd",
        "/api/models/no-such-model",
        "/api/models/no-such-model/weights",
        "/api/models/x/weights/extra",
        "/api/",
    ] {
        let r = reqwest::get(format!("{}{path}", s.url)).await.unwrap();
        assert_eq!(r.status(), 404, "{path}");
        assert_eq!(r.headers()["content-type"], "application/json", "{path}");
        let body: serde_json::Value = r.json().await.unwrap();
        assert!(body["error"].as_str().is_some_and(|e| !e.is_empty()), "{path}: {body}");
    }
}

#[tokio::test]
async fn the_simulator_reruns_a_what_if_and_refuses_bad_ones_with_the_reason() {
    let s = start(no_app()).await;
    let id = "synthetic-signalised-0";
    let scene = s.state.scenes.get(id).unwrap().scene.clone();
    let av = &scene.agents[scene.av.unwrap()];
    let c = scene.timing.current_step;
    let future = scene.timing.num_steps - c - 1;
    // The AV stands where it is: the vehicles behind it stop too.
    let here = format!("{:.2},{:.2}", av.track.x[c], av.track.y[c]);
    let path = vec![here.as_str(); future].join(";");
    let body = json(format!("{}/api/scenes/{id}/counterfactual?agent={}&path={path}", s.url, av.id)).await;
    assert_eq!(body["agent"], av.id.as_str());
    assert_eq!(body["intervention"], "path");
    let agents = body["agents"].as_array().unwrap();
    assert_eq!(agents[0]["id"], av.id.as_str(), "the intervened agent first");
    assert_eq!(agents[0]["future"].as_array().unwrap().len(), future);
    let moved: Vec<&serde_json::Value> =
        agents[1..].iter().filter(|a| a["max_shift_m"].as_f64().unwrap() > 5.0).collect();
    assert!(!moved.is_empty(), "somebody reacts to the AV stopping: {body}");
    assert!(moved.iter().any(|a| a["end_speed"].as_f64().unwrap() < 0.5), "a follower stops: {body}");
    // A behavioural intervention by name, the AV by default.
    let body = json(format!("{}/api/scenes/{id}/counterfactual?intervention=slower", s.url)).await;
    assert_eq!(body["intervention"], "slower");
    // Bad requests: 400 with the reason; an unknown scene: 404.
    for (query, says) in [
        ("path=1,2;3,4".to_string(), "expected 80"),
        (format!("path={}", vec!["1,x"; future].join(";")), "point 0"),
        ("intervention=teleport".to_string(), "go-first"),
        ("agent=nobody&intervention=stop".to_string(), "no agent \"nobody\""),
        ("".to_string(), "exactly one of"),
    ] {
        let r = reqwest::get(format!("{}/api/scenes/{id}/counterfactual?{query}", s.url)).await.unwrap();
        assert_eq!(r.status(), 400, "{query}");
        let body: serde_json::Value = r.json().await.unwrap();
        assert!(body["error"].as_str().unwrap().contains(says), "{query}: {body}");
    }
    let r = reqwest::get(format!("{}/api/scenes/nope/counterfactual?intervention=stop", s.url)).await.unwrap();
    assert_eq!(r.status(), 404);
}

/// A release bundle's `.br` and `.gz` files are sent as they are to a client that accepts them,
/// with the asset's own type; a client that accepts neither gets the plain file.
#[tokio::test]
async fn a_release_bundles_precompressed_files_are_sent_to_who_accepts_them() {
    let app = temp_dir("app-precompressed").join("dist");
    std::fs::create_dir_all(&app).unwrap();
    std::fs::write(app.join("index.html"), "<html>app</html>").unwrap();
    let wasm = "app-bf11ff2b9ad27084_bg.wasm";
    std::fs::write(app.join(wasm), "plain wasm").unwrap();
    std::fs::write(app.join(format!("{wasm}.br")), "brotli bytes").unwrap();
    std::fs::write(app.join(format!("{wasm}.gz")), "gzip bytes").unwrap();
    let s = start(&app).await;
    let client = reqwest::Client::new();
    for (accept, encoding, body) in [
        ("br, gzip", Some("br"), "brotli bytes"),
        ("gzip, deflate", Some("gzip"), "gzip bytes"),
        ("identity", None, "plain wasm"),
    ] {
        let r = client.get(format!("{}/{wasm}", s.url)).header("accept-encoding", accept).send().await.unwrap();
        assert_eq!(r.status(), 200, "{accept}");
        assert_eq!(r.headers()["content-type"], "application/wasm", "{accept}");
        assert_eq!(r.headers().get("content-encoding").map(|v| v.to_str().unwrap()), encoding, "{accept}");
        assert_eq!(r.headers()["cache-control"], "public, max-age=31536000, immutable", "{accept}");
        assert_eq!(r.headers()["vary"], "accept-encoding", "{accept}: a shared cache keeps the encodings apart");
        assert_eq!(r.text().await.unwrap(), body, "{accept}");
    }
}

#[tokio::test]
async fn serves_the_app_with_spa_fallback_and_never_a_file_outside_it() {
    let root = temp_dir("app");
    let app = root.join("dist");
    std::fs::create_dir_all(app.join("assets")).unwrap();
    std::fs::write(app.join("index.html"), "<html>app</html>").unwrap();
    std::fs::write(app.join("app.js"), "// js").unwrap();
    std::fs::write(app.join("assets").join("style.css"), "body {}").unwrap();
    std::fs::write(app.join("app-bf11ff2b9ad27084_bg.wasm"), "wasm").unwrap();
    std::fs::write(root.join("secret.txt"), "do not serve").unwrap();
    let s = start(&app).await;

    let index = reqwest::get(format!("{}/", s.url)).await.unwrap();
    assert_eq!(index.status(), 200);
    assert_eq!(index.headers()["cache-control"], "no-cache");
    assert_eq!(index.text().await.unwrap(), "<html>app</html>");
    let js = reqwest::get(format!("{}/app.js", s.url)).await.unwrap();
    assert_eq!(js.headers()["content-type"], "text/javascript");
    assert_eq!(js.headers()["cache-control"], "no-cache", "a name without a content hash is revalidated");
    assert_eq!(js.text().await.unwrap(), "// js");
    let css = reqwest::get(format!("{}/assets/style.css", s.url)).await.unwrap();
    assert_eq!(css.text().await.unwrap(), "body {}");
    // Names without Trunk's content hash (the worker's script) are revalidated; hashed ones are
    // immutable: a new build has new names.
    let hashed = reqwest::get(format!("{}/app-bf11ff2b9ad27084_bg.wasm", s.url)).await.unwrap();
    assert_eq!(hashed.status(), 200);
    assert_eq!(hashed.headers()["cache-control"], "public, max-age=31536000, immutable");
    // App routes (share links, with their queries) load the app.
    for route in ["/scene/abc?step=3", "/scenes/synthetic-merge-0?t=4.5&model=joint&mask=gcp", "/a/b/c/", "/assets/"] {
        let r = reqwest::get(format!("{}{route}", s.url)).await.unwrap();
        assert_eq!(r.status(), 200, "{route}");
        assert_eq!(r.text().await.unwrap(), "<html>app</html>", "{route}");
    }
    for path in ["/../secret.txt", "/%2e%2e/secret.txt", "/..%2fsecret.txt", "/%2e%2e%2fsecret.txt", "/..%5csecret.txt"]
    {
        let r = reqwest::get(format!("{}{path}", s.url)).await.unwrap();
        let body = r.text().await.unwrap();
        assert!(!body.contains("do not serve"), "{path} leaked a file outside the app directory");
    }
}

#[tokio::test]
async fn without_a_built_app_the_page_says_how_to_build_it() {
    let s = start(Path::new("/nonexistent/dist")).await;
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
    let mut womd = scene.clone();
    womd.id = "imported-womd".into();
    womd.metadata.source = scene::SceneSource::Womd;
    std::fs::write(dir.join("imported-womd.scene"), womd.to_binary()).unwrap();
    std::fs::write(dir.join("index.json"), "{\"scenes\": []}").unwrap();
    std::fs::write(dir.join("broken.scene"), b"STSC\x01\x00\x00\x00garbage").unwrap();
    std::fs::write(dir.join("notes.txt"), "not a scene").unwrap();
    let empty = temp_dir("scenes-empty");
    let missing = dir.join("missing");
    let s = start_with(&[dir.clone(), missing.clone(), empty.clone()], &[], no_app(), &Limits::default()).await;

    assert_eq!(s.state.scenes.get("extra-scene").unwrap().scene, scene);
    let rejected = s.state.scenes.rejected();
    assert_eq!(rejected.len(), 3, "{rejected:?}");
    assert!(rejected.iter().any(|r| r.path.ends_with("broken.scene") && r.reason.contains("corrupt")), "{rejected:?}");
    assert!(
        rejected.iter().any(|r| r.path == missing.display().to_string() && r.reason.contains("cannot read")),
        "{rejected:?}"
    );
    assert!(
        rejected.iter().any(|r| r.path == empty.display().to_string() && r.reason.contains("no .scene")),
        "{rejected:?}"
    );

    let bin = reqwest::get(format!("{}/api/scenes/extra-scene", s.url)).await.unwrap().bytes().await.unwrap();
    assert_eq!(Scene::from_binary(&bin).unwrap(), scene);
    let listed = json(format!("{}/api/scenes?source=womd", s.url)).await;
    assert_eq!(listed["total"], 1);
    assert_eq!(listed["scenes"][0]["id"], "imported-womd");
    assert_eq!(listed["scenes"][0]["origin"]["kind"], "directory");
    assert_eq!(listed["rejected"].as_array().unwrap().len(), 3);
}

#[tokio::test]
async fn zero_models_is_an_empty_list() {
    let s = start(no_app()).await;
    let body = json(format!("{}/api/models", s.url)).await;
    assert_eq!(body["models"].as_array().unwrap().len(), s.state.models.len());
    if s.state.models.is_empty() {
        assert_eq!(body["models"], serde_json::json!([]));
    }
}

/// A directory with one valid model `tiny-joint`.
fn model_dir() -> (PathBuf, Vec<u8>) {
    let dir = temp_dir("models");
    let (weights, card) = model_files("tiny-joint", &tiny_config(), Precision::F32);
    write_model(&dir, "tiny-joint", &weights, &card);
    std::fs::write(dir.join("README.md"), "ignored").unwrap();
    (dir, weights)
}

#[tokio::test]
async fn models_are_listed_from_their_cards() {
    let (dir, weights) = model_dir();
    let s = start_with(&[], &[dir], no_app(), &Limits::default()).await;
    assert!(s.state.models.rejected().is_empty(), "{:?}", s.state.models.rejected());
    let body = json(format!("{}/api/models", s.url)).await;
    let item = body["models"].as_array().unwrap().iter().find(|m| m["id"] == "tiny-joint").expect("listed").clone();
    let sha = sha256_hex(&weights);
    assert_eq!(item["sha256"], sha);
    assert_eq!(item["size_bytes"].as_u64().unwrap() as usize, weights.len());
    assert_eq!(item["weights_url"], format!("/api/models/tiny-joint/weights?v={sha}"));
    assert_eq!(item["preset"], "tiny");
    assert_eq!(item["config"]["d_model"], 16);
    assert_eq!(item["precision"], "f32");
    assert_eq!(item["validation"]["minADE"], 1.25);
    assert_eq!(item["training"]["backend"], "flex");
    assert!(item["loss"].is_string());
    assert_eq!(item["origin"]["kind"], "directory");
    assert_eq!(json(format!("{}/api/models/tiny-joint", s.url)).await, item);
}

#[tokio::test]
async fn weights_have_a_strong_etag_immutable_versions_304_and_ranges() {
    let (dir, weights) = model_dir();
    let s = start_with(&[], &[dir], no_app(), &Limits::default()).await;
    let client = reqwest::Client::new();
    let sha = sha256_hex(&weights);
    let tag = format!("\"{sha}\"");
    let url = format!("{}/api/models/tiny-joint/weights", s.url);
    let len = weights.len();

    let full = client.get(format!("{url}?v={sha}")).send().await.unwrap();
    assert_eq!(full.status(), 200);
    assert_eq!(full.headers()["content-type"], WEIGHTS_MEDIA_TYPE);
    assert_eq!(full.headers()["etag"], tag.as_str());
    assert_eq!(full.headers()["cache-control"], "public, max-age=31536000, immutable");
    assert_eq!(full.headers()["accept-ranges"], "bytes");
    assert_eq!(full.headers()["content-disposition"], "attachment; filename=\"tiny-joint.stw\"");
    assert_eq!(full.headers()["content-length"], len.to_string());
    let body = full.bytes().await.unwrap();
    assert_eq!(&body[..], &weights[..]);
    let loaded = model::artifact::weights::load(&body, &tiny_config(), &burn::tensor::Device::flex());
    assert!(loaded.is_ok(), "served weights load: {:?}", loaded.err());

    let unversioned = client.get(&url).send().await.unwrap();
    assert_eq!(unversioned.headers()["cache-control"], "public, no-cache");
    assert_eq!(client.get(format!("{url}?v=deadbeef")).send().await.unwrap().status(), 404);

    let r = client.get(&url).header("if-none-match", &tag).send().await.unwrap();
    assert_eq!(r.status(), 304);
    assert!(r.bytes().await.unwrap().is_empty());

    let head = client.head(&url).send().await.unwrap();
    assert_eq!(head.status(), 200);
    assert_eq!(head.headers()["content-length"], len.to_string());

    // Single ranges: closed, open-ended, suffix, clamped.
    for (range, start, end) in [
        ("bytes=0-11", 0, 11),
        (&format!("bytes={}-", len - 10) as &str, len - 10, len - 1),
        ("bytes=-5", len - 5, len - 1),
        (&format!("bytes=100-{}", len * 2), 100, len - 1),
    ] {
        let r = client.get(&url).header("range", range).send().await.unwrap();
        assert_eq!(r.status(), 206, "{range}");
        assert_eq!(r.headers()["content-range"], format!("bytes {start}-{end}/{len}"), "{range}");
        assert_eq!(r.headers()["etag"], tag.as_str());
        assert_eq!(&r.bytes().await.unwrap()[..], &weights[start..=end], "{range}");
    }
    // Unsatisfiable, malformed and multiple ranges: 416 with the length.
    for range in
        [format!("bytes={len}-"), "bytes=9-3".into(), "bytes=-0".into(), "bytes=x-y".into(), "bytes=0-1,4-5".into()]
    {
        let r = client.get(&url).header("range", range.as_str()).send().await.unwrap();
        assert_eq!(r.status(), 416, "{range}");
        assert_eq!(r.headers()["content-range"], format!("bytes */{len}"), "{range}");
        let body: serde_json::Value = r.json().await.unwrap();
        assert!(body["error"].as_str().unwrap().starts_with("range not satisfiable"), "{body}");
    }
    // Another unit is ignored; If-Range with the current tag keeps the range, another drops it.
    assert_eq!(client.get(&url).header("range", "lines=1-2").send().await.unwrap().status(), 200);
    let r = client.get(&url).header("range", "bytes=0-3").header("if-range", &tag).send().await.unwrap();
    assert_eq!(r.status(), 206);
    let r = client.get(&url).header("range", "bytes=0-3").header("if-range", "\"stale\"").send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.bytes().await.unwrap().len(), len);
}

#[tokio::test]
async fn json_is_compressed_and_the_binary_encodings_are_not() {
    let (dir, _) = model_dir();
    let s = start_with(&[], &[dir], no_app(), &Limits::default()).await;
    let client = reqwest::Client::new();
    let entry = s.state.scenes.iter().next().unwrap().clone();
    let scene_url = format!("{}/api/scenes/{}", s.url, entry.summary.id);

    let list = client.get(format!("{}/api/scenes", s.url)).header("accept-encoding", "gzip").send().await.unwrap();
    assert_eq!(list.headers()["content-encoding"], "gzip");
    assert!(list.bytes().await.unwrap().starts_with(&[0x1f, 0x8b]));

    let json = client
        .get(&scene_url)
        .header("accept", "application/json")
        .header("accept-encoding", "gzip")
        .send()
        .await
        .unwrap();
    assert_eq!(json.headers()["content-encoding"], "gzip");
    // A compressed body is another representation: its tag is weak, and still revalidates.
    let weak = json.headers()["etag"].to_str().unwrap().to_string();
    assert_eq!(weak, format!("W/\"{}.json\"", entry.sha256));
    let compressed = json.bytes().await.unwrap();
    assert!(compressed.len() * 3 < entry.scene.to_json().len(), "JSON compresses well: {}", compressed.len());
    let r = client
        .get(&scene_url)
        .header("accept", "application/json")
        .header("accept-encoding", "gzip")
        .header("if-none-match", &weak)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 304);

    let bin = client.get(&scene_url).header("accept-encoding", "gzip").send().await.unwrap();
    assert!(bin.headers().get("content-encoding").is_none());
    assert_eq!(bin.bytes().await.unwrap().len(), entry.binary.len());
    let weights = client
        .get(format!("{}/api/models/tiny-joint/weights", s.url))
        .header("accept-encoding", "gzip")
        .send()
        .await
        .unwrap();
    assert!(weights.headers().get("content-encoding").is_none());
}

#[tokio::test]
async fn bad_model_files_are_rejected_with_reasons_and_the_rest_served() {
    let dir = temp_dir("models-bad");
    let config = tiny_config();
    let (good, good_card) = model_files("good", &config, Precision::F32);
    write_model(&dir, "good", &good, &good_card);
    // Corrupt payload: one bit flipped near the end (CRC mismatch).
    let (mut corrupt, corrupt_card) = model_files("corrupt", &config, Precision::F32);
    let at = corrupt.len() - 50;
    corrupt[at] ^= 0x04;
    write_model(&dir, "corrupt", &corrupt, &corrupt_card);
    // Truncated file.
    let (truncated, truncated_card) = model_files("truncated", &config, Precision::F32);
    write_model(&dir, "truncated", &truncated[..truncated.len() / 2], &truncated_card);
    // Not a weights file at all.
    let (_, junk_card) = model_files("junk", &config, Precision::F32);
    write_model(&dir, "junk", b"PK\x03\x04 this is a zip", &junk_card);
    // A card whose configuration differs from the weights header's.
    let (mismatch, mut mismatch_card) = model_files("mismatch", &config, Precision::F32);
    mismatch_card.config = config.clone().with_num_futures(3);
    write_model(&dir, "mismatch", &mismatch, &mismatch_card);
    // A card naming another precision.
    let (precision, mut precision_card) = model_files("precision", &config, Precision::F32);
    precision_card.precision = Precision::F16;
    write_model(&dir, "precision", &precision, &precision_card);
    // A card for another id.
    let (renamed, renamed_card) = model_files("original", &config, Precision::F32);
    write_model(&dir, "renamed", &renamed, &renamed_card);
    // Weights without a card, a card without weights, a card that is not JSON.
    std::fs::write(dir.join("lonely.stw"), &good).unwrap();
    std::fs::write(dir.join("orphan.card.json"), good_card.to_json()).unwrap();
    std::fs::write(dir.join("badcard.stw"), &good).unwrap();
    std::fs::write(dir.join("badcard.card.json"), "{ not json").unwrap();
    let missing = dir.join("no-such-dir");

    let s = start_with(&[], &[dir.clone(), missing.clone()], no_app(), &Limits::default()).await;
    let ids: Vec<&str> = s.state.models.iter().map(|m| m.id()).collect();
    assert!(ids.contains(&"good"), "{ids:?}");
    let rejected = s.state.models.rejected();
    let reason = |file: &str| -> String {
        rejected
            .iter()
            .find(|r| r.path.ends_with(file))
            .unwrap_or_else(|| panic!("{file} not rejected: {rejected:?}"))
            .reason
            .clone()
    };
    assert!(reason("corrupt.stw").contains("CRC-32"), "{}", reason("corrupt.stw"));
    assert!(reason("truncated.stw").contains("truncated"), "{}", reason("truncated.stw"));
    assert!(reason("junk.stw").contains("STWT"), "{}", reason("junk.stw"));
    assert!(
        reason("mismatch.card.json").contains("num_futures (card 3, weights 2)"),
        "{}",
        reason("mismatch.card.json")
    );
    assert!(reason("precision.card.json").contains("precision"), "{}", reason("precision.card.json"));
    assert!(reason("renamed.card.json").contains("\"original\""), "{}", reason("renamed.card.json"));
    assert!(reason("lonely.stw").contains("lonely.card.json is missing"), "{}", reason("lonely.stw"));
    assert!(reason("orphan.card.json").contains("orphan.stw is missing"), "{}", reason("orphan.card.json"));
    assert!(reason("badcard.card.json").contains("not valid"), "{}", reason("badcard.card.json"));
    assert!(reason("no-such-dir").contains("cannot read model directory"), "{}", reason("no-such-dir"));
    assert_eq!(rejected.len(), 10, "{rejected:?}");
    for bad in ["corrupt", "mismatch", "lonely", "orphan"] {
        let r = reqwest::get(format!("{}/api/models/{bad}/weights", s.url)).await.unwrap();
        assert_eq!(r.status(), 404, "{bad}");
    }
    let listed = json(format!("{}/api/models", s.url)).await;
    assert_eq!(listed["rejected"].as_array().unwrap().len(), 10);

    // --strict refuses to start, naming every rejected file.
    let strict = strict_config(&dir);
    let err = server::load(&strict).expect_err("--strict fails on rejected files");
    let message = err.to_string();
    assert!(message.contains("corrupt.stw") && message.contains("CRC-32"), "{message}");
    let lenient = ServerConfig { strict: false, ..strict };
    assert!(server::load(&lenient).is_ok());
}

fn strict_config(models: &Path) -> ServerConfig {
    use clap::Parser;
    ServerConfig::try_parse_from(["server", "--strict", "--models", models.to_str().unwrap()]).unwrap()
}

#[tokio::test]
async fn the_binary_reports_a_corrupt_model_at_start_up_and_fails_with_strict() {
    let dir = temp_dir("models-binary");
    let (mut corrupt, card) = model_files("broken", &tiny_config(), Precision::F32);
    let at = corrupt.len() - 10;
    corrupt[at] ^= 0x01;
    write_model(&dir, "broken", &corrupt, &card);
    let bin = env!("CARGO_BIN_EXE_server");

    let strict = tokio::process::Command::new(bin)
        .args(["--strict", "--addr", "127.0.0.1:0", "--static", "/nonexistent", "--models"])
        .arg(&dir)
        .output()
        .await
        .unwrap();
    assert!(!strict.status.success());
    let stderr = String::from_utf8_lossy(&strict.stderr);
    assert!(stderr.contains("broken.stw") && stderr.contains("CRC-32"), "{stderr}");

    // Without --strict it starts, says what it rejected, and serves.
    let mut child = tokio::process::Command::new(bin)
        .args(["--addr", "127.0.0.1:0", "--static", "/nonexistent", "--models"])
        .arg(&dir)
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .unwrap();
    use tokio::io::AsyncBufReadExt;
    let mut stdout = tokio::io::BufReader::new(child.stdout.take().unwrap()).lines();
    let line =
        tokio::time::timeout(std::time::Duration::from_secs(60), stdout.next_line()).await.unwrap().unwrap().unwrap();
    assert!(line.contains("is running at http://"), "{line}");
    let url = line.split("at ").nth(1).unwrap().split_whitespace().next().unwrap().trim_end_matches('/').to_string();
    let models = json(format!("{url}/api/models")).await;
    let rejected = models["rejected"].as_array().unwrap();
    assert!(rejected.iter().any(|r| r["path"].as_str().unwrap().ends_with("broken.stw")), "{models}");
    child.start_kill().unwrap();
    let out = child.wait_with_output().await.unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("Rejected at start-up") && stderr.contains("broken.stw"), "{stderr}");
}

/// A report as `eval --report` writes it, by hand: two embedded scenes and one scene the server
/// does not otherwise serve, one entry whose files are missing.
fn write_report(dir: &Path) -> Vec<(String, f64)> {
    use model::artifact::report::*;
    use model::output::forecast::Forecast;
    std::fs::create_dir_all(dir.join(FUTURES_DIR)).unwrap();
    std::fs::create_dir_all(dir.join(SCENES_DIR)).unwrap();
    let defaults = SceneStore::load(&[]);
    let mut scenes: Vec<Scene> = defaults.iter().take(2).map(|e| e.scene.clone()).collect();
    let mut own = scenes[0].clone();
    own.id = "only-in-the-report".into();
    scenes.push(own);
    let mut entries = Vec::new();
    let mut figures = Vec::new();
    for (scene, min_ade) in scenes.iter().zip([1.0, 3.0, 2.0]) {
        let stem = file_stem(&scene.id);
        let report = SceneReport {
            version: REPORT_VERSION,
            scene: scene.id.clone(),
            model: "joint".into(),
            task: "mp".into(),
            metrics: [("minADE@8s".to_string(), min_ade)].into(),
            scored: vec![],
            conditioned: vec![],
            goals: Default::default(),
            futures: Futures {
                frame: model::input::frame::SceneFrame { origin: [1.0, 2.0, 0.0], heading: 0.5 },
                slots: vec![0],
                joint: Forecast { agents: vec![], joint: Some(vec![1.0]) },
                marginal: Forecast { agents: vec![], joint: None },
            },
        };
        std::fs::write(dir.join(format!("{FUTURES_DIR}/{stem}.json")), serde_json::to_vec(&report).unwrap()).unwrap();
        std::fs::write(dir.join(format!("{SCENES_DIR}/{stem}.scene")), scene.to_binary()).unwrap();
        entries.push(ReportEntry {
            scene: scene.id.clone(),
            futures: format!("{FUTURES_DIR}/{stem}.json"),
            scene_file: format!("{SCENES_DIR}/{stem}.scene"),
            agents: 1,
            min_ade: Some(min_ade),
            min_fde: None,
            miss_rate: None,
            cv_min_ade: None,
        });
        figures.push((scene.id.clone(), min_ade));
    }
    let mut missing = entries[0].clone();
    missing.scene = "gone".into();
    missing.futures = "futures/gone.json".into();
    entries.push(missing);
    let index = ReportIndex {
        version: REPORT_VERSION,
        model: "joint".into(),
        loss: model::nn::loss::LossFormulation::Joint,
        config: model::ModelConfig::small(),
        task: "mp".into(),
        horizon: "8s".into(),
        command: "by hand".into(),
        scenes: entries,
    };
    std::fs::write(dir.join(INDEX_FILE), serde_json::to_vec(&index).unwrap()).unwrap();
    figures
}

#[tokio::test]
async fn a_report_lists_its_scenes_worst_first_and_serves_each_ones_futures_and_scene() {
    use clap::Parser;
    let dir = temp_dir("report");
    let figures = write_report(&dir);
    let config = ServerConfig::try_parse_from(["server", "--reports", dir.to_str().unwrap()]).unwrap();
    let state = server::load(&config).expect("the report loads");
    let rejected = state.rejected();
    assert_eq!(rejected.len(), 1, "{rejected:?}");
    assert!(rejected[0].reason.contains("scene gone: the file is missing"), "{rejected:?}");
    let router = server::router(state.clone(), Path::new("/nonexistent"));
    let s = serve_router(router, state, &Limits::default()).await;

    let index = json(format!("{}/api/reports", s.url)).await;
    let order: Vec<&str> = index["scenes"].as_array().unwrap().iter().map(|e| e["scene"].as_str().unwrap()).collect();
    let mut want = figures.clone();
    want.sort_by(|a, b| b.1.total_cmp(&a.1));
    assert_eq!(
        order,
        want.iter().map(|(id, _)| id.as_str()).collect::<Vec<_>>(),
        "worst first, the missing one left out"
    );
    for (id, min_ade) in &figures {
        let report = json(format!("{}/api/reports/{id}", s.url)).await;
        assert_eq!(report["metrics"]["minADE@8s"].as_f64(), Some(*min_ade));
        assert_eq!(report["futures"]["frame"]["heading"].as_f64(), Some(0.5));
    }
    // The report's own scene is served like the others; the embedded ones once.
    let scene = reqwest::Client::new()
        .get(format!("{}/api/scenes/only-in-the-report", s.url))
        .header("accept", SCENE_MEDIA_TYPE)
        .send()
        .await
        .unwrap();
    assert_eq!(scene.status(), 200);
    assert_eq!(Scene::from_binary(&scene.bytes().await.unwrap()).unwrap().id, "only-in-the-report");
    let health = json(format!("{}/api/health", s.url)).await;
    assert_eq!(health["report_scenes"], 3);
    assert_eq!(health["scenes"].as_u64().unwrap() as usize, SceneStore::load(&[]).len() + 1);
    let missing = reqwest::get(format!("{}/api/reports/nope", s.url)).await.unwrap();
    assert_eq!(missing.status(), 404);
    assert!(missing.text().await.unwrap().contains("the served report has no scene"));

    // Without --reports: a 404 that says how to serve one; a directory without an index is refused.
    let plain = start(Path::new("/nonexistent")).await;
    let none = reqwest::get(format!("{}/api/reports", plain.url)).await.unwrap();
    assert_eq!(none.status(), 404);
    assert!(none.text().await.unwrap().contains("--reports DIR"));
    let empty = temp_dir("report-empty");
    let config = ServerConfig::try_parse_from(["server", "--reports", empty.to_str().unwrap()]).unwrap();
    let err = server::load(&config).expect_err("no index").to_string();
    assert!(err.contains("cannot read index.json"), "{err}");
}

/// `--no-default-models` serves a directory's model under a default id (the release bundle's
/// f16 copies of the shipped models); without it, that id is a duplicate of the embedded model.
#[test]
fn without_the_default_models_a_directory_may_serve_their_ids() {
    use clap::Parser;
    let dir = temp_dir("models-replacing-defaults");
    let (weights, card) = model_files("joint", &tiny_config(), Precision::F16);
    write_model(&dir, "joint", &weights, &card);
    let config = |extra: &[&str]| {
        let mut args = vec!["server", "--models", dir.to_str().unwrap()];
        args.extend_from_slice(extra);
        ServerConfig::try_parse_from(args).unwrap()
    };

    let with_defaults = server::load(&config(&[])).unwrap();
    let joint = with_defaults.models.get("joint").expect("the embedded joint model");
    assert_eq!(joint.header.precision, Precision::F32, "the embedded model is served");
    assert!(with_defaults.models.get("marginal").is_some());
    let rejected = with_defaults.models.rejected();
    assert!(rejected.len() == 1 && rejected[0].reason.contains("duplicate model id"), "{rejected:?}");

    let without = server::load(&config(&["--no-default-models"])).unwrap();
    let joint = without.models.get("joint").expect("the directory's joint model");
    assert_eq!(joint.header.precision, Precision::F16);
    assert_eq!(without.models.len(), 1, "no embedded model is served");
    assert!(without.models.rejected().is_empty(), "{:?}", without.models.rejected());
}
