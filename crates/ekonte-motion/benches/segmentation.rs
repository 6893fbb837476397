//! Segmentation accuracy and import + segmentation throughput over the shared capture.
//!
//! (a) Accuracy: seeded random concatenations of 4–6 Bandai Namco clips of different contents
//!     (each clip is one content, so the joins are known). Recall = share of joins with a segment
//!     boundary within 0.25 s; also segments per minute. Target recall ≥ 90 %.
//! (b) Throughput: parse + retarget + pose vectors + eigenspace + segmentation of every file of
//!     `../shared/data/motion`, one thread, files already in memory. Target ≥ 50,000 frames/s.
//!
//! Run: `cargo bench -p ekonte-motion --bench segmentation`.

use ekonte_motion::eigenspace::{Eigenspace, KChoice};
use ekonte_motion::features;
use ekonte_motion::retarget;
use ekonte_motion::segment::{segment_clip, segment_curve, SegmentParams};
use ekonte_motion::{testdata, Clip, Pose};
use nalgebra::{UnitQuaternion, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use std::time::Instant;

/// Appends `next` to `acc`, moved and turned so it starts where `acc` ends, facing the same way.
fn append(acc: &mut Vec<Pose>, next: &[Pose]) {
    let Some(last) = acc.last().copied() else {
        acc.extend_from_slice(next);
        return;
    };
    let h0 = features::heading(&next[0].rotations[0]);
    let h1 = features::heading(&last.rotations[0]);
    let turn = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), h1 - h0);
    let from = Vector3::new(next[0].root.x, 0.0, next[0].root.z);
    let to = Vector3::new(last.root.x, 0.0, last.root.z);
    for p in next {
        let mut q = *p;
        q.root = to + turn * (p.root - from);
        q.rotations[0] = turn * p.rotations[0];
        acc.push(q);
    }
}

/// CPU time this thread has run (`CLOCK_THREAD_CPUTIME_ID`, through the `cpu-time` crate), in
/// seconds; `None` where the platform cannot say. On a shared machine wall time includes waiting
/// for a core; this does not. The segmentation runs on this one thread.
fn thread_cpu_s() -> Option<f64> {
    cpu_time::ThreadTime::try_now()
        .ok()
        .map(|t| t.as_duration().as_secs_f64())
}

fn main() {
    let Some(dir) = testdata::motion_dir() else {
        return;
    };
    let params = SegmentParams::default();
    let k = KChoice::default();
    let args: Vec<String> = std::env::args().collect();
    let k = args
        .iter()
        .position(|a| a == "--k")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .map_or(k, KChoice::Fixed);
    let sigma = args
        .iter()
        .position(|a| a == "--sigma")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(params.sigma);
    let arg = |name: &str, default: f64| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    };
    let params = SegmentParams {
        sigma,
        outlier_threshold: arg("--outlier", params.outlier_threshold),
        min_length_s: arg("--min", params.min_length_s),
        epsilon: arg("--eps", params.epsilon),
        ..params
    };

    // (a) accuracy
    let bandai = testdata::list_bvh(&dir.join("bandai-namco-1"));
    let mut by_content: std::collections::BTreeMap<String, Vec<Clip>> = Default::default();
    for f in &bandai {
        let (clip, _) = retarget::read_bvh_file(f).expect("Bandai file imports");
        by_content
            .entry(clip.label.content.clone())
            .or_default()
            .push(clip);
    }
    let contents: Vec<String> = by_content.keys().cloned().collect();
    let tolerance_s = 0.25;
    let trials = 40;
    println!(
        "segmentation accuracy (Bandai Namco concatenations of 4–6 clips of different contents, {trials} seeded trials; σ = {}, outlier threshold = {} σ, ε = {}, min length = {} s)",
        params.sigma, params.outlier_threshold, params.epsilon, params.min_length_s
    );
    println!("| k | joins | recalled (≤ {tolerance_s} s) | recall | target | segments/min |");
    println!("|---:|---:|---:|---:|---:|---:|");
    let mut ks = vec![k];
    if k == KChoice::default() {
        ks.push(KChoice::Fixed(3));
    }
    if std::env::var_os("SEG_SKIP_ACCURACY").is_some() {
        ks.clear();
    }
    for k in ks {
        // The same concatenations for every k.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2024);
        let (mut joins_total, mut hit, mut segs, mut minutes) = (0usize, 0usize, 0usize, 0.0f64);
        for _ in 0..trials {
            let count = rng.gen_range(4..=6);
            let mut picked = contents.clone();
            picked.shuffle(&mut rng);
            picked.truncate(count);
            let mut poses = Vec::new();
            let mut joins = Vec::new();
            for c in &picked {
                let list = &by_content[c];
                let clip = &list[rng.gen_range(0..list.len())];
                if !poses.is_empty() {
                    joins.push(poses.len());
                }
                append(&mut poses, &clip.poses);
            }
            let fps = 30.0;
            let vectors = features::pose_vectors(&poses, fps);
            let es = Eigenspace::fit(&vectors, k).expect("eigenspace");
            let curve = es.curve(&vectors);
            let scale = es.eigenvalues[0].sqrt();
            let seg = segment_curve(&curve, fps, &es.range, scale, &params);
            let b = seg.boundaries();
            let tol = (tolerance_s * fps) as usize;
            for j in &joins {
                if b.iter().any(|x| x.abs_diff(*j) <= tol) {
                    hit += 1;
                } else if std::env::var_os("SEG_DEBUG").is_some() {
                    let near = b.iter().map(|x| x.abs_diff(*j)).min().unwrap_or(usize::MAX);
                    eprintln!(
                        "missed join at {j} ({picked:?}): nearest boundary {near} frames away"
                    );
                }
            }
            joins_total += joins.len();
            segs += seg.segments.len();
            minutes += poses.len() as f64 / fps / 60.0;
        }
        let recall = hit as f64 / joins_total as f64;
        let kk = match k {
            KChoice::Fixed(k) => k.to_string(),
            KChoice::Contribution(c) => format!("{c} of variance"),
        };
        println!(
            "| {kk} | {joins_total} | {hit} | {:.1} % | ≥ 90 % | {:.1} |",
            recall * 100.0,
            segs as f64 / minutes
        );
    }

    // (b) throughput
    let files = testdata::list_bvh(&dir);
    let texts: Vec<(String, String)> = files
        .iter()
        .map(|f| {
            (
                f.display().to_string(),
                std::fs::read_to_string(f).expect("readable"),
            )
        })
        .collect();
    // Best of three passes: the machine is shared, and the best pass is the least disturbed.
    let mut best: Option<(usize, usize, f64, f64, f64, f64)> = None;
    let mut best_cpu: Option<f64> = None;
    for _pass in 0..3 {
        let cpu0 = thread_cpu_s();
        let (mut frames, mut t_import, mut t_seg, mut nseg) = (0usize, 0.0f64, 0.0f64, 0usize);
        let (mut t_parse, mut t_retarget) = (0.0f64, 0.0f64);
        for (name, text) in &texts {
            let t0 = Instant::now();
            let bvh = ekonte_motion::bvh::Bvh::parse(text).expect("parses");
            let tp = Instant::now();
            let (clip, _) = retarget::retarget(&bvh, name).expect("retargets");
            let tr = Instant::now();
            let vectors = features::clip_vectors(&clip);
            let t1 = Instant::now();
            t_parse += (tp - t0).as_secs_f64();
            t_retarget += (tr - tp).as_secs_f64();
            let es = Eigenspace::fit(&vectors, k).expect("eigenspace");
            let curve = es.curve(&vectors);
            let seg = segment_curve(
                &curve,
                clip.fps,
                &es.range,
                es.eigenvalues[0].sqrt(),
                &params,
            );
            let t2 = Instant::now();
            frames += clip.poses.len();
            nseg += seg.segments.len();
            t_import += (t1 - t0).as_secs_f64();
            t_seg += (t2 - t1).as_secs_f64();
        }
        if let (Some(a), Some(b)) = (cpu0, thread_cpu_s()) {
            best_cpu = Some(best_cpu.map_or(b - a, |c: f64| c.min(b - a)));
        }
        if best.is_none_or(|b| t_import + t_seg < b.2 + b.3) {
            best = Some((frames, nseg, t_import, t_seg, t_parse, t_retarget));
        }
    }
    let Some((frames, nseg, t_import, t_seg, t_parse, t_retarget)) = best else {
        return;
    };
    let _ = segment_clip;
    println!();
    println!(
        "import + segmentation throughput (one thread, {} files in memory, best of 3 passes)",
        texts.len()
    );
    println!("| frames | segments | parse s | retarget s | features s | eigenspace + segmentation s | frames/s (wall) | frames/s (thread CPU) | target |");
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    println!(
        "| {frames} | {nseg} | {t_parse:.3} | {t_retarget:.3} | {:.3} | {t_seg:.3} | {:.0} | {} | ≥ 50,000 |",
        t_import - t_parse - t_retarget,
        frames as f64 / (t_import + t_seg),
        best_cpu.map_or("n/a".to_string(), |c| format!("{:.0}", frames as f64 / c))
    );
}
