//! What the colours of the map mean.

use crate::palette;
use leptos::prelude::*;
use scene::AgentKind;

#[component]
pub fn Legend() -> impl IntoView {
    let rows = AgentKind::ALL
        .iter()
        .map(|k| (palette::agent(*k), k.as_str()))
        .chain([
            (palette::AV, "AV (outlined)"),
            (palette::CONDITIONED, "conditioned (future shown)"),
            (palette::REMOVED, "removed (✕)"),
            (palette::OVERLAP, "overlapping futures (dashed)"),
            (palette::STAR, "goal star"),
        ])
        .map(|(color, label)| {
            view! {
                <span class="swatch" style=format!("background:{color}")></span>
                <span>{label}</span>
            }
        })
        .collect_view();
    view! {
        <div class="legend">{rows}</div>
        <div class="muted" style="margin-top:6px">
            "Futures: one colour per future index (the same colour is one joint future), opacity by score; dotted white: recorded future; dotted violet: the simulator's re-run of the current edit."
        </div>
    }
}
