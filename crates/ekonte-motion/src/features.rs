//! Pose vectors: the eigenspace's input x_t (ARCHITECTURE.md, "Eigenspace"), and back.
//!
//! Layout of x_t ([`DIMS`] = 64 numbers):
//!
//! | index | what |
//! |---|---|
//! | `0..60` | for each joint of [`ROTATED_JOINTS`] (the ten non-leaf joints), its local rotation in the continuous 6D representation of Zhou et al., "On the continuity of rotation representations in neural networks" (CVPR 2019): the first two columns of the rotation matrix, column-major. The pelvis rotation is taken relative to the body's facing frame (its heading removed), so the vector does not depend on which way the body faces. |
//! | `60` | root (pelvis) height above the ground plane, metres |
//! | `61, 62` | root planar velocity in the facing frame (x = the body's left, z = its forward), m/s × [`ROOT_MOTION_SCALE`] |
//! | `63` | yaw rate (turning left positive), rad/s × [`ROOT_MOTION_SCALE`] |
//!
//! The facing frame is the rotation about +Y that carries +X to the pelvis's left axis projected on
//! the ground (the hip line stays horizontal when the body bows or sits, so the heading is stable).
//! Velocities are forward differences (the last frame repeats the one before), so integrating them
//! from the first frame's root position and heading reproduces the clip exactly.
//!
//! Leaf rotations (head, wrists, ankles) move no joint and are not part of the vector; the inverse
//! sets them to the identity.

use crate::body::{Joint, Pose};
use crate::clip::Clip;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// The joints whose rotations enter the pose vector, in vector order.
pub const ROTATED_JOINTS: [Joint; 10] = [
    Joint::Pelvis,
    Joint::Neck,
    Joint::ShoulderL,
    Joint::ElbowL,
    Joint::ShoulderR,
    Joint::ElbowR,
    Joint::HipL,
    Joint::KneeL,
    Joint::HipR,
    Joint::KneeR,
];

/// Length of a pose vector.
pub const DIMS: usize = 64;
/// Index of the root height.
pub const ROOT_HEIGHT: usize = 60;
/// Index of the planar velocity (x, z in the facing frame).
pub const ROOT_VELOCITY: usize = 61;
/// Index of the yaw rate.
pub const YAW_RATE: usize = 63;
/// Scale on root velocities (m/s, rad/s) so that a walk's root motion weighs about as much in the
/// eigenspace as a joint rotation's change.
pub const ROOT_MOTION_SCALE: f64 = 0.25;

/// One pose vector.
pub type PoseVector = [f64; DIMS];

/// Heading of a body rotation: the angle about +Y of its facing frame.
pub fn heading(pelvis: &UnitQuaternion<f64>) -> f64 {
    let left = pelvis * Vector3::x();
    // forward = left × Y
    let (fx, fz) = (-left.z, left.x);
    if fx.abs() + fz.abs() < 1e-12 {
        let f = pelvis * Vector3::z();
        return f.x.atan2(f.z);
    }
    fx.atan2(fz)
}

fn yaw(angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), angle)
}

fn wrap(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut a = a % two_pi;
    if a > std::f64::consts::PI {
        a -= two_pi;
    } else if a < -std::f64::consts::PI {
        a += two_pi;
    }
    a
}

fn put_6d(out: &mut [f64], q: &UnitQuaternion<f64>) {
    let m = q.to_rotation_matrix();
    let m = m.matrix();
    out[0] = m[(0, 0)];
    out[1] = m[(1, 0)];
    out[2] = m[(2, 0)];
    out[3] = m[(0, 1)];
    out[4] = m[(1, 1)];
    out[5] = m[(2, 1)];
}

/// The rotation nearest a 6D vector (Gram–Schmidt on its two columns).
pub fn rotation_from_6d(v: &[f64]) -> UnitQuaternion<f64> {
    let a = Vector3::new(v[0], v[1], v[2]);
    let b = Vector3::new(v[3], v[4], v[5]);
    let Some(x) = a.try_normalize(1e-12) else {
        return UnitQuaternion::identity();
    };
    let Some(y) = (b - x * x.dot(&b)).try_normalize(1e-12) else {
        return UnitQuaternion::identity();
    };
    let z = x.cross(&y);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[x, y, z],
    )))
}

/// The pose vector of one pose with the given root motion (velocity in the facing frame, m/s, and
/// yaw rate, rad/s). For a single key pose with no motion, pass zeros.
pub fn pose_vector(pose: &Pose, velocity: [f64; 2], yaw_rate: f64) -> PoseVector {
    let mut x = [0.0; DIMS];
    let face = yaw(heading(&pose.rotations[0]));
    for (i, j) in ROTATED_JOINTS.iter().enumerate() {
        let q = if *j == Joint::Pelvis {
            face.inverse() * pose.rotations[0]
        } else {
            pose.rotations[j.index()]
        };
        put_6d(&mut x[i * 6..i * 6 + 6], &q);
    }
    x[ROOT_HEIGHT] = pose.root.y;
    x[ROOT_VELOCITY] = velocity[0] * ROOT_MOTION_SCALE;
    x[ROOT_VELOCITY + 1] = velocity[1] * ROOT_MOTION_SCALE;
    x[YAW_RATE] = yaw_rate * ROOT_MOTION_SCALE;
    x
}

/// Pose vectors of a sequence of poses at `fps`.
pub fn pose_vectors(poses: &[Pose], fps: f64) -> Vec<PoseVector> {
    let n = poses.len();
    let headings: Vec<f64> = poses.iter().map(|p| heading(&p.rotations[0])).collect();
    (0..n)
        .map(|t| {
            let (a, b) = if t + 1 < n {
                (t, t + 1)
            } else if n >= 2 {
                (n - 2, n - 1)
            } else {
                (t, t)
            };
            let d = poses[b].root - poses[a].root;
            let local = yaw(headings[a]).inverse() * Vector3::new(d.x, 0.0, d.z) * fps;
            let rate = wrap(headings[b] - headings[a]) * fps;
            pose_vector(&poses[t], [local.x, local.z], rate)
        })
        .collect()
}

/// Pose vectors of a clip.
pub fn clip_vectors(clip: &Clip) -> Vec<PoseVector> {
    pose_vectors(&clip.poses, clip.fps)
}

/// Where the root starts when vectors are turned back into poses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RootStart {
    /// Ground-plane position (x, z) of the root at the first frame.
    pub x: f64,
    pub z: f64,
    /// Heading at the first frame (radians about +Y).
    pub heading: f64,
}

impl RootStart {
    pub fn origin() -> Self {
        RootStart {
            x: 0.0,
            z: 0.0,
            heading: 0.0,
        }
    }

    /// The start of an existing pose.
    pub fn of(pose: &Pose) -> Self {
        RootStart {
            x: pose.root.x,
            z: pose.root.z,
            heading: heading(&pose.rotations[0]),
        }
    }
}

/// The pose a vector describes, given the root's ground position and heading.
pub fn pose_from_vector(x: &[f64], ground: [f64; 2], heading: f64) -> Pose {
    let mut pose = Pose::rest();
    for (i, j) in ROTATED_JOINTS.iter().enumerate() {
        let q = rotation_from_6d(&x[i * 6..i * 6 + 6]);
        pose.rotations[j.index()] = if *j == Joint::Pelvis {
            // The vector's pelvis rotation may carry a little heading of its own after projection.
            let rel_heading = self::heading(&q);
            yaw(heading - rel_heading) * q
        } else {
            q
        };
    }
    pose.root = Vector3::new(ground[0], x[ROOT_HEIGHT], ground[1]);
    pose
}

/// The poses a sequence of vectors describes, integrating the root motion from `start`.
pub fn poses_from_vectors(vectors: &[PoseVector], fps: f64, start: RootStart) -> Vec<Pose> {
    let mut out = Vec::with_capacity(vectors.len());
    let (mut gx, mut gz, mut h) = (start.x, start.z, start.heading);
    for x in vectors {
        out.push(pose_from_vector(x, [gx, gz], h));
        let v = Vector3::new(
            x[ROOT_VELOCITY] / ROOT_MOTION_SCALE,
            0.0,
            x[ROOT_VELOCITY + 1] / ROOT_MOTION_SCALE,
        );
        let w = yaw(h) * v / fps;
        gx += w.x;
        gz += w.z;
        h = wrap(h + x[YAW_RATE] / ROOT_MOTION_SCALE / fps);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::Skeleton;

    fn walk_like(n: usize) -> Vec<Pose> {
        (0..n)
            .map(|i| {
                let t = i as f64 / 30.0;
                let mut p = Pose::rest();
                let h = 0.5 * t;
                p.root = Vector3::new(t.sin(), 0.9 + 0.03 * (8.0 * t).sin(), 1.3 * t);
                p.rotations[0] = yaw(h) * UnitQuaternion::from_euler_angles(0.1, 0.0, 0.05);
                p.rotations[Joint::HipL.index()] =
                    UnitQuaternion::from_euler_angles((4.0 * t).sin() * 0.5, 0.0, 0.0);
                p.rotations[Joint::KneeL.index()] =
                    UnitQuaternion::from_euler_angles(0.3 + 0.3 * (4.0 * t).cos(), 0.0, 0.0);
                p.rotations[Joint::ShoulderR.index()] =
                    UnitQuaternion::from_euler_angles(0.2, -0.3, 1.2);
                p
            })
            .collect()
    }

    #[test]
    fn vectors_round_trip_to_the_same_joint_positions() {
        let poses = walk_like(90);
        let v = pose_vectors(&poses, 30.0);
        assert_eq!(v.len(), 90);
        let back = poses_from_vectors(&v, 30.0, RootStart::of(&poses[0]));
        let sk = Skeleton::standard();
        for (a, b) in poses.iter().zip(&back) {
            let d = sk.forward(a).mean_distance(&sk.forward(b));
            assert!(d < 1e-9, "{d}");
        }
    }

    #[test]
    fn vectors_do_not_depend_on_heading_or_position() {
        let poses = walk_like(30);
        let turned: Vec<Pose> = poses
            .iter()
            .map(|p| {
                let mut q = *p;
                q.rotations[0] = yaw(1.7) * p.rotations[0];
                q.root = yaw(1.7) * p.root + Vector3::new(5.0, 0.0, -2.0);
                q
            })
            .collect();
        let (a, b) = (pose_vectors(&poses, 30.0), pose_vectors(&turned, 30.0));
        for (x, y) in a.iter().zip(&b) {
            for (u, w) in x.iter().zip(y) {
                assert!((u - w).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn known_root_motion() {
        // Walking straight along +X (the body's heading is +90°, facing +X) at 1.5 m/s.
        let poses: Vec<Pose> = (0..10)
            .map(|i| {
                let mut p = Pose::rest();
                p.rotations[0] = yaw(std::f64::consts::FRAC_PI_2);
                p.root = Vector3::new(i as f64 * 0.05, 1.0, 0.0);
                p
            })
            .collect();
        let v = pose_vectors(&poses, 30.0);
        assert!(
            (v[3][ROOT_VELOCITY + 1] / ROOT_MOTION_SCALE - 1.5).abs() < 1e-9,
            "{:?}",
            &v[3][60..]
        );
        assert!(v[3][ROOT_VELOCITY].abs() < 1e-9);
        assert!(v[3][YAW_RATE].abs() < 1e-12);
        assert_eq!(v[3][ROOT_HEIGHT], 1.0);
        // Identity rotations give [1,0,0, 0,1,0] for every joint.
        assert_eq!(&v[0][6..12], &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    }
}

#[cfg(test)]
mod real_data_tests {
    use super::*;
    use crate::{retarget, testdata};

    fn mean_vector(path: &std::path::Path) -> PoseVector {
        let (clip, _) = retarget::read_bvh_file(path).unwrap_or_else(|e| panic!("{e}"));
        let v = clip_vectors(&clip);
        let mut m = [0.0; DIMS];
        for x in &v {
            for (a, b) in m.iter_mut().zip(x) {
                *a += b / v.len() as f64;
            }
        }
        m
    }

    fn dist(a: &PoseVector, b: &PoseVector) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y) * (x - y))
            .sum::<f64>()
            .sqrt()
    }

    /// Two different skeletons (CMU and Bandai Namco, different rest poses) walking give similar
    /// pose vectors: closer to each other than a walk is to a bow of the same skeleton.
    #[test]
    fn the_same_motion_on_different_skeletons_gives_similar_vectors() {
        let Some(dir) = testdata::motion_dir() else {
            return;
        };
        let cmu_walk = mean_vector(&dir.join("cmu/02_01.bvh"));
        let bandai_walk = mean_vector(&dir.join("bandai-namco-1/dataset-1_walk_normal_001.bvh"));
        let bandai_bow = mean_vector(&dir.join("bandai-namco-1/dataset-1_bow_normal_001.bvh"));
        let (same, other) = (
            dist(&cmu_walk, &bandai_walk),
            dist(&bandai_walk, &bandai_bow),
        );
        eprintln!("walk/walk across skeletons {same:.3}, walk/bow same skeleton {other:.3}");
        assert!(same < other, "walk/walk {same} vs walk/bow {other}");
        // Walking forward: positive forward speed in the facing frame for both.
        for v in [&cmu_walk, &bandai_walk] {
            let forward = v[ROOT_VELOCITY + 1] / ROOT_MOTION_SCALE;
            assert!(forward > 0.5, "forward speed {forward}");
        }
    }
}
