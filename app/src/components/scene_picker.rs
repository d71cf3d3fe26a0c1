//! The list of the server's scenes (source, agents, duration) with a search box, and a button to
//! open a scene file from disk (binary or JSON, validated).

use crate::analysis::Analysis;
use crate::api;
use leptos::prelude::*;
use leptos::task::spawn_local;
use scene::listing::SceneListItem;
use wasm_bindgen::JsCast;

#[component]
pub fn ScenePicker() -> impl IntoView {
    let a = expect_context::<Analysis>();
    let (search, set_search) = signal(String::new());
    let (file_error, set_file_error) = signal(None::<String>);
    let on_file = move |ev: leptos::ev::Event| {
        let Some(input) = ev.target().and_then(|t| t.dyn_into::<web_sys::HtmlInputElement>().ok()) else { return };
        let Some(file) = input.files().and_then(|f| f.get(0)) else { return };
        let name = file.name();
        let promise = file.array_buffer();
        spawn_local(async move {
            match wasm_bindgen_futures::JsFuture::from(promise).await {
                Ok(buffer) => {
                    let bytes = js_sys::Uint8Array::new(&buffer).to_vec();
                    match api::decode_scene_file(&name, &bytes) {
                        Ok(scene) => {
                            set_file_error.set(None);
                            a.open_file(scene);
                        }
                        Err(e) => set_file_error.set(Some(e)),
                    }
                }
                Err(_) => set_file_error.set(Some(format!("{name}: the browser could not read the file"))),
            }
        });
    };
    let matches = move |item: &SceneListItem| {
        let q = search.get().to_lowercase();
        let s = &item.summary;
        q.split_whitespace().all(|w| {
            s.id.to_lowercase().contains(w)
                || s.source.as_str().to_lowercase().contains(w)
                || s.map_id.as_deref().is_some_and(|m| m.to_lowercase().contains(w))
        })
    };
    view! {
        <section>
            <h2>"Scenes"</h2>
            <div class="row">
                <input id="scene-search" type="search" placeholder="search id, source, map"
                    prop:value=move || search.get()
                    on:input=move |ev| set_search.set(event_target_value(&ev)) />
            </div>
            <label class="file">
                "Open a scene file… "
                <input id="scene-file" type="file" accept=".scene,.json,application/json" on:change=on_file />
            </label>
            {move || file_error.get().map(|e| view! { <div class="error" id="file-error">{e}</div> })}
            {move || match a.scenes.get() {
                None => view! { <div class="muted">"Loading scenes…"</div> }.into_any(),
                Some(Err(e)) => view! { <div class="error">"Cannot list scenes: " {e}</div> }.into_any(),
                Some(Ok(list)) if list.is_empty() => view! { <div class="muted">"The server has no scenes."</div> }.into_any(),
                Some(Ok(list)) => {
                    let shown: Vec<SceneListItem> = list.into_iter().filter(|i| matches(i)).collect();
                    if shown.is_empty() {
                        return view! { <div class="muted">"No scene matches."</div> }.into_any();
                    }
                    view! {
                        <ul class="scene-list" id="scene-list">
                            {shown
                                .into_iter()
                                .map(|item| {
                                    let s = item.summary.clone();
                                    let id = s.id.clone();
                                    let id_for_class = id.clone();
                                    let id_attr = id.clone();
                                    view! {
                                        <li
                                            data-scene-id=id_attr
                                            class:selected=move || a.selected_scene.get().as_deref() == Some(id_for_class.as_str())
                                            on:click=move |_| a.select_scene(item.clone())
                                        >
                                            <div>{id}</div>
                                            <div class="meta">
                                                {format!(
                                                    "{} · {} agents · {:.1} s",
                                                    s.source.as_str(),
                                                    s.num_agents,
                                                    s.duration_s,
                                                )}
                                            </div>
                                        </li>
                                    }
                                })
                                .collect_view()}
                        </ul>
                    }
                    .into_any()
                }
            }}
        </section>
    }
}
