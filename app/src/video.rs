//! The timeline played with the current futures, recorded as a WebM video: every map on the page
//! (one, or two side by side when models are compared) is copied each frame onto one canvas
//! whose stream the browser's `MediaRecorder` encodes. The caller moves the time step; a frame
//! is copied two animation frames after it, once the maps have drawn it. A recording always ends
//! in its `done` callback: with the video, or with an error that names what the browser's
//! recorder did (an error event, a refused stop, or no video [`FINISH_TIMEOUT`] after the stop).

use crate::draw::offscreen_canvas;
use std::cell::RefCell;
use std::rc::Rc;
use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::Closure;
use web_sys::{Blob, BlobEvent, CanvasRenderingContext2d, HtmlCanvasElement, MediaRecorder};

/// Frame rates a user can pick, and the longest video.
pub const MAX_FPS: f64 = 30.0;
pub const MAX_SECONDS: f64 = 60.0;
/// How long after [`Recorder::stop`] the browser's recorder may take to hand over the video.
pub const FINISH_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(15);

/// What hears the end of a recording, once.
type Done = Rc<RefCell<Option<Box<dyn FnOnce(Result<Blob, String>)>>>>;

fn finish(done: &Done, result: Result<Blob, String>) {
    let taken = done.borrow_mut().take();
    if let Some(done) = taken {
        done(result);
    }
}

/// The steps of a video of `frames` frames from step `from` to step `to`, evenly spread (the
/// last frame on `to`).
pub fn frame_steps(from: usize, to: usize, frames: usize) -> Vec<usize> {
    match frames {
        0 => Vec::new(),
        1 => vec![to],
        n => (0..n).map(|k| from + ((to - from) as f64 * k as f64 / (n - 1) as f64).round() as usize).collect(),
    }
}

/// Checks a requested frame rate and length; gives the number of frames.
pub fn frames_for(fps: f64, seconds: f64) -> Result<usize, String> {
    if !(1.0..=MAX_FPS).contains(&fps) {
        return Err(format!("the frame rate {fps} is not between 1 and {MAX_FPS} frames per second"));
    }
    if !(seconds.is_finite() && seconds > 0.0 && seconds <= MAX_SECONDS) {
        return Err(format!("the length {seconds} s is not between 0 and {MAX_SECONDS} s"));
    }
    Ok(((fps * seconds).round() as usize).max(1))
}

/// A recording in progress.
pub struct Recorder {
    recorder: MediaRecorder,
    compose: HtmlCanvasElement,
    ctx: CanvasRenderingContext2d,
    maps: Vec<HtmlCanvasElement>,
    done: Done,
    _on_data: Closure<dyn FnMut(BlobEvent)>,
    _on_stop: Closure<dyn FnMut()>,
    _on_error: Closure<dyn FnMut(web_sys::Event)>,
}

/// The canvases of every map on the page, in page order.
fn map_canvases() -> Result<Vec<HtmlCanvasElement>, String> {
    let document = web_sys::window().and_then(|w| w.document()).ok_or("no document")?;
    let list = document.query_selector_all(".map-canvas canvas").map_err(|e| format!("{e:?}"))?;
    let maps: Vec<HtmlCanvasElement> =
        (0..list.length()).filter_map(|i| list.item(i)?.dyn_into::<HtmlCanvasElement>().ok()).collect();
    if maps.is_empty() {
        return Err("no map is drawn".into());
    }
    Ok(maps)
}

impl Recorder {
    /// Starts recording the maps at `fps`; `done` gets the WebM blob once [`Recorder::stop`]
    /// has been called and the encoder has flushed.
    pub fn start(fps: f64, done: impl FnOnce(Result<Blob, String>) + 'static) -> Result<Recorder, String> {
        let maps = map_canvases()?;
        // Side by side, at the maps' own device pixels; even sizes, as video encoders want.
        let width: u32 = maps.iter().map(|c| c.width()).sum();
        let height = maps.iter().map(|c| c.height()).max().unwrap_or(0);
        let (compose, ctx) = offscreen_canvas(width + width % 2, height + height % 2).ok_or("cannot make a canvas")?;
        let stream = compose.capture_stream_with_frame_request_rate(fps).map_err(|e| format!("{e:?}"))?;
        let mime = ["video/webm;codecs=vp9", "video/webm;codecs=vp8", "video/webm"]
            .into_iter()
            .find(|m| MediaRecorder::is_type_supported(m))
            .ok_or("this browser cannot record WebM")?;
        let options = web_sys::MediaRecorderOptions::new();
        options.set_mime_type(mime);
        let recorder = MediaRecorder::new_with_media_stream_and_media_recorder_options(&stream, &options)
            .map_err(|e| format!("{e:?}"))?;
        let chunks: Rc<RefCell<Vec<Blob>>> = Rc::default();
        let on_data = {
            let chunks = chunks.clone();
            Closure::<dyn FnMut(BlobEvent)>::new(move |ev: BlobEvent| {
                if let Some(blob) = ev.data().filter(|b| b.size() > 0.0) {
                    chunks.borrow_mut().push(blob);
                }
            })
        };
        let done: Done = Rc::new(RefCell::new(Some(Box::new(done))));
        let on_stop = {
            let done = done.clone();
            Closure::<dyn FnMut()>::new(move || {
                let parts: js_sys::Array = chunks.borrow().iter().collect();
                let options = web_sys::BlobPropertyBag::new();
                options.set_type("video/webm");
                finish(&done, Blob::new_with_blob_sequence_and_options(&parts, &options).map_err(|e| format!("{e:?}")));
            })
        };
        let on_error = {
            let done = done.clone();
            Closure::<dyn FnMut(web_sys::Event)>::new(move |ev: web_sys::Event| {
                finish(&done, Err(format!("the browser's recorder stopped with an error ({})", ev.type_())));
            })
        };
        recorder.set_ondataavailable(Some(on_data.as_ref().unchecked_ref()));
        recorder.set_onstop(Some(on_stop.as_ref().unchecked_ref()));
        recorder.set_onerror(Some(on_error.as_ref().unchecked_ref()));
        let this =
            Recorder { recorder, compose, ctx, maps, done, _on_data: on_data, _on_stop: on_stop, _on_error: on_error };
        this.copy_frame();
        this.recorder.start().map_err(|e| format!("{e:?}"))?;
        Ok(this)
    }

    /// Copies the maps as they are drawn now onto the recorded canvas.
    pub fn copy_frame(&self) {
        let ctx = &self.ctx;
        ctx.set_fill_style_str(crate::palette::BACKGROUND);
        ctx.fill_rect(0.0, 0.0, self.compose.width() as f64, self.compose.height() as f64);
        let mut x = 0.0;
        for map in &self.maps {
            let _ = ctx.draw_image_with_html_canvas_element(map, x, 0.0);
            x += map.width() as f64;
        }
    }

    /// Ends the recording: the `done` callback gets the video, or an error when the recorder
    /// refuses to stop or has not handed the video over [`FINISH_TIMEOUT`] later (the recorder
    /// is kept until then).
    pub fn stop(self: &Rc<Self>) {
        if let Err(e) = self.recorder.stop() {
            let state = self.recorder.state();
            return finish(&self.done, Err(format!("the browser's recorder could not stop (state {state:?}): {e:?}")));
        }
        let this = self.clone();
        leptos::prelude::set_timeout(
            move || {
                let state = this.recorder.state();
                finish(
                    &this.done,
                    Err(format!(
                        "the browser's recorder gave no video {} s after it was stopped (state {state:?})",
                        FINISH_TIMEOUT.as_secs()
                    )),
                )
            },
            FINISH_TIMEOUT,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_spread_the_steps_evenly_and_bad_requests_are_named() {
        assert_eq!(frame_steps(10, 90, 5), vec![10, 30, 50, 70, 90]);
        assert_eq!(frame_steps(10, 12, 5), vec![10, 11, 11, 12, 12]);
        assert_eq!(frame_steps(4, 9, 1), vec![9]);
        assert_eq!(frames_for(10.0, 4.0), Ok(40));
        assert!(frames_for(0.0, 4.0).unwrap_err().contains("frame rate 0"));
        assert!(frames_for(10.0, 0.0).unwrap_err().contains("length 0 s"));
        assert!(frames_for(10.0, f64::NAN).is_err());
    }
}
