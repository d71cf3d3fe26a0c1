//! The agents whose futures are shown, with their masks (predict / condition / remove), goals
//! and edits, and the buttons that edit the selected agent's future or reset the query.

use crate::analysis::Analysis;
use crate::query::AgentMode;
use leptos::prelude::*;

/// One row of the agent list: everything it shows, so that a row is rebuilt only when it changes.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
struct AgentRow {
    index: usize,
    id: String,
    kind: &'static str,
    is_av: bool,
    mode: AgentMode,
    /// The goal as shown (`★ x, y`).
    goal: Option<String>,
    edited: bool,
    dropped: bool,
}

#[component]
pub fn AgentPanel() -> impl IntoView {
    let a = expect_context::<Analysis>();
    let rows = Memo::new(move |_| {
        let _span = crate::perf::span("st:render:agents");
        let Some(scene) = a.scene() else { return Vec::new() };
        let query = a.query.get();
        let selected = a.selected_agent.get();
        let agents = Analysis::shown_agents(&scene, &query, selected);
        let slots: Vec<usize> = a.round.with(|r| r.predictions.first().map(|p| p.slots.clone()).unwrap_or_default());
        agents
            .into_iter()
            .map(|i| AgentRow {
                index: i,
                id: scene.agents[i].id.clone(),
                kind: scene.agents[i].kind.as_str(),
                is_av: scene.av == Some(i),
                mode: query.mode(i),
                goal: query.goals.get(&i).map(|g| format!("★ {:.1}, {:.1}", g[0], g[1])),
                edited: query.edited.contains_key(&i),
                dropped: !slots.is_empty() && !slots.contains(&i),
            })
            .collect::<Vec<_>>()
    });
    let row = move |r: AgentRow| {
        let i = r.index;
        let cycle = move |ev: leptos::ev::MouseEvent| {
            ev.stop_propagation();
            a.cycle_mode(i);
        };
        let clear_goal = move |ev: leptos::ev::MouseEvent| {
            ev.stop_propagation();
            a.clear_goal(i);
        };
        view! {
            <li data-agent-id=r.id.clone() data-agent-index=i.to_string() data-mode=r.mode.label()
                class:selected=move || a.selected_agent.get() == Some(i)
                on:click=move |_| a.selected_agent.set(Some(i))>
                <span class="agent-name">{format!("{}{}", r.id, if r.is_av { " (AV)" } else { "" })}</span>
                <span class="meta">{r.kind}</span>
                <button class=format!("mode {}", r.mode.label()) title="cycle predict → condition → remove" on:click=cycle>
                    {r.mode.label()}{if r.edited { " (edited)" } else { "" }}
                </button>
                {r.goal.map(|g| view! {
                    <span class="goal">{g}</span>
                    <button class="clear-goal" on:click=clear_goal>"✕"</button>
                })}
                {r.dropped.then(|| view! { <span class="meta">" not among the model's agents"</span> })}
            </li>
        }
    };
    let edit_label =
        move || if a.editing.get() { "Stop editing the future" } else { "Edit the selected agent's future" };
    view! {
        <section>
            <h2>"Agents"</h2>
            <div class="muted">"Click an agent on the map to add it. The mode button cycles predict / condition / remove."</div>
            <ul class="agent-list" id="agents">
                // Keyed by the whole row: a goal drag rebuilds the AV's row only.
                <For each=move || rows.get() key=|r| r.clone() children=row />
            </ul>
            <div class="row">
                <button id="edit-future" disabled=move || a.selected_agent.get().is_none()
                    on:click=move |_| a.editing.update(|e| *e = !*e)>{edit_label}</button>
                <button id="reset-query" on:click=move |_| a.reset_query()>"Reset"</button>
            </div>
        </section>
    }
}
