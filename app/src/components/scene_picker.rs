//! The list of the server's scenes (source, agents, duration) with a search box, a button to
//! open a scene file from disk (binary or JSON, validated), and one to open dataset files (WOMD
//! Scenario TFRecords; INTERACTION CSVs with their map; AV2 scenarios with their map archive),
//! whose scenarios are listed below as the importer worker reads them.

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
    let on_dataset = move |ev: leptos::ev::Event| {
        let Some(input) = ev.target().and_then(|t| t.dyn_into::<web_sys::HtmlInputElement>().ok()) else { return };
        let Some(list) = input.files() else { return };
        let files: Vec<web_sys::File> = (0..list.length()).filter_map(|i| list.get(i)).collect();
        a.import_files(files);
        // The same file can be opened again.
        input.set_value("");
    };
    // Dataset files dropped on the scene list go the same way (`DataTransfer` read through
    // `Reflect`: web-sys's own binding would need another feature).
    let on_drop = move |ev: leptos::ev::DragEvent| {
        ev.prevent_default();
        let list = js_sys::Reflect::get(&ev, &"dataTransfer".into())
            .and_then(|t| js_sys::Reflect::get(&t, &"files".into()))
            .ok()
            .and_then(|f| f.dyn_into::<web_sys::FileList>().ok());
        if let Some(list) = list {
            a.import_files((0..list.length()).filter_map(|i| list.get(i)).collect());
        }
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
        <section id="scene-picker" on:dragover=|ev: leptos::ev::DragEvent| ev.prevent_default() on:drop=on_drop>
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
            <label class="file">
                "Open a dataset file (or drop it here)… "
                <input id="dataset-file" type="file" multiple on:change=on_dataset />
            </label>
            {move || a.awaiting_file.get().map(|(file, scene)| view! {
                <div class="error" id="link-file-prompt">
                    "This link shows " {scene} " of your file " <b>{file}</b> ": open that file (“Open a dataset file…”)."
                </div>
            })}
            {move || a.imports.get().error.map(|e| view! { <div class="error" id="import-error">{e}</div> })}
            <ImportedFiles />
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

/// The dataset files opened on the page: each with its listing's progress, the records that could
/// not be listed, and its scenarios (click to open).
#[component]
fn ImportedFiles() -> impl IntoView {
    let a = expect_context::<Analysis>();
    move || {
        let state = a.imports.get();
        if state.files.is_empty() {
            return None;
        }
        let files = state
            .files
            .into_iter()
            .map(|f| {
                let status = match &f.finished {
                    None => format!("listing… {} scenarios so far", f.entries.len()),
                    Some(Ok(bytes)) => format!("{} scenarios in {:.1} MB", f.entries.len(), *bytes as f64 / 1e6),
                    Some(Err(why)) => format!("{} scenarios, then stopped: {why}", f.entries.len()),
                };
                let done = if f.finished.is_some() { "true" } else { "false" };
                let count = f.entries.len().to_string();
                let id = f.id;
                let picking = state.picking;
                view! {
                    <li class="imported-file" data-file=f.name.clone() data-finished=done data-scenarios=count>
                        <div>{f.name.clone()}</div>
                        <div class="meta">{status}</div>
                        {f.problems.iter().map(|p| view! { <div class="error import-problem">{p.clone()}</div> }).collect_view()}
                        <ul class="scene-list">
                            {f.entries
                                .into_iter()
                                .map(|e| {
                                    let offset = e.offset;
                                    let scene_id = e.scene_id.clone();
                                    let selected = move || {
                                        a.scene_file.get().is_some() && a.selected_scene.get().as_deref() == Some(scene_id.as_str())
                                    };
                                    let loading = picking == Some((id, offset));
                                    view! {
                                        <li data-scene-id=e.scene_id.clone() data-offset=offset.to_string()
                                            class:selected=selected
                                            on:click=move |_| a.pick_imported(id, offset)>
                                            <div>{e.scenario_id.clone()} {loading.then_some(" (importing…)")}</div>
                                            <div class="meta">{e.label.clone()}</div>
                                        </li>
                                    }
                                })
                                .collect_view()}
                        </ul>
                    </li>
                }
            })
            .collect_view();
        Some(view! { <ul class="imported-files" id="imported-list">{files}</ul> })
    }
}
