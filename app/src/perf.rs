//! Named spans on the page's performance timeline (`performance.measure`, the User Timing API):
//! where a round's time goes (features, forward pass, read-back, the redraw of each panel).
//! DevTools shows them in its Performance panel; the app benchmark
//! (`tests/examples/bench_app.rs`) reads and sums them per drag.
//!
//! Off unless the page's address has `?perf=1`: the browser keeps every measure until the page
//! clears it, and a drag makes several a frame. Spans are named `st:<part>` so that they never
//! collide with another page's entries.

use std::sync::OnceLock;

/// A span from its creation to its drop (nothing when spans are off).
pub struct Span {
    name: Option<&'static str>,
}

fn performance() -> Option<web_sys::Performance> {
    web_sys::window().and_then(|w| w.performance())
}

/// `performance.now()` on the page (0 without a window).
pub fn now_ms() -> f64 {
    performance().map_or(0.0, |p| p.now())
}

/// Whether the page was opened with `?perf=1` (read once).
pub fn enabled() -> bool {
    static ENABLED: OnceLock<bool> = OnceLock::new();
    *ENABLED.get_or_init(|| {
        let search = web_sys::window().and_then(|w| w.location().search().ok()).unwrap_or_default();
        search.trim_start_matches('?').split('&').any(|kv| kv == "perf=1")
    })
}

fn start_mark(name: &str) -> String {
    format!("{name}:start")
}

/// Starts the span `name` (a literal such as `"st:render:map"`).
pub fn span(name: &'static str) -> Span {
    if !enabled() {
        return Span { name: None };
    }
    if let Some(p) = performance() {
        let _ = p.mark(&start_mark(name));
    }
    Span { name: Some(name) }
}

impl Drop for Span {
    fn drop(&mut self) {
        if let (Some(name), Some(p)) = (self.name, performance()) {
            let start = start_mark(name);
            let _ = p.measure_with_start_mark(name, &start);
            p.clear_marks_with_mark_name(&start);
        }
    }
}
