//! Named spans on the page's performance timeline (`performance.measure`, the User Timing API):
//! where a round's time goes (features, forward pass, read-back, the redraw of each panel).
//! DevTools shows them in its Performance panel; the app benchmark
//! (`tests/examples/bench_app.rs`) reads and sums them per drag.
//!
//! Spans are named `st:<part>` so that they never collide with another page's entries. The
//! browser keeps measures until they are cleared (a few dozen bytes each); the benchmark clears
//! them before each drag.

/// A span from its creation to its drop.
pub struct Span {
    name: &'static str,
}

fn performance() -> Option<web_sys::Performance> {
    web_sys::window().and_then(|w| w.performance())
}

fn start_mark(name: &str) -> String {
    format!("{name}:start")
}

/// Starts the span `name` (a literal such as `"st:render:map"`).
pub fn span(name: &'static str) -> Span {
    if let Some(p) = performance() {
        let _ = p.mark(&start_mark(name));
    }
    Span { name }
}

impl Drop for Span {
    fn drop(&mut self) {
        if let Some(p) = performance() {
            let start = start_mark(self.name);
            let _ = p.measure_with_start_mark(self.name, &start);
            p.clear_marks_with_mark_name(&start);
        }
    }
}
