//! The app's components. [`App`] owns the state and hands small `Copy` signals to the children.

mod map_view;
mod scene_picker;
mod timeline;

pub use map_view::MapView;
pub use scene_picker::ScenePicker;
pub use timeline::Timeline;

use crate::api;
use leptos::prelude::*;
use leptos::task::spawn_local;
use model::Scene;
use std::sync::Arc;

/// State of the scene being viewed.
#[derive(Clone, Debug)]
pub enum Loaded {
    Nothing,
    Loading(String),
    Ready(Arc<Scene>),
    Failed(String),
}

#[component]
pub fn App() -> impl IntoView {
    let scene_list = LocalResource::new(api::list_scenes);
    let (selected, set_selected) = signal(None::<String>);
    let (loaded, set_loaded) = signal(Loaded::Nothing);
    let (step, set_step) = signal(0usize);

    // Fetch the chosen scene; a late answer for a scene no longer selected is dropped.
    let select = move |id: String| {
        set_selected.set(Some(id.clone()));
        set_loaded.set(Loaded::Loading(id.clone()));
        spawn_local(async move {
            let result = api::fetch_scene(&id).await;
            if selected.get_untracked().as_deref() != Some(id.as_str()) {
                return;
            }
            match result {
                Ok(scene) => {
                    set_step.set(scene.timing.current_step);
                    set_loaded.set(Loaded::Ready(Arc::new(scene)));
                }
                Err(e) => set_loaded.set(Loaded::Failed(e)),
            }
        });
    };

    // Open the first scene once the list arrives.
    Effect::new(move |_| {
        if let Some(Ok(list)) = scene_list.get()
            && selected.get_untracked().is_none()
            && let Some(first) = list.first()
        {
            select(first.summary.id.clone());
        }
    });

    let scene = Memo::new(move |_| match loaded.get() {
        Loaded::Ready(s) => Some(s),
        _ => None,
    });

    view! {
        <div class="layout">
            <aside class="sidebar">
                <h1>"Scene Transformer"</h1>
                <div class="muted">"Joint motion prediction, in the browser."</div>
                <ScenePicker scene_list=scene_list selected=selected on_select=select />
                <Legend />
            </aside>
            <main class="main">
                <div class="map">
                    <MapView scene=scene step=step />
                    {move || match loaded.get() {
                        Loaded::Loading(id) => view! { <div class="overlay">"Loading " {id} "…"</div> }.into_any(),
                        Loaded::Failed(e) => view! { <div class="overlay error" id="scene-error">{e}</div> }.into_any(),
                        _ => ().into_any(),
                    }}
                </div>
                <Timeline scene=scene step=step set_step=set_step />
            </main>
        </div>
    }
}

#[component]
fn Legend() -> impl IntoView {
    use crate::palette;
    use model::scene::AgentKind;
    let rows = AgentKind::ALL
        .iter()
        .map(|k| (palette::agent(*k), k.as_str()))
        .chain([(palette::AV, "AV (outlined)")])
        .map(|(color, label)| {
            view! {
                <span class="swatch" style=format!("background:{color}")></span>
                <span>{label}</span>
            }
        })
        .collect_view();
    view! {
        <div class="legend">{rows}</div>
        <div class="muted" style="margin-top:6px">"White outline: agents to predict. Drag to pan, wheel to zoom."</div>
    }
}
