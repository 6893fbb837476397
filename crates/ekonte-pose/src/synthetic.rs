//! Generated poses on the standard body, for tests, benchmarks and a built-in prior when no motion
//! library is at hand.
//!
//! Each pose is built directly as joint positions in the canonical frame (pelvis at the origin,
//! facing +Z, own left +X): a leaning torso with a twisted upper body, arms pointing anywhere in the
//! front and side half-space with the elbow bent toward the front, legs flexed at the hip with the
//! knee bending backwards — the range of everyday key poses, not a motion.

use ekonte_motion::{Joint, JointPositions, Skeleton};
use nalgebra::{Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn normal(rng: &mut ChaCha8Rng, mean: f64, sd: f64) -> f64 {
    // Box–Muller; `gen` is in [0, 1), so 1 − u is in (0, 1] and the log is finite.
    let u1: f64 = 1.0 - rng.gen::<f64>();
    let u2: f64 = rng.gen();
    mean + sd * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A flat, left/right-symmetric body facing +Z (its own left along +X), pelvis at the origin,
/// arms and legs hanging down: every limb lies in the body's frontal plane, so its depth is the
/// one thing a drawing of it leaves open (the tests' known answer).
#[cfg(test)]
pub(crate) fn flat_body() -> JointPositions {
    use Joint::*;
    let mut j = JointPositions::zeros();
    let at = [
        (Pelvis, [0.0, 0.0]),
        (Neck, [0.0, 0.5]),
        (Head, [0.0, 0.7]),
        (ShoulderL, [0.2, 0.45]),
        (ElbowL, [0.25, 0.17]),
        (WristL, [0.3, -0.08]),
        (ShoulderR, [-0.2, 0.45]),
        (ElbowR, [-0.25, 0.17]),
        (WristR, [-0.3, -0.08]),
        (HipL, [0.1, 0.0]),
        (KneeL, [0.12, -0.45]),
        (AnkleL, [0.12, -0.88]),
        (HipR, [-0.1, 0.0]),
        (KneeR, [-0.12, -0.45]),
        (AnkleR, [-0.12, -0.88]),
    ];
    for (k, [x, y]) in at {
        j.set(k, Vector3::new(x, y, 0.0));
    }
    j
}

/// `n` random plausible poses on [`Skeleton::standard`], repeatable from `seed`.
pub fn poses(n: usize, seed: u64) -> Vec<JointPositions> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| pose(&mut rng)).collect()
}

/// One random plausible pose on [`Skeleton::standard`].
pub fn pose(rng: &mut ChaCha8Rng) -> JointPositions {
    let sk = Skeleton::standard();
    let len = |j: Joint| sk.bone_length(j);
    let off = |j: Joint| sk.offsets[j.index()];
    let mut p = JointPositions::zeros();
    let lean = Rotation3::from_axis_angle(&Vector3::x_axis(), normal(rng, 0.08, 0.15))
        * Rotation3::from_axis_angle(&Vector3::z_axis(), normal(rng, 0.0, 0.08));
    let twist = Rotation3::from_axis_angle(&Vector3::y_axis(), normal(rng, 0.0, 0.25));
    let upper = lean * twist;
    p.set(Joint::Neck, lean * off(Joint::Neck));
    let head_dir = (upper * Vector3::new(0.0, 1.0, normal(rng, 0.1, 0.25))).normalize();
    p.set(
        Joint::Head,
        p.get(Joint::Neck) + head_dir * len(Joint::Head),
    );
    let hip_turn = Rotation3::from_axis_angle(&Vector3::y_axis(), normal(rng, 0.0, 0.1));
    for (side, sh, el, wr, hip, kn, an) in [
        (
            1.0,
            Joint::ShoulderL,
            Joint::ElbowL,
            Joint::WristL,
            Joint::HipL,
            Joint::KneeL,
            Joint::AnkleL,
        ),
        (
            -1.0,
            Joint::ShoulderR,
            Joint::ElbowR,
            Joint::WristR,
            Joint::HipR,
            Joint::KneeR,
            Joint::AnkleR,
        ),
    ] {
        p.set(sh, p.get(Joint::Neck) + upper * off(sh));
        // Upper arm: sideways share, down share (negative is up), forward share.
        let arm = Vector3::new(
            side * rng.gen_range(0.0..1.0),
            -rng.gen_range(-0.7..1.0),
            rng.gen_range(-0.5..1.0),
        );
        let arm = upper
            * if arm.norm() < 0.1 {
                Vector3::new(side, -1.0, 0.0)
            } else {
                arm
            }
            .normalize();
        p.set(el, p.get(sh) + arm * len(el));
        // Elbow bends toward the front (and a little inward or up), 0–140°.
        let bend = rng.gen_range(0.0f64..2.4);
        let hint = upper
            * Vector3::new(
                -side * rng.gen_range(0.0..0.6),
                rng.gen_range(-0.3..0.8),
                1.0,
            );
        let perp = (hint - arm * hint.dot(&arm)).normalize();
        let fore = arm * bend.cos() + perp * bend.sin();
        p.set(wr, p.get(el) + fore * len(wr));
        // Legs: hip flexion and a little abduction; the knee bends backwards.
        p.set(hip, hip_turn * off(hip));
        let flex = normal(rng, 0.2, 0.45).clamp(-0.6, 1.8);
        let abd = normal(rng, 0.05, 0.1);
        let thigh = hip_turn
            * Rotation3::from_axis_angle(&Vector3::x_axis(), -flex)
            * Rotation3::from_axis_angle(&Vector3::z_axis(), side * abd)
            * Vector3::new(0.0, -1.0, 0.0);
        p.set(kn, p.get(hip) + thigh * len(kn));
        let knee = normal(rng, 0.35, 0.45).abs().min(2.2);
        let axis = hip_turn * Vector3::x_axis();
        let shin = Rotation3::from_axis_angle(&axis, knee) * thigh;
        p.set(an, p.get(kn) + shin * len(an));
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_keep_the_standard_bone_lengths_and_are_repeatable() {
        let sk = Skeleton::standard();
        let a = poses(50, 3);
        assert_eq!(a, poses(50, 3));
        for p in &a {
            for j in Joint::ALL.into_iter().skip(1) {
                let parent = j.parent().expect("not the root");
                let l = (p.get(j) - p.get(parent)).norm();
                assert!((l - sk.bone_length(j)).abs() < 1e-9, "{j}: {l}");
            }
            // Knees bend backwards: the ankle is not in front of the knee's line by much.
            let thigh = p.get(Joint::KneeL) - p.get(Joint::HipL);
            let shin = p.get(Joint::AnkleL) - p.get(Joint::KneeL);
            assert!(thigh.cross(&shin).x > -1e-9);
        }
    }
}
