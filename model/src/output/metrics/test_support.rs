//! Hand-built ground truths and futures shared by the metrics tests.

use crate::output::forecast::{AgentForecast, AgentTruth};
use scene::AgentKind;

/// A truth along +x at `speed` from the origin (its current state), valid at every one of
/// `steps` future steps of 0.1 s, heading 0.
pub fn straight(agent: usize, speed: f32, steps: usize) -> AgentTruth {
    AgentTruth {
        agent,
        kind: AgentKind::Vehicle,
        size: [4.0, 2.0, 1.5],
        positions: (1..=steps).map(|t| [speed * 0.1 * t as f32, 0.0, 0.0]).collect(),
        headings: vec![0.0; steps],
        speeds: vec![speed; steps],
        valid: vec![true; steps],
        current_speed: speed,
        current: Some(([0.0; 3], 0.0, speed)),
    }
}

/// [`straight`] of another kind.
pub fn straight_kind(agent: usize, kind: AgentKind, speed: f32, steps: usize) -> AgentTruth {
    AgentTruth { kind, ..straight(agent, speed, steps) }
}

/// Futures that are the truth shifted by `offsets` (dx, dy) at every step.
pub fn shifted(truth: &AgentTruth, offsets: &[(f32, f32)], probs: &[f32]) -> AgentForecast {
    AgentForecast {
        agent: truth.agent,
        positions: offsets
            .iter()
            .map(|&(dx, dy)| truth.positions.iter().map(|p| [p[0] + dx, p[1] + dy, 0.0]).collect())
            .collect(),
        headings: vec![vec![0.0; truth.positions.len()]; offsets.len()],
        scales: vec![vec![[1.0; 2]; truth.positions.len()]; offsets.len()],
        probabilities: probs.to_vec(),
    }
}
