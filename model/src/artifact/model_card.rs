//! [`ModelCard`]: what a trained weights file is, how it was made and how well it does. Written
//! by `scene-transformer train` beside the weights (`<id>.card.json` next to `<id>.stw`), read by
//! the server for `GET /api/models` and shown by the app.

use crate::artifact::weights::{Precision, WeightsHeader};
use crate::config::ModelConfig;
use crate::nn::loss::LossFormulation;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The file-name suffix of model cards: `marginal.card.json`.
pub const CARD_FILE_SUFFIX: &str = ".card.json";

/// How a model was trained.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingSummary {
    /// The training data in words, e.g. "synthetic, seeds 0..4000, all layouts".
    pub data: String,
    /// `mp` (motion prediction only) or `multitask` (MP/CMP/GCP a third each).
    pub tasks: String,
    /// Optimiser steps taken.
    pub steps: usize,
    /// Scenes per step.
    pub batch_size: usize,
    /// Seed of initialisation, data order and masks.
    pub seed: u64,
    /// Measured training throughput.
    pub scenes_per_second: f64,
    /// Wall-clock training time in seconds.
    pub wall_seconds: f64,
    /// The burn backend the model was trained on.
    pub backend: String,
    /// The exact command that made the weights.
    pub command: String,
}

/// The model card of one weights file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelCard {
    /// Identifier (the file stem), e.g. `joint`.
    pub id: String,
    /// The loss the model was trained with.
    pub loss: LossFormulation,
    /// The preset the configuration started from (`small`, `paper-womd`, …).
    pub preset: String,
    /// The configuration (also embedded in the weights file).
    pub config: ModelConfig,
    /// Storage precision of the weights file.
    pub precision: Precision,
    /// Parameter count.
    pub parameters: usize,
    /// How it was trained.
    pub training: TrainingSummary,
    /// Validation figures by metric name (`minADE`, `minFDE`, `MR`, `minSADE`, …, and the
    /// constant-velocity baseline's as `cv_minADE` …), on the data [`Self::validation_data`] names.
    pub validation: BTreeMap<String, f64>,
    /// The validation data in words.
    pub validation_data: String,
}

impl ModelCard {
    /// The card of weights that were initialised and never trained (test fixtures, benchmarks):
    /// configuration, precision and parameter count from their header, no steps, no validation;
    /// `data` and `command` say what they are for.
    pub fn untrained(
        id: &str,
        loss: LossFormulation,
        preset: &str,
        header: &WeightsHeader,
        data: &str,
        command: &str,
    ) -> ModelCard {
        ModelCard {
            id: id.into(),
            loss,
            preset: preset.into(),
            config: header.config.clone(),
            precision: header.precision,
            parameters: header.parameters,
            training: TrainingSummary {
                data: data.into(),
                tasks: "mp".into(),
                steps: 0,
                batch_size: 0,
                seed: 0,
                scenes_per_second: 0.0,
                wall_seconds: 0.0,
                backend: "flex".into(),
                command: command.into(),
            },
            validation: BTreeMap::new(),
            validation_data: "none".into(),
        }
    }

    /// The card as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a model card always serialises")
    }

    /// Parses a card, with serde's message (field and line) on error.
    /// Configuration fields newer than the card get their defaults
    /// ([`ModelConfig::fill_defaults`]).
    pub fn from_json(text: &str) -> Result<ModelCard, serde_json::Error> {
        let mut value: serde_json::Value = serde_json::from_str(text)?;
        if let Some(config) = value.get_mut("config") {
            ModelConfig::fill_defaults(config);
        }
        serde_json::from_value(value)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn card() -> ModelCard {
        ModelCard {
            id: "joint".into(),
            loss: LossFormulation::Joint,
            preset: "small".into(),
            config: ModelConfig::small(),
            precision: Precision::F32,
            parameters: 1,
            training: TrainingSummary {
                data: "synthetic".into(),
                tasks: "multitask".into(),
                steps: 1,
                batch_size: 1,
                seed: 0,
                scenes_per_second: 1.0,
                wall_seconds: 1.0,
                backend: "flex".into(),
                command: "train".into(),
            },
            validation: BTreeMap::new(),
            validation_data: "none".into(),
        }
    }

    #[test]
    fn a_card_round_trips() {
        assert_eq!(ModelCard::from_json(&card().to_json()).expect("card"), card());
    }

    #[test]
    fn a_card_without_newer_config_fields_reads_their_defaults() {
        let mut value: serde_json::Value = serde_json::from_str(&card().to_json()).expect("json");
        let input = value["config"]["input"].as_object_mut().expect("object");
        input.remove("anchor_speed_min");
        input.remove("anchor_speed_max");
        let read = ModelCard::from_json(&value.to_string()).expect("older card");
        assert_eq!((read.config.input.anchor_speed_min, read.config.input.anchor_speed_max), (1.0, 1.0));
        // A card written before the input settings were nested has them at the top level.
        let mut flat: serde_json::Value = serde_json::from_str(&card().to_json()).expect("json");
        let config = flat["config"].as_object_mut().expect("object");
        let input = config.remove("input").expect("nested input");
        for (k, v) in input.as_object().expect("object") {
            config.insert(k.clone(), v.clone());
        }
        assert_eq!(ModelCard::from_json(&flat.to_string()).expect("flat card"), card());
        assert_eq!(read.config.d_model, 32);
        value["config"].as_object_mut().expect("object").remove("d_model");
        let err = ModelCard::from_json(&value.to_string()).expect_err("d_model is required");
        assert!(err.to_string().contains("d_model"), "{err}");
    }
}
