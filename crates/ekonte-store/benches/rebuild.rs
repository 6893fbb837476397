//! Pose estimates while a motion library is rebuilt: how long an estimate takes with nothing
//! else running, while the built-in library is rebuilt over and over on rayon's pool (where the
//! estimator's readings are refined; before session 37 every build ran there), and while it is
//! rebuilt on the builds' own pool ([`on_build_pool`], as `LibraryCache` builds now).
//!
//! `cargo bench -p ekonte-store --bench rebuild` (EKONTE_BENCH_SECS, default 5, sets how long each
//! row estimates for).

use ekonte_pose::render::{draw, DrawOptions};
use ekonte_pose::{prior, Camera, Sketch};
use ekonte_store::motion::{on_build_pool, MotionKit, BUILTIN_SEED};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Clone, Copy, PartialEq)]
enum Building {
    Nothing,
    OnRayonsPool,
    OnItsOwnPool,
}

fn build(clips: Vec<ekonte_motion::Clip>) -> MotionKit {
    MotionKit::of_clips(clips).expect("kit")
}

/// Unlabelled drawings of one pose from each of the first clips, 4 m in front of the camera.
fn sketches(kit: &MotionKit) -> Vec<Sketch> {
    let camera = Camera::new(800.0, 600.0, 40.0);
    let mut rng = ChaCha8Rng::seed_from_u64(37);
    kit.library
        .clips
        .iter()
        .take(8)
        .filter_map(|c| {
            let pose = c.skeleton.forward(c.poses.get(c.poses.len() / 2)?);
            let placed = prior::canonical(&pose);
            let placed =
                ekonte_motion::JointPositions(placed.0.map(|q| q + Vector3::new(0.0, 0.0, -4.0)));
            draw(&camera, &placed, &DrawOptions::default(), &mut rng).ok()
        })
        .collect()
}

fn main() {
    let secs: f64 = std::env::var("EKONTE_BENCH_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5.0);
    let clips = ekonte_motion::builtin::clips(BUILTIN_SEED);
    let t = Instant::now();
    let kit = on_build_pool(|| build(clips.clone()));
    let alone = t.elapsed().as_secs_f64();
    let drawn = sketches(&kit);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!(
        "pose estimates of {} unlabelled drawings, in turn, for {secs} s a row; the built-in library ({} clips) builds in {alone:.2} s on its own pool with the machine to itself; {cores} cores, rayon's pool {} threads\n",
        drawn.len(),
        clips.len(),
        rayon::current_num_threads()
    );
    println!("| while | estimates | p50 ms | p95 ms | max ms | builds |");
    println!("|---|---|---|---|---|---|");
    for (what, building) in [
        ("nothing else runs", Building::Nothing),
        (
            "the library rebuilds on rayon's pool",
            Building::OnRayonsPool,
        ),
        (
            "the library rebuilds on its own pool",
            Building::OnItsOwnPool,
        ),
    ] {
        let stop = Arc::new(AtomicBool::new(false));
        let builder = (building != Building::Nothing).then(|| {
            let (clips, stop) = (clips.clone(), stop.clone());
            std::thread::spawn(move || {
                let mut builds = 0;
                while !stop.load(Ordering::Relaxed) {
                    match building {
                        Building::OnItsOwnPool => drop(on_build_pool(|| build(clips.clone()))),
                        _ => drop(build(clips.clone())),
                    }
                    builds += 1;
                }
                builds
            })
        });
        // The builder under way before the first estimate is timed.
        std::thread::sleep(Duration::from_millis(200));
        let mut ms = Vec::new();
        let start = Instant::now();
        for sketch in drawn.iter().cycle() {
            if start.elapsed().as_secs_f64() >= secs {
                break;
            }
            let t = Instant::now();
            kit.estimator.estimate(sketch).expect("estimate");
            ms.push(t.elapsed().as_secs_f64() * 1000.0);
        }
        stop.store(true, Ordering::Relaxed);
        let builds = builder.map_or("—".to_string(), |b| {
            b.join().expect("builder").to_string()
        });
        ms.sort_by(f64::total_cmp);
        let q = |f: f64| ms[((ms.len() - 1) as f64 * f).round() as usize];
        println!(
            "| {what} | {} | {:.1} | {:.1} | {:.1} | {builds} |",
            ms.len(),
            q(0.5),
            q(0.95),
            q(1.0)
        );
    }
    println!("\nbuilds = how many times the library was built while the row's estimates ran (a build under way at the end is counted)");
}
