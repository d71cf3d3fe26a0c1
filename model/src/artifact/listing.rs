//! `GET /api/models` as the app reads it: [`scene::listing::ModelListItem`] carrying a
//! [`CardSummary`], the part of a [`crate::artifact::model_card::ModelCard`] the app needs before
//! the weights arrive. Other card fields are ignored and the configuration is read leniently, so
//! a card of an older or newer model version still lists; the weights header
//! ([`crate::artifact::weights`]) is the authority once loaded.

use crate::config::ModelConfig;
use crate::nn::loss::LossFormulation;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// What the app reads of a model card.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CardSummary {
    pub id: String,
    pub loss: LossFormulation,
    pub preset: String,
    pub parameters: usize,
    /// The card's configuration as written (any version).
    pub config: serde_json::Value,
    #[serde(default)]
    pub validation: BTreeMap<String, f64>,
}

impl CardSummary {
    /// The configuration, newer fields filled with their defaults
    /// ([`ModelConfig::fill_defaults`]); `None` where it does not parse.
    pub fn model_config(&self) -> Option<ModelConfig> {
        let mut value = self.config.clone();
        ModelConfig::fill_defaults(&mut value);
        serde_json::from_value(value).ok()
    }

    /// The model's time stride: from the configuration, nested (`input.time_stride`) or as older
    /// cards wrote it (top level); 1 where the card names none.
    pub fn time_stride(&self) -> usize {
        let nested = self.config.get("input").and_then(|i| i.get("time_stride"));
        nested.or_else(|| self.config.get("time_stride")).and_then(|v| v.as_u64()).map_or(1, |v| v as usize).max(1)
    }
}

/// One entry of `GET /api/models` as the app reads it.
pub type ModelListing = scene::listing::ModelListItem<CardSummary>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn older_and_newer_cards_give_their_stride() {
        let card = |config: serde_json::Value| CardSummary {
            id: "m".into(),
            loss: LossFormulation::Joint,
            preset: "small".into(),
            parameters: 1,
            config,
            validation: BTreeMap::new(),
        };
        let flat = serde_json::json!({"d_model": 32, "num_heads": 4, "embedding_dim": 32, "time_stride": 5});
        assert_eq!(card(flat.clone()).time_stride(), 5);
        assert_eq!(card(flat).model_config().map(|c| c.input.time_stride), Some(5));
        let nested = serde_json::to_value(ModelConfig::small()).unwrap();
        assert_eq!(card(nested.clone()).time_stride(), 5);
        assert_eq!(card(nested).model_config(), Some(ModelConfig::small()));
        assert_eq!(card(serde_json::json!({"future_field": true})).time_stride(), 1);
    }
}
