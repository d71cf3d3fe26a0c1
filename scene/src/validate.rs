//! [`Scene::validate`]: every check a scene must pass before any crate uses it.

use super::{MAX_PREDICTED_AGENTS, SCENE_FORMAT_VERSION, Scene};
use std::collections::HashSet;
use std::fmt;

/// One problem in a scene, naming the field and index, e.g. `agents[3].track.x[17]`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ValidationError {
    /// Path of the offending field, with indices.
    pub field: String,
    pub problem: String,
}

impl fmt::Display for ValidationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.field, self.problem)
    }
}

/// Every problem found in a scene (at most [`ValidationErrors::LIMIT`] are kept; `total` counts all).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub struct ValidationErrors {
    pub errors: Vec<ValidationError>,
    pub total: usize,
}

impl ValidationErrors {
    /// Most problems kept, so that a scene full of NaN does not build a huge report.
    pub const LIMIT: usize = 50;
}

impl fmt::Display for ValidationErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid scene ({} problem{})", self.total, if self.total == 1 { "" } else { "s" })?;
        for e in &self.errors {
            write!(f, "; {e}")?;
        }
        if self.total > self.errors.len() {
            write!(f, "; and {} more", self.total - self.errors.len())?;
        }
        Ok(())
    }
}

#[derive(Default)]
struct Report {
    errors: Vec<ValidationError>,
    total: usize,
}

impl Report {
    fn push(&mut self, field: impl FnOnce() -> String, problem: impl Into<String>) {
        self.total += 1;
        if self.errors.len() < ValidationErrors::LIMIT {
            self.errors.push(ValidationError { field: field(), problem: problem.into() });
        }
    }

    fn finite_f64(&mut self, values: &[f64], field: &dyn Fn() -> String) {
        for (i, v) in values.iter().enumerate() {
            if !v.is_finite() {
                self.push(|| format!("{}[{i}]", field()), format!("not finite ({v})"));
            }
        }
    }

    fn finite_f32(&mut self, values: &[f32], field: &dyn Fn() -> String) {
        for (i, v) in values.iter().enumerate() {
            if !v.is_finite() {
                self.push(|| format!("{}[{i}]", field()), format!("not finite ({v})"));
            }
        }
    }

    fn length(&mut self, len: usize, expected: usize, field: &dyn Fn() -> String) -> bool {
        if len != expected {
            self.push(field, format!("has {len} steps, timing.num_steps is {expected}"));
            return false;
        }
        true
    }
}

impl Scene {
    /// Checks the scene: supported version, finite values, per-step arrays of `num_steps`
    /// (no ragged arrays), unique agent and polyline ids, current step in range, AV, predicted
    /// and interacting indices in range and distinct, positive sizes, non-empty polylines.
    /// Never panics; lists every problem with the field and index it concerns.
    pub fn validate(&self) -> Result<(), ValidationErrors> {
        let mut r = Report::default();
        if self.version != SCENE_FORMAT_VERSION {
            r.push(
                || "version".into(),
                format!("unsupported scene format version {} (this build reads {SCENE_FORMAT_VERSION})", self.version),
            );
        }
        if self.id.is_empty() {
            r.push(|| "id".into(), "is empty");
        }

        let t = &self.timing;
        if !(t.dt.is_finite() && t.dt > 0.0) {
            r.push(|| "timing.dt".into(), format!("must be a positive number of seconds, is {}", t.dt));
        }
        if t.num_steps == 0 {
            r.push(|| "timing.num_steps".into(), "is 0");
        }
        if t.current_step >= t.num_steps {
            r.push(
                || "timing.current_step".into(),
                format!("is {}, out of range for {} steps", t.current_step, t.num_steps),
            );
        }

        if self.agents.is_empty() {
            r.push(|| "agents".into(), "scene has no agent");
        }
        let mut ids = HashSet::new();
        for (a, agent) in self.agents.iter().enumerate() {
            if !ids.insert(agent.id.as_str()) {
                r.push(|| format!("agents[{a}].id"), format!("duplicate agent id {:?}", agent.id));
            }
            for (name, v) in [("length", agent.length), ("width", agent.width), ("height", agent.height)] {
                if !v.is_finite() || v < 0.0 {
                    r.push(|| format!("agents[{a}].{name}"), format!("must be finite and non-negative, is {v}"));
                }
            }
            let tr = &agent.track;
            let n = t.num_steps;
            let field = |col: &'static str| move || format!("agents[{a}].track.{col}");
            if r.length(tr.x.len(), n, &field("x")) {
                r.finite_f64(&tr.x, &field("x"));
            }
            if r.length(tr.y.len(), n, &field("y")) {
                r.finite_f64(&tr.y, &field("y"));
            }
            if r.length(tr.z.len(), n, &field("z")) {
                r.finite_f64(&tr.z, &field("z"));
            }
            if r.length(tr.heading.len(), n, &field("heading")) {
                r.finite_f32(&tr.heading, &field("heading"));
            }
            if r.length(tr.vx.len(), n, &field("vx")) {
                r.finite_f32(&tr.vx, &field("vx"));
            }
            if r.length(tr.vy.len(), n, &field("vy")) {
                r.finite_f32(&tr.vy, &field("vy"));
            }
            r.length(tr.valid.len(), n, &field("valid"));
        }

        let num_agents = self.agents.len();
        if let Some(av) = self.av
            && av >= num_agents
        {
            r.push(|| "av".into(), format!("agent index {av} out of range for {num_agents} agents"));
        }
        if self.to_predict.len() > MAX_PREDICTED_AGENTS {
            r.push(
                || "to_predict".into(),
                format!("{} agents to predict, at most {MAX_PREDICTED_AGENTS}", self.to_predict.len()),
            );
        }
        let mut seen = HashSet::new();
        for (k, &i) in self.to_predict.iter().enumerate() {
            if i >= num_agents {
                r.push(|| format!("to_predict[{k}]"), format!("agent index {i} out of range for {num_agents} agents"));
            } else if !seen.insert(i) {
                r.push(|| format!("to_predict[{k}]"), format!("agent index {i} listed twice"));
            }
        }
        if let Some(pair) = self.interacting_pair {
            for (k, &i) in pair.iter().enumerate() {
                if i >= num_agents {
                    r.push(
                        || format!("interacting_pair[{k}]"),
                        format!("agent index {i} out of range for {num_agents} agents"),
                    );
                }
            }
            if pair[0] == pair[1] {
                r.push(|| "interacting_pair".into(), format!("names agent {} twice", pair[0]));
            }
        }

        let mut polyline_ids = HashSet::new();
        for (p, poly) in self.road_graph.polylines.iter().enumerate() {
            if !polyline_ids.insert(poly.id) {
                r.push(|| format!("road_graph.polylines[{p}].id"), format!("duplicate polyline id {}", poly.id));
            }
            if poly.points.is_empty() {
                r.push(|| format!("road_graph.polylines[{p}].points"), "polyline has no point");
            }
            for (i, pt) in poly.points.iter().enumerate() {
                if pt.iter().any(|v| !v.is_finite()) {
                    r.push(
                        || format!("road_graph.polylines[{p}].points[{i}]"),
                        format!("not finite ({}, {}, {})", pt[0], pt[1], pt[2]),
                    );
                }
            }
        }

        for (s, signal) in self.signals.iter().enumerate() {
            if signal.stop_point.iter().any(|v| !v.is_finite()) {
                r.push(|| format!("signals[{s}].stop_point"), "not finite");
            }
            r.length(signal.states.len(), t.num_steps, &|| format!("signals[{s}].states"));
        }

        if r.total == 0 { Ok(()) } else { Err(ValidationErrors { errors: r.errors, total: r.total }) }
    }
}
