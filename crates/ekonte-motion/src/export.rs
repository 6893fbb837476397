//! BVH export of generated motion on the canonical skeleton.
//!
//! A [`Motion`] becomes a canonical [`Clip`] and is written by the one canonical BVH writer,
//! [`crate::retarget::clip_to_bvh`] (canonical joint names, centimetres, the pelvis with position
//! channels, `Zrotation Yrotation Xrotation` everywhere), so ekonte's own import reads it back.

use crate::clip::{Clip, Label};
use crate::inbetween::Motion;
use crate::retarget::clip_to_bvh;

impl Motion {
    /// The motion as a canonical clip called `name`.
    pub fn to_clip(&self, name: &str) -> Clip {
        Clip {
            name: name.to_string(),
            label: Label::new("generated", None),
            fps: self.fps,
            skeleton: self.skeleton.clone(),
            poses: self.poses.clone(),
        }
    }
}

/// BVH text of a generated motion.
pub fn motion_to_bvh(motion: &Motion) -> String {
    clip_to_bvh(&motion.to_clip("inbetween")).to_bvh_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::{Joint, Pose, Skeleton};
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn written_bvh_imports_back_to_the_same_joint_positions() {
        let mut poses = vec![Pose::rest(); 3];
        poses[1].root = Vector3::new(0.2, 0.9, 0.1);
        poses[1].rotations[0] = UnitQuaternion::from_euler_angles(0.2, 1.0, -0.3);
        poses[2].rotations[Joint::ShoulderL.index()] =
            UnitQuaternion::from_euler_angles(0.5, -0.4, 1.2);
        poses[2].rotations[Joint::KneeR.index()] = UnitQuaternion::from_euler_angles(1.1, 0.0, 0.0);
        let motion = Motion {
            fps: 30.0,
            first_frame: 0,
            skeleton: Skeleton::standard(),
            poses,
            gaps: Vec::new(),
            contacts: Vec::new(),
        };
        let text = motion_to_bvh(&motion);
        let (clip, _) = crate::retarget::import_bvh_text(&text, "inbetween.bvh").unwrap();
        assert_eq!(clip.poses.len(), 3);
        assert!((clip.fps - 30.0).abs() < 1e-9);
        for (a, b) in clip.positions().iter().zip(motion.positions()) {
            assert!(a.mean_distance(&b) < 1e-6, "{}", a.mean_distance(&b));
        }
    }
}
