//! [`ModelConfig`]: the sizes of the whole Scene Transformer and its presets.
//!
//! # Parameter count of `paper_womd()`
//!
//! The Transformer layer has exactly the paper's 789,824 parameters (`D = 256, H = 4, k = 4`),
//! so the 18 attention layers D–Q and U–X match the table exactly (14,216,832) and so does the
//! layer norm Y (512) and the trajectory head Z2 (1,799). The whole model has **15,287,176**
//! parameters against the paper's 15,296,136: 8,960 fewer (−0.059 %). The difference is entirely
//! in the layers whose size depends on the dataset's input features or on bookkeeping the paper
//! does not specify, measured with burn's `num_params`, which also counts the running mean and
//! variance of every batch norm (`4·D` per batch norm):
//!
//! | layer | paper | here | why |
//! |---|---|---|---|
//! | A | 334,080 | 332,288 | our agent-step feature is `4·D + 12` wide (x, y, z, t embeddings; 4 kinds; heading as sin/cos; 3 sizes; 2 velocities; hidden flag); the paper's WOMD feature is 7 values wider |
//! | B | 337,408 | 331,776 | our signal-step feature is `4·D + 10` (x, y, z, t; 9 states; hidden flag); WOMD's has 22 more values |
//! | C | 270,592 | 269,568 | our point feature is `3·D + 23` (x, y, z; 23 polyline kinds); WOMD's has 4 more values |
//! | T | 68,096 | 67,328 | `Linear(D + F → D)`; the paper's count is 768 (= 3·D) larger, which no plain MLP on `D + F` inputs gives |
//! | Z1 | 66,817 | 67,073 | `Linear(D → D)`, batch norm (4·D as burn counts it), `Linear(D → 1)`; the paper counts 3·D for its batch norm |

use crate::input::InputConfig;
use crate::input::anchors::AnchorConfig;
use crate::input::features::{AGENT_EXTRA_FEATURES, DYNAMIC_EXTRA_FEATURES, FeatureConfig, STATIC_EXTRA_FEATURES};
use crate::nn::decoder::DecoderConfig;
use crate::nn::encoder::EncoderConfig;
use crate::nn::scene_transformer::SceneTransformer;
use crate::nn::transformer_layer::TransformerLayerConfig;
use burn::config::Config;
use burn::tensor::Device;
use scene::Scene;

/// Sizes of a Scene Transformer.
#[derive(Config, Debug, PartialEq)]
pub struct ModelConfig {
    /// Feature dimension `D` of every layer.
    pub d_model: usize,
    /// Attention heads `H`.
    pub num_heads: usize,
    /// Feed-forward width multiplier `k`.
    #[config(default = 4)]
    pub ff_multiplier: usize,
    /// Number of futures `F`.
    #[config(default = 6)]
    pub num_futures: usize,
    /// Width of each sinusoidal embedding (x, y, z and time each get this many values).
    pub embedding_dim: usize,
    /// Replace each factorized pair by one flat attention over agents × time (the ablation).
    #[config(default = false)]
    pub flat_attention: bool,
    /// Predict each agent's trajectory relative to its anchor (ours, not the paper's), built
    /// from visible inputs only ([`crate::input::features::SceneFeatures::anchors`]: a visible step's own position, a quadratic
    /// towards a later visible step such as a goal, constant velocity past the last one): Z2's
    /// position outputs are longitudinal/lateral offsets in the anchor heading's frame, scaled
    /// by the seconds to the nearest visible step (so a visible step or a goal is reproduced
    /// exactly), and its heading output is added to the anchor heading
    /// ([`crate::nn::decoder::Decoder::anchor_trajectories`]). Default: false (the paper predicts
    /// scene-frame positions directly).
    ///
    /// Measured (D = 32, batch 8, lr 1e-3, validation minADE@8s of the joint model against
    /// constant velocity's 5.84 m): direct outputs put every agent at about the same place
    /// after 150–400 steps (30 m, overlap rate 1.0): reading a position back out of its
    /// sinusoidal embedding takes far more training than this machine gives; scene-frame offsets
    /// from a constant-velocity anchor stayed at 5.8 m for 900 steps; with six speed-scaled
    /// anchors (below) still scene-frame offsets stayed on the anchors (4.28 m at steps 100 and
    /// 200; the position weights' norm 0.005 after 100 steps) — in the scene frame, with scenes
    /// rotated, the same correction points a different way for every agent, and the visible
    /// steps' exact positions dominated the gradient; with agent-frame offsets scaled by the gap
    /// the model learns beyond its anchors (4.05 m at step 100, 3.99 m at step 300). Masks and
    /// the no-leakage property are unchanged: the anchors read visible inputs only.
    #[config(default = false)]
    pub anchored_outputs: bool,
    /// Layer T of the decoder also reads every future's anchor at every step — its position,
    /// heading and gap, and so at a conditioned agent's shown steps the shown positions (ours,
    /// not the paper's: [`crate::nn::decoder::DecoderConfig::anchor_inputs`]). The paper's decoder
    /// sees only the encoding and the future id; an agent that must react to another's shown
    /// future then has to work out where its own future would take it before it can see the
    /// conflict, where with its anchors in T the agent attention of U–X compares the two
    /// directly. Default: false.
    #[config(default = false)]
    pub anchor_inputs: bool,
    /// How scenes become this model's input ([`InputConfig`]: time stride, agent cap, anchors).
    #[config(default = "InputConfig::new()")]
    pub input: InputConfig,
}

impl ModelConfig {
    /// Fills the fields a configuration written before they existed lacks (JSON, as in weights
    /// headers and model cards) with their defaults; the required fields stay as they are (a
    /// missing one is then named by the parse).
    ///
    /// A configuration written before the input settings were nested ([`InputConfig`]) has
    /// them at the top level: they move into `input`.
    pub fn fill_defaults(config: &mut serde_json::Value) {
        let Some(given) = config.as_object_mut() else { return };
        if !given.contains_key("input") {
            let moved = InputConfig::FIELDS.iter().filter_map(|&f| given.remove(f).map(|v| (f.to_string(), v)));
            let input: serde_json::Map<String, serde_json::Value> = moved.collect();
            given.insert("input".to_string(), serde_json::Value::Object(input));
        }
        if let Some(serde_json::Value::Object(input)) = given.get_mut("input")
            && let Ok(serde_json::Value::Object(defaults)) = serde_json::to_value(InputConfig::new())
        {
            for (k, v) in defaults {
                input.entry(k).or_insert(v);
            }
        }
        let field = |name: &str| given.get(name).and_then(|v| v.as_u64()).map(|v| v as usize);
        let (Some(d), Some(h), Some(e)) = (field("d_model"), field("num_heads"), field("embedding_dim")) else {
            return;
        };
        let Ok(serde_json::Value::Object(mut full)) = serde_json::to_value(ModelConfig::new(d, h, e)) else { return };
        for (k, v) in given.iter() {
            full.insert(k.clone(), v.clone());
        }
        *config = serde_json::Value::Object(full);
    }

    /// The paper's WOMD model: `D = 256, H = 4, k = 4, F = 6`, embeddings of width `D`.
    pub fn paper_womd() -> Self {
        ModelConfig::new(256, 4, 256)
    }

    /// The paper's best Argoverse model: as WOMD with `D = 512`.
    pub fn paper_argoverse() -> Self {
        ModelConfig::new(512, 4, 512)
    }

    /// The browser and CPU-training model, sized by measurement (README, "Model"): `D = 32`, 4
    /// heads, `k = 4`, `F = 6`, every 5th step (0.5 s: 19 steps of a WOMD scene) and at most 16
    /// agents, trajectories relative to each agent's anchor ([`Self::anchored_outputs`]) with
    /// the futures' anchors at speed factors 0.2 … 1.5 ([`InputConfig::anchor_speed_min`]), vehicles'
    /// along their lanes' routes ([`InputConfig::lane_anchors`]). At full
    /// resolution (40 agents × 91 steps) a `D = 64` model trained at 0.2 scenes/s on this
    /// machine's 2 cores; this one trains at about 8 scenes/s. Its browser latency is measured
    /// by the app's benchmark (README).
    pub fn small() -> Self {
        ModelConfig::new(32, 4, 32).with_anchored_outputs(true).with_input(
            InputConfig::new()
                .with_time_stride(5)
                .with_max_agents(Some(16))
                .with_anchor_speed_min(0.2)
                .with_anchor_speed_max(1.5)
                .with_lane_anchors(true),
        )
    }

    /// The scene as this model sees it ([`InputConfig::prepare`]).
    pub fn prepare(&self, scene: &Scene) -> Scene {
        self.input.prepare(scene)
    }

    /// The feature configuration of this model (no augmentation).
    pub fn features(&self) -> FeatureConfig {
        self.input.features(self.embedding_dim, self.num_futures)
    }

    /// How this model's anchors are built ([`Self::anchored_outputs`]).
    pub fn anchors(&self) -> AnchorConfig {
        self.input.anchors(self.num_futures)
    }

    /// Width of one agent-step input feature.
    pub fn agent_input_dim(&self) -> usize {
        4 * self.embedding_dim + AGENT_EXTRA_FEATURES
    }

    /// Width of one dynamic road-graph element-step input feature.
    pub fn dynamic_input_dim(&self) -> usize {
        4 * self.embedding_dim + DYNAMIC_EXTRA_FEATURES
    }

    /// Width of one static road-graph point input feature.
    pub fn static_input_dim(&self) -> usize {
        3 * self.embedding_dim + STATIC_EXTRA_FEATURES
    }

    /// The Transformer layer configuration.
    pub fn layer(&self) -> TransformerLayerConfig {
        TransformerLayerConfig::new(self.d_model, self.num_heads).with_ff_multiplier(self.ff_multiplier)
    }

    /// The encoder configuration.
    pub fn encoder(&self) -> EncoderConfig {
        EncoderConfig::new(self.layer(), self.agent_input_dim(), self.dynamic_input_dim(), self.static_input_dim())
            .with_flat_attention(self.flat_attention)
    }

    /// The decoder configuration.
    pub fn decoder(&self) -> DecoderConfig {
        DecoderConfig::new(self.layer(), self.num_futures)
            .with_flat_attention(self.flat_attention)
            .with_anchored(self.anchored_outputs)
            .with_anchor_inputs(self.anchor_inputs)
    }

    /// Builds the model.
    pub fn init(&self, device: &Device) -> SceneTransformer {
        SceneTransformer { encoder: self.encoder().init(device), decoder: self.decoder().init(device) }
    }
}
