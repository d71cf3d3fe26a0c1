//! [`InputConfig`]: how a scene is prepared for a model — the settings of the input side, apart
//! from the network's sizes in [`crate::config::ModelConfig`] (which nests it as `input`).

use crate::input::anchors::AnchorConfig;
use crate::input::features::FeatureConfig;
use burn::config::Config;
use scene::{Scene, Stride};

/// How scenes become a model's input: time resolution, agent cap and anchors.
#[derive(Config, Debug, PartialEq)]
pub struct InputConfig {
    /// The model sees every `time_stride`-th step of a scene ([`Scene::subsample`]), keeping the
    /// current step. Default: 1.
    #[config(default = 1)]
    pub time_stride: usize,
    /// Keep at most this many agents per scene: the AV and the agents to predict always, then
    /// the nearest. Default: all.
    #[config(default = "None")]
    pub max_agents: Option<usize>,
    /// Future `k`'s anchor extrapolates past the last visible step at a speed factor evenly
    /// spaced from this to [`Self::anchor_speed_max`] (the interpolation towards a later
    /// visible step, a goal, is not scaled). Used by an anchored decoder
    /// (`ModelConfig::anchored_outputs`). Default: 1, one anchor for all futures.
    ///
    /// Measured: with one anchor for all futures, the winner-takes-all loss trained one future
    /// and left the others where they started (the classification loss fell to 0.1, every
    /// future stayed on constant velocity: minADE 5.79 m against its 5.82 m after 900 steps).
    /// Spread anchors give every future scenes it wins from the first step (the small preset's
    /// 0.2 … 1.5: 4.28 m after 100 steps, the anchors alone).
    #[config(default = 1.0)]
    pub anchor_speed_min: f64,
    /// See [`Self::anchor_speed_min`]. Default: 1.
    #[config(default = 1.0)]
    pub anchor_speed_max: f64,
    /// Vehicles on a lane follow its centre line past their last visible step, future `k` on
    /// route `k mod R` of their up to three routes through the lane graph (straight, left,
    /// right at a junction) at future `k`'s speed factor ([`crate::input::anchors`],
    /// [`crate::input::anchors::lane_graph`]); other agents, and vehicles on no lane, go
    /// straight. Default: false.
    ///
    /// Measured (the small preset's anchors alone, 100 synthetic test scenes): minADE@8s 3.112
    /// against 4.281 straight; trained (1,600 steps, joint) 2.671 against 3.962.
    #[config(default = false)]
    pub lane_anchors: bool,
    /// The straight futures (every agent's without [`Self::lane_anchors`]; with them every
    /// pedestrian's and cyclist's, and a vehicle's on no lane) fan out past the last visible
    /// step on arcs of constant turn rate: future `k` at level `k mod anchor_turns` of rates
    /// evenly spaced from `-anchor_turn_rate_max` to `anchor_turn_rate_max`, at its own speed
    /// factor ([`crate::input::anchors`]). Default: 1, straight lines only.
    #[config(default = 1)]
    pub anchor_turns: usize,
    /// The largest turn rate of [`Self::anchor_turns`], radians per second. Default: 0.
    #[config(default = 0.0)]
    pub anchor_turn_rate_max: f64,
}

impl InputConfig {
    /// The fields of this configuration: a configuration written before it was nested in
    /// `ModelConfig` has them at the top level.
    pub const FIELDS: [&'static str; 5] =
        ["time_stride", "max_agents", "anchor_speed_min", "anchor_speed_max", "lane_anchors"];

    /// The scene as the model sees it: subsampled in time by [`Self::time_stride`].
    pub fn prepare(&self, scene: &Scene) -> Scene {
        scene.subsample(self.time_stride)
    }

    /// How the steps of a prepared scene line up with those of `scene` (the original).
    pub fn stride(&self, scene: &Scene) -> Stride {
        Stride::new(self.time_stride, &scene.timing)
    }

    /// The feature configuration for embeddings of width `embedding_dim` and `num_futures`
    /// anchors (no augmentation).
    pub fn features(&self, embedding_dim: usize, num_futures: usize) -> FeatureConfig {
        FeatureConfig::new(embedding_dim).with_max_agents(self.max_agents).with_anchors(self.anchors(num_futures))
    }

    /// How the anchors of `num_futures` futures are built.
    pub fn anchors(&self, num_futures: usize) -> AnchorConfig {
        AnchorConfig {
            num_futures,
            speed_min: self.anchor_speed_min as f32,
            speed_max: self.anchor_speed_max as f32,
            follow_lanes: self.lane_anchors,
            turns: self.anchor_turns,
            turn_rate_max: self.anchor_turn_rate_max as f32,
        }
    }
}
