//! Average precision of scored detections, as Waymo's `ComputeMeanAveragePrecision` computes it.

/// Interpolated average precision of `detections` (score, true positive) with `positives`
/// ground-truth objects: detections by descending score, **false positives first among equal
/// scores** (Waymo's `SortSamples`, the pessimistic order), precision made monotone (the best at
/// any higher recall), and the area under that curve. 0 without positives.
pub fn average_precision(detections: &[(f32, bool)], positives: usize) -> f32 {
    if positives == 0 {
        return 0.0;
    }
    let mut sorted = detections.to_vec();
    // `false < true`: among equal scores the false positives come first.
    sorted.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let (mut tp, mut fp) = (0usize, 0usize);
    let mut curve: Vec<(f32, f32)> = Vec::with_capacity(sorted.len());
    for (_, hit) in sorted {
        if hit {
            tp += 1
        } else {
            fp += 1
        }
        curve.push((tp as f32 / positives as f32, tp as f32 / (tp + fp) as f32));
    }
    // Interpolate: precision at recall r is the best precision at any recall ≥ r.
    for i in (0..curve.len().saturating_sub(1)).rev() {
        curve[i].1 = curve[i].1.max(curve[i + 1].1);
    }
    let mut ap = 0.0;
    let mut last_recall = 0.0;
    for (recall, precision) in curve {
        ap += (recall - last_recall) * precision;
        last_recall = recall;
    }
    ap
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn average_precision_of_hand_computed_lists() {
        assert_eq!(average_precision(&[(0.9, true), (0.5, true)], 2), 1.0);
        // FP first, then TP: precision 0.5 at recall 1.
        assert_eq!(average_precision(&[(0.9, false), (0.5, true)], 1), 0.5);
        // TP, FP, TP with 2 positives: recall .5 @ p 1, recall 1 @ p 2/3 → 0.5 + 0.5·2/3.
        assert!((average_precision(&[(0.9, true), (0.6, false), (0.3, true)], 2) - (0.5 + 1.0 / 3.0)).abs() < 1e-6);
        // A positive never detected caps recall.
        assert_eq!(average_precision(&[(0.9, true)], 2), 0.5);
        assert_eq!(average_precision(&[(0.9, false)], 0), 0.0);
    }

    #[test]
    fn equal_scores_put_false_positives_first() {
        // One TP and one FP at the same score, in either order of addition: FP first gives
        // precision 0 at recall 0, then ½ at recall 1 → AP ½ (TP first would give 1).
        assert_eq!(average_precision(&[(0.5, true), (0.5, false)], 1), 0.5);
        assert_eq!(average_precision(&[(0.5, false), (0.5, true)], 1), 0.5);
        // Ties only reorder within a score: 0.9 TP, then at 0.4 FP, TP (2 positives):
        // recall ½ @ 1, then ½ @ ½, then 1 @ ⅔ → ½·1 + ½·⅔ = ⅚.
        let ap = average_precision(&[(0.9, true), (0.4, true), (0.4, false)], 2);
        assert!((ap - 5.0 / 6.0).abs() < 1e-6, "{ap}");
    }
}
