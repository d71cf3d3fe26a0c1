//! Serving an in-memory body the way caches and download managers expect: a strong `ETag` from
//! the content hash, `Cache-Control`, `304 Not Modified` on a matching `If-None-Match`, and single
//! byte ranges (`206 Partial Content`, `If-Range`).
//!
//! Range policy: one range per request (`bytes=a-b`, `bytes=a-`, `bytes=-n`). A malformed byte
//! range, one that starts past the end, or a request for several ranges (`bytes=0-1,5-6`) is
//! answered `416 Range Not Satisfiable` with `Content-Range: bytes */length`; a range in a unit
//! other than bytes is ignored (the whole body, 200), as is any range when `If-Range` does not
//! name the current `ETag` (a date in `If-Range` never matches: bodies have no modification time).

use crate::error::AppError;
use axum::body::{Body, Bytes};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

/// How long a client may reuse a body without asking again.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CachePolicy {
    /// The URL names the content (`?v=<sha256>`): cache it for a year, never revalidate.
    Immutable,
    /// The URL names a resource whose content may change on a restart: cache it, but revalidate
    /// (a cheap 304 while the `ETag` still matches).
    Revalidate,
}

impl CachePolicy {
    fn header(self) -> HeaderValue {
        HeaderValue::from_static(match self {
            CachePolicy::Immutable => "public, max-age=31536000, immutable",
            CachePolicy::Revalidate => "public, no-cache",
        })
    }
}

/// What describes one representation (its body is made only when it is sent).
pub struct Representation {
    /// The opaque tag, without quotes (a hex content hash, possibly with a suffix).
    pub etag: String,
    pub content_type: &'static str,
    pub cache: CachePolicy,
    /// Whether the representation was chosen by `Accept` (adds `Vary: accept`).
    pub vary_accept: bool,
}

/// What a `Range` header asks of a body of `len` bytes.
#[derive(Debug, PartialEq, Eq)]
pub enum RangeRequest {
    /// Serve the whole body.
    Whole,
    /// Serve bytes `start..=end`.
    Part { start: usize, end: usize },
    /// Refuse with 416.
    Unsatisfiable(String),
}

/// Parses a `Range` header value against a body of `len` bytes (see the module doc for the policy).
pub fn parse_range(value: &str, len: usize) -> RangeRequest {
    let Some((unit, set)) = value.trim().split_once('=') else {
        return RangeRequest::Unsatisfiable(format!("malformed range {value:?}"));
    };
    if !unit.trim().eq_ignore_ascii_case("bytes") {
        return RangeRequest::Whole;
    }
    let specs: Vec<&str> = set.split(',').map(str::trim).filter(|s| !s.is_empty()).collect();
    let spec = match specs.as_slice() {
        [one] => *one,
        [] => return RangeRequest::Unsatisfiable(format!("malformed range {value:?}")),
        _ => return RangeRequest::Unsatisfiable("multiple ranges are not supported: request one range".into()),
    };
    let number = |s: &str| -> Option<usize> {
        if s.is_empty() || !s.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        s.parse().ok()
    };
    let malformed = || RangeRequest::Unsatisfiable(format!("malformed range {value:?}"));
    let Some((first, last)) = spec.split_once('-') else { return malformed() };
    let (first, last) = (first.trim(), last.trim());
    if len == 0 {
        return RangeRequest::Unsatisfiable("the body is empty".into());
    }
    if first.is_empty() {
        return match number(last) {
            Some(0) => RangeRequest::Unsatisfiable("a suffix range of 0 bytes".into()),
            Some(n) => RangeRequest::Part { start: len.saturating_sub(n), end: len - 1 },
            None => malformed(),
        };
    }
    let Some(start) = number(first) else { return malformed() };
    let end = if last.is_empty() {
        len - 1
    } else {
        match number(last) {
            Some(end) if end >= start => end.min(len - 1),
            _ => return malformed(),
        }
    };
    if start >= len {
        return RangeRequest::Unsatisfiable(format!("range starts at byte {start}, the body has {len}"));
    }
    RangeRequest::Part { start, end }
}

/// Whether an `If-None-Match` value matches `etag` (weak comparison, `*` matches anything).
fn none_match(value: &str, etag: &str) -> bool {
    value.split(',').map(str::trim).any(|tag| {
        tag == "*"
            || tag.strip_prefix("W/").unwrap_or(tag).strip_prefix('"').and_then(|t| t.strip_suffix('"')) == Some(etag)
    })
}

/// Whether an `If-Range` value names exactly `etag` (strong comparison).
fn if_range_matches(value: &str, etag: &str) -> bool {
    value.trim().strip_prefix('"').and_then(|t| t.strip_suffix('"')) == Some(etag)
}

/// Answers a GET or HEAD for `rep` with the body `body()` makes, honouring `If-None-Match`,
/// `Range` and `If-Range` (a 304 never makes the body).
pub fn respond(request: &HeaderMap, rep: Representation, body: impl FnOnce() -> Bytes) -> Result<Response, AppError> {
    let etag = HeaderValue::from_str(&format!("\"{}\"", rep.etag)).map_err(|_| AppError::Internal)?;
    let mut common = HeaderMap::new();
    common.insert(header::ETAG, etag);
    common.insert(header::CACHE_CONTROL, rep.cache.header());
    if rep.vary_accept {
        common.insert(header::VARY, HeaderValue::from_static("accept"));
    }
    let text = |name| request.get(name).and_then(|v: &HeaderValue| v.to_str().ok());

    if text(header::IF_NONE_MATCH).is_some_and(|value| none_match(value, &rep.etag)) {
        return Ok((StatusCode::NOT_MODIFIED, common).into_response());
    }
    common.insert(header::CONTENT_TYPE, HeaderValue::from_static(rep.content_type));
    common.insert(header::ACCEPT_RANGES, HeaderValue::from_static("bytes"));

    let if_range_holds =
        request.get(header::IF_RANGE).is_none_or(|v| v.to_str().is_ok_and(|v| if_range_matches(v, &rep.etag)));
    let bytes = body();
    let range = match request.get(header::RANGE) {
        None => RangeRequest::Whole,
        Some(_) if !if_range_holds => RangeRequest::Whole,
        Some(value) => match value.to_str() {
            Ok(value) => parse_range(value, bytes.len()),
            Err(_) => RangeRequest::Unsatisfiable("the Range header is not ASCII".into()),
        },
    };
    match range {
        RangeRequest::Whole => Ok((StatusCode::OK, common, Body::from(bytes)).into_response()),
        RangeRequest::Part { start, end } => {
            let content_range = format!("bytes {start}-{end}/{}", bytes.len());
            common
                .insert(header::CONTENT_RANGE, HeaderValue::from_str(&content_range).map_err(|_| AppError::Internal)?);
            let part = bytes.slice(start..=end);
            Ok((StatusCode::PARTIAL_CONTENT, common, Body::from(part)).into_response())
        }
        RangeRequest::Unsatisfiable(reason) => Err(AppError::RangeNotSatisfiable { reason, length: bytes.len() }),
    }
}

#[cfg(test)]
mod tests {
    use super::RangeRequest::{Part, Unsatisfiable, Whole};
    use super::*;

    #[test]
    fn ranges_follow_the_documented_policy() {
        assert_eq!(parse_range("bytes=0-9", 100), Part { start: 0, end: 9 });
        assert_eq!(parse_range("bytes=90-", 100), Part { start: 90, end: 99 });
        assert_eq!(parse_range("bytes=-10", 100), Part { start: 90, end: 99 });
        assert_eq!(parse_range("bytes=-1000", 100), Part { start: 0, end: 99 });
        assert_eq!(parse_range("bytes=50-1000", 100), Part { start: 50, end: 99 });
        assert_eq!(parse_range("BYTES = 1-1", 100), Part { start: 1, end: 1 });
        assert_eq!(parse_range("items=0-1", 100), Whole);
        for bad in [
            "bytes=100-",
            "bytes=100-200",
            "bytes=5-4",
            "bytes=-0",
            "bytes=abc",
            "bytes=1-x",
            "bytes=",
            "bytes=--1",
            "bytes=+1-2",
            "bytes=0-1,5-6",
            "bytes=99999999999999999999999-",
            "garbage",
        ] {
            assert!(matches!(parse_range(bad, 100), Unsatisfiable(_)), "{bad}: {:?}", parse_range(bad, 100));
        }
        assert!(matches!(parse_range("bytes=0-0", 0), Unsatisfiable(_)));
    }

    #[test]
    fn if_none_match_uses_weak_comparison() {
        assert!(none_match("\"abc\"", "abc"));
        assert!(none_match("W/\"abc\"", "abc"));
        assert!(none_match("\"x\", \"abc\"", "abc"));
        assert!(none_match("*", "abc"));
        assert!(!none_match("\"abcd\"", "abc"));
        assert!(!none_match("abc", "abc"));
        assert!(if_range_matches("\"abc\"", "abc"));
        assert!(!if_range_matches("W/\"abc\"", "abc"));
        assert!(!if_range_matches("Wed, 21 Oct 2015 07:28:00 GMT", "abc"));
    }
}
