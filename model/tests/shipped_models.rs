//! The shipped models (`static/models`) load as the small preset, and the one written before the
//! input settings were nested in `ModelConfig::input` (the marginal model; the joint one was
//! retrained since) still reads with its older, flat header.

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
    let mut flat = Vec::new();
    for id in ["joint", "marginal"] {
        let bytes = std::fs::read(shipped(&format!("{id}.stw"))).expect("shipped weights");
        let header_len = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize;
        let raw: serde_json::Value = serde_json::from_slice(&bytes[12..12 + header_len]).expect("header JSON");
        if raw["config"].get("time_stride").is_some() {
            flat.push(id);
        }
        assert_eq!(read_header(&bytes).expect("header").config, ModelConfig::small(), "{id}");
        let (config, _) = from_bytes(&bytes, &Device::flex()).expect("weights load");
        assert_eq!(config, ModelConfig::small());
        let card = std::fs::read_to_string(shipped(&format!("{id}.card.json"))).expect("shipped card");
        assert_eq!(ModelCard::from_json(&card).expect("card").config, ModelConfig::small(), "{id}");
    }
    assert!(!flat.is_empty(), "no shipped model has the older flat header left: keep one to test that it still reads");
}

/// `static/models-f16` (what the release bundle serves) is the f16 conversion of the shipped
/// models: the same configuration, every parameter the value converting again gives (the files
/// differ only in burn's random parameter ids), and the same card but for the precision.
/// Retrained models must be converted again
/// (`scene-transformer convert --precision f16 --out static/models-f16 static/models/*.stw`).
#[test]
fn the_release_bundles_f16_models_are_the_shipped_models_converted() {
    use model::artifact::weights::{Precision, parameter_values, to_bytes};
    let device = Device::flex();
    let f16 = |name: &str| Path::new(env!("CARGO_MANIFEST_DIR")).join("../static/models-f16").join(name);
    let again =
        "convert them again: scene-transformer convert --precision f16 --out static/models-f16 static/models/*.stw";
    for id in ["joint", "marginal"] {
        let (config, model) = from_bytes(&std::fs::read(shipped(&format!("{id}.stw"))).unwrap(), &device).unwrap();
        let (_, expected) = from_bytes(&to_bytes(&model, &config, Precision::F16).unwrap(), &device).unwrap();
        let stored = std::fs::read(f16(&format!("{id}.stw"))).expect("static/models-f16 weights");
        assert_eq!(read_header(&stored).unwrap().precision, Precision::F16, "{id}");
        let (stored_config, stored) = from_bytes(&stored, &device).unwrap();
        assert_eq!(stored_config, config, "{id}: {again}");
        assert!(
            parameter_values(&stored) == parameter_values(&expected),
            "static/models-f16/{id}.stw is not the f16 conversion of static/models: {again}"
        );
        let card = |path: std::path::PathBuf| ModelCard::from_json(&std::fs::read_to_string(path).unwrap()).unwrap();
        let (full, half) = (card(shipped(&format!("{id}.card.json"))), card(f16(&format!("{id}.card.json"))));
        assert_eq!(half.precision, Precision::F16, "{id}");
        assert_eq!(
            ModelCard { precision: Precision::F32, ..half },
            full,
            "{id}: the cards differ beyond the precision: {again}"
        );
    }
}
