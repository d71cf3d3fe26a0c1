//! The share link of the state now, with a button that copies it.

use crate::analysis::Analysis;
use leptos::prelude::*;
use leptos::task::spawn_local;

/// The page URL with `fragment`.
pub fn link_with(fragment: &str) -> String {
    let Some(window) = web_sys::window() else { return String::new() };
    let loc = window.location();
    let base = format!(
        "{}{}{}",
        loc.origin().unwrap_or_default(),
        loc.pathname().unwrap_or_default(),
        loc.search().unwrap_or_default()
    );
    format!("{base}#{fragment}")
}

#[component]
pub fn ShareBar() -> impl IntoView {
    let a = expect_context::<Analysis>();
    let (copied, set_copied) = signal(None::<String>);
    let link = move || {
        let _span = crate::perf::span("st:render:share");
        a.track_share_state();
        link_with(&a.share_state().to_fragment())
    };
    let copy = move |_| {
        let text = link();
        let Some(w) = web_sys::window() else { return };
        let promise = w.navigator().clipboard().write_text(&text);
        spawn_local(async move {
            match wasm_bindgen_futures::JsFuture::from(promise).await {
                Ok(_) => set_copied.set(Some("Link copied.".into())),
                Err(_) => set_copied.set(Some("The browser refused the clipboard: copy the link from the box.".into())),
            }
        });
    };
    view! {
        <section>
            <h2>"Share"</h2>
            <div class="row">
                <input id="share-link" readonly prop:value=link on:focus=|ev| {
                    if let Some(t) = ev.target().and_then(|t| wasm_bindgen::JsCast::dyn_into::<web_sys::HtmlInputElement>(t).ok()) {
                        t.select();
                    }
                } />
                <button id="copy-link" on:click=copy>"Copy link"</button>
            </div>
            <div class="muted" id="copy-status">{move || copied.get()}</div>
        </section>
    }
}
