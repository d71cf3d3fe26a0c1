//! What the link the page was opened with could not restore, until dismissed.

use crate::analysis::Analysis;
use leptos::prelude::*;

#[component]
pub fn LinkMessages() -> impl IntoView {
    let a = expect_context::<Analysis>();
    move || {
        let problems = a.link_problems.get();
        (!problems.is_empty()).then(|| {
            view! {
                <div class="link-error" id="link-error">
                    <strong>"This link could not be restored completely."</strong>
                    <ul>{problems.into_iter().map(|p| view! { <li>{p}</li> }).collect_view()}</ul>
                    <button on:click=move |_| a.link_problems.set(Vec::new())>"Dismiss"</button>
                </div>
            }
        })
    }
}
