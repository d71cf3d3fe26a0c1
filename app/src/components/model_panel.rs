//! Models (with weights download progress and their source), the backend in use with the last
//! inference time and a switch, the comparison layout and the drawing toggles.

use crate::analysis::{Analysis, WeightsState};
use crate::api::WeightsSource;
use crate::inference::{Backend, GpuStatus};
use crate::scheduler::Warmup;
use crate::share::Layout;
use leptos::prelude::*;

fn mb(bytes: usize) -> String {
    format!("{:.1} MB", bytes as f64 / 1e6)
}

#[component]
pub fn ModelPanel() -> impl IntoView {
    let a = expect_context::<Analysis>();
    let models = move || {
        match a.models.get() {
        None => view! { <div class="muted">"Loading models…"</div> }.into_any(),
        Some(Err(e)) => view! { <div class="error">"Cannot list models: " {e}</div> }.into_any(),
        Some(Ok(list)) if list.is_empty() => {
            view! { <div class="error" id="no-models">"The server has no models: nothing to predict with."</div> }.into_any()
        }
        Some(Ok(list)) => view! {
            <ul class="model-list" id="model-list">
                {list
                    .into_iter()
                    .map(|m| {
                        let id = m.card.id.clone();
                        let id2 = id.clone();
                        let id3 = id.clone();
                        let checked = move || a.selected_models.get().contains(&id2);
                        let status = move || match a.weights.get().get(&id3) {
                            None => String::new(),
                            Some(WeightsState::Downloading { bytes, total }) => {
                                format!("downloading {} / {}", mb(*bytes), mb(*total))
                            }
                            Some(WeightsState::Ready(WeightsSource::Cache)) => "ready (from the browser cache)".into(),
                            Some(WeightsState::Ready(WeightsSource::Network)) => "ready (downloaded)".into(),
                            Some(WeightsState::Failed(e)) => format!("failed: {e}"),
                        };
                        let progress = {
                            let id4 = id.clone();
                            move || match a.weights.get().get(&id4) {
                                Some(WeightsState::Downloading { bytes, total }) if *total > 0 => {
                                    Some(view! { <progress max=total.to_string() value=bytes.to_string()></progress> })
                                }
                                _ => None,
                            }
                        };
                        let state_attr = {
                            let id5 = id.clone();
                            move || match a.weights.get().get(&id5) {
                                Some(WeightsState::Ready(WeightsSource::Cache)) => "cache",
                                Some(WeightsState::Ready(WeightsSource::Network)) => "network",
                                Some(WeightsState::Downloading { .. }) => "downloading",
                                Some(WeightsState::Failed(_)) => "failed",
                                None => "",
                            }
                        };
                        let id_attr = id.clone();
                        let id_box = format!("model-{id}");
                        view! {
                            <li data-model-id=id_attr data-weights=state_attr>
                                <label>
                                    <input type="checkbox" id=id_box prop:checked=checked
                                        on:change=move |_| a.toggle_model(id.clone()) />
                                    <strong>{m.card.id.clone()}</strong>
                                    {format!(" · {:?} · {} · {} params · {}", m.card.loss, m.card.preset, m.card.parameters, mb(m.size_bytes))}
                                </label>
                                <div class="meta">{status}</div>
                                {progress}
                            </li>
                        }
                    })
                    .collect_view()}
            </ul>
        }
        .into_any(),
    }
    };
    let backend_text = move || {
        let round = a.round.get();
        let ms: Vec<String> = round.predictions.iter().map(|p| format!("{} {:.0} ms", p.model, p.ms)).collect();
        match a.backend.get() {
            None => "starting WebGPU…".to_string(),
            Some(b) => {
                let mut s = b.label().to_string();
                if b == Backend::Cpu {
                    match round.predictions.first().map(|p| p.in_worker) {
                        Some(true) => s.push_str(" (flex, in a Web Worker)"),
                        Some(false) => match a.service.get_value().cpu_in_worker() {
                            Err(why) => s.push_str(&format!(" (flex, on the page's thread: the worker failed: {why})")),
                            _ => s.push_str(" (flex, on the page's thread)"),
                        },
                        None => {}
                    }
                }
                if !ms.is_empty() {
                    s.push_str(&format!(" · last inference {}", ms.join(", ")));
                }
                s
            }
        }
    };
    let gpu_note = move || match (a.gpu.get(), a.gpu_warmup.get()) {
        (GpuStatus::Unavailable(reason), _) => Some(format!("WebGPU unavailable ({reason}): running on the CPU.")),
        (GpuStatus::Ready, Warmup::Running) => {
            Some("WebGPU is warming up (its first run compiles every kernel, once); the CPU answers meanwhile.".into())
        }
        (GpuStatus::Ready, Warmup::Done { warmup_ms, webgpu_ms, cpu_ms, switched }) => Some(match (switched, cpu_ms) {
            (true, _) => {
                format!("WebGPU warmed up in {:.1} s; a run takes {webgpu_ms:.0} ms there.", warmup_ms / 1000.0)
            }
            (false, Some(cpu)) if webgpu_ms >= cpu => format!(
                "WebGPU warmed up in {:.1} s but is slower here ({webgpu_ms:.0} ms a run against {cpu:.0} ms on the CPU; a software adapter?): staying on the CPU. The menu switches.",
                warmup_ms / 1000.0
            ),
            _ => format!("WebGPU warmed up in {:.1} s ({webgpu_ms:.0} ms a run).", warmup_ms / 1000.0),
        }),
        (GpuStatus::Ready, Warmup::Failed(e)) => {
            Some(format!("WebGPU failed on its first run ({e}): staying on the CPU."))
        }
        _ => None,
    };
    view! {
        <section>
            <h2>"Models"</h2>
            {models}
            <div class="row">
                <label>"Backend "
                    <select id="backend-select"
                        prop:value=move || match a.backend.get() { Some(Backend::WebGpu) => "webgpu", _ => "cpu" }
                        on:change=move |ev| a.choose_backend(&event_target_value(&ev))>
                        <option value="webgpu" disabled=move || a.gpu.get() != GpuStatus::Ready>"WebGPU"</option>
                        <option value="cpu">"CPU (flex)"</option>
                    </select>
                </label>
            </div>
            <div id="backend" class="backend"
                data-backend=move || a.backend.get().map(|b| b.label()).unwrap_or("")
                data-busy=move || a.busy.get().to_string()
                data-gpu-warmup=move || match a.gpu_warmup.get() {
                    Warmup::NotStarted => "",
                    Warmup::Running => "running",
                    Warmup::Done { .. } => "done",
                    Warmup::Failed(_) => "failed",
                }
                data-thread=move || a.round.with(|r| r.predictions.first().map(|p| if p.in_worker { "worker" } else { "page" }).unwrap_or(""))
            >{backend_text}</div>
            {move || gpu_note().map(|n| view! { <div class="muted" id="gpu-note">{n}</div> })}
            {move || a.inference_error.get().map(|e| view! { <div class="error" id="inference-error">{e}</div> })}
            <div class="row">
                <label>"Compare "
                    <select id="layout"
                        prop:value=move || if a.layout.get() == Layout::SideBySide { "side" } else { "overlay" }
                        on:change=move |ev| a.layout.set(if event_target_value(&ev) == "side" { Layout::SideBySide } else { Layout::Overlay })>
                        <option value="overlay">"overlaid (second model dashed)"</option>
                        <option value="side">"side by side"</option>
                    </select>
                </label>
            </div>
            <div class="row">
                <label><input type="checkbox" id="show-truth" prop:checked=move || a.show_truth.get()
                    on:change=move |_| a.show_truth.update(|v| *v = !*v) />" recorded future"</label>
                <label><input type="checkbox" id="show-uncertainty" prop:checked=move || a.show_uncertainty.get()
                    on:change=move |_| a.show_uncertainty.update(|v| *v = !*v) />" uncertainty"</label>
                <label title="What the simulator says the others would have done: the scene re-run with the edited agent on its new future (synthetic scenes)">
                    <input type="checkbox" id="show-rerun" prop:checked=move || a.show_rerun.get()
                    on:change=move |_| a.show_rerun.update(|v| *v = !*v) />" simulator's re-run"</label>
            </div>
        </section>
    }
}
