//! Timeline: scrub and play the observed and future steps (space plays, arrows step), and record
//! the play as a WebM video ([`crate::video`]) at a frame rate and length the user picks.

use crate::analysis::Analysis;
use crate::video::{self, Recorder};
use leptos::prelude::*;
use std::cell::Cell;
use std::rc::Rc;
use std::time::Duration;

/// Records the maps while the time step goes through `steps`, one per frame at `fps` by the clock,
/// then puts the step back and offers the video as `name`; `report` hears the state.
fn record_video(
    a: Analysis,
    steps: Vec<usize>,
    fps: f64,
    name: String,
    report: impl Fn(String, Option<String>) + Copy + 'static,
) -> Result<(), String> {
    let restore = a.step.get_untracked();
    let frames = steps.len();
    let seconds = frames as f64 / fps;
    // Frames that showed a new step (fewer than `frames` where the page was too busy for some).
    let drawn = Rc::new(Cell::new(0usize));
    let counted = drawn.clone();
    let recorder = Rc::new(Recorder::start(fps, move |result| {
        let outcome = result.and_then(|blob| {
            let bytes = blob.size();
            crate::figure::download_blob(&name, &blob).map(|()| bytes)
        });
        match outcome {
            Ok(bytes) => report(
                "done".into(),
                Some(
                    serde_json::json!({ "frames": frames, "drawn": counted.get(), "fps": fps, "seconds": seconds, "bytes": bytes })
                        .to_string(),
                ),
            ),
            Err(e) => report(format!("error: {e}"), None),
        }
    })?);
    report("recording".into(), None);
    // Frames go by the clock, not by the ticks: a tick the loaded page runs late shows the step
    // due at that moment (skipping the ones it missed), so the video lasts as long as asked.
    let started = js_sys::Date::now();
    let shown = Rc::new(Cell::new(None::<usize>));
    let handle: Rc<Cell<Option<IntervalHandle>>> = Rc::default();
    let tick = {
        let (handle, recorder) = (handle.clone(), recorder.clone());
        move || {
            let k = ((js_sys::Date::now() - started) / 1000.0 * fps) as usize;
            // Every tick copies what the maps show now, so the stream has a frame at every
            // moment, the last one included, however late the page draws.
            recorder.copy_frame();
            if k >= steps.len() {
                if let Some(h) = handle.take() {
                    h.clear();
                }
                // The last copy is encoded within a frame; then the recording ends.
                let recorder = recorder.clone();
                set_timeout(move || recorder.stop(), Duration::from_secs_f64(1.0 / fps));
                a.step.set(restore);
                return;
            }
            if shown.replace(Some(k)) == Some(k) {
                return;
            }
            drawn.set(drawn.get() + 1);
            a.step.set(steps[k]);
            // The maps draw the step in the next animation frame; copy it in the one after.
            let recorder = recorder.clone();
            request_animation_frame(move || request_animation_frame(move || recorder.copy_frame()));
        }
    };
    // Twice a frame, so that each frame's step is shown within half a frame of its time.
    let interval = set_interval_with_handle(tick, Duration::from_secs_f64(0.5 / fps)).map_err(|e| format!("{e:?}"))?;
    handle.set(Some(interval));
    Ok(())
}

#[component]
pub fn Timeline() -> impl IntoView {
    let a = expect_context::<Analysis>();
    let timing = move || a.scene().map(|s| s.timing);

    // One tick per scene step while playing; stops at the last step.
    let dt_ms = move || timing().map_or(100, |t| (t.dt * 1000.0).round().max(10.0) as u64);
    Effect::new(move |prev: Option<Option<IntervalHandle>>| {
        if let Some(Some(handle)) = prev {
            handle.clear();
        }
        if !a.playing.get() {
            return None;
        }
        let last = timing().map_or(0, |t| t.num_steps.saturating_sub(1));
        set_interval_with_handle(
            move || {
                let s = a.step.get_untracked();
                if s >= last {
                    a.playing.set(false);
                } else {
                    a.step.set(s + 1);
                }
            },
            Duration::from_millis(dt_ms()),
        )
        .ok()
    });

    let toggle = move |_| {
        if let Some(t) = timing() {
            a.toggle_play(t.num_steps.saturating_sub(1));
        }
    };

    // Recording: frame rate, length, state (read by the end-to-end tests) and what it made.
    let (fps, set_fps) = signal(10.0f64);
    let (seconds, set_seconds) = signal(4.0f64);
    let (record_state, set_record_state) = signal(String::from("idle"));
    let (record_summary, set_record_summary) = signal(String::new());
    let report = move |state: String, summary: Option<String>| {
        set_record_state.set(state);
        if let Some(s) = summary {
            set_record_summary.set(s);
        }
    };
    let record = move |_| {
        let (Some(t), Some(scene)) = (timing(), a.scene_untracked()) else { return };
        let (fps, seconds) = (fps.get_untracked(), seconds.get_untracked());
        let frames = match video::frames_for(fps, seconds) {
            Ok(n) => n,
            Err(e) => return report(format!("error: {e}"), None),
        };
        let last = t.num_steps.saturating_sub(1);
        let from = a.step.get_untracked();
        let from = if from >= last { t.current_step.min(last) } else { from };
        a.playing.set(false);
        let name = crate::figure::safe_file_name(&format!("{}-steps{from}-{last}.webm", scene.id));
        if let Err(e) = record_video(a, video::frame_steps(from, last, frames), fps, name, report) {
            report(format!("error: {e}"), None);
        }
    };
    let number = |ev: &leptos::ev::Event| event_target_value(ev).parse::<f64>().unwrap_or(f64::NAN);

    view! {
        <div class="timeline">
            <button id="play" on:click=toggle disabled=move || a.scene().is_none()>
                {move || if a.playing.get() { "Pause" } else { "Play" }}
            </button>
            <input
                id="timeline"
                type="range"
                min="0"
                max=move || timing().map_or(0, |t| t.num_steps.saturating_sub(1)).to_string()
                prop:value=move || a.step.get().to_string()
                on:input=move |ev| {
                    if let Ok(s) = event_target_value(&ev).parse::<usize>() {
                        a.step.set(s);
                    }
                }
            />
            <span class="step" id="step-label" class:future=move || timing().is_some_and(|t| a.step.get() > t.current_step)>
                {move || match timing() {
                    None => String::new(),
                    Some(t) => {
                        let s = a.step.get();
                        let rel = (s as f32 - t.current_step as f32) * t.dt;
                        let phase = if s > t.current_step { "future" } else { "observed" };
                        format!("step {s}/{} · t = {rel:+.1} s · {phase}", t.num_steps - 1)
                    }
                }}
            </span>
            <span
                id="record"
                class="record"
                title="Record the timeline from this step to the last as a WebM video of every map (side by side when two are shown)"
                data-state=move || record_state.get()
                data-summary=move || record_summary.get()
            >
                <input id="record-fps" type="number" min="1" max=video::MAX_FPS.to_string() step="1"
                    prop:value=move || fps.get().to_string() on:change=move |ev| set_fps.set(number(&ev)) />
                " fps "
                <input id="record-seconds" type="number" min="0.5" max=video::MAX_SECONDS.to_string() step="0.5"
                    prop:value=move || seconds.get().to_string() on:change=move |ev| set_seconds.set(number(&ev)) />
                " s "
                <button id="record-webm" on:click=record
                    disabled=move || a.scene().is_none() || record_state.get() == "recording">"WebM"</button>
                {move || {
                    let s = record_state.get();
                    (s.starts_with("error") || s == "recording").then(|| view! { <span class="record-state">{s}</span> })
                }}
            </span>
        </div>
    }
}
