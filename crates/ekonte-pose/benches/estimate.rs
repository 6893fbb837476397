//! Pose-estimation benchmark: stick figures drawn from known poses through known cameras, then
//! estimated; prints a table per sketch variant, ours beside the nearest-pose baseline.
//!
//! Data: leave-one-out over the shared capture (../shared/data/motion) when the motion library can
//! load it — the held-out clip's style/take is not in the prior — otherwise generated poses on the
//! standard body (a different seed for the prior and the test poses), which the table says.
//! Run: `cargo bench -p ekonte-pose --bench estimate` (EKONTE_BENCH_DRAWINGS sets drawings per fold;
//! EKONTE_BENCH_VARIANTS, e.g. `noisy,unlabelled`, runs only those variants, on the same drawings,
//! and names the diagnostic ones, `noisy-labelled`, `one-stroke`, `partly-labelled`,
//! `head-circle`, `feet`, `girdles`, `girdles-halved`, `hands`, `retrace`, `ground`,
//! `labelled-ground`, `labelled-other-body` and `unlabelled-other-body` (drawn on bodies not the
//! library's), the same with `-told` (the estimator told the body drawn) and `-read` (the
//! estimator reading the body too), `labelled-character` and `unlabelled-character` (six
//! drawings in turn on one other body) with `-told` and `-read` (the body read from all six),
//! `labelled-own-character` and `unlabelled-own-character` (the same characters of the library's
//! own build) with `-told` and `-read`, and `labelled-read`
//! and `unlabelled-read` (the drawings, the body read), which run only when named;
//! EKONTE_BENCH_SEED, default 42, seeds the cameras and the drawing noise; each drawing has its
//! own stream, so every variant sees each pose from the same camera; EKONTE_BENCH_PHASE, default
//! 0, picks which frame of every 30 the held-out poses are (every seed draws the same poses:
//! another phase draws others); EKONTE_BENCH_NO_MISSES=1
//! skips probing the drawings whose top three miss, for a profile of the estimates alone;
//! EKONTE_BENCH_DUMP=DIR writes each of those drawings there (`NAME.sketch.json`, which
//! `ekonte pose estimate` reads, and `NAME.truth.json`, the pose drawn and the best reading);
//! EKONTE_BENCH_HELD_OUT=cmu leaves one CMU take out instead, a fold a take, at most
//! EKONTE_BENCH_DRAWINGS poses from each, drawn on the subject's own body, and
//! `cmu-library-body` the same poses on the library's typical body). Data without the Bandai
//! Namco styles (EKONTE_MOTION_DATA naming another capture) is read as `cmu` reads the CMU takes,
//! every clip a take (in at most 12 folds), rather than as folds with nothing to draw.

use cpu_time::ProcessTime;
use ekonte_motion::{Joint, JointPositions, Part, JOINT_COUNT};
use ekonte_pose::estimate::{near_far, EstimatorConfig, LIMBS, READ_BODY_STEPS};
use ekonte_pose::metrics::{bayes_error, mpjpe, n_mpjpe, pa_mpjpe};
use ekonte_pose::render::{draw, DrawOptions};
use ekonte_pose::{facing, prior, synthetic, Camera, Estimator, PosePrior};
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::time::Instant;

/// The process's CPU clock now (`CLOCK_PROCESS_CPUTIME_ID`, to the nanosecond: every thread's
/// time, so an estimate's readings refined on the worker threads count as well as the calling
/// thread's own; the per-thread `/proc/thread-self/schedstat` read before session 31 counted a
/// running thread's time only at scheduler ticks, 4 ms on this machine), `None` where there is
/// none.
fn process_cpu() -> Option<ProcessTime> {
    ProcessTime::try_now().ok()
}

/// CPU milliseconds since a [`process_cpu`] reading.
fn cpu_ms_since(start: Option<ProcessTime>) -> Option<f64> {
    Some(start?.try_elapsed().ok()?.as_secs_f64() * 1000.0)
}

struct Case {
    truth: JointPositions,
    camera: Camera,
    /// The camera's turn about its X axis, radians (positive: it looks down on the figure).
    pitch: f64,
}

/// A canonical pose seen by a camera: random yaw, slight pitch, 3.5–6 m away.
fn place(canonical: &JointPositions, rng: &mut ChaCha8Rng, steep: bool) -> Case {
    let camera = Camera::new(800.0, 600.0, 40.0);
    let yaw = rng.gen_range(0.0..std::f64::consts::TAU);
    let pitch = if steep {
        rng.gen_range(-0.5..0.5)
    } else {
        rng.gen_range(-0.17..0.26)
    };
    let r = Rotation3::from_axis_angle(&Vector3::x_axis(), pitch)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), yaw);
    let t = Vector3::new(
        rng.gen_range(-0.5..0.5),
        rng.gen_range(-0.3..0.3),
        -rng.gen_range(3.5..6.0),
    );
    let truth = JointPositions(canonical.0.map(|p| r * p + t));
    Case {
        truth,
        camera,
        pitch,
    }
}

/// The `q` quantile of `v` (the nearest rank; NaN when empty).
fn percentile(v: &[f64], q: f64) -> f64 {
    let mut sorted = v.to_vec();
    sorted.sort_by(f64::total_cmp);
    match sorted.len() {
        0 => f64::NAN,
        n => sorted[((q * n as f64).ceil() as usize).clamp(1, n) - 1],
    }
}

#[derive(Default)]
struct Acc {
    mpjpe: Vec<f64>,
    nmpjpe: Vec<f64>,
    nmpjpe_mirror: Vec<f64>,
    scale: Vec<f64>,
    pa: Vec<f64>,
    best3: Vec<f64>,
    limbs_right: usize,
    limbs_total: usize,
    ms: Vec<f64>,
    /// CPU time of the estimating thread, ms (the wall time counts other work on a shared
    /// machine too).
    cpu_ms: Vec<f64>,
    failures: usize,
    /// Drawings whose best reading redraws the truth's image (every joint within 4 % of the
    /// figure's height plus three noise σ, as labelled or with left and right swapped).
    image_right: usize,
    /// Of the drawings whose truth faces the camera (its own left within 90° of the image's
    /// +X) and of those whose truth faces away: (read facing the wrong way, all). The rest face
    /// within 90° of the truth (the `facing` column).
    wrong_front: (usize, usize),
    wrong_back: (usize, usize),
    /// N-MPJPE of the truth's own front/back mirror (what a perfect reader scores when it picks
    /// the other facing).
    mirror_floor: Vec<f64>,
    /// On an unlabelled noisy drawing, [`mirror_doubt`]: how often the best reader that knows the
    /// pose up to its mirror takes one for the other, and what that adds to its N-MPJPE, mm.
    mirror_doubt: Vec<(f64, f64)>,
    /// The drawings whose top three readings all miss 30 mm PA, by why ([`Miss`]).
    misses: [usize; 3],
}

/// Why a drawing's top three readings all miss the truth by more than 30 mm PA-MPJPE: the truth
/// is probed ([`Estimator::estimate_probed`]: refined against the drawing as the best reading
/// reads it, named as the truth is drawn — as the best reading names it, the other way round,
/// or, unlabelled, with only its legs or only its arms the other way round — and ranked with
/// the same terms) and either
/// - `Refit`: it does not stay within 30 mm of itself (the drawing as read, its parts or their
///   fit, cannot hold the truth: a misread drawing, or one the model reads elsewhere),
/// - `Missed`: it stays and costs less than the third returned reading (or fewer than three
///   were returned): the search never found it, or
/// - `Outranked`: it stays but costs more than the top three: the ranking prefers others.
#[derive(Clone, Copy, Debug)]
enum Miss {
    Refit = 0,
    Missed = 1,
    Outranked = 2,
}

fn classify_miss(
    est: &Estimator,
    sketch: &ekonte_pose::Sketch,
    e: &ekonte_pose::Estimate,
    truth: &JointPositions,
) -> Option<Miss> {
    let (_, probes) = est.estimate_probed(sketch, &[*truth]).ok()?;
    let (best, probe) = (probes.first()?, probes.get(1)?);
    if pa_mpjpe(&probe.joints, truth) * 1000.0 > 30.0 {
        return Some(Miss::Refit);
    }
    // Scores are exp(−Δcost / 2), normalised, Δcost taken as at least 0: the third reading's
    // cost over the best's (0 when it costs less).
    let third = e
        .alternatives
        .get(1)
        .map_or(f64::INFINITY, |a| -2.0 * (a.score / e.score).ln());
    Some(if probe.cost - best.cost < third {
        Miss::Missed
    } else {
        Miss::Outranked
    })
}

impl Acc {
    fn add(
        &mut self,
        pred: &JointPositions,
        alts: &[JointPositions],
        truth: &JointPositions,
        camera: &Camera,
        noise: f64,
        (ms, cpu_ms): (f64, Option<f64>),
    ) {
        let height = ekonte_pose::render::figure_height_px(camera, truth).max(1.0);
        // The drawn joints themselves are off by the drawing's noise (σ per coordinate).
        let tol = (0.04 + 3.0 * noise) * height;
        let redraws = |swap: bool| {
            Joint::ALL.iter().all(|&j| {
                let k = if swap { j.mirror() } else { j };
                (camera.project(&pred.get(k)) - camera.project(&truth.get(j))).norm() < tol
            })
        };
        if redraws(false) || redraws(true) {
            self.image_right += 1;
        }
        let right = facing::faces_alike(pred, truth);
        let toward = if prior::facing_yaw(truth).cos() > 0.0 {
            &mut self.wrong_front
        } else {
            &mut self.wrong_back
        };
        toward.0 += !right as usize;
        toward.1 += 1;
        self.mirror_floor
            .push(n_mpjpe(&ekonte_pose::facing::mirrored(truth), truth).0 * 1000.0);
        self.mpjpe.push(mpjpe(pred, truth) * 1000.0);
        let (n, s) = n_mpjpe(pred, truth);
        self.nmpjpe.push(n * 1000.0);
        // The alternative nearest the best reading's mirror is the reading facing the other way
        // (front/back of a stick figure cannot be told apart); this is the error once that one
        // doubt is settled.
        let mirror = facing::mirrored(pred).root_relative();
        let to_mirror = |a: &&JointPositions| a.root_relative().mean_distance(&mirror);
        let m = alts
            .iter()
            .min_by(|a, b| to_mirror(a).total_cmp(&to_mirror(b)))
            .map_or(n, |a| n_mpjpe(a, truth).0.min(n));
        self.nmpjpe_mirror.push(m * 1000.0);
        self.scale.push(s);
        let pa = pa_mpjpe(pred, truth) * 1000.0;
        self.pa.push(pa);
        let best = alts
            .iter()
            .take(2)
            .map(|a| pa_mpjpe(a, truth) * 1000.0)
            .fold(pa, f64::min);
        self.best3.push(best);
        for limb in LIMBS {
            let t = near_far(truth, limb);
            if t != 0 {
                self.limbs_total += 1;
                if near_far(pred, limb) == t {
                    self.limbs_right += 1;
                }
            }
        }
        self.ms.push(ms);
        if let Some(c) = cpu_ms {
            self.cpu_ms.push(c);
        }
    }

    fn diagnostics(&self, name: &str) {
        let n = self.mpjpe.len().max(1) as f64;
        let share = |k: usize| format!("{:.1} %", k as f64 / n * 100.0);
        let floor = self.mirror_floor.iter().sum::<f64>() / n;
        let (doubt, doubt_floor) = if self.mirror_doubt.is_empty() {
            ("—".to_string(), "—".to_string())
        } else {
            let m = self.mirror_doubt.len() as f64;
            let (p, mm) = self
                .mirror_doubt
                .iter()
                .fold((0.0, 0.0), |(p, mm), (q, e)| (p + q, mm + e));
            (format!("{:.0} %", p / m * 100.0), format!("{:.1}", mm / m))
        };
        let wrong = |(w, all): (usize, usize)| format!("{w} / {all}");
        let (front, back) = (self.wrong_front, self.wrong_back);
        let facing_right = front.1 - front.0 + back.1 - back.0;
        println!(
            "| {:<26} | {:>6.0} % | {:>6.0} % | {:>11} | {:>10} | {:>8.1} | {:>8.1} | {:>8} | {:>8} | {:>8} | {:>8} | {:>8} | {:>9} |",
            name,
            self.image_right as f64 / n * 100.0,
            facing_right as f64 / n * 100.0,
            wrong(self.wrong_front),
            wrong(self.wrong_back),
            floor,
            floor / 2.0,
            doubt,
            doubt_floor,
            share(self.misses.iter().sum()),
            share(self.misses[Miss::Refit as usize]),
            share(self.misses[Miss::Missed as usize]),
            share(self.misses[Miss::Outranked as usize]),
        );
    }

    fn row(&self, name: &str) {
        let mean = |v: &[f64]| {
            if v.is_empty() {
                f64::NAN
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            }
        };
        let within = self.best3.iter().filter(|&&e| e <= 30.0).count() as f64
            / self.best3.len().max(1) as f64;
        println!(
            "| {:<26} | {:>4} | {:>6.1} | {:>7.1} | {:>8.1} | {:>5.2} | {:>6.1} | {:>7.1} | {:>6.1} % | {:>6.0} % | {:>5.2} | {:>6.2} | {:>7.2} | {:>4} |",
            name,
            self.mpjpe.len(),
            mean(&self.mpjpe),
            mean(&self.nmpjpe),
            mean(&self.nmpjpe_mirror),
            mean(&self.scale),
            mean(&self.pa),
            mean(&self.best3),
            within * 100.0,
            self.limbs_right as f64 / self.limbs_total.max(1) as f64 * 100.0,
            mean(&self.ms),
            mean(&self.cpu_ms),
            percentile(&self.cpu_ms, 0.95),
            self.failures,
        );
    }
}

/// How many drawn points each joint's image has in a drawing made with `opts`: every stroke's
/// ends, and a limb drawn in one stroke its bend too (a head circle, feet, shoulder and hip lines
/// and hands are not counted: no variant with noise draws them).
fn drawn_points(opts: &DrawOptions) -> [usize; JOINT_COUNT] {
    let mut counts = [0; JOINT_COUNT];
    let drawn = |p: Part| !opts.omit.contains(&p);
    let start = |p: Part| match p {
        Part::UpperArmL | Part::UpperArmR if opts.child => Joint::Neck,
        Part::ThighL | Part::ThighR if opts.child => Joint::Pelvis,
        _ => p.joints().0,
    };
    for p in Part::ALL {
        if !drawn(p) || (p == Part::Head && (opts.child || opts.head_circle)) {
            continue;
        }
        // A forearm or shin drawn on in one stroke with its upper part starts at that stroke's
        // bend, already counted.
        let lower_of_one_stroke =
            opts.limbs_one_stroke && p.parent().is_some_and(|up| up != Part::Torso && drawn(up));
        if !lower_of_one_stroke {
            counts[start(p).index()] += 1;
        }
        counts[p.joints().1.index()] += 1;
    }
    counts
}

/// How often the best reader that knows the pose up to its mirror takes one for the other on a
/// drawing with noise σ (pixels) and these drawn points, and what that adds to its N-MPJPE (mm):
/// the truth's mirror redrawn as closely as its bones allow ([`facing::redrawn_mirror`]) misses
/// the truth's image by S px², so the two readings lie √S / σ noise σ apart and the best choice
/// between them, neither preferred beforehand, errs at [`bayes_error`]; whatever it answers,
/// its expected error is then at least that rate times the two readings' distance (the triangle
/// inequality, with the two alignments' scales taken alike). `None` when nothing is drawn.
fn mirror_doubt(
    camera: &Camera,
    truth: &JointPositions,
    sigma_px: f64,
    counts: &[usize; JOINT_COUNT],
) -> Option<(f64, f64)> {
    let (mirror, miss) = facing::redrawn_mirror(camera, truth, counts)?;
    let p = bayes_error(miss.sqrt() / sigma_px);
    Some((p, p * n_mpjpe(&mirror, truth).0 * 1000.0))
}

#[derive(Default)]
struct Variant {
    name: &'static str,
    opts: DrawOptions,
    /// A diagnostic variant, not one the issue names: run only when EKONTE_BENCH_VARIANTS names
    /// it.
    diagnostic: bool,
    /// Cameras turned up to 29° up or down (the bench's own: 10° up to 15° down).
    steep: bool,
    /// The sketch says how its camera is turned (`camera.orientation`, as a panel's camera does);
    /// otherwise the estimator takes it as level.
    told: bool,
    /// Each held-out pose is drawn on a body of its own: the library's typical body with every
    /// [`prior::BODY_SHAPE`] measure scaled by exp(0.06 z), z standard normal (a person, or an
    /// artist's figure, whose proportions are not the library's).
    other_body: bool,
    /// The estimator is told the body drawn ([`Estimator::on_body`]): what reading it could give.
    told_body: bool,
    /// Each [`CHARACTER_DRAWINGS`] held-out poses in turn are one character's, drawn on one
    /// other body; with `read_body` that body is read from all of them
    /// ([`Estimator::read_body_of`]) before each is read on it, its time shared among them.
    character: bool,
    /// The estimator reads the body from the drawing ([`EstimatorConfig::body_steps`] =
    /// [`READ_BODY_STEPS`]).
    read_body: bool,
    /// With `other_body`, the body is the typical one itself (every factor 1): what reading the
    /// body costs a figure, or a character, of the library's own build.
    own_build: bool,
}

/// How many drawings a [`Variant::character`] character has.
const CHARACTER_DRAWINGS: usize = 6;

/// Spread (of the log) of each measure of a [`Variant::other_body`] body.
const OTHER_BODY_SPREAD: f64 = 0.06;

/// A standard normal number (Box–Muller).
fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u: f64 = rng.gen_range(f64::MIN_POSITIVE..1.0);
    let v: f64 = rng.gen_range(0.0..1.0);
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// Where a [`BODY_VARIANTS`] variant's poses are drawn ([`Variant::other_body`]): each on a body
/// of its own, six in turn on one character's, or six in turn on the typical body itself
/// ([`Variant::own_build`]).
#[derive(Clone, Copy)]
enum Drawn {
    OtherBody,
    Character,
    OwnCharacter,
}

/// How a [`BODY_VARIANTS`] variant's estimator reads: on the typical body, told the body drawn
/// ([`Variant::told_body`]), or reading it ([`Variant::read_body`]).
#[derive(Clone, Copy)]
enum Reading {
    Typical,
    Told,
    Read,
}

/// The diagnostic variants of clean drawings, labelled or not, of the held-out poses on bodies
/// not the library's (and characters of its own build, where there is nothing to read).
const BODY_VARIANTS: [(&str, bool, Drawn, Reading); 18] = {
    use Drawn::*;
    use Reading::*;
    [
        ("labelled-other-body", true, OtherBody, Typical),
        ("labelled-other-body-read", true, OtherBody, Read),
        ("labelled-other-body-told", true, OtherBody, Told),
        ("unlabelled-other-body", false, OtherBody, Typical),
        ("unlabelled-other-body-told", false, OtherBody, Told),
        ("unlabelled-other-body-read", false, OtherBody, Read),
        ("labelled-character", true, Character, Typical),
        ("labelled-character-told", true, Character, Told),
        ("labelled-character-read", true, Character, Read),
        ("unlabelled-character", false, Character, Typical),
        ("unlabelled-character-told", false, Character, Told),
        ("unlabelled-character-read", false, Character, Read),
        ("labelled-own-character", true, OwnCharacter, Typical),
        ("labelled-own-character-told", true, OwnCharacter, Told),
        ("labelled-own-character-read", true, OwnCharacter, Read),
        ("unlabelled-own-character", false, OwnCharacter, Typical),
        ("unlabelled-own-character-told", false, OwnCharacter, Told),
        ("unlabelled-own-character-read", false, OwnCharacter, Read),
    ]
};

fn body_variant(
    &(name, labelled, drawn, reading): &(&'static str, bool, Drawn, Reading),
) -> Variant {
    Variant {
        name,
        opts: DrawOptions {
            labelled,
            ..Default::default()
        },
        diagnostic: true,
        other_body: true,
        character: !matches!(drawn, Drawn::OtherBody),
        own_build: matches!(drawn, Drawn::OwnCharacter),
        told_body: matches!(reading, Reading::Told),
        read_body: matches!(reading, Reading::Read),
        ..Default::default()
    }
}

fn variants() -> Vec<Variant> {
    let mut out = vec![
        Variant {
            name: "labelled",
            opts: DrawOptions {
                labelled: true,
                ..Default::default()
            },
            diagnostic: false,
            ..Default::default()
        },
        Variant {
            name: "unlabelled",
            opts: DrawOptions::default(),
            diagnostic: false,
            ..Default::default()
        },
        Variant {
            name: "noisy",
            opts: DrawOptions {
                noise: 0.02,
                polyline: true,
                limbs_one_stroke: true,
                ..Default::default()
            },
            diagnostic: false,
            ..Default::default()
        },
        Variant {
            name: "child-style",
            opts: DrawOptions {
                child: true,
                ..Default::default()
            },
            diagnostic: false,
            ..Default::default()
        },
        // The noisy variant's ingredients apart: its 2 % noise on labelled two-point strokes
        // (what is left once the facing and the naming are given), and its limbs drawn in one
        // stroke on a clean unlabelled drawing.
        Variant {
            name: "noisy-labelled",
            opts: DrawOptions {
                noise: 0.02,
                labelled: true,
                ..Default::default()
            },
            diagnostic: true,
            ..Default::default()
        },
        Variant {
            name: "one-stroke",
            opts: DrawOptions {
                limbs_one_stroke: true,
                ..Default::default()
            },
            diagnostic: true,
            ..Default::default()
        },
        // What the client's Label tool gives when only some strokes are named: the torso and the
        // head labelled, each limb in one unlabelled stroke (a one-stroke limb is two parts, so
        // it takes no label). Beside `one-stroke`, the same strokes with no label at all.
        Variant {
            name: "partly-labelled",
            opts: DrawOptions {
                labelled: true,
                limbs_one_stroke: true,
                ..Default::default()
            },
            diagnostic: true,
            ..Default::default()
        },
        // Stick figures as people also draw them, each beside `unlabelled`: with a circle for a
        // head, with feet, with shoulder and hip lines (one stroke each, or two out from the
        // middle), with circles for hands, with three strokes gone over twice, standing on a
        // ground line.
        Variant {
            name: "head-circle",
            opts: DrawOptions {
                head_circle: true,
                ..Default::default()
            },
            diagnostic: true,
            ..Default::default()
        },
        Variant {
            name: "feet",
            opts: DrawOptions {
                feet: true,
                ..Default::default()
            },
            diagnostic: true,
            ..Default::default()
        },
        Variant {
            name: "girdles",
            opts: DrawOptions {
                girdles: true,
                ..Default::default()
            },
            diagnostic: true,
            ..Default::default()
        },
        Variant {
            name: "girdles-halved",
            opts: DrawOptions {
                girdles: true,
                girdles_halved: true,
                ..Default::default()
            },
            diagnostic: true,
            ..Default::default()
        },
        Variant {
            name: "hands",
            opts: DrawOptions {
                hands: true,
                ..Default::default()
            },
            diagnostic: true,
            ..Default::default()
        },
        Variant {
            name: "retrace",
            opts: DrawOptions {
                retrace: true,
                ..Default::default()
            },
            diagnostic: true,
            ..Default::default()
        },
        Variant {
            name: "ground",
            opts: DrawOptions {
                ground: true,
                ..Default::default()
            },
            diagnostic: true,
            ..Default::default()
        },
        // The camera's tilt (its look up or down), whose view the estimator's level look-ups do
        // not hold: given, with the bench's own cameras and with steeper ones, and not given
        // with the steeper ones, beside the variants.
        Variant {
            name: "labelled-told",
            opts: DrawOptions {
                labelled: true,
                ..Default::default()
            },
            diagnostic: true,
            told: true,
            ..Default::default()
        },
        Variant {
            name: "unlabelled-told",
            diagnostic: true,
            told: true,
            ..Default::default()
        },
        Variant {
            name: "noisy-told",
            opts: DrawOptions {
                noise: 0.02,
                polyline: true,
                limbs_one_stroke: true,
                ..Default::default()
            },
            diagnostic: true,
            told: true,
            ..Default::default()
        },
        Variant {
            name: "child-style-told",
            opts: DrawOptions {
                child: true,
                ..Default::default()
            },
            diagnostic: true,
            told: true,
            ..Default::default()
        },
        Variant {
            name: "labelled-steep",
            opts: DrawOptions {
                labelled: true,
                ..Default::default()
            },
            diagnostic: true,
            steep: true,
            ..Default::default()
        },
        Variant {
            name: "labelled-steep-told",
            opts: DrawOptions {
                labelled: true,
                ..Default::default()
            },
            diagnostic: true,
            steep: true,
            told: true,
            ..Default::default()
        },
        Variant {
            name: "unlabelled-steep",
            diagnostic: true,
            steep: true,
            ..Default::default()
        },
        Variant {
            name: "unlabelled-steep-told",
            diagnostic: true,
            steep: true,
            told: true,
            ..Default::default()
        },
        Variant {
            name: "child-style-steep",
            opts: DrawOptions {
                child: true,
                ..Default::default()
            },
            diagnostic: true,
            steep: true,
            ..Default::default()
        },
        Variant {
            name: "child-style-steep-told",
            opts: DrawOptions {
                child: true,
                ..Default::default()
            },
            diagnostic: true,
            steep: true,
            told: true,
            ..Default::default()
        },
        // A labelled figure with an unlabelled ground line under its feet, beside `labelled`.
        Variant {
            name: "labelled-ground",
            opts: DrawOptions {
                labelled: true,
                ground: true,
                ..Default::default()
            },
            diagnostic: true,
            ..Default::default()
        },
    ];
    out.extend(BODY_VARIANTS.iter().map(body_variant));
    out.extend([
        // The drawings, the body read from each too.
        Variant {
            name: "labelled-read",
            opts: DrawOptions {
                labelled: true,
                ..Default::default()
            },
            diagnostic: true,
            read_body: true,
            ..Default::default()
        },
        Variant {
            name: "unlabelled-read",
            opts: DrawOptions::default(),
            diagnostic: true,
            read_body: true,
            ..Default::default()
        },
    ]);
    out
}

/// Writes a drawing whose top three miss: `NAME.sketch.json`, the contract's sketch (what
/// `ekonte pose estimate` reads), and `NAME.truth.json`, the pose drawn and the best reading
/// (camera space, as the estimate's) with the best of three's PA-MPJPE in mm.
fn dump_miss(
    dir: &std::path::Path,
    name: &str,
    sketch: &ekonte_pose::Sketch,
    truth: &JointPositions,
    e: &ekonte_pose::Estimate,
    best3_pa_mm: f64,
) {
    let write = |file: String, value: serde_json::Value| {
        let path = dir.join(file);
        if let Err(err) = std::fs::write(&path, value.to_string()) {
            eprintln!("{}: {err}", path.display());
        }
    };
    write(
        format!("{name}.sketch.json"),
        serde_json::to_value(sketch.to_json()).expect("a sketch serialises"),
    );
    write(
        format!("{name}.truth.json"),
        serde_json::json!({"truth": truth, "best": e.joints, "best3_pa_mm": best3_pa_mm}),
    );
}

/// (description, list of (prior, held-out canonical poses)) folds.
///
/// Real capture: the Bandai Namco clips of one style are held out per fold (every 30th frame of
/// them drawn, from frame `phase` of each clip); the prior holds every other style plus the CMU
/// clips, every 4th frame.
fn folds(per_fold: usize, phase: usize) -> (String, Vec<(PosePrior, Vec<JointPositions>)>) {
    if let Some(dir) = ekonte_motion::testdata::motion_dir() {
        let files = ekonte_motion::testdata::list_bvh(&dir);
        // Read in parallel, kept in the files' order.
        let read: Vec<_> = files
            .par_iter()
            .map(|f| ekonte_motion::retarget::read_bvh_file(f).map_err(|e| (f, e)))
            .collect();
        let mut clips = Vec::new();
        for r in read {
            match r {
                Ok((clip, _)) => clips.push(clip),
                Err((f, e)) => eprintln!("skipping {}: {e}", f.display()),
            }
        }
        // Every 30th frame from frame `phase` of each clip `is_test` picks, as canonical poses.
        let drawn = |is_test: &dyn Fn(&ekonte_motion::Clip) -> bool| -> Vec<JointPositions> {
            clips
                .iter()
                .filter(|c| is_test(c))
                .flat_map(|c| {
                    c.poses
                        .iter()
                        .skip(phase)
                        .step_by(30)
                        .map(|p| prior::canonical(&c.skeleton.forward(p)))
                })
                .collect()
        };
        // At most `n` of them, spread evenly.
        let spread = |test: Vec<JointPositions>, n: usize| -> Vec<JointPositions> {
            let step = (test.len() / n.max(1)).max(1);
            test.into_iter().step_by(step).take(n).collect()
        };
        let held_out = std::env::var("EKONTE_BENCH_HELD_OUT").unwrap_or_default();
        let styles = ["normal", "happy", "old", "childish", "giant", "tired"];
        // Data without the Bandai Namco styles (another capture put in the folder, or the CMU
        // takes alone) is read take by take, on each take's own body, as `cmu` reads the CMU
        // takes: the styles' folds would hold no drawing.
        let styled = clips.iter().any(|c| {
            c.label
                .style
                .as_deref()
                .is_some_and(|s| styles.contains(&s))
        });
        let by_take = held_out == "cmu" || held_out == "cmu-library-body" || !styled;
        if by_take {
            // Leave one CMU take out (the clips without a style: subject 02's ten and subject
            // 05's dance, captured at 120 fps), the prior every other clip: subject 02's other
            // takes hold that performer's poses, subject 05 has no other take. The estimator
            // reads every drawing on the library's one typical body (mostly the Bandai Namco
            // performer's); `cmu-library-body` draws each held-out pose on that body (its bone
            // directions and torso twist kept, `TypicalBody::pose`), `cmu` on the CMU subject's
            // own: what the body drawn, not the pose, costs.
            // The takes are the clips without a style (with the styles: every clip). More takes
            // than `MAX_TAKE_FOLDS` are held out in that many groups (take k in group k mod the
            // count), so that a large capture builds a bounded number of priors.
            const MAX_TAKE_FOLDS: usize = 12;
            let takes: Vec<&str> = clips
                .iter()
                .filter(|c| !styled || c.label.style.is_none())
                .map(|c| c.name.as_str())
                .collect();
            let groups: Vec<Vec<&str>> = (0..takes.len().min(MAX_TAKE_FOLDS))
                .map(|g| {
                    takes
                        .iter()
                        .skip(g)
                        .step_by(MAX_TAKE_FOLDS)
                        .copied()
                        .collect()
                })
                .collect();
            let folds: Vec<_> = groups
                .iter()
                .filter_map(|group| {
                    let is_test = |c: &ekonte_motion::Clip| group.contains(&c.name.as_str());
                    let train: Vec<_> = clips.iter().filter(|c| !is_test(c)).cloned().collect();
                    let prior = PosePrior::from_clips(&train, 4).ok()?;
                    let test = spread(drawn(&is_test), per_fold);
                    // The typical body of the frames the prior was built from.
                    let body = prior::TypicalBody::of(&prior::clip_frames(&train, 4));
                    let on_body: Vec<JointPositions> = test
                        .iter()
                        .map(|p| prior::canonical(&body.pose(p)))
                        .collect();
                    let apart: Vec<f64> = test
                        .iter()
                        .zip(&on_body)
                        .map(|(a, b)| n_mpjpe(b, a).0 * 1000.0)
                        .collect();
                    let test = if held_out == "cmu-library-body" {
                        on_body
                    } else {
                        test
                    };
                    (!test.is_empty()).then_some(((prior, test), apart))
                })
                .collect();
            let (folds, apart): (Vec<_>, Vec<Vec<f64>>) = folds.into_iter().unzip();
            let apart: Vec<f64> = apart.concat();
            let floor = apart.iter().sum::<f64>() / apart.len().max(1) as f64;
            if !folds.is_empty() {
                return (
                    format!(
                        "shared capture, {} clips; {} (prior: every other clip, every 4th frame; test: every 30th frame from frame {phase}, at most {per_fold} a fold, drawn on {}; each pose on the library's typical body is {floor:.1} mm N-MPJPE from itself on the subject's)",
                        clips.len(),
                        match (styled, groups.len() < takes.len()) {
                            (true, _) => format!("leave-one-take-out over the {} takes without a Bandai style (the CMU takes)", takes.len()),
                            (false, false) => format!("leave-one-take-out over the {} takes (no Bandai style in the data)", takes.len()),
                            (false, true) => format!("the {} takes held out in {} groups, take k in group k mod {} (no Bandai style in the data)", takes.len(), groups.len(), groups.len()),
                        },
                        if held_out == "cmu-library-body" { "the library's typical body" } else { "the subject's own body" }
                    ),
                    folds,
                );
            }
        }
        // A style the data lacks is no fold.
        let folds: Vec<_> = styles
            .iter()
            .filter_map(|style| {
                let is_test = |c: &ekonte_motion::Clip| c.label.style.as_deref() == Some(*style);
                let test = drawn(&is_test);
                if test.is_empty() {
                    return None;
                }
                let train: Vec<_> = clips.iter().filter(|c| !is_test(c)).cloned().collect();
                let prior = PosePrior::from_clips(&train, 4).ok()?;
                Some((prior, spread(test, per_fold)))
            })
            .collect();
        if !folds.is_empty() {
            return (
                format!(
                    "shared capture, {} clips; leave-one-style-out over Bandai styles {:?} (prior: other styles + CMU, every 4th frame; test: every 30th frame from frame {phase})",
                    clips.len(),
                    styles
                ),
                folds,
            );
        }
    }
    let train = synthetic::poses(4000, 1);
    let test = synthetic::poses(per_fold, 99);
    let prior = PosePrior::from_joint_positions(&train).expect("synthetic prior");
    (
        "synthetic poses on the standard body (shared capture not available)".into(),
        vec![(prior, test.iter().map(prior::canonical).collect())],
    )
}

fn main() {
    let drawings: usize = std::env::var("EKONTE_BENCH_DRAWINGS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(50);
    // The cameras' (and noise's) seed: other seeds draw the same poses from other viewpoints, a
    // held-out check on anything tuned at the default.
    let seed: u64 = std::env::var("EKONTE_BENCH_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(42);
    // Which frame of every 30 the held-out poses are (0–29): the figures were tuned on frame 0's
    // poses, and another phase draws poses none of that tuning saw.
    let phase: usize = std::env::var("EKONTE_BENCH_PHASE")
        .ok()
        .and_then(|v| v.parse().ok())
        .map_or(0, |p: usize| p % 30);
    let t0 = Instant::now();
    let (source, folds) = folds(drawings, phase);
    println!(
        "data: {source}; {} fold(s), prior built in {:.1} s; camera and noise seed {seed}; {} thread(s) estimating (RAYON_NUM_THREADS)",
        folds.len(),
        t0.elapsed().as_secs_f64(),
        rayon::current_num_threads()
    );
    println!(
        "| {:<26} | {:>4} | {:>6} | {:>7} | {:>8} | {:>5} | {:>6} | {:>7} | {:>8} | {:>8} | {:>5} | {:>6} | {:>7} | {:>4} |",
        "variant / method", "n", "MPJPE", "N-MPJPE", "N-MPJPE²", "scale", "PA", "best3PA", "best3≤30", "near/far", "ms", "cpu ms", "cpu p95", "fail"
    );
    println!("|{}|", ["-"; 14].map(|_| "---").join("|"));
    // The misses' probes run the estimator again: a profile of the estimates leaves them out.
    let diagnose_misses = std::env::var_os("EKONTE_BENCH_NO_MISSES").is_none();
    // EKONTE_BENCH_DUMP=DIR: each drawing whose top three all miss 30 mm PA, written for a look at
    // it alone (`dump_miss`).
    let dump: Option<std::path::PathBuf> = std::env::var_os("EKONTE_BENCH_DUMP").map(Into::into);
    if let Some(dir) = &dump {
        std::fs::create_dir_all(dir).expect("EKONTE_BENCH_DUMP: cannot make the folder");
    }
    let only: Option<Vec<String>> = std::env::var("EKONTE_BENCH_VARIANTS")
        .ok()
        .map(|v| v.split(',').map(|s| s.trim().to_string()).collect());
    let mut diag = Vec::new();
    for v in variants() {
        let named = only.as_ref().map(|o| o.iter().any(|n| n == v.name));
        if named == Some(false) || (v.diagnostic && named.is_none()) {
            continue;
        }
        let mut ours = Acc::default();
        let mut base = Acc::default();
        let mut case_no = 0;
        let mut body_floor = Vec::new();
        // EKONTE_BENCH_BODY_STEPS=0.06,0.03 sets the `-read` variants' search steps.
        let body_steps: Vec<f64> = std::env::var("EKONTE_BENCH_BODY_STEPS")
            .ok()
            .map(|v| v.split(',').filter_map(|x| x.trim().parse().ok()).collect())
            .unwrap_or_else(|| READ_BODY_STEPS.to_vec());
        for (prior, held_out) in &folds {
            let est = Estimator::new(prior.clone());
            let searching = v.read_body;
            let est = if searching {
                est.configured(EstimatorConfig {
                    body_steps: body_steps.clone(),
                    body_spread: std::env::var("EKONTE_BENCH_BODY_SPREAD")
                        .ok()
                        .and_then(|v| v.parse().ok())
                        .unwrap_or(EstimatorConfig::default().body_spread),
                    ..EstimatorConfig::default()
                })
            } else {
                est
            };
            // A character's reader (on the body read from its drawings) and the time that took
            // a drawing.
            let mut character: Option<(Estimator, f64, Option<f64>)> = None;
            for (i, pose) in held_out.iter().enumerate() {
                // Each drawing has its own random stream, its camera drawn first: every variant
                // sees each pose from the same camera, whatever its drawing consumes, so the
                // variants' rows differ by how the figure is drawn, not by where it is seen from.
                let stream = |case: u64| {
                    let mut rng = ChaCha8Rng::seed_from_u64(seed);
                    rng.set_stream(case);
                    rng
                };
                let mut rng = stream(case_no);
                // A drawing's other body has a stream of its own, the same in every variant; a
                // character's drawings share their first one's.
                let first = if v.character {
                    case_no - (i % CHARACTER_DRAWINGS) as u64
                } else {
                    case_no
                };
                let mut body_rng = stream(first + (1 << 40));
                case_no += 1;
                let mut told = None;
                let drawn_pose = if v.other_body {
                    let factors = [(); prior::BODY_SHAPE.len()].map(|_| {
                        let f = (OTHER_BODY_SPREAD * standard_normal(&mut body_rng)).exp();
                        if v.own_build {
                            1.0
                        } else {
                            f
                        }
                    });
                    let body = prior.body.reshaped(&factors);
                    let q = prior::canonical(&body.pose(pose));
                    if v.told_body {
                        told = Some(est.on_body(body.clone()));
                    }
                    if v.character && v.read_body && i % CHARACTER_DRAWINGS == 0 {
                        // The character's drawings, as the loop below draws each of them.
                        let sketches: Vec<_> = (i..(i + CHARACTER_DRAWINGS).min(held_out.len()))
                            .filter_map(|j| {
                                let mut rng = stream(case_no - 1 + (j - i) as u64);
                                let q = prior::canonical(&body.pose(&held_out[j]));
                                let case = place(&q, &mut rng, v.steep);
                                draw(&case.camera, &case.truth, &v.opts, &mut rng).ok()
                            })
                            .collect();
                        let (t, c) = (Instant::now(), process_cpu());
                        let read = est
                            .read_body_of(&sketches)
                            .unwrap_or([1.0; prior::BODY_SHAPE.len()]);
                        let n = sketches.len().max(1) as f64;
                        character = Some((
                            est.on_body(prior.body.reshaped(&read)),
                            t.elapsed().as_secs_f64() * 1000.0 / n,
                            cpu_ms_since(c).map(|ms| ms / n),
                        ));
                    }
                    let typical = prior::canonical(&prior.body.pose(pose));
                    body_floor.push(n_mpjpe(&typical, &q).0 * 1000.0);
                    q
                } else {
                    *pose
                };
                let pose = &drawn_pose;
                let case = place(pose, &mut rng, v.steep);
                let Ok(mut sketch) = draw(&case.camera, &case.truth, &v.opts, &mut rng) else {
                    ours.failures += 1;
                    continue;
                };
                if v.told {
                    // Camera space into the world (the camera's turn about the vertical does not
                    // matter to the reading).
                    let q = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -case.pitch);
                    sketch = sketch
                        .with_orientation([q.i, q.j, q.k, q.w])
                        .expect("a unit quaternion");
                }
                if v.opts.noise > 0.0 && !v.opts.labelled {
                    let height = ekonte_pose::render::figure_height_px(&case.camera, &case.truth);
                    let sigma = v.opts.noise * height.max(1.0);
                    ours.mirror_doubt.extend(mirror_doubt(
                        &case.camera,
                        &case.truth,
                        sigma,
                        &drawn_points(&v.opts),
                    ));
                }
                let reader = told
                    .as_ref()
                    .or(character.as_ref().map(|c| &c.0))
                    .unwrap_or(&est);
                let t = Instant::now();
                let c = process_cpu();
                match reader.estimate(&sketch) {
                    Ok(e) => {
                        let mut ms = (t.elapsed().as_secs_f64() * 1000.0, cpu_ms_since(c));
                        if let Some((_, wall, cpu)) = &character {
                            ms.0 += wall;
                            ms.1 = ms.1.zip(*cpu).map(|(a, b)| a + b);
                        }
                        let alts: Vec<JointPositions> =
                            e.alternatives.iter().map(|a| a.joints).collect();
                        ours.add(
                            &e.joints,
                            &alts,
                            &case.truth,
                            &case.camera,
                            v.opts.noise,
                            ms,
                        );
                        // The best of the top three, when it misses 30 mm PA.
                        let missed = ours.best3.last().copied().filter(|&b| b > 30.0);
                        if let (Some(dir), Some(b)) = (&dump, missed) {
                            let name = format!("{}-{}", v.name, case_no - 1);
                            dump_miss(dir, &name, &sketch, &case.truth, &e, b);
                        }
                        if diagnose_misses && !v.read_body && !v.told_body && missed.is_some() {
                            if let Some(m) = classify_miss(&est, &sketch, &e, &case.truth) {
                                ours.misses[m as usize] += 1;
                            }
                        }
                    }
                    Err(_) => ours.failures += 1,
                }
                let t = Instant::now();
                let c = process_cpu();
                match est.nearest_pose(&sketch) {
                    Ok(p) => base.add(
                        &p,
                        &[],
                        &case.truth,
                        &case.camera,
                        v.opts.noise,
                        (t.elapsed().as_secs_f64() * 1000.0, cpu_ms_since(c)),
                    ),
                    Err(_) => base.failures += 1,
                }
            }
        }
        ours.row(&format!("{} / ours", v.name));
        base.row(&format!("{} / nearest pose", v.name));
        if !body_floor.is_empty() {
            println!(
                "({}: each pose on the library's typical body is {:.1} mm N-MPJPE from itself on the body drawn)",
                v.name,
                body_floor.iter().sum::<f64>() / body_floor.len() as f64
            );
        }
        diag.push((v.name, ours));
    }
    println!();
    println!(
        "| {:<26} | {:>8} | {:>8} | {:>11} | {:>10} | {:>8} | {:>8} | {:>8} | {:>8} | {:>8} | {:>8} | {:>8} | {:>9} |",
        "variant (ours)", "image ok", "facing", "wrong front", "wrong back", "mirror", "mirror/2", "doubt", "floor", "miss", "refit", "missed", "outranked"
    );
    println!("|{}|", ["-"; 13].map(|_| "---").join("|"));
    for (name, acc) in &diag {
        acc.diagnostics(name);
    }
    println!("total {:.1} s", t0.elapsed().as_secs_f64());
    println!("mm; MPJPE root-aligned; N-MPJPE with the best single scale (mean scale in `scale`); N-MPJPE² = better of the best reading and its other-facing alternative; PA = Procrustes; best3PA = best PA of the top three readings; best3≤30 = share of drawings with best3PA ≤ 30 mm; near/far = share of limbs (|Δz| ≥ 0.2 length in truth) whose distal end is on the right side; ms per figure, wall clock (ours: all readings, refined on the threads above; baseline: the lookup, on one); cpu ms = the process's CPU time over the figure, every thread's (the wall clock also counts whatever else runs on a shared machine); cpu p95 = the 95th percentile of it over the figures");
    println!("diagnostics: image ok = share of drawings whose best reading redraws the truth (every joint within 4 % of the figure's height plus 3 noise σ, as labelled or left/right swapped); facing = share whose best reading faces within 90° of the truth; wrong front / wrong back = of the drawings whose truth faces the camera / faces away, how many are read facing the wrong way; mirror = N-MPJPE of the truth's own front/back mirror (draws the same), so a perfect reader that cannot tell the facing scores about mirror/2; doubt (unlabelled drawings with noise) = how often the best reader that knows the pose up to its mirror, neither preferred beforehand, takes one for the other: the truth's mirror redrawn as closely as its bones allow misses the truth's image by S px², and at noise σ the two are √S/σ apart; floor = what that alone adds to such a reader's N-MPJPE, whatever it answers (the doubt times the two readings' N-MPJPE apart); miss = share of drawings whose top three readings all miss 30 mm PA, by why: the truth probed (refined against the drawing as the best reading reads it, named as the truth is drawn — that naming, the other way round or, unlabelled, with only the legs or the arms the other way round — and ranked with the same terms) ends over 30 mm PA from itself (refit: the drawing as read cannot hold it), or stays within 30 mm and costs less than the third returned reading (missed: the search never found it) or more (outranked: the ranking prefers others)");
}
