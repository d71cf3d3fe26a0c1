//! The Scene Transformer analysis app (Leptos, client-side rendered).
//!
//! [`App`] lists the server's scenes ([`components::ScenePicker`]), draws the chosen one on a
//! canvas ([`components::MapView`], drawing in [`draw`], world-to-screen mapping in [`view`]) and
//! plays it with a timeline ([`components::Timeline`]). Talking to the server is [`api`]'s job;
//! components never fetch by themselves.

pub mod api;
pub mod components;
pub mod draw;
pub mod inference;
pub mod palette;
pub mod perf;
pub mod plots;
pub mod query;
pub mod share;
pub mod view;
pub mod worker;

pub use components::App;
