//! The shipped models (`static/models`) were written before the input settings were nested in
//! `ModelConfig::input`: their weights headers and cards still load, as the small preset.

use burn::tensor::Device;
use model::ModelConfig;
use model::artifact::model_card::ModelCard;
use model::artifact::weights::{from_bytes, read_header};
use std::path::Path;

fn shipped(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../static/models").join(name)
}

#[test]
fn shipped_weights_and_cards_with_flat_configurations_load_as_the_small_preset() {
    for id in ["joint", "marginal"] {
        let bytes = std::fs::read(shipped(&format!("{id}.stw"))).expect("shipped weights");
        let header_len = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize;
        let raw: serde_json::Value = serde_json::from_slice(&bytes[12..12 + header_len]).expect("header JSON");
        assert!(raw["config"].get("time_stride").is_some(), "{id}: expected an older, flat header");
        assert_eq!(read_header(&bytes).expect("header").config, ModelConfig::small(), "{id}");
        let (config, _) = from_bytes(&bytes, &Device::flex()).expect("weights load");
        assert_eq!(config, ModelConfig::small());
        let card = std::fs::read_to_string(shipped(&format!("{id}.card.json"))).expect("shipped card");
        assert_eq!(ModelCard::from_json(&card).expect("card").config, ModelConfig::small(), "{id}");
    }
}
