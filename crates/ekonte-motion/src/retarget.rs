//! Retargeting any humanoid BVH skeleton onto the canonical 15-joint body.
//!
//! 1. **Naming family.** Joint names are normalised (lower case, namespace such as `mixamorig:`
//!    dropped, separators removed) and matched against per-family tables: CMU ASF names, cgspeed's
//!    MotionBuilder-friendly names (also Mixamo and LaFAN1/Ubisoft, which share them), 3ds Max /
//!    Character Studio names, Bandai Namco, Daz (Genesis 1–3/8/9 and cgspeed's Daz-friendly), Unreal,
//!    3ds Max Biped and SMPL. A family matches when all 15 joints are found *and* they form the
//!    body's chains in the source tree (hip above knee above ankle, …). When no table matches,
//!    joints are looked for by side (`Left…`, `l…`, `…_L`, `….R`) and part keywords (`thigh`,
//!    `forearm`, …), accepted only if they too form the chains (family [`Family::Keywords`]);
//!    otherwise the error lists the joints the closest family could not map.
//! 2. **Up axis and units.** The up axis is the dominant axis of ankle→head over the clip; the unit
//!    is the candidate (m, cm, mm, inch, CMU ASF unit = 1/0.45 in) that makes the body's chain
//!    length (leg + torso + neck) closest to an adult's 1.5 m.
//! 3. **Left/right check by geometry.** Knees bend forward and toes point forward in the body's
//!    own frame; if a file's "left" turns out to be the character's right, the sides are swapped.
//! 4. **Canonical rotations relative to the canonical rest pose** (T-pose facing +Z, left = +X).
//!    Rotations are derived from the source's *world joint positions*, so any source rest pose and
//!    any channel layout give the same canonical rotations for the same motion:
//!    - pelvis: the frame with x along hip_r→hip_l and y along pelvis→neck (Gram–Schmidt);
//!    - neck: x along shoulder_r→shoulder_l, y along neck→head;
//!    - shoulders and hips: the rotation taking the rest bone direction d₀ (±X, −Y) and the rest
//!      bend direction b₀ (elbows bend to +Z, knees to −Z) onto the observed bone and bend
//!      directions. The twist of a straight limb is undetermined by positions, so the source's own
//!      limb orientation is used through a constant correction C (estimated from bent frames), then
//!      swung onto the observed bone direction exactly;
//!    - elbows and knees: the swing from the parent bone to the child bone (a hinge).
//!
//!    Canonical offsets are the mean source offsets in these frames (metres), so forward kinematics
//!    reproduce the source's joint positions up to the source's non-rigid parts (spine bending,
//!    shoulder shrugs); that mean distance is the reported mapping residual.
//!
//! A BVH written by [`clip_to_bvh`] (canonical joint names) is read back directly, without refitting,
//! so a clip exported and re-imported is unchanged.

use crate::body::{Joint, JointPositions, Pose, Skeleton, JOINT_COUNT};
use crate::bvh::{Bvh, BvhError, BvhJoint, Channel};
use crate::clip::{Clip, Label};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::fmt;

/// The naming convention a skeleton was recognised by.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Family {
    /// ekonte's own canonical export.
    Canonical,
    /// CMU ASF bone names (`root`, `lfemur`, `lhumerus`, …).
    CmuAsf,
    /// cgspeed MotionBuilder-friendly names (`Hips`, `LeftUpLeg`, `LeftArm`, …).
    MotionBuilder,
    /// Mixamo: MotionBuilder names under a `mixamorig:` namespace.
    Mixamo,
    /// LaFAN1 / Ubisoft La Forge: MotionBuilder names with `LeftToe` and `Spine2`.
    Lafan1,
    /// 3ds Max Character Studio / cgspeed 3dsMax-friendly (`LeftHip`, `LeftKnee`, `LeftShoulder` = upper arm).
    Max3ds,
    /// Bandai Namco Research motion datasets (`UpperLeg_L`, `LowerArm_R`, …).
    BandaiNamco,
    /// Daz Studio Genesis and cgspeed Daz-friendly (`hip`, `lThighBend`, `lShldr`, …).
    Daz,
    /// Unreal Engine mannequin (`pelvis`, `thigh_l`, `upperarm_l`, …).
    Unreal,
    /// 3ds Max Biped (`Bip01 L Thigh`, …).
    Biped,
    /// SMPL (`Pelvis`, `L_Hip`, `L_Shoulder`, …).
    Smpl,
    /// No known table matched; joints were found by side and part keywords in their names
    /// (`Character1_LeftUpLeg`, `thigh.L`, …) and accepted because they form the body's chains.
    Keywords,
}

/// The length unit of a source file.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Units {
    Metres,
    Centimetres,
    Millimetres,
    Inches,
    /// CMU's ASF length unit: 1/0.45 inch ≈ 0.0564 m.
    AsfUnits,
}

impl Units {
    pub const ALL: [Units; 5] = [
        Units::Metres,
        Units::Centimetres,
        Units::Millimetres,
        Units::Inches,
        Units::AsfUnits,
    ];

    /// Metres per file unit.
    pub fn metres(self) -> f64 {
        match self {
            Units::Metres => 1.0,
            Units::Centimetres => 0.01,
            Units::Millimetres => 0.001,
            Units::Inches => 0.0254,
            Units::AsfUnits => 0.0254 / 0.45,
        }
    }
}

/// Why a skeleton could not be retargeted.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RetargetError {
    #[error("unknown skeleton: could not map the canonical joints {} (closest naming family: {family:?}; source joints: {source_joints})", missing.iter().map(|j| j.name()).collect::<Vec<_>>().join(", "))]
    Unmapped {
        family: Family,
        missing: Vec<Joint>,
        source_joints: String,
    },
    #[error("the file has no frames")]
    NoFrames,
    #[error("frame {frame}: joint positions are not finite (values too large)")]
    NotFinite { frame: usize },
}

/// A failure to read and retarget a file, naming the file and (for parse errors) the line.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error("{file}: {error}")]
    Io { file: String, error: std::io::Error },
    #[error("{file}:{}: {}", error.line, error.message)]
    Parse { file: String, error: BvhError },
    #[error("{file}: {error}")]
    Retarget { file: String, error: RetargetError },
}

/// How the source skeleton maps onto the canonical body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mapping {
    pub family: Family,
    /// Source joint index for each canonical joint.
    pub joints: [usize; JOINT_COUNT],
    pub units: Units,
    /// Rotation taking the source's world axes to Y-up.
    pub up: UnitQuaternion<f64>,
    /// Whether the file's left and right were swapped to match the geometry.
    pub swapped_sides: bool,
}

/// What retargeting found, and how well the canonical body reproduces the source.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RetargetReport {
    pub family: Family,
    pub units: Units,
    pub swapped_sides: bool,
    pub frames: usize,
    /// Mean distance (m) between canonical and source joint positions over all joints and frames.
    pub residual_mean_m: f64,
    /// The largest per-joint mean distance (m), and which joint.
    pub residual_worst_joint_m: f64,
    pub worst_joint: String,
}

impl fmt::Display for RetargetReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:?} names, {:?}, {} frames, residual {:.2} cm mean ({} {:.2} cm)",
            self.family,
            self.units,
            self.frames,
            self.residual_mean_m * 100.0,
            self.worst_joint,
            self.residual_worst_joint_m * 100.0
        )
    }
}

/// Normalises a joint name for matching: drops namespaces (`mixamorig:`, `a|b`), lower-cases, and
/// removes spaces, underscores, dashes and dots.
pub fn normalise_name(name: &str) -> String {
    let base = name.rsplit([':', '|']).next().unwrap_or(name);
    let mut s: String = base
        .chars()
        .filter(|c| !matches!(c, ' ' | '_' | '-' | '.'))
        .flat_map(char::to_lowercase)
        .collect();
    // Mixamo sometimes writes `mixamorig_LeftArm` or `mixamorig1:LeftArm`.
    if let Some(rest) = s.strip_prefix("mixamorig") {
        s = rest
            .trim_start_matches(|c: char| c.is_ascii_digit())
            .to_string();
    }
    s
}

/// Name patterns per canonical joint kind: `{S}` is `left`/`right`, `{s}` is `l`/`r`.
struct FamilyTable {
    family: Family,
    pelvis: &'static [&'static str],
    neck: &'static [&'static str],
    head: &'static [&'static str],
    shoulder: &'static [&'static str],
    elbow: &'static [&'static str],
    wrist: &'static [&'static str],
    hip: &'static [&'static str],
    knee: &'static [&'static str],
    ankle: &'static [&'static str],
}

const TABLES: &[FamilyTable] = &[
    FamilyTable {
        family: Family::MotionBuilder,
        pelvis: &["hips"],
        neck: &["neck", "neck1"],
        head: &["head"],
        shoulder: &["{S}arm"],
        elbow: &["{S}forearm"],
        wrist: &["{S}hand"],
        hip: &["{S}upleg"],
        knee: &["{S}leg"],
        ankle: &["{S}foot"],
    },
    FamilyTable {
        family: Family::CmuAsf,
        pelvis: &["root", "hips"],
        neck: &["lowerneck"],
        head: &["head"],
        shoulder: &["{s}humerus"],
        elbow: &["{s}radius"],
        wrist: &["{s}wrist"],
        hip: &["{s}femur"],
        knee: &["{s}tibia"],
        ankle: &["{s}foot"],
    },
    FamilyTable {
        family: Family::Max3ds,
        pelvis: &["hips"],
        neck: &["neck"],
        head: &["head"],
        shoulder: &["{S}shoulder", "{S}uparm"],
        elbow: &["{S}elbow", "{S}lowarm"],
        wrist: &["{S}wrist", "{S}hand"],
        hip: &["{S}hip", "{S}upleg"],
        knee: &["{S}knee", "{S}lowleg"],
        ankle: &["{S}ankle", "{S}foot"],
    },
    FamilyTable {
        family: Family::BandaiNamco,
        pelvis: &["hips"],
        neck: &["neck"],
        head: &["head"],
        shoulder: &["upperarm{s}"],
        elbow: &["lowerarm{s}"],
        wrist: &["hand{s}"],
        hip: &["upperleg{s}"],
        knee: &["lowerleg{s}"],
        ankle: &["foot{s}"],
    },
    FamilyTable {
        family: Family::Daz,
        pelvis: &["hip"],
        neck: &["necklower", "neck", "neck1"],
        head: &["head"],
        shoulder: &["{s}shldrbend", "{s}shldr", "{s}upperarm"],
        elbow: &["{s}forearmbend", "{s}forearm"],
        wrist: &["{s}hand"],
        hip: &["{s}thighbend", "{s}thigh"],
        knee: &["{s}shin"],
        ankle: &["{s}foot"],
    },
    FamilyTable {
        family: Family::Unreal,
        pelvis: &["pelvis"],
        neck: &["neck01", "neck"],
        head: &["head"],
        shoulder: &["upperarm{s}"],
        elbow: &["lowerarm{s}"],
        wrist: &["hand{s}"],
        hip: &["thigh{s}"],
        knee: &["calf{s}"],
        ankle: &["foot{s}"],
    },
    FamilyTable {
        family: Family::Biped,
        pelvis: &["bip01pelvis", "bip001pelvis"],
        neck: &["bip01neck", "bip001neck"],
        head: &["bip01head", "bip001head"],
        shoulder: &["bip01{s}upperarm", "bip001{s}upperarm"],
        elbow: &["bip01{s}forearm", "bip001{s}forearm"],
        wrist: &["bip01{s}hand", "bip001{s}hand"],
        hip: &["bip01{s}thigh", "bip001{s}thigh"],
        knee: &["bip01{s}calf", "bip001{s}calf"],
        ankle: &["bip01{s}foot", "bip001{s}foot"],
    },
    FamilyTable {
        family: Family::Smpl,
        pelvis: &["pelvis"],
        neck: &["neck"],
        head: &["head"],
        shoulder: &["{s}shoulder", "{S}shoulder"],
        elbow: &["{s}elbow", "{S}elbow"],
        wrist: &["{s}wrist", "{S}wrist"],
        hip: &["{s}hip", "{S}hip"],
        knee: &["{s}knee", "{S}knee"],
        ankle: &["{s}ankle", "{S}ankle"],
    },
];

impl FamilyTable {
    fn patterns(&self, j: Joint) -> (&'static [&'static str], Option<bool>) {
        use Joint::*;
        match j {
            Pelvis => (self.pelvis, None),
            Neck => (self.neck, None),
            Head => (self.head, None),
            ShoulderL => (self.shoulder, Some(true)),
            ShoulderR => (self.shoulder, Some(false)),
            ElbowL => (self.elbow, Some(true)),
            ElbowR => (self.elbow, Some(false)),
            WristL => (self.wrist, Some(true)),
            WristR => (self.wrist, Some(false)),
            HipL => (self.hip, Some(true)),
            HipR => (self.hip, Some(false)),
            KneeL => (self.knee, Some(true)),
            KneeR => (self.knee, Some(false)),
            AnkleL => (self.ankle, Some(true)),
            AnkleR => (self.ankle, Some(false)),
        }
    }
}

fn expand(pattern: &str, left: Option<bool>) -> String {
    match left {
        None => pattern.to_string(),
        Some(l) => pattern
            .replace("{S}", if l { "left" } else { "right" })
            .replace("{s}", if l { "l" } else { "r" }),
    }
}

fn is_ancestor(bvh: &Bvh, a: usize, mut b: usize) -> bool {
    while let Some(p) = bvh.joints[b].parent {
        if p == a {
            return true;
        }
        b = p;
    }
    false
}

/// Checks that mapped joints form the body's chains in the source tree.
fn chains_ok(bvh: &Bvh, m: &[usize; JOINT_COUNT]) -> bool {
    let mut seen = std::collections::HashSet::new();
    if !m.iter().all(|i| seen.insert(*i)) {
        return false;
    }
    Joint::ALL.iter().all(|j| match j.parent() {
        None => true,
        // Some skeletons (Bandai Namco) hang the legs from a root above the hips joint, beside
        // the pelvis rather than under it: a hip only has to stay off the spine.
        Some(Joint::Pelvis) if matches!(j, Joint::HipL | Joint::HipR) => {
            !is_ancestor(bvh, m[Joint::Neck.index()], m[j.index()])
                && !is_ancestor(bvh, m[j.index()], m[Joint::Neck.index()])
        }
        // Mocap shoulders hang from the chest beside the neck, not from it.
        Some(Joint::Neck) if matches!(j, Joint::ShoulderL | Joint::ShoulderR) => {
            is_ancestor(bvh, m[Joint::Pelvis.index()], m[j.index()])
                && !is_ancestor(bvh, m[Joint::Head.index()], m[j.index()])
                && !is_ancestor(bvh, m[j.index()], m[Joint::Neck.index()])
        }
        Some(p) => is_ancestor(bvh, m[p.index()], m[j.index()]),
    })
}

fn is_canonical(bvh: &Bvh) -> Option<[usize; JOINT_COUNT]> {
    let mut m = [usize::MAX; JOINT_COUNT];
    for j in Joint::ALL {
        m[j.index()] = bvh.joint_index(j.name())?;
    }
    let direct = Joint::ALL.iter().all(|j| match j.parent() {
        None => bvh.joints[m[0]].parent.is_none(),
        Some(p) => bvh.joints[m[j.index()]].parent == Some(m[p.index()]),
    });
    let rotations = Joint::ALL.iter().all(|j| {
        bvh.joints[m[j.index()]]
            .channels
            .iter()
            .filter(|c| !c.axis().1)
            .count()
            == 3
    });
    (direct && rotations).then_some(m)
}

/// Finds the naming family and the source joint of each canonical joint.
pub fn map_names(bvh: &Bvh) -> Result<(Family, [usize; JOINT_COUNT]), RetargetError> {
    if let Some(m) = is_canonical(bvh) {
        return Ok((Family::Canonical, m));
    }
    let names: Vec<String> = bvh.joints.iter().map(|j| normalise_name(&j.name)).collect();
    let find = |n: &str| {
        bvh.joints
            .iter()
            .zip(&names)
            .position(|(j, name)| !j.end_site && name == n)
    };
    let mut best: Option<(Family, Vec<Joint>)> = None;
    for t in TABLES {
        let mut m = [usize::MAX; JOINT_COUNT];
        let mut missing = Vec::new();
        for j in Joint::ALL {
            let (pats, side) = t.patterns(j);
            match pats.iter().find_map(|p| find(&expand(p, side))) {
                Some(i) => m[j.index()] = i,
                None => missing.push(j),
            }
        }
        if missing.is_empty() {
            if chains_ok(bvh, &m) {
                let family = refine_family(t.family, bvh, &names);
                return Ok((family, m));
            }
            // Names matched but the tree disagrees: not this family.
            missing = Joint::ALL.to_vec();
        }
        if best.as_ref().is_none_or(|(_, b)| missing.len() < b.len()) {
            best = Some((t.family, missing));
        }
    }
    if let Some(m) = map_keywords(bvh) {
        if chains_ok(bvh, &m) {
            return Ok((Family::Keywords, m));
        }
    }
    let (family, missing) = best.unwrap_or((Family::MotionBuilder, Joint::ALL.to_vec()));
    let mut source_joints: Vec<&str> = bvh
        .joints
        .iter()
        .filter(|j| !j.end_site)
        .map(|j| j.name.as_str())
        .collect();
    source_joints.truncate(40);
    Err(RetargetError::Unmapped {
        family,
        missing,
        source_joints: source_joints.join(", "),
    })
}

/// The side a joint name refers to, from `left`/`right` words or `l`/`r` markers at either end
/// (`lThigh`, `L_Hip`, `thigh.L`, `Bip01 L Thigh`).
fn name_side(name: &str) -> (Option<bool>, String) {
    let base = name.rsplit([':', '|']).next().unwrap_or(name);
    let lower = base.to_ascii_lowercase();
    for (word, left) in [("left", true), ("right", false)] {
        if let Some(p) = lower.find(word) {
            let rest = format!("{}{}", &lower[..p], &lower[p + word.len()..]);
            return (Some(left), rest);
        }
    }
    let b = base.as_bytes();
    let is_sep = |c: u8| matches!(c, b'_' | b'.' | b' ' | b'-');
    // Leading marker: "L_", "l.", "L " or a lower-case l/r before an upper-case letter ("lThigh").
    if b.len() > 2 {
        let (c0, c1) = (b[0], b[1]);
        let marker = (is_sep(c1) && matches!(c0, b'L' | b'l' | b'R' | b'r'))
            || (matches!(c0, b'l' | b'r' | b'L' | b'R')
                && c1.is_ascii_uppercase()
                && b.get(2).is_some_and(|c| c.is_ascii_lowercase()));
        if marker {
            return (Some(matches!(c0, b'L' | b'l')), lower[1..].to_string());
        }
    }
    // Trailing marker: "_L", ".l", " R".
    if b.len() > 2 && is_sep(b[b.len() - 2]) && matches!(b[b.len() - 1], b'L' | b'l' | b'R' | b'r')
    {
        return (
            Some(matches!(b[b.len() - 1], b'L' | b'l')),
            lower[..lower.len() - 1].to_string(),
        );
    }
    // Inner marker between separators: "Bip01 L Thigh".
    for (pat, left) in [(" l ", true), (" r ", false), ("_l_", true), ("_r_", false)] {
        if let Some(p) = lower.find(pat) {
            return (
                Some(left),
                format!("{}{}", &lower[..p], &lower[p + pat.len()..]),
            );
        }
    }
    (None, lower)
}

/// Finds the canonical joints by part keywords and sides when no family table matches.
fn map_keywords(bvh: &Bvh) -> Option<[usize; JOINT_COUNT]> {
    let depth = |mut j: usize| {
        let mut d = 0;
        while let Some(p) = bvh.joints[j].parent {
            d += 1;
            j = p;
        }
        d
    };
    let words: Vec<(Option<bool>, String)> = bvh
        .joints
        .iter()
        .map(|j| {
            let (side, rest) = name_side(&j.name);
            (
                side,
                rest.chars().filter(|c| c.is_ascii_alphanumeric()).collect(),
            )
        })
        .collect();
    let has = |w: &str, keys: &[&str], not: &[&str]| {
        keys.iter().any(|k| w.contains(k)) && !not.iter().any(|k| w.contains(k))
    };
    // The candidate nearest the root wins (twist and roll helpers sit below the main joint).
    let pick = |side: Option<bool>, keys: &[&str], not: &[&str]| -> Option<usize> {
        (0..bvh.joints.len())
            .filter(|&i| {
                !bvh.joints[i].end_site && words[i].0 == side && has(&words[i].1, keys, not)
            })
            .min_by_key(|&i| (depth(i), i))
    };
    let twist = [
        "twist", "roll", "end", "nub", "toe", "finger", "thumb", "index", "middle", "ring", "pinky",
    ];
    let mut m = [usize::MAX; JOINT_COUNT];
    m[Joint::Pelvis.index()] = pick(None, &["hips", "pelvis", "hip"], &twist)?;
    m[Joint::Neck.index()] = pick(None, &["neck"], &twist)?;
    m[Joint::Head.index()] = pick(None, &["head"], &twist)?;
    for left in [true, false] {
        let j = |l: Joint, r: Joint| if left { l } else { r };
        let not_leg: Vec<&str> = twist
            .iter()
            .copied()
            .chain(["leg", "thigh", "knee", "foot", "shin", "calf"])
            .collect();
        m[j(Joint::ShoulderL, Joint::ShoulderR).index()] = pick(
            Some(left),
            &["upperarm", "uparm", "humerus", "shldr", "shoulder", "arm"],
            &[
                &not_leg[..],
                &["fore", "lower", "low", "collar", "clavicle"],
            ]
            .concat(),
        )?;
        m[j(Joint::ElbowL, Joint::ElbowR).index()] = pick(
            Some(left),
            &["forearm", "lowerarm", "lowarm", "elbow", "radius"],
            &not_leg,
        )?;
        m[j(Joint::WristL, Joint::WristR).index()] =
            pick(Some(left), &["hand", "wrist"], &not_leg)?;
        let not_arm: Vec<&str> = twist
            .iter()
            .copied()
            .chain(["arm", "hand", "shoulder", "elbow"])
            .collect();
        m[j(Joint::HipL, Joint::HipR).index()] = pick(
            Some(left),
            &["upleg", "upperleg", "thigh", "femur", "hip"],
            &[&not_arm[..], &["hipjoint"]].concat(),
        )?;
        m[j(Joint::KneeL, Joint::KneeR).index()] = pick(
            Some(left),
            &["knee", "shin", "calf", "lowerleg", "lowleg", "tibia", "leg"],
            &[&not_arm[..], &["up", "upper", "thigh"]].concat(),
        )?;
        m[j(Joint::AnkleL, Joint::AnkleR).index()] =
            pick(Some(left), &["ankle", "foot"], &not_arm)?;
    }
    // A "shoulder" that is a collar bone sits above a proper upper-arm joint: prefer the joint
    // right above the elbow's chain when the pick is two links up.
    for (s, e) in [
        (Joint::ShoulderL, Joint::ElbowL),
        (Joint::ShoulderR, Joint::ElbowR),
    ] {
        let (si, ei) = (m[s.index()], m[e.index()]);
        if let Some(p) = bvh.joints[ei].parent {
            if p != si && is_ancestor(bvh, si, p) && !words[p].1.contains("twist") {
                m[s.index()] = p;
            }
        }
    }
    Some(m)
}

fn refine_family(f: Family, bvh: &Bvh, names: &[String]) -> Family {
    if f != Family::MotionBuilder {
        return f;
    }
    if bvh
        .joints
        .iter()
        .any(|j| j.name.to_ascii_lowercase().starts_with("mixamorig"))
    {
        return Family::Mixamo;
    }
    let has = |n: &str| names.iter().any(|x| x == n);
    if has("lefttoe") && has("spine2") && !has("lhipjoint") {
        return Family::Lafan1;
    }
    f
}

/// Per-frame data gathered from the source in canonical world axes and metres.
struct SourceFrames {
    positions: Vec<JointPositions>,
    /// Source orientation of the bone frame that carries each limb: shoulder_l, shoulder_r, hip_l, hip_r.
    limb_frames: Vec<[UnitQuaternion<f64>; 4]>,
    /// Mean forward (toe and knee) score, for the left/right check.
    toes: Option<[usize; 2]>,
}

const LIMBS: [(Joint, Joint, Joint); 4] = [
    (Joint::ShoulderL, Joint::ElbowL, Joint::WristL),
    (Joint::ShoulderR, Joint::ElbowR, Joint::WristR),
    (Joint::HipL, Joint::KneeL, Joint::AnkleL),
    (Joint::HipR, Joint::KneeR, Joint::AnkleR),
];

/// Rest bone direction d₀ and rest bend direction b₀ of each limb in [`LIMBS`].
fn limb_rest(k: usize) -> (Vector3<f64>, Vector3<f64>) {
    match k {
        0 => (Vector3::x(), Vector3::z()),
        1 => (-Vector3::x(), Vector3::z()),
        _ => (-Vector3::y(), -Vector3::z()),
    }
}

fn gather(
    bvh: &Bvh,
    m: &[usize; JOINT_COUNT],
    scale: f64,
    up: &UnitQuaternion<f64>,
) -> Result<SourceFrames, RetargetError> {
    let n = bvh.frame_count();
    let (mut p, mut r) = (Vec::new(), Vec::new());
    let mut positions = Vec::with_capacity(n);
    let mut limb_frames = Vec::with_capacity(n);
    let carriers: [usize; 4] =
        LIMBS.map(|(_, mid, _)| bvh.joints[m[mid.index()]].parent.unwrap_or(0));
    let need = bvh.ancestors_mask(m);
    for f in 0..n {
        bvh.global_pose_masked(f, &need, &mut p, &mut r);
        let mut jp = JointPositions::zeros();
        for j in Joint::ALL {
            jp.0[j.index()] = up * (p[m[j.index()]] * scale);
        }
        if !jp.is_finite() {
            return Err(RetargetError::NotFinite { frame: f });
        }
        positions.push(jp);
        limb_frames.push(carriers.map(|c| up * r[c]));
    }
    let toe = |ankle: Joint| {
        bvh.joints
            .iter()
            .position(|j| j.parent == Some(m[ankle.index()]))
    };
    let toes = match (toe(Joint::AnkleL), toe(Joint::AnkleR)) {
        (Some(a), Some(b)) => Some([a, b]),
        _ => None,
    };
    Ok(SourceFrames {
        positions,
        limb_frames,
        toes,
    })
}

/// An orthonormal frame with x along `x` and y along the part of `y` orthogonal to it.
fn frame_xy(
    x: Vector3<f64>,
    y: Vector3<f64>,
    fallback: UnitQuaternion<f64>,
) -> UnitQuaternion<f64> {
    let Some(xn) = x.try_normalize(1e-12) else {
        return fallback;
    };
    let Some(yn) = (y - xn * xn.dot(&y)).try_normalize(1e-12) else {
        return fallback;
    };
    let zn = xn.cross(&yn);
    let m = Matrix3::from_columns(&[xn, yn, zn]);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

/// The rotation R minimising Σ wᵢ |R aᵢ − bᵢ|² (the rotational part of A = Σ wᵢ bᵢ aᵢᵀ), by the
/// iteration of Müller et al., "A robust method to extract the rotational part of deformations"
/// (MIG 2016), warm-started from `start` (the previous frame's answer converges in a few steps).
fn fit_rotation(
    pairs: &[(Vector3<f64>, Vector3<f64>, f64)],
    start: UnitQuaternion<f64>,
) -> UnitQuaternion<f64> {
    let mut a = Matrix3::zeros();
    for (src, dst, w) in pairs {
        a += dst * src.transpose() * *w;
    }
    let mut q = start;
    for _ in 0..10 {
        let r = q.to_rotation_matrix();
        let r = r.matrix();
        let mut num = Vector3::zeros();
        let mut den = 0.0;
        for c in 0..3 {
            let rc = r.column(c);
            let ac = a.column(c);
            num += rc.cross(&ac);
            den += rc.dot(&ac);
        }
        let omega = num / (den.abs() + 1e-12);
        let angle = omega.norm();
        if !angle.is_finite() {
            return start;
        }
        q = UnitQuaternion::from_scaled_axis(omega) * q;
        if angle < 1e-7 {
            break;
        }
    }
    q
}

/// The rotation taking the orthonormal pair (a₀, b₀) onto (a, b) (b made orthogonal to a).
pub(crate) fn frame_from_pairs(
    a0: Vector3<f64>,
    b0: Vector3<f64>,
    a: Vector3<f64>,
    b: Vector3<f64>,
) -> Option<UnitQuaternion<f64>> {
    let an = a.try_normalize(1e-12)?;
    let bn = (b - an * an.dot(&b)).try_normalize(1e-9)?;
    let m = Matrix3::from_columns(&[an, bn, an.cross(&bn)]);
    let m0 = Matrix3::from_columns(&[a0, b0, a0.cross(&b0)]);
    Some(UnitQuaternion::from_rotation_matrix(
        &Rotation3::from_matrix_unchecked(m * m0.transpose()),
    ))
}

/// The smallest rotation taking direction `from` onto `to` (identity when either is zero).
pub(crate) fn swing(from: &Vector3<f64>, to: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(from, to).unwrap_or_else(|| {
        if from.dot(to) < 0.0 {
            // Opposite directions: half a turn about any perpendicular axis.
            let axis = from
                .cross(&Vector3::x())
                .try_normalize(1e-9)
                .unwrap_or(Vector3::z());
            UnitQuaternion::from_axis_angle(
                &nalgebra::Unit::new_normalize(axis),
                std::f64::consts::PI,
            )
        } else {
            UnitQuaternion::identity()
        }
    })
}

fn detect_up(pos: &[JointPositions]) -> UnitQuaternion<f64> {
    let mut s = Vector3::zeros();
    for p in pos {
        let feet = (p.get(Joint::AnkleL) + p.get(Joint::AnkleR)) * 0.5;
        s += p.get(Joint::Head) - feet;
    }
    let i = s.iamax();
    let mut axis = Vector3::zeros();
    axis[i] = s[i].signum();
    swing(&axis, &Vector3::y())
}

/// The source joint at the base of the neck, where the mapped neck sits below the shoulders.
///
/// The canonical neck is where the neck leaves the shoulder line, the top of a drawn torso, with
/// the shoulders hung beside and a little under it. Some skeletons start their neck chain lower,
/// where the collar bones start: CMU's `Neck` (ASF `lowerneck`) is about 5 cm under its shoulders
/// and 18 cm under its head, where `Neck1` (`upperneck`) is 4 cm above them, as the Bandai Namco
/// performer's `Neck` is. So when the mapped neck lies below the shoulders' midpoint along the
/// torso (pelvis → head, on the mean over `raw`, the frames sampled every `step`), the first
/// joint on the way up to the head that lies level with them or above is taken instead; `None`
/// keeps the mapping.
fn neck_base(
    bvh: &Bvh,
    m: &[usize; JOINT_COUNT],
    raw: &[JointPositions],
    step: usize,
) -> Option<usize> {
    let (neck, head) = (m[Joint::Neck.index()], m[Joint::Head.index()]);
    // The neck and the joints strictly between it and the head, from the neck up.
    let mut chain = Vec::new();
    let mut j = bvh.joints[head].parent?;
    while j != neck {
        chain.push(j);
        j = bvh.joints[j].parent?;
    }
    chain.push(neck);
    chain.reverse();
    // How far each lies above the shoulders' midpoint along the torso, summed over the frames
    // (each frame's pose worked out once).
    let mut above = vec![0.0; chain.len()];
    let (mut p, mut r) = (Vec::new(), Vec::new());
    for (k, jp) in raw.iter().enumerate() {
        bvh.global_pose(k * step, &mut p, &mut r);
        let up = (jp.get(Joint::Head) - jp.get(Joint::Pelvis)).normalize();
        let shoulders = (jp.get(Joint::ShoulderL) + jp.get(Joint::ShoulderR)) * 0.5;
        for (a, &j) in above.iter_mut().zip(&chain) {
            *a += (p[j] - shoulders).dot(&up);
        }
    }
    if above[0] >= 0.0 {
        return None;
    }
    chain
        .iter()
        .zip(&above)
        .skip(1)
        .find(|&(_, &a)| a >= 0.0)
        .map(|(&j, _)| j)
}

fn chain_length(pos: &[JointPositions]) -> f64 {
    use Joint::*;
    let pairs = [(HipL, KneeL), (KneeL, AnkleL), (Pelvis, Neck), (Neck, Head)];
    let mut total = 0.0;
    for p in pos {
        for (a, b) in pairs {
            total += (p.get(a) - p.get(b)).norm();
        }
        total += (p.get(HipL) - p.get(Pelvis)).norm();
    }
    total / pos.len().max(1) as f64
}

fn pick_units(length_in_file_units: f64) -> Units {
    let target: f64 = 1.5;
    let mut best = (f64::INFINITY, Units::Metres);
    for u in Units::ALL {
        let d = (length_in_file_units * u.metres() / target).ln().abs();
        if d < best.0 {
            best = (d, u);
        }
    }
    best.1
}

fn swap_sides(m: &mut [usize; JOINT_COUNT]) {
    let orig = *m;
    for j in Joint::ALL {
        m[j.index()] = orig[j.mirror().index()];
    }
}

/// Detects family, units, up axis and sides.
pub fn detect(bvh: &Bvh) -> Result<Mapping, RetargetError> {
    if bvh.frame_count() == 0 {
        return Err(RetargetError::NoFrames);
    }
    let (family, mut joints) = map_names(bvh)?;
    // A sample of frames is enough for axes and units.
    let step = (bvh.frame_count() / 60).max(1);
    let sample_bvh = |m: &[usize; JOINT_COUNT]| -> Vec<JointPositions> {
        let (mut p, mut r) = (Vec::new(), Vec::new());
        (0..bvh.frame_count())
            .step_by(step)
            .map(|f| {
                bvh.global_pose(f, &mut p, &mut r);
                let mut jp = JointPositions::zeros();
                for j in Joint::ALL {
                    jp.0[j.index()] = p[m[j.index()]];
                }
                jp
            })
            .collect()
    };
    let mut raw = sample_bvh(&joints);
    if family != Family::Canonical {
        if let Some(neck) = neck_base(bvh, &joints, &raw, step) {
            joints[Joint::Neck.index()] = neck;
            raw = sample_bvh(&joints);
        }
    }
    let up = detect_up(&raw);
    let units = pick_units(chain_length(&raw));
    let mut swapped_sides = false;
    if family != Family::Canonical {
        // Geometry check of the sides: knees bend forward in the pelvis frame.
        let mut forward = 0.0;
        for p in &raw {
            let q: Vec<Vector3<f64>> = p.0.iter().map(|v| up * v).collect();
            let g = |j: Joint| q[j.index()];
            let fp = frame_xy(
                g(Joint::HipL) - g(Joint::HipR),
                g(Joint::Neck) - g(Joint::Pelvis),
                UnitQuaternion::identity(),
            );
            for (h, k, a) in [
                (Joint::HipL, Joint::KneeL, Joint::AnkleL),
                (Joint::HipR, Joint::KneeR, Joint::AnkleR),
            ] {
                let off = fp.inverse() * (g(k) - (g(h) + g(a)) * 0.5);
                let len = (g(h) - g(a)).norm().max(1e-9);
                forward += off.z / len;
            }
        }
        // Only swap on clear evidence (the knees well behind the hip–ankle line on average).
        if forward / (raw.len() as f64) < -0.02 {
            swap_sides(&mut joints);
            swapped_sides = true;
        }
    }
    Ok(Mapping {
        family,
        joints,
        units,
        up,
        swapped_sides,
    })
}

fn mean(v: impl Iterator<Item = Vector3<f64>>) -> Vector3<f64> {
    let mut s = Vector3::zeros();
    let mut n = 0usize;
    for x in v {
        s += x;
        n += 1;
    }
    s / n.max(1) as f64
}

/// Retargets a parsed file onto the canonical body. `name` is the clip's name (usually the file
/// stem), from which the label is derived.
#[allow(clippy::needless_range_loop)] // frames index several parallel arrays
pub fn retarget(bvh: &Bvh, name: &str) -> Result<(Clip, RetargetReport), RetargetError> {
    let mapping = detect(bvh)?;
    let scale = mapping.units.metres();
    let label = Label::from_file_name(name);
    let fps = snap_fps(bvh.fps());
    if mapping.family == Family::Canonical {
        let clip = read_canonical(bvh, &mapping, name, label);
        let report = RetargetReport {
            family: Family::Canonical,
            units: mapping.units,
            swapped_sides: false,
            frames: clip.poses.len(),
            residual_mean_m: 0.0,
            residual_worst_joint_m: 0.0,
            worst_joint: Joint::Pelvis.name().to_string(),
        };
        return Ok((clip, report));
    }
    let src = gather(bvh, &mapping.joints, scale, &mapping.up)?;
    let n = src.positions.len();
    use Joint::*;

    // Pelvis and neck frames.
    let mut fp = Vec::with_capacity(n);
    let mut fneck = Vec::with_capacity(n);
    let (mut prev_p, mut prev_n) = (UnitQuaternion::identity(), UnitQuaternion::identity());
    for p in &src.positions {
        let a = frame_xy(
            p.get(HipL) - p.get(HipR),
            p.get(Neck) - p.get(Pelvis),
            prev_p,
        );
        let b = frame_xy(
            p.get(ShoulderL) - p.get(ShoulderR),
            p.get(Head) - p.get(Neck),
            prev_n,
        );
        fp.push(a);
        fneck.push(b);
        prev_p = a;
        prev_n = b;
    }
    let _ = src.toes;

    // Canonical offsets: mean source offsets in the parent's frame.
    let mut offsets = [Vector3::zeros(); JOINT_COUNT];
    for j in [Neck, HipL, HipR] {
        offsets[j.index()] =
            mean((0..n).map(|t| {
                fp[t].inverse() * (src.positions[t].get(j) - src.positions[t].get(Pelvis))
            }));
    }
    for j in [Head, ShoulderL, ShoulderR] {
        offsets[j.index()] =
            mean((0..n).map(|t| {
                fneck[t].inverse() * (src.positions[t].get(j) - src.positions[t].get(Neck))
            }));
    }
    // Refine: fit the pelvis and neck frames to their child joints by weighted least squares
    // (Kabsch), so the rigid canonical torso spreads the source's spine bending and shoulder
    // shrugs over its joints rather than putting it all on one.
    for _ in 0..2 {
        for t in 0..n {
            let p = &src.positions[t];
            let o = |j: Joint| p.get(j) - p.get(Pelvis);
            fp[t] = fit_rotation(
                &[
                    (offsets[Neck.index()], o(Neck), 2.0),
                    (offsets[HipL.index()], o(HipL), 1.0),
                    (offsets[HipR.index()], o(HipR), 1.0),
                ],
                fp[t],
            );
        }
        for j in [Neck, HipL, HipR] {
            offsets[j.index()] = mean((0..n).map(|t| {
                fp[t].inverse() * (src.positions[t].get(j) - src.positions[t].get(Pelvis))
            }));
        }
        let neck_at: Vec<Vector3<f64>> = (0..n)
            .map(|t| src.positions[t].get(Pelvis) + fp[t] * offsets[Neck.index()])
            .collect();
        for t in 0..n {
            let p = &src.positions[t];
            let o = |j: Joint| p.get(j) - neck_at[t];
            fneck[t] = fit_rotation(
                &[
                    (offsets[Head.index()], o(Head), 1.0),
                    (offsets[ShoulderL.index()], o(ShoulderL), 2.0),
                    (offsets[ShoulderR.index()], o(ShoulderR), 2.0),
                ],
                fneck[t],
            );
        }
        for j in [Head, ShoulderL, ShoulderR] {
            offsets[j.index()] =
                mean((0..n).map(|t| fneck[t].inverse() * (src.positions[t].get(j) - neck_at[t])));
        }
    }
    for (k, (a, b, c)) in LIMBS.iter().enumerate() {
        let (d0, _) = limb_rest(k);
        let l1 = (0..n)
            .map(|t| (src.positions[t].get(*b) - src.positions[t].get(*a)).norm())
            .sum::<f64>()
            / n as f64;
        let l2 = (0..n)
            .map(|t| (src.positions[t].get(*c) - src.positions[t].get(*b)).norm())
            .sum::<f64>()
            / n as f64;
        offsets[b.index()] = d0 * l1;
        offsets[c.index()] = d0 * l2;
    }
    let skeleton = Skeleton { offsets };

    // Limb twist corrections C (source limb frame → canonical limb frame), from bent frames.
    let mut corr = [UnitQuaternion::identity(); 4];
    for (k, (a, b, c)) in LIMBS.iter().enumerate() {
        let (d0, b0) = limb_rest(k);
        let mut acc = nalgebra::Vector4::zeros();
        let mut reference: Option<nalgebra::Vector4<f64>> = None;
        let min_bend = 15f64.to_radians();
        for t in 0..n {
            let p = &src.positions[t];
            let (u, v) = (p.get(*b) - p.get(*a), p.get(*c) - p.get(*b));
            let bend = u.angle(&v);
            if bend.is_nan() || bend <= min_bend {
                continue;
            }
            let Some(r) = frame_from_pairs(d0, b0, u, v) else {
                continue;
            };
            let q = src.limb_frames[t][k].inverse() * r;
            let mut qc = q.into_inner().coords;
            let rf = *reference.get_or_insert(qc);
            if qc.dot(&rf) < 0.0 {
                qc = -qc;
            }
            acc += qc * bend.sin();
        }
        corr[k] = if acc.norm() > 1e-9 {
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(acc))
        } else {
            // Never bent: the minimal swing from the parent's frame at the first frame.
            let p = &src.positions[0];
            let parent = if k < 2 { fneck[0] } else { fp[0] };
            let d = parent.inverse() * (p.get(*b) - p.get(*a));
            let r = parent * swing(&d0, &d);
            src.limb_frames[0][k].inverse() * r
        };
    }

    // Poses. Each bone is aimed from the canonical (forward-kinematics) position of its parent
    // joint at the source's child joint, so an error at the torso does not carry down the limbs.
    let mut poses = Vec::with_capacity(n);
    let mut residual = [0.0f64; JOINT_COUNT];
    for t in 0..n {
        let p = &src.positions[t];
        let mut pose = Pose::rest();
        pose.root = p.get(Pelvis);
        pose.rotations[Pelvis.index()] = fp[t];
        let neck_at = p.get(Pelvis) + fp[t] * offsets[Neck.index()];
        let fneck_t = fneck[t];
        pose.rotations[Neck.index()] = fp[t].inverse() * fneck_t;
        for (k, (a, b, c)) in LIMBS.iter().enumerate() {
            let (d0, _) = limb_rest(k);
            let (parent, parent_at) = if k < 2 {
                (fneck_t, neck_at)
            } else {
                (fp[t], p.get(Pelvis))
            };
            let a_at = parent_at + parent * offsets[a.index()];
            let g0 = src.limb_frames[t][k] * corr[k];
            let bone = p.get(*b) - a_at;
            let g = swing(&(g0 * d0), &bone) * g0;
            let b_at = a_at + g * offsets[b.index()];
            let lower = g.inverse() * (p.get(*c) - b_at);
            pose.rotations[a.index()] = parent.inverse() * g;
            pose.rotations[b.index()] = swing(&d0, &lower);
        }
        let fk = skeleton.forward(&pose);
        for j in Joint::ALL {
            residual[j.index()] += (fk.get(j) - p.get(j)).norm();
        }
        poses.push(pose);
    }
    let per_joint = residual.map(|r| r / n as f64);
    let (worst_i, worst) =
        per_joint.iter().enumerate().fold(
            (0, 0.0),
            |acc, (i, &r)| if r > acc.1 { (i, r) } else { acc },
        );
    let report = RetargetReport {
        family: mapping.family,
        units: mapping.units,
        swapped_sides: mapping.swapped_sides,
        frames: n,
        residual_mean_m: per_joint.iter().sum::<f64>() / JOINT_COUNT as f64,
        residual_worst_joint_m: worst,
        worst_joint: Joint::ALL[worst_i].name().to_string(),
    };
    Ok((
        Clip {
            name: name.to_string(),
            label,
            fps,
            skeleton,
            poses,
        },
        report,
    ))
}

/// Frame rates written as rounded frame times (0.0083333 s) snap to the whole rate they stand for.
pub fn snap_fps(fps: f64) -> f64 {
    let r = fps.round();
    if r > 0.0 && ((fps - r) / r).abs() < 1e-4 {
        r
    } else {
        fps
    }
}

fn read_canonical(bvh: &Bvh, mapping: &Mapping, name: &str, label: Label) -> Clip {
    let scale = mapping.units.metres();
    let mut offsets = [Vector3::zeros(); JOINT_COUNT];
    for j in Joint::ALL {
        offsets[j.index()] = bvh.joints[mapping.joints[j.index()]].offset * scale;
    }
    offsets[0] = Vector3::zeros();
    let mut poses = Vec::with_capacity(bvh.frame_count());
    for f in 0..bvh.frame_count() {
        let frame = bvh.frame(f);
        let mut pose = Pose::rest();
        for j in Joint::ALL {
            let k = mapping.joints[j.index()];
            let (t, r) = bvh.local_transform(k, frame);
            pose.rotations[j.index()] = r;
            if j == Joint::Pelvis {
                pose.root = t * scale;
            }
        }
        poses.push(pose);
    }
    Clip {
        name: name.to_string(),
        label,
        fps: snap_fps(bvh.fps()),
        skeleton: Skeleton { offsets },
        poses,
    }
}

/// Writes a canonical clip as BVH (centimetres; canonical joint names; the pelvis with position
/// channels, every joint with `Zrotation Yrotation Xrotation`).
pub fn clip_to_bvh(clip: &Clip) -> Bvh {
    const CM: f64 = 100.0;
    let rot = [Channel::Zrotation, Channel::Yrotation, Channel::Xrotation];
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut order: Vec<Joint> = Vec::new();
    let mut channel_count = 0;
    fn add(
        j: Joint,
        parent: Option<usize>,
        clip: &Clip,
        joints: &mut Vec<BvhJoint>,
        order: &mut Vec<Joint>,
        channel_count: &mut usize,
        rot: &[Channel; 3],
    ) {
        let mut channels = Vec::new();
        if parent.is_none() {
            channels.extend([Channel::Xposition, Channel::Yposition, Channel::Zposition]);
        }
        channels.extend(rot.iter().copied());
        let idx = joints.len();
        let n = channels.len();
        joints.push(BvhJoint {
            name: j.name().to_string(),
            parent,
            offset: clip.skeleton.offsets[j.index()] * CM,
            channels,
            channel_start: *channel_count,
            end_site: false,
        });
        *channel_count += n;
        order.push(j);
        let kids: Vec<Joint> = Joint::ALL
            .into_iter()
            .filter(|c| c.parent() == Some(j))
            .collect();
        if kids.is_empty() {
            // End Site a short way beyond the leaf, along its bone.
            let dir = clip.skeleton.offsets[j.index()]
                .try_normalize(1e-9)
                .unwrap_or(Vector3::y());
            joints.push(BvhJoint {
                name: format!("{}_End", j.name()),
                parent: Some(idx),
                offset: dir * 0.1 * CM,
                channels: Vec::new(),
                channel_start: *channel_count,
                end_site: true,
            });
        }
        for c in kids {
            add(c, Some(idx), clip, joints, order, channel_count, rot);
        }
    }
    add(
        Joint::Pelvis,
        None,
        clip,
        &mut joints,
        &mut order,
        &mut channel_count,
        &rot,
    );
    let mut values = Vec::with_capacity(clip.poses.len() * channel_count);
    for pose in &clip.poses {
        for j in &order {
            if *j == Joint::Pelvis {
                values.extend((pose.root * CM).iter());
            }
            // R = Rz(yaw) Ry(pitch) Rx(roll), matching the channel order Z, Y, X.
            let (roll, pitch, yaw) = pose.rotations[j.index()].euler_angles();
            values.extend([yaw.to_degrees(), pitch.to_degrees(), roll.to_degrees()]);
        }
    }
    Bvh {
        joints,
        frame_time: 1.0 / clip.fps,
        channel_count,
        values,
    }
}

/// Parses BVH text and retargets it; errors name `file` (and the line, for parse errors).
pub fn import_bvh_text(text: &str, file: &str) -> Result<(Clip, RetargetReport), ImportError> {
    let bvh = Bvh::parse(text).map_err(|error| ImportError::Parse {
        file: file.to_string(),
        error,
    })?;
    let stem = std::path::Path::new(file)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| file.to_string());
    retarget(&bvh, &stem).map_err(|error| ImportError::Retarget {
        file: file.to_string(),
        error,
    })
}

/// Reads a BVH file from disk and retargets it.
pub fn read_bvh_file(path: &std::path::Path) -> Result<(Clip, RetargetReport), ImportError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|error| ImportError::Io {
        file: file.clone(),
        error,
    })?;
    import_bvh_text(&text, &file)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testdata;

    fn synthetic_clip() -> Clip {
        let sk = Skeleton::standard();
        let poses = (0..40)
            .map(|i| {
                let t = i as f64 / 30.0;
                let mut p = Pose::rest();
                p.root = Vector3::new(0.3 * t, 0.95 + 0.02 * (6.0 * t).sin(), 1.2 * t);
                p.rotations[0] = UnitQuaternion::from_euler_angles(0.05, 0.4 * t, 0.0);
                p.rotations[Joint::ShoulderL.index()] =
                    UnitQuaternion::from_euler_angles(0.2, 0.3, -1.2 + 0.3 * t);
                p.rotations[Joint::ElbowL.index()] =
                    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -0.8);
                p.rotations[Joint::KneeR.index()] =
                    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.6 * t);
                p
            })
            .collect();
        Clip {
            name: "synthetic".into(),
            label: Label::new("test", None),
            fps: 30.0,
            skeleton: sk,
            poses,
        }
    }

    #[test]
    fn canonical_export_reimports_unchanged() {
        let clip = synthetic_clip();
        let text = clip_to_bvh(&clip).to_bvh_string();
        let (back, report) = import_bvh_text(&text, "synthetic.bvh").unwrap();
        assert_eq!(report.family, Family::Canonical);
        assert_eq!(report.units, Units::Centimetres);
        let (a, b) = (clip.positions(), back.positions());
        for (x, y) in a.iter().zip(&b) {
            assert!(x.mean_distance(y) < 1e-6);
        }
        for (p, q) in clip.poses.iter().zip(&back.poses) {
            for j in Joint::ALL {
                assert!(p.rotations[j.index()].angle_to(&q.rotations[j.index()]) < 1e-6);
            }
        }
    }

    /// Renames the canonical export's joints to another family's names with a different rest
    /// layout; the refit must reproduce the joint positions.
    #[test]
    fn renamed_skeleton_in_another_family_is_refit() {
        let clip = synthetic_clip();
        let mut bvh = clip_to_bvh(&clip);
        let names = [
            ("pelvis", "mixamorig:Hips"),
            ("neck", "mixamorig:Neck"),
            ("head", "mixamorig:Head"),
            ("shoulder_l", "mixamorig:LeftArm"),
            ("elbow_l", "mixamorig:LeftForeArm"),
            ("wrist_l", "mixamorig:LeftHand"),
            ("shoulder_r", "mixamorig:RightArm"),
            ("elbow_r", "mixamorig:RightForeArm"),
            ("wrist_r", "mixamorig:RightHand"),
            ("hip_l", "mixamorig:LeftUpLeg"),
            ("knee_l", "mixamorig:LeftLeg"),
            ("ankle_l", "mixamorig:LeftFoot"),
            ("hip_r", "mixamorig:RightUpLeg"),
            ("knee_r", "mixamorig:RightLeg"),
            ("ankle_r", "mixamorig:RightFoot"),
        ];
        for j in &mut bvh.joints {
            if let Some((_, n)) = names.iter().find(|(c, _)| *c == j.name) {
                j.name = n.to_string();
            }
        }
        let (back, report) = retarget(&bvh, "x").unwrap();
        assert_eq!(report.family, Family::Mixamo);
        assert!(report.residual_mean_m < 1e-6, "{report}");
        // Same motion, same canonical rotations (the source rest is the canonical rest here).
        for (p, q) in clip.poses.iter().zip(&back.poses).skip(1) {
            assert!(p.rotations[0].angle_to(&q.rotations[0]) < 1e-6);
            let (a, b) = (Joint::ElbowL.index(), Joint::KneeR.index());
            assert!(p.rotations[a].angle_to(&q.rotations[a]) < 1e-6);
            assert!(p.rotations[b].angle_to(&q.rotations[b]) < 1e-6);
        }
    }

    #[test]
    fn unknown_skeleton_lists_unmapped_joints() {
        let mut bvh = clip_to_bvh(&synthetic_clip());
        for j in &mut bvh.joints {
            j.name = format!("bone{}", j.channel_start);
        }
        let e = retarget(&bvh, "x").unwrap_err();
        let text = e.to_string();
        assert!(text.contains("could not map"), "{text}");
        assert!(text.contains("pelvis") && text.contains("knee_l"), "{text}");
    }

    /// A real capture, retargeted, exported and read back, is unchanged.
    #[test]
    fn real_clip_exported_and_reimported_is_unchanged() {
        let Some(dir) = testdata::motion_dir() else {
            return;
        };
        for f in [
            "cmu/02_05.bvh",
            "bandai-namco-1/dataset-1_kick_normal_001.bvh",
        ] {
            let (clip, _) = read_bvh_file(&dir.join(f)).unwrap();
            let text = clip_to_bvh(&clip).to_bvh_string();
            let (back, report) = import_bvh_text(&text, "x.bvh").unwrap();
            assert_eq!(report.family, Family::Canonical);
            assert_eq!(back.fps, clip.fps);
            let worst = clip
                .positions()
                .iter()
                .zip(back.positions())
                .map(|(a, b)| a.mean_distance(&b))
                .fold(0.0, f64::max);
            assert!(worst < 1e-6, "{f}: {worst}");
        }
    }

    #[test]
    fn name_normalisation() {
        assert_eq!(normalise_name("mixamorig:LeftForeArm"), "leftforearm");
        assert_eq!(normalise_name("mixamorig1_LeftArm"), "leftarm");
        assert_eq!(normalise_name("Bip01 L Thigh"), "bip01lthigh");
        assert_eq!(normalise_name("UpperLeg_L"), "upperlegl");
    }

    #[test]
    fn every_real_file_retargets_with_small_residual() {
        let Some(files) = testdata::all_bvh_files() else {
            return;
        };
        let mut worst: f64 = 0.0;
        let mut total = 0.0;
        for f in &files {
            let (clip, report) = read_bvh_file(f).unwrap_or_else(|e| panic!("{e}"));
            assert!(!report.swapped_sides, "{}: {report}", f.display());
            assert!(clip
                .poses
                .iter()
                .all(|p| p.root.iter().all(|v| v.is_finite())));
            let name = f.file_name().unwrap().to_string_lossy();
            let family = if name.starts_with("dataset-1") {
                Family::BandaiNamco
            } else {
                Family::MotionBuilder
            };
            assert_eq!(report.family, family, "{}", f.display());
            // Height of the head above the lowest ankle in the first frame: an adult.
            let h = clip
                .positions()
                .iter()
                .map(|p| p.get(Joint::Head).y - p.get(Joint::AnkleL).y.min(p.get(Joint::AnkleR).y))
                .fold(0.0, f64::max);
            let p = clip.skeleton.forward(&clip.poses[0]);
            eprintln!("{name}: {report}, tallest {h:.2} m");
            assert!((1.1..2.0).contains(&h), "{}: head height {h}", f.display());
            // The body faces +Z in its own frame: left is +X in the pelvis frame.
            let left =
                clip.poses[0].rotations[0].inverse() * (p.get(Joint::HipL) - p.get(Joint::HipR));
            assert!(left.x > 0.0);
            assert!(report.residual_mean_m < 0.02, "{}: {report}", f.display());
            worst = worst.max(report.residual_mean_m);
            total += report.residual_mean_m;
        }
        let mean = total / files.len() as f64;
        eprintln!(
            "retarget residual over {} files: mean {:.3} cm, worst {:.3} cm",
            files.len(),
            mean * 100.0,
            worst * 100.0
        );
        assert!(mean < 0.01, "mean residual {mean}");
    }
}

#[cfg(test)]
mod family_tests {
    //! Synthetic skeletons in each naming family's layout (names, extra joints such as collars,
    //! spine links and twist bones, a rest pose that is not a T-pose), driven by seeded rotations:
    //! each must be recognised, mapped, and reproduced closely.
    use super::*;
    use crate::testdata;
    use rand::{Rng, SeedableRng};

    /// (name, parent, offset in cm, is a spine/torso link)
    type Layout = Vec<(&'static str, Option<&'static str>, [f64; 3], u8)>;
    const LIMB: u8 = 0;
    const SPINE: u8 = 1;
    const KNEE: u8 = 2;

    fn build(layout: &Layout, frames: usize, seed: u64) -> Bvh {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut joints: Vec<BvhJoint> = Vec::new();
        let mut channel_count = 0;
        for (name, parent, off, _) in layout {
            let parent_idx = parent.map(|p| {
                joints
                    .iter()
                    .position(|j| j.name == p)
                    .expect("parent listed first")
            });
            let channels = if parent_idx.is_none() {
                vec![
                    Channel::Xposition,
                    Channel::Yposition,
                    Channel::Zposition,
                    Channel::Zrotation,
                    Channel::Xrotation,
                    Channel::Yrotation,
                ]
            } else {
                vec![Channel::Zrotation, Channel::Xrotation, Channel::Yrotation]
            };
            let n = channels.len();
            joints.push(BvhJoint {
                name: name.to_string(),
                parent: parent_idx,
                offset: Vector3::from(*off),
                channels,
                channel_start: channel_count,
                end_site: false,
            });
            channel_count += n;
        }
        let mut values = Vec::new();
        let phases: Vec<[f64; 3]> = layout
            .iter()
            .map(|_| {
                [
                    rng.gen_range(0.0..6.3),
                    rng.gen_range(0.0..6.3),
                    rng.gen_range(0.0..6.3),
                ]
            })
            .collect();
        for f in 0..frames {
            let t = f as f64 / 30.0;
            for (k, (name, parent, _, role)) in layout.iter().enumerate() {
                let amp = if parent.is_none() {
                    15.0
                } else if *role == SPINE {
                    5.0
                } else if name.to_ascii_lowercase().contains("twist") {
                    0.0
                } else {
                    35.0
                };
                if parent.is_none() {
                    values.extend([10.0 * t, 95.0 + 2.0 * (3.0 * t).sin(), 40.0 * t]);
                }
                if *role == KNEE {
                    // Channels Z, X, Y: knees flex about X only, and only forward.
                    values.extend([0.0, 35.0 + 30.0 * (2.0 * t + phases[k][0]).sin(), 0.0]);
                    continue;
                }
                for ph in phases[k] {
                    values.push(amp * (2.0 * t + ph).sin());
                }
            }
        }
        Bvh {
            joints,
            frame_time: 1.0 / 30.0,
            channel_count,
            values,
        }
    }

    /// A generic humanoid in cm, Y up, facing +Z: spine links, collars, arms out along ±X.
    fn humanoid(names: &[(&'static str, &'static str)]) -> Layout {
        let n = |k: &str| {
            names
                .iter()
                .find(|(a, _)| *a == k)
                .map(|(_, b)| *b)
                .unwrap_or_else(|| panic!("{k}"))
        };
        let mut l = vec![(n("hips"), None, [0.0, 0.0, 0.0], SPINE)];
        let mut spine_parent = n("hips");
        for s in ["spine1", "spine2", "spine3"] {
            if let Some((_, name)) = names.iter().find(|(a, _)| *a == s) {
                l.push((*name, Some(spine_parent), [0.0, 12.0, 0.0], SPINE));
                spine_parent = name;
            }
        }
        l.push((n("neck"), Some(spine_parent), [0.0, 14.0, 0.0], SPINE));
        l.push((n("head"), Some(n("neck")), [0.0, 10.0, 0.0], SPINE));
        for (side, sx) in [("l", 1.0), ("r", -1.0)] {
            let k = |p: &str| n(&format!("{p}_{side}"));
            let collar_parent = spine_parent;
            l.push((
                k("collar"),
                Some(collar_parent),
                [sx * 3.0, 12.0, 0.0],
                SPINE,
            ));
            l.push((
                k("shoulder"),
                Some(k("collar")),
                [sx * 15.0, 0.0, 0.0],
                LIMB,
            ));
            let mut elbow_parent = k("shoulder");
            if let Some((_, tw)) = names
                .iter()
                .find(|(a, _)| *a == format!("shoulder_twist_{side}"))
            {
                l.push((*tw, Some(elbow_parent), [sx * 14.0, 0.0, 0.0], LIMB));
                elbow_parent = tw;
            }
            let upper = if elbow_parent == k("shoulder") {
                28.0
            } else {
                14.0
            };
            l.push((k("elbow"), Some(elbow_parent), [sx * upper, 0.0, 0.0], LIMB));
            l.push((k("wrist"), Some(k("elbow")), [sx * 25.0, 0.0, 0.0], LIMB));
            let mut hip_parent = n("hips");
            if let Some((_, hj)) = names.iter().find(|(a, _)| *a == format!("hipjoint_{side}")) {
                // Pelvis-side links (CMU hip joints, Daz pelvis) barely move in capture.
                l.push((*hj, Some(hip_parent), [0.0, 0.0, 0.0], SPINE));
                hip_parent = hj;
            }
            l.push((k("hip"), Some(hip_parent), [sx * 9.0, -6.0, 0.0], LIMB));
            l.push((k("knee"), Some(k("hip")), [0.0, -42.0, 0.0], KNEE));
            l.push((k("ankle"), Some(k("knee")), [0.0, -40.0, 0.0], LIMB));
            l.push((k("toe"), Some(k("ankle")), [0.0, -6.0, 12.0], LIMB));
        }
        l
    }

    fn check(family: Family, names: &[(&'static str, &'static str)]) {
        let layout = humanoid(names);
        let bvh = build(&layout, 90, 9);
        // Through text, as a user's file would arrive.
        let text = bvh.to_bvh_string();
        let (clip, report) =
            import_bvh_text(&text, "synthetic.bvh").unwrap_or_else(|e| panic!("{family:?}: {e}"));
        assert_eq!(report.family, family, "{report}");
        assert_eq!(report.units, Units::Centimetres);
        assert!(!report.swapped_sides, "{family:?}: {report}");
        assert!(report.residual_mean_m < 0.02, "{family:?}: {report}");
        assert_eq!(clip.poses.len(), 90);
    }

    #[test]
    fn every_naming_family_is_recognised_and_mapped() {
        let mb = |p: &'static str| -> Vec<(&'static str, &'static str)> {
            let pre =
                |s: &'static str| -> &'static str { Box::leak(format!("{p}{s}").into_boxed_str()) };
            vec![
                ("hips", pre("Hips")),
                ("spine1", pre("Spine")),
                ("spine2", pre("Spine1")),
                ("spine3", pre("Spine2")),
                ("neck", pre("Neck")),
                ("head", pre("Head")),
                ("collar_l", pre("LeftShoulder")),
                ("shoulder_l", pre("LeftArm")),
                ("elbow_l", pre("LeftForeArm")),
                ("wrist_l", pre("LeftHand")),
                ("collar_r", pre("RightShoulder")),
                ("shoulder_r", pre("RightArm")),
                ("elbow_r", pre("RightForeArm")),
                ("wrist_r", pre("RightHand")),
                ("hip_l", pre("LeftUpLeg")),
                ("knee_l", pre("LeftLeg")),
                ("ankle_l", pre("LeftFoot")),
                ("toe_l", pre("LeftToe")),
                ("hip_r", pre("RightUpLeg")),
                ("knee_r", pre("RightLeg")),
                ("ankle_r", pre("RightFoot")),
                ("toe_r", pre("RightToe")),
            ]
        };
        check(Family::Mixamo, &mb("mixamorig:"));
        check(Family::Lafan1, &mb(""));
        check(
            Family::Max3ds,
            &[
                ("hips", "Hips"),
                ("spine1", "Chest"),
                ("spine2", "Chest2"),
                ("neck", "Neck"),
                ("head", "Head"),
                ("collar_l", "LeftCollar"),
                ("shoulder_l", "LeftShoulder"),
                ("elbow_l", "LeftElbow"),
                ("wrist_l", "LeftWrist"),
                ("collar_r", "RightCollar"),
                ("shoulder_r", "RightShoulder"),
                ("elbow_r", "RightElbow"),
                ("wrist_r", "RightWrist"),
                ("hip_l", "LeftHip"),
                ("knee_l", "LeftKnee"),
                ("ankle_l", "LeftAnkle"),
                ("toe_l", "LeftToe"),
                ("hip_r", "RightHip"),
                ("knee_r", "RightKnee"),
                ("ankle_r", "RightAnkle"),
                ("toe_r", "RightToe"),
            ],
        );
        check(
            Family::Daz,
            &[
                ("hips", "hip"),
                ("hipjoint_l", "pelvis"),
                ("spine1", "abdomenLower"),
                ("spine2", "abdomenUpper"),
                ("spine3", "chestUpper"),
                ("neck", "neckLower"),
                ("head", "head"),
                ("collar_l", "lCollar"),
                ("shoulder_l", "lShldrBend"),
                ("shoulder_twist_l", "lShldrTwist"),
                ("elbow_l", "lForearmBend"),
                ("wrist_l", "lHand"),
                ("collar_r", "rCollar"),
                ("shoulder_r", "rShldrBend"),
                ("shoulder_twist_r", "rShldrTwist"),
                ("elbow_r", "rForearmBend"),
                ("wrist_r", "rHand"),
                ("hip_l", "lThighBend"),
                ("knee_l", "lShin"),
                ("ankle_l", "lFoot"),
                ("toe_l", "lToe"),
                ("hip_r", "rThighBend"),
                ("knee_r", "rShin"),
                ("ankle_r", "rFoot"),
                ("toe_r", "rToe"),
            ],
        );
        check(
            Family::CmuAsf,
            &[
                ("hips", "root"),
                ("spine1", "lowerback"),
                ("spine2", "upperback"),
                ("spine3", "thorax"),
                ("neck", "lowerneck"),
                ("head", "head"),
                ("collar_l", "lclavicle"),
                ("shoulder_l", "lhumerus"),
                ("elbow_l", "lradius"),
                ("wrist_l", "lwrist"),
                ("collar_r", "rclavicle"),
                ("shoulder_r", "rhumerus"),
                ("elbow_r", "rradius"),
                ("wrist_r", "rwrist"),
                ("hipjoint_l", "lhipjoint"),
                ("hip_l", "lfemur"),
                ("knee_l", "ltibia"),
                ("ankle_l", "lfoot"),
                ("toe_l", "ltoes"),
                ("hipjoint_r", "rhipjoint"),
                ("hip_r", "rfemur"),
                ("knee_r", "rtibia"),
                ("ankle_r", "rfoot"),
                ("toe_r", "rtoes"),
            ],
        );
        check(
            Family::Unreal,
            &[
                ("hips", "pelvis"),
                ("spine1", "spine_01"),
                ("spine2", "spine_02"),
                ("spine3", "spine_03"),
                ("neck", "neck_01"),
                ("head", "head"),
                ("collar_l", "clavicle_l"),
                ("shoulder_l", "upperarm_l"),
                ("elbow_l", "lowerarm_l"),
                ("wrist_l", "hand_l"),
                ("collar_r", "clavicle_r"),
                ("shoulder_r", "upperarm_r"),
                ("elbow_r", "lowerarm_r"),
                ("wrist_r", "hand_r"),
                ("hip_l", "thigh_l"),
                ("knee_l", "calf_l"),
                ("ankle_l", "foot_l"),
                ("toe_l", "ball_l"),
                ("hip_r", "thigh_r"),
                ("knee_r", "calf_r"),
                ("ankle_r", "foot_r"),
                ("toe_r", "ball_r"),
            ],
        );
        check(
            Family::Smpl,
            &[
                ("hips", "Pelvis"),
                ("spine1", "Spine1"),
                ("spine2", "Spine2"),
                ("spine3", "Spine3"),
                ("neck", "Neck"),
                ("head", "Head"),
                ("collar_l", "L_Collar"),
                ("shoulder_l", "L_Shoulder"),
                ("elbow_l", "L_Elbow"),
                ("wrist_l", "L_Wrist"),
                ("collar_r", "R_Collar"),
                ("shoulder_r", "R_Shoulder"),
                ("elbow_r", "R_Elbow"),
                ("wrist_r", "R_Wrist"),
                ("hip_l", "L_Hip"),
                ("knee_l", "L_Knee"),
                ("ankle_l", "L_Ankle"),
                ("toe_l", "L_Foot"),
                ("hip_r", "R_Hip"),
                ("knee_r", "R_Knee"),
                ("ankle_r", "R_Ankle"),
                ("toe_r", "R_Foot"),
            ],
        );
    }

    /// The cgspeed MotionBuilder-friendly names of the CMU skeleton (no `Spine2`, `LeftToeBase`),
    /// each with `prefix` before it.
    fn cmu_names(prefix: &str) -> Vec<(&'static str, &'static str)> {
        [
            ("hips", "Hips"),
            ("spine1", "Spine"),
            ("spine2", "Spine1"),
            ("neck", "Neck"),
            ("head", "Head"),
            ("collar_l", "LeftShoulder"),
            ("shoulder_l", "LeftArm"),
            ("elbow_l", "LeftForeArm"),
            ("wrist_l", "LeftHand"),
            ("collar_r", "RightShoulder"),
            ("shoulder_r", "RightArm"),
            ("elbow_r", "RightForeArm"),
            ("wrist_r", "RightHand"),
            ("hip_l", "LeftUpLeg"),
            ("knee_l", "LeftLeg"),
            ("ankle_l", "LeftFoot"),
            ("toe_l", "LeftToeBase"),
            ("hip_r", "RightUpLeg"),
            ("knee_r", "RightLeg"),
            ("ankle_r", "RightFoot"),
            ("toe_r", "RightToeBase"),
        ]
        .iter()
        .map(|&(k, v)| {
            let name: &'static str = Box::leak(format!("{prefix}{v}").into_boxed_str());
            (k, name)
        })
        .collect()
    }

    #[test]
    fn unknown_prefixes_map_by_keywords() {
        let names = cmu_names("Character1_");
        check(Family::Keywords, &names);
        // Blender-style side suffixes.
        check(
            Family::Keywords,
            &[
                ("hips", "pelvis.001"),
                ("spine1", "spine"),
                ("spine2", "chest"),
                ("neck", "neck"),
                ("head", "head"),
                ("collar_l", "clavicle.L"),
                ("shoulder_l", "upper_arm.L"),
                ("elbow_l", "forearm.L"),
                ("wrist_l", "hand.L"),
                ("collar_r", "clavicle.R"),
                ("shoulder_r", "upper_arm.R"),
                ("elbow_r", "forearm.R"),
                ("wrist_r", "hand.R"),
                ("hip_l", "thigh.L"),
                ("knee_l", "shin.L"),
                ("ankle_l", "foot.L"),
                ("toe_l", "toe.L"),
                ("hip_r", "thigh.R"),
                ("knee_r", "shin.R"),
                ("ankle_r", "foot.R"),
                ("toe_r", "toe.R"),
            ],
        );
    }

    fn transform(bvh: &Bvh, world: UnitQuaternion<f64>, scale: f64) -> Bvh {
        // A new root joint that turns and scales the whole capture.
        let mut out = bvh.clone();
        for j in &mut out.joints {
            j.offset *= scale;
        }
        let root = &out.joints[0];
        let pos: Vec<usize> = root
            .channels
            .iter()
            .enumerate()
            .filter(|(_, c)| c.axis().1)
            .map(|(i, _)| i)
            .collect();
        let rots: Vec<(usize, Channel)> = root
            .channels
            .iter()
            .enumerate()
            .filter(|(_, c)| !c.axis().1)
            .map(|(i, c)| (i, *c))
            .collect();
        let start = root.channel_start;
        for f in 0..out.frame_count() {
            let frame: Vec<f64> = bvh.frame(f).to_vec();
            let (t, r) = bvh.local_transform(0, &frame);
            let t2 = world * (t * scale);
            let r2 = world * r;
            let base = f * out.channel_count + start;
            for (k, &i) in pos.iter().enumerate() {
                out.values[base + i] = t2[k];
            }
            // Re-express the rotation in the root's channel order (Z, Y, X for the CMU files).
            assert_eq!(
                rots.iter().map(|x| x.1).collect::<Vec<_>>(),
                vec![Channel::Zrotation, Channel::Yrotation, Channel::Xrotation]
            );
            let (roll, pitch, yaw) = r2.euler_angles();
            out.values[base + rots[0].0] = yaw.to_degrees();
            out.values[base + rots[1].0] = pitch.to_degrees();
            out.values[base + rots[2].0] = roll.to_degrees();
            for j in out.joints.iter().skip(1) {
                for (k, c) in j.channels.iter().enumerate() {
                    if c.axis().1 {
                        out.values[f * out.channel_count + j.channel_start + k] *= scale;
                    }
                }
            }
        }
        out
    }

    /// A Z-up capture in inches, and a capture whose left and right names are swapped, give the
    /// same canonical motion as the original.
    #[test]
    fn z_up_inches_and_swapped_sides_give_the_same_motion() {
        let Some(dir) = testdata::motion_dir() else {
            return;
        };
        let text = std::fs::read_to_string(dir.join("cmu/02_01.bvh")).unwrap();
        let bvh = Bvh::parse(&text).unwrap();
        let (base, _) = retarget(&bvh, "02_01").unwrap();
        let to_inches = Units::AsfUnits.metres() / Units::Inches.metres();
        let z_up = transform(
            &bvh,
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            to_inches,
        );
        let (turned, report) = retarget(&z_up, "02_01").unwrap();
        assert_eq!(report.units, Units::Inches);
        let worst = base
            .positions()
            .iter()
            .zip(turned.positions())
            .map(|(a, b)| a.mean_distance(&b))
            .fold(0.0, f64::max);
        assert!(worst < 1e-6, "{worst}");
        let mut swapped = bvh.clone();
        for j in &mut swapped.joints {
            j.name = if j.name.contains("Left") {
                j.name.replace("Left", "Right")
            } else {
                j.name.replace("Right", "Left")
            };
            j.name = if j.name.starts_with('L') && j.name.ends_with("HipJoint") {
                j.name.replacen('L', "R", 1)
            } else if j.name.starts_with('R') && j.name.ends_with("HipJoint") {
                j.name.replacen('R', "L", 1)
            } else {
                j.name.clone()
            };
        }
        let (back, report) = retarget(&swapped, "02_01").unwrap();
        assert!(report.swapped_sides);
        let worst = base
            .positions()
            .iter()
            .zip(back.positions())
            .map(|(a, b)| a.mean_distance(&b))
            .fold(0.0, f64::max);
        assert!(worst < 1e-9, "{worst}");
    }

    /// A CMU skeleton starts its neck chain where the collar bones start, under the shoulders
    /// (`Neck`, then `Neck1` above them): the canonical neck is the joint at the base of the
    /// neck, over the shoulder line. A neck already over the shoulders is kept.
    #[test]
    fn the_neck_is_the_joint_over_the_shoulders_where_the_first_neck_joint_is_under_them() {
        let names = cmu_names("");
        // The shoulders sit 12 cm over the last spine joint; the neck at `neck` cm over it,
        // `Neck1` 5 cm over the neck, the head 8 cm over `Neck1`.
        let with_neck_at = |neck: f64| {
            let mut layout = humanoid(&names);
            let at = |l: &Layout, n: &str| l.iter().position(|j| j.0 == n).unwrap();
            let k = at(&layout, "Neck");
            layout[k].2 = [0.0, neck, 0.0];
            layout.insert(k + 1, ("Neck1", Some("Neck"), [0.0, 5.0, 0.0], SPINE));
            let h = at(&layout, "Head");
            layout[h].1 = Some("Neck1");
            layout[h].2 = [0.0, 8.0, 0.0];
            let bvh = build(&layout, 90, 9);
            let mapping = detect(&bvh).unwrap();
            let neck = &bvh.joints[mapping.joints[Joint::Neck.index()]].name;
            let (clip, report) = retarget(&bvh, "synthetic").unwrap();
            assert!(report.residual_mean_m < 0.02, "{report}");
            let shoulder = clip.skeleton.offsets[Joint::ShoulderL.index()];
            (neck.clone(), shoulder.y)
        };
        // CMU's layout: the neck 3 cm under the shoulders, `Neck1` 2 cm over them.
        let (neck, shoulder_y) = with_neck_at(9.0);
        assert_eq!(neck, "Neck1");
        assert!((-0.03..-0.01).contains(&shoulder_y), "{shoulder_y}");
        // The neck 1 cm over the shoulders already: kept.
        let (neck, shoulder_y) = with_neck_at(13.0);
        assert_eq!(neck, "Neck");
        assert!((-0.02..0.0).contains(&shoulder_y), "{shoulder_y}");
    }
}

#[cfg(test)]
mod properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// Random canonical poses survive the BVH export (Euler angles, centimetres) and re-import.
        #[test]
        fn canonical_bvh_round_trip(angles in prop::collection::vec(-3.1f64..3.1, 15 * 3 * 4), root in prop::collection::vec(-5.0f64..5.0, 3 * 4)) {
            let poses: Vec<Pose> = (0..4)
                .map(|f| {
                    let mut p = Pose::rest();
                    p.root = Vector3::new(root[f * 3], root[f * 3 + 1], root[f * 3 + 2]);
                    for j in 0..JOINT_COUNT {
                        let a = &angles[(f * JOINT_COUNT + j) * 3..(f * JOINT_COUNT + j) * 3 + 3];
                        p.rotations[j] = UnitQuaternion::from_euler_angles(a[0], a[1], a[2]);
                    }
                    p
                })
                .collect();
            let clip = Clip { name: "p".into(), label: Label::default(), fps: 30.0, skeleton: Skeleton::standard(), poses };
            let text = clip_to_bvh(&clip).to_bvh_string();
            let (back, report) = import_bvh_text(&text, "p.bvh").map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert_eq!(report.family, Family::Canonical);
            for (a, b) in clip.poses.iter().zip(&back.poses) {
                prop_assert!((a.root - b.root).norm() < 1e-9);
                for j in 0..JOINT_COUNT {
                    prop_assert!(a.rotations[j].angle_to(&b.rotations[j]) < 1e-6);
                }
            }
        }
    }
}
