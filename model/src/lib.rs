//! Scene Transformer (Ngiam et al., ICLR 2022) in burn. Compiles natively and for
//! `wasm32-unknown-unknown`: nothing here touches files, threads or the network. It reads and
//! writes the [`scene`] crate's format and nothing else of ours.
//!
//! The folders follow the data flow, and keep the paper apart from what this project adds:
//!
//! | folder | what | from |
//! |---|---|---|
//! | [`input`] | scene → tensors: [`input::features`], [`input::frame`], [`input::masks`] (MP, CMP, GCP), [`input::batch`], [`input::InputConfig`] | the paper (Methods, Appendix) |
//! | [`input::anchors`] | one anchor per future from the visible steps and the lane graph | **ours**, not in the paper |
//! | [`nn`] | the network: layers A–Z2, [`nn::encoder`], [`nn::decoder`], [`nn::scene_transformer`], [`nn::loss`], [`nn::flops`] | the paper (the anchored decoder output is ours) |
//! | [`output`] | tensors → results: [`output::forecast`], [`output::metrics`] (Waymo's), [`output::overlap`], [`output::baseline`] | the paper's evaluation |
//! | [`artifact`] | what is stored and shipped: [`artifact::weights`], [`artifact::model_card`], [`artifact::listing`] | ours |
//!
//! [`predict`] is the one host pipeline (features → batch → forward → read-back → forecast) that
//! evaluation, the page and the inference worker all use; [`config::ModelConfig`] the sizes with
//! the input settings nested ([`input::InputConfig`]).

pub mod artifact;
pub mod config;
pub mod input;
pub mod nn;
pub mod output;
pub mod predict;

pub use config::ModelConfig;
pub use nn::scene_transformer::{SceneTransformer, SceneTransformerInput, SceneTransformerOutput};
