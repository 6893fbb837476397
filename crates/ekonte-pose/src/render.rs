//! Drawing a known 3D pose as a stick-figure sketch, the way people draw them: for tests with known
//! answers and for the benchmark.
//!
//! The figure's joints (camera space) are projected through the sketch's camera. Each part is a
//! stroke between its joints' images; the "child" style starts the arms at the neck and the legs at
//! the pelvis and draws the head as a circle beyond the head joint (centre 0.1 m further along
//! neck → head, radius 0.1 m). Options add end-point noise (σ as a share of the figure's image
//! height), wobbly polylines instead of two-point strokes, arms and legs drawn in one stroke each,
//! labels, missing parts, a ground line under the feet, feet, shoulder and hip lines, hands as
//! circles, a head circle on an adult figure, and strokes gone over twice. Stroke order and
//! direction are shuffled.

use crate::camera::Camera;
use crate::sketch::{Sketch, SketchError, Stroke};
use ekonte_motion::{Joint, JointPositions, Part};
use nalgebra::Vector2;
use rand::seq::SliceRandom;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// How to draw a figure.
#[derive(Clone, Debug, Default)]
pub struct DrawOptions {
    /// Label every stroke with its part.
    pub labelled: bool,
    /// Arms from the neck, legs from the pelvis, head as a circle.
    pub child: bool,
    /// End-point noise, σ as a share of the figure's image height.
    pub noise: f64,
    /// Strokes as dense, slightly wobbly polylines.
    pub polyline: bool,
    /// Upper arm and forearm (thigh and shin) in one stroke.
    pub limbs_one_stroke: bool,
    /// Parts left undrawn.
    pub omit: Vec<Part>,
    /// An unlabelled ground line under the feet, wider than the figure (a storyboard's usual
    /// extra stroke, which no part explains).
    pub ground: bool,
    /// The head as a circle (as the child style draws it) on a figure whose limbs start at the
    /// shoulders and hips.
    pub head_circle: bool,
    /// A foot at each ankle: an unlabelled line 0.15 m forward along the ground (no part of the
    /// ten-part body).
    pub feet: bool,
    /// A shoulder line and a hip line across the body, unlabelled (no part of the ten-part
    /// body; the limbs start at their ends).
    pub girdles: bool,
    /// With `girdles`, each line drawn as two strokes out from its middle (a T at the neck).
    pub girdles_halved: bool,
    /// A small circle (0.04 m) round each wrist for a hand, unlabelled.
    pub hands: bool,
    /// Three strokes (every other one in body order, from the first) drawn twice, the second
    /// time 0.7 % of the figure's height off, as a sketcher goes over a line again.
    pub retrace: bool,
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.gen::<f64>();
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The figure's image height (pixels) under the camera.
pub fn figure_height_px(camera: &Camera, joints: &JointPositions) -> f64 {
    let ys: Vec<f64> = joints.0.iter().map(|p| camera.project(p).y).collect();
    let lo = ys.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = ys.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    hi - lo
}

/// Draws the figure. Fails only if the result is not a valid sketch (for example off-screen).
pub fn draw(
    camera: &Camera,
    joints: &JointPositions,
    opts: &DrawOptions,
    rng: &mut ChaCha8Rng,
) -> Result<Sketch, SketchError> {
    let img = |j: Joint| camera.project(&joints.get(j));
    let height = figure_height_px(camera, joints).max(1.0);
    let sigma = opts.noise * height;
    // (vertices, label) per stroke.
    let mut strokes: Vec<(Vec<Vector2<f64>>, Option<Part>)> = Vec::new();
    let drawn = |p: Part| !opts.omit.contains(&p);
    let start_of = |p: Part| {
        let (prox, _) = p.joints();
        if opts.child {
            match p {
                Part::UpperArmL | Part::UpperArmR => return img(Joint::Neck),
                Part::ThighL | Part::ThighR => return img(Joint::Pelvis),
                _ => {}
            }
        }
        img(prox)
    };
    let mut done: Vec<Part> = Vec::new();
    if opts.limbs_one_stroke {
        for (upper, lower) in [
            (Part::UpperArmL, Part::ForearmL),
            (Part::UpperArmR, Part::ForearmR),
            (Part::ThighL, Part::ShinL),
            (Part::ThighR, Part::ShinR),
        ] {
            if drawn(upper) && drawn(lower) {
                let (_, mid) = upper.joints();
                let (_, end) = lower.joints();
                strokes.push((vec![start_of(upper), img(mid), img(end)], None));
                done.push(upper);
                done.push(lower);
            }
        }
    }
    for p in Part::ALL {
        if done.contains(&p) || !drawn(p) {
            continue;
        }
        let label = opts.labelled.then_some(p);
        if p == Part::Head && (opts.child || opts.head_circle) {
            let neck = joints.get(Joint::Neck);
            let head = joints.get(Joint::Head);
            let dir = (head - neck).normalize();
            let centre3 = head + dir * 0.1;
            let centre = camera.project(&centre3);
            let r = camera.focal_px * 0.1 / (-centre3.z).max(0.1);
            let phase: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
            strokes.push((circle_points(centre, r, 28, phase), label));
            continue;
        }
        let (_, distal) = p.joints();
        strokes.push((vec![start_of(p), img(distal)], label));
    }
    if opts.feet {
        let lat = joints.get(Joint::HipL) - joints.get(Joint::HipR);
        let up = joints.get(Joint::Neck) - joints.get(Joint::Pelvis);
        let fwd = up.cross(&lat);
        let fwd = nalgebra::Vector3::new(fwd.x, 0.0, fwd.z).normalize();
        for a in [Joint::AnkleL, Joint::AnkleR] {
            let p = joints.get(a);
            strokes.push((
                vec![camera.project(&p), camera.project(&(p + fwd * 0.15))],
                None,
            ));
        }
    }
    if opts.girdles {
        for (a, b) in [
            (Joint::ShoulderL, Joint::ShoulderR),
            (Joint::HipL, Joint::HipR),
        ] {
            if opts.girdles_halved {
                let mid = (img(a) + img(b)) / 2.0;
                strokes.push((vec![mid, img(a)], None));
                strokes.push((vec![mid, img(b)], None));
            } else {
                strokes.push((vec![img(a), img(b)], None));
            }
        }
    }
    if opts.hands {
        for w in [Joint::WristL, Joint::WristR] {
            let p = joints.get(w);
            let r = camera.focal_px * 0.04 / (-p.z).max(0.1);
            strokes.push((circle_points(camera.project(&p), r, 20, 0.0), None));
        }
    }
    // Noise on every vertex except on circles (a circle's wobble is drawn separately).
    let mut out = Vec::new();
    for (verts, part) in strokes {
        let is_circle = verts.len() > 10;
        let verts: Vec<Vector2<f64>> = if is_circle {
            verts
                .iter()
                .map(|v| v + Vector2::new(gauss(rng), gauss(rng)) * (0.15 * sigma))
                .collect()
        } else {
            verts
                .iter()
                .map(|v| v + Vector2::new(gauss(rng), gauss(rng)) * sigma)
                .collect()
        };
        let mut points = if opts.polyline && !is_circle {
            densify(&verts, 4.0, 0.004 * height, rng)
        } else {
            verts
        };
        if rng.gen_bool(0.5) {
            points.reverse();
        }
        out.push(Stroke { points, part });
    }
    if opts.ground {
        let pts = out.iter().flat_map(|s| s.points.iter());
        let (x0, x1, y1) = pts.fold(
            (f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY),
            |(x0, x1, y1), p| (x0.min(p.x), x1.max(p.x), y1.max(p.y)),
        );
        let margin = 0.1 * height;
        out.push(Stroke {
            points: vec![
                Vector2::new(x0 - margin, y1 + 0.03 * height),
                Vector2::new(x1 + margin, y1 + 0.03 * height),
            ],
            part: None,
        });
    }
    if opts.retrace {
        let off = Vector2::new(0.006 * height, -0.004 * height);
        let again: Vec<Stroke> = out
            .iter()
            .step_by(2)
            .take(3)
            .map(|s| Stroke {
                points: s.points.iter().map(|p| p + off).collect(),
                part: s.part,
            })
            .collect();
        out.extend(again);
    }
    out.shuffle(rng);
    Sketch::new(camera.width, camera.height, camera_fov_deg(camera), out)
}

/// A closed polyline of `n` pieces round `centre` at radius `r`, starting at angle `phase`.
pub(crate) fn circle_points(
    centre: Vector2<f64>,
    r: f64,
    n: usize,
    phase: f64,
) -> Vec<Vector2<f64>> {
    (0..=n)
        .map(|i| {
            let t = phase + i as f64 / n as f64 * std::f64::consts::TAU;
            centre + Vector2::new(t.cos(), t.sin()) * r
        })
        .collect()
}

/// The vertical field of view a camera was built with.
pub fn camera_fov_deg(camera: &Camera) -> f64 {
    (2.0 * (camera.height / 2.0 / camera.focal_px).atan()).to_degrees()
}

/// A polyline through `verts` with a point every `step` pixels and a smooth sideways wobble.
fn densify(
    verts: &[Vector2<f64>],
    step: f64,
    wobble: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<Vector2<f64>> {
    let mut out = Vec::new();
    let phase: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
    for w in verts.windows(2) {
        let d = w[1] - w[0];
        let len = d.norm();
        let n = (len / step).ceil().max(1.0) as usize;
        let perp = if len > 0.0 {
            Vector2::new(-d.y, d.x) / len
        } else {
            Vector2::zeros()
        };
        for i in 0..n {
            let t = i as f64 / n as f64;
            let off = wobble * (phase + 9.0 * t).sin() * (std::f64::consts::PI * t).sin();
            out.push(w[0] + d * t + perp * off);
        }
    }
    if let Some(last) = verts.last() {
        out.push(*last);
    }
    out
}
