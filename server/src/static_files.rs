//! [`StaticFiles`]: the built app (`--static DIR`), with `index.html` for paths that name no
//! file so that the app's own routes and share links load it.
//!
//! No request reaches a file outside the directory. The request path is normalised here, before
//! the file system sees it: every segment is percent-decoded once (strictly: a bad escape is a
//! 400) and refused when it is not one plain file name — `.` and `..` and any segment starting
//! with a dot (hidden files), segments containing `/`, `\`, `:`, `%` (double encoding), NUL or
//! control characters, or invalid UTF-8. The surviving segments are joined below the root, the
//! result is canonicalised (symbolic links resolved) and served only when it is a regular file
//! below the canonical root: a link that leads out is a 403, a FIFO or device a 404.

use crate::error::AppError;
use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use std::path::{Component, Path, PathBuf};
use std::sync::Arc;
use tower::ServiceExt;
use tower_http::services::ServeFile;

/// Most path segments a static request may have.
const MAX_SEGMENTS: usize = 32;
/// Longest segment (a file name) a static request may have.
const MAX_SEGMENT_BYTES: usize = 255;

/// The built app, or why it cannot be served.
#[derive(Debug)]
pub enum StaticFiles {
    Ready { root: PathBuf, index: PathBuf },
    NotBuilt(String),
}

impl StaticFiles {
    /// Resolves `dir` (symbolic links included) once, at start-up.
    pub fn new(dir: &Path) -> StaticFiles {
        let not_built = || {
            StaticFiles::NotBuilt(format!(
                "{} has no index.html; build it with `trunk build` (see README.md)",
                dir.display()
            ))
        };
        let Ok(root) = std::fs::canonicalize(dir) else { return not_built() };
        match std::fs::canonicalize(root.join("index.html")) {
            Ok(index) if index.starts_with(&root) && index.is_file() => StaticFiles::Ready { root, index },
            _ => not_built(),
        }
    }
}

/// The path's segments, decoded and checked; an error names the first bad one.
pub fn normalise(raw_path: &str) -> Result<Vec<String>, AppError> {
    let mut segments = Vec::new();
    for raw in raw_path.split('/').filter(|s| !s.is_empty()) {
        let bytes = percent_decode(raw).ok_or_else(|| AppError::BadPath("invalid percent-encoding".into()))?;
        let segment = String::from_utf8(bytes).map_err(|_| AppError::BadPath("not UTF-8".into()))?;
        if segment.starts_with('.') {
            return Err(AppError::BadPath("segments starting with '.' are not served".into()));
        }
        if let Some(c) = segment.chars().find(|&c| matches!(c, '/' | '\\' | ':' | '%') || c.is_control()) {
            return Err(AppError::BadPath(format!("a segment contains {c:?}")));
        }
        if segment.len() > MAX_SEGMENT_BYTES {
            return Err(AppError::BadPath("a segment is too long".into()));
        }
        // Belt and braces: exactly one plain file-name component on this platform.
        let mut components = Path::new(&segment).components();
        if !matches!((components.next(), components.next()), (Some(Component::Normal(_)), None)) {
            return Err(AppError::BadPath("a segment is not a plain file name".into()));
        }
        segments.push(segment);
        if segments.len() > MAX_SEGMENTS {
            return Err(AppError::BadPath("too many segments".into()));
        }
    }
    Ok(segments)
}

/// Strict percent-decoding: `None` on a `%` not followed by two hex digits.
fn percent_decode(s: &str) -> Option<Vec<u8>> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = |b: u8| (b as char).to_digit(16);
            let hi = hex(*bytes.get(i + 1)?)?;
            let lo = hex(*bytes.get(i + 2)?)?;
            out.push((hi * 16 + lo) as u8);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    Some(out)
}

/// What a checked path resolves to.
enum Resolved {
    File(PathBuf),
    Index,
}

async fn resolve(root: &Path, segments: &[String], shown: &str) -> Result<Resolved, AppError> {
    if segments.is_empty() {
        return Ok(Resolved::Index);
    }
    let mut path = root.to_path_buf();
    path.extend(segments);
    let Ok(real) = tokio::fs::canonicalize(&path).await else { return Ok(Resolved::Index) };
    if !real.starts_with(root) {
        return Err(AppError::OutsideRoot(shown.to_string()));
    }
    let Ok(meta) = tokio::fs::metadata(&real).await else { return Ok(Resolved::Index) };
    if meta.is_dir() {
        return match tokio::fs::canonicalize(real.join("index.html")).await {
            Ok(index) if !index.starts_with(root) => Err(AppError::OutsideRoot(shown.to_string())),
            Ok(index) if index.is_file() => Ok(Resolved::File(index)),
            _ => Ok(Resolved::Index),
        };
    }
    if !meta.is_file() {
        return Err(AppError::FileNotFound(shown.to_string()));
    }
    Ok(Resolved::File(real))
}

/// Any path outside `/api`: a file of the app, or `index.html`.
pub async fn static_get(State(files): State<Arc<StaticFiles>>, request: Request) -> Result<Response, AppError> {
    let shown = request.uri().path().to_string();
    // `/api/` itself (the nested API router matches only below it) and anything under it.
    if shown == "/api" || shown.starts_with("/api/") {
        return Err(AppError::RouteNotFound(shown));
    }
    let (root, index) = match files.as_ref() {
        StaticFiles::Ready { root, index } => (root, index),
        StaticFiles::NotBuilt(message) => return Err(AppError::AppNotBuilt(message.clone())),
    };
    let segments = normalise(&shown)?;
    let (file, is_index) = match resolve(root, &segments, &shown).await? {
        Resolved::File(file) => {
            let is_index = file == *index;
            (file, is_index)
        }
        Resolved::Index => (index.clone(), true),
    };
    // A release bundle (scripts/build-release.sh) has `name.br` and `name.gz` beside each
    // asset: they are sent as they are to a client that accepts them, the plain file otherwise.
    // The gzip layer leaves encoded bodies alone. A development build has no such files and is
    // compressed on the fly by that layer (which then says `Vary` itself).
    let precompressed = has_precompressed(&file).await;
    let serve = ServeFile::new(&file).precompressed_br().precompressed_gzip();
    let mut response = match serve.oneshot(request).await {
        Ok(response) => response.map(Body::new),
        Err(never) => match never {},
    };
    if precompressed {
        response.headers_mut().insert(header::VARY, HeaderValue::from_static("accept-encoding"));
    }
    let name = file.file_name().and_then(|n| n.to_str()).unwrap_or_default();
    let cache = if is_index || !has_content_hash(name) {
        // The entry point changes with every build, and so may any file whose name carries no
        // content hash (the inference worker's script, which Trunk copies under its own name):
        // the browser revalidates them (304 when unchanged).
        "no-cache"
    } else {
        // Trunk's content-hashed names: a new build has new names, so a name's bytes never change.
        "public, max-age=31536000, immutable"
    };
    response.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static(cache));
    Ok(response.into_response())
}

/// Whether a release build put a compressed copy (`.br` or `.gz`) beside `file`.
async fn has_precompressed(file: &Path) -> bool {
    let mut found = false;
    for suffix in ["br", "gz"] {
        let mut name = file.as_os_str().to_owned();
        name.push(".");
        name.push(suffix);
        found |= tokio::fs::try_exists(&name).await.unwrap_or(false);
    }
    found
}

/// Whether a file name carries Trunk's content hash: a `-` and 16 hex digits before the first
/// `.` of its extension (`app-1a2b3c4d5e6f7a8b_bg.wasm`, `style-1a2b3c4d5e6f7a8b.css`).
fn has_content_hash(name: &str) -> bool {
    let stem = name.split('.').next().unwrap_or_default();
    let stem = stem.strip_suffix("_bg").unwrap_or(stem);
    stem.rsplit_once('-').is_some_and(|(_, hash)| hash.len() == 16 && hash.bytes().all(|b| b.is_ascii_hexdigit()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_trunk_hashed_names_count_as_content_addressed() {
        for hashed in ["app-bf11ff2b9ad27084_bg.wasm", "app-bf11ff2b9ad27084.js", "style-4929eff55c2d2761.css"] {
            assert!(has_content_hash(hashed), "{hashed}");
        }
        for plain in
            ["index.html", "inference_worker.js", "inference_worker.js.br", "app-123.js", "app-bf11ff2b9ad2708g.js"]
        {
            assert!(!has_content_hash(plain), "{plain}");
        }
    }

    #[test]
    fn plain_paths_normalise_to_their_segments() {
        assert_eq!(normalise("/").unwrap(), Vec::<String>::new());
        assert_eq!(normalise("//a//b/").unwrap(), ["a", "b"]);
        assert_eq!(normalise("/scene/synthetic%20merge").unwrap(), ["scene", "synthetic merge"]);
        assert_eq!(normalise("/app-1a2b.wasm").unwrap(), ["app-1a2b.wasm"]);
    }

    #[test]
    fn traversal_and_odd_segments_are_refused() {
        for bad in [
            "/..", "/.", "/a/../b", "/%2e%2e", "/.%2E", "/..%2f", "/a%5cb", "/%00", "/a%0a", "/%252e", "/%zz", "/%4",
            "/%c0%ae", "/.env", "/c:", "/a%3ab",
        ] {
            assert!(matches!(normalise(bad), Err(AppError::BadPath(_))), "{bad}: {:?}", normalise(bad));
        }
    }
}
