//! In-betweening benchmark: leave-one-out over the shared capture (`../shared/data/motion`).
//!
//! Every clip is retargeted to the canonical body and resampled to 30 fps. For each test clip the
//! library is every *other* clip and its left–right mirror (`MotionIndex::build_mirrored`; the test
//! clip and its mirror are both excluded from the search). Two protocols:
//! - (a) LaFAN1 (Harvey et al. 2020, §6.1): 10 context frames, a transition of 5, 15, 30 or 45
//!   frames, one target frame; windows every `STRIDE` frames.
//! - (b) storyboard keys: one key pose every 1 s or every 2 s over `STORY_SECONDS` s, no context.
//!
//! Metrics, on the transition (non-key) frames only:
//! - L2P: joint positions in the frame of the root at the last context frame (protocol b: the first
//!   key) — translated to it and turned by its heading — normalised per joint coordinate by the
//!   mean and standard deviation of those coordinates over all windows' ground truth, then the L2
//!   norm of the normalised 45-vector per frame, averaged over frames and windows (Harvey et al.'s
//!   `benchmarks.py` definition, with this data set's statistics instead of LaFAN1's training set);
//! - mean joint error (MPJPE) in mm;
//! - foot skate: mean horizontal ankle speed in cm/frame (at 30 fps) over the frames where that
//!   ankle is within 4 cm of its clip's floor (5th percentile of the lower ankle's height).
//!
//! The same windows are scored for ours (library), Interp and Zero-Velocity, and for the ground
//! truth's own foot skate. A last row times the generation of 10 s of motion (keys every 1 s) from a
//! library of at least one hour (the capture repeated and indexed with its mirrors).
//!
//! Run: `cargo bench -p ekonte-motion --bench inbetween` (env `INBETWEEN_MAX_CLIPS=N` for a quick run).

use ekonte_motion::baselines::{interp, zero_velocity};
use ekonte_motion::inbetween::{
    generate, heading, resample, Key, Keys, Method, MotionIndex, Request, Settings, SourceClip,
    INDEX_FPS,
};
use ekonte_motion::{Clip, Joint, JointPositions, Pose, JOINT_COUNT};
use nalgebra::{UnitQuaternion, Vector3};
use std::time::Instant;

const CONTEXT: usize = 10;
const GAPS: [usize; 4] = [5, 15, 30, 45];
const STRIDE: usize = 40;
const STORY_SECONDS: usize = 6;

/// One window's predicted and true positions on the transition frames, plus its frame of
/// reference.
struct Scored {
    pred: Vec<JointPositions>,
    truth: Vec<JointPositions>,
    /// Positions of the frame just before each transition frame, for the skate speed.
    pred_prev: Vec<JointPositions>,
    origin: Vector3<f64>,
    heading: f64,
    floor: f64,
}

#[derive(Default, Clone)]
struct Tally {
    frames: usize,
    root_err: f64,
    joint_err: f64,
    l2p_sum: f64,
    windows: usize,
    skate: f64,
    contact: usize,
}

fn local(p: &JointPositions, origin: &Vector3<f64>, heading: f64) -> [f64; 3 * JOINT_COUNT] {
    let unturn = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -heading);
    let mut out = [0.0; 3 * JOINT_COUNT];
    for j in Joint::ALL {
        let mut d = p.get(j) - origin;
        d.y = p.get(j).y;
        let v = unturn * d;
        out[3 * j.index()] = v.x;
        out[3 * j.index() + 1] = v.y;
        out[3 * j.index() + 2] = v.z;
    }
    out
}

fn floor_of(positions: &[JointPositions]) -> f64 {
    let mut a: Vec<f64> = positions
        .iter()
        .map(|p| p.get(Joint::AnkleL).y.min(p.get(Joint::AnkleR).y))
        .collect();
    a.sort_by(f64::total_cmp);
    a.get(a.len() / 20).copied().unwrap_or(0.0)
}

/// Accumulates one window; `stats` gives mean and std per coordinate for L2P.
fn score(t: &mut Tally, s: &Scored, stats: &([f64; 45], [f64; 45])) {
    let mut l2p = 0.0;
    for (i, (p, g)) in s.pred.iter().zip(&s.truth).enumerate() {
        t.joint_err += p.mean_distance(g);
        t.root_err += (p.get(Joint::Pelvis) - g.get(Joint::Pelvis)).norm();
        let lp = local(p, &s.origin, s.heading);
        let lg = local(g, &s.origin, s.heading);
        let mut sq = 0.0;
        for k in 0..45 {
            let d = (lp[k] - lg[k]) / stats.1[k];
            sq += d * d;
        }
        l2p += sq.sqrt();
        for ankle in [Joint::AnkleL, Joint::AnkleR] {
            let a = p.get(ankle);
            if a.y - s.floor < 0.04 {
                let b = s.pred_prev[i].get(ankle);
                t.skate += Vector3::new(a.x - b.x, 0.0, a.z - b.z).norm() * 100.0;
                t.contact += 1;
            }
        }
    }
    t.frames += s.pred.len();
    t.l2p_sum += l2p / s.pred.len().max(1) as f64;
    t.windows += 1;
}

fn stats_of(windows: &[Scored]) -> ([f64; 45], [f64; 45]) {
    let mut mean = [0.0; 45];
    let mut sq = [0.0; 45];
    let mut n = 0.0;
    for w in windows {
        for g in &w.truth {
            let l = local(g, &w.origin, w.heading);
            for k in 0..45 {
                mean[k] += l[k];
                sq[k] += l[k] * l[k];
            }
            n += 1.0;
        }
    }
    let mut std = [1.0; 45];
    for k in 0..45 {
        mean[k] /= n;
        std[k] = (sq[k] / n - mean[k] * mean[k]).max(0.0).sqrt().max(1e-3);
    }
    (mean, std)
}

fn sources(clips: &[Clip]) -> Vec<SourceClip<'_>> {
    clips
        .iter()
        .map(|c| SourceClip {
            name: &c.name,
            fps: c.fps,
            skeleton: &c.skeleton,
            poses: &c.poses,
        })
        .collect()
}

fn main() {
    let Some(files) = ekonte_motion::testdata::all_bvh_files() else {
        return;
    };
    let max_clips: usize = std::env::var("INBETWEEN_MAX_CLIPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(usize::MAX);
    let t_load = Instant::now();
    let mut clips: Vec<Clip> = Vec::new();
    for f in files.iter() {
        match ekonte_motion::retarget::read_bvh_file(f) {
            Ok((clip, _)) => {
                let poses = resample(&clip.poses, clip.fps, INDEX_FPS);
                clips.push(Clip {
                    fps: INDEX_FPS,
                    poses,
                    ..clip
                });
            }
            Err(e) => eprintln!("skipping {e}"),
        }
    }
    let total_frames: usize = clips.iter().map(|c| c.poses.len()).sum();
    println!(
        "loaded {} clips, {} frames at 30 fps ({:.1} min) in {:.1} s",
        clips.len(),
        total_frames,
        total_frames as f64 / INDEX_FPS / 60.0,
        t_load.elapsed().as_secs_f64()
    );
    let t_index = Instant::now();
    // Every clip and its mirror; a test clip leaves out both.
    let index = MotionIndex::build_mirrored(&sources(&clips));
    println!(
        "index of {} frames built in {:.2} s",
        index.frames(),
        t_index.elapsed().as_secs_f64()
    );
    // `INBETWEEN_SETTINGS='{"blend_windows": 8, …}'` overrides the defaults for experiments.
    let settings: Settings = match std::env::var("INBETWEEN_SETTINGS") {
        Ok(text) => {
            let mut v = serde_json::to_value(Settings::default()).expect("settings serialise");
            let o: serde_json::Value =
                serde_json::from_str(&text).expect("INBETWEEN_SETTINGS is JSON");
            if let (Some(v), Some(o)) = (v.as_object_mut(), o.as_object()) {
                for (k, x) in o {
                    v.insert(k.clone(), x.clone());
                }
            }
            serde_json::from_value(v).expect("INBETWEEN_SETTINGS fits Settings")
        }
        Err(_) => Settings::default(),
    };
    println!(
        "settings: {}",
        serde_json::to_string(&settings).unwrap_or_default()
    );
    let test_clips: Vec<usize> = (0..clips.len().min(max_clips)).collect();

    // Protocol (a).
    println!("\n(a) LaFAN1 protocol: 10 context frames, transition n, 1 target, 30 fps; leave-one-clip-out");
    println!(
        "{:>4} {:>7} | {:>14} {:>14} {:>14} | {:>10} {:>10} {:>10} | {:>8} {:>8} {:>8} {:>8} | {:>9}",
        "n", "windows", "L2P ours", "L2P interp", "L2P zerovel", "mm ours", "mm interp", "mm zerov",
        "skate o", "skate i", "skate z", "skate gt", "fallback"
    );
    let t_a = Instant::now();
    let mut gen_time = 0.0;
    let mut gen_frames = 0usize;
    let mut gen_windows = 0usize;
    for &n in &GAPS {
        let mut windows: Vec<[Scored; 4]> = Vec::new();
        let mut is_cmu: Vec<bool> = Vec::new();
        let mut fallbacks = 0;
        for &c in &test_clips {
            let clip = &clips[c];
            let exclude = index.clip_ids(&clip.name);
            let pos = clip.positions();
            let floor = floor_of(&pos);
            let need = CONTEXT + n + 1;
            let mut start = 0;
            while start + need <= clip.poses.len() {
                let last = start + CONTEXT - 1;
                let target = last + n + 1;
                let keys = Keys::new(
                    30.0,
                    vec![
                        Key {
                            frame: last as u64,
                            joints: pos[last],
                        },
                        Key {
                            frame: target as u64,
                            joints: pos[target],
                        },
                    ],
                )
                .expect("keys from a clip are valid");
                let t0 = Instant::now();
                let motion = generate(
                    &index,
                    &Request {
                        keys: &keys,
                        context: &pos[start..last],
                        exclude_clips: &exclude,
                    },
                    &settings,
                )
                .expect("generation from valid keys");
                gen_time += t0.elapsed().as_secs_f64();
                gen_frames += motion.poses.len();
                gen_windows += 1;
                fallbacks += motion
                    .gaps
                    .iter()
                    .filter(|g| g.method == Method::InterpFallback)
                    .count();
                let ours = motion.positions();
                let origin = pos[last].get(Joint::Pelvis);
                let h = heading(&pos[last]);
                let truth: Vec<JointPositions> = pos[last + 1..target].to_vec();
                let mk = |pred_all: Vec<JointPositions>| Scored {
                    pred: pred_all[1..n + 1].to_vec(),
                    truth: truth.clone(),
                    pred_prev: pred_all[0..n].to_vec(),
                    origin,
                    heading: h,
                    floor,
                };
                let fk = |ps: Vec<Pose>| {
                    ps.iter()
                        .map(|p| clip.skeleton.forward(p))
                        .collect::<Vec<_>>()
                };
                is_cmu.push(clip.label.style.is_none());
                windows.push([
                    mk(ours),
                    mk(fk(interp(&clip.poses[last], &clip.poses[target], n + 1))),
                    mk(fk(zero_velocity(&clip.poses[last], n + 1))),
                    mk(pos[last..=target].to_vec()),
                ]);
                start += STRIDE;
            }
        }
        let truth_windows: Vec<Scored> = windows
            .iter()
            .map(|w| Scored {
                pred: w[3].truth.clone(),
                truth: w[3].truth.clone(),
                pred_prev: Vec::new(),
                origin: w[3].origin,
                heading: w[3].heading,
                floor: w[3].floor,
            })
            .collect();
        let stats = stats_of(&truth_windows);
        let mut tallies = vec![Tally::default(); 4];
        for w in &windows {
            for (tally, scored) in tallies.iter_mut().zip(w) {
                score(tally, scored, &stats);
            }
        }
        let l2p = |t: &Tally| t.l2p_sum / t.windows.max(1) as f64;
        let mm = |t: &Tally| 1000.0 * t.joint_err / t.frames.max(1) as f64;
        let sk = |t: &Tally| t.skate / t.contact.max(1) as f64;
        println!(
            "{:>4} {:>7} | {:>14.3} {:>14.3} {:>14.3} | {:>10.1} {:>10.1} {:>10.1} | {:>8.2} {:>8.2} {:>8.2} {:>8.2} | {:>4}/{:<4}",
            n, windows.len(),
            l2p(&tallies[0]), l2p(&tallies[1]), l2p(&tallies[2]),
            mm(&tallies[0]), mm(&tallies[1]), mm(&tallies[2]),
            sk(&tallies[0]), sk(&tallies[1]), sk(&tallies[2]), sk(&tallies[3]),
            fallbacks, windows.len()
        );
        let root = |t: &Tally| 1000.0 * t.root_err / t.frames.max(1) as f64;
        println!(
            "{:>12}   root (pelvis) error mm: ours {:.1}, interp {:.1}, zero-velocity {:.1}",
            "",
            root(&tallies[0]),
            root(&tallies[1]),
            root(&tallies[2])
        );
        // The same L2P split by data set (Bandai: 15 styles per content; CMU: mostly one take each).
        for (name, want) in [("Bandai", false), ("CMU", true)] {
            let mut t = vec![Tally::default(); 2];
            for (w, _) in windows.iter().zip(&is_cmu).filter(|(_, &c)| c == want) {
                score(&mut t[0], &w[0], &stats);
                score(&mut t[1], &w[1], &stats);
            }
            println!(
                "{:>12}   {name:<6} {} windows: L2P ours {:.3}, interp {:.3}",
                "",
                t[0].windows,
                l2p(&t[0]),
                l2p(&t[1])
            );
        }
    }
    println!(
        "(a) took {:.1} s; generation {:.2} ms per window on average ({gen_windows} windows, {gen_frames} frames)",
        t_a.elapsed().as_secs_f64(),
        1000.0 * gen_time / gen_windows.max(1) as f64
    );

    // Protocol (b).
    println!("\n(b) storyboard keys over {STORY_SECONDS} s, no context; leave-one-clip-out");
    println!(
        "{:>6} {:>7} | {:>14} {:>14} {:>14} | {:>10} {:>10} {:>10} | {:>8} {:>8} {:>8} {:>8} | {:>9}",
        "every", "windows", "L2P ours", "L2P interp", "L2P zerovel", "mm ours", "mm interp", "mm zerov",
        "skate o", "skate i", "skate z", "skate gt", "fallback"
    );
    for every in [30usize, 60] {
        let span = STORY_SECONDS * 30;
        let mut windows: Vec<[Scored; 4]> = Vec::new();
        let (mut fallbacks, mut gap_count) = (0, 0);
        for &c in &test_clips {
            let clip = &clips[c];
            let exclude = index.clip_ids(&clip.name);
            let pos = clip.positions();
            let floor = floor_of(&pos);
            let mut start = 0;
            while start + span < clip.poses.len() {
                let frames: Vec<usize> = (0..=span).step_by(every).map(|f| start + f).collect();
                let keys = Keys::new(
                    30.0,
                    frames
                        .iter()
                        .map(|&f| Key {
                            frame: f as u64,
                            joints: pos[f],
                        })
                        .collect(),
                )
                .expect("keys from a clip are valid");
                let motion = generate(
                    &index,
                    &Request {
                        keys: &keys,
                        context: &[],
                        exclude_clips: &exclude,
                    },
                    &settings,
                )
                .expect("generation from valid keys");
                fallbacks += motion
                    .gaps
                    .iter()
                    .filter(|g| g.method == Method::InterpFallback)
                    .count();
                gap_count += motion.gaps.len();
                let ours = motion.positions();
                let mut lin = vec![clip.poses[start]];
                let mut zero = vec![clip.poses[start]];
                for w in frames.windows(2) {
                    lin.extend(
                        interp(&clip.poses[w[0]], &clip.poses[w[1]], w[1] - w[0])
                            .into_iter()
                            .skip(1),
                    );
                    let mut z = zero_velocity(&clip.poses[w[0]], w[1] - w[0] - 1);
                    z.push(clip.poses[w[1]]);
                    zero.extend(z.into_iter().skip(1));
                }
                let fk = |ps: &[Pose]| {
                    ps.iter()
                        .map(|p| clip.skeleton.forward(p))
                        .collect::<Vec<_>>()
                };
                let origin = pos[start].get(Joint::Pelvis);
                let h = heading(&pos[start]);
                // Score the non-key frames only.
                let non_key: Vec<usize> = (1..span).filter(|i| i % every != 0).collect();
                let mk = |all: Vec<JointPositions>| Scored {
                    pred: non_key.iter().map(|&i| all[i]).collect(),
                    truth: non_key.iter().map(|&i| pos[start + i]).collect(),
                    pred_prev: non_key.iter().map(|&i| all[i - 1]).collect(),
                    origin,
                    heading: h,
                    floor,
                };
                windows.push([
                    mk(ours),
                    mk(fk(&lin)),
                    mk(fk(&zero)),
                    mk(pos[start..=start + span].to_vec()),
                ]);
                start += span;
            }
        }
        let truth_windows: Vec<Scored> = windows
            .iter()
            .map(|w| Scored {
                pred: w[3].truth.clone(),
                truth: w[3].truth.clone(),
                pred_prev: Vec::new(),
                origin: w[3].origin,
                heading: w[3].heading,
                floor: w[3].floor,
            })
            .collect();
        let stats = stats_of(&truth_windows);
        let mut tallies = vec![Tally::default(); 4];
        for w in &windows {
            for (tally, scored) in tallies.iter_mut().zip(w) {
                score(tally, scored, &stats);
            }
        }
        let l2p = |t: &Tally| t.l2p_sum / t.windows.max(1) as f64;
        let mm = |t: &Tally| 1000.0 * t.joint_err / t.frames.max(1) as f64;
        let sk = |t: &Tally| t.skate / t.contact.max(1) as f64;
        println!(
            "{:>5}s {:>7} | {:>14.3} {:>14.3} {:>14.3} | {:>10.1} {:>10.1} {:>10.1} | {:>8.2} {:>8.2} {:>8.2} {:>8.2} | {:>4}/{:<4}",
            every / 30, windows.len(),
            l2p(&tallies[0]), l2p(&tallies[1]), l2p(&tallies[2]),
            mm(&tallies[0]), mm(&tallies[1]), mm(&tallies[2]),
            sk(&tallies[0]), sk(&tallies[1]), sk(&tallies[2]), sk(&tallies[3]),
            fallbacks, gap_count
        );
    }

    // Timing with an index of at least an hour: the capture repeated, then indexed with its mirrors.
    let mut big: Vec<Clip> = Vec::new();
    let mut frames = 0usize;
    let mut copy = 0;
    while 2 * frames < 3600 * 30 {
        for c in &clips {
            frames += c.poses.len();
            big.push(Clip {
                name: format!("{}#{copy}", c.name),
                ..c.clone()
            });
        }
        copy += 1;
    }
    let t_big = Instant::now();
    let big_index = MotionIndex::build_mirrored(&sources(&big));
    let build = t_big.elapsed().as_secs_f64();
    let probe = clips
        .iter()
        .find(|c| c.poses.len() > 301)
        .expect("a clip longer than 10 s");
    let pos = probe.positions();
    let keys = Keys::new(
        30.0,
        (0..=300)
            .step_by(30)
            .map(|f| Key {
                frame: f as u64,
                joints: pos[f],
            })
            .collect(),
    )
    .expect("valid keys");
    let mut times = Vec::new();
    for _ in 0..7 {
        let t = Instant::now();
        let m = generate(
            &big_index,
            &Request {
                keys: &keys,
                context: &[],
                exclude_clips: &[],
            },
            &settings,
        )
        .expect("generation");
        assert_eq!(m.poses.len(), 301);
        times.push(t.elapsed().as_secs_f64() * 1000.0);
    }
    times.sort_by(f64::total_cmp);
    println!(
        "\ntiming: 10 s of motion (11 keys, 1 per s) from an index of {} frames ({:.1} h: {} clips and their mirrors): median {:.1} ms, best {:.1} ms (index built once in {:.1} s)",
        big_index.frames(),
        big_index.frames() as f64 / 30.0 / 3600.0,
        big.len(),
        times[times.len() / 2],
        times[0],
        build
    );
}
