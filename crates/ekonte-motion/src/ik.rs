//! Inverse kinematics on the canonical body: joint positions → a [`Pose`], and a two-bone leg
//! solver that pins a foot.
//!
//! Key poses arrive as joint positions (pose estimation, or any other source). [`skeleton_from_keys`]
//! measures a [`Skeleton`] from them and [`solve`] turns each set of positions into joint rotations:
//! - the pelvis and the neck each carry three children, so their rotation is fully determined by
//!   an orthonormal frame: x along the right→left hip (or shoulder) line, y along the spine
//!   (pelvis→neck, neck→head) made orthogonal to x by Gram–Schmidt, z = x × y (forward, since the
//!   rest pose faces +Z with its left on +X);
//! - every limb joint has one child, so only the bone's direction is known: its global rotation is
//!   the shortest arc (swing) that takes the reference rotation's bone direction onto the measured
//!   one, which keeps the reference's twist about the bone (the swing–twist decomposition);
//! - leaf joints (head, wrists, ankles) move no joint, so their rotation is the reference's.
//!
//! The leg solver is the analytic two-bone IK (law of cosines, knee kept in the plane of the
//! current knee), as used for foot-contact clean-up in motion synthesis (e.g. Kovar, Schreiner &
//! Gleicher 2002, "Footskate cleanup for motion capture editing").

use crate::body::{Joint, JointPositions, Pose, Skeleton, JOINT_COUNT};
use nalgebra::{Matrix3, Rotation3, Unit, UnitQuaternion, Vector3};

/// Why positions could not be turned into a skeleton or a pose.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    #[error("no key poses to measure a skeleton from")]
    NoPoses,
    #[error("pose {pose}: joints `{a}` and `{b}` coincide, so bone `{b}` has no direction")]
    ZeroBone {
        pose: usize,
        a: &'static str,
        b: &'static str,
    },
    #[error("pose {pose}: the {what} is degenerate (its side line is parallel to the spine)")]
    DegenerateFrame { pose: usize, what: &'static str },
}

/// The three-child joints whose rotation comes from a frame: (joint, left child, right child, up child).
const FRAMED: [(Joint, Joint, Joint, Joint); 2] = [
    (Joint::Pelvis, Joint::HipL, Joint::HipR, Joint::Neck),
    (Joint::Neck, Joint::ShoulderL, Joint::ShoulderR, Joint::Head),
];

/// The orthonormal frame of a three-child joint (columns x = left, y = up, z = forward).
fn frame(
    p: &JointPositions,
    left: Joint,
    right: Joint,
    centre: Joint,
    up: Joint,
) -> Option<Matrix3<f64>> {
    let x = p.get(left) - p.get(right);
    let u = p.get(up) - p.get(centre);
    let x = x.try_normalize(1e-12)?;
    let y = (u - x * u.dot(&x)).try_normalize(1e-9)?;
    let z = x.cross(&y);
    Some(Matrix3::from_columns(&[x, y, z]))
}

fn quat_from_frame(m: Matrix3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

/// The shortest rotation taking direction `a` onto direction `b` (a half turn about any
/// perpendicular axis when they are opposite).
pub fn swing(a: &Vector3<f64>, b: &Vector3<f64>) -> UnitQuaternion<f64> {
    if let Some(q) = UnitQuaternion::rotation_between(a, b) {
        return q;
    }
    let perp = if a.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let axis = Unit::new_normalize(a.cross(&perp));
    UnitQuaternion::from_axis_angle(&axis, std::f64::consts::PI)
}

/// The joint whose rotation sets the direction of the bone to `child`'s only child, for the
/// single-child joints (the limbs).
fn only_child(j: Joint) -> Option<Joint> {
    use Joint::*;
    match j {
        ShoulderL => Some(ElbowL),
        ElbowL => Some(WristL),
        ShoulderR => Some(ElbowR),
        ElbowR => Some(WristR),
        HipL => Some(KneeL),
        KneeL => Some(AnkleL),
        HipR => Some(KneeR),
        KneeR => Some(AnkleR),
        _ => None,
    }
}

/// Measures a skeleton from key positions: the spine and hip/shoulder offsets as seen in the
/// pelvis and neck frames (averaged over the keys), the limbs along the standard T-pose directions
/// with the mean measured bone lengths. Positions made by [`Skeleton::forward`] of one skeleton
/// give back offsets that reproduce them exactly through [`solve`].
pub fn skeleton_from_keys(keys: &[JointPositions]) -> Result<Skeleton, IkError> {
    if keys.is_empty() {
        return Err(IkError::NoPoses);
    }
    let standard = Skeleton::standard();
    let mut offsets = [Vector3::zeros(); JOINT_COUNT];
    for (i, p) in keys.iter().enumerate() {
        for j in Joint::ALL {
            if let Some(par) = j.parent() {
                if (p.get(j) - p.get(par)).norm() < 1e-9 {
                    return Err(IkError::ZeroBone {
                        pose: i,
                        a: par.name(),
                        b: j.name(),
                    });
                }
            }
        }
        for (centre, l, r, u) in FRAMED {
            let what = if centre == Joint::Pelvis {
                "pelvis frame"
            } else {
                "shoulder frame"
            };
            let m = frame(p, l, r, centre, u).ok_or(IkError::DegenerateFrame { pose: i, what })?;
            for child in [l, r, u] {
                offsets[child.index()] += m.transpose() * (p.get(child) - p.get(centre));
            }
        }
        for j in Joint::ALL {
            if let Some(c) = only_child(j) {
                offsets[c.index()] +=
                    standard.offsets[c.index()].normalize() * (p.get(c) - p.get(j)).norm();
            }
        }
    }
    let n = keys.len() as f64;
    for o in offsets.iter_mut() {
        *o /= n;
    }
    Ok(Skeleton { offsets })
}

/// Global rotation of every joint under a pose (the rotation that carries its children's offsets).
pub fn global_rotations(pose: &Pose) -> [UnitQuaternion<f64>; JOINT_COUNT] {
    let mut g = [UnitQuaternion::identity(); JOINT_COUNT];
    for j in Joint::ALL {
        let i = j.index();
        g[i] = match j.parent() {
            None => pose.rotations[i],
            Some(p) => g[p.index()] * pose.rotations[i],
        };
    }
    g
}

/// Rotations that put `skeleton`'s joints at `target` (exactly, when the target's bone geometry is
/// the skeleton's). `reference` gives the twist about each limb bone and the leaf rotations; without
/// one, limbs take the shortest swing from their parent's frame and leaves stay unrotated.
/// Degenerate frames (coinciding joints) fall back on the reference's rotation.
pub fn solve(skeleton: &Skeleton, target: &JointPositions, reference: Option<&Pose>) -> Pose {
    let reference_local = reference
        .map(|r| r.rotations)
        .unwrap_or([UnitQuaternion::identity(); JOINT_COUNT]);
    let mut global = [UnitQuaternion::identity(); JOINT_COUNT];
    let mut local = [UnitQuaternion::identity(); JOINT_COUNT];
    // Rotation of a frame joint: the target's frame times the inverse of the skeleton's own rest frame.
    let rest = skeleton.rest_positions();
    for j in Joint::ALL {
        let i = j.index();
        let parent_global = j
            .parent()
            .map(|p| global[p.index()])
            .unwrap_or_else(UnitQuaternion::identity);
        let fallback = parent_global * reference_local[i];
        let g = if let Some(&(c, l, r, u)) = FRAMED.iter().find(|f| f.0 == j) {
            match (frame(target, l, r, c, u), frame(&rest, l, r, c, u)) {
                (Some(m), Some(m0)) => quat_from_frame(m * m0.transpose()),
                _ => fallback,
            }
        } else if let Some(c) = only_child(j) {
            let want = target.get(c) - target.get(j);
            let have = fallback * skeleton.offsets[c.index()];
            if want.norm() > 1e-12 && have.norm() > 1e-12 {
                swing(&have, &want) * fallback
            } else {
                fallback
            }
        } else {
            fallback
        };
        global[i] = g;
        local[i] = parent_global.inverse() * g;
    }
    Pose {
        root: target.get(Joint::Pelvis),
        rotations: local,
    }
}

/// One leg of the body: hip, knee and ankle joints.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Leg {
    Left,
    Right,
}

impl Leg {
    pub const BOTH: [Leg; 2] = [Leg::Left, Leg::Right];

    pub fn joints(self) -> (Joint, Joint, Joint) {
        match self {
            Leg::Left => (Joint::HipL, Joint::KneeL, Joint::AnkleL),
            Leg::Right => (Joint::HipR, Joint::KneeR, Joint::AnkleR),
        }
    }
}

/// Moves `leg`'s ankle to `ankle_target` (or as near as the leg reaches) by rotating hip and knee,
/// keeping the knee in the plane of its current position and the ankle's global orientation.
pub fn place_foot(skeleton: &Skeleton, pose: &mut Pose, leg: Leg, ankle_target: &Vector3<f64>) {
    let (hip, knee, ankle) = leg.joints();
    let pos = skeleton.forward(pose);
    let global = global_rotations(pose);
    let h = pos.get(hip);
    let k = pos.get(knee);
    let l1 = skeleton.bone_length(knee);
    let l2 = skeleton.bone_length(ankle);
    let to_target = ankle_target - h;
    let Some(u) = to_target.try_normalize(1e-9) else {
        return;
    };
    let d = to_target
        .norm()
        .clamp((l1 - l2).abs() + 1e-6, l1 + l2 - 1e-6);
    let a = (l1 * l1 - l2 * l2 + d * d) / (2.0 * d);
    let r = (l1 * l1 - a * a).max(0.0).sqrt();
    // The knee stays in its current bend plane. Near a straight leg that plane is ill-defined, so
    // a little of the thigh's own forward axis is mixed in: it decides only when the bend is tiny
    // (where the knee barely leaves the hip–ankle line anyway), so the knee cannot flip sides.
    let thigh_forward = global[hip.index()] * Vector3::z();
    let perp = |v: Vector3<f64>| v - u * v.dot(&u);
    let pole = (perp(k - h) + perp(thigh_forward) * (0.02 * l1))
        .try_normalize(1e-12)
        .unwrap_or_else(|| {
            u.cross(&Vector3::x())
                .try_normalize(1e-12)
                .unwrap_or(Vector3::z())
        });
    let k_new = h + u * a + pole * r;
    let a_new = h + u * d;
    let g_pelvis_side = global[Joint::Pelvis.index()];
    let g_hip_old = global[hip.index()];
    let g_hip = swing(&(g_hip_old * skeleton.offsets[knee.index()]), &(k_new - h)) * g_hip_old;
    let g_knee_pre = g_hip * pose.rotations[knee.index()];
    let g_knee = swing(
        &(g_knee_pre * skeleton.offsets[ankle.index()]),
        &(a_new - k_new),
    ) * g_knee_pre;
    let g_ankle_old = global[ankle.index()];
    pose.rotations[hip.index()] = g_pelvis_side.inverse() * g_hip;
    pose.rotations[knee.index()] = g_hip.inverse() * g_knee;
    pose.rotations[ankle.index()] = g_knee.inverse() * g_ankle_old;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_pose() -> Pose {
        let mut pose = Pose::rest();
        pose.root = Vector3::new(0.3, 0.95, -1.2);
        let e = |r: f64, p: f64, y: f64| UnitQuaternion::from_euler_angles(r, p, y);
        pose.rotations[Joint::Pelvis.index()] = e(0.1, 0.7, -0.05);
        pose.rotations[Joint::Neck.index()] = e(0.2, -0.1, 0.05);
        pose.rotations[Joint::ShoulderL.index()] = e(0.3, 0.2, -1.1);
        pose.rotations[Joint::ElbowL.index()] = e(0.0, 1.2, 0.0);
        pose.rotations[Joint::ShoulderR.index()] = e(-0.2, 0.1, 1.0);
        pose.rotations[Joint::ElbowR.index()] = e(0.0, -0.8, 0.0);
        pose.rotations[Joint::HipL.index()] = e(-0.6, 0.1, 0.05);
        pose.rotations[Joint::KneeL.index()] = e(0.9, 0.0, 0.0);
        pose.rotations[Joint::HipR.index()] = e(0.4, -0.1, 0.0);
        pose.rotations[Joint::KneeR.index()] = e(0.2, 0.0, 0.0);
        pose
    }

    #[test]
    fn positions_of_a_known_pose_are_recovered_exactly() {
        let sk = Skeleton::standard();
        let target = sk.forward(&sample_pose());
        let measured = skeleton_from_keys(&[target]).unwrap();
        for j in Joint::ALL.into_iter().skip(1) {
            assert!(
                (measured.bone_length(j) - sk.bone_length(j)).abs() < 1e-9,
                "{j}"
            );
        }
        let pose = solve(&measured, &target, None);
        let back = measured.forward(&pose);
        assert!(
            back.mean_distance(&target) < 1e-9,
            "{}",
            back.mean_distance(&target)
        );
        // With the true pose as reference, the rotations themselves come back (twist included).
        let again = solve(&sk, &target, Some(&sample_pose()));
        for j in [Joint::ShoulderL, Joint::ElbowL, Joint::HipR, Joint::KneeL] {
            let want = sample_pose().rotations[j.index()];
            assert!(again.rotations[j.index()].angle_to(&want) < 1e-9, "{j}");
        }
    }

    #[test]
    fn degenerate_keys_are_errors() {
        assert_eq!(skeleton_from_keys(&[]), Err(IkError::NoPoses));
        let mut p = Skeleton::standard().rest_positions();
        p.set(Joint::ElbowL, p.get(Joint::ShoulderL));
        let err = skeleton_from_keys(&[p]).unwrap_err();
        assert!(
            err.to_string()
                .contains("`shoulder_l` and `elbow_l` coincide"),
            "{err}"
        );
    }

    #[test]
    fn foot_placement_reaches_a_reachable_target_and_keeps_the_foot_orientation() {
        let sk = Skeleton::standard();
        let mut pose = sample_pose();
        let before = sk.forward(&pose);
        let g_before = global_rotations(&pose)[Joint::AnkleL.index()];
        let target = before.get(Joint::AnkleL) + Vector3::new(0.05, 0.04, -0.06);
        place_foot(&sk, &mut pose, Leg::Left, &target);
        let after = sk.forward(&pose);
        assert!((after.get(Joint::AnkleL) - target).norm() < 1e-9);
        assert!((after.get(Joint::AnkleR) - before.get(Joint::AnkleR)).norm() < 1e-12);
        let g_after = global_rotations(&pose)[Joint::AnkleL.index()];
        assert!(g_after.angle_to(&g_before) < 1e-9);
    }
}
