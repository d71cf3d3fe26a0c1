//! The middleware around every route ([`harden`]): request logs, a panic net, size limits, a
//! timeout, a concurrency limit, compression, and response headers that hold for every body.

use crate::config::Limits;
use crate::error::AppError;
use axum::Router;
use axum::error_handling::HandleErrorLayer;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, Method, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use scene::listing::{SCENE_MEDIA_TYPE, WEIGHTS_MEDIA_TYPE};
use std::any::Any;
use tower::ServiceBuilder;
use tower::limit::GlobalConcurrencyLimitLayer;
use tower::timeout::TimeoutLayer;
use tower_http::LatencyUnit;
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::compression::CompressionLayer;
use tower_http::compression::predicate::{DefaultPredicate, NotForContentType, Predicate};
use tower_http::set_header::SetResponseHeaderLayer;
use tower_http::trace::{DefaultMakeSpan, DefaultOnFailure, DefaultOnResponse, TraceLayer};
use tracing::Level;

/// Wraps `router` in the whole stack, outermost first: the request log (method, URI, status,
/// latency), `X-Content-Type-Options: nosniff` on every response, the panic net (500 JSON), the
/// request guard (URI, header and body sizes; methods), the timeout (503 JSON), the concurrency
/// limit, weak ETags for compressed bodies, and gzip of text, JSON and wasm — not of the binary
/// scenes (already deflated: gzip saves 0–0.3 %) nor of weights (gzip saves ~12 % at ~80× the
/// CPU of sending them, and would drop range requests; README.md has the measurements).
pub fn harden(router: Router, limits: &Limits) -> Router {
    let compress_when = DefaultPredicate::new()
        .and(NotForContentType::const_new(SCENE_MEDIA_TYPE))
        .and(NotForContentType::const_new(WEIGHTS_MEDIA_TYPE));
    let timeout = limits.request_timeout();
    // `Router::layer` wraps the routes: the last call is the outermost layer.
    router
        .layer(CompressionLayer::new().gzip(true).compress_when(compress_when))
        .layer(middleware::map_response(weaken_etag_if_encoded))
        .layer(GlobalConcurrencyLimitLayer::new(limits.concurrency.max(1)))
        .layer(
            ServiceBuilder::new()
                .layer(HandleErrorLayer::new(move |error: tower::BoxError| async move {
                    if error.is::<tower::timeout::error::Elapsed>() {
                        AppError::Timeout(timeout.as_millis())
                    } else {
                        tracing::error!(%error, "middleware error");
                        AppError::Internal
                    }
                }))
                .layer(TimeoutLayer::new(timeout)),
        )
        .layer(middleware::from_fn_with_state(limits.clone(), guard))
        .layer(CatchPanicLayer::custom(panic_response))
        .layer(SetResponseHeaderLayer::if_not_present(
            header::X_CONTENT_TYPE_OPTIONS,
            HeaderValue::from_static("nosniff"),
        ))
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(DefaultMakeSpan::new().level(Level::INFO))
                .on_response(DefaultOnResponse::new().level(Level::INFO).latency_unit(LatencyUnit::Micros))
                .on_failure(DefaultOnFailure::new().level(Level::WARN).latency_unit(LatencyUnit::Micros)),
        )
}

fn panic_response(panic: Box<dyn Any + Send + 'static>) -> Response {
    let message = panic
        .downcast_ref::<String>()
        .map(String::as_str)
        .or_else(|| panic.downcast_ref::<&str>().copied())
        .unwrap_or("(no message)");
    tracing::error!(panic = message, "a handler panicked");
    AppError::Internal.into_response()
}

/// Refuses, before any handler runs, what no route accepts: an over-long URI (414), too many or
/// too large headers (431), a declared body over the limit (413), a method other than GET and
/// HEAD (405).
async fn guard(State(limits): State<Limits>, request: Request, next: Next) -> Result<Response, AppError> {
    let uri_len = request.uri().path_and_query().map_or(0, |p| p.as_str().len());
    if uri_len > limits.max_uri_bytes {
        return Err(AppError::UriTooLong(uri_len, limits.max_uri_bytes));
    }
    let headers = request.headers();
    if headers.len() > limits.max_headers {
        return Err(AppError::HeadersTooLarge(format!("{} headers, at most {}", headers.len(), limits.max_headers)));
    }
    let header_bytes: usize = headers.iter().map(|(k, v)| k.as_str().len() + v.len()).sum();
    if header_bytes > limits.max_header_bytes {
        return Err(AppError::HeadersTooLarge(format!(
            "{header_bytes} bytes of headers, at most {}",
            limits.max_header_bytes
        )));
    }
    if let Some(length) = headers.get(header::CONTENT_LENGTH) {
        let length = length.to_str().ok().and_then(|v| v.parse::<u64>().ok()).unwrap_or(u64::MAX);
        if length > limits.max_body_bytes as u64 {
            return Err(AppError::BodyTooLarge(length, limits.max_body_bytes));
        }
    }
    if request.method() != Method::GET && request.method() != Method::HEAD {
        return Err(AppError::MethodNotAllowed(request.method().to_string()));
    }
    Ok(next.run(request).await)
}

/// A compressed body is another representation: its `ETag` becomes weak, so that `If-None-Match`
/// still matches (weak comparison) and `If-Range` never does (strong comparison).
async fn weaken_etag_if_encoded(mut response: Response) -> Response {
    let weak = match response.headers().get(header::ETAG).and_then(|v| v.to_str().ok()) {
        Some(etag) if !etag.starts_with("W/") && response.headers().contains_key(header::CONTENT_ENCODING) => {
            HeaderValue::from_str(&format!("W/{etag}")).ok()
        }
        _ => None,
    };
    if let Some(weak) = weak {
        response.headers_mut().insert(header::ETAG, weak);
    }
    response
}
