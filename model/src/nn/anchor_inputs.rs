//! The anchor inputs of layer T (ours, not the paper's; [`crate::nn::decoder::DecoderConfig::anchor_inputs`]):
//! what T reads of the anchors at every agent-step of every future, beside the encoding and the
//! future id.
//!
//! - **Its own anchor** ([`OWN_FEATURES`] values): `x/S`, `y/S`, `(x² + y²)/S²` (`S` =
//!   [`ANCHOR_INPUT_SCALE_M`]; the square lets an attention product of two agents' rows hold
//!   minus their squared distance), `cos`, `sin` of its heading and the gap in units of 8 s.
//! - **The others seen from it** ([`OTHERS_FEATURES`] values): every other real agent's anchor of
//!   the same future at the same step, placed in the frame of this anchor (its position and
//!   heading), summarised as a driver reads a scene: the gap to the nearest agent ahead in its
//!   corridor (`dx > 0.5 m`, `|dy| < 2 m`) as `exp(−gap/10 m)` and `exp(−gap/30 m)`, the distance
//!   to the nearest agent as `exp(−r/5 m)` and `exp(−r/15 m)`, and where the nearest agents are
//!   (`tanh` of their longitudinal and lateral offsets over 20 m, weighted by `softmax(−r/2 m)`).
//!   Nobody there reads 0 in every value but the gaps, `exp(−10)` and `exp(−10/3)` (100 m).
//! - **The leader kept, driven through or not** ([`TRACKED_FEATURES`] values, since
//!   2026-12-24): the gap above forgets a leader as soon as this anchor reaches it — an anchor
//!   that drives on through a stopped AV sees nobody ahead from then on, exactly where the
//!   follower should have stopped. Here an agent that was ahead in the corridor at this step or
//!   any earlier one (the past included) stays tracked while it is laterally in the corridor,
//!   and its longitudinal offset is read signed: `tanh(dx/10 m)` of the nearest tracked
//!   (negative once this anchor has passed it) and the overshoot `min(max(−dx, 0), 50 m)/10 m`,
//!   how far this anchor has driven through it — the distance the follower's future has to give
//!   back. Nobody tracked reads `tanh(10)` and 0.
//! - **Conflicts ahead along the anchors** (the last [`CONFLICT_FEATURES`] of the others' values):
//!   how close anyone's anchor comes to this agent's at the same step, `exp(−r²/2σ²)` with
//!   `σ` = [`CONFLICT_SIGMA_M`] and `r` the nearest distance at that step, looked for at this step
//!   and every later one, discounted by the seconds to it (the gap channel's difference) as
//!   `exp(−Δt/2 s)` and `exp(−Δt/6 s)`, the largest taken. Under CMP the conditioned agent's
//!   anchor is its shown future, so a partner whose anchor would be where the AV is shown to be
//!   a few seconds ahead reads it here — the conflict a driver yields at, which the leader gap
//!   (same step, own corridor) does not see when the paths cross.
//!
//! Why the others: under CMP the conditioned agent's anchor at its shown steps *is* its shown
//! future (gap 0), so a follower's row reads how far ahead the AV will be at that step along its
//! own anchor — the quantity a driver reacts to — as one value instead of a difference of
//! absolute coordinates that two attention layers of 16-wide heads would have to compute.

use burn::module::Param;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::{Device, Tensor, TensorData};

/// Values of an agent's own anchor (module docs).
pub const OWN_FEATURES: usize = 6;

/// Values of the others seen from an agent's anchor (module docs), the conflicts ahead last.
pub const OTHERS_FEATURES: usize = 6 + TRACKED_FEATURES + CONFLICT_FEATURES;

/// Values of the leader kept when this anchor drives through it (module docs).
pub const TRACKED_FEATURES: usize = 2;

/// The largest overshoot read, metres (module docs).
const OVERSHOOT_CAP_M: f64 = 50.0;

/// Values of the conflicts ahead along the anchors (module docs).
pub const CONFLICT_FEATURES: usize = 2;

/// The distance scale of a conflict between two anchors at one step, metres.
pub const CONFLICT_SIGMA_M: f64 = 3.0;

/// The time scales a conflict ahead is discounted by, seconds.
const CONFLICT_HORIZONS_S: [f64; CONFLICT_FEATURES] = [2.0, 6.0];

/// Values per agent-step that [`crate::nn::decoder::Decoder::anchor_input`] reads.
pub const ANCHOR_INPUT_FEATURES: usize = OWN_FEATURES + OTHERS_FEATURES;

/// The length scale of the own-anchor inputs, metres.
pub const ANCHOR_INPUT_SCALE_M: f64 = 50.0;

/// Half the width of the corridor ahead in which the nearest agent is the leader, metres.
pub const CORRIDOR_HALF_WIDTH_M: f64 = 2.0;

/// What a gap reads when nobody is ahead in the corridor, metres.
const NO_LEADER_M: f64 = 100.0;

/// What a distance reads to an agent that is not there (padding, or the agent itself), metres.
const ABSENT_M: f64 = 1000.0;

/// `Linear(ANCHOR_INPUT_FEATURES → d)` without bias, burn's default initialisation scaled by
/// `scale` (0: zero).
pub fn anchor_input_layer(d: usize, scale: f64, device: &Device) -> Linear {
    let mut linear = LinearConfig::new(ANCHOR_INPUT_FEATURES, d).with_bias(false).init(device);
    linear.weight = Param::from_tensor(linear.weight.val().mul_scalar(scale).detach());
    linear
}

/// The anchor inputs of T: `[batch, futures, agents + 1, time + 1, ANCHOR_INPUT_FEATURES]`, zero
/// for the artificial agent and step; detached (the anchors are inputs, not parameters).
///
/// # Shapes
/// - `anchors`: `[batch, futures or 1, agents, time, 5]` (position, heading, gap)
/// - `agent_mask`: `[batch, agents + 1]` (1 for a real agent; the artificial one last)
pub fn anchor_features(anchors: Tensor<5>, agent_mask: Tensor<2>, futures: usize, time_1: usize) -> Tensor<5> {
    let [b, _, a, t, c] = anchors.dims();
    let agents_1 = agent_mask.dims()[1];
    let anchors = anchors.detach().expand([b, futures, a, t, c]);
    let channel = |k: usize| anchors.clone().slice([0..b, 0..futures, 0..a, 0..t, k..k + 1]);
    let (x, y) = (channel(0).div_scalar(ANCHOR_INPUT_SCALE_M), channel(1).div_scalar(ANCHOR_INPUT_SCALE_M));
    let r2 = x.clone().powi_scalar(2).add(y.clone().powi_scalar(2));
    let heading = channel(3);
    let gap = channel(4).div_scalar(8.0);
    let others = others_seen_from_anchor(anchors.clone(), agent_mask.detach().slice([0..b, 0..a]));
    let values = Tensor::cat(vec![x, y, r2, heading.clone().cos(), heading.sin(), gap, others], 4);
    let device = values.device();
    let zeros = |shape: [usize; 5]| Tensor::<5>::zeros(shape, &device);
    let padded = Tensor::cat(vec![values, zeros([b, futures, a, time_1 - t, ANCHOR_INPUT_FEATURES])], 3);
    Tensor::cat(vec![padded, zeros([b, futures, agents_1 - a, time_1, ANCHOR_INPUT_FEATURES])], 2)
}

/// The others seen from each agent's anchor (module docs).
///
/// # Shapes
/// - `anchors`: `[batch, futures, agents, time, 5]`
/// - `real`: `[batch, agents]` (1 for a real agent)
/// - output: `[batch, futures, agents, time, OTHERS_FEATURES]`
pub fn others_seen_from_anchor(anchors: Tensor<5>, real: Tensor<2>) -> Tensor<5> {
    let [b, f, a, t, _] = anchors.dims();
    let device = anchors.device();
    // [batch, futures, agents, time] per channel, then i (the viewer) on axis 2, j on axis 3.
    let channel = |k: usize| anchors.clone().slice([0..b, 0..f, 0..a, 0..t, k..k + 1]).reshape([b, f, a, t]);
    let (x, y, heading) = (channel(0), channel(1), channel(3));
    let viewer = |v: Tensor<4>| v.reshape([b, f, a, 1, t]);
    let seen = |v: Tensor<4>| v.reshape([b, f, 1, a, t]);
    let (ddx, ddy) = (seen(x.clone()).sub(viewer(x)), seen(y.clone()).sub(viewer(y)));
    let (cos, sin) = (viewer(heading.clone().cos()), viewer(heading.sin()));
    let dx = ddx.clone().mul(cos.clone()).add(ddy.clone().mul(sin.clone()));
    let dy = ddy.mul(cos).sub(ddx.mul(sin));
    // j is another real agent: real, and not the viewer itself.
    let not_self: Vec<f32> = (0..a * a).map(|k| if k / a == k % a { 0.0 } else { 1.0 }).collect();
    let not_self = Tensor::<2>::from_data(TensorData::new(not_self, [a, a]), &device).reshape([1, 1, a, a, 1]);
    let other = real.reshape([b, 1, 1, a, 1]).mul(not_self).expand([b, f, a, a, t]);
    let absent = other.clone().lower_elem(0.5);
    // Another real agent laterally in this anchor's corridor, wherever along it.
    let beside = dy.clone().abs().lower_elem(CORRIDOR_HALF_WIDTH_M).bool_and(absent.clone().bool_not());
    let ahead = dx.clone().greater_elem(0.5).bool_and(beside.clone());
    // Ahead in the corridor at this step or any earlier one, and still laterally in it.
    let tracked = ahead.clone().float().cumsum(4).greater_elem(0.5).bool_and(beside);
    let kept = dx.clone().mask_fill(tracked.bool_not(), NO_LEADER_M).min_dim(3).clamp(-NO_LEADER_M, NO_LEADER_M);
    let overshoot = kept.clone().neg().clamp(0.0, OVERSHOOT_CAP_M).div_scalar(10.0);
    let kept = kept.div_scalar(10.0).tanh();
    let gap = dx.clone().mask_fill(ahead.bool_not(), NO_LEADER_M).min_dim(3).clamp(0.0, NO_LEADER_M);
    let r = dx.clone().powi_scalar(2).add(dy.clone().powi_scalar(2)).sqrt().mask_fill(absent, ABSENT_M);
    let nearest = r.clone().min_dim(3);
    let weights = burn::tensor::activation::softmax(r.div_scalar(-2.0), 3).mul(other);
    // The weights are 0 where nobody is (padding, the agent itself), the softmax's spread there too.
    let where_ = |v: Tensor<5>| v.mul(weights.clone()).sum_dim(3).div_scalar(20.0).tanh();
    let (near_dx, near_dy) = (where_(dx), where_(dy));
    let decay = |v: &Tensor<5>, scale: f64| v.clone().div_scalar(-scale).exp();
    let seconds = channel(4).reshape([b, f, a, 1, t]);
    let conflicts = conflicts_ahead(nearest.clone(), seconds);
    let mut values = vec![
        decay(&gap, 10.0),
        decay(&gap, 30.0),
        decay(&nearest, 5.0),
        decay(&nearest, 15.0),
        near_dx,
        near_dy,
        kept,
        overshoot,
    ];
    values.extend(conflicts);
    // [batch, futures, agents, 1, time] each → [batch, futures, agents, time, OTHERS_FEATURES].
    Tensor::cat(values, 3).swap_dims(3, 4)
}

/// The conflicts ahead along the anchors (module docs), one value per time scale of
/// [`CONFLICT_HORIZONS_S`]: at step `s`, `max over u ≥ s of exp(−r_u²/2σ²) · exp(−(g_u − g_s)/τ)`.
///
/// # Shapes
/// - `nearest`: `[batch, futures, agents, 1, time]`: the nearest other anchor's distance, metres
/// - `seconds`: `[batch, futures, agents, 1, time]`: the anchors' gap channel (seconds to the
///   agent's nearest visible step, growing by the step's length along a hidden future)
/// - output: [`CONFLICT_FEATURES`] of `[batch, futures, agents, 1, time]`
pub fn conflicts_ahead(nearest: Tensor<5>, seconds: Tensor<5>) -> Vec<Tensor<5>> {
    let [b, f, a, _, t] = nearest.dims();
    let device = nearest.device();
    let sigma2 = 2.0 * CONFLICT_SIGMA_M * CONFLICT_SIGMA_M;
    // [.., s, u]: the closeness at step u (broadcast over s) and the seconds from s to u — never
    // below 0, as the gap shrinks again toward a later visible step (a goal).
    let close = nearest.powi_scalar(2).div_scalar(-sigma2).exp();
    let ahead = seconds.clone().sub(seconds.reshape([b, f, a, t, 1])).clamp_min(0.0);
    let later: Vec<f32> = (0..t * t).map(|k| if k % t >= k / t { 1.0 } else { 0.0 }).collect();
    let later = Tensor::<2>::from_data(TensorData::new(later, [t, t]), &device).reshape([1, 1, 1, t, t]);
    CONFLICT_HORIZONS_S
        .iter()
        .map(|&tau| {
            let seen = close.clone().mul(ahead.clone().div_scalar(-tau).exp()).mul(later.clone());
            seen.max_dim(4).reshape([b, f, a, 1, t])
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One future, one step: `agents` as (x, y, heading).
    fn anchors(agents: &[(f32, f32, f32)], d: &Device) -> Tensor<5> {
        let values: Vec<f32> = agents.iter().flat_map(|&(x, y, h)| [x, y, 0.0, h, 1.0]).collect();
        Tensor::from_data(TensorData::new(values, [1, 1, agents.len(), 1, 5]), d)
    }

    fn values(t: Tensor<5>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().expect("f32")
    }

    #[test]
    fn the_leader_is_the_nearest_agent_ahead_in_the_corridor_and_nothing_else() {
        let d = Device::flex();
        // Agent 0 at the origin heading east; agent 1 12 m ahead, 0.5 m left (the leader); agent
        // 2 5 m behind (the nearest, not a leader); agent 3 4 m ahead but 3 m to the right
        // (outside the corridor); agent 4 right on top of agent 0 but padding.
        let scene = [(0.0, 0.0, 0.0), (12.0, 0.5, 0.0), (-5.0, 0.0, 0.0), (4.0, -3.0, 0.0), (0.1, 0.0, 0.0)];
        let real = Tensor::<2>::from_data(TensorData::new(vec![1.0f32, 1.0, 1.0, 1.0, 0.0], [1, 5]), &d);
        let out = values(others_seen_from_anchor(anchors(&scene, &d), real));
        let row = &out[..OTHERS_FEATURES];
        let close = |got: f32, want: f64| assert!((got as f64 - want).abs() < 1e-4, "{got} against {want}: {row:?}");
        close(row[0], (-12.0f64 / 10.0).exp());
        close(row[1], (-12.0f64 / 30.0).exp());
        close(row[2], (-5.0f64 / 5.0).exp());
        close(row[3], (-5.0f64 / 15.0).exp());
        // The two nearest, at 5 m each, are behind (2) and 3 m to the right (3): their mean
        // lateral offset −1.5 m (agent 1, 12 m away, weighs e^−3.5 as much).
        assert!((row[5] - (-1.49f32 / 20.0).tanh()).abs() < 2e-3, "nearest agents are to the right: {row:?}");
        // Agent 2 (behind, heading east) has agents 0 and 1 ahead in its corridor: the leader is 0, 5 m.
        let row2 = &out[2 * OTHERS_FEATURES..3 * OTHERS_FEATURES];
        assert!((row2[0] as f64 - (-0.5f64).exp()).abs() < 1e-4, "{row2:?}");
        // Agent 1 has nobody ahead.
        let row1 = &out[OTHERS_FEATURES..2 * OTHERS_FEATURES];
        assert!(row1[0] < 1e-4 && (row1[1] as f64 - (-100.0f64 / 30.0).exp()).abs() < 1e-4, "{row1:?}");
    }

    #[test]
    fn the_others_are_seen_in_the_frame_of_the_anchor_whatever_the_scene_frame() {
        let d = Device::flex();
        let scene = [(1.0, 2.0, 0.3), (9.0, 5.0, 0.1), (-3.0, 4.0, 2.0)];
        let real = Tensor::<2>::ones([1, 3], &d);
        let before = values(others_seen_from_anchor(anchors(&scene, &d), real.clone()));
        // The whole scene turned by 1.1 rad about (4, −7) and shifted.
        let (c, s) = (1.1f32.cos(), 1.1f32.sin());
        let turned: Vec<(f32, f32, f32)> =
            scene.iter().map(|&(x, y, h)| (4.0 + c * x - s * y + 30.0, -7.0 + s * x + c * y, h + 1.1)).collect();
        let after = values(others_seen_from_anchor(anchors(&turned, &d), real));
        for (k, (p, q)) in before.iter().zip(&after).enumerate() {
            assert!((p - q).abs() < 1e-4, "value {k}: {p} against {q}");
        }
        // And the agent alone in its scene sees nobody.
        let alone = values(others_seen_from_anchor(anchors(&scene[..1], &d), Tensor::ones([1, 1], &d)));
        assert!(alone[0] < 1e-4 && alone[2].abs() < 1e-6 && alone[4] == 0.0 && alone[5] == 0.0, "{alone:?}");
    }

    #[test]
    fn a_leader_driven_through_stays_tracked_with_the_overshoot_and_no_one_else_is() {
        let d = Device::flex();
        // Three steps. Agent 0 drives east at 10 m a step from the origin; agent 1 stands 15 m
        // ahead of it in its lane (a stopped AV); agent 2 stands 3 m to the left of agent 0's
        // lane, 25 m ahead (never in the corridor); agent 3 starts 8 m behind agent 0 and stays
        // behind at first, then (step 2) is 1 m ahead (in the corridor from then on).
        let steps = 3;
        let path = |agent: usize, s: usize| -> (f32, f32) {
            match agent {
                0 => (10.0 * s as f32, 0.0),
                1 => (15.0, 0.2),
                2 => (25.0, 3.0),
                _ => [(-8.0, 0.0), (5.0, 0.0), (21.0, 0.0)][s],
            }
        };
        let mut rows = Vec::new();
        for agent in 0..4 {
            for s in 0..steps {
                let (x, y) = path(agent, s);
                rows.extend([x, y, 0.0, 0.0, s as f32]);
            }
        }
        let anchors = Tensor::<5>::from_data(TensorData::new(rows, [1, 1, 4, steps, 5]), &d);
        let out = values(others_seen_from_anchor(anchors, Tensor::ones([1, 4], &d)));
        let read = |agent: usize, step: usize| {
            let start = (agent * steps + step) * OTHERS_FEATURES + 6;
            (out[start] as f64, out[start + 1] as f64)
        };
        let close = |got: (f64, f64), want: (f64, f64)| {
            assert!((got.0 - want.0).abs() < 1e-4 && (got.1 - want.1).abs() < 1e-4, "{got:?} against {want:?}")
        };
        // Agent 0: 15 m to agent 1 at step 0, 5 m at step 1, then 5 m through it at step 2 —
        // where the plain gap sees agent 3 (1 m ahead) instead and agent 1 no more; the nearest
        // tracked is then agent 1 at −5 m (agent 3 at +1 m).
        close(read(0, 0), ((1.5f64).tanh(), 0.0));
        close(read(0, 1), ((0.5f64).tanh(), 0.0));
        close(read(0, 2), ((-0.5f64).tanh(), 0.5));
        // Agent 1 (standing) has agent 2 outside its corridor and agents 0 and 3 behind it, until
        // they pass it: agent 0 at step 2 is 5 m ahead of it (tracked from step 2 on), agent 3
        // 6 m ahead.
        close(read(1, 0), ((10.0f64).tanh(), 0.0));
        close(read(1, 1), ((10.0f64).tanh(), 0.0));
        close(read(1, 2), ((0.5f64).tanh(), 0.0));
    }

    #[test]
    fn a_conflict_ahead_is_read_before_it_discounted_by_the_seconds_to_it() {
        let d = Device::flex();
        // Two agents over five steps of 1 s (gaps 0, 1, 2, 3, 4: the first step visible):
        // agent 0 drives east along y = 0, agent 1 north along x = 20, their anchors 1 m apart
        // at step 2 and far apart at every other step.
        let steps = 5;
        let mut rows = Vec::new();
        for agent in 0..2 {
            for s in 0..steps {
                let (x, y, h) = if agent == 0 {
                    (10.0 * s as f32, 0.0, 0.0)
                } else {
                    (20.0, 10.0 * (s as f32 - 2.0) + 1.0, std::f32::consts::FRAC_PI_2)
                };
                rows.extend([x, y, 0.0, h, s as f32]);
            }
        }
        let anchors = Tensor::<5>::from_data(TensorData::new(rows, [1, 1, 2, steps, 5]), &d);
        let out = values(others_seen_from_anchor(anchors, Tensor::ones([1, 2], &d)));
        let conflict = |agent: usize, step: usize, k: usize| {
            out[(agent * steps + step) * OTHERS_FEATURES + OTHERS_FEATURES - CONFLICT_FEATURES + k] as f64
        };
        let at = (-1.0f64 / (2.0 * CONFLICT_SIGMA_M * CONFLICT_SIGMA_M)).exp();
        for agent in 0..2 {
            // Two seconds ahead from step 0, one from step 1, now at step 2.
            for (step, seconds) in [(0, 2.0), (1, 1.0), (2, 0.0)] {
                for (k, tau) in [2.0f64, 6.0].into_iter().enumerate() {
                    let want = at * (-seconds / tau).exp();
                    let got = conflict(agent, step, k);
                    assert!((got - want).abs() < 1e-4, "agent {agent} step {step} scale {k}: {got} against {want}");
                }
            }
            // Once passed, it is behind: at steps 3 and 4 the anchors are 15 m and more apart.
            assert!(conflict(agent, 3, 1) < 1e-4 && conflict(agent, 4, 0) < 1e-4, "{out:?}");
        }
    }

    #[test]
    fn t_reads_the_own_anchor_then_the_others_and_zero_for_the_artificial_agent_and_step() {
        let d = Device::flex();
        let scene = [(10.0, 0.0, 0.0), (22.0, 0.0, 0.0)];
        let mask = Tensor::<2>::ones([1, 3], &d);
        let all = anchor_features(anchors(&scene, &d), mask, 2, 2);
        assert_eq!(all.dims(), [1, 2, 3, 2, ANCHOR_INPUT_FEATURES]);
        let values = values(all);
        // Future 1 (the one anchor is every future's), agent 0, step 0: x/50 = 0.2, then the
        // leader 12 m ahead.
        let row = |f: usize, agent: usize, step: usize| {
            let start = ((f * 3 + agent) * 2 + step) * ANCHOR_INPUT_FEATURES;
            &values[start..start + ANCHOR_INPUT_FEATURES]
        };
        assert!((row(1, 0, 0)[0] - 0.2).abs() < 1e-6, "{:?}", row(1, 0, 0));
        assert!((row(1, 0, 0)[OWN_FEATURES] as f64 - (-1.2f64).exp()).abs() < 1e-5, "{:?}", row(1, 0, 0));
        assert!(row(1, 0, 1).iter().chain(row(1, 2, 0)).all(|v| *v == 0.0), "artificial step and agent");
    }
}
