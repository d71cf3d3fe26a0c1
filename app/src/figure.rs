//! A map's current view as a figure for a paper: the scene and everything drawn over it, by the
//! map's own drawing code, plus a legend (the scene, step and task; each shown model's futures
//! with their scores; the recorded future, the re-run and the goal where drawn) and a scale
//! bar. As SVG ([`svg`]: one `<path class="future">` per drawn future) or PNG ([`png_data_url`],
//! at twice the view's size).

use crate::draw::{Overlay, Painter, SvgPainter, draw_overlay, draw_scene, offscreen_canvas};
use crate::palette;
use crate::view::ViewTransform;
use scene::Scene;
use wasm_bindgen::JsCast;

/// What one figure shows: the map's frame as it was last drawn.
pub struct Figure<'a> {
    pub scene: &'a Scene,
    pub step: usize,
    pub view: ViewTransform,
    pub overlay: Overlay<'a>,
}

/// The task of the query in words: what the model was shown besides the past.
pub fn task_words(scene: &Scene, query: &crate::query::Query) -> String {
    let names = |agents: Vec<usize>| -> String {
        agents.iter().filter_map(|&a| scene.agents.get(a)).map(|a| a.id.as_str()).collect::<Vec<_>>().join(", ")
    };
    let mut parts = Vec::new();
    if !query.goals.is_empty() {
        parts.push(format!("goal-conditioned ({})", names(query.goals.keys().copied().collect())));
    }
    let conditioned = query.conditioned();
    if !conditioned.is_empty() {
        let edited = if query.edited.is_empty() { "" } else { ", edited" };
        parts.push(format!("conditioned on {}{edited}", names(conditioned)));
    }
    let removed = query.removed();
    if !removed.is_empty() {
        parts.push(format!("without {}", names(removed)));
    }
    if parts.is_empty() { "motion prediction".into() } else { parts.join("; ") }
}

/// The length a scale bar of about `target_px` pixels shows: 1, 2 or 5 times a power of ten
/// metres.
pub fn scale_bar_metres(scale_px_per_m: f64, target_px: f64) -> f64 {
    let raw = (target_px / scale_px_per_m.max(1e-9)).max(1e-3);
    let power = 10f64.powf(raw.log10().floor());
    [5.0, 2.0, 1.0].into_iter().map(|m| m * power).find(|&m| m <= raw).unwrap_or(power)
}

/// The legend's lines: colour (or none), dashed, text.
fn legend(figure: &Figure) -> Vec<(Option<&'static str>, bool, String)> {
    let scene = figure.scene;
    let seconds = (figure.step as f64 - scene.timing.current_step as f64) * scene.timing.dt as f64;
    let mut lines = vec![(
        None,
        false,
        format!("{} · t = {seconds:+.1} s · {}", scene.id, task_words(scene, figure.overlay.query)),
    )];
    for (prediction, dashed) in &figure.overlay.predictions {
        let forecast = &prediction.forecast;
        let (scores, whose) = match &forecast.joint {
            Some(joint) => (joint.clone(), "joint scores".to_string()),
            None => {
                // A marginal model: the scores of the selected agent, else of the AV, else the first.
                let pick = figure
                    .overlay
                    .selected_agent
                    .and_then(|s| forecast.agents.iter().find(|a| a.agent == s))
                    .or_else(|| forecast.agents.iter().find(|a| Some(a.agent) == scene.av))
                    .or(forecast.agents.first());
                match pick {
                    Some(a) => (a.probabilities.clone(), format!("scores of {}", scene.agents[a.agent].id)),
                    None => (Vec::new(), String::new()),
                }
            }
        };
        let style = if *dashed { ", dashed" } else { "" };
        lines.push((None, false, format!("{} ({:?} loss{style}): {whose}", prediction.model, prediction.loss)));
        for (k, p) in scores.iter().enumerate() {
            lines.push((Some(palette::future(k)), *dashed, format!("future {k}: {p:.2}")));
        }
    }
    if figure.overlay.show_truth {
        lines.push((Some(palette::TRUTH), true, "recorded future".into()));
    }
    if figure.overlay.rerun.is_some() {
        lines.push((Some(palette::RERUN), true, "simulator's re-run".into()));
    }
    if !figure.overlay.stars.is_empty() {
        lines.push((Some(palette::STAR), false, "goal (star)".into()));
    }
    lines
}

/// Draws the legend (top left) and the scale bar (bottom left).
fn draw_decorations(ctx: &dyn Painter, figure: &Figure) {
    let lines = legend(figure);
    let (line_h, pad) = (16.0, 8.0);
    let width = 12.0 + 7.0 * lines.iter().map(|l| l.2.chars().count()).max().unwrap_or(0) as f64;
    ctx.set_global_alpha(0.8);
    ctx.set_fill_style(palette::BACKGROUND);
    ctx.name_next("legend");
    ctx.fill_rect(pad, pad, width + 2.0 * pad, line_h * lines.len() as f64 + pad);
    ctx.set_global_alpha(1.0);
    ctx.set_font("12px sans-serif");
    for (i, (colour, dashed, text)) in lines.iter().enumerate() {
        let y = pad + line_h * (i as f64 + 1.0);
        let mut x = 2.0 * pad;
        if let Some(c) = colour {
            ctx.set_stroke_style(c);
            ctx.set_line_width(2.5);
            ctx.set_line_dash(if *dashed { &[4.0, 3.0] } else { &[] });
            ctx.begin_path();
            ctx.move_to(x, y - 4.0);
            ctx.line_to(x + 18.0, y - 4.0);
            ctx.stroke();
            ctx.set_line_dash(&[]);
            x += 24.0;
        }
        ctx.set_fill_style("#e6e6e6");
        ctx.fill_text(text, x, y);
    }
    // Scale bar.
    let view = &figure.view;
    let metres = scale_bar_metres(view.scale, view.width / 5.0);
    let (x0, y0, len) = (2.0 * pad, view.height - 2.0 * pad, metres * view.scale);
    ctx.set_stroke_style("#e6e6e6");
    ctx.set_line_width(2.0);
    ctx.name_next("scale-bar");
    ctx.begin_path();
    ctx.move_to(x0, y0 - 5.0);
    ctx.line_to(x0, y0);
    ctx.line_to(x0 + len, y0);
    ctx.line_to(x0 + len, y0 - 5.0);
    ctx.stroke();
    ctx.name_next("");
    ctx.set_fill_style("#e6e6e6");
    ctx.fill_text(&format!("{metres} m"), x0 + len + 6.0, y0);
}

/// Draws the whole figure onto `ctx` at one CSS pixel per unit (the caller scales the canvas).
pub fn draw_figure(ctx: &dyn Painter, figure: &Figure, pixel_ratio: f64) {
    draw_scene(ctx, figure.scene, figure.step, &figure.view, pixel_ratio, None);
    draw_overlay(ctx, figure.scene, figure.step, &figure.view, &figure.overlay);
    draw_decorations(ctx, figure);
}

/// The figure as an SVG document, the view's size in CSS pixels.
pub fn svg(figure: &Figure) -> String {
    let painter = SvgPainter::new(figure.view.width, figure.view.height);
    draw_figure(&painter, figure, 1.0);
    painter.finish()
}

/// Pixels per CSS pixel of an exported PNG.
pub const PNG_SCALE: f64 = 2.0;

/// The figure as a PNG data URL, [`PNG_SCALE`] times the view's size.
pub fn png_data_url(figure: &Figure) -> Result<String, String> {
    let size = |css: f64| (css * PNG_SCALE).round() as u32;
    let (canvas, ctx) =
        offscreen_canvas(size(figure.view.width), size(figure.view.height)).ok_or("cannot make a canvas")?;
    draw_figure(&ctx, figure, PNG_SCALE);
    canvas.to_data_url_with_type("image/png").map_err(|e| format!("{e:?}"))
}

/// Offers `href` (a data or blob URL) to the user as a download named `name`.
pub fn download(name: &str, href: &str) -> Result<(), String> {
    let document = web_sys::window().and_then(|w| w.document()).ok_or("no document")?;
    let link = document
        .create_element("a")
        .ok()
        .and_then(|a| a.dyn_into::<web_sys::HtmlAnchorElement>().ok())
        .ok_or("cannot make a link")?;
    link.set_href(href);
    link.set_download(name);
    link.click();
    Ok(())
}

/// Offers `text` as a download named `name` of type `mime` (through a blob URL).
pub fn download_text(name: &str, mime: &str, text: &str) -> Result<(), String> {
    let parts = js_sys::Array::of1(&wasm_bindgen::JsValue::from_str(text));
    let options = web_sys::BlobPropertyBag::new();
    options.set_type(mime);
    let blob = web_sys::Blob::new_with_str_sequence_and_options(&parts, &options).map_err(|e| format!("{e:?}"))?;
    download_blob(name, &blob)
}

/// Offers `blob` as a download named `name` (through a blob URL, revoked a minute later).
pub fn download_blob(name: &str, blob: &web_sys::Blob) -> Result<(), String> {
    let url = web_sys::Url::create_object_url_with_blob(blob).map_err(|e| format!("{e:?}"))?;
    let result = download(name, &url);
    leptos::prelude::set_timeout(
        move || {
            let _ = web_sys::Url::revoke_object_url(&url);
        },
        std::time::Duration::from_secs(60),
    );
    result
}

/// A file name for the figure: scene, step and models, characters a file system takes.
pub fn file_name(figure: &Figure, extension: &str) -> String {
    let models: Vec<&str> = figure.overlay.predictions.iter().map(|(p, _)| p.model.as_str()).collect();
    safe_file_name(&format!("{}-step{}-{}.{extension}", figure.scene.id, figure.step, models.join("+")))
}

/// `raw` with every character a file system may refuse replaced by `_`.
pub fn safe_file_name(raw: &str) -> String {
    raw.chars().map(|c| if c.is_ascii_alphanumeric() || "-_+.".contains(c) { c } else { '_' }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scale_bar_is_one_two_or_five_times_a_power_of_ten() {
        assert_eq!(scale_bar_metres(4.0, 100.0), 20.0);
        assert_eq!(scale_bar_metres(10.0, 100.0), 10.0);
        assert_eq!(scale_bar_metres(2.0, 100.0), 50.0);
        assert_eq!(scale_bar_metres(1.3, 100.0), 50.0);
        assert_eq!(scale_bar_metres(40.0, 100.0), 2.0);
    }
}
