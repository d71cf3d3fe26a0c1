//! The keys and gestures, shown with `?`.

use crate::analysis::Analysis;
use leptos::prelude::*;

#[component]
pub fn Help() -> impl IntoView {
    let a = expect_context::<Analysis>();
    view! {
        <Show when=move || a.show_help.get()>
            <div class="help" id="help" on:click=move |_| a.show_help.set(false)>
                <div class="help-box">
                    <h2>"Keys and gestures"</h2>
                    <dl>
                        <dt>"Space"</dt><dd>"play / pause"</dd>
                        <dt>"← →"</dt><dd>"one step back / forward"</dd>
                        <dt>"F"</dt><dd>"fit the scene"</dd>
                        <dt>"?"</dt><dd>"this help (Esc closes)"</dd>
                        <dt>"drag ★"</dt><dd>"move a goal: the goal-conditioned prediction reruns"</dd>
                        <dt>"click an agent"</dt><dd>"select it (its goal star appears; its mode cycles in the panel)"</dd>
                        <dt>"drag the map"</dt><dd>"pan; wheel zooms; double-click fits"</dd>
                    </dl>
                </div>
            </div>
        </Show>
    }
}
