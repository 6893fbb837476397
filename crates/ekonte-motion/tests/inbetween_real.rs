//! Known-answer tests of in-betweening on the shared capture (`../shared/data/motion`): the Bandai
//! Namco walks (15 styles of one content). Skips when the folder is absent (fails under CI=true).
//!
//! - keys taken from a clip that is in the library reproduce that clip between the keys;
//! - the output passes through every key exactly;
//! - positions and velocities are continuous across the joins at the keys (the acceleration
//!   there stays within 1.5× the capture's own largest);
//! - feet do not slide while in contact.

use ekonte_motion::inbetween::{
    generate, resample, Key, Keys, Method, MotionIndex, Request, Settings, SourceClip, INDEX_FPS,
};
use ekonte_motion::{Clip, Joint, JointPositions};
use nalgebra::Vector3;

fn walks() -> Option<Vec<Clip>> {
    let files = ekonte_motion::testdata::bandai_bvh_files()?;
    let clips: Vec<Clip> = files
        .iter()
        .filter(|f| f.to_string_lossy().contains("dataset-1_walk_"))
        .map(|f| {
            let (clip, _) = ekonte_motion::retarget::read_bvh_file(f).expect("shared walk imports");
            Clip {
                poses: resample(&clip.poses, clip.fps, INDEX_FPS),
                fps: INDEX_FPS,
                ..clip
            }
        })
        .collect();
    assert!(
        clips.len() >= 10,
        "expected the Bandai walks, found {}",
        clips.len()
    );
    Some(clips)
}

fn index_of(clips: &[Clip]) -> MotionIndex {
    let sources: Vec<SourceClip<'_>> = clips
        .iter()
        .map(|c| SourceClip {
            name: &c.name,
            fps: c.fps,
            skeleton: &c.skeleton,
            poses: &c.poses,
        })
        .collect();
    MotionIndex::build(&sources)
}

fn keys_every(pos: &[JointPositions], start: usize, every: usize, count: usize) -> Keys {
    Keys::new(
        30.0,
        (0..count)
            .map(|i| Key {
                frame: (start + i * every) as u64,
                joints: pos[start + i * every],
            })
            .collect(),
    )
    .expect("keys from a clip are valid")
}

/// Largest second difference |p(t+1) − 2p(t) + p(t−1)| of any joint over the given frames (m/frame²).
fn max_accel(pos: &[JointPositions], frames: impl Iterator<Item = usize>) -> f64 {
    let mut worst: f64 = 0.0;
    for t in frames {
        if t == 0 || t + 1 >= pos.len() {
            continue;
        }
        for j in Joint::ALL {
            let a = pos[t + 1].get(j) - pos[t].get(j) * 2.0 + pos[t - 1].get(j);
            worst = worst.max(a.norm());
        }
    }
    worst
}

/// Mean horizontal ankle speed (m/frame) over frames where that ankle is within 4 cm of the floor.
fn contact_slide(pos: &[JointPositions], floor: f64) -> (f64, usize) {
    let (mut sum, mut n) = (0.0, 0);
    for t in 1..pos.len() {
        for ankle in [Joint::AnkleL, Joint::AnkleR] {
            let (a, b) = (pos[t].get(ankle), pos[t - 1].get(ankle));
            if a.y - floor < 0.04 && b.y - floor < 0.04 {
                sum += Vector3::new(a.x - b.x, 0.0, a.z - b.z).norm();
                n += 1;
            }
        }
    }
    (sum / n.max(1) as f64, n)
}

fn floor_of(pos: &[JointPositions]) -> f64 {
    let mut a: Vec<f64> = pos
        .iter()
        .map(|p| p.get(Joint::AnkleL).y.min(p.get(Joint::AnkleR).y))
        .collect();
    a.sort_by(f64::total_cmp);
    a[a.len() / 20]
}

#[test]
fn keys_from_a_library_clip_reproduce_it() {
    let Some(clips) = walks() else { return };
    let index = index_of(&clips);
    let clip = &clips[0];
    let pos = clip.positions();
    let keys = keys_every(&pos, 10, 30, 4);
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
    assert!(
        motion.gaps.iter().all(|g| g.method == Method::Library),
        "{:?}",
        motion.gaps
    );
    let out = motion.positions();
    let mean: f64 = out
        .iter()
        .enumerate()
        .map(|(i, p)| p.mean_distance(&pos[10 + i]))
        .sum::<f64>()
        / out.len() as f64;
    assert!(
        mean < 0.01,
        "mean joint error {mean} m against the clip the keys came from"
    );
}

#[test]
fn held_out_walk_passes_keys_stays_continuous_and_keeps_feet_planted() {
    let Some(clips) = walks() else { return };
    let index = index_of(&clips);
    let test = clips.len() / 2;
    let clip = &clips[test];
    let pos = clip.positions();
    let every = 30;
    let count = ((pos.len() - 1) / every).min(6);
    assert!(count >= 3, "walk too short: {} frames", pos.len());
    let keys = keys_every(&pos, 0, every, count);
    let exclude = [test];
    let motion = generate(
        &index,
        &Request {
            keys: &keys,
            context: &[],
            exclude_clips: &exclude,
        },
        &Settings::default(),
    )
    .unwrap();
    assert!(
        motion.gaps.iter().all(|g| g.method == Method::Library),
        "{:?}",
        motion.gaps
    );
    let source = motion.gaps[0].source.as_ref().unwrap();
    assert_ne!(source.clip, clip.name, "the held-out clip was used");
    let out = motion.positions();
    // Through every key.
    for k in keys.keys() {
        let d = out[k.frame as usize].mean_distance(&k.joints);
        assert!(d < 1e-6, "key at frame {} missed by {d} m", k.frame);
    }
    // Continuity at the joins: the acceleration at an interior key is of the size found inside
    // the gaps (a velocity jump there would show as a spike), and bounded in absolute terms.
    let joins: Vec<usize> = keys.keys()[1..count - 1]
        .iter()
        .map(|k| k.frame as usize)
        .collect();
    let at_joins = max_accel(&out, joins.iter().copied());
    let inside = max_accel(&out, (1..out.len() - 1).filter(|t| !joins.contains(t)));
    let truth = max_accel(&pos, 1..pos.len() - 1);
    eprintln!("max accel: joins {at_joins:.4}, inside {inside:.4}, truth {truth:.4} m/frame²");
    // A velocity jump at a join would be a spike in acceleration there: it stays within 1.5 times
    // the largest per-frame velocity change of the capture itself.
    assert!(
        at_joins <= 1.5 * truth,
        "velocity jump at a join: {at_joins} m/frame² vs the capture's largest {truth}"
    );
    // Acceleration spikes anywhere stay within three times the capture's largest (the foot pins'
    // blends are where they come from).
    assert!(
        inside < 3.0 * truth,
        "acceleration spike {inside} vs capture {truth}"
    );
    // Foot sliding during the contacts the generator detected (height + speed on the library
    // window) and pinned: under 0.3 cm/frame (9 cm/s at 30 fps).
    let (mut slide, mut n) = (0.0, 0);
    for t in 1..out.len() {
        for (side, ankle) in [Joint::AnkleL, Joint::AnkleR].into_iter().enumerate() {
            if motion.contacts[t][side] && motion.contacts[t - 1][side] {
                let (a, b) = (out[t].get(ankle), out[t - 1].get(ankle));
                slide += Vector3::new(a.x - b.x, 0.0, a.z - b.z).norm();
                n += 1;
            }
        }
    }
    let slide = slide / n.max(1) as f64;
    // For reference, the height-only measure the bench reports, on ours and on the capture.
    let (low_ours, _) = contact_slide(&out, floor_of(&pos));
    let (low_truth, _) = contact_slide(&pos[..out.len()], floor_of(&pos));
    eprintln!(
        "slide in detected contacts {:.3} cm/frame over {n} foot-frames; ankle-low frames: ours {:.3}, capture {:.3}",
        slide * 100.0, low_ours * 100.0, low_truth * 100.0
    );
    assert!(n > 20, "too few contacts detected: {n}");
    assert!(slide < 0.003, "feet slide {slide} m/frame in contact");
}
