//! Goal stars and waypoints: where the map shows them and what dragging them does to the query.

use super::Analysis;
use crate::query::AgentMode;
use leptos::prelude::*;
use scene::{Scene, Stride};

/// Rounds a world coordinate to the centimetre (short, exact share links).
fn cm(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

impl Analysis {
    /// Which goal stars are shown: the AV's always, and the selected agent's when it is
    /// predicted (not while its future is edited).
    pub fn star_agents(&self, scene: &Scene) -> Vec<usize> {
        let q = self.query.get();
        let mut v: Vec<usize> = scene.av.into_iter().collect();
        v.extend(q.goals.keys().copied());
        if let Some(s) = self.selected_agent.get()
            && !self.editing.get()
        {
            v.push(s);
        }
        v.retain(|&x| x < scene.agents.len() && q.mode(x) == AgentMode::Predict);
        v.sort_unstable();
        v.dedup();
        v
    }

    /// The star of `agent`: its goal, else the end of its most likely predicted future, else its
    /// last recorded position.
    pub fn star_position(&self, scene: &Scene, agent: usize) -> Option<[f64; 2]> {
        if let Some(g) = self.query.with(|q| q.goals.get(&agent).copied()) {
            return Some(g);
        }
        let from_prediction = self.round.with(|r| {
            let p = r.predictions.first()?;
            let f = p.forecast.agents.iter().position(|x| x.agent == agent)?;
            let best = p.forecast.best_futures()[f];
            let end = *p.forecast.agents[f].positions[best].last()?;
            Some(p.frame.to_world(end))
        });
        from_prediction.or_else(|| {
            let t = &scene.agents.get(agent)?.track;
            t.valid_steps().last().map(|s| [t.x[s], t.y[s]])
        })
    }

    /// The waypoints of `agent`'s future as the editor shows them: its edit, else its recorded
    /// future at the first model's steps (held at the last valid position where the record
    /// ends).
    pub fn waypoints(&self, scene: &Scene, agent: usize) -> Vec<[f64; 2]> {
        if let Some(e) = self.query.with(|q| q.edited.get(&agent).cloned()) {
            return e;
        }
        let stride = self.first_model_stride(scene).unwrap_or_else(|| Stride::new(1, &scene.timing));
        let t = &scene.agents[agent].track;
        let c = scene.timing.current_step;
        let mut last = [t.x[c], t.y[c]];
        stride
            .future_steps(scene.timing.num_steps)
            .map(|s| {
                if t.valid[s] {
                    last = [t.x[s], t.y[s]];
                }
                last
            })
            .collect()
    }

    /// A goal star dragged to world position `to`: the agent is predicted towards it.
    pub fn move_goal(&self, agent: usize, to: [f64; 2]) {
        self.query.update(|q| q.set_goal(agent, [cm(to[0]), cm(to[1])]));
    }

    /// Waypoint `index` of `agent`'s future dragged to world position `to`: its neighbours
    /// follow with a Gaussian falloff over about two steps, and the agent is conditioned on the
    /// edited future.
    pub fn move_waypoint(&self, agent: usize, index: usize, to: [f64; 2]) {
        let Some(s) = self.scene_untracked() else { return };
        let mut pts = self.waypoints(&s, agent);
        let Some(old) = pts.get(index).copied() else { return };
        let (dx, dy) = (to[0] - old[0], to[1] - old[1]);
        for (i, p) in pts.iter_mut().enumerate() {
            let w = (-((i as f64 - index as f64).powi(2)) / (2.0 * 1.5f64.powi(2))).exp();
            *p = [cm(p[0] + w * dx), cm(p[1] + w * dy)];
        }
        self.query.update(|q| {
            q.set_mode(agent, AgentMode::Condition);
            q.edited.insert(agent, pts);
        });
    }
}
