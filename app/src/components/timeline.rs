//! Timeline: scrub and play the observed and future steps (space plays, arrows step).

use crate::analysis::Analysis;
use leptos::prelude::*;
use std::time::Duration;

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
        </div>
    }
}
