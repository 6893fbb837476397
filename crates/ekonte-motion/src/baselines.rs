//! The two in-betweening baselines of Harvey et al. 2020, "Robust motion in-betweening"
//! (SIGGRAPH, §6.1): **Zero-Velocity**, which holds the last context frame for the whole gap, and
//! **Interp**, which linearly interpolates the root position (LERP) and spherically interpolates
//! every local joint rotation (SLERP) from the last context frame to the target frame.
//!
//! Both return the frames of a gap of `n` steps *including* its two ends (`n + 1` poses), so
//! frame 0 is the start key and frame `n` the end key; Zero-Velocity's last frame is therefore the
//! start key again (it never reaches the target, as in the paper).

use crate::body::{Pose, JOINT_COUNT};

/// LERP of the root and SLERP of each joint rotation, `t` in [0, 1] (shortest arc).
pub fn lerp_pose(a: &Pose, b: &Pose, t: f64) -> Pose {
    let mut rotations = a.rotations;
    for (i, r) in rotations.iter_mut().enumerate().take(JOINT_COUNT) {
        // `try_slerp` fails only for opposite rotations; nlerp is then as good as any choice.
        *r = a.rotations[i]
            .try_slerp(&b.rotations[i], t, 1e-9)
            .unwrap_or_else(|| a.rotations[i].nlerp(&b.rotations[i], t));
    }
    Pose {
        root: a.root.lerp(&b.root, t),
        rotations,
    }
}

/// Zero-Velocity: the start pose held for `n + 1` frames.
pub fn zero_velocity(start: &Pose, n: usize) -> Vec<Pose> {
    vec![*start; n + 1]
}

/// Interp: LERP of the root and SLERP of the joint rotations from `start` (frame 0) to `end`
/// (frame `n`); `n = 0` gives the start pose alone.
pub fn interp(start: &Pose, end: &Pose, n: usize) -> Vec<Pose> {
    if n == 0 {
        return vec![*start];
    }
    (0..=n)
        .map(|i| lerp_pose(start, end, i as f64 / n as f64))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::Joint;
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn interp_hits_both_ends_and_the_midpoint_is_half_the_angle() {
        let a = Pose::rest();
        let mut b = Pose::rest();
        b.root = Vector3::new(1.0, 0.9, -2.0);
        b.rotations[Joint::KneeL.index()] =
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 1.2);
        let frames = interp(&a, &b, 4);
        assert_eq!(frames.len(), 5);
        assert_eq!(frames[0], a);
        assert!((frames[4].root - b.root).norm() < 1e-12);
        let mid = &frames[2];
        assert!((mid.root - Vector3::new(0.5, 0.45, -1.0)).norm() < 1e-12);
        assert!((mid.rotations[Joint::KneeL.index()].angle() - 0.6).abs() < 1e-12);
        assert_eq!(interp(&a, &b, 0), vec![a]);
    }

    #[test]
    fn zero_velocity_holds_the_start() {
        let mut a = Pose::rest();
        a.root.x = 3.0;
        let frames = zero_velocity(&a, 3);
        assert_eq!(frames.len(), 4);
        assert!(frames.iter().all(|f| *f == a));
    }
}
