//! The share link: the whole analysis state in the URL fragment, as readable `key=value` pairs
//! (`#v=1&scene=…&models=joint,marginal&goal=av:12.5,-3.25&mask=car_4:c&step=11&view=…`).
//!
//! Agents are named by id, not index, so a link survives a re-ordered scene file; every field is
//! parsed on its own, so a damaged link restores what it can and says what it could not
//! ([`ShareState::parse`] returns the problems; [`ShareState::resolve`] adds the stale ones: a
//! scene, model or agent the server no longer has).

use crate::query::{AgentMode, Query};
use scene::Scene;
use std::collections::BTreeMap;

/// Version of the link format.
pub const SHARE_VERSION: u32 = 1;

/// How the two models are shown.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Layout {
    /// Both models' futures on one map.
    #[default]
    Overlay,
    /// One map per model, side by side, with one shared view.
    SideBySide,
}

/// Map centre and zoom.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SharedView {
    pub center_x: f64,
    pub center_y: f64,
    pub scale: f64,
}

/// Everything a link carries. Agents are ids; positions are world metres.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ShareState {
    pub scene: Option<String>,
    /// The dataset file the scene was imported from on the page (the link cannot carry it: the
    /// page asks for it).
    pub file: Option<String>,
    /// Models to run (one, or two to compare).
    pub models: Vec<String>,
    pub layout: Layout,
    pub modes: BTreeMap<String, AgentMode>,
    pub goals: BTreeMap<String, [f64; 2]>,
    pub edited: BTreeMap<String, Vec<[f64; 2]>>,
    pub selected_agent: Option<String>,
    pub selected_future: Option<usize>,
    pub step: Option<usize>,
    pub view: Option<SharedView>,
    pub show_truth: bool,
    pub show_uncertainty: bool,
    /// The simulator's re-run of the current edit is shown (synthetic scenes).
    pub show_rerun: bool,
}

impl ShareState {
    pub fn new() -> ShareState {
        ShareState { show_truth: true, ..ShareState::default() }
    }
}

/// Percent-encodes everything but the unreserved characters (RFC 3986).
pub fn encode_component(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for b in s.bytes() {
        if b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.' | b'~') {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out
}

/// Decodes `%XX` escapes; `None` for a malformed escape or bytes that are not UTF-8.
pub fn decode_component(s: &str) -> Option<String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = s.get(i + 1..i + 3)?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

/// Shortest text that parses back to the same `f64`.
fn num(x: f64) -> String {
    format!("{x}")
}

fn parse_f64(s: &str) -> Option<f64> {
    s.parse::<f64>().ok().filter(|x| x.is_finite())
}

fn parse_point_list(s: &str) -> Option<Vec<[f64; 2]>> {
    let values: Vec<f64> = s.split(',').map(parse_f64).collect::<Option<_>>()?;
    (values.len().is_multiple_of(2) && !values.is_empty()).then(|| values.chunks(2).map(|c| [c[0], c[1]]).collect())
}

impl ShareState {
    /// The fragment (without `#`).
    pub fn to_fragment(&self) -> String {
        let mut parts = vec![format!("v={SHARE_VERSION}")];
        if let Some(s) = &self.scene {
            parts.push(format!("scene={}", encode_component(s)));
        }
        if let Some(f) = &self.file {
            parts.push(format!("file={}", encode_component(f)));
        }
        if !self.models.is_empty() {
            parts.push(format!(
                "models={}",
                self.models.iter().map(|m| encode_component(m)).collect::<Vec<_>>().join(",")
            ));
        }
        if self.layout == Layout::SideBySide {
            parts.push("layout=side".into());
        }
        if !self.modes.is_empty() {
            let v: Vec<String> =
                self.modes.iter().map(|(id, m)| format!("{}:{}", encode_component(id), m.code())).collect();
            parts.push(format!("mask={}", v.join(";")));
        }
        if !self.goals.is_empty() {
            let v: Vec<String> = self
                .goals
                .iter()
                .map(|(id, p)| format!("{}:{},{}", encode_component(id), num(p[0]), num(p[1])))
                .collect();
            parts.push(format!("goal={}", v.join(";")));
        }
        if !self.edited.is_empty() {
            let v: Vec<String> = self
                .edited
                .iter()
                .map(|(id, pts)| {
                    let xy: Vec<String> = pts.iter().flat_map(|p| [num(p[0]), num(p[1])]).collect();
                    format!("{}:{}", encode_component(id), xy.join(","))
                })
                .collect();
            parts.push(format!("edit={}", v.join(";")));
        }
        if let Some(a) = &self.selected_agent {
            parts.push(format!("agent={}", encode_component(a)));
        }
        if let Some(f) = self.selected_future {
            parts.push(format!("future={f}"));
        }
        if let Some(s) = self.step {
            parts.push(format!("step={s}"));
        }
        if let Some(v) = self.view {
            parts.push(format!("view={},{},{}", num(v.center_x), num(v.center_y), num(v.scale)));
        }
        if !self.show_truth {
            parts.push("truth=0".into());
        }
        if self.show_uncertainty {
            parts.push("uncertainty=1".into());
        }
        if self.show_rerun {
            parts.push("rerun=1".into());
        }
        parts.join("&")
    }

    /// Parses a fragment (with or without `#`). Returns what could be read and one message per
    /// field that could not; an empty fragment is the default state with no message.
    pub fn parse(fragment: &str) -> (ShareState, Vec<String>) {
        let fragment = fragment.strip_prefix('#').unwrap_or(fragment);
        let mut state = ShareState::new();
        let mut problems = Vec::new();
        if fragment.trim().is_empty() {
            return (state, problems);
        }
        let mut version_seen = false;
        for pair in fragment.split('&').filter(|p| !p.is_empty()) {
            let Some((key, value)) = pair.split_once('=') else {
                problems.push(format!("“{}” is not a key=value pair", truncate(pair)));
                continue;
            };
            let bad = |what: &str| format!("{key}: {what} (“{}”)", truncate(value));
            match key {
                "v" => {
                    version_seen = true;
                    if value != SHARE_VERSION.to_string() {
                        problems.push(format!(
                            "link format version {} is not the version this app reads ({SHARE_VERSION}); read what matched",
                            truncate(value)
                        ));
                    }
                }
                "scene" => match decode_component(value).filter(|s| !s.is_empty()) {
                    Some(s) => state.scene = Some(s),
                    None => problems.push(bad("not a scene id")),
                },
                "file" => match decode_component(value).filter(|s| !s.is_empty()) {
                    Some(f) => state.file = Some(f),
                    None => problems.push(bad("not a file name")),
                },
                "models" => {
                    let ids: Option<Vec<String>> =
                        value.split(',').map(|m| decode_component(m).filter(|m| !m.is_empty())).collect();
                    match ids {
                        Some(ids) if ids.len() <= 2 => state.models = ids,
                        Some(_) => problems.push(bad("at most two models")),
                        None => problems.push(bad("not a list of model ids")),
                    }
                }
                "layout" => match value {
                    "side" => state.layout = Layout::SideBySide,
                    "overlay" => state.layout = Layout::Overlay,
                    _ => problems.push(bad("not `side` or `overlay`")),
                },
                "mask" => {
                    for item in value.split(';') {
                        let parsed = item.split_once(':').and_then(|(id, m)| {
                            Some((decode_component(id).filter(|s| !s.is_empty())?, AgentMode::from_code(m)?))
                        });
                        match parsed {
                            Some((id, mode)) => {
                                state.modes.insert(id, mode);
                            }
                            None => problems.push(format!("mask: “{}” is not agent:p|c|r", truncate(item))),
                        }
                    }
                }
                "goal" => {
                    for item in value.split(';') {
                        let parsed = item.split_once(':').and_then(|(id, p)| {
                            let pts = parse_point_list(p)?;
                            (pts.len() == 1).then_some(())?;
                            Some((decode_component(id).filter(|s| !s.is_empty())?, pts[0]))
                        });
                        match parsed {
                            Some((id, p)) => {
                                state.goals.insert(id, p);
                            }
                            None => problems.push(format!("goal: “{}” is not agent:x,y", truncate(item))),
                        }
                    }
                }
                "edit" => {
                    for item in value.split(';') {
                        let parsed = item.split_once(':').and_then(|(id, p)| {
                            Some((decode_component(id).filter(|s| !s.is_empty())?, parse_point_list(p)?))
                        });
                        match parsed {
                            Some((id, pts)) => {
                                state.edited.insert(id, pts);
                            }
                            None => problems.push(format!("edit: “{}” is not agent:x,y,x,y,…", truncate(item))),
                        }
                    }
                }
                "agent" => match decode_component(value).filter(|s| !s.is_empty()) {
                    Some(s) => state.selected_agent = Some(s),
                    None => problems.push(bad("not an agent id")),
                },
                "future" => match value.parse() {
                    Ok(f) => state.selected_future = Some(f),
                    Err(_) => problems.push(bad("not a future index")),
                },
                "step" => match value.parse() {
                    Ok(s) => state.step = Some(s),
                    Err(_) => problems.push(bad("not a time step")),
                },
                "view" => {
                    let v: Option<Vec<f64>> = value.split(',').map(parse_f64).collect();
                    match v.as_deref() {
                        Some([x, y, s]) if *s > 0.0 => {
                            state.view = Some(SharedView { center_x: *x, center_y: *y, scale: *s })
                        }
                        _ => problems.push(bad("not centre x, centre y, scale")),
                    }
                }
                "truth" => match value {
                    "0" => state.show_truth = false,
                    "1" => state.show_truth = true,
                    _ => problems.push(bad("not 0 or 1")),
                },
                "uncertainty" => match value {
                    "0" => state.show_uncertainty = false,
                    "1" => state.show_uncertainty = true,
                    _ => problems.push(bad("not 0 or 1")),
                },
                "rerun" => match value {
                    "0" => state.show_rerun = false,
                    "1" => state.show_rerun = true,
                    _ => problems.push(bad("not 0 or 1")),
                },
                _ => problems.push(format!("unknown field “{}”", truncate(key))),
            }
        }
        if !version_seen {
            problems.push("the link has no format version (v=1): it may not be a share link of this app".into());
        }
        (state, problems)
    }

    /// The query of this state on `scene` (agent ids to indices), with a message for every agent
    /// the scene does not have and every edit of the wrong length (`horizon` future steps of the
    /// prepared scene).
    pub fn resolve(&self, scene: &Scene, horizon: Option<usize>) -> (Query, Option<usize>, Vec<String>) {
        let index = |id: &str| scene.agents.iter().position(|a| a.id == id);
        let mut problems = Vec::new();
        let mut query = Query::default();
        let missing = |problems: &mut Vec<String>, what: &str, id: &str| {
            problems.push(format!("{what}: scene {} has no agent “{}”; left out", scene.id, truncate(id)))
        };
        for (id, mode) in &self.modes {
            match index(id) {
                Some(a) => query.set_mode(a, *mode),
                None => missing(&mut problems, "mask", id),
            }
        }
        for (id, p) in &self.goals {
            match index(id) {
                Some(a) => query.set_goal(a, *p),
                None => missing(&mut problems, "goal", id),
            }
        }
        for (id, pts) in &self.edited {
            match index(id) {
                Some(a) => match horizon {
                    Some(h) if pts.len() != h => problems.push(format!(
                        "edit: agent “{}” has {} waypoints, the model's horizon is {h}; left out",
                        truncate(id),
                        pts.len()
                    )),
                    _ => {
                        query.modes.insert(a, AgentMode::Condition);
                        query.goals.remove(&a);
                        query.edited.insert(a, pts.clone());
                    }
                },
                None => missing(&mut problems, "edit", id),
            }
        }
        let selected = match &self.selected_agent {
            Some(id) => match index(id) {
                Some(a) => Some(a),
                None => {
                    missing(&mut problems, "agent", id);
                    None
                }
            },
            None => None,
        };
        (query, selected, problems)
    }

    /// Writes `query` (indices) into this state (ids).
    pub fn set_query(&mut self, scene: &Scene, query: &Query) {
        let id = |a: usize| scene.agents.get(a).map(|x| x.id.clone());
        self.modes = query
            .modes
            .iter()
            .filter(|(a, _)| !query.edited.contains_key(a))
            .filter_map(|(a, m)| Some((id(*a)?, *m)))
            .collect();
        self.goals = query.goals.iter().filter_map(|(a, p)| Some((id(*a)?, *p))).collect();
        self.edited = query.edited.iter().filter_map(|(a, p)| Some((id(*a)?, p.clone()))).collect();
    }
}

fn truncate(s: &str) -> String {
    if s.chars().count() > 40 { format!("{}…", s.chars().take(40).collect::<String>()) } else { s.to_string() }
}
