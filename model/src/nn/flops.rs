//! An analytic count of the floating-point operations of one forward pass, as this
//! implementation computes it: every matrix product (2·m·n·k) of the embeddings, the Transformer
//! layers' projections, attention scores, weighted sums and feed-forwards, and the heads.
//! Element-wise work (norms, softmax, activations) is left out; it is a few percent.
//!
//! The cross-attention to the static road graph projects its keys and values once per polyline
//! (every agent-step attends to the same elements), and the decoder's layer T multiplies the
//! features once for all futures (the one-hot future id only adds a row of its weights); both are
//! counted as they run.

use crate::config::ModelConfig;
use crate::input::features::MAX_POLYLINE_POINTS;

/// Sizes of one scene as the model sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ForwardSize {
    pub agents: usize,
    pub steps: usize,
    /// Static road-graph pieces (polylines of at most 20 points).
    pub polylines: usize,
    /// Dynamic road-graph elements (signals).
    pub signals: usize,
}

fn linear(rows: usize, input: usize, output: usize) -> f64 {
    2.0 * rows as f64 * input as f64 * output as f64
}

/// One Transformer layer: `rows` queries over `keys` keys each, keys and values projected on
/// `context_rows` rows (equal to `rows` for self-attention).
fn layer(c: &ModelConfig, rows: usize, keys: usize, context_rows: usize) -> f64 {
    let d = c.d_model;
    let projections = linear(rows, d, d) * 2.0 + linear(context_rows, d, d) * 2.0;
    let attention = 4.0 * rows as f64 * keys as f64 * d as f64;
    let feed_forward = linear(rows, d, c.ff_multiplier * d) + linear(rows, c.ff_multiplier * d, d);
    projections + attention + feed_forward
}

/// A factorized pair (or one flat layer) on an `[agents, steps]` grid.
fn pair(c: &ModelConfig, agents: usize, steps: usize) -> f64 {
    let tokens = agents * steps;
    if c.flat_attention {
        layer(c, tokens, tokens, tokens)
    } else {
        layer(c, tokens, steps, tokens) + layer(c, tokens, agents, tokens)
    }
}

impl ModelConfig {
    /// FLOPs of one forward pass on one scene of `size`.
    pub fn forward_flops(&self, size: ForwardSize) -> f64 {
        let d = self.d_model;
        let ForwardSize { agents: a, steps: t, polylines: gs, signals: gd } = size;
        let (a1, t1, f) = (a + 1, t + 1, self.num_futures);
        let embeddings = linear(a * t, self.agent_input_dim(), d)
            + linear(a * t, d, d)
            + linear(gd * t, self.dynamic_input_dim(), d)
            + linear(gd * t, d, d)
            + linear(gs * MAX_POLYLINE_POINTS, self.static_input_dim(), d)
            + linear(gs * MAX_POLYLINE_POINTS, d, d);
        let self_attention = pair(self, a, t) + 4.0 * pair(self, a1, t1);
        let cross = 2.0 * layer(self, a1 * t1, gs, gs) + 2.0 * layer(self, a1 * t1, gd, gd * t1);
        let anchor_inputs =
            if self.anchor_inputs { linear(f * a1 * t1, crate::nn::decoder::ANCHOR_INPUT_FEATURES, d) } else { 0.0 };
        let decoder = linear(a1 * t1, d, d)
            + anchor_inputs
            + 2.0 * f as f64 * pair(self, a1, t1)
            + linear(f * a * t, d, crate::nn::decoder::TRAJECTORY_OUTPUTS)
            + linear(f * a1, d, d)
            + linear(f * a1, d, 1);
        embeddings + self_attention + cross + decoder
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_model_at_32_agents_is_near_the_reference_count() {
        // The PyTorch peer in ../shared/bench: 202 GFLOP at 32 agents, T = 91, 256 polylines,
        // F = 6; both project the static road graph once.
        let size = ForwardSize { agents: 32, steps: 91, polylines: 256, signals: 16 };
        let gflop = ModelConfig::paper_womd().forward_flops(size) / 1e9;
        assert!((150.0..300.0).contains(&gflop), "{gflop} GFLOP");
    }

    #[test]
    fn cost_grows_about_linearly_with_agents() {
        let c = ModelConfig::paper_womd();
        let at = |a| c.forward_flops(ForwardSize { agents: a, steps: 91, polylines: 256, signals: 16 });
        let ratio = at(128) / at(32);
        assert!(ratio > 3.5 && ratio < 4.5, "128 vs 32 agents: {ratio}×");
    }
}
