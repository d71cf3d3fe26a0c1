//! Trained weights on disk and over the network: a small self-describing container around burn's
//! own parameter record (burnpack, [`burn::module::Module::into_record`]).
//!
//! # File layout (format version 1)
//!
//! | bytes | content |
//! |---|---|
//! | 4 | magic `STWT` |
//! | 4 | format version, `u32` little endian |
//! | 4 | header length `h`, `u32` little endian |
//! | `h` | header, JSON ([`WeightsHeader`]): the [`ModelConfig`], the storage precision, the parameter count, the payload's length and CRC-32 |
//! | rest | payload: burn's burnpack record of every parameter and running statistic |
//!
//! The header can be read without touching tensors ([`read_header`]), which is what the server
//! does to validate and describe a weights file. Loading checks the magic, version, lengths,
//! checksum and, when the caller names the configuration it expects, that the file was made for
//! it; burn's record then checks every tensor's path and shape.
//!
//! With [`Precision::F16`] the weight matrices are stored as IEEE half floats (about half the size) and
//! widened to `f32` on load; the model always computes in `f32`.

use crate::config::ModelConfig;
use crate::nn::scene_transformer::SceneTransformer;
use burn::module::{Module, ModuleMapper, Param};
use burn::tensor::{Bytes, DType, Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

/// The four bytes every weights file starts with.
pub const MAGIC: [u8; 4] = *b"STWT";
/// The container version this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;
/// The file extension of weights files (`marginal.stw`).
pub const FILE_EXTENSION: &str = "stw";

/// How the parameters are stored in the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// 32-bit floats, bit-exact.
    F32,
    /// 16-bit IEEE floats for the weight matrices (values rounded to the nearest half float),
    /// 32-bit for the vectors (biases, norms' scales and shifts, running statistics): about half
    /// the size. Rounding the vectors too moved the shipped joint model's futures by up to
    /// 1.14 cm (`convert --scenes`); matrices only, by up to 0.28 cm (578 kB against 1,057 kB).
    F16,
}

impl std::str::FromStr for Precision {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "f32" => Ok(Precision::F32),
            "f16" => Ok(Precision::F16),
            other => Err(format!("unknown precision {other:?}: expected f32 or f16")),
        }
    }
}

/// The JSON header of a weights file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WeightsHeader {
    /// The configuration the weights were trained for.
    pub config: ModelConfig,
    /// How the payload stores the parameters.
    pub precision: Precision,
    /// Parameter count as burn's `num_params` gives it (running statistics included).
    pub parameters: usize,
    /// Length of the payload in bytes.
    pub payload_bytes: usize,
    /// CRC-32 (IEEE) of the payload.
    pub payload_crc32: u32,
}

/// Why weights could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    #[error("not a Scene Transformer weights file: it does not start with the bytes \"STWT\"")]
    Magic,
    #[error("weights file truncated: {0}")]
    Truncated(String),
    #[error("weights format version {found} is not supported by this build (it reads version {FORMAT_VERSION})")]
    Version { found: u32 },
    #[error("weights header is not valid JSON: {0}")]
    Header(String),
    #[error("weights payload is corrupt: CRC-32 {found:#010x}, header says {expected:#010x}")]
    Checksum { expected: u32, found: u32 },
    #[error("weights were made for another model configuration: the file has {found}, expected {expected}")]
    ConfigMismatch { expected: String, found: String },
    #[error("weights record does not fit the model: {0}")]
    Record(String),
}

fn config_summary(c: &ModelConfig) -> String {
    format!(
        "D={} H={} k={} F={} embedding={}{}",
        c.d_model,
        c.num_heads,
        c.ff_multiplier,
        c.num_futures,
        c.embedding_dim,
        if c.flat_attention { " flat" } else { "" }
    )
}

/// Modules whose matrices keep full precision under [`Precision::F16`]: the input embeddings
/// (they see coordinates in metres, so their rounding is amplified), the encoder's first layer
/// pair D, E that reads them, the output heads (Z2's position offsets are multiplied by up to 8 s
/// of anchor gap), and the layers nearest them (the encoder's last pair P, Q, the decoder's T and
/// its last pair W, X).
/// Measured on 206 scenes, MP / CMP / GCP, both heads (README "The release bundle"): the joint
/// model shipped first on 2026-12-20 moved up to 2.66 cm with every matrix in f16, 2.52 cm with
/// only the heads kept, 0.72 cm with the heads and embeddings; the one shipped after it (goal-
/// conditioned pairs) 1.24 cm with those, 1.07 cm with T and W, X too, 0.89 cm with P, Q too; the
/// one shipped after that (kind weights) 1.63 cm with those, 0.80 cm with D, E too; the one
/// shipped after that (LaplaceKL, nineteenth try) 1.19 cm with those, 0.80 cm with the decoder's
/// first pair U, V too.
/// The anchor inputs (`anchor_input`) are part of T and stay with it.
const FULL_PRECISION_MODULES: [&str; 11] = [
    "agent_embedding",
    "dynamic_embedding",
    "static_pointnet",
    "pair_de",
    "pair_pq",
    "future_mlp",
    "anchor_input",
    "pair_uv",
    "pair_wx",
    "trajectory_head",
    "score_head",
];

/// Casts every floating parameter of two or more dimensions (the weight matrices) to `dtype`,
/// except in [`FULL_PRECISION_MODULES`]; vectors (biases, norms, running statistics) keep theirs.
struct CastMatricesTo {
    dtype: DType,
    /// The modules entered, outermost first.
    path: Vec<String>,
}

impl ModuleMapper for CastMatricesTo {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }

    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }

    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        if D < 2 || self.path.iter().any(|m| FULL_PRECISION_MODULES.contains(&m.as_str())) {
            return param;
        }
        let dtype = self.dtype;
        param.map(|t| t.cast(dtype))
    }
}

/// Serialises `model` (made with `config`) into a weights file.
pub fn to_bytes(model: &SceneTransformer, config: &ModelConfig, precision: Precision) -> Result<Vec<u8>, WeightsError> {
    let parameters = model.num_params();
    // `valid` folds the batch norms' pending running-statistics updates into their values
    // (burn's `RunningState` keeps the last update per thread until synced) and drops autodiff.
    let model = model.valid();
    let model = match precision {
        Precision::F32 => model,
        Precision::F16 => model.map(&mut CastMatricesTo { dtype: DType::F16, path: Vec::new() }),
    };
    let payload = model.into_record().into_bytes().map_err(|e| WeightsError::Record(e.to_string()))?;
    let header = WeightsHeader {
        config: config.clone(),
        precision,
        parameters,
        payload_bytes: payload.len(),
        payload_crc32: crc32fast::hash(&payload),
    };
    let header = serde_json::to_vec(&header).map_err(|e| WeightsError::Header(e.to_string()))?;
    let mut out = Vec::with_capacity(12 + header.len() + payload.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    out.extend_from_slice(&header);
    out.extend_from_slice(&payload);
    Ok(out)
}

/// Parses the JSON header. Configuration fields added after a file was written (they all have
/// defaults) are filled with their defaults, so older files keep loading.
fn parse_header(json: &[u8]) -> Result<WeightsHeader, WeightsError> {
    let bad = |e: String| WeightsError::Header(e);
    let mut value: serde_json::Value = serde_json::from_slice(json).map_err(|e| bad(e.to_string()))?;
    if let Some(config) = value.get_mut("config") {
        ModelConfig::fill_defaults(config);
    }
    serde_json::from_value(value).map_err(|e| bad(e.to_string()))
}

/// Splits a weights file into its checked header and payload.
fn split(bytes: &[u8]) -> Result<(WeightsHeader, &[u8]), WeightsError> {
    if bytes.len() < 4 {
        return Err(if MAGIC.starts_with(bytes) {
            WeightsError::Truncated(format!("{} bytes, shorter than the 12-byte preamble", bytes.len()))
        } else {
            WeightsError::Magic
        });
    }
    if bytes[..4] != MAGIC {
        return Err(WeightsError::Magic);
    }
    if bytes.len() < 12 {
        return Err(WeightsError::Truncated(format!("{} bytes, shorter than the 12-byte preamble", bytes.len())));
    }
    let word = |i: usize| u32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    let version = word(4);
    if version != FORMAT_VERSION {
        return Err(WeightsError::Version { found: version });
    }
    let header_len = word(8) as usize;
    let rest = &bytes[12..];
    if rest.len() < header_len {
        return Err(WeightsError::Truncated(format!("header of {header_len} bytes, {} present", rest.len())));
    }
    let header = parse_header(&rest[..header_len])?;
    let payload = &rest[header_len..];
    if payload.len() != header.payload_bytes {
        return Err(WeightsError::Truncated(format!(
            "payload of {} bytes, header says {}",
            payload.len(),
            header.payload_bytes
        )));
    }
    let found = crc32fast::hash(payload);
    if found != header.payload_crc32 {
        return Err(WeightsError::Checksum { expected: header.payload_crc32, found });
    }
    Ok((header, payload))
}

/// Reads and checks the header (magic, version, lengths, checksum) without building tensors.
pub fn read_header(bytes: &[u8]) -> Result<WeightsHeader, WeightsError> {
    split(bytes).map(|(header, _)| header)
}

/// Builds the model a weights file describes, on `device`, with its configuration.
pub fn from_bytes(bytes: &[u8], device: &Device) -> Result<(ModelConfig, SceneTransformer), WeightsError> {
    let (header, payload) = split(bytes)?;
    let model = load_payload(header.config.init(device), payload)?;
    Ok((header.config, model))
}

/// Loads a weights file into a model built for `expected`: an error when the file was made for
/// another configuration.
pub fn load(bytes: &[u8], expected: &ModelConfig, device: &Device) -> Result<SceneTransformer, WeightsError> {
    let (header, payload) = split(bytes)?;
    if header.config != *expected {
        return Err(WeightsError::ConfigMismatch {
            expected: config_summary(expected),
            found: config_summary(&header.config),
        });
    }
    load_payload(expected.init(device), payload)
}

fn load_payload(model: SceneTransformer, payload: &[u8]) -> Result<SceneTransformer, WeightsError> {
    let record = burn::store::ModuleRecord::from_bytes(Bytes::from_bytes_vec(payload.to_vec()))
        .map_err(|e| WeightsError::Record(e.to_string()))?
        .cast_to_module_dtype();
    model.try_load_record(record).map_err(|e| WeightsError::Record(e.to_string()))
}

/// The values of every floating parameter (running statistics synced) in visiting order, for
/// comparisons in tests and tools.
pub fn parameter_values(model: &SceneTransformer) -> Vec<f32> {
    struct Collect(Vec<f32>);
    impl burn::module::ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let data: TensorData = param.val().into_data().convert_dtype(DType::F32);
            self.0.extend(data.iter::<f32>());
        }
    }
    let mut collect = Collect(Vec::new());
    model.valid().visit(&mut collect);
    collect.0
}

/// `model` with every floating parameter (running statistics included) replaced, in the visiting
/// order of [`parameter_values`], by the next values of `values`: the inverse of
/// [`parameter_values`], for tools that compute on the flat vector (a weight average). An error
/// when `values` holds more or fewer numbers than the model has.
pub fn with_parameter_values(model: SceneTransformer, values: &[f32]) -> Result<SceneTransformer, WeightsError> {
    struct Replace<'a> {
        values: &'a [f32],
        at: usize,
        short: bool,
    }
    impl ModuleMapper for Replace<'_> {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let (at, values) = (self.at, self.values);
            let mut short = false;
            let param = param.map(|t| {
                let n = t.shape().num_elements();
                if at + n > values.len() {
                    short = true;
                    return t;
                }
                let data = TensorData::new(values[at..at + n].to_vec(), t.shape()).convert_dtype(t.dtype());
                Tensor::from_data(data, &t.device())
            });
            self.short |= short;
            self.at += param.val().shape().num_elements();
            param
        }
    }
    let model = model.valid();
    let mut replace = Replace { values, at: 0, short: false };
    let model = model.map(&mut replace);
    if replace.short || replace.at != values.len() {
        return Err(WeightsError::Record(format!(
            "{} parameter values given for a model of {}",
            values.len(),
            replace.at
        )));
    }
    Ok(model)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> ModelConfig {
        ModelConfig::new(16, 2, 8).with_num_futures(2).with_ff_multiplier(2)
    }

    #[test]
    fn f32_round_trip_is_bit_exact() {
        let device = Device::flex();
        let config = tiny();
        let model = config.init(&device);
        let bytes = to_bytes(&model, &config, Precision::F32).expect("save");
        let header = read_header(&bytes).expect("header");
        assert_eq!(header.config, config);
        assert_eq!(header.parameters, model.num_params());
        let (loaded_config, loaded) = from_bytes(&bytes, &device).expect("load");
        assert_eq!(loaded_config, config);
        let (a, b) = (parameter_values(&model), parameter_values(&loaded));
        assert_eq!(a.len(), model.num_params());
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
    }

    #[test]
    fn f16_shrinks_the_file_and_rounds_to_half_precision() {
        let device = Device::flex();
        // Big enough that burnpack's per-tensor alignment is small beside the data.
        let config = ModelConfig::small();
        let model = config.init(&device);
        let full = to_bytes(&model, &config, Precision::F32).expect("f32");
        let half = to_bytes(&model, &config, Precision::F16).expect("f16");
        // Eleven of the small preset's modules keep their matrices in f32: 0.77 of the bytes.
        assert!(half.len() * 5 < full.len() * 4, "f16 {} vs f32 {} bytes", half.len(), full.len());
        let loaded = load(&half, &config, &device).expect("load f16");
        for (x, y) in parameter_values(&model).iter().zip(parameter_values(&loaded)) {
            assert!((x - y).abs() <= x.abs() * 1e-3 + 1e-7, "{x} vs {y}");
        }
        // The output heads (and the input embeddings, the layers nearest them) keep full
        // precision; a matrix elsewhere is rounded.
        let values = |t: Tensor<2>| t.into_data().convert::<f32>().try_to_vec::<f32>().expect("f32");
        let exact =
            |a: Tensor<2>, b: Tensor<2>| values(a).iter().zip(values(b)).all(|(x, y)| x.to_bits() == y.to_bits());
        let heads = [
            (model.decoder.trajectory_head.weight.val(), loaded.decoder.trajectory_head.weight.val()),
            (model.decoder.score_head.hidden.weight.val(), loaded.decoder.score_head.hidden.weight.val()),
            (model.decoder.score_head.output.weight.val(), loaded.decoder.score_head.output.weight.val()),
        ];
        assert!(heads.into_iter().all(|(a, b)| exact(a, b)), "Z1 and Z2 stay f32");
        assert!(exact(model.decoder.future_mlp.weight.val(), loaded.decoder.future_mlp.weight.val()), "T stays f32");
        let (d, e) = (&model.encoder.pair_de.across_time, &loaded.encoder.pair_de.across_time);
        assert!(exact(d.key.weight.val(), e.key.weight.val()), "D, the first layer after the embeddings, stays f32");
        let (u, v) = (&model.decoder.pair_uv.across_time, &loaded.decoder.pair_uv.across_time);
        assert!(exact(u.value.weight.val(), v.value.weight.val()), "U, the decoder's first layer, stays f32");
        let (f, g) = (&model.encoder.pair_fg.across_time, &loaded.encoder.pair_fg.across_time);
        assert!(!exact(f.key.weight.val(), g.key.weight.val()), "F's keys are rounded");
    }

    #[test]
    fn a_header_without_newer_config_fields_loads_with_their_defaults() {
        let device = Device::flex();
        let config = tiny();
        let bytes = to_bytes(&config.init(&device), &config, Precision::F32).expect("save");
        let header_len = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize;
        let mut header: serde_json::Value = serde_json::from_slice(&bytes[12..12 + header_len]).expect("json");
        for newer in ["anchored_outputs", "anchor_inputs", "input"] {
            header["config"].as_object_mut().expect("object").remove(newer);
        }
        let header = serde_json::to_vec(&header).expect("json");
        let mut old = Vec::new();
        old.extend_from_slice(&bytes[..8]);
        old.extend_from_slice(&(header.len() as u32).to_le_bytes());
        old.extend_from_slice(&header);
        old.extend_from_slice(&bytes[12 + header_len..]);
        let (loaded, _) = from_bytes(&old, &device).expect("older header loads");
        assert_eq!(loaded, config);
        // A header missing a required field is still an error that names it.
        assert!(parse_header(br#"{"config":{"num_heads":2}}"#).expect_err("missing").to_string().contains("d_model"));
    }

    #[test]
    fn another_config_is_refused_by_name() {
        let device = Device::flex();
        let config = tiny();
        let bytes = to_bytes(&config.init(&device), &config, Precision::F32).expect("save");
        let other = config.clone().with_num_futures(3);
        let err = load(&bytes, &other, &device).expect_err("mismatch");
        assert!(matches!(err, WeightsError::ConfigMismatch { .. }), "{err}");
        assert!(err.to_string().contains("F=2") && err.to_string().contains("F=3"), "{err}");
    }

    #[test]
    fn corruption_is_reported_never_a_panic() {
        let device = Device::flex();
        let config = tiny();
        let bytes = to_bytes(&config.init(&device), &config, Precision::F32).expect("save");
        assert!(matches!(read_header(b"PK\x03\x04 zip"), Err(WeightsError::Magic)));
        assert!(matches!(read_header(&bytes[..2]), Err(WeightsError::Truncated(_))));
        assert!(matches!(read_header(&bytes[..bytes.len() - 1]), Err(WeightsError::Truncated(_))));
        let mut version = bytes.clone();
        version[4] = 9;
        assert!(matches!(read_header(&version), Err(WeightsError::Version { found: 9 })));
        let mut flipped = bytes.clone();
        let last = flipped.len() - 100;
        flipped[last] ^= 0x10;
        assert!(matches!(from_bytes(&flipped, &device), Err(WeightsError::Checksum { .. })));
        // Every truncation and a spread of single-bit flips decode to an error or a model, never a panic.
        for cut in (0..bytes.len()).step_by(97) {
            assert!(from_bytes(&bytes[..cut], &device).is_err());
        }
        let header_len = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize;
        for i in (0..12 + header_len).step_by(3) {
            let mut b = bytes.clone();
            b[i] ^= 1 << (i % 8);
            let _ = from_bytes(&b, &device);
        }
    }
}
