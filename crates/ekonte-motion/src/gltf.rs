//! glTF 2.0 binary (.glb) export of motion on the canonical skeleton.
//!
//! Follows the Khronos glTF 2.0 specification (§3.7 skins, §3.11 animations, §4.4 GLB):
//! - one node per canonical joint in the body's tree, translated by its skeleton offset, unrotated
//!   in the bind pose (the canonical rest pose);
//! - a skin over those nodes whose inverse bind matrices undo each joint's rest transform (a pure
//!   translation, since rest rotations are the identity);
//! - a simple mesh so viewers show the body: one box per bone (parent → child) and one per leaf
//!   (head, hands, feet), each weighted fully to the joint whose rotation moves it;
//! - several characters ([`to_glb_scene`], [`storyboard_to_glb`]) each get their own nodes (names
//!   prefixed by the character), skin and mesh in one scene;
//! - one animation: the pelvis translation and every joint's rotation, sampled per frame with
//!   LINEAR interpolation (quaternions kept on one hemisphere so the slerp takes the short way);
//! - accessors carry exact float32 `min`/`max` where the specification requires them (positions,
//!   animation inputs) and also on the animation outputs; buffer views of vertex and index data
//!   carry their `target`; every chunk and buffer view is 4-byte aligned.

use crate::body::{Joint, Pose, Skeleton, JOINT_COUNT};
use crate::clip::Clip;
use crate::inbetween::Motion;
use nalgebra::Vector3;
use serde_json::{json, Value};

/// Anything with a skeleton, a frame rate and poses.
pub trait Animated {
    fn skeleton(&self) -> &Skeleton;
    fn fps(&self) -> f64;
    fn poses(&self) -> &[Pose];
}

impl Animated for Clip {
    fn skeleton(&self) -> &Skeleton {
        &self.skeleton
    }
    fn fps(&self) -> f64 {
        self.fps
    }
    fn poses(&self) -> &[Pose] {
        &self.poses
    }
}

impl Animated for Motion {
    fn skeleton(&self) -> &Skeleton {
        &self.skeleton
    }
    fn fps(&self) -> f64 {
        self.fps
    }
    fn poses(&self) -> &[Pose] {
        &self.poses
    }
}

const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const FLOAT: u32 = 5126;
const UNSIGNED_SHORT: u32 = 5123;
const UNSIGNED_BYTE: u32 = 5121;

/// The binary chunk and the JSON descriptions of its views and accessors, built together.
#[derive(Default)]
struct Builder {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Builder {
    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut v = json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.bin.extend_from_slice(bytes);
        self.views.push(v);
        self.views.len() - 1
    }

    /// A float accessor over `values` grouped by `width` (1 SCALAR, 3 VEC3, 4 VEC4, 16 MAT4).
    fn floats(
        &mut self,
        values: &[f32],
        width: usize,
        target: Option<u32>,
        min_max: bool,
    ) -> usize {
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let view = self.view(&bytes, target);
        let kind = match width {
            1 => "SCALAR",
            3 => "VEC3",
            4 => "VEC4",
            _ => "MAT4",
        };
        let mut a = json!({
            "bufferView": view, "componentType": FLOAT, "count": values.len() / width, "type": kind
        });
        if min_max && !values.is_empty() {
            let mut lo = vec![f32::INFINITY; width];
            let mut hi = vec![f32::NEG_INFINITY; width];
            for c in values.chunks(width) {
                for k in 0..width {
                    lo[k] = lo[k].min(c[k]);
                    hi[k] = hi[k].max(c[k]);
                }
            }
            a["min"] = json!(lo);
            a["max"] = json!(hi);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }
}

/// Eight corners of a box around the segment `a`→`b` with half-width `w`, as 24 vertices (four
/// per face, for flat normals) and 36 indices, counter-clockwise seen from outside.
fn bone_box(
    a: Vector3<f64>,
    b: Vector3<f64>,
    w: f64,
    out_pos: &mut Vec<[f32; 3]>,
    out_nrm: &mut Vec<[f32; 3]>,
    out_idx: &mut Vec<u16>,
) {
    let d = b - a;
    let axis = d.try_normalize(1e-9).unwrap_or(Vector3::y());
    let helper = if axis.y.abs() < 0.9 {
        Vector3::y()
    } else {
        Vector3::x()
    };
    let u = axis.cross(&helper).normalize();
    let v = axis.cross(&u);
    // Box frame (u, v, axis) is right-handed: u × v = axis.
    let corner = |su: f64, sv: f64, end: f64| a + d * end + u * (su * w) + v * (sv * w);
    // Each face: outward normal and its four corners counter-clockwise around the normal.
    let faces: [(Vector3<f64>, [Vector3<f64>; 4]); 6] = [
        (
            u,
            [
                corner(1., -1., 0.),
                corner(1., 1., 0.),
                corner(1., 1., 1.),
                corner(1., -1., 1.),
            ],
        ),
        (
            -u,
            [
                corner(-1., 1., 0.),
                corner(-1., -1., 0.),
                corner(-1., -1., 1.),
                corner(-1., 1., 1.),
            ],
        ),
        (
            v,
            [
                corner(1., 1., 0.),
                corner(-1., 1., 0.),
                corner(-1., 1., 1.),
                corner(1., 1., 1.),
            ],
        ),
        (
            -v,
            [
                corner(-1., -1., 0.),
                corner(1., -1., 0.),
                corner(1., -1., 1.),
                corner(-1., -1., 1.),
            ],
        ),
        (
            axis,
            [
                corner(-1., -1., 1.),
                corner(1., -1., 1.),
                corner(1., 1., 1.),
                corner(-1., 1., 1.),
            ],
        ),
        (
            -axis,
            [
                corner(-1., -1., 0.),
                corner(-1., 1., 0.),
                corner(1., 1., 0.),
                corner(1., -1., 0.),
            ],
        ),
    ];
    for (n, quad) in faces {
        let base = out_pos.len() as u16;
        for c in quad {
            out_pos.push([c.x as f32, c.y as f32, c.z as f32]);
            out_nrm.push([n.x as f32, n.y as f32, n.z as f32]);
        }
        out_idx.extend([base, base + 1, base + 2, base, base + 2, base + 3]);
    }
}

/// The motion as a .glb file.
pub fn to_glb(motion: &impl Animated) -> Vec<u8> {
    to_glb_scene(&[("", motion as &dyn Animated)])
}

/// A storyboard's motion, every character in one scene.
pub fn storyboard_to_glb(board: &crate::timeline::StoryboardMotion) -> Vec<u8> {
    let characters: Vec<(&str, &dyn Animated)> = board
        .characters
        .iter()
        .map(|c| (c.character.as_str(), &c.motion as &dyn Animated))
        .collect();
    to_glb_scene(&characters)
}

/// Several characters in one .glb (a storyboard's animatic): each has its own joint nodes
/// (named `<name>_<joint>`), skin and mesh, and one animation moves them all.
pub fn to_glb_scene(characters: &[(&str, &dyn Animated)]) -> Vec<u8> {
    let mut b = Builder::default();
    let mut nodes: Vec<Value> = Vec::new();
    let mut meshes: Vec<Value> = Vec::new();
    let mut skins: Vec<Value> = Vec::new();
    let mut scene_nodes: Vec<usize> = Vec::new();
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    for (name, motion) in characters {
        let skeleton = motion.skeleton();
        let poses = motion.poses();
        let fps = if motion.fps().is_finite() && motion.fps() > 0.0 {
            motion.fps()
        } else {
            30.0
        };
        let rest = skeleton.rest_positions();

        // Mesh: bones and leaves, each skinned to one joint.
        let (mut pos, mut nrm, mut idx, mut owner) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let size = crate::inbetween::body_size(skeleton).max(0.1);
        for j in Joint::ALL {
            let width = match j {
                Joint::Neck => 0.09,
                Joint::HipL | Joint::HipR | Joint::ShoulderL | Joint::ShoulderR => 0.025,
                _ => 0.035,
            } * size
                / 1.38;
            if let Some(p) = j.parent() {
                let before = pos.len();
                bone_box(
                    rest.get(p),
                    rest.get(j),
                    width,
                    &mut pos,
                    &mut nrm,
                    &mut idx,
                );
                owner.extend(std::iter::repeat_n(p.index() as u8, pos.len() - before));
            }
            let has_child = Joint::ALL.iter().any(|c| c.parent() == Some(j));
            if !has_child {
                // A leaf's own part (skull, hand, foot) along its bone, or forward for the feet.
                let dir = match j {
                    Joint::AnkleL | Joint::AnkleR => Vector3::new(0.0, -0.3, 1.0).normalize(),
                    _ => skeleton.offsets[j.index()]
                        .try_normalize(1e-9)
                        .unwrap_or(Vector3::y()),
                };
                let len = if j == Joint::Head { 0.2 } else { 0.12 } * size / 1.38;
                let w = if j == Joint::Head { 0.08 } else { 0.035 } * size / 1.38;
                let before = pos.len();
                bone_box(
                    rest.get(j),
                    rest.get(j) + dir * len,
                    w,
                    &mut pos,
                    &mut nrm,
                    &mut idx,
                );
                owner.extend(std::iter::repeat_n(j.index() as u8, pos.len() - before));
            }
        }
        let flat = |v: &[[f32; 3]]| v.iter().flatten().copied().collect::<Vec<f32>>();
        let a_pos = b.floats(&flat(&pos), 3, Some(ARRAY_BUFFER), true);
        let a_nrm = b.floats(&flat(&nrm), 3, Some(ARRAY_BUFFER), false);
        let joints_bytes: Vec<u8> = owner.iter().flat_map(|&o| [o, 0, 0, 0]).collect();
        let v_joints = b.view(&joints_bytes, Some(ARRAY_BUFFER));
        b.accessors.push(json!({
        "bufferView": v_joints, "componentType": UNSIGNED_BYTE, "count": owner.len(), "type": "VEC4"
    }));
        let a_joints = b.accessors.len() - 1;
        let weights: Vec<f32> = owner.iter().flat_map(|_| [1.0, 0.0, 0.0, 0.0]).collect();
        let a_weights = b.floats(&weights, 4, Some(ARRAY_BUFFER), false);
        let idx_bytes: Vec<u8> = idx.iter().flat_map(|i| i.to_le_bytes()).collect();
        let v_idx = b.view(&idx_bytes, Some(ELEMENT_ARRAY_BUFFER));
        b.accessors.push(json!({
        "bufferView": v_idx, "componentType": UNSIGNED_SHORT, "count": idx.len(), "type": "SCALAR",
        "min": [idx.iter().min().copied().unwrap_or(0)], "max": [idx.iter().max().copied().unwrap_or(0)]
    }));
        let a_idx = b.accessors.len() - 1;

        // Skin: inverse bind matrices (column-major) undo each joint's rest translation.
        let mut ibm = Vec::with_capacity(16 * JOINT_COUNT);
        for j in Joint::ALL {
            let p = rest.get(j);
            ibm.extend([1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
            ibm.extend([-p.x as f32, -p.y as f32, -p.z as f32, 1.0]);
        }
        let a_ibm = b.floats(&ibm, 16, None, false);

        // Animation.
        let n = poses.len().max(1);
        let times: Vec<f32> = (0..n).map(|i| (i as f64 / fps) as f32).collect();
        let a_time = b.floats(&times, 1, None, true);
        let rest_pose = [Pose::rest()];
        let frames: &[Pose] = if poses.is_empty() { &rest_pose } else { poses };
        let root: Vec<f32> = frames
            .iter()
            .flat_map(|p| [p.root.x as f32, p.root.y as f32, p.root.z as f32])
            .collect();
        let a_root = b.floats(&root, 3, None, true);
        samplers.push(json!({"input": a_time, "output": a_root, "interpolation": "LINEAR"}));
        let base = nodes.len();
        channels.push(
            json!({"sampler": samplers.len() - 1, "target": {"node": base, "path": "translation"}}),
        );
        for j in Joint::ALL {
            let mut q: Vec<f32> = Vec::with_capacity(4 * n);
            let mut prev: Option<nalgebra::Vector4<f64>> = None;
            for p in frames {
                let mut c = p.rotations[j.index()].into_inner().coords;
                if prev.is_some_and(|pr| pr.dot(&c) < 0.0) {
                    c = -c;
                }
                prev = Some(c);
                let c = c.normalize();
                q.extend([c.x as f32, c.y as f32, c.z as f32, c.w as f32]);
            }
            let a = b.floats(&q, 4, None, true);
            samplers.push(json!({"input": a_time, "output": a, "interpolation": "LINEAR"}));
            channels.push(json!({"sampler": samplers.len() - 1, "target": {"node": base + j.index(), "path": "rotation"}}));
        }

        // Nodes: joints in canonical order, then the skinned mesh at the scene root.
        for j in Joint::ALL {
            let t = if j.parent().is_none() {
                frames[0].root
            } else {
                skeleton.offsets[j.index()]
            };
            let children: Vec<usize> = Joint::ALL
                .iter()
                .filter(|c| c.parent() == Some(j))
                .map(|c| base + c.index())
                .collect();
            let node_name = if name.is_empty() {
                j.name().to_string()
            } else {
                format!("{name}_{}", j.name())
            };
            let mut node =
                json!({"name": node_name, "translation": [t.x as f32, t.y as f32, t.z as f32]});
            if !children.is_empty() {
                node["children"] = json!(children);
            }
            nodes.push(node);
        }
        let body_name = if name.is_empty() {
            "body".to_string()
        } else {
            name.to_string()
        };
        nodes.push(json!({"name": body_name, "mesh": meshes.len(), "skin": skins.len()}));
        scene_nodes.push(base + Joint::Pelvis.index());
        scene_nodes.push(nodes.len() - 1);
        meshes.push(json!({"name": body_name, "primitives": [{
        "attributes": {"POSITION": a_pos, "NORMAL": a_nrm, "JOINTS_0": a_joints, "WEIGHTS_0": a_weights},
        "indices": a_idx, "mode": 4, "material": 0
    }]}));
        skins.push(
            json!({"name": body_name, "joints": (base..base + JOINT_COUNT).collect::<Vec<_>>(),
                      "inverseBindMatrices": a_ibm, "skeleton": base + Joint::Pelvis.index()}),
        );
    }
    while !b.bin.len().is_multiple_of(4) {
        b.bin.push(0);
    }
    let doc = json!({
        "asset": {"version": "2.0", "generator": "ekonte"},
        "scene": 0,
        "scenes": [{"name": "ekonte", "nodes": scene_nodes}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": [{"name": "figure", "pbrMetallicRoughness": {
            "baseColorFactor": [0.8, 0.8, 0.85, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.8
        }}],
        "skins": skins,
        "animations": [{"name": "motion", "samplers": samplers, "channels": channels}],
        "buffers": [{"byteLength": b.bin.len()}],
        "bufferViews": b.views,
        "accessors": b.accessors,
    });
    // A JSON value of plain numbers and strings always serialises.
    let mut text = serde_json::to_vec(&doc).unwrap_or_default();
    while !text.len().is_multiple_of(4) {
        text.push(b' ');
    }
    let total = 12 + 8 + text.len() + 8 + b.bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(text.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&text);
    out.extend_from_slice(&(b.bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&b.bin);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn u32_at(b: &[u8], at: usize) -> u32 {
        u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
    }

    #[test]
    fn glb_layout_is_aligned_and_the_json_describes_the_skeleton_and_animation() {
        let poses = crate::inbetween::tests::synthetic_walk(10, 30.0, 1.0, 0.2);
        let clip = Clip {
            name: "walk".into(),
            label: crate::clip::Label::new("walk", None),
            fps: 30.0,
            skeleton: Skeleton::standard(),
            poses,
        };
        let glb = to_glb(&clip);
        assert_eq!(&glb[0..4], b"glTF");
        assert_eq!(u32_at(&glb, 4), 2);
        assert_eq!(u32_at(&glb, 8) as usize, glb.len());
        let json_len = u32_at(&glb, 12) as usize;
        assert_eq!(json_len % 4, 0);
        assert_eq!(&glb[16..20], b"JSON");
        let doc: Value = serde_json::from_slice(&glb[20..20 + json_len]).unwrap();
        let bin_at = 20 + json_len;
        assert_eq!(&glb[bin_at + 4..bin_at + 8], b"BIN\0");
        assert_eq!(u32_at(&glb, bin_at) as usize, glb.len() - bin_at - 8);
        assert_eq!(
            doc["skins"][0]["joints"].as_array().unwrap().len(),
            JOINT_COUNT
        );
        assert_eq!(
            doc["animations"][0]["channels"].as_array().unwrap().len(),
            JOINT_COUNT + 1
        );
        for v in doc["bufferViews"].as_array().unwrap() {
            assert_eq!(v["byteOffset"].as_u64().unwrap() % 4, 0);
        }
        let time = &doc["accessors"][doc["animations"][0]["samplers"][0]["input"]
            .as_u64()
            .unwrap() as usize];
        assert_eq!(time["count"], 10);
        assert!((time["max"][0].as_f64().unwrap() - 9.0 / 30.0).abs() < 1e-6);
    }
}
