//! The list of the server's scenes, with source, agent count and duration.

use crate::api::{ApiError, SceneListItem};
use leptos::prelude::*;

#[component]
pub fn ScenePicker(
    scene_list: LocalResource<Result<Vec<SceneListItem>, ApiError>>,
    selected: ReadSignal<Option<String>>,
    on_select: impl Fn(String) + Copy + Send + Sync + 'static,
) -> impl IntoView {
    move || match scene_list.get() {
        None => view! { <div class="muted">"Loading scenes…"</div> }.into_any(),
        Some(Err(e)) => view! { <div class="error">"Cannot list scenes: " {e}</div> }.into_any(),
        Some(Ok(list)) if list.is_empty() => view! { <div class="muted">"The server has no scenes."</div> }.into_any(),
        Some(Ok(list)) => view! {
            <ul class="scene-list" id="scene-list">
                {list
                    .into_iter()
                    .map(|item| {
                        let s = item.summary;
                        let id = s.id.clone();
                        let id_for_class = id.clone();
                        let id_for_click = id.clone();
                        let id_attr = id.clone();
                        view! {
                            <li
                                data-scene-id=id_attr
                                class:selected=move || selected.get().as_deref() == Some(id_for_class.as_str())
                                on:click=move |_| on_select(id_for_click.clone())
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
        .into_any(),
    }
}
