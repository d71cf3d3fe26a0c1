//! The Scene Transformer analysis app (Leptos, client-side rendered).
//!
//! [`App`] lists the server's scenes ([`components::ScenePicker`]), draws the chosen one on a
//! canvas ([`components::MapView`], drawing in [`draw`], world-to-screen mapping in [`view`]) and
//! plays it with a timeline ([`components::Timeline`]). The state and what the user can do with
//! it are [`analysis::Analysis`]; [`scheduler`] decides when [`inference`] runs (through
//! `model::predict`, in the [`worker`] or on the page). Talking to the server is [`api`]'s job;
//! components never fetch by themselves.

pub mod analysis;
pub mod api;
pub mod components;
pub mod draw;
pub mod figure;
pub mod imports;
pub mod inference;
pub mod palette;
pub mod perf;
pub mod plots;
pub mod query;
pub mod scheduler;
pub mod share;
pub mod video;
pub mod view;
pub mod worker;

pub use components::App;

#[cfg(target_family = "wasm")]
unsafe extern "C" {
    /// Synthesised by the wasm linker: runs every static constructor (burn's cubecl registers
    /// its kernels' parts through `inventory`).
    fn __wasm_call_ctors();
}

/// Runs the static constructors, once, from `main`. Without an explicit call the linker treats
/// the binary as a "command" and wraps *every* export in a call to all the constructors: every
/// event handler, animation frame and future the page polls paid for them again (measured with
/// `bench_app --profile`: `__wasm_call_ctors` and `inventory` were the top self time of a drag).
/// With the call in the binary, the linker leaves the exports alone.
pub fn run_constructors_once() {
    #[cfg(target_family = "wasm")]
    // SAFETY: called first thing in `main`, before any other code of this module runs; the
    // constructors only register plain data (inventory's are idempotent).
    unsafe {
        __wasm_call_ctors();
    }
}
