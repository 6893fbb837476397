//! BVH export of motion on the canonical skeleton.
//!
//! The hierarchy is the canonical body's fifteen joints under their contract names (pelvis as ROOT
//! with three position channels), every joint with three rotation channels in the order
//! `Zrotation Yrotation Xrotation`, so `R = Rz(yaw)·Ry(pitch)·Rx(roll)`: exactly nalgebra's
//! `euler_angles()` decomposition, and the convention of [`crate::bvh`]'s reader (first listed
//! channel outermost). Leaf joints get an End Site along their bone. Units are metres, as in the
//! canonical body. The text is written by [`crate::bvh::Bvh::to_bvh_string`].

use crate::body::{Joint, Pose, Skeleton, JOINT_COUNT};
use crate::bvh::{Bvh, BvhJoint, Channel};
use crate::inbetween::Motion;
use nalgebra::Vector3;

/// The BVH structure of a pose sequence on `skeleton` at `fps`.
pub fn to_bvh(skeleton: &Skeleton, fps: f64, poses: &[Pose]) -> Bvh {
    let mut joints: Vec<BvhJoint> = Vec::new();
    // File index of each canonical joint, and of each joint's End Site.
    let mut file_index = [0usize; JOINT_COUNT];
    let mut channel_start = 0;
    let has_child = |j: Joint| Joint::ALL.iter().any(|c| c.parent() == Some(j));
    // Depth-first, so each joint's End Site follows it, as the BVH grammar nests them.
    fn visit(
        j: Joint,
        skeleton: &Skeleton,
        joints: &mut Vec<BvhJoint>,
        file_index: &mut [usize; JOINT_COUNT],
        channel_start: &mut usize,
        has_child: &dyn Fn(Joint) -> bool,
    ) {
        let parent = j.parent().map(|p| file_index[p.index()]);
        let channels = if parent.is_none() {
            vec![
                Channel::Xposition,
                Channel::Yposition,
                Channel::Zposition,
                Channel::Zrotation,
                Channel::Yrotation,
                Channel::Xrotation,
            ]
        } else {
            vec![Channel::Zrotation, Channel::Yrotation, Channel::Xrotation]
        };
        let n = channels.len();
        file_index[j.index()] = joints.len();
        joints.push(BvhJoint {
            name: j.name().to_string(),
            parent,
            offset: if parent.is_none() {
                Vector3::zeros()
            } else {
                skeleton.offsets[j.index()]
            },
            channels,
            channel_start: *channel_start,
            end_site: false,
        });
        *channel_start += n;
        let me = file_index[j.index()];
        if !has_child(j) {
            let bone = skeleton.offsets[j.index()];
            let tip = if bone.norm() > 1e-9 {
                bone.normalize() * 0.1
            } else {
                Vector3::new(0.0, 0.1, 0.0)
            };
            joints.push(BvhJoint {
                name: "End Site".to_string(),
                parent: Some(me),
                offset: tip,
                channels: Vec::new(),
                channel_start: *channel_start,
                end_site: true,
            });
        }
        for c in Joint::ALL {
            if c.parent() == Some(j) {
                visit(c, skeleton, joints, file_index, channel_start, has_child);
            }
        }
    }
    visit(
        Joint::Pelvis,
        skeleton,
        &mut joints,
        &mut file_index,
        &mut channel_start,
        &has_child,
    );
    let channel_count = channel_start;
    let mut values = Vec::with_capacity(poses.len() * channel_count);
    for pose in poses {
        let mut frame = vec![0.0; channel_count];
        for j in Joint::ALL {
            let bj = &joints[file_index[j.index()]];
            let mut k = bj.channel_start;
            if j.parent().is_none() {
                frame[k..k + 3].copy_from_slice(&[pose.root.x, pose.root.y, pose.root.z]);
                k += 3;
            }
            let (roll, pitch, yaw) = pose.rotations[j.index()].euler_angles();
            frame[k] = yaw.to_degrees();
            frame[k + 1] = pitch.to_degrees();
            frame[k + 2] = roll.to_degrees();
        }
        values.extend(frame);
    }
    Bvh {
        joints,
        frame_time: 1.0 / fps,
        channel_count,
        values,
    }
}

/// BVH text of a generated motion.
pub fn motion_to_bvh(motion: &Motion) -> String {
    to_bvh(&motion.skeleton, motion.fps, &motion.poses).to_bvh_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    #[test]
    fn written_bvh_reads_back_to_the_same_joint_positions() {
        let sk = Skeleton::standard();
        let mut poses = vec![Pose::rest(); 3];
        poses[1].root = Vector3::new(0.2, 0.9, 0.1);
        poses[1].rotations[0] = UnitQuaternion::from_euler_angles(0.2, 1.0, -0.3);
        poses[2].rotations[Joint::ShoulderL.index()] =
            UnitQuaternion::from_euler_angles(0.5, -0.4, 1.2);
        poses[2].rotations[Joint::KneeR.index()] = UnitQuaternion::from_euler_angles(1.1, 0.0, 0.0);
        let text = to_bvh(&sk, 30.0, &poses).to_bvh_string();
        let back = Bvh::parse(&text).unwrap();
        assert_eq!(back.frame_count(), 3);
        assert!((back.fps() - 30.0).abs() < 1e-9);
        let (mut pos, mut rot) = (Vec::new(), Vec::new());
        for (f, pose) in poses.iter().enumerate() {
            back.global_pose(f, &mut pos, &mut rot);
            let want = sk.forward(pose);
            for j in Joint::ALL {
                let k = back.joint_index(j.name()).unwrap();
                assert!((pos[k] - want.get(j)).norm() < 1e-9, "frame {f} {j}");
            }
        }
    }
}
