//! Scene Transformer (Ngiam et al., ICLR 2022): the model, and the scene format every crate of the
//! workspace speaks ([`scene`]). Compiles natively and for `wasm32-unknown-unknown`: nothing here
//! touches files, threads or the network.

pub mod anchors;
pub mod batch;
pub mod batch_norm;
pub mod config;
pub mod cross_attention;
pub mod decoder;
pub mod embedding_mlp;
pub mod encoder;
pub mod factorized_attention;
pub mod features;
pub mod flops;
pub mod forecast;
pub mod lane_graph;
pub mod loss;
pub mod masks;
pub mod metrics;
pub mod model_card;
pub mod overlap;
pub mod pointnet;
pub mod scene;
pub mod scene_transformer;
pub mod transformer_layer;
pub mod weights;

pub use config::ModelConfig;
pub use scene::{Scene, SceneSource, Timing};
pub use scene_transformer::{SceneTransformer, SceneTransformerInput, SceneTransformerOutput};
