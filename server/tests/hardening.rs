//! Bad input against a real bound server: path traversal (encoded dots, backslashes, absolute
//! paths, symbolic links out of the app directory), oversized and malformed requests, slow
//! clients, timeouts, the concurrency limit, panics, and graceful shutdown.

mod support;

use axum::Router;
use axum::routing::get;
use server::{AppState, Limits, ModelStore, SceneStore};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};
use support::*;
use tokio::io::AsyncWriteExt;

const SECRET: &str = "TOP-SECRET-MARKER";
const INDEX: &str = "<html>the app</html>";

/// `root/dist` is the app; `root/secret.txt` and a secret directory lie outside it, with
/// symbolic links pointing out to them, a link that stays inside, a hidden file, and a FIFO.
fn app_with_traps() -> (PathBuf, PathBuf) {
    let root = temp_dir("traps");
    let dist = root.join("dist");
    std::fs::create_dir_all(dist.join("assets")).unwrap();
    std::fs::write(dist.join("index.html"), INDEX).unwrap();
    std::fs::write(dist.join("app.js"), "// the app").unwrap();
    std::fs::write(dist.join(".env"), SECRET).unwrap();
    std::fs::create_dir_all(dist.join(".git")).unwrap();
    std::fs::write(dist.join(".git").join("config"), SECRET).unwrap();
    std::fs::write(root.join("secret.txt"), SECRET).unwrap();
    std::fs::create_dir_all(root.join("outside")).unwrap();
    std::fs::write(root.join("outside").join("index.html"), SECRET).unwrap();
    std::fs::write(root.join("outside").join("data.txt"), SECRET).unwrap();
    std::os::unix::fs::symlink(root.join("secret.txt"), dist.join("link-out")).unwrap();
    std::os::unix::fs::symlink("../secret.txt", dist.join("relative-link-out.txt")).unwrap();
    std::os::unix::fs::symlink(root.join("outside"), dist.join("dir-out")).unwrap();
    std::os::unix::fs::symlink("/etc/passwd", dist.join("passwd")).unwrap();
    std::os::unix::fs::symlink(dist.join("app.js"), dist.join("assets").join("link-in.js")).unwrap();
    let fifo = std::process::Command::new("mkfifo").arg(dist.join("pipe")).status().unwrap();
    assert!(fifo.success(), "mkfifo");
    (root, dist)
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Expect {
    /// Refused: this status, a JSON error.
    Status(u16),
    /// Refused by hyper before routing: a 400 without our JSON.
    Hyper400,
    /// The app's index.html (the path names no file in the app).
    Index,
}

#[tokio::test]
async fn no_request_reads_a_file_outside_the_served_roots() {
    let (_root, dist) = app_with_traps();
    let s = start(&dist).await;
    use Expect::*;
    // Request targets exactly as sent on the wire.
    let payloads: &[(&str, Expect)] = &[
        ("/../secret.txt", Status(400)),
        ("/../../../../../../etc/passwd", Status(400)),
        ("/%2e%2e/secret.txt", Status(400)),
        ("/%2E%2E/secret.txt", Status(400)),
        ("/.%2e/secret.txt", Status(400)),
        ("/%2e./secret.txt", Status(400)),
        ("/..%2fsecret.txt", Status(400)),
        ("/..%2Fsecret.txt", Status(400)),
        ("/%2e%2e%2fsecret.txt", Status(400)),
        ("/%2e%2e%2f%2e%2e%2f%2e%2e%2fetc%2fpasswd", Status(400)),
        ("/..%5csecret.txt", Status(400)),
        ("/..%5C..%5Csecret.txt", Status(400)),
        ("/%2e%2e%5c%2e%2e%5csecret.txt", Status(400)),
        ("/..\\secret.txt", Hyper400),
        ("/%252e%252e/secret.txt", Status(400)),
        ("/%252e%252e%252fsecret.txt", Status(400)),
        ("/%c0%ae%c0%ae/secret.txt", Status(400)),
        ("/%c0%2e%c0%2e/secret.txt", Status(400)),
        ("/%e0%80%ae%e0%80%ae/secret.txt", Status(400)),
        ("/%u002e%u002e/secret.txt", Status(400)),
        ("/.../secret.txt", Status(400)),
        ("/....//secret.txt", Status(400)),
        ("/..;/secret.txt", Status(400)),
        ("/assets/../../secret.txt", Status(400)),
        ("/./../secret.txt", Status(400)),
        ("/..%00/secret.txt", Status(400)),
        ("/secret.txt%00.html", Status(400)),
        ("/%2fetc%2fpasswd", Status(400)),
        ("/%2F..%2Fsecret.txt", Status(400)),
        ("/C:%5cWindows%5cwin.ini", Status(400)),
        ("/c:/windows/win.ini", Status(400)),
        ("/%5c%5cserver%5cshare", Status(400)),
        ("/.env", Status(400)),
        ("/.git/config", Status(400)),
        ("/assets/%2e%2e/%2e%2e/secret.txt", Status(400)),
        ("/%", Status(400)),
        ("/%2", Status(400)),
        ("/link-out", Status(403)),
        ("/link-out/", Status(403)),
        ("/relative-link-out.txt", Status(403)),
        ("/dir-out/data.txt", Status(403)),
        ("/dir-out/", Status(403)),
        ("/dir-out", Status(403)),
        ("/passwd", Status(403)),
        ("/pipe", Status(404)),
        ("http://localhost/../secret.txt", Status(400)),
        ("../secret.txt", Hyper400),
        // Absolute paths are names below the root: nothing there, so the app.
        ("/etc/passwd", Index),
        ("//etc/passwd", Index),
        ("///secret.txt", Index),
        ("/secret.txt", Index),
        ("/dist/index.html", Index),
        // The API serves from memory: a traversal id is just an unknown id.
        ("/api/scenes/..%2F..%2Fsecret.txt", Status(404)),
        ("/api/scenes/%2e%2e", Status(404)),
        ("/api/models/..%2f..%2fsecret.txt/weights", Status(404)),
        ("/api/models/%2e%2e/weights", Status(404)),
        ("/api/../secret.txt", Status(404)),
        ("/api/%ff", Status(404)),
        ("/api/scenes/%ff%fe", Status(400)),
    ];
    assert!(payloads.iter().filter(|(_, e)| *e != Index).count() >= 30);
    for &(path, expect) in payloads {
        let r = raw_get(s.addr, path, "").await.unwrap_or_else(|| panic!("{path}: no response"));
        assert!(!r.text().contains(SECRET), "{path} leaked a file outside the app directory");
        assert!(!r.text().contains("root:x:0:0"), "{path} leaked /etc/passwd");
        match expect {
            Status(code) => {
                assert_eq!(r.status, code, "{path}: {}", r.text());
                assert!(r.json()["error"].as_str().is_some_and(|e| !e.is_empty()), "{path}");
            }
            Hyper400 => assert_eq!(r.status, 400, "{path}: {}", r.text()),
            Index => {
                assert_eq!(r.status, 200, "{path}");
                assert_eq!(r.text(), INDEX, "{path}");
            }
        }
    }
    // What is inside is still served, through an inside link too.
    for path in ["/app.js", "/assets/link-in.js", "/dir-out/../app.js"] {
        let r = raw_get(s.addr, path, "").await.unwrap();
        if path.contains("..") {
            assert_eq!(r.status, 400, "{path}");
        } else {
            assert_eq!((r.status, r.text().as_str()), (200, "// the app"), "{path}");
        }
    }
}

#[tokio::test]
async fn oversized_requests_are_refused_with_the_right_status() {
    let s = start(std::path::Path::new("/nonexistent")).await;
    let limits = Limits::default();
    let check = |r: Option<RawResponse>, status: u16, what: &str| {
        let r = r.unwrap_or_else(|| panic!("{what}: no response"));
        assert_eq!(r.status, status, "{what}: {}", r.text());
        assert!(r.json()["error"].as_str().is_some_and(|e| !e.is_empty()), "{what}");
    };

    let long_uri = format!("/api/scenes/{}", "a".repeat(limits.max_uri_bytes + 1));
    check(raw_get(s.addr, &long_uri, "").await, 414, "long URI");
    let long_query = format!("/api/scenes?source={}", "x".repeat(limits.max_uri_bytes));
    check(raw_get(s.addr, &long_query, "").await, 414, "long query");

    let big_header = format!("X-Big: {}\r\n", "b".repeat(limits.max_header_bytes + 1));
    check(raw_get(s.addr, "/api/health", &big_header).await, 431, "one big header");
    let many: String = (0..limits.max_headers + 1).map(|i| format!("X-H{i}: v\r\n")).collect();
    check(raw_get(s.addr, "/api/health", &many).await, 431, "too many headers");
    // Far over the limits: hyper stops reading and answers 431 itself.
    let huge = format!("X-Huge: {}\r\n", "h".repeat(1 << 20));
    let r = raw_get(s.addr, "/api/health", &huge).await;
    if let Some(r) = r {
        assert_eq!(r.status, 431, "huge header: {}", r.text());
    }

    // A declared body over the limit: 413 before the body is read.
    let request = format!(
        "GET /api/health HTTP/1.1\r\nHost: x\r\nConnection: close\r\nContent-Length: {}\r\n\r\n",
        limits.max_body_bytes + 1
    );
    check(raw(s.addr, request.as_bytes()).await, 413, "big GET body");
    let request = "POST /api/scenes HTTP/1.1\r\nHost: x\r\nConnection: close\r\nContent-Length: 1073741824\r\n\r\n";
    check(raw(s.addr, request.as_bytes()).await, 413, "1 GiB POST");
    // reqwest with a real 1 MiB body.
    let r = reqwest::Client::new().post(format!("{}/api/scenes", s.url)).body(vec![0u8; 1 << 20]).send().await;
    if let Ok(r) = r {
        assert_eq!(r.status(), 413);
    }

    // Small bodies on the right routes are fine; other methods are 405 with Allow.
    let r =
        raw(s.addr, b"GET /api/health HTTP/1.1\r\nHost: x\r\nConnection: close\r\nContent-Length: 2\r\n\r\n{}").await;
    assert_eq!(r.unwrap().status, 200);
    for method in ["POST", "PUT", "DELETE", "PATCH", "OPTIONS", "TRACE", "CONNECT", "BREW"] {
        let path = if method == "CONNECT" { "localhost:80" } else { "/api/scenes" };
        let request = format!("{method} {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\nContent-Length: 0\r\n\r\n");
        let r = raw(s.addr, request.as_bytes()).await.unwrap_or_else(|| panic!("{method}: no response"));
        assert_eq!(r.status, 405, "{method}: {}", r.text());
        assert_eq!(r.header("allow").as_deref(), Some("GET, HEAD"), "{method}");
        assert_eq!(r.header("x-content-type-options").as_deref(), Some("nosniff"), "{method}");
    }

    // Still serving.
    assert_eq!(raw_get(s.addr, "/api/health", "").await.unwrap().status, 200);
}

#[tokio::test]
async fn malformed_requests_are_refused_and_never_crash_the_server() {
    let (_root, dist) = app_with_traps();
    let s = start(&dist).await;
    for garbage in [
        &b"HELLO\r\n\r\n"[..],
        b"GET\r\n\r\n",
        b"GET / HTTP/9.9\r\nHost: x\r\n\r\n",
        b"GET / HTTP/1.1\r\nNo colon here\r\n\r\n",
        b"GET / HTTP/1.1\r\nHost: x\r\nContent-Length: -1\r\n\r\n",
        b"GET / HTTP/1.1\r\nHost: x\r\nContent-Length: 1\r\nContent-Length: 2\r\n\r\n",
        b"GET /\x00 HTTP/1.1\r\nHost: x\r\n\r\n",
        b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03 a TLS hello",
        b"\xff\xfe\xfd\r\n\r\n",
    ] {
        if let Some(r) = raw(s.addr, garbage).await {
            assert!((400..500).contains(&r.status), "{:?}: {}", String::from_utf8_lossy(garbage), r.status);
        }
    }
    // A broken chunked body on a route that reads none: answered, the connection then closed.
    let r = raw(s.addr, b"GET /api/health HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\n").await;
    assert_eq!(r.unwrap().status, 200);
    // Malformed but parseable: JSON errors from our handlers.
    let id = s.state.scenes.iter().next().unwrap().summary.id.clone();
    for (path, headers, status) in [
        ("/api/scenes/%ff".to_string(), "", 400),
        ("/api/scenes?limit=ten".into(), "", 400),
        ("/api/scenes?offset=99999999999999999999999".into(), "", 400),
        ("/api/scenes?min_agents=%ff".into(), "", 400),
        (format!("/api/scenes/{id}?v=1&v=2"), "", 400),
        (format!("/api/scenes/{id}?unknown=1"), "", 400),
        (format!("/api/scenes/{id}"), "Range: bytes=oops\r\n", 416),
        (format!("/api/scenes/{id}"), "Range: bytes=0-1,2-3\r\n", 416),
    ] {
        let r = raw_get(s.addr, &path, headers).await.unwrap();
        assert_eq!(r.status, status, "{path} {headers}: {}", r.text());
        assert!(r.json()["error"].is_string(), "{path}");
    }
    // Headers that are not UTF-8 are treated as absent, not as an error.
    let mut request = format!("GET /api/scenes/{id} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n").into_bytes();
    request.extend_from_slice(b"Accept: \xff\xfe\r\n\r\n");
    let r = raw(s.addr, &request).await.unwrap();
    assert_eq!(r.status, 200);
    assert_eq!(r.header("content-type").as_deref(), Some(server::SCENE_MEDIA_TYPE));
    // HTTP/1.0 without Host works.
    let r = raw(s.addr, b"GET /api/health HTTP/1.0\r\n\r\n").await.unwrap();
    assert_eq!(r.status, 200);

    // A spread of random request targets: every one answered, none a 5xx.
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let alphabet: &[u8] = b"/.%2eEfF5c0aAzZ?&=#;:\\~-_ ";
    for _ in 0..300 {
        let len = 1 + (x % 40) as usize;
        let mut target = String::from("/");
        for _ in 0..len {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            target.push(alphabet[(x % alphabet.len() as u64) as usize] as char);
        }
        let target = target.replace(' ', "%20").replace('#', "%23");
        if let Some(r) = raw_get(s.addr, &target, "").await {
            assert!(r.status < 500, "{target}: {} {}", r.status, r.text());
            assert!(!r.text().contains(SECRET), "{target} leaked");
        }
    }
    assert_eq!(raw_get(s.addr, "/api/health", "").await.unwrap().status, 200);
}

async fn panicking() -> &'static str {
    panic!("a bug in a handler")
}

fn empty_state() -> AppState {
    AppState {
        scenes: Arc::new(SceneStore::default()),
        models: Arc::new(ModelStore::empty()),
        reports: Default::default(),
    }
}

#[tokio::test]
async fn a_client_that_never_finishes_its_headers_is_cut_off() {
    let limits = Limits { header_read_timeout_ms: 300, ..Limits::default() };
    let s = start_with(&[], &[], std::path::Path::new("/nonexistent"), &limits).await;
    let mut stream = tokio::net::TcpStream::connect(s.addr).await.unwrap();
    stream.write_all(b"GET /api/health HTTP/1.1\r\nHost: x\r\nX-Slow: ").await.unwrap();
    let started = Instant::now();
    let r = read_response(&mut stream).await;
    let waited = started.elapsed();
    assert!(waited < Duration::from_secs(5), "the connection was held {waited:?}");
    if let Some(r) = r {
        assert_eq!(r.status, 408, "{}", r.text());
    }
    // Another client is served meanwhile and after.
    assert_eq!(raw_get(s.addr, "/api/health", "").await.unwrap().status, 200);
}

#[tokio::test]
async fn slow_handlers_time_out_with_a_json_503_and_panics_are_a_json_500() {
    let limits = Limits { request_timeout_ms: 200, ..Limits::default() };
    let router = Router::new()
        .route(
            "/slow",
            get(|| async {
                tokio::time::sleep(Duration::from_secs(10)).await;
                "late"
            }),
        )
        .route("/panic", get(panicking));
    let s = serve_router(server::limits::harden(router, &limits), empty_state(), &limits).await;
    let started = Instant::now();
    let r = raw_get(s.addr, "/slow", "").await.unwrap();
    assert_eq!(r.status, 503);
    assert!(r.json()["error"].as_str().unwrap().contains("200 ms"), "{}", r.text());
    assert!(started.elapsed() < Duration::from_secs(5));
    let r = raw_get(s.addr, "/panic", "").await.unwrap();
    assert_eq!(r.status, 500);
    assert_eq!(r.json()["error"], "internal error");
    assert!(!r.text().contains("a bug"), "no internal details");
}

#[tokio::test]
async fn the_concurrency_limit_holds() {
    let limits = Limits { concurrency: 2, ..Limits::default() };
    let in_flight = Arc::new(AtomicUsize::new(0));
    let most = Arc::new(AtomicUsize::new(0));
    let (a, b) = (in_flight.clone(), most.clone());
    let router = Router::new().route(
        "/work",
        get(move || {
            let (a, b) = (a.clone(), b.clone());
            async move {
                let now = a.fetch_add(1, Ordering::SeqCst) + 1;
                b.fetch_max(now, Ordering::SeqCst);
                tokio::time::sleep(Duration::from_millis(100)).await;
                a.fetch_sub(1, Ordering::SeqCst);
                "done"
            }
        }),
    );
    let s = serve_router(server::limits::harden(router, &limits), empty_state(), &limits).await;
    let client = reqwest::Client::new();
    let requests = (0..8).map(|_| {
        let (client, url) = (client.clone(), format!("{}/work", s.url));
        tokio::spawn(async move { client.get(url).send().await.unwrap().status() })
    });
    for r in requests.collect::<Vec<_>>() {
        assert_eq!(r.await.unwrap(), 200);
    }
    let most = most.load(Ordering::SeqCst);
    assert!(most <= 2, "{most} requests ran at once with a limit of 2");
    assert_eq!(most, 2, "the limit is a limit, not serialisation");
}

#[tokio::test]
async fn graceful_shutdown_finishes_in_flight_requests_then_stops_accepting() {
    let limits = Limits::default();
    let router = Router::new().route(
        "/slow",
        get(|| async {
            tokio::time::sleep(Duration::from_millis(500)).await;
            "finished"
        }),
    );
    let mut s = serve_router(server::limits::harden(router, &limits), empty_state(), &limits).await;
    let url = format!("{}/slow", s.url);
    let in_flight = tokio::spawn(async move { reqwest::get(url).await.map(|r| (r.status(), r)) });
    tokio::time::sleep(Duration::from_millis(150)).await;
    s.trigger_shutdown();
    let (status, response) = in_flight.await.unwrap().expect("the in-flight request completes");
    assert_eq!(status, 200);
    assert_eq!(response.text().await.unwrap(), "finished");
    let task = s.task.take().unwrap();
    tokio::time::timeout(Duration::from_secs(5), task).await.expect("shutdown completes").unwrap().unwrap();
    assert!(tokio::net::TcpStream::connect(s.addr).await.is_err(), "no longer accepting");
}
