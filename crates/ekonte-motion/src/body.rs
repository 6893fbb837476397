//! The canonical body: the design's ten parts over fifteen named joints, and forward kinematics.
//!
//! Every imported skeleton is retargeted onto this body, every estimated pose is expressed on it,
//! and the JSON contract (`../shared/ARCHITECTURE.md`, "Body model and conventions") names its
//! joints. Conventions: right-handed, metres, Y up. In the rest pose the character faces +Z, so its
//! own left is +X.

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::collections::BTreeMap;
use std::fmt;

/// One of the fifteen canonical joints. `_l` is the character's own left.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Joint {
    Pelvis,
    Neck,
    Head,
    ShoulderL,
    ElbowL,
    WristL,
    ShoulderR,
    ElbowR,
    WristR,
    HipL,
    KneeL,
    AnkleL,
    HipR,
    KneeR,
    AnkleR,
}

/// Number of canonical joints.
pub const JOINT_COUNT: usize = 15;

impl Joint {
    /// All joints in contract order; a parent always comes before its children.
    pub const ALL: [Joint; JOINT_COUNT] = [
        Joint::Pelvis,
        Joint::Neck,
        Joint::Head,
        Joint::ShoulderL,
        Joint::ElbowL,
        Joint::WristL,
        Joint::ShoulderR,
        Joint::ElbowR,
        Joint::WristR,
        Joint::HipL,
        Joint::KneeL,
        Joint::AnkleL,
        Joint::HipR,
        Joint::KneeR,
        Joint::AnkleR,
    ];

    pub fn index(self) -> usize {
        self as usize
    }

    pub fn name(self) -> &'static str {
        match self {
            Joint::Pelvis => "pelvis",
            Joint::Neck => "neck",
            Joint::Head => "head",
            Joint::ShoulderL => "shoulder_l",
            Joint::ElbowL => "elbow_l",
            Joint::WristL => "wrist_l",
            Joint::ShoulderR => "shoulder_r",
            Joint::ElbowR => "elbow_r",
            Joint::WristR => "wrist_r",
            Joint::HipL => "hip_l",
            Joint::KneeL => "knee_l",
            Joint::AnkleL => "ankle_l",
            Joint::HipR => "hip_r",
            Joint::KneeR => "knee_r",
            Joint::AnkleR => "ankle_r",
        }
    }

    pub fn from_name(name: &str) -> Option<Joint> {
        Joint::ALL.into_iter().find(|j| j.name() == name)
    }

    /// The joint this one hangs from; the pelvis is the root.
    pub fn parent(self) -> Option<Joint> {
        use Joint::*;
        match self {
            Pelvis => None,
            Neck | HipL | HipR => Some(Pelvis),
            Head | ShoulderL | ShoulderR => Some(Neck),
            ElbowL => Some(ShoulderL),
            WristL => Some(ElbowL),
            ElbowR => Some(ShoulderR),
            WristR => Some(ElbowR),
            KneeL => Some(HipL),
            AnkleL => Some(KneeL),
            KneeR => Some(HipR),
            AnkleR => Some(KneeR),
        }
    }

    /// The same joint on the other side of the body (itself for the spine).
    pub fn mirror(self) -> Joint {
        use Joint::*;
        match self {
            ShoulderL => ShoulderR,
            ElbowL => ElbowR,
            WristL => WristR,
            HipL => HipR,
            KneeL => KneeR,
            AnkleL => AnkleR,
            ShoulderR => ShoulderL,
            ElbowR => ElbowL,
            WristR => WristL,
            HipR => HipL,
            KneeR => KneeL,
            AnkleR => AnkleL,
            j => j,
        }
    }
}

impl fmt::Display for Joint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One of the design's ten rigid body parts, each a line segment between two joints.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Part {
    Torso,
    Head,
    UpperArmL,
    ForearmL,
    UpperArmR,
    ForearmR,
    ThighL,
    ShinL,
    ThighR,
    ShinR,
}

/// Number of body parts.
pub const PART_COUNT: usize = 10;

impl Part {
    /// All parts, in the order the design updates them: torso (and head), then upper arms and
    /// thighs, then forearms and shins.
    pub const ALL: [Part; PART_COUNT] = [
        Part::Torso,
        Part::Head,
        Part::UpperArmL,
        Part::UpperArmR,
        Part::ThighL,
        Part::ThighR,
        Part::ForearmL,
        Part::ForearmR,
        Part::ShinL,
        Part::ShinR,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Part::Torso => "torso",
            Part::Head => "head",
            Part::UpperArmL => "upper_arm_l",
            Part::ForearmL => "forearm_l",
            Part::UpperArmR => "upper_arm_r",
            Part::ForearmR => "forearm_r",
            Part::ThighL => "thigh_l",
            Part::ShinL => "shin_l",
            Part::ThighR => "thigh_r",
            Part::ShinR => "shin_r",
        }
    }

    pub fn from_name(name: &str) -> Option<Part> {
        Part::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The part's two end joints, proximal first.
    pub fn joints(self) -> (Joint, Joint) {
        use Joint::*;
        match self {
            Part::Torso => (Pelvis, Neck),
            Part::Head => (Neck, Head),
            Part::UpperArmL => (ShoulderL, ElbowL),
            Part::ForearmL => (ElbowL, WristL),
            Part::UpperArmR => (ShoulderR, ElbowR),
            Part::ForearmR => (ElbowR, WristR),
            Part::ThighL => (HipL, KneeL),
            Part::ShinL => (KneeL, AnkleL),
            Part::ThighR => (HipR, KneeR),
            Part::ShinR => (KneeR, AnkleR),
        }
    }

    /// The part this one hangs from (torso is the root of the part tree).
    pub fn parent(self) -> Option<Part> {
        match self {
            Part::Torso => None,
            Part::Head | Part::UpperArmL | Part::UpperArmR | Part::ThighL | Part::ThighR => {
                Some(Part::Torso)
            }
            Part::ForearmL => Some(Part::UpperArmL),
            Part::ForearmR => Some(Part::UpperArmR),
            Part::ShinL => Some(Part::ThighL),
            Part::ShinR => Some(Part::ThighR),
        }
    }
}

impl fmt::Display for Part {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A position for each of the fifteen joints, indexed by [`Joint::index`].
///
/// Serialises as the contract's `{"pelvis": [x, y, z], …}` object.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointPositions(pub [Vector3<f64>; JOINT_COUNT]);

impl JointPositions {
    pub fn zeros() -> Self {
        JointPositions([Vector3::zeros(); JOINT_COUNT])
    }

    pub fn get(&self, joint: Joint) -> Vector3<f64> {
        self.0[joint.index()]
    }

    pub fn set(&mut self, joint: Joint, p: Vector3<f64>) {
        self.0[joint.index()] = p;
    }

    /// Every joint translated so the pelvis sits at the origin.
    pub fn root_relative(&self) -> Self {
        let root = self.get(Joint::Pelvis);
        JointPositions(self.0.map(|p| p - root))
    }

    /// Mean Euclidean distance between corresponding joints (the MPJPE of one pose).
    pub fn mean_distance(&self, other: &JointPositions) -> f64 {
        self.0
            .iter()
            .zip(other.0.iter())
            .map(|(a, b)| (a - b).norm())
            .sum::<f64>()
            / JOINT_COUNT as f64
    }

    pub fn is_finite(&self) -> bool {
        self.0.iter().all(|p| p.iter().all(|v| v.is_finite()))
    }
}

impl Serialize for JointPositions {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        // Keep the contract's joint order rather than alphabetical.
        use serde::ser::SerializeMap;
        let mut m = serializer.serialize_map(Some(JOINT_COUNT))?;
        for j in Joint::ALL {
            let p = self.get(j);
            m.serialize_entry(j.name(), &[p.x, p.y, p.z])?;
        }
        m.end()
    }
}

impl<'de> Deserialize<'de> for JointPositions {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let map = BTreeMap::<String, [f64; 3]>::deserialize(deserializer)?;
        let mut out = JointPositions::zeros();
        for j in Joint::ALL {
            let p = map
                .get(j.name())
                .ok_or_else(|| serde::de::Error::custom(format!("missing joint `{}`", j.name())))?;
            if !p.iter().all(|v| v.is_finite()) {
                return Err(serde::de::Error::custom(format!(
                    "joint `{}` has a non-finite coordinate",
                    j.name()
                )));
            }
            out.set(j, Vector3::new(p[0], p[1], p[2]));
        }
        if let Some(unknown) = map.keys().find(|k| Joint::from_name(k).is_none()) {
            return Err(serde::de::Error::custom(format!(
                "unknown joint `{unknown}`"
            )));
        }
        Ok(out)
    }
}

/// The canonical skeleton of one character: each joint's offset from its parent in the rest pose
/// (metres, rest pose facing +Z). The pelvis offset is unused (the root position is in the pose).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Skeleton {
    pub offsets: [Vector3<f64>; JOINT_COUNT],
}

impl Skeleton {
    /// A plain adult body of about 1.75 m in a T-pose, the default proportions for a character.
    pub fn standard() -> Self {
        let mut offsets = [Vector3::zeros(); JOINT_COUNT];
        let set = |o: &mut [Vector3<f64>; JOINT_COUNT], j: Joint, x: f64, y: f64, z: f64| {
            o[j.index()] = Vector3::new(x, y, z);
        };
        set(&mut offsets, Joint::Neck, 0.0, 0.52, 0.0);
        set(&mut offsets, Joint::Head, 0.0, 0.10, 0.0);
        set(&mut offsets, Joint::ShoulderL, 0.17, -0.02, 0.0);
        set(&mut offsets, Joint::ElbowL, 0.29, 0.0, 0.0);
        set(&mut offsets, Joint::WristL, 0.26, 0.0, 0.0);
        set(&mut offsets, Joint::ShoulderR, -0.17, -0.02, 0.0);
        set(&mut offsets, Joint::ElbowR, -0.29, 0.0, 0.0);
        set(&mut offsets, Joint::WristR, -0.26, 0.0, 0.0);
        set(&mut offsets, Joint::HipL, 0.09, -0.05, 0.0);
        set(&mut offsets, Joint::KneeL, 0.0, -0.44, 0.0);
        set(&mut offsets, Joint::AnkleL, 0.0, -0.42, 0.0);
        set(&mut offsets, Joint::HipR, -0.09, -0.05, 0.0);
        set(&mut offsets, Joint::KneeR, 0.0, -0.44, 0.0);
        set(&mut offsets, Joint::AnkleR, 0.0, -0.42, 0.0);
        Skeleton { offsets }
    }

    /// Length of the bone from `joint`'s parent to `joint`.
    pub fn bone_length(&self, joint: Joint) -> f64 {
        self.offsets[joint.index()].norm()
    }

    /// Joint positions of the rest pose with the pelvis at the origin.
    pub fn rest_positions(&self) -> JointPositions {
        self.forward(&Pose::rest())
    }

    /// Forward kinematics: each joint's world position for a pose.
    pub fn forward(&self, pose: &Pose) -> JointPositions {
        let mut global = [UnitQuaternion::identity(); JOINT_COUNT];
        let mut pos = JointPositions::zeros();
        for j in Joint::ALL {
            let i = j.index();
            match j.parent() {
                None => {
                    global[i] = pose.rotations[i];
                    pos.0[i] = pose.root;
                }
                Some(p) => {
                    let pi = p.index();
                    global[i] = global[pi] * pose.rotations[i];
                    pos.0[i] = pos.0[pi] + global[pi] * self.offsets[i];
                }
            }
        }
        pos
    }
}

/// A pose of the canonical skeleton: root (pelvis) position in world space and each joint's rotation
/// relative to its parent. A joint's rotation turns the bones to its children; the pelvis rotation is
/// the body's orientation. Leaf rotations (head, wrists, ankles) do not move any joint.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub root: Vector3<f64>,
    pub rotations: [UnitQuaternion<f64>; JOINT_COUNT],
}

impl Pose {
    pub fn rest() -> Self {
        Pose {
            root: Vector3::zeros(),
            rotations: [UnitQuaternion::identity(); JOINT_COUNT],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parents_come_before_children() {
        for (i, j) in Joint::ALL.iter().enumerate() {
            assert_eq!(j.index(), i);
            if let Some(p) = j.parent() {
                assert!(p.index() < i, "{j} listed before its parent {p}");
            }
        }
    }

    #[test]
    fn names_round_trip() {
        for j in Joint::ALL {
            assert_eq!(Joint::from_name(j.name()), Some(j));
            assert_eq!(j.mirror().mirror(), j);
        }
        for p in Part::ALL {
            assert_eq!(Part::from_name(p.name()), Some(p));
        }
        assert_eq!(Joint::from_name("toe"), None);
    }

    #[test]
    fn standard_rest_pose_has_left_on_plus_x_and_head_up() {
        let rest = Skeleton::standard().rest_positions();
        assert!(rest.get(Joint::WristL).x > 0.5);
        assert!(rest.get(Joint::WristR).x < -0.5);
        assert!(rest.get(Joint::Head).y > 0.6);
        assert!(rest.get(Joint::AnkleL).y < -0.8);
    }

    #[test]
    fn forward_kinematics_rotates_children_with_parent() {
        let sk = Skeleton::standard();
        let mut pose = Pose::rest();
        // Lower the left arm: rotate the shoulder -90° about +Z, the arm then points down.
        pose.rotations[Joint::ShoulderL.index()] =
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_2);
        let p = sk.forward(&pose);
        let arm = p.get(Joint::WristL) - p.get(Joint::ShoulderL);
        assert!(
            (arm - Vector3::new(0.0, -0.55, 0.0)).norm() < 1e-9,
            "{arm:?}"
        );
        // Bone lengths are preserved by any rotation of the root.
        pose.rotations[0] = UnitQuaternion::from_euler_angles(0.3, 1.1, -0.4);
        let q = sk.forward(&pose);
        for j in Joint::ALL {
            if let Some(par) = j.parent() {
                let len = (q.get(j) - q.get(par)).norm();
                assert!((len - sk.bone_length(j)).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn joint_positions_json_round_trip_and_errors() {
        let rest = Skeleton::standard().rest_positions();
        let text = serde_json::to_string(&rest).unwrap();
        assert!(text.starts_with("{\"pelvis\":"));
        let back: JointPositions = serde_json::from_str(&text).unwrap();
        assert_eq!(back, rest);
        let missing = text.replace("\"head\"", "\"hed\"");
        let err = serde_json::from_str::<JointPositions>(&missing).unwrap_err();
        assert!(err.to_string().contains("missing joint `head`"), "{err}");
    }
}
