//! The glTF export passes the Khronos glTF validator (npm `gltf-validator`, run by
//! `web/tools/gltf-check/validate.mjs`). Skips with a message when that tool's `node_modules` is
//! missing, except under `CI=true`, where a missing validator is a failure.

use ekonte_motion::gltf::{to_glb, to_glb_scene, Animated};
use ekonte_motion::inbetween::{generate, Key, Keys, MotionIndex, Request, Settings, SourceClip};
use ekonte_motion::{Clip, Joint, Label, Pose, Skeleton};
use nalgebra::{UnitQuaternion, Vector3};
use std::path::Path;
use std::process::Command;

fn tool_dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../web/tools/gltf-check")
}

/// Runs the validator; `None` when it is not installed (and not under CI), else (passed, report).
fn run_validator(glb: &[u8], name: &str) -> Option<(bool, String)> {
    let dir = tool_dir();
    let ci = std::env::var("CI").map(|v| v == "true").unwrap_or(false);
    if !dir.join("node_modules/gltf-validator").is_dir() {
        if ci {
            panic!(
                "{}/node_modules is missing under CI=true: run `npm ci` there",
                dir.display()
            );
        }
        eprintln!(
            "skipping: {}/node_modules is missing (run `npm ci` there)",
            dir.display()
        );
        return None;
    }
    let tmp = std::env::temp_dir().join(format!("ekonte-gltf-{}-{name}.glb", std::process::id()));
    std::fs::write(&tmp, glb).expect("write temp .glb");
    let out = Command::new("node")
        .arg(dir.join("validate.mjs"))
        .arg(&tmp)
        .output()
        .expect("run node (is Node.js installed?)");
    let _ = std::fs::remove_file(&tmp);
    let report = String::from_utf8_lossy(&out.stdout).to_string();
    let summary = String::from_utf8_lossy(&out.stderr).to_string();
    Some((out.status.success(), format!("{summary}\n{report}")))
}

/// Loads the file with three.js's GLTFLoader (`load-three.mjs`); returns its summary JSON.
fn load_in_three(glb: &[u8], name: &str) -> Option<String> {
    let dir = tool_dir();
    if !dir.join("node_modules/three").is_dir() {
        let ci = std::env::var("CI").map(|v| v == "true").unwrap_or(false);
        if ci {
            panic!(
                "{}/node_modules/three is missing under CI=true: run `npm ci` there",
                dir.display()
            );
        }
        eprintln!(
            "skipping: {}/node_modules/three is missing (run `npm ci` there)",
            dir.display()
        );
        return None;
    }
    let tmp = std::env::temp_dir().join(format!("ekonte-three-{}-{name}.glb", std::process::id()));
    std::fs::write(&tmp, glb).expect("write temp .glb");
    let out = Command::new("node")
        .arg(dir.join("load-three.mjs"))
        .arg(&tmp)
        .output()
        .expect("run node");
    let _ = std::fs::remove_file(&tmp);
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "three.js did not load it: {}{stdout}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(stdout)
}

fn validate(glb: &[u8], name: &str) -> Option<String> {
    let (ok, report) = run_validator(glb, name)?;
    assert!(ok, "validator reported errors: {report}");
    Some(report)
}

fn walk_clip(frames: usize) -> Clip {
    let mut poses = Vec::new();
    for f in 0..frames {
        let t = f as f64 / 30.0;
        let mut p = Pose::rest();
        p.root = Vector3::new(0.0, 0.93, 1.1 * t);
        let s = 0.5 * (std::f64::consts::TAU * t).sin();
        p.rotations[Joint::HipL.index()] = UnitQuaternion::from_euler_angles(-s, 0.0, 0.0);
        p.rotations[Joint::HipR.index()] = UnitQuaternion::from_euler_angles(s, 0.0, 0.0);
        p.rotations[Joint::KneeL.index()] =
            UnitQuaternion::from_euler_angles(0.3 + 0.3 * s, 0.0, 0.0);
        p.rotations[Joint::ShoulderL.index()] = UnitQuaternion::from_euler_angles(0.0, 0.0, -1.2);
        p.rotations[Joint::ShoulderR.index()] = UnitQuaternion::from_euler_angles(0.0, 0.0, 1.2);
        // A full turn of the pelvis over the clip, to exercise quaternion hemispheres.
        p.rotations[0] =
            UnitQuaternion::from_euler_angles(0.0, std::f64::consts::TAU * t / 2.0, 0.0);
        poses.push(p);
    }
    Clip {
        name: "walk".into(),
        label: Label::new("walk", None),
        fps: 30.0,
        skeleton: Skeleton::standard(),
        poses,
    }
}

#[test]
fn exported_clip_passes_the_khronos_validator() {
    let clip = walk_clip(90);
    let Some(report) = validate(&to_glb(&clip), "clip") else {
        return;
    };
    assert!(report.contains("\"numErrors\": 0"), "{report}");
    // The animation and skin were seen by the validator.
    assert!(report.contains("\"animationCount\": 1"), "{report}");
    assert!(report.contains("\"hasSkins\": true"), "{report}");
    assert!(report.contains("\"numWarnings\": 0"), "{report}");
    // three.js loads it as a skinned mesh with all fifteen bones and one clip of 3 s.
    if let Some(summary) = load_in_three(&to_glb(&clip), "three") {
        eprintln!("three.js: {summary}");
        let v: serde_json::Value = serde_json::from_str(&summary).unwrap();
        assert_eq!(v["skinned"], 1, "{summary}");
        assert_eq!(v["bones"], 15, "{summary}");
        assert_eq!(v["clips"][0]["tracks"], 16, "{summary}");
        let d = v["clips"][0]["duration"].as_f64().unwrap();
        assert!((d - 89.0 / 30.0).abs() < 1e-3, "{summary}");
    }
    // And the tool does fail on a broken file: the same bytes with a wrong total length.
    let mut broken = to_glb(&clip);
    broken[8] ^= 0x40;
    let (ok, report) = run_validator(&broken, "broken").expect("validator present");
    assert!(!ok, "a corrupted .glb passed: {report}");
}

#[test]
fn exported_inbetween_and_a_single_frame_pass_the_validator() {
    let clip = walk_clip(120);
    let index = MotionIndex::build(&[SourceClip {
        name: "walk",
        fps: 30.0,
        skeleton: &clip.skeleton,
        poses: &clip.poses,
    }]);
    let keys = Keys::new(
        30.0,
        [10usize, 40, 70]
            .iter()
            .map(|&f| Key {
                frame: f as u64,
                joints: clip.skeleton.forward(&clip.poses[f]),
            })
            .collect(),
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
    if validate(&to_glb(&motion), "inbetween").is_none() {
        return;
    }
    let one = Clip {
        poses: clip.poses[..1].to_vec(),
        ..clip
    };
    validate(&to_glb(&one), "single");
}

#[test]
fn two_characters_in_one_scene_pass_the_validator_and_load_in_three() {
    let ann = walk_clip(60);
    let mut bob = walk_clip(45);
    for p in bob.poses.iter_mut() {
        p.root.x += 1.5;
    }
    let glb = to_glb_scene(&[
        ("ann", &ann as &dyn Animated),
        ("bob", &bob as &dyn Animated),
    ]);
    let Some(report) = validate(&glb, "scene") else {
        return;
    };
    assert!(report.contains("\"numWarnings\": 0"), "{report}");
    if let Some(summary) = load_in_three(&glb, "scene-three") {
        let v: serde_json::Value = serde_json::from_str(&summary).unwrap();
        assert_eq!(v["skinned"], 2, "{summary}");
        assert_eq!(v["bones"], 30, "{summary}");
        assert_eq!(v["clips"][0]["tracks"], 32, "{summary}");
    }
}
