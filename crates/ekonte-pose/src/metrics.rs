//! Pose error measures for benchmarks and tests, in the units of the input (metres here).
//!
//! MPJPE: mean per-joint position error after aligning the roots (pelvis). N-MPJPE (Rhodin et al.
//! 2018): the root-aligned prediction scaled by the single factor s = ⟨p, g⟩ / ⟨p, p⟩ that best fits
//! the ground truth. PA-MPJPE: after Procrustes alignment (rotation, scale and translation; Umeyama
//! 1991, reflection excluded).
//!
//! [`bayes_error`]: how often even the best reader takes one of two equally likely readings for
//! the other, from a drawing whose noise blurs their images together.

use ekonte_motion::{JointPositions, JOINT_COUNT};
use nalgebra::{Matrix3, Vector3};

/// Root-aligned mean per-joint error.
pub fn mpjpe(pred: &JointPositions, truth: &JointPositions) -> f64 {
    pred.root_relative().mean_distance(&truth.root_relative())
}

/// Root-aligned, best single scale: (error, scale).
pub fn n_mpjpe(pred: &JointPositions, truth: &JointPositions) -> (f64, f64) {
    let p = pred.root_relative();
    let g = truth.root_relative();
    let pp: f64 = p.0.iter().map(|v| v.norm_squared()).sum();
    let pg: f64 = p.0.iter().zip(g.0.iter()).map(|(a, b)| a.dot(b)).sum();
    let s = if pp > 0.0 { pg / pp } else { 1.0 };
    let scaled = JointPositions(p.0.map(|v| v * s));
    (scaled.mean_distance(&g), s)
}

/// Error after the similarity transform that best maps the prediction onto the truth.
pub fn pa_mpjpe(pred: &JointPositions, truth: &JointPositions) -> f64 {
    let n = JOINT_COUNT as f64;
    let mp = pred.0.iter().sum::<Vector3<f64>>() / n;
    let mg = truth.0.iter().sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    let mut var_p = 0.0;
    for (a, b) in pred.0.iter().zip(truth.0.iter()) {
        let (x, y) = (a - mp, b - mg);
        cov += y * x.transpose();
        var_p += x.norm_squared();
    }
    if var_p <= 0.0 {
        return truth
            .root_relative()
            .mean_distance(&JointPositions::zeros());
    }
    let svd = cov.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return mpjpe(pred, truth);
    };
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * vt;
    let s = (svd.singular_values.component_mul(&d.diagonal())).sum() / var_p;
    let aligned = JointPositions(pred.0.map(|a| mg + r * (a - mp) * s));
    aligned.mean_distance(truth)
}

/// The error rate of the best choice between two equally likely readings whose drawn points lie
/// `separation` noise σ apart (the Euclidean distance of all their points' images over the
/// drawing's σ per coordinate, the noise Gaussian and independent): Φ(−separation / 2). The
/// likelihood ratio of the two is a Gaussian in the separation's direction, and the best
/// reader's threshold sits halfway (the Bayes error of two equal-covariance Gaussians; Duda,
/// Hart & Stork, *Pattern Classification*, 2nd ed., §2.8.3).
pub fn bayes_error(separation: f64) -> f64 {
    0.5 * libm::erfc(separation.max(0.0) / (2.0 * std::f64::consts::SQRT_2))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ekonte_motion::Skeleton;
    use nalgebra::Rotation3;

    #[test]
    fn known_answers() {
        let g = crate::synthetic::poses(1, 1)[0];
        assert!(mpjpe(&g, &g) < 1e-12);
        // Shifted: MPJPE (root-aligned) is 0. Scaled: N-MPJPE is 0 with the inverse scale.
        let shifted = JointPositions(g.0.map(|v| v + Vector3::new(1.0, 2.0, 3.0)));
        assert!(mpjpe(&shifted, &g) < 1e-12);
        let scaled = JointPositions(g.0.map(|v| v * 2.0));
        let (e, s) = n_mpjpe(&scaled, &g);
        assert!(e < 1e-12 && (s - 0.5).abs() < 1e-12);
        assert!(mpjpe(&scaled, &g) > 0.1);
        // Rotated, scaled and shifted: PA-MPJPE is 0, MPJPE is not.
        let r = Rotation3::from_euler_angles(0.3, -1.2, 0.5);
        let moved = JointPositions(g.0.map(|v| r * v * 1.3 + Vector3::new(0.5, 0.0, -4.0)));
        assert!(pa_mpjpe(&moved, &g) < 1e-9);
        assert!(mpjpe(&moved, &g) > 0.05);
        // One joint off by 15 cm: MPJPE = 1 cm.
        let mut off = Skeleton::standard().rest_positions();
        let truth = off;
        off.0[4].x += 0.15;
        assert!((mpjpe(&off, &truth) - 0.01).abs() < 1e-12);
    }

    #[test]
    fn two_readings_drawn_alike_are_a_coin_toss_and_two_sigma_apart_are_confused_one_time_in_six() {
        assert!((bayes_error(0.0) - 0.5).abs() < 1e-12);
        // Φ(−1) and Φ(−2), from the normal table.
        assert!((bayes_error(2.0) - 0.158_655_25).abs() < 1e-7);
        assert!((bayes_error(4.0) - 0.022_750_13).abs() < 1e-7);
        assert!(bayes_error(20.0) < 1e-20);
        let rates: Vec<f64> = (0..20).map(|k| bayes_error(k as f64 * 0.5)).collect();
        assert!(rates.windows(2).all(|w| w[1] < w[0]));
    }
}
