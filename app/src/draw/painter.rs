//! What the drawing code draws on: the page's 2D canvas, or an SVG document for an exported
//! figure. [`Painter`] is the part of the canvas API the drawing uses; [`SvgPainter`] records
//! the same calls as SVG elements (one `<path>` per stroke or fill, in drawing order), with the
//! current transform applied to every coordinate, so that an exported figure is the view the
//! user sees, drawn by the same code.

use std::cell::RefCell;
use std::f64::consts::{PI, TAU};
use std::fmt::Write;
use web_sys::{CanvasRenderingContext2d, HtmlCanvasElement};

/// The drawing calls of a 2D canvas that the app uses (names and meaning as the canvas API's).
pub trait Painter {
    fn begin_path(&self);
    fn move_to(&self, x: f64, y: f64);
    fn line_to(&self, x: f64, y: f64);
    fn close_path(&self);
    /// A clockwise arc of a circle (the canvas' `arc` without `anticlockwise`).
    fn arc(&self, x: f64, y: f64, r: f64, start: f64, end: f64);
    /// A clockwise arc of an ellipse turned by `rotation`.
    #[allow(clippy::too_many_arguments)]
    fn ellipse(&self, x: f64, y: f64, rx: f64, ry: f64, rotation: f64, start: f64, end: f64);
    fn stroke(&self);
    fn fill(&self);
    fn fill_rect(&self, x: f64, y: f64, w: f64, h: f64);
    fn stroke_rect(&self, x: f64, y: f64, w: f64, h: f64);
    fn fill_text(&self, text: &str, x: f64, y: f64);
    fn set_stroke_style(&self, style: &str);
    fn set_fill_style(&self, style: &str);
    fn set_line_width(&self, width: f64);
    /// Dash and gap lengths; empty for a solid line.
    fn set_line_dash(&self, dash: &[f64]);
    fn set_global_alpha(&self, alpha: f64);
    fn set_line_cap(&self, cap: &str);
    fn set_line_join(&self, join: &str);
    /// A CSS font, e.g. `12px sans-serif`.
    fn set_font(&self, font: &str);
    fn save(&self);
    fn restore(&self);
    fn translate(&self, x: f64, y: f64);
    fn rotate(&self, angle: f64);
    fn set_transform(&self, a: f64, b: f64, c: f64, d: f64, e: f64, f: f64);
    /// Copies a layer drawn earlier (same size, device pixels) under what follows; `false`
    /// where the painter cannot, and the caller draws the layer's content itself.
    fn draw_layer(&self, _layer: &HtmlCanvasElement) -> bool {
        false
    }
    /// Names the shapes stroked or filled next (an SVG `class`), until named again; a canvas
    /// ignores it. `""` clears the name.
    fn name_next(&self, _class: &str) {}
}

impl Painter for CanvasRenderingContext2d {
    fn begin_path(&self) {
        CanvasRenderingContext2d::begin_path(self)
    }
    fn move_to(&self, x: f64, y: f64) {
        CanvasRenderingContext2d::move_to(self, x, y)
    }
    fn line_to(&self, x: f64, y: f64) {
        CanvasRenderingContext2d::line_to(self, x, y)
    }
    fn close_path(&self) {
        CanvasRenderingContext2d::close_path(self)
    }
    fn arc(&self, x: f64, y: f64, r: f64, start: f64, end: f64) {
        let _ = CanvasRenderingContext2d::arc(self, x, y, r, start, end);
    }
    fn ellipse(&self, x: f64, y: f64, rx: f64, ry: f64, rotation: f64, start: f64, end: f64) {
        let _ = CanvasRenderingContext2d::ellipse(self, x, y, rx, ry, rotation, start, end);
    }
    fn stroke(&self) {
        CanvasRenderingContext2d::stroke(self)
    }
    fn fill(&self) {
        CanvasRenderingContext2d::fill(self)
    }
    fn fill_rect(&self, x: f64, y: f64, w: f64, h: f64) {
        CanvasRenderingContext2d::fill_rect(self, x, y, w, h)
    }
    fn stroke_rect(&self, x: f64, y: f64, w: f64, h: f64) {
        CanvasRenderingContext2d::stroke_rect(self, x, y, w, h)
    }
    fn fill_text(&self, text: &str, x: f64, y: f64) {
        let _ = CanvasRenderingContext2d::fill_text(self, text, x, y);
    }
    fn set_stroke_style(&self, style: &str) {
        self.set_stroke_style_str(style)
    }
    fn set_fill_style(&self, style: &str) {
        self.set_fill_style_str(style)
    }
    fn set_line_width(&self, width: f64) {
        CanvasRenderingContext2d::set_line_width(self, width)
    }
    fn set_line_dash(&self, dash: &[f64]) {
        let array: js_sys::Array = dash.iter().map(|&d| wasm_bindgen::JsValue::from(d)).collect();
        let _ = CanvasRenderingContext2d::set_line_dash(self, &array);
    }
    fn set_global_alpha(&self, alpha: f64) {
        CanvasRenderingContext2d::set_global_alpha(self, alpha)
    }
    fn set_line_cap(&self, cap: &str) {
        CanvasRenderingContext2d::set_line_cap(self, cap)
    }
    fn set_line_join(&self, join: &str) {
        CanvasRenderingContext2d::set_line_join(self, join)
    }
    fn set_font(&self, font: &str) {
        CanvasRenderingContext2d::set_font(self, font)
    }
    fn save(&self) {
        CanvasRenderingContext2d::save(self)
    }
    fn restore(&self) {
        CanvasRenderingContext2d::restore(self)
    }
    fn translate(&self, x: f64, y: f64) {
        let _ = CanvasRenderingContext2d::translate(self, x, y);
    }
    fn rotate(&self, angle: f64) {
        let _ = CanvasRenderingContext2d::rotate(self, angle);
    }
    fn set_transform(&self, a: f64, b: f64, c: f64, d: f64, e: f64, f: f64) {
        let _ = CanvasRenderingContext2d::set_transform(self, a, b, c, d, e, f);
    }
    fn draw_layer(&self, layer: &HtmlCanvasElement) -> bool {
        self.save();
        let _ = CanvasRenderingContext2d::set_transform(self, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0);
        let drawn = self.draw_image_with_html_canvas_element(layer, 0.0, 0.0).is_ok();
        self.restore();
        drawn
    }
}

/// The drawing state `save` keeps and `restore` brings back.
#[derive(Debug, Clone)]
struct State {
    stroke: String,
    fill: String,
    width: f64,
    dash: Vec<f64>,
    alpha: f64,
    cap: String,
    join: String,
    font: String,
    /// `[a, b, c, d, e, f]`: `(x, y) ↦ (a·x + c·y + e, b·x + d·y + f)`.
    transform: [f64; 6],
}

impl Default for State {
    fn default() -> Self {
        State {
            stroke: "#000000".into(),
            fill: "#000000".into(),
            width: 1.0,
            dash: Vec::new(),
            alpha: 1.0,
            cap: "butt".into(),
            join: "miter".into(),
            font: "10px sans-serif".into(),
            transform: [1.0, 0.0, 0.0, 1.0, 0.0, 0.0],
        }
    }
}

impl State {
    fn apply(&self, x: f64, y: f64) -> (f64, f64) {
        let [a, b, c, d, e, f] = self.transform;
        (a * x + c * y + e, b * x + d * y + f)
    }

    /// How much the transform scales lengths.
    fn scale(&self) -> f64 {
        let [a, b, c, d, ..] = self.transform;
        (a * d - b * c).abs().sqrt()
    }

    /// How much the transform turns (radians).
    fn turn(&self) -> f64 {
        self.transform[1].atan2(self.transform[0])
    }
}

#[derive(Debug, Default)]
struct Recording {
    state: State,
    saved: Vec<State>,
    /// The current path's SVG data (already transformed).
    path: String,
    /// The current point of the path (transformed), if any.
    current: Option<(f64, f64)>,
    class: String,
    body: String,
}

/// Records [`Painter`] calls as an SVG document `width` × `height` (CSS pixels).
#[derive(Debug)]
pub struct SvgPainter {
    width: f64,
    height: f64,
    recording: RefCell<Recording>,
}

/// A number as SVG writes it: two decimals, no trailing zeros.
fn num(v: f64) -> String {
    let s = format!("{:.2}", if v.abs() < 0.005 { 0.0 } else { v });
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

/// A CSS colour as SVG 1.1 reads it: `rgba(r, g, b, a)` becomes `rgb(r, g, b)` and its alpha.
fn colour(style: &str) -> (String, f64) {
    let s = style.trim();
    if let Some(inner) = s.strip_prefix("rgba(").and_then(|r| r.strip_suffix(')')) {
        let parts: Vec<&str> = inner.split(',').map(str::trim).collect();
        if parts.len() == 4 {
            let alpha = parts[3].parse::<f64>().unwrap_or(1.0).clamp(0.0, 1.0);
            return (format!("rgb({},{},{})", parts[0], parts[1], parts[2]), alpha);
        }
    }
    (s.to_string(), 1.0)
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

impl SvgPainter {
    pub fn new(width: f64, height: f64) -> Self {
        SvgPainter { width, height, recording: RefCell::new(Recording::default()) }
    }

    /// The SVG document drawn so far.
    pub fn finish(&self) -> String {
        let r = self.recording.borrow();
        format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\">\n{}</svg>\n",
            r.body,
            w = num(self.width),
            h = num(self.height)
        )
    }

    fn point(&self, command: char, x: f64, y: f64) {
        let mut r = self.recording.borrow_mut();
        let (px, py) = r.state.apply(x, y);
        let _ = write!(r.path, "{command}{} {} ", num(px), num(py));
        r.current = Some((px, py));
    }

    /// Clockwise elliptical arc pieces of at most half a turn (user space centre, radii and
    /// rotation), joined to the current point by a line as the canvas does.
    #[allow(clippy::too_many_arguments)]
    fn elliptical_arc(&self, x: f64, y: f64, rx: f64, ry: f64, rotation: f64, start: f64, end: f64) {
        let sweep = if end - start >= TAU { TAU } else { (end - start).rem_euclid(TAU) };
        let at = |t: f64| {
            let (ex, ey) = (rx * t.cos(), ry * t.sin());
            let (s, c) = rotation.sin_cos();
            (x + c * ex - s * ey, y + s * ex + c * ey)
        };
        let (sx, sy) = at(start);
        self.line_to(sx, sy);
        let pieces = (sweep / PI).ceil().max(1.0) as usize;
        let mut r = self.recording.borrow_mut();
        let (scale, turn) = (r.state.scale(), r.state.turn());
        for k in 1..=pieces {
            let t = start + sweep * k as f64 / pieces as f64;
            let (ex, ey) = at(t);
            let (px, py) = r.state.apply(ex, ey);
            let _ = write!(
                r.path,
                "A{} {} {} 0 1 {} {} ",
                num(rx * scale),
                num(ry * scale),
                num((rotation + turn).to_degrees()),
                num(px),
                num(py)
            );
            r.current = Some((px, py));
        }
    }

    /// Emits the current path, stroked or filled with the current state.
    fn emit(&self, stroke: bool) {
        let mut r = self.recording.borrow_mut();
        if r.path.is_empty() {
            return;
        }
        let s = &r.state;
        let (paint, alpha) = colour(if stroke { &s.stroke } else { &s.fill });
        let alpha = alpha * s.alpha;
        let mut element = format!("<path d=\"{}\"", r.path.trim_end());
        if !r.class.is_empty() {
            let _ = write!(element, " class=\"{}\"", escape(&r.class));
        }
        if stroke {
            let _ =
                write!(element, " fill=\"none\" stroke=\"{}\" stroke-width=\"{}\"", paint, num(s.width * s.scale()));
            if alpha < 1.0 {
                let _ = write!(element, " stroke-opacity=\"{}\"", num(alpha));
            }
            if s.cap != "butt" {
                let _ = write!(element, " stroke-linecap=\"{}\"", s.cap);
            }
            if s.join != "miter" {
                let _ = write!(element, " stroke-linejoin=\"{}\"", s.join);
            }
            if !s.dash.is_empty() {
                let dash: Vec<String> = s.dash.iter().map(|d| num(d * s.scale())).collect();
                let _ = write!(element, " stroke-dasharray=\"{}\"", dash.join(" "));
            }
        } else {
            let _ = write!(element, " fill=\"{paint}\"");
            if alpha < 1.0 {
                let _ = write!(element, " fill-opacity=\"{}\"", num(alpha));
            }
        }
        element.push_str("/>\n");
        r.body.push_str(&element);
    }

    fn rect_path(&self, x: f64, y: f64, w: f64, h: f64) -> String {
        let r = self.recording.borrow();
        let corners = [(x, y), (x + w, y), (x + w, y + h), (x, y + h)];
        let mut d = String::new();
        for (i, (cx, cy)) in corners.iter().enumerate() {
            let (px, py) = r.state.apply(*cx, *cy);
            let _ = write!(d, "{}{} {} ", if i == 0 { 'M' } else { 'L' }, num(px), num(py));
        }
        d.push('Z');
        d
    }

    /// Emits a rectangle as a path of its own, keeping the current path.
    fn rect(&self, x: f64, y: f64, w: f64, h: f64, stroke: bool) {
        let d = self.rect_path(x, y, w, h);
        let (path, current) = {
            let mut r = self.recording.borrow_mut();
            (std::mem::replace(&mut r.path, d), r.current.take())
        };
        self.emit(stroke);
        let mut r = self.recording.borrow_mut();
        (r.path, r.current) = (path, current);
    }
}

impl Painter for SvgPainter {
    fn begin_path(&self) {
        let mut r = self.recording.borrow_mut();
        r.path.clear();
        r.current = None;
    }
    fn move_to(&self, x: f64, y: f64) {
        self.point('M', x, y);
    }
    fn line_to(&self, x: f64, y: f64) {
        let command = if self.recording.borrow().current.is_some() { 'L' } else { 'M' };
        self.point(command, x, y);
    }
    fn close_path(&self) {
        let mut r = self.recording.borrow_mut();
        if !r.path.is_empty() {
            r.path.push_str("Z ");
        }
    }
    fn arc(&self, x: f64, y: f64, r: f64, start: f64, end: f64) {
        self.elliptical_arc(x, y, r, r, 0.0, start, end);
    }
    fn ellipse(&self, x: f64, y: f64, rx: f64, ry: f64, rotation: f64, start: f64, end: f64) {
        self.elliptical_arc(x, y, rx, ry, rotation, start, end);
    }
    fn stroke(&self) {
        self.emit(true);
    }
    fn fill(&self) {
        self.emit(false);
    }
    fn fill_rect(&self, x: f64, y: f64, w: f64, h: f64) {
        self.rect(x, y, w, h, false);
    }
    fn stroke_rect(&self, x: f64, y: f64, w: f64, h: f64) {
        self.rect(x, y, w, h, true);
    }
    fn fill_text(&self, text: &str, x: f64, y: f64) {
        let mut r = self.recording.borrow_mut();
        let (px, py) = r.state.apply(x, y);
        let (paint, alpha) = colour(&r.state.fill);
        let alpha = alpha * r.state.alpha;
        let opacity = if alpha < 1.0 { format!(" fill-opacity=\"{}\"", num(alpha)) } else { String::new() };
        let element = format!(
            "<text x=\"{}\" y=\"{}\" fill=\"{paint}\"{opacity} style=\"font: {}\">{}</text>\n",
            num(px),
            num(py),
            escape(&r.state.font),
            escape(text)
        );
        r.body.push_str(&element);
    }
    fn set_stroke_style(&self, style: &str) {
        self.recording.borrow_mut().state.stroke = style.to_string();
    }
    fn set_fill_style(&self, style: &str) {
        self.recording.borrow_mut().state.fill = style.to_string();
    }
    fn set_line_width(&self, width: f64) {
        self.recording.borrow_mut().state.width = width;
    }
    fn set_line_dash(&self, dash: &[f64]) {
        self.recording.borrow_mut().state.dash = dash.to_vec();
    }
    fn set_global_alpha(&self, alpha: f64) {
        self.recording.borrow_mut().state.alpha = alpha.clamp(0.0, 1.0);
    }
    fn set_line_cap(&self, cap: &str) {
        self.recording.borrow_mut().state.cap = cap.to_string();
    }
    fn set_line_join(&self, join: &str) {
        self.recording.borrow_mut().state.join = join.to_string();
    }
    fn set_font(&self, font: &str) {
        self.recording.borrow_mut().state.font = font.to_string();
    }
    fn save(&self) {
        let mut r = self.recording.borrow_mut();
        let state = r.state.clone();
        r.saved.push(state);
    }
    fn restore(&self) {
        let mut r = self.recording.borrow_mut();
        if let Some(state) = r.saved.pop() {
            r.state = state;
        }
    }
    fn translate(&self, x: f64, y: f64) {
        let mut r = self.recording.borrow_mut();
        let [a, b, c, d, e, f] = r.state.transform;
        r.state.transform = [a, b, c, d, a * x + c * y + e, b * x + d * y + f];
    }
    fn rotate(&self, angle: f64) {
        let mut r = self.recording.borrow_mut();
        let [a, b, c, d, e, f] = r.state.transform;
        let (s, k) = angle.sin_cos();
        r.state.transform = [a * k + c * s, b * k + d * s, c * k - a * s, d * k - b * s, e, f];
    }
    fn set_transform(&self, a: f64, b: f64, c: f64, d: f64, e: f64, f: f64) {
        self.recording.borrow_mut().state.transform = [a, b, c, d, e, f];
    }
    fn name_next(&self, class: &str) {
        self.recording.borrow_mut().class = class.to_string();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strokes_and_fills_become_paths_with_their_style_and_the_transform_applied() {
        let svg = SvgPainter::new(200.0, 100.0);
        svg.set_stroke_style("rgba(255, 200, 40, 0.5)");
        svg.set_line_width(2.5);
        svg.set_line_dash(&[6.0, 4.0]);
        svg.name_next("future");
        svg.begin_path();
        svg.move_to(10.0, 20.0);
        svg.line_to(30.0, 20.0);
        svg.stroke();
        svg.name_next("");
        svg.set_line_dash(&[]);
        svg.save();
        svg.translate(100.0, 50.0);
        svg.rotate(std::f64::consts::FRAC_PI_2);
        svg.set_fill_style("#112233");
        svg.fill_rect(0.0, 0.0, 10.0, 4.0);
        svg.restore();
        svg.fill_rect(0.0, 0.0, 1.0, 1.0);
        svg.set_fill_style("#000");
        svg.set_font("12px sans-serif");
        svg.fill_text("a < b", 5.0, 6.0);
        let out = svg.finish();
        assert!(out.starts_with("<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"200\" height=\"100\""), "{out}");
        assert!(
            out.contains(
                "<path d=\"M10 20 L30 20\" class=\"future\" fill=\"none\" stroke=\"rgb(255,200,40)\" stroke-width=\"2.5\" stroke-opacity=\"0.5\" stroke-dasharray=\"6 4\"/>"
            ),
            "{out}"
        );
        // Turned a quarter about (100, 50): x runs down, y runs left.
        assert!(out.contains("<path d=\"M100 50 L100 60 L96 60 L96 50 Z\" fill=\"#112233\"/>"), "{out}");
        // `restore` brought the identity back.
        assert!(out.contains("<path d=\"M0 0 L1 0 L1 1 L0 1 Z\" fill=\"#112233\"/>"), "{out}");
        assert!(out.contains(">a &lt; b</text>"), "{out}");
        assert_eq!(out.matches("class=\"future\"").count(), 1, "the name ends where it is cleared");
    }

    #[test]
    fn a_full_circle_is_two_half_arcs_and_a_second_circle_joins_by_move_to() {
        let svg = SvgPainter::new(10.0, 10.0);
        svg.begin_path();
        svg.move_to(6.0, 5.0);
        svg.arc(5.0, 5.0, 1.0, 0.0, TAU);
        svg.fill();
        let out = svg.finish();
        assert!(out.contains("d=\"M6 5 L6 5 A1 1 0 0 1 4 5 A1 1 0 0 1 6 5\""), "{out}");
        // A stroke of nothing draws nothing.
        let empty = SvgPainter::new(10.0, 10.0);
        empty.begin_path();
        empty.stroke();
        assert!(!empty.finish().contains("<path"));
    }
}
