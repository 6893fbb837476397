//! In-betweening from the motion library: continuous 3D motion through key poses.
//!
//! Follows the design's motion generation (ARCHITECTURE.md, "Motion generation"; JP4812063):
//! 1. every library frame and every key pose is described in the body's own facing frame
//!    (joint positions relative to the pelvis with the heading removed, scaled by body size, plus the
//!    pelvis height) and projected into the principal subspace of those descriptors (PCA), so keys
//!    given as bare joint positions and library poses meet in one eigenspace whatever skeleton or
//!    rotation convention they came from;
//! 2. for each gap between two keys the library window (a stored segment, or a run of consecutive
//!    segments of one clip) whose curve passes nearest to the two keys in order is chosen, scoring
//!    both end poses, the root displacement and turn between the keys (in the start key's facing
//!    frame), the velocity at the start (matching the motion so far, as motion matching does:
//!    Clavet 2016, "Motion Matching and The Road to Next-Gen Animation"), and the time warp;
//! 3. the window is uniformly time-warped to the requested number of frames, retargeted onto the
//!    keys' skeleton, turned and moved to the start key, and blended: a cubic Hermite offset per
//!    joint (in the rotation's tangent space, `out = exp(o(t))·window(t)`) and on the root equals the
//!    key-minus-window difference at both keys, so the result passes through every key exactly, and
//!    its start slope continues the previous frames' velocity, so positions and velocities are
//!    continuous across joins (cf. the offset blending of Kovar & Gleicher 2002 and the
//!    inertialisation of Bollo 2016);
//! 4. foot contacts are detected on the library window (ankle near its clip's floor and slow) and
//!    the output's ankles are pinned there by two-bone IK with short blends at the span ends
//!    (Kovar, Schreiner & Gleicher 2002, "Footskate cleanup");
//! 5. when no window is near enough (the mean per-joint distance at the keys above a threshold) the
//!    gap falls back on Interp (`baselines::interp`), and the result says so per gap.

use crate::baselines::{interp, lerp_pose};
use crate::body::{Joint, JointPositions, Pose, Skeleton, JOINT_COUNT};
use crate::eigenspace::{Eigenspace, KChoice};
use crate::ik::{self, place_foot, solve, Leg};
use crate::library::Library;
use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// The rate every library clip is resampled to in the search index.
pub const INDEX_FPS: f64 = 30.0;
/// Largest accepted span from the first key to the last, in frames.
pub const MAX_FRAMES: u64 = 200_000;
/// Largest accepted number of keys.
pub const MAX_KEYS: usize = 20_000;
/// Largest accepted absolute coordinate of a key joint, in metres.
pub const MAX_COORDINATE: f64 = 1.0e4;

/// Descriptor length: 14 non-root joints × 3 + pelvis height.
const DESC: usize = 3 * (JOINT_COUNT - 1) + 1;

// ---------------------------------------------------------------------------------------------
// The JSON contract.

/// One key of the contract's keys JSON.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeyJson {
    pub frame: u64,
    pub joints: JointPositions,
}

/// The contract's keys JSON: `{"fps": 30, "keys": [{"frame": 0, "joints": {…15…}}, …]}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeysJson {
    pub fps: f64,
    pub keys: Vec<KeyJson>,
}

/// One frame of the in-between JSON.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameJson {
    pub joints: JointPositions,
}

/// The contract's in-between JSON, one frame per frame from the first key to the last inclusive,
/// plus how each gap was made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InbetweenJson {
    pub fps: f64,
    /// Frame number of the first entry (the first key's frame).
    pub first_frame: u64,
    pub frames: Vec<FrameJson>,
    pub gaps: Vec<GapReport>,
}

/// How one gap between consecutive keys was filled.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// From a library window.
    Library,
    /// Nothing in the library was near enough: Interp (LERP root, SLERP rotations).
    InterpFallback,
    /// Held still (a timeline's frames before a character's first key).
    Hold,
}

/// The library window a gap was made from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SourceWindow {
    pub clip: String,
    /// Start and end, in frames of the clip resampled to [`INDEX_FPS`].
    pub start: usize,
    pub end: usize,
    /// The library segments the window runs through, in order (one segment, or a chain of
    /// consecutive ones); empty when the index was built without a segmented library.
    #[serde(default)]
    pub segments: Vec<usize>,
}

/// The report of one gap.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GapReport {
    /// Frames of the two keys (absolute).
    pub from_frame: u64,
    pub to_frame: u64,
    pub method: Method,
    /// Mean per-joint distance between the keys and the best window's end poses, in metres
    /// (after scaling to the keys' body), or `null` when the library had no window at all.
    pub distance_m: Option<f64>,
    /// The best window (the one the blend starts from and whose twist the end key takes).
    pub source: Option<SourceWindow>,
    /// How many near windows were averaged (0 for a fallback).
    pub windows_blended: usize,
}

/// Output format of [`inbetween_json`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputFormat {
    Json,
    Bvh,
}

/// What was wrong with a request.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InbetweenError {
    #[error("keys JSON: {0}")]
    Json(String),
    #[error("fps must be a number from 1 to 240, got {0}")]
    Fps(f64),
    #[error("no keys: at least one key pose is needed")]
    NoKeys,
    #[error("{0} keys is more than the {MAX_KEYS} allowed")]
    TooManyKeys(usize),
    #[error("key {index}: frame {frame} comes after frame {previous}; keys must be in increasing frame order")]
    Unordered {
        index: usize,
        frame: u64,
        previous: u64,
    },
    #[error("key {index}: frame {frame} is given twice")]
    Duplicate { index: usize, frame: u64 },
    #[error("the keys span {0} frames, more than the {MAX_FRAMES} allowed")]
    TooLong(u64),
    #[error("key {index}: joint `{joint}` has a non-finite or absurd coordinate (|v| > {MAX_COORDINATE} m)")]
    Coordinate { index: usize, joint: &'static str },
    #[error("key {index}: {source}")]
    Pose {
        index: usize,
        #[source]
        source: ik::IkError,
    },
    #[error("keys: {0}")]
    Skeleton(ik::IkError),
    #[error("context frame {index}: joint `{joint}` has a non-finite coordinate")]
    Context { index: usize, joint: &'static str },
}

/// A validated key.
#[derive(Clone, Debug, PartialEq)]
pub struct Key {
    pub frame: u64,
    pub joints: JointPositions,
}

/// A validated in-betweening request: keys in increasing frame order at a sane rate.
#[derive(Clone, Debug, PartialEq)]
pub struct Keys {
    fps: f64,
    keys: Vec<Key>,
}

impl Keys {
    /// Checks the contract's rules: fps in 1–240, at least one key, strictly increasing frames,
    /// finite coordinates of sane size, a span of at most [`MAX_FRAMES`].
    pub fn new(fps: f64, keys: Vec<Key>) -> Result<Keys, InbetweenError> {
        if !fps.is_finite() || !(1.0..=240.0).contains(&fps) {
            return Err(InbetweenError::Fps(fps));
        }
        if keys.is_empty() {
            return Err(InbetweenError::NoKeys);
        }
        if keys.len() > MAX_KEYS {
            return Err(InbetweenError::TooManyKeys(keys.len()));
        }
        for (index, k) in keys.iter().enumerate() {
            for j in Joint::ALL {
                let p = k.joints.get(j);
                if !p.iter().all(|v| v.is_finite() && v.abs() <= MAX_COORDINATE) {
                    return Err(InbetweenError::Coordinate {
                        index,
                        joint: j.name(),
                    });
                }
            }
            if index > 0 {
                let previous = keys[index - 1].frame;
                if k.frame == previous {
                    return Err(InbetweenError::Duplicate {
                        index,
                        frame: k.frame,
                    });
                }
                if k.frame < previous {
                    return Err(InbetweenError::Unordered {
                        index,
                        frame: k.frame,
                        previous,
                    });
                }
            }
        }
        let span = keys[keys.len() - 1].frame - keys[0].frame;
        if span > MAX_FRAMES {
            return Err(InbetweenError::TooLong(span));
        }
        Ok(Keys { fps, keys })
    }

    /// Parses and validates the contract's keys JSON.
    pub fn from_json(text: &str) -> Result<Keys, InbetweenError> {
        let raw: KeysJson =
            serde_json::from_str(text).map_err(|e| InbetweenError::Json(e.to_string()))?;
        Keys::new(
            raw.fps,
            raw.keys
                .into_iter()
                .map(|k| Key {
                    frame: k.frame,
                    joints: k.joints,
                })
                .collect(),
        )
    }

    pub fn fps(&self) -> f64 {
        self.fps
    }

    pub fn keys(&self) -> &[Key] {
        &self.keys
    }
}

// ---------------------------------------------------------------------------------------------
// Descriptors: the body in its own facing frame.

/// Heading of a body: the angle about +Y that turns +Z onto its forward direction (forward =
/// left × up, with "left" the mean of the hip and shoulder lines).
pub fn heading(p: &JointPositions) -> f64 {
    let left = (p.get(Joint::HipL) - p.get(Joint::HipR))
        + (p.get(Joint::ShoulderL) - p.get(Joint::ShoulderR));
    let fwd = Vector3::new(-left.z, 0.0, left.x);
    fwd.x.atan2(fwd.z)
}

fn yaw(angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), angle)
}

fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    (a + std::f64::consts::PI).rem_euclid(t) - std::f64::consts::PI
}

/// Body size used to normalise descriptors: spine + mean thigh + mean shin, in metres.
pub fn body_size(sk: &Skeleton) -> f64 {
    sk.bone_length(Joint::Neck)
        + 0.5 * (sk.bone_length(Joint::KneeL) + sk.bone_length(Joint::KneeR))
        + 0.5 * (sk.bone_length(Joint::AnkleL) + sk.bone_length(Joint::AnkleR))
}

fn describe(p: &JointPositions, size: f64) -> [f64; DESC] {
    let root = p.get(Joint::Pelvis);
    let unturn = yaw(-heading(p));
    let mut d = [0.0; DESC];
    for (n, j) in Joint::ALL.into_iter().skip(1).enumerate() {
        let v = unturn * (p.get(j) - root) / size;
        d[3 * n] = v.x;
        d[3 * n + 1] = v.y;
        d[3 * n + 2] = v.z;
    }
    d[DESC - 1] = root.y / size;
    d
}

fn dist2(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Root motion from one frame to another, in the first frame's facing frame, in body sizes:
/// (sideways, forward, turn in radians).
fn displacement(p0: &JointPositions, p1: &JointPositions, size: f64) -> [f64; 3] {
    let h0 = heading(p0);
    let d = yaw(-h0) * (p1.get(Joint::Pelvis) - p0.get(Joint::Pelvis)) / size;
    [d.x, d.z, wrap_angle(heading(p1) - h0)]
}

// ---------------------------------------------------------------------------------------------
// The search index.

/// A library clip as the index needs it.
#[derive(Clone, Copy, Debug)]
pub struct SourceClip<'a> {
    pub name: &'a str,
    pub fps: f64,
    pub skeleton: &'a Skeleton,
    pub poses: &'a [Pose],
}

#[derive(Clone, Debug)]
struct IndexedClip {
    name: String,
    skeleton: Skeleton,
    size: f64,
    /// First frame in the flat arrays, and frame count.
    offset: usize,
    len: usize,
    /// Ankle height of the clip's floor (5th percentile of the lower ankle), in metres.
    floor: f64,
    /// The library's segments of this clip: (segment id, start, end) in index frames.
    segments: Vec<(usize, usize, usize)>,
}

/// Library frames resampled to [`INDEX_FPS`], their descriptors, and the eigenspace of the
/// descriptors. Build once per library; searching is then fast.
#[derive(Clone, Debug)]
pub struct MotionIndex {
    clips: Vec<IndexedClip>,
    clip_of: Vec<u32>,
    poses: Vec<Pose>,
    positions: Vec<JointPositions>,
    desc: Vec<[f64; DESC]>,
    /// Per-second velocity of the descriptor (backward difference; zero at a clip's first frame).
    vel: Vec<[f64; DESC]>,
    /// Root motion to the next frame, per second, in facing frame and body sizes (x, z, turn).
    root_vel: Vec<[f64; 3]>,
    /// Eigenspace coordinates of `desc` and of `vel`, `dims` per frame.
    coords: Vec<f32>,
    vcoords: Vec<f32>,
    eigenspace: Option<Eigenspace>,
    dims: usize,
}

/// Dimensions kept in the coarse search's eigenspace.
pub const SEARCH_DIMS: usize = 12;

impl MotionIndex {
    /// Builds the index: resample, forward kinematics, descriptors, PCA.
    pub fn build(clips: &[SourceClip<'_>]) -> MotionIndex {
        let mut index = MotionIndex {
            clips: Vec::new(),
            clip_of: Vec::new(),
            poses: Vec::new(),
            positions: Vec::new(),
            desc: Vec::new(),
            vel: Vec::new(),
            root_vel: Vec::new(),
            coords: Vec::new(),
            vcoords: Vec::new(),
            eigenspace: None,
            dims: 0,
        };
        for clip in clips {
            // Rates outside 1–1000 fps are not motion capture (and would resample to absurd sizes).
            if clip.poses.is_empty() || !clip.fps.is_finite() || !(1.0..=1000.0).contains(&clip.fps)
            {
                continue;
            }
            let size = body_size(clip.skeleton);
            if !size.is_finite() || size <= 1e-6 {
                continue;
            }
            let resampled = resample(clip.poses, clip.fps, INDEX_FPS);
            let offset = index.poses.len();
            let id = index.clips.len() as u32;
            let mut ankles = Vec::with_capacity(resampled.len());
            for (f, pose) in resampled.iter().enumerate() {
                let p = clip.skeleton.forward(pose);
                ankles.push(p.get(Joint::AnkleL).y.min(p.get(Joint::AnkleR).y));
                let d = describe(&p, size);
                let (v, rv) = if f == 0 {
                    ([0.0; DESC], [0.0; 3])
                } else {
                    let prev = &index.desc[index.desc.len() - 1];
                    let mut v = [0.0; DESC];
                    for k in 0..DESC {
                        v[k] = (d[k] - prev[k]) * INDEX_FPS;
                    }
                    let r = displacement(&index.positions[index.positions.len() - 1], &p, size);
                    (v, [r[0] * INDEX_FPS, r[1] * INDEX_FPS, r[2] * INDEX_FPS])
                };
                index.poses.push(*pose);
                index.positions.push(p);
                index.desc.push(d);
                index.vel.push(v);
                index.root_vel.push(rv);
                index.clip_of.push(id);
            }
            ankles.sort_by(f64::total_cmp);
            let floor = ankles[ankles.len() / 20];
            index.clips.push(IndexedClip {
                name: clip.name.to_string(),
                skeleton: clip.skeleton.clone(),
                size,
                offset,
                len: resampled.len(),
                floor,
                segments: Vec::new(),
            });
        }
        index.fit_eigenspace();
        index
    }

    fn fit_eigenspace(&mut self) {
        // Descriptors are finite (forward kinematics of finite poses), so fitting fails only on
        // an empty index, which then searches nothing.
        let Ok(es) = Eigenspace::fit(&self.desc, KChoice::Fixed(SEARCH_DIMS)) else {
            return;
        };
        self.dims = es.k();
        self.coords = Vec::with_capacity(self.desc.len() * self.dims);
        self.vcoords = Vec::with_capacity(self.desc.len() * self.dims);
        for f in 0..self.desc.len() {
            let g = es.project(&self.desc[f]);
            self.coords.extend(g.iter().map(|&x| x as f32));
            // Velocities are differences: project them without the mean.
            let v: Vec<f64> = (0..self.dims)
                .map(|c| {
                    es.basis
                        .column(c)
                        .iter()
                        .zip(&self.vel[f])
                        .map(|(e, v)| e * v)
                        .sum()
                })
                .collect();
            self.vcoords.extend(v.iter().map(|&x| x as f32));
        }
        self.eigenspace = Some(es);
    }

    fn project(&self, d: &[f64; DESC], centre: bool) -> Vec<f64> {
        let Some(es) = &self.eigenspace else {
            return Vec::new();
        };
        (0..self.dims)
            .map(|c| {
                es.basis
                    .column(c)
                    .iter()
                    .zip(d.iter().zip(es.mean.iter()))
                    .map(|(e, (x, m))| e * (x - if centre { *m } else { 0.0 }))
                    .sum()
            })
            .collect()
    }

    /// [`MotionIndex::build`] over the clips and their left–right mirrors ([`Clip::mirrored`]), each
    /// mirror named by [`mirror_name`]: twice the motion to choose from (a walk turning left is
    /// also one turning right). On the shared capture this lowered L2P at 30 frames by 3 %.
    ///
    /// [`Clip::mirrored`]: crate::clip::Clip::mirrored
    pub fn build_mirrored(clips: &[SourceClip<'_>]) -> MotionIndex {
        let mirrors: Vec<(String, Skeleton, Vec<Pose>)> = clips
            .iter()
            .map(|c| {
                let (skeleton, poses) = crate::clip::mirror_motion(c.skeleton, c.poses);
                (mirror_name(c.name), skeleton, poses)
            })
            .collect();
        let mut all: Vec<SourceClip<'_>> = clips.to_vec();
        all.extend(
            mirrors
                .iter()
                .zip(clips)
                .map(|((name, skeleton, poses), c)| SourceClip {
                    name,
                    fps: c.fps,
                    skeleton,
                    poses,
                }),
        );
        MotionIndex::build(&all)
    }

    /// The index of a library's clips and their mirrors ([`MotionIndex::build_mirrored`]), which
    /// also knows the library's MDL segments, so a result names the segment (or chain of
    /// consecutive segments) it was taken from.
    pub fn from_library(library: &Library) -> MotionIndex {
        let sources: Vec<SourceClip<'_>> = library
            .clips
            .iter()
            .map(|c| SourceClip {
                name: &c.name,
                fps: c.fps,
                skeleton: &c.skeleton,
                poses: &c.poses,
            })
            .collect();
        let mut index = MotionIndex::build_mirrored(&sources);
        // `build` skips unusable clips: match the rest by name (a mirror has its clip's segments).
        for (id, seg) in library.segments.iter().enumerate() {
            let Some(clip) = library.clips.get(seg.clip) else {
                continue;
            };
            let mirror = mirror_name(&clip.name);
            for ic in index
                .clips
                .iter_mut()
                .filter(|c| c.name == clip.name || c.name == mirror)
            {
                let to_index = |f: usize| (f as f64 * INDEX_FPS / clip.fps).round() as usize;
                ic.segments
                    .push((id, to_index(seg.start), to_index(seg.end)));
            }
        }
        index
    }

    /// Number of frames in the index.
    pub fn frames(&self) -> usize {
        self.poses.len()
    }

    /// Index of the clip called `name`, if any.
    pub fn clip_id(&self, name: &str) -> Option<usize> {
        self.clips.iter().position(|c| c.name == name)
    }

    /// Indices of the clip called `name` and of its mirror, where indexed (what to exclude to leave
    /// a clip out).
    pub fn clip_ids(&self, name: &str) -> Vec<usize> {
        let mirror = mirror_name(name);
        (0..self.clips.len())
            .filter(|&c| self.clips[c].name == name || self.clips[c].name == mirror)
            .collect()
    }

    pub fn clip_count(&self) -> usize {
        self.clips.len()
    }

    /// The clip's poses as resampled to [`INDEX_FPS`], with its skeleton.
    pub fn clip(&self, id: usize) -> Option<(&str, &Skeleton, &[Pose])> {
        let c = self.clips.get(id)?;
        Some((
            &c.name,
            &c.skeleton,
            &self.poses[c.offset..c.offset + c.len],
        ))
    }
}

/// The name a clip's left–right mirror has in a [`MotionIndex::build_mirrored`] index.
pub fn mirror_name(name: &str) -> String {
    format!("{name} (mirrored)")
}

/// Resamples poses from `from_fps` to `to_fps` (LERP root, SLERP rotations), keeping the first
/// frame and the duration. Rates outside 1–1000 fps leave the poses as they are.
pub fn resample(poses: &[Pose], from_fps: f64, to_fps: f64) -> Vec<Pose> {
    let sane = |f: f64| f.is_finite() && (1.0..=1000.0).contains(&f);
    if poses.len() < 2 || (from_fps - to_fps).abs() < 1e-9 || !sane(from_fps) || !sane(to_fps) {
        return poses.to_vec();
    }
    let duration = (poses.len() - 1) as f64 / from_fps;
    let n = (duration * to_fps).floor() as usize + 1;
    (0..n)
        .map(|i| sample(poses, i as f64 * from_fps / to_fps))
        .collect()
}

fn sample(poses: &[Pose], t: f64) -> Pose {
    let last = poses.len() - 1;
    let t = t.clamp(0.0, last as f64);
    let a = t.floor() as usize;
    let b = (a + 1).min(last);
    lerp_pose(&poses[a], &poses[b], t - a as f64)
}

// ---------------------------------------------------------------------------------------------
// Settings and the generator.

/// Tuning of the in-betweener.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// A gap falls back on Interp when the best window's mean per-joint distance to the keys is
    /// above this many body sizes.
    pub fallback_distance: f64,
    /// Time-warp factors tried (window length / requested length).
    pub warp_factors: Vec<f64>,
    /// Candidate starts (and, separately, ends) kept from the coarse eigenspace scan.
    pub candidates: usize,
    pub weight_velocity: f64,
    pub weight_displacement: f64,
    pub weight_turn: f64,
    pub weight_warp: f64,
    /// Rank and blend windows for the upper body (spine, head, arms) apart from the lower body and
    /// root, so a walk's legs and a gesture's arms may come from different recordings.
    /// Off by default: on the shared capture it helped at 15 frames and 2 s keys, hurt at 30 frames.
    pub split_body: bool,
    /// Weight of the poses 5 and 10 frames before the start key (the motion so far) in the cost
    /// (0 by default: on the shared capture it did not help beyond the one-step velocity).
    pub weight_context: f64,
    /// How many of the best windows are blended (k-nearest-neighbour average; 1 = the best alone).
    pub blend_windows: usize,
    /// …among those whose cost is at most this many times the best's…
    pub blend_cost_ratio: f64,
    /// …weighted by exp(−(cost/best − 1)/T) with this T (0 = all equal).
    pub blend_temperature: f64,
    /// Offsets of the joint rotations move linearly between the keys (else a cubic Hermite that
    /// holds each key's offset near it); the start slope matches the motion so far either way.
    pub linear_offsets: bool,
    /// The same choice for the root offset.
    pub linear_root: bool,
    /// Share of Interp mixed into a library gap (0 = none): a shrinkage toward the straight
    /// interpolation of the same two key poses.
    pub interp_mix: f64,
    /// Extra share of Interp per second of gap (added to `interp_mix`).
    pub interp_mix_per_s: f64,
    /// The start-slope correction fades as t(1 − t)^p over the gap (p = 2: the Hermite h10).
    pub slope_decay: f64,
    /// When positive, p grows with the gap so the correction fades over about this many seconds.
    pub slope_fade_s: f64,
    /// Largest horizontal pin correction, in body sizes.
    pub max_pin_correction: f64,
    /// Length of the blend into and out of a pinned contact, seconds.
    pub contact_blend_s: f64,
    /// Keys closer than this (mean per-joint distance, metres) are the same pose: the gap holds it.
    pub hold_distance: f64,
    /// Pin feet during detected contacts.
    pub foot_cleanup: bool,
    /// Contact: ankle within this many body sizes of its clip's floor…
    pub contact_height: f64,
    /// …and slower than this many body sizes per second horizontally.
    pub contact_speed: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            fallback_distance: 0.2,
            warp_factors: vec![0.7, 0.8, 0.9, 1.0, 1.1, 1.25, 1.4],
            candidates: 160,
            weight_velocity: 0.05,
            weight_displacement: 0.5,
            weight_turn: 0.2,
            weight_warp: 0.3,
            split_body: false,
            weight_context: 0.0,
            blend_windows: 64,
            blend_cost_ratio: 10.0,
            blend_temperature: 0.5,
            linear_offsets: true,
            linear_root: true,
            interp_mix: 0.0,
            interp_mix_per_s: 0.0,
            slope_decay: 2.0,
            slope_fade_s: 0.4,
            hold_distance: 1e-3,
            contact_blend_s: 0.2,
            max_pin_correction: 0.04,
            foot_cleanup: true,
            contact_height: 0.04,
            contact_speed: 0.2,
        }
    }
}

/// A request in its inner form: validated keys, optionally the frames just before the first key
/// (oldest first, at the same rate; they set the starting velocity), and library clips to leave out.
#[derive(Clone, Debug)]
pub struct Request<'a> {
    pub keys: &'a Keys,
    pub context: &'a [JointPositions],
    pub exclude_clips: &'a [usize],
}

/// Generated motion: one pose per frame from the first key to the last, on a skeleton measured from
/// the keys.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Motion {
    pub fps: f64,
    pub first_frame: u64,
    pub skeleton: Skeleton,
    pub poses: Vec<Pose>,
    pub gaps: Vec<GapReport>,
    /// Per frame, whether the left and right foot were found in contact (and pinned).
    #[serde(default)]
    pub contacts: Vec<[bool; 2]>,
}

impl Motion {
    /// Joint positions of every frame.
    pub fn positions(&self) -> Vec<JointPositions> {
        self.poses
            .iter()
            .map(|p| self.skeleton.forward(p))
            .collect()
    }

    /// The contract's in-between JSON.
    pub fn to_json(&self) -> InbetweenJson {
        InbetweenJson {
            fps: self.fps,
            first_frame: self.first_frame,
            frames: self
                .positions()
                .into_iter()
                .map(|joints| FrameJson { joints })
                .collect(),
            gaps: self.gaps.clone(),
        }
    }
}

#[derive(Clone)]
struct Choice {
    clip: usize,
    start: usize,
    len: usize,
    cost: f64,
    /// The same cost for the upper body alone (spine, head, arms), to rank windows for it.
    upper_cost: f64,
    end_distance: f64,
}

/// Whether a joint belongs to the upper body (ranked and blended apart when
/// [`Settings::split_body`] is on).
fn is_upper(j: Joint) -> bool {
    !matches!(
        j,
        Joint::Pelvis
            | Joint::HipL
            | Joint::KneeL
            | Joint::AnkleL
            | Joint::HipR
            | Joint::KneeR
            | Joint::AnkleR
    )
}

/// Descriptor coordinates of the upper body.
fn upper_mask() -> [bool; DESC] {
    let mut m = [false; DESC];
    for (n, j) in Joint::ALL.into_iter().skip(1).enumerate() {
        if is_upper(j) {
            m[3 * n] = true;
            m[3 * n + 1] = true;
            m[3 * n + 2] = true;
        }
    }
    m
}

fn masked_dist2(a: &[f64], b: &[f64], mask: &[bool; DESC], want: bool) -> f64 {
    a.iter()
        .zip(b)
        .zip(mask)
        .filter(|(_, &m)| m == want)
        .map(|((x, y), _)| (x - y) * (x - y))
        .sum()
}

/// The frames just before a gap, as positions and poses of the output skeleton.
struct History {
    positions: JointPositions,
    /// Up to [`CONTEXT_FRAMES`] frames before the key, oldest first (the last is `positions`).
    earlier: Vec<JointPositions>,
    fps: f64,
}

/// How many frames before a key the search compares (LaFAN1 gives ten of context).
const CONTEXT_FRAMES: usize = 10;
/// The lags (frames before the start key) at which the context pose is compared.
const CONTEXT_LAGS: [usize; 2] = [5, 10];

/// Fills the gaps between keys with motion from the index. See the module comment.
pub fn generate(
    index: &MotionIndex,
    request: &Request<'_>,
    settings: &Settings,
) -> Result<Motion, InbetweenError> {
    let keys = request.keys.keys();
    let fps = request.keys.fps();
    for (i, c) in request.context.iter().enumerate() {
        if let Some(j) = Joint::ALL
            .into_iter()
            .find(|&j| !c.get(j).iter().all(|v| v.is_finite()))
        {
            return Err(InbetweenError::Context {
                index: i,
                joint: j.name(),
            });
        }
    }
    let key_positions: Vec<JointPositions> = keys.iter().map(|k| k.joints).collect();
    let skeleton = ik::skeleton_from_keys(&key_positions).map_err(InbetweenError::Skeleton)?;
    let size = body_size(&skeleton);
    let first_frame = keys[0].frame;
    let mut poses: Vec<Pose> = Vec::new();
    let mut gaps = Vec::new();
    let mut contacts: Vec<[bool; 2]> = Vec::new();
    // Pose of the current start key (fixed by the previous gap once it is solved).
    let mut start_pose: Option<Pose> = None;
    let mut history: Option<History> = request.context.last().map(|c| History {
        positions: *c,
        earlier: request.context[request.context.len().saturating_sub(CONTEXT_FRAMES)..].to_vec(),
        fps,
    });
    if keys.len() == 1 {
        poses.push(solve(&skeleton, &keys[0].joints, None));
        contacts.push([false; 2]);
    }
    // The coarse scan of the current start key, reused from the previous gap's end key.
    let mut scan_from: Option<(u64, Vec<f32>)> = None;
    // Candidate lists, reused from gap to gap (they hold a large share of the index's frames).
    let mut scratch = Scratch::default();
    let mut spare_scan: Vec<f32> = Vec::new();
    for w in 0..keys.len().saturating_sub(1) {
        let (k0, k1) = (&keys[w], &keys[w + 1]);
        let n = (k1.frame - k0.frame) as usize;
        // The same pose at both keys: the character holds still (a timeline's wait).
        let hold = k0.joints.mean_distance(&k1.joints) < settings.hold_distance;
        if !hold && scan_from.as_ref().is_none_or(|(f, _)| *f != k0.frame) {
            let buffer = scan_from.take().map(|(_, v)| v).unwrap_or_default();
            scan_from = Some((k0.frame, coarse_scan(index, &k0.joints, size, buffer)));
        }
        let scan_to = if hold {
            Vec::new()
        } else {
            coarse_scan(index, &k1.joints, size, std::mem::take(&mut spare_scan))
        };
        let (choices, upper_choices) = if hold {
            (Vec::new(), Vec::new())
        } else {
            search(
                index,
                &k0.joints,
                &k1.joints,
                n,
                fps,
                size,
                history.as_ref(),
                request.exclude_clips,
                settings,
                scan_from.as_ref().map_or(&[][..], |(_, v)| v.as_slice()),
                &scan_to,
                &mut scratch,
            )
        };
        if !hold {
            if let Some((_, old)) = scan_from.replace((k1.frame, scan_to)) {
                spare_scan = old;
            }
        }
        let choice = choices.first();
        let fits = choice.is_some_and(|c| c.end_distance <= settings.fallback_distance);
        let (gap_poses, gap_contacts, report) = match (choice, fits) {
            (Some(c), true) => {
                let (first, first_contact) = blend_window(
                    index,
                    c,
                    k0,
                    k1,
                    n,
                    &skeleton,
                    start_pose.as_ref(),
                    None,
                    history.as_ref(),
                    fps,
                    settings,
                );
                // Blend the other near windows, all made to end on the same end-key pose.
                let end_pose = first[n];
                let start_key = start_pose.unwrap_or(first[0]);
                let mut runs = vec![(first, first_contact)];
                // Weight exp(−(cost/best − 1)/T): near-best windows count most (T = 0: equal).
                let weight_of = |cost: f64, best: f64| {
                    if settings.blend_temperature > 0.0 {
                        (-(cost / best.max(1e-12) - 1.0) / settings.blend_temperature).exp()
                    } else {
                        1.0
                    }
                };
                let mut weights = vec![1.0];
                for other in choices.iter().skip(1) {
                    if other.end_distance > settings.fallback_distance
                        || other.cost > settings.blend_cost_ratio * c.cost + 1e-6
                    {
                        continue;
                    }
                    weights.push(weight_of(other.cost, c.cost));
                    runs.push(blend_window(
                        index,
                        other,
                        k0,
                        k1,
                        n,
                        &skeleton,
                        Some(&start_key),
                        Some(&end_pose),
                        history.as_ref(),
                        fps,
                        settings,
                    ));
                }
                let (mut p, contact) = average_runs(&runs, &weights);
                if settings.split_body && !upper_choices.is_empty() {
                    // The upper body from the windows that best match it, blended the same way.
                    let best_upper = upper_choices[0].upper_cost;
                    let kept_upper: Vec<&Choice> = upper_choices
                        .iter()
                        .filter(|u| {
                            u.end_distance <= settings.fallback_distance
                                && u.upper_cost <= settings.blend_cost_ratio * best_upper + 1e-6
                        })
                        .collect();
                    let upper_weights: Vec<f64> = kept_upper
                        .iter()
                        .map(|u| weight_of(u.upper_cost, best_upper))
                        .collect();
                    let upper_runs: Vec<(Vec<Pose>, Vec<[bool; 2]>)> = kept_upper
                        .iter()
                        .map(|u| {
                            blend_window(
                                index,
                                u,
                                k0,
                                k1,
                                n,
                                &skeleton,
                                Some(&start_key),
                                Some(&end_pose),
                                history.as_ref(),
                                fps,
                                settings,
                            )
                        })
                        .collect();
                    if !upper_runs.is_empty() {
                        let (up, _) = average_runs(&upper_runs, &upper_weights);
                        for (q, u) in p.iter_mut().zip(&up) {
                            for j in Joint::ALL {
                                if is_upper(j) {
                                    q.rotations[j.index()] = u.rotations[j.index()];
                                }
                            }
                        }
                    }
                }
                let mix = (settings.interp_mix + settings.interp_mix_per_s * n as f64 / fps)
                    .clamp(0.0, 1.0);
                if mix > 0.0 {
                    // Shrink toward Interp between the same two key poses (both pass the keys).
                    let lin = interp(&p[0], &p[n], n);
                    for (q, l) in p.iter_mut().zip(&lin) {
                        *q = lerp_pose(q, l, mix);
                    }
                }
                let runs_blended = runs.len();
                let clip = &index.clips[c.clip];
                (
                    p,
                    contact,
                    GapReport {
                        from_frame: k0.frame,
                        to_frame: k1.frame,
                        method: Method::Library,
                        distance_m: Some(c.end_distance * size),
                        windows_blended: runs_blended,
                        source: Some(SourceWindow {
                            clip: clip.name.clone(),
                            start: c.start,
                            end: c.start + c.len,
                            segments: clip
                                .segments
                                .iter()
                                .filter(|(_, s0, s1)| *s0 <= c.start + c.len && *s1 > c.start)
                                .map(|(id, _, _)| *id)
                                .collect(),
                        }),
                    },
                )
            }
            _ => {
                let a = start_pose.unwrap_or_else(|| solve(&skeleton, &k0.joints, None));
                let b = solve(&skeleton, &k1.joints, Some(&a));
                let p = interp(&a, &b, n);
                (
                    p,
                    vec![[false; 2]; n + 1],
                    GapReport {
                        from_frame: k0.frame,
                        to_frame: k1.frame,
                        method: if hold {
                            Method::Hold
                        } else {
                            Method::InterpFallback
                        },
                        distance_m: choice.map(|c| c.end_distance * size),
                        windows_blended: 0,
                        source: None,
                    },
                )
            }
        };
        let skip = usize::from(!poses.is_empty());
        start_pose = gap_poses.last().copied();
        poses.extend(gap_poses.into_iter().skip(skip));
        if poses.len() >= 2 {
            // The frames before the next start key (the one just made is its last frame).
            let from = poses.len().saturating_sub(CONTEXT_FRAMES + 1);
            let earlier: Vec<JointPositions> = poses[from..poses.len() - 1]
                .iter()
                .map(|p| skeleton.forward(p))
                .collect();
            history = earlier.last().map(|&positions| History {
                positions,
                earlier: earlier.clone(),
                fps,
            });
        }
        contacts.extend(gap_contacts.into_iter().skip(skip));
        gaps.push(report);
    }
    if settings.foot_cleanup {
        let key_frames: Vec<usize> = keys
            .iter()
            .map(|k| (k.frame - first_frame) as usize)
            .collect();
        pin_feet(
            &skeleton,
            &mut poses,
            &contacts,
            &key_frames,
            size,
            fps,
            settings,
        );
    }
    Ok(Motion {
        fps,
        first_frame,
        skeleton,
        poses,
        gaps,
        contacts,
    })
}

/// Reusable candidate lists of [`search`]: (coarse distance, index frame).
#[derive(Default)]
struct Scratch {
    starts: Vec<(f32, u32)>,
    ends: Vec<(f32, u32)>,
}

#[allow(clippy::too_many_arguments)]
fn search(
    index: &MotionIndex,
    key0: &JointPositions,
    key1: &JointPositions,
    n: usize,
    fps: f64,
    size: f64,
    history: Option<&History>,
    exclude: &[usize],
    settings: &Settings,
    scan0: &[f32],
    scan1: &[f32],
    scratch: &mut Scratch,
) -> (Vec<Choice>, Vec<Choice>) {
    if index.frames() == 0
        || n == 0
        || scan0.len() != index.frames()
        || scan1.len() != index.frames()
    {
        return (Vec::new(), Vec::new());
    }
    let d0 = describe(key0, size);
    let d1 = describe(key1, size);
    let disp = displacement(key0, key1, size);
    // Velocity so far, per second, in descriptor terms and root terms.
    let hist = history.map(|h| {
        let dh = describe(&h.positions, size);
        let mut v = [0.0; DESC];
        for k in 0..DESC {
            v[k] = (d0[k] - dh[k]) * h.fps;
        }
        let r = displacement(&h.positions, key0, size);
        (v, [r[0] * h.fps, r[1] * h.fps, r[2] * h.fps])
    });
    let hv = hist.as_ref().map(|(v, _)| index.project(v, false));
    // Poses a few frames before the start key, and the root motion from them to it.
    let context: Vec<(usize, [f64; DESC], [f64; 3])> = history
        .map(|h| {
            CONTEXT_LAGS
                .iter()
                .filter(|&&lag| h.earlier.len() >= lag)
                .map(|&lag| {
                    let p = &h.earlier[h.earlier.len() - lag];
                    (lag, describe(p, size), displacement(p, key0, size))
                })
                .collect()
        })
        .unwrap_or_default();
    let nominal = n as f64 * INDEX_FPS / fps;
    let min_len = (nominal
        * settings
            .warp_factors
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min))
    .round()
    .max(1.0) as usize;
    let dims = index.dims;
    let wv = settings.weight_velocity;
    // Coarse candidates from the eigenspace distances of every frame to the two keys (computed
    // once per key: a gap's end key is the next gap's start key). Starts are preselected by pose,
    // then ranked with the velocity so far; ends by pose.
    let hvf: Option<Vec<f32>> = hv.as_ref().map(|v| v.iter().map(|&x| x as f32).collect());
    let Scratch { starts, ends } = scratch;
    starts.clear();
    ends.clear();
    for c in 0..index.clips.len() {
        let clip = &index.clips[c];
        if exclude.contains(&c) || clip.len <= min_len {
            continue;
        }
        for local in 0..clip.len {
            let f = clip.offset + local;
            if local + min_len < clip.len {
                starts.push((scan0[f], f as u32));
            }
            if local >= min_len {
                ends.push((scan1[f], f as u32));
            }
        }
    }
    let keep = |v: &mut Vec<(f32, u32)>, k: usize| {
        let k = k.min(v.len());
        if k > 0 && k < v.len() {
            v.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
            v.truncate(k);
        }
    };
    if let Some(hvf) = &hvf {
        keep(starts, 4 * settings.candidates);
        for (s, f) in starts.iter_mut() {
            let f = *f as usize;
            let v = &index.vcoords[f * dims..(f + 1) * dims];
            *s += wv as f32
                * v.iter()
                    .zip(hvf)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f32>();
        }
    }
    keep(starts, settings.candidates);
    keep(ends, settings.candidates);
    let mask = upper_mask();
    let mut all: Vec<Choice> = Vec::new();
    let mut consider = |s: usize, len: usize| {
        let c = index.clip_of[s] as usize;
        let clip = &index.clips[c];
        let e = s + len;
        if s < clip.offset || e >= clip.offset + clip.len {
            return;
        }
        let u0 = masked_dist2(&index.desc[s], &d0, &mask, true);
        let u1 = masked_dist2(&index.desc[e], &d1, &mask, true);
        let l0 = masked_dist2(&index.desc[s], &d0, &mask, false);
        let l1 = masked_dist2(&index.desc[e], &d1, &mask, false);
        let (e0, e1) = (u0 + l0, u1 + l1); // whole body: ranks the root and legs
        let warp = len as f64 / nominal;
        let mut upper_cost = u0 + u1 + settings.weight_warp * warp.ln().powi(2);
        let lib_disp = displacement(&index.positions[s], &index.positions[e], clip.size);
        let mut cost = if settings.split_body {
            l0 + l1
        } else {
            e0 + e1
        } + settings.weight_displacement
            * ((lib_disp[0] - disp[0]).powi(2) + (lib_disp[1] - disp[1]).powi(2))
            + settings.weight_turn * wrap_angle(lib_disp[2] - disp[2]).powi(2)
            + settings.weight_warp * warp.ln().powi(2);
        if let Some((v, rv)) = &hist {
            // The window plays `warp` times faster than recorded: its velocities scale with it.
            let lv = &index.vel[s];
            let lr = &index.root_vel[(s + 1).min(e)];
            let dv_upper: f64 = (0..DESC)
                .filter(|&k| mask[k])
                .map(|k| (lv[k] * warp - v[k]).powi(2))
                .sum();
            let dv: f64 = (0..DESC).map(|k| (lv[k] * warp - v[k]).powi(2)).sum();
            let dr: f64 = (0..3).map(|k| (lr[k] * warp - rv[k]).powi(2)).sum();
            let dv_lower = if settings.split_body {
                dv - dv_upper
            } else {
                dv
            };
            cost += wv * (dv_lower + dr);
            upper_cost += wv * dv_upper;
        }
        for (lag, d, disp_lag) in &context {
            let back = (*lag as f64 * warp * INDEX_FPS / fps).round() as usize;
            if s >= clip.offset + back {
                let p = s - back;
                let ld = displacement(&index.positions[p], &index.positions[s], clip.size);
                cost += settings.weight_context
                    * (dist2(&index.desc[p], d)
                        + settings.weight_displacement
                            * ((ld[0] - disp_lag[0]).powi(2) + (ld[1] - disp_lag[1]).powi(2)));
            } else {
                // No recorded frames that far back: as bad as a poor match.
                cost += settings.weight_context * 0.05;
            }
        }
        let end_distance = ((e0 + e1) / (2.0 * (JOINT_COUNT - 1) as f64)).sqrt();
        all.push(Choice {
            clip: c,
            start: s - clip.offset,
            len,
            cost,
            upper_cost,
            end_distance,
        });
    };
    let lens: Vec<usize> = settings
        .warp_factors
        .iter()
        .map(|f| (nominal * f).round().max(1.0) as usize)
        .collect();
    for &(_, s) in starts.iter() {
        for &len in &lens {
            consider(s as usize, len);
        }
    }
    for &(_, e) in ends.iter() {
        for &len in &lens {
            if let Some(s) = (e as usize).checked_sub(len) {
                consider(s, len);
            }
        }
    }
    // The best few distinct windows (near-copies of a kept window, a couple of frames off in the
    // same clip, add nothing to the blend).
    let best_of = |all: &mut Vec<Choice>, key: fn(&Choice) -> f64| {
        all.sort_by(|a, b| key(a).total_cmp(&key(b)));
        let mut kept: Vec<Choice> = Vec::new();
        for c in all.iter() {
            if kept.len() >= settings.blend_windows.max(1) {
                break;
            }
            let near = kept.iter().any(|k| {
                k.clip == c.clip && k.start.abs_diff(c.start) <= 2 && k.len.abs_diff(c.len) <= 2
            });
            if !near {
                kept.push(c.clone());
            }
        }
        kept
    };
    let upper = if settings.split_body {
        best_of(&mut all, |c| c.upper_cost)
    } else {
        Vec::new()
    };
    (best_of(&mut all, |c| c.cost), upper)
}

/// The frame-by-frame average of several runs of equal length: mean root, normalised mean of the
/// rotations (each made to agree in sign with the first run's), and a contact where most runs have
/// one. Runs that agree at a frame (the keys) average to that frame exactly.
fn average_runs(
    runs: &[(Vec<Pose>, Vec<[bool; 2]>)],
    weights: &[f64],
) -> (Vec<Pose>, Vec<[bool; 2]>) {
    let (first, first_contacts) = &runs[0];
    if runs.len() == 1 {
        return (first.clone(), first_contacts.clone());
    }
    let weight = |r: usize| weights.get(r).copied().unwrap_or(1.0);
    let k: f64 = (0..runs.len()).map(weight).sum();
    let mut poses = first.clone();
    let mut contacts = first_contacts.clone();
    for i in 0..first.len() {
        let mut root = Vector3::zeros();
        for (n, (r, _)) in runs.iter().enumerate() {
            root += r[i].root * weight(n);
        }
        poses[i].root = root / k;
        for j in 0..JOINT_COUNT {
            let reference = first[i].rotations[j].into_inner().coords;
            let mut sum = nalgebra::Vector4::zeros();
            let mut same = true;
            for (n, (r, _)) in runs.iter().enumerate() {
                let c = r[i].rotations[j].into_inner().coords * weight(n);
                same &= r[i].rotations[j] == first[i].rotations[j];
                sum += if c.dot(&reference) < 0.0 { -c } else { c };
            }
            if !same && sum.norm() > 1e-9 {
                poses[i].rotations[j] =
                    UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(sum));
            }
        }
        for (side, contact) in contacts[i].iter_mut().enumerate() {
            let votes: f64 = (0..runs.len())
                .filter(|&n| runs[n].1[i][side])
                .map(weight)
                .sum();
            *contact = 2.0 * votes > k;
        }
    }
    (poses, contacts)
}

/// Squared eigenspace distance of every index frame to a key pose (the coarse search's scan),
/// written into `out` (a spare buffer of an earlier scan, so no fresh pages each key).
fn coarse_scan(
    index: &MotionIndex,
    key: &JointPositions,
    size: f64,
    mut out: Vec<f32>,
) -> Vec<f32> {
    out.clear();
    let g: Vec<f32> = index
        .project(&describe(key, size), true)
        .iter()
        .map(|&x| x as f32)
        .collect();
    let dims = index.dims;
    if dims == 0 {
        out.resize(index.frames(), f32::INFINITY);
        return out;
    }
    out.extend(index.coords.chunks_exact(dims).map(|c| {
        c.iter()
            .zip(&g)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f32>()
    }));
    out
}

/// Cubic Hermite basis at `t` in [0, 1]: (h00, h10, h01, h11).
fn hermite(t: f64) -> (f64, f64, f64, f64) {
    let t2 = t * t;
    let t3 = t2 * t;
    (
        2.0 * t3 - 3.0 * t2 + 1.0,
        t3 - 2.0 * t2 + t,
        -2.0 * t3 + 3.0 * t2,
        t3 - t2,
    )
}

fn log_q(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    q.scaled_axis()
}

fn exp_q(v: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(*v)
}

/// Turns a chosen window into the gap's poses (frames 0..=n) on the output skeleton, with the
/// window's foot contacts.
#[allow(clippy::too_many_arguments)]
fn blend_window(
    index: &MotionIndex,
    choice: &Choice,
    k0: &Key,
    k1: &Key,
    n: usize,
    skeleton: &Skeleton,
    start_pose: Option<&Pose>,
    end_pose: Option<&Pose>,
    history: Option<&History>,
    fps: f64,
    settings: &Settings,
) -> (Vec<Pose>, Vec<[bool; 2]>) {
    let clip = &index.clips[choice.clip];
    let frames = &index.poses[clip.offset..clip.offset + clip.len];
    let scale = body_size(skeleton) / clip.size;
    // Window retargeted onto the output skeleton, with one frame before its start (to measure the
    // window's own velocity into its first frame the same way as the motion so far).
    let step = choice.len as f64 / n as f64;
    let retarget = |t: f64| {
        let lib = sample(frames, t);
        let mut p = clip.skeleton.forward(&lib);
        for v in p.0.iter_mut() {
            *v *= scale;
        }
        // Twist about each limb bone and the leaf rotations come from the library pose itself.
        solve(skeleton, &p, Some(&lib))
    };
    let mut window: Vec<Pose> = (0..=n)
        .map(|i| retarget(choice.start as f64 + step * i as f64))
        .collect();
    let before = choice.start as f64 - step;
    let mut pre = if before >= 0.0 {
        retarget(before)
    } else {
        // No frame before the clip's first: extrapolate its first step backwards.
        let mut p = window[0];
        let next = &window[1.min(n)];
        p.root = window[0].root * 2.0 - next.root;
        for j in 0..JOINT_COUNT {
            p.rotations[j] =
                window[0].rotations[j] * next.rotations[j].inverse() * window[0].rotations[j];
        }
        p
    };
    // Turn and move the window onto the start key.
    let w0 = skeleton.forward(&window[0]);
    let turn = yaw(wrap_angle(heading(&k0.joints) - heading(&w0)));
    let origin = window[0].root;
    let target = k0.joints.get(Joint::Pelvis);
    for p in window.iter_mut().chain(std::iter::once(&mut pre)) {
        let rel = p.root - origin;
        let mut r = turn * Vector3::new(rel.x, 0.0, rel.z);
        r.y = p.root.y;
        p.root = Vector3::new(target.x + r.x, r.y, target.z + r.z);
        p.rotations[0] = turn * p.rotations[0];
    }
    // Key poses in the window's rotation convention and twist.
    let key0 = start_pose
        .copied()
        .unwrap_or_else(|| solve(skeleton, &k0.joints, Some(&window[0])));
    let key1 = end_pose
        .copied()
        .unwrap_or_else(|| solve(skeleton, &k1.joints, Some(&window[n])));
    // The frame before the start key, in the same twist as the start key.
    let previous = history.map(|h| solve(skeleton, &h.positions, Some(&key0)));
    // Offsets at both keys, and the start slope that makes the output's step into the start key
    // continue with the same velocity: out's step = the motion so far's step, given the window's.
    let mut o0 = [Vector3::zeros(); JOINT_COUNT];
    let mut o1 = [Vector3::zeros(); JOINT_COUNT];
    let mut s0 = [Vector3::zeros(); JOINT_COUNT];
    for j in 0..JOINT_COUNT {
        o0[j] = log_q(&(key0.rotations[j] * window[0].rotations[j].inverse()));
        o1[j] = log_q(&(key1.rotations[j] * window[n].rotations[j].inverse()));
        if let Some(h) = &previous {
            let step_out = key0.rotations[j] * h.rotations[j].inverse();
            let step_win = window[0].rotations[j] * pre.rotations[j].inverse();
            let want = log_q(&(step_out * exp_q(&o0[j]) * step_win.inverse()));
            // `want` and `o0` lie on the same branch of the logarithm for small steps.
            s0[j] = (want - o0[j]) * n as f64;
        }
    }
    let r0 = key0.root - window[0].root;
    let r1 = key1.root - window[n].root;
    let rs0 = match &previous {
        Some(h) => ((key0.root - h.root) - (window[0].root - pre.root)) * n as f64,
        None => Vector3::zeros(),
    };
    // In long gaps the correction fades within `slope_fade_s` seconds rather than over the gap.
    let decay = if settings.slope_fade_s > 0.0 {
        settings
            .slope_decay
            .max(settings.slope_decay * n as f64 / (fps * settings.slope_fade_s))
    } else {
        settings.slope_decay
    };
    let mut out = Vec::with_capacity(n + 1);
    for (i, w) in window.iter().enumerate() {
        let t = i as f64 / n as f64;
        let (h00, _, h01, _) = hermite(t);
        // t(1 − t)^p: slope 1 at the start, zero at the end (p = 2 is the Hermite h10).
        let h10 = t * (1.0 - t).powf(decay);
        // Linear profile: the offset moves along the chord, and the slope term corrects only
        // the chord's own slope at the start.
        let (a, b) = if settings.linear_offsets {
            (1.0 - t, t)
        } else {
            (h00, h01)
        };
        let chord = if settings.linear_offsets { 1.0 } else { 0.0 };
        let mut p = *w;
        for j in 0..JOINT_COUNT {
            let o = o0[j] * a + (s0[j] - (o1[j] - o0[j]) * chord) * h10 + o1[j] * b;
            p.rotations[j] = exp_q(&o) * w.rotations[j];
        }
        let root_chord = if settings.linear_root { 1.0 } else { 0.0 };
        let (ra, rb) = if settings.linear_root {
            (1.0 - t, t)
        } else {
            (h00, h01)
        };
        p.root = w.root + r0 * ra + (rs0 - (r1 - r0) * root_chord) * h10 + r1 * rb;
        out.push(p);
    }
    // Exactly the keys at the ends (the Hermite ends are exact up to rounding).
    out[0] = key0;
    out[n] = key1;
    // Contacts on the window (before the offsets): near the clip's floor and slow.
    let wpos: Vec<JointPositions> = window.iter().map(|p| skeleton.forward(p)).collect();
    let size = body_size(skeleton);
    let floor = clip.floor * scale;
    let dt = choice.len as f64 / n as f64 / INDEX_FPS;
    let mut contacts = vec![[false; 2]; n + 1];
    for (i, c) in contacts.iter_mut().enumerate() {
        for (side, leg) in Leg::BOTH.into_iter().enumerate() {
            let ankle = leg.joints().2;
            let a = wpos[i].get(ankle);
            let b = wpos[if i == 0 { 1.min(n) } else { i - 1 }].get(ankle);
            let speed = Vector3::new(a.x - b.x, 0.0, a.z - b.z).norm() / dt.max(1e-9);
            c[side] = a.y - floor < settings.contact_height * size
                && speed < settings.contact_speed * size;
        }
    }
    (out, contacts)
}

#[allow(clippy::needless_range_loop)] // `i` indexes the ramp and the span alike
/// Pins each ankle during its contact spans (two-bone IK), blending in and out over a few frames,
/// never moving an ankle at a key frame outside a span, and holding a key's ankle where a span
/// contains keys.
fn pin_feet(
    skeleton: &Skeleton,
    poses: &mut [Pose],
    contacts: &[[bool; 2]],
    key_frames: &[usize],
    size: f64,
    fps: f64,
    settings: &Settings,
) {
    // Ramps of 0.2 s in and out of each contact keep the knee from snapping.
    let blend = ((fps * settings.contact_blend_s).round() as usize).max(1);
    let positions: Vec<JointPositions> = poses.iter().map(|p| skeleton.forward(p)).collect();
    let n = poses.len();
    for (side, leg) in Leg::BOTH.into_iter().enumerate() {
        let ankle = leg.joints().2;
        let mut targets: Vec<Option<(Vector3<f64>, f64)>> = vec![None; n];
        let mut f = 0;
        while f < n {
            if !contacts[f][side] {
                f += 1;
                continue;
            }
            let a = f;
            while f < n && contacts[f][side] {
                f += 1;
            }
            let b = f; // span is a..b
            let keys_in: Vec<usize> = key_frames
                .iter()
                .copied()
                .filter(|&k| k >= a && k < b)
                .collect();
            let pin_at = |i: usize| -> Vector3<f64> {
                if keys_in.is_empty() {
                    let mut m = Vector3::zeros();
                    for p in &positions[a..b] {
                        m += p.get(ankle);
                    }
                    m / (b - a) as f64
                } else if i <= keys_in[0] {
                    positions[keys_in[0]].get(ankle)
                } else if i >= keys_in[keys_in.len() - 1] {
                    positions[keys_in[keys_in.len() - 1]].get(ankle)
                } else {
                    let k = keys_in
                        .windows(2)
                        .find(|w| i >= w[0] && i <= w[1])
                        .map(|w| (w[0], w[1]))
                        .unwrap_or((i, i));
                    let t = if k.1 > k.0 {
                        (i - k.0) as f64 / (k.1 - k.0) as f64
                    } else {
                        0.0
                    };
                    positions[k.0]
                        .get(ankle)
                        .lerp(&positions[k.1].get(ankle), t)
                }
            };
            // Ramps outside the span stop before any key outside it.
            let lo_key = key_frames.iter().copied().filter(|&k| k < a).max();
            let hi_key = key_frames.iter().copied().filter(|&k| k >= b).min();
            let lo = a.saturating_sub(blend).max(lo_key.map_or(0, |k| k + 1));
            let hi = (b + blend).min(n).min(hi_key.unwrap_or(n));
            for i in lo..hi {
                let w = if i < a {
                    smooth(1.0 - (a - i) as f64 / (blend + 1) as f64)
                } else if i >= b {
                    smooth(1.0 - (i + 1 - b) as f64 / (blend + 1) as f64)
                } else {
                    1.0
                };
                // Inside the span the ankle goes to the pin; in a ramp, the correction found at the
                // span's edge fades out (a fixed offset, so the free foot is never dragged).
                let edge = i.clamp(a, b - 1);
                let mut correction = pin_at(edge) - positions[edge].get(ankle);
                correction.y = 0.0;
                // A correction larger than this is not a slip but a different step: pin only part.
                let cap = settings.max_pin_correction * size;
                if correction.norm() > cap {
                    correction *= cap / correction.norm();
                }
                let keep = targets[i].map_or(0.0, |t| t.1);
                if w > keep {
                    targets[i] = Some((correction, w));
                }
            }
        }
        for (i, t) in targets.iter().enumerate() {
            if let Some((correction, w)) = t {
                if key_frames.binary_search(&i).is_ok() && *w < 1.0 {
                    continue;
                }
                let free = positions[i].get(ankle);
                // Only the ground-plane position is pinned; the height stays the motion's own, so a
                // pin never asks the leg to reach further down than it does.
                let mut goal = free + correction * *w;
                goal.y = free.y;
                if (goal - free).norm() < 1e-9 {
                    continue;
                }
                // Never ask the leg to stretch straight to hold a pin: past 97 % of its reach the
                // correction is shortened (the foot may slide a little instead of the knee snapping).
                let (hip, knee, _) = leg.joints();
                let reach = 0.97 * (skeleton.bone_length(knee) + skeleton.bone_length(ankle));
                let hip_at = positions[i].get(hip);
                let mut scale = 1.0;
                while (free + (goal - free) * scale - hip_at).norm() > reach
                    && (free - hip_at).norm() < reach
                    && scale > 0.01
                {
                    scale *= 0.8;
                }
                let goal = free + (goal - free) * scale;
                place_foot(skeleton, &mut poses[i], leg, &goal);
            }
        }
    }
}

fn smooth(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// The whole CLI path: keys JSON in, in-between JSON (or BVH) out, from a library (its search
/// index is built on each call: a server keeps a [`MotionIndex`] and calls
/// [`inbetween_json_with_index`]).
pub fn inbetween_json(
    keys_json: &str,
    library: &Library,
    format: OutputFormat,
) -> Result<String, InbetweenError> {
    inbetween_json_with_index(keys_json, &MotionIndex::from_library(library), format)
}

/// [`inbetween_json`] with a prebuilt index.
pub fn inbetween_json_with_index(
    keys_json: &str,
    index: &MotionIndex,
    format: OutputFormat,
) -> Result<String, InbetweenError> {
    let keys = Keys::from_json(keys_json)?;
    let motion = generate(
        index,
        &Request {
            keys: &keys,
            context: &[],
            exclude_clips: &[],
        },
        &Settings::default(),
    )?;
    Ok(match format {
        // Serialising plain numbers and strings cannot fail.
        OutputFormat::Json => serde_json::to_string(&motion.to_json()).unwrap_or_default(),
        OutputFormat::Bvh => crate::export::motion_to_bvh(&motion),
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::f64::consts::TAU;

    /// A synthetic walk on the standard skeleton: forward at `speed` m/s, one stride per second,
    /// legs and arms swinging, the pelvis bobbing, feet planted roughly in stance.
    pub(crate) fn synthetic_walk(frames: usize, fps: f64, speed: f64, turn_rate: f64) -> Vec<Pose> {
        let q = |axis: Vector3<f64>, a: f64| UnitQuaternion::from_scaled_axis(axis * a);
        let mut heading = 0.0f64;
        let mut pos = Vector3::new(0.0, 0.93, 0.0);
        (0..frames)
            .map(|f| {
                let t = f as f64 / fps;
                let phase = TAU * t;
                let mut p = Pose::rest();
                heading += turn_rate / fps;
                let fwd = Vector3::new(heading.sin(), 0.0, heading.cos());
                pos += fwd * speed / fps;
                p.root = Vector3::new(pos.x, 0.93 + 0.02 * (2.0 * phase).cos(), pos.z);
                p.rotations[Joint::Pelvis.index()] = q(Vector3::y(), heading);
                let swing = 0.45 * phase.sin();
                p.rotations[Joint::HipL.index()] = q(Vector3::x(), -swing);
                p.rotations[Joint::HipR.index()] = q(Vector3::x(), swing);
                p.rotations[Joint::KneeL.index()] =
                    q(Vector3::x(), 0.5 * (0.5 + 0.5 * (phase + 1.2).sin()));
                p.rotations[Joint::KneeR.index()] =
                    q(Vector3::x(), 0.5 * (0.5 - 0.5 * (phase + 1.2).sin()));
                p.rotations[Joint::ShoulderL.index()] =
                    q(Vector3::z(), -1.2) * q(Vector3::y(), 0.3 * swing);
                p.rotations[Joint::ShoulderR.index()] =
                    q(Vector3::z(), 1.2) * q(Vector3::y(), 0.3 * swing);
                p.rotations[Joint::ElbowL.index()] = q(Vector3::y(), 0.4);
                p.rotations[Joint::ElbowR.index()] = q(Vector3::y(), -0.4);
                p
            })
            .collect()
    }

    fn keys_from(sk: &Skeleton, poses: &[Pose], frames: &[usize], fps: f64) -> Keys {
        Keys::new(
            fps,
            frames
                .iter()
                .map(|&f| Key {
                    frame: f as u64,
                    joints: sk.forward(&poses[f]),
                })
                .collect(),
        )
        .unwrap()
    }

    fn walk_index() -> (Skeleton, Vec<Pose>, MotionIndex) {
        let sk = Skeleton::standard();
        let walk = synthetic_walk(240, 30.0, 1.2, 0.0);
        let index = MotionIndex::build(&[SourceClip {
            name: "walk",
            fps: 30.0,
            skeleton: &sk,
            poses: &walk,
        }]);
        (sk, walk, index)
    }

    #[test]
    fn cli_path_from_the_builtin_library_gives_json_and_bvh() {
        let library = Library::builtin(1).unwrap();
        let clip = &library.clips[0];
        let pos = clip.positions();
        let frames = [0usize, 15, 30];
        let keys: Vec<String> = frames
            .iter()
            .map(|&f| {
                format!(
                    "{{\"frame\":{f},\"joints\":{}}}",
                    serde_json::to_string(&pos[f * clip.fps as usize / 30]).unwrap()
                )
            })
            .collect();
        let doc = format!("{{\"fps\":30,\"keys\":[{}]}}", keys.join(","));
        let out = inbetween_json(&doc, &library, OutputFormat::Json).unwrap();
        let parsed: InbetweenJson = serde_json::from_str(&out).unwrap();
        assert_eq!(parsed.frames.len(), 31);
        assert_eq!(parsed.gaps.len(), 2);
        for g in &parsed.gaps {
            assert_eq!(g.method, Method::Library, "{g:?}");
            let src = g.source.as_ref().unwrap();
            assert!(!src.segments.is_empty(), "no segment named: {src:?}");
        }
        let bvh = inbetween_json(&doc, &library, OutputFormat::Bvh).unwrap();
        let back = crate::bvh::Bvh::parse(&bvh).unwrap();
        assert_eq!(back.frame_count(), 31);
        assert!(inbetween_json("{\"fps\":30}", &library, OutputFormat::Json)
            .unwrap_err()
            .to_string()
            .contains("keys JSON"));
    }

    #[test]
    fn a_mirrored_index_holds_each_clip_and_its_mirror_and_leaving_out_removes_both() {
        let sk = Skeleton::standard();
        // A walk that turns left: its mirror turns right.
        let walk = synthetic_walk(240, 30.0, 1.2, 0.4);
        let index = MotionIndex::build_mirrored(&[SourceClip {
            name: "walk",
            fps: 30.0,
            skeleton: &sk,
            poses: &walk,
        }]);
        assert_eq!(index.clip_count(), 2);
        assert_eq!(index.frames(), 2 * walk.len());
        assert_eq!(index.clip_ids("walk"), vec![0, 1]);
        assert_eq!(index.clip_id(&mirror_name("walk")), Some(1));
        // Keys from the right-turning mirror are met by the mirror (not the original) exactly.
        let (msk, mirrored) = crate::clip::mirror_motion(&sk, &walk);
        let keys = keys_from(&msk, &mirrored, &[40, 70], 30.0);
        let settings = Settings {
            foot_cleanup: false,
            ..Settings::default()
        };
        let request = Request {
            keys: &keys,
            context: &[],
            exclude_clips: &[],
        };
        let motion = generate(&index, &request, &settings).unwrap();
        let source = motion.gaps[0].source.as_ref().unwrap();
        assert_eq!(source.clip, mirror_name("walk"));
        let out = motion.positions();
        for (i, p) in out.iter().enumerate() {
            let d = p.mean_distance(&msk.forward(&mirrored[40 + i]));
            assert!(d < 1e-3, "frame {i} off by {d} m");
        }
        // Leaving the clip out leaves its mirror out too: nothing is left to search.
        let excluded = index.clip_ids("walk");
        let none = generate(
            &index,
            &Request {
                exclude_clips: &excluded,
                ..request
            },
            &settings,
        )
        .unwrap();
        assert_eq!(none.gaps[0].method, Method::InterpFallback);
    }

    #[test]
    fn keys_unlike_anything_in_the_library_fall_back_on_interp_and_say_so() {
        let (sk, walk, index) = walk_index();
        // A deep crouch with both arms straight up: nothing like the walk.
        let mut odd = walk[10];
        let q = |axis: Vector3<f64>, a: f64| UnitQuaternion::from_scaled_axis(axis * a);
        odd.rotations[Joint::ShoulderL.index()] = q(Vector3::z(), 1.5);
        odd.rotations[Joint::ShoulderR.index()] = q(Vector3::z(), -1.5);
        odd.rotations[Joint::HipL.index()] = q(Vector3::x(), -1.9);
        odd.rotations[Joint::HipR.index()] = q(Vector3::x(), -1.9);
        odd.rotations[Joint::KneeL.index()] = q(Vector3::x(), 2.2);
        odd.rotations[Joint::KneeR.index()] = q(Vector3::x(), 2.2);
        odd.root.y = 0.45;
        let keys = Keys::new(
            30.0,
            vec![
                Key {
                    frame: 0,
                    joints: sk.forward(&walk[10]),
                },
                Key {
                    frame: 20,
                    joints: sk.forward(&odd),
                },
            ],
        )
        .unwrap();
        let motion = generate(
            &index,
            &Request {
                keys: &keys,
                context: &[],
                exclude_clips: &[],
            },
            &Settings::default(),
        )
        .unwrap();
        assert_eq!(
            motion.gaps[0].method,
            Method::InterpFallback,
            "{:?}",
            motion.gaps
        );
        assert!(motion.gaps[0]
            .distance_m
            .is_some_and(|d| d > 0.2 * body_size(&sk)));
        let out = motion.positions();
        assert!(out[20].mean_distance(&sk.forward(&odd)) < 1e-6);
        let text = serde_json::to_string(&motion.to_json()).unwrap();
        assert!(text.contains("\"method\":\"interp-fallback\""), "{text}");
    }

    #[test]
    fn keys_json_is_validated_with_clear_errors() {
        let sk = Skeleton::standard();
        let j = serde_json::to_string(&sk.rest_positions()).unwrap();
        let doc = |fps: &str, frames: &[&str]| {
            let keys: Vec<String> = frames
                .iter()
                .map(|f| format!("{{\"frame\":{f},\"joints\":{j}}}"))
                .collect();
            format!("{{\"fps\":{fps},\"keys\":[{}]}}", keys.join(","))
        };
        assert!(Keys::from_json(&doc("30", &["0", "30"])).is_ok());
        let e = |text: String| Keys::from_json(&text).unwrap_err().to_string();
        assert!(e(doc("0", &["0"])).contains("fps must be a number from 1 to 240"));
        assert!(e(doc("241", &["0"])).contains("fps"));
        assert!(e(doc("30", &[])).contains("no keys"));
        assert!(e(doc("30", &["10", "5"])).contains("frame 5 comes after frame 10"));
        assert!(e(doc("30", &["4", "4"])).contains("frame 4 is given twice"));
        assert!(e(doc("30", &["-1"])).contains("keys JSON"));
        assert!(e(doc("30", &["0", "99999999"])).contains("span 99999999 frames"));
        let huge = doc("30", &["0"]).replacen("[0.0,", "[1e300,", 1);
        assert!(e(huge).contains("absurd"), "{}", doc("30", &["0"]));
        assert!(e(doc("30", &["0"]).replace("\"pelvis\"", "\"pelvix\""))
            .contains("missing joint `pelvis`"));
    }

    #[test]
    fn keys_from_a_library_clip_reproduce_it_and_pass_through_every_key() {
        let (sk, walk, index) = walk_index();
        let frames = [40, 60, 85, 115];
        let keys = keys_from(&sk, &walk, &frames, 30.0);
        let request = Request {
            keys: &keys,
            context: &[],
            exclude_clips: &[],
        };
        for split_body in [false, true] {
            let settings = Settings {
                foot_cleanup: false,
                split_body,
                ..Settings::default()
            };
            let motion = generate(&index, &request, &settings).unwrap();
            assert_eq!(motion.poses.len(), 115 - 40 + 1);
            assert!(
                motion.gaps.iter().all(|g| g.method == Method::Library),
                "{:?}",
                motion.gaps
            );
            let out = motion.positions();
            for &f in &frames {
                let d = out[f - 40].mean_distance(&sk.forward(&walk[f]));
                assert!(d < 1e-6, "key {f} missed by {d} m");
            }
            let mut worst: f64 = 0.0;
            for (i, p) in out.iter().enumerate() {
                worst = worst.max(p.mean_distance(&sk.forward(&walk[40 + i])));
            }
            assert!(worst < 1e-3, "between keys the clip is off by {worst} m");
        }
    }

    #[test]
    fn a_smaller_characters_keys_draw_the_same_motion_at_its_size() {
        // Known answer: a child's keys are an adult's scaled about the floor's origin (a figure
        // read at 1.2 m is the 1.75 m reading scaled by 1.2 / 1.75): the library's windows are
        // retargeted onto the keys' skeleton, so the motion is the adult's scaled alike, every
        // frame, with the feet cleaned up on the floor and without.
        let (sk, walk, index) = walk_index();
        let frames = [40, 60, 85, 115];
        let adult = keys_from(&sk, &walk, &frames, 30.0);
        let s = 1.2 / 1.75;
        let child = Keys::new(
            30.0,
            adult
                .keys()
                .iter()
                .map(|k| Key {
                    frame: k.frame,
                    joints: JointPositions(k.joints.0.map(|p| p * s)),
                })
                .collect(),
        )
        .unwrap();
        for foot_cleanup in [false, true] {
            let settings = Settings {
                foot_cleanup,
                ..Settings::default()
            };
            let run = |keys: &Keys| {
                let request = Request {
                    keys,
                    context: &[],
                    exclude_clips: &[],
                };
                generate(&index, &request, &settings).unwrap()
            };
            let (big, small) = (run(&adult), run(&child));
            assert!(small.gaps.iter().all(|g| g.method == Method::Library));
            let (big, small) = (big.positions(), small.positions());
            assert_eq!(big.len(), small.len());
            let mut worst: f64 = 0.0;
            for (b, c) in big.iter().zip(&small) {
                worst = worst.max(JointPositions(b.0.map(|p| p * s)).mean_distance(c));
            }
            assert!(
                worst < 1e-3,
                "cleanup {foot_cleanup}: the child's motion is off the adult's scaled by {worst} m"
            );
        }
    }
}
