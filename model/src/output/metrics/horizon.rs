//! Evaluation horizons and the miss criterion: WOMD's miss thresholds and their speed scale.

/// An evaluation horizon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Horizon {
    /// Seconds after the current step.
    pub seconds: f32,
    /// The same in steps (step `steps` after the current one).
    pub steps: usize,
}

impl Horizon {
    /// The horizon `seconds` after the current step at step length `dt`.
    pub fn at(seconds: f32, dt: f32) -> Horizon {
        Horizon { seconds, steps: (seconds / dt).round().max(1.0) as usize }
    }

    /// WOMD's 3, 5 and 8 s at `dt`, keeping those within `future_steps`; if none fit, the last
    /// future step alone.
    pub fn womd(dt: f32, future_steps: usize) -> Vec<Horizon> {
        let h: Vec<Horizon> =
            [3.0, 5.0, 8.0].map(|s| Horizon::at(s, dt)).into_iter().filter(|h| h.steps <= future_steps).collect();
        if h.is_empty() && future_steps > 0 {
            vec![Horizon { seconds: future_steps as f32 * dt, steps: future_steps }]
        } else {
            h
        }
    }

    /// A label such as `"3s"` or `"4.8s"`.
    pub fn label(&self) -> String {
        let rounded = (self.seconds * 10.0).round() / 10.0;
        if rounded.fract() == 0.0 { format!("{}s", rounded as i32) } else { format!("{rounded}s") }
    }
}

/// What counts as a miss.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MissCriterion {
    /// WOMD: speed-scaled lateral/longitudinal thresholds in the ground-truth heading frame.
    Waymo,
    /// Argoverse: final displacement above this many metres (2.0 in the paper's Argoverse table).
    Distance(f32),
}

/// WOMD's (lateral, longitudinal) miss thresholds at `seconds`, before speed scaling (Waymo's
/// `lateral_miss_threshold` / `longitudinal_miss_threshold` at 3, 5, 8 s; interpolated between,
/// proportional below 3 s, held past 8 s).
pub fn base_thresholds(seconds: f32) -> (f32, f32) {
    const TABLE: [(f32, f32, f32); 3] = [(3.0, 1.0, 2.0), (5.0, 1.8, 3.6), (8.0, 3.0, 6.0)];
    if seconds <= TABLE[0].0 {
        let r = seconds / TABLE[0].0;
        return (TABLE[0].1 * r, TABLE[0].2 * r);
    }
    for w in TABLE.windows(2) {
        let (a, b) = (w[0], w[1]);
        if seconds <= b.0 {
            let r = (seconds - a.0) / (b.0 - a.0);
            return (a.1 + r * (b.1 - a.1), a.2 + r * (b.2 - a.2));
        }
    }
    (TABLE[2].1, TABLE[2].2)
}

/// WOMD's speed scale of the miss thresholds (`speed_lower_bound` 1.4 m/s → `speed_scale_lower`
/// 0.5, `speed_upper_bound` 11 m/s → `speed_scale_upper` 1.0, linear between).
pub fn speed_scale(speed: f32) -> f32 {
    const LOW: f32 = 1.4;
    const HIGH: f32 = 11.0;
    if speed < LOW {
        0.5
    } else if speed > HIGH {
        1.0
    } else {
        0.5 + 0.5 * (speed - LOW) / (HIGH - LOW)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thresholds_and_speed_scale_at_their_edges() {
        assert_eq!(base_thresholds(3.0), (1.0, 2.0));
        assert_eq!(base_thresholds(5.0), (1.8, 3.6));
        assert_eq!(base_thresholds(8.0), (3.0, 6.0));
        assert_eq!(base_thresholds(1.5), (0.5, 1.0));
        assert_eq!(base_thresholds(9.0), (3.0, 6.0));
        assert_eq!(speed_scale(1.0), 0.5);
        assert_eq!(speed_scale(11.5), 1.0);
        assert!((speed_scale(6.2) - 0.75).abs() < 1e-6);
    }

    #[test]
    fn womd_horizons_fit_the_future() {
        let steps = |h: Vec<Horizon>| h.iter().map(|h| h.steps).collect::<Vec<_>>();
        assert_eq!(steps(Horizon::womd(0.1, 80)), vec![30, 50, 80]);
        assert_eq!(steps(Horizon::womd(0.1, 60)), vec![30, 50]);
        assert_eq!(steps(Horizon::womd(0.1, 20)), vec![20]);
        assert_eq!(Horizon::at(4.8, 0.1).label(), "4.8s");
        assert_eq!(Horizon::at(3.0, 0.1).label(), "3s");
    }
}
