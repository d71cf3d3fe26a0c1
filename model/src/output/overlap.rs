//! Inter-prediction overlap, as the paper's Appendix measures it: on the best set of futures (the
//! most likely joint future; for marginal futures each agent's most likely one), an evaluated
//! agent overlaps when its upright 3D box (predicted x, y, z and heading, recorded size) has an
//! intersection over union above 0.01 with another evaluated agent's box at the same step. The
//! rate is the number of agents involved in some overlap over the number of agents.

use crate::output::forecast::{AgentTruth, Forecast};

/// IoU above which two boxes overlap (the paper's 0.01).
pub const OVERLAP_IOU: f32 = 0.01;

/// An upright box: centre, heading and size (length, width, height).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UprightBox {
    pub centre: [f32; 3],
    pub heading: f32,
    pub size: [f32; 3],
}

impl UprightBox {
    /// The footprint's corners, counter-clockwise.
    pub fn corners(&self) -> [[f32; 2]; 4] {
        let (s, c) = self.heading.sin_cos();
        let (hl, hw) = (self.size[0] / 2.0, self.size[1] / 2.0);
        [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)]
            .map(|(u, v)| [self.centre[0] + c * u - s * v, self.centre[1] + s * u + c * v])
    }

    fn volume(&self) -> f32 {
        self.size[0] * self.size[1] * self.size[2]
    }
}

fn cross(o: [f32; 2], a: [f32; 2], b: [f32; 2]) -> f32 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Area of the intersection of two convex counter-clockwise polygons (Sutherland–Hodgman).
pub fn intersection_area(subject: &[[f32; 2]], clip: &[[f32; 2]]) -> f32 {
    let mut poly: Vec<[f32; 2]> = subject.to_vec();
    for i in 0..clip.len() {
        if poly.is_empty() {
            break;
        }
        let (a, b) = (clip[i], clip[(i + 1) % clip.len()]);
        let input = std::mem::take(&mut poly);
        for j in 0..input.len() {
            let (p, q) = (input[j], input[(j + 1) % input.len()]);
            let (dp, dq) = (cross(a, b, p), cross(a, b, q));
            if dp >= 0.0 {
                poly.push(p);
            }
            if (dp >= 0.0) != (dq >= 0.0) {
                let t = dp / (dp - dq);
                poly.push([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]);
            }
        }
    }
    let n = poly.len();
    (0..n).map(|i| poly[i][0] * poly[(i + 1) % n][1] - poly[(i + 1) % n][0] * poly[i][1]).sum::<f32>().abs() / 2.0
}

/// Intersection over union of two upright boxes (footprint intersection × vertical overlap).
pub fn iou_3d(a: &UprightBox, b: &UprightBox) -> f32 {
    let footprint = intersection_area(&a.corners(), &b.corners());
    let (za, zb) = (
        (a.centre[2] - a.size[2] / 2.0, a.centre[2] + a.size[2] / 2.0),
        (b.centre[2] - b.size[2] / 2.0, b.centre[2] + b.size[2] / 2.0),
    );
    let height = (za.1.min(zb.1) - za.0.max(zb.0)).max(0.0);
    let inter = footprint * height;
    let union = a.volume() + b.volume() - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

/// For each agent of `forecast` (whose sizes `truths` give, matched by agent index), whether its
/// box on the best set of futures overlaps another agent's at some step.
pub fn inter_prediction_overlaps(forecast: &Forecast, truths: &[AgentTruth]) -> Vec<bool> {
    let best = forecast.best_futures();
    let size = |agent: usize| truths.iter().find(|t| t.agent == agent).map_or([0.0; 3], |t| t.size);
    let n = forecast.agents.len();
    let mut overlaps = vec![false; n];
    for i in 0..n {
        for j in i + 1..n {
            let (a, b) = (&forecast.agents[i], &forecast.agents[j]);
            let (pa, pb) = (&a.positions[best[i]], &b.positions[best[j]]);
            let (ha, hb) = (&a.headings[best[i]], &b.headings[best[j]]);
            let hit = (0..pa.len().min(pb.len())).any(|t| {
                let box_a = UprightBox { centre: pa[t], heading: ha[t], size: size(a.agent) };
                let box_b = UprightBox { centre: pb[t], heading: hb[t], size: size(b.agent) };
                iou_3d(&box_a, &box_b) > OVERLAP_IOU
            });
            if hit {
                overlaps[i] = true;
                overlaps[j] = true;
            }
        }
    }
    overlaps
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit(x: f32, y: f32, heading: f32) -> UprightBox {
        UprightBox { centre: [x, y, 0.0], heading, size: [2.0, 2.0, 2.0] }
    }

    #[test]
    fn iou_of_hand_computed_boxes() {
        assert!((iou_3d(&unit(0.0, 0.0, 0.0), &unit(0.0, 0.0, 0.0)) - 1.0).abs() < 1e-6);
        // Shifted by 1 m: footprint overlap 2 m², volumes 8: 4 / (16 − 4) = 1/3.
        assert!((iou_3d(&unit(0.0, 0.0, 0.0), &unit(1.0, 0.0, 0.0)) - 1.0 / 3.0).abs() < 1e-5);
        // A square rotated 45° inside the same square: intersection is an octagon of area 8(√2 − 1).
        let octagon = 8.0 * (2f32.sqrt() - 1.0);
        let want = octagon * 2.0 / (16.0 - octagon * 2.0);
        assert!((iou_3d(&unit(0.0, 0.0, 0.0), &unit(0.0, 0.0, std::f32::consts::FRAC_PI_4)) - want).abs() < 1e-4);
        // Touching edges and disjoint boxes do not overlap.
        assert_eq!(iou_3d(&unit(0.0, 0.0, 0.0), &unit(2.0, 0.0, 0.0)), 0.0);
        assert_eq!(iou_3d(&unit(0.0, 0.0, 0.0), &unit(5.0, 5.0, 0.3)), 0.0);
        // Vertical separation: same footprint, 3 m apart in z.
        let high = UprightBox { centre: [0.0, 0.0, 3.0], ..unit(0.0, 0.0, 0.0) };
        assert_eq!(iou_3d(&unit(0.0, 0.0, 0.0), &high), 0.0);
    }

    #[test]
    fn threshold_edge_of_the_overlap_iou() {
        // 2×2×2 boxes shifted along x by d intersect in i = 4·(2 − d); IoU = i / (16 − i) is 0.01
        // at i = 16/101, that is at 2 − d = 4/101.
        let d_edge = 2.0 - 4.0 / 101.0;
        assert!(iou_3d(&unit(0.0, 0.0, 0.0), &unit(d_edge - 0.01, 0.0, 0.0)) > OVERLAP_IOU);
        assert!(iou_3d(&unit(0.0, 0.0, 0.0), &unit(d_edge + 0.01, 0.0, 0.0)) < OVERLAP_IOU);
    }
}
