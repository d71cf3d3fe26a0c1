//! The page: restores the link it was opened with, starts the loading and the inference
//! scheduler, keeps the URL in sync, and lays out the panels.

use super::{
    AgentPanel, ComparePanel, FuturesPanel, Help, InfluencePanel, Legend, LinkMessages, MapView, ModelPanel,
    PlotsPanel, ReportPanel, RerunPanel, ScenePicker, ShareBar, Timeline,
};
use crate::analysis::{Analysis, Loaded};
use crate::scheduler;
use crate::share::{Layout, ShareState};
use leptos::prelude::*;

fn location_hash() -> String {
    web_sys::window().and_then(|w| w.location().hash().ok()).unwrap_or_default()
}

/// Whether a key event comes from a text field (which keeps its keys).
fn from_text_field(ev: &web_sys::KeyboardEvent) -> bool {
    ev.target()
        .and_then(|t| wasm_bindgen::JsCast::dyn_into::<web_sys::Element>(t).ok())
        .is_some_and(|e| matches!(e.tag_name().as_str(), "INPUT" | "SELECT" | "TEXTAREA"))
}

#[component]
pub fn App() -> impl IntoView {
    let (initial, mut problems) = ShareState::parse(&location_hash());
    let a = Analysis::new(&initial);
    provide_context(a);

    a.load_scenes();
    a.load_report();
    scheduler::start_webgpu(a);
    scheduler::warm_up_webgpu(a);
    a.load_models();
    Effect::new(move |_| a.fetch_selected_weights());
    Effect::new(move |_| a.open_linked_scene());
    // Link problems known before any fetch.
    if !problems.is_empty() {
        a.link_problems.update(|p| p.append(&mut problems));
    }
    scheduler::schedule_inference(a);
    // The URL always encodes the state.
    Effect::new(move |_| {
        let _span = crate::perf::span("st:effect:url");
        a.track_share_state();
        a.write_url();
    });

    // A link pasted into the address bar, or Back and Forward: restored in place.
    let popstate = window_event_listener(leptos::ev::popstate, move |_| a.restore_link(&location_hash()));
    on_cleanup(move || popstate.remove());

    let handle = window_event_listener(leptos::ev::keydown, move |ev| {
        if !from_text_field(&ev) && a.key(&ev.key()) {
            ev.prevent_default();
        }
    });
    on_cleanup(move || handle.remove());

    let side_by_side = move || a.layout.get() == Layout::SideBySide && a.selected_models.get().len() == 2;

    view! {
        <div class="layout">
            <aside class="sidebar">
                <h1>"Scene Transformer"</h1>
                <div class="muted">"Joint motion prediction, in the browser. Press ? for help."</div>
                <LinkMessages />
                <ModelPanel />
                <ScenePicker />
                <ReportPanel />
                <Legend />
            </aside>
            <main class="main">
                <div class="maps" class:side=side_by_side>
                    <div class="map">
                        <MapView map_id="map" model_index=move || if side_by_side() { Some(0) } else { None } />
                        {move || match a.loaded.get() {
                            Loaded::Loading(id) => view! { <div class="overlay">"Loading " {id} "…"</div> }.into_any(),
                            Loaded::Failed(e) => view! { <div class="overlay error" id="scene-error">{e}</div> }.into_any(),
                            _ => ().into_any(),
                        }}
                    </div>
                    <Show when=side_by_side>
                        <div class="map">
                            <MapView map_id="map-2" model_index=move || Some(1) />
                        </div>
                    </Show>
                </div>
                <Timeline />
            </main>
            <aside class="panel">
                <ShareBar />
                <AgentPanel />
                <FuturesPanel />
                <ComparePanel />
                <InfluencePanel />
                <RerunPanel />
                <PlotsPanel />
            </aside>
            <Help />
        </div>
    }
}
