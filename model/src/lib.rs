//! Scene Transformer (Ngiam et al., ICLR 2022): the model, and the scene format every crate of the
//! workspace speaks ([`scene`]). Compiles natively and for `wasm32-unknown-unknown`: nothing here
//! touches files, threads or the network.

pub mod scene;

pub use scene::{Scene, SceneSource, Timing};
