//! Scene → the model's tensors, as the paper's Methods describe them: the scene-centric frame
//! ([`frame`]), the per-agent-step, per-polyline-point and per-signal-step features
//! ([`features`]), the task masks MP, CMP and GCP ([`masks`]), padding into a batch ([`batch`]),
//! and the settings of it all ([`InputConfig`]).
//!
//! **Ours, not the paper's:** [`anchors`] (one anchor per future from an agent's visible steps,
//! and with [`InputConfig::lane_anchors`] along its routes through the lane graph,
//! [`anchors::lane_graph`]), which an anchored decoder predicts offsets from. They read only
//! what every task shows, so the masks' no-leakage property holds for them too.

pub mod anchors;
pub mod batch;
mod config;
pub mod features;
pub mod frame;
pub mod masks;

pub use config::InputConfig;
