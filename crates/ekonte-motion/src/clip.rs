//! A motion clip on the canonical body: a skeleton, a frame rate and one [`Pose`] per frame, with
//! a label (what the motion is, and in which style) taken from the file name or metadata.
//!
//! [`Clip::mirrored`] reflects a clip in the body's sagittal plane (x → −x): each joint takes its
//! mirror joint's rotation conjugated by the reflection, q = (w, x, y, z) → (w, x, −y, −z), and its
//! mirror joint's offset with x negated, so every joint position is the original's mirror joint's
//! position reflected (the usual left–right data augmentation of motion data sets, e.g. LaFAN1).

use crate::body::{Joint, JointPositions, Pose, Skeleton};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// What a clip shows: its content ("walk", "punch", …) and, where known, its style ("happy", …).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Label {
    pub content: String,
    pub style: Option<String>,
}

impl Label {
    pub fn new(content: impl Into<String>, style: Option<&str>) -> Self {
        Label {
            content: content.into(),
            style: style.map(str::to_string),
        }
    }

    /// The label a file name implies.
    ///
    /// Bandai Namco names (`dataset-1_walk_happy_001`) give content `walk` and style `happy`; the
    /// CMU trials in the shared data are named by their database description; ekonte's own built-in
    /// clips (`builtin_walk_brisk_03`) follow the Bandai pattern; anything else is labelled by its
    /// file stem.
    pub fn from_file_name(stem: &str) -> Label {
        let stem = stem
            .rsplit(['/', '\\'])
            .next()
            .unwrap_or(stem)
            .trim_end_matches(".bvh")
            .trim_end_matches(".BVH");
        for prefix in ["dataset-1_", "dataset-2_", "builtin_"] {
            if let Some(rest) = stem.strip_prefix(prefix) {
                let parts: Vec<&str> = rest.split('_').collect();
                if parts.len() >= 2 {
                    return Label::new(parts[0], Some(parts[1]));
                }
                return Label::new(rest, None);
            }
        }
        let cmu = match stem {
            "02_01" | "02_02" => Some("walk"),
            "02_03" => Some("run"),
            "02_04" => Some("jump-balance"),
            "02_05" => Some("punch-strike"),
            "02_06" => Some("bend-scoop-rise"),
            "02_07" | "02_08" | "02_09" => Some("swordplay"),
            "02_10" => Some("wash-self"),
            "05_06" => Some("dance"),
            _ => None,
        };
        match cmu {
            Some(c) => Label::new(c, None),
            None => Label::new(stem, None),
        }
    }
}

/// A motion on the canonical body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Clip {
    pub name: String,
    pub label: Label,
    pub fps: f64,
    pub skeleton: Skeleton,
    pub poses: Vec<Pose>,
}

impl Clip {
    pub fn frame_count(&self) -> usize {
        self.poses.len()
    }

    pub fn duration_s(&self) -> f64 {
        self.poses.len() as f64 / self.fps
    }

    /// Joint positions of every frame (forward kinematics).
    pub fn positions(&self) -> Vec<JointPositions> {
        self.poses
            .iter()
            .map(|p| self.skeleton.forward(p))
            .collect()
    }

    /// The clip reflected left–right (see the module comment), named `name`.
    pub fn mirrored(&self, name: &str) -> Clip {
        let (skeleton, poses) = mirror_motion(&self.skeleton, &self.poses);
        Clip {
            name: name.to_string(),
            label: self.label.clone(),
            fps: self.fps,
            skeleton,
            poses,
        }
    }

    /// Frames `start..end` as a clip of their own (clamped to the clip).
    pub fn slice(&self, start: usize, end: usize) -> Clip {
        let end = end.min(self.poses.len());
        let start = start.min(end);
        Clip {
            name: format!("{}[{start}..{end}]", self.name),
            label: self.label.clone(),
            fps: self.fps,
            skeleton: self.skeleton.clone(),
            poses: self.poses[start..end].to_vec(),
        }
    }
}

/// A skeleton and its poses reflected left–right (x → −x), see the module comment.
pub fn mirror_motion(skeleton: &Skeleton, poses: &[Pose]) -> (Skeleton, Vec<Pose>) {
    let m = |v: Vector3<f64>| Vector3::new(-v.x, v.y, v.z);
    let mq = |q: &UnitQuaternion<f64>| {
        let c = q.quaternion();
        UnitQuaternion::new_unchecked(Quaternion::new(c.w, c.i, -c.j, -c.k))
    };
    let mut offsets = skeleton.offsets;
    for j in Joint::ALL {
        offsets[j.index()] = m(skeleton.offsets[j.mirror().index()]);
    }
    let poses = poses
        .iter()
        .map(|p| {
            let mut o = *p;
            o.root = m(p.root);
            for j in Joint::ALL {
                o.rotations[j.index()] = mq(&p.rotations[j.mirror().index()]);
            }
            o
        })
        .collect();
    (Skeleton { offsets }, poses)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mirrored_clip_is_the_reflection_with_sides_swapped() {
        let mut pose = Pose::rest();
        pose.root = Vector3::new(0.3, 0.9, -0.2);
        pose.rotations[Joint::Pelvis.index()] = UnitQuaternion::from_euler_angles(0.1, 0.7, -0.2);
        pose.rotations[Joint::ShoulderL.index()] =
            UnitQuaternion::from_euler_angles(0.4, -0.3, 1.1);
        pose.rotations[Joint::KneeR.index()] = UnitQuaternion::from_euler_angles(0.8, 0.0, 0.1);
        let mut skeleton = Skeleton::standard();
        // An asymmetric skeleton, so a wrong offset swap shows.
        skeleton.offsets[Joint::ElbowL.index()] *= 1.2;
        let clip = Clip {
            name: "a".into(),
            label: Label::default(),
            fps: 30.0,
            skeleton,
            poses: vec![pose],
        };
        let m = clip.mirrored("a mirrored");
        let p = clip.positions()[0];
        let q = m.positions()[0];
        for j in Joint::ALL {
            let want = p.get(j.mirror());
            let want = Vector3::new(-want.x, want.y, want.z);
            assert!(
                (q.get(j) - want).norm() < 1e-9,
                "{j:?}: {} vs {want}",
                q.get(j)
            );
        }
        let back = m.mirrored("a");
        assert!(back.positions()[0].mean_distance(&p) < 1e-12);
        assert_eq!(m.name, "a mirrored");
    }

    #[test]
    fn labels_from_file_names() {
        assert_eq!(
            Label::from_file_name("dataset-1_walk_happy_001"),
            Label::new("walk", Some("happy"))
        );
        assert_eq!(
            Label::from_file_name("/x/dataset-1_walk-back_not-confident_001.bvh"),
            Label::new("walk-back", Some("not-confident"))
        );
        assert_eq!(Label::from_file_name("02_03"), Label::new("run", None));
        assert_eq!(
            Label::from_file_name("my_take"),
            Label::new("my_take", None)
        );
    }
}
