//! The served evaluation report (`server --reports DIR`): the model and task, and its scenes
//! worst first by minADE, each opened with the futures the report stored (no inference).

use crate::analysis::Analysis;
use crate::analysis::report::ReportState;
use leptos::prelude::*;

fn metres(v: Option<f64>) -> String {
    v.map_or("–".into(), |v| format!("{v:.2} m"))
}

#[component]
pub fn ReportPanel() -> impl IntoView {
    let a = expect_context::<Analysis>();
    let status = move || {
        let round = a.round.get();
        let stored = round.predictions.iter().any(|p| p.stored);
        let open = a.stored.with(|s| s.as_ref().map(|s| s.report.scene.clone()));
        match (open, stored) {
            (Some(id), true) => format!("{id}: the report's stored futures (nothing run)"),
            (Some(id), false) => format!("{id}: the query changed, the selected models run"),
            (None, _) => String::new(),
        }
    };
    move || match a.report.get() {
        ReportState::Loading | ReportState::None => ().into_any(),
        ReportState::Failed(e) => {
            view! { <section id="report"><h2>"Evaluation report"</h2><div class="error">{e}</div></section> }.into_any()
        }
        ReportState::Ready(index) => {
            let heading = format!(
                "{} · task {} · {} scenes, worst first by minADE@{}",
                index.model,
                index.task,
                index.scenes.len(),
                index.horizon
            );
            let rows = index
                .scenes
                .iter()
                .map(|e| {
                    let id = e.scene.clone();
                    let (id_click, id_class, id_attr) = (id.clone(), id.clone(), id.clone());
                    let ade = e.min_ade.map(|v| format!("{v:.4}")).unwrap_or_default();
                    view! {
                        <li
                            data-scene-id=id_attr
                            data-min-ade=ade
                            class:selected=move || a.stored.with(|s| s.as_ref().is_some_and(|s| s.report.scene == id_class))
                            on:click=move |_| a.open_report_scene(id_click.clone())
                        >
                            <div>{id}</div>
                            <div class="meta">
                                {format!(
                                    "minADE {} (cv {}) · minFDE {} · {} agents",
                                    metres(e.min_ade),
                                    metres(e.cv_min_ade),
                                    metres(e.min_fde),
                                    e.agents
                                )}
                            </div>
                        </li>
                    }
                })
                .collect_view();
            view! {
                <section id="report">
                    <h2>"Evaluation report"</h2>
                    <div class="muted">{heading}</div>
                    <div class="muted" id="report-status">{status}</div>
                    <ol class="scene-list" id="report-list">{rows}</ol>
                </section>
            }
            .into_any()
        }
    }
}
