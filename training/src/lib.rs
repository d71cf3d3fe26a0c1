//! Native training and evaluation of the Scene Transformer (`model`): the data a run reads
//! ([`dataset`]), the batches it builds ([`sampler`]), the optimiser step ([`optimizer`]), the loop
//! with its log and checkpoints ([`trainer`], [`checkpoint`]; the weight average it may export:
//! [`weight_average`]; the best validated weights it may export instead: [`best_checkpoint`]) and the metrics tables
//! ([`evaluate`]; what goal conditioning learned: [`goal_path`]); the counterfactual pairs' reaction
//! loss ([`reaction_loss`]); the browsable evaluation report of `eval --report` ([`report`]). The `scene-transformer` CLI only parses flags, picks the device and shows
//! progress.

pub mod av_dependence;
pub mod best_checkpoint;
pub mod checkpoint;
pub mod config;
pub mod counterfactual;
pub mod dataset;
pub mod evaluate;
pub mod goal_path;
pub mod goal_path_loss;
pub mod optimizer;
pub mod reaction_loss;
pub mod report;
pub mod road_loss;
pub mod sampler;
pub mod shards;
pub mod trainer;
pub mod weight_average;

pub use config::{Tasks, TrainingConfig};
pub use dataset::SceneSet;
pub use trainer::{Observer, TrainOutcome, train};
