//! The server's listings as both ends read them: `GET /api/scenes` and `GET /api/models`, the
//! media types of the bodies they point to, and the simulator's re-run
//! (`GET /api/scenes/{id}/counterfactual`). Defined once here; the server serialises these types,
//! the app deserialises them.
//!
//! The model listing is generic over the card `C` it carries flattened: the server sends the
//! whole `model::artifact::model_card::ModelCard`, the app reads the part it needs up front
//! (`model::artifact::listing::CardSummary`), so a card of another version still lists.

use crate::SceneSummary;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Media type of the binary scene encoding ([`crate::Scene::to_binary`]).
pub const SCENE_MEDIA_TYPE: &str = "application/vnd.scene-transformer.scene";

/// Media type of a weights file (`model::artifact::weights`).
pub const WEIGHTS_MEDIA_TYPE: &str = "application/vnd.scene-transformer.weights";

/// Where a served scene or model was read from.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", content = "path", rename_all = "kebab-case")]
pub enum Origin {
    /// Embedded in the server binary at build time (`static/scenes`, `static/models`).
    Embedded,
    /// A directory named on the command line (`--scenes DIR`, `--models DIR`), as given there.
    Directory(PathBuf),
}

/// A file or directory that could not be served, and why.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rejected {
    pub path: String,
    pub reason: String,
}

/// One entry of `GET /api/scenes`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneListItem {
    #[serde(flatten)]
    pub summary: SceneSummary,
    pub origin: Origin,
    pub binary_bytes: usize,
    /// SHA-256 of the binary body: its `ETag` and version.
    pub sha256: String,
    /// The body's content-addressed URL (`?v=<sha256>`), cacheable for ever.
    pub url: String,
}

/// `GET /api/scenes`: one page of the matching scenes, in id order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneList {
    pub scenes: Vec<SceneListItem>,
    /// Matching scenes in all pages.
    pub total: usize,
    pub offset: usize,
    pub limit: usize,
    /// The `offset` of the next page; `null` on the last.
    pub next_offset: Option<usize>,
    /// Scene files and directories rejected at start-up, and why.
    pub rejected: Vec<Rejected>,
}

/// One entry of `GET /api/models`: the model card `C` and what the server knows of the file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelListItem<C> {
    #[serde(flatten)]
    pub card: C,
    /// Size of the weights file in bytes.
    pub size_bytes: usize,
    /// SHA-256 of the weights file: its `ETag` and version.
    pub sha256: String,
    /// The weights' content-addressed URL (`?v=<sha256>`), cacheable for ever.
    pub weights_url: String,
    pub origin: Origin,
}

/// `GET /api/models`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelList<C> {
    pub models: Vec<ModelListItem<C>>,
    /// Model files and directories rejected at start-up, and why.
    pub rejected: Vec<Rejected>,
}

/// One agent of a re-run (`GET /api/scenes/{id}/counterfactual`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RerunAgent {
    pub id: String,
    /// World `[x, y]` at each step after the current one, `None` where it is not on the map.
    pub future: Vec<Option<[f64; 2]>>,
    /// Largest and mean distance from its recorded future (steps valid in both), metres.
    pub max_shift_m: f64,
    pub mean_shift_m: f64,
    /// Its speed at its last valid step of the re-run, m/s.
    pub end_speed: f64,
}

/// Two agents' boxes overlapping at one step of a re-run, one of them the intervened agent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RerunCollision {
    pub step: usize,
    pub agents: [String; 2],
}

/// `GET /api/scenes/{id}/counterfactual`: the simulator's re-run of a synthetic scene with one
/// agent's future imposed or its behaviour changed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rerun {
    pub scene: String,
    /// The intervened agent.
    pub agent: String,
    pub intervention: String,
    /// For an imposed path: mean distance between the imposed positions and where the
    /// simulator placed them on the road, metres.
    pub path_deviation_m: Option<f64>,
    /// Collisions the intervened agent is part of.
    pub collisions: Vec<RerunCollision>,
    /// The intervened agent first, then every other agent seen at the current step.
    pub agents: Vec<RerunAgent>,
}

/// The content-addressed URL of a scene body: `/api/scenes/{id}?v={sha256}`, the id
/// percent-encoded.
pub fn scene_url(id: &str, sha256: &str) -> String {
    format!("/api/scenes/{}?v={sha256}", encode_segment(id))
}

/// Percent-encodes everything but RFC 3986's unreserved characters (one URL path segment).
pub fn encode_segment(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for b in s.bytes() {
        if b.is_ascii_alphanumeric() || matches!(b, b'-' | b'.' | b'_' | b'~') {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_and_scene_urls_are_percent_encoded() {
        assert_eq!(encode_segment("a b/ü"), "a%20b%2F%C3%BC");
        assert_eq!(scene_url("x/1", "ab"), "/api/scenes/x%2F1?v=ab");
    }

    #[test]
    fn origins_round_trip_through_json() {
        for origin in [Origin::Embedded, Origin::Directory("/data/scenes".into())] {
            let json = serde_json::to_string(&origin).unwrap();
            assert_eq!(serde_json::from_str::<Origin>(&json).unwrap(), origin);
        }
        assert_eq!(serde_json::to_string(&Origin::Embedded).unwrap(), r#"{"kind":"embedded"}"#);
    }
}
