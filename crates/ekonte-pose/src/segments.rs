//! Strokes to line segments: what a free-hand stick figure says, as straight pieces and head circles.
//!
//! Each stroke is thinned (duplicate points dropped, very long strokes resampled), recognised as a
//! closed head circle when it returns to its start and keeps a steady distance from its centroid,
//! and otherwise simplified with Ramer–Douglas–Peucker (Ramer 1972; Douglas & Peucker 1973) at a
//! tolerance relative to the figure's size. The simplified polyline is split at its corners
//! (turning angle above [`CORNER_DEG`]); pieces that continue one line, within a stroke or across
//! strokes, are merged, and short hooks at stroke ends (over-shoot, a pen flick) are dropped. A
//! stroke that carries a `part` label is trusted: it becomes exactly one segment (or circle) of that
//! part, whatever its shape. Drawing order and direction do not matter.

use crate::sketch::{Sketch, SketchError, MAX_LINES};
use ekonte_motion::Part;
use nalgebra::Vector2;

/// A turn sharper than this (degrees) between two simplified pieces is a corner (a joint).
pub const CORNER_DEG: f64 = 28.0;
/// How far (share of the figure's extent) a straight piece's slight bend, its joint hint, may
/// stand off the piece's chord: a limb of half the extent bending just under a corner's angle at
/// its middle stands 6 % off.
pub const BEND_MAX_OFF: f64 = 0.1;
/// Two pieces whose directions differ by less than this (degrees) may continue one line.
pub const COLLINEAR_DEG: f64 = 14.0;

/// A straight drawn piece, in image pixels. `part` is set when the stroke was labelled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineSegment {
    pub a: Vector2<f64>,
    pub b: Vector2<f64>,
    pub part: Option<Part>,
}

impl LineSegment {
    pub fn length(&self) -> f64 {
        (self.b - self.a).norm()
    }

    pub fn midpoint(&self) -> Vector2<f64> {
        (self.a + self.b) / 2.0
    }

    /// Unit direction a → b (zero for a degenerate segment).
    pub fn direction(&self) -> Vector2<f64> {
        let d = self.b - self.a;
        let n = d.norm();
        if n > 0.0 {
            d / n
        } else {
            Vector2::zeros()
        }
    }

    /// Distance from a point to the segment.
    pub fn distance_to(&self, p: &Vector2<f64>) -> f64 {
        point_segment_distance(p, &self.a, &self.b)
    }
}

/// A closed stroke read as a head.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeadCircle {
    pub centre: Vector2<f64>,
    pub radius: f64,
}

/// The drawing of one figure as straight pieces and head circles.
#[derive(Clone, Debug, PartialEq)]
pub struct Drawing {
    pub segments: Vec<LineSegment>,
    pub circles: Vec<HeadCircle>,
    /// The larger side of the figure's bounding box, pixels (sets every tolerance).
    pub extent_px: f64,
    /// Each segment's joint hints (one list per segment, in the same order): points inside the
    /// straight line where a joint was drawn though the line goes on — where two strokes that
    /// continue one line were merged, and where a stroke bends too little to count as a corner (a
    /// nearly straight limb drawn in one go). A straight limb is split there.
    pub joint_hints: Vec<Vec<Vector2<f64>>>,
    /// Short pieces dropped at the ends of strokes as hooks (a pen's flick, or a lower limb seen
    /// nearly end-on and drawn on in one stroke), from the stroke's side outward.
    pub tails: Vec<LineSegment>,
}

/// Distance from `p` to the segment (a, b).
pub fn point_segment_distance(p: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    let d = b - a;
    let len2 = d.norm_squared();
    if len2 <= 0.0 {
        return (p - a).norm();
    }
    let t = ((p - a).dot(&d) / len2).clamp(0.0, 1.0);
    (p - (a + d * t)).norm()
}

/// Distance from `p` to the infinite line through a and b.
fn point_line_distance(p: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    let d = b - a;
    let len = d.norm();
    if len <= 0.0 {
        return (p - a).norm();
    }
    (d.x * (p.y - a.y) - d.y * (p.x - a.x)).abs() / len
}

/// Ramer–Douglas–Peucker simplification: the subset of `points` (always keeping both ends) such
/// that every dropped point lies within `epsilon` of the simplified polyline. Iterative, so a
/// pathological stroke cannot overflow the stack.
pub fn rdp(points: &[Vector2<f64>], epsilon: f64) -> Vec<Vector2<f64>> {
    if points.len() < 3 {
        return points.to_vec();
    }
    let mut keep = vec![false; points.len()];
    keep[0] = true;
    keep[points.len() - 1] = true;
    let mut stack = vec![(0usize, points.len() - 1)];
    while let Some((s, e)) = stack.pop() {
        if e <= s + 1 {
            continue;
        }
        let (mut best, mut best_d) = (s, -1.0);
        for i in s + 1..e {
            let d = point_segment_distance(&points[i], &points[s], &points[e]);
            if d > best_d {
                best = i;
                best_d = d;
            }
        }
        if best_d > epsilon {
            keep[best] = true;
            stack.push((s, best));
            stack.push((best, e));
        }
    }
    points
        .iter()
        .zip(keep)
        .filter_map(|(p, k)| k.then_some(*p))
        .collect()
}

/// Drops repeated points and resamples very long strokes to at most `max` points.
fn thin(points: &[Vector2<f64>], min_step: f64, max: usize) -> Vec<Vector2<f64>> {
    let mut out: Vec<Vector2<f64>> = Vec::with_capacity(points.len().min(max));
    for p in points {
        if out.last().is_none_or(|q| (p - q).norm() >= min_step) {
            out.push(*p);
        }
    }
    if let (Some(last), Some(kept)) = (points.last(), out.last()) {
        if last != kept {
            out.push(*last);
        }
    }
    if out.len() > max {
        let step = out.len() as f64 / max as f64;
        let n = out.len();
        let mut s: Vec<_> = (0..max).map(|i| out[(i as f64 * step) as usize]).collect();
        s.push(out[n - 1]);
        out = s;
    }
    out
}

fn path_length(points: &[Vector2<f64>]) -> f64 {
    points.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// A closed stroke whose points keep a steady distance from their centroid is a head circle.
fn as_circle(points: &[Vector2<f64>], extent: f64) -> Option<HeadCircle> {
    if points.len() < 6 {
        return None;
    }
    let len = path_length(points);
    let gap = (points[0] - points[points.len() - 1]).norm();
    if len < 0.04 * extent || gap > 0.25 * len {
        return None;
    }
    let centre = points.iter().sum::<Vector2<f64>>() / points.len() as f64;
    let radii: Vec<f64> = points.iter().map(|p| (p - centre).norm()).collect();
    let mean = radii.iter().sum::<f64>() / radii.len() as f64;
    if mean <= 0.0 {
        return None;
    }
    let sd = (radii.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / radii.len() as f64).sqrt();
    // A circle's path is about 2πr; a back-and-forth line is not steady in radius.
    (sd < 0.3 * mean && len > 4.0 * mean).then_some(HeadCircle {
        centre,
        radius: mean,
    })
}

/// The two extreme points of a point set along its principal axis.
fn principal_extremes(points: &[Vector2<f64>]) -> (Vector2<f64>, Vector2<f64>) {
    let n = points.len() as f64;
    let c = points.iter().sum::<Vector2<f64>>() / n;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in points {
        let d = p - c;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let axis = Vector2::new(angle.cos(), angle.sin());
    let (mut lo, mut hi) = (points[0], points[0]);
    let (mut tlo, mut thi) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in points {
        let t = (p - c).dot(&axis);
        if t < tlo {
            tlo = t;
            lo = *p;
        }
        if t > thi {
            thi = t;
            hi = *p;
        }
    }
    // Keep the drawing direction (first point's end first).
    if (points[0] - hi).norm() < (points[0] - lo).norm() {
        (hi, lo)
    } else {
        (lo, hi)
    }
}

fn angle_between(u: &Vector2<f64>, v: &Vector2<f64>) -> f64 {
    u.dot(v).clamp(-1.0, 1.0).acos().to_degrees()
}

/// Splits a simplified polyline at its corners and merges pieces that go on in one direction.
/// Short pieces dropped at its ends go to `tails`, from the stroke's side outward.
fn polyline_pieces(
    verts: &[Vector2<f64>],
    extent: f64,
    tails: &mut Vec<(Vector2<f64>, Vector2<f64>)>,
) -> Vec<(Vector2<f64>, Vector2<f64>)> {
    let mut pieces: Vec<(Vector2<f64>, Vector2<f64>)> = verts
        .windows(2)
        .filter(|w| (w[1] - w[0]).norm() > 1e-9)
        .map(|w| (w[0], w[1]))
        .collect();
    // Merge consecutive pieces that turn less than a corner.
    let mut merged: Vec<(Vector2<f64>, Vector2<f64>)> = Vec::new();
    for p in pieces.drain(..) {
        if let Some(last) = merged.last_mut() {
            let u = (last.1 - last.0).normalize();
            let v = (p.1 - p.0).normalize();
            if angle_between(&u, &v) < CORNER_DEG {
                last.1 = p.1;
                continue;
            }
        }
        merged.push(p);
    }
    // Hooks at the ends (a flick of the pen, over-shoot back along the line) are dropped.
    let hook = 0.05 * extent;
    while merged.len() > 1 && (merged[0].1 - merged[0].0).norm() < hook {
        let (a, b) = merged.remove(0);
        tails.push((b, a));
    }
    while merged.len() > 1
        && (merged[merged.len() - 1].1 - merged[merged.len() - 1].0).norm() < hook
    {
        if let Some(t) = merged.pop() {
            tails.push(t);
        }
    }
    // A tiny interior piece between two corners: join its neighbours at its midpoint.
    let mut i = 1;
    while i + 1 < merged.len() {
        if (merged[i].1 - merged[i].0).norm() < hook {
            let mid = (merged[i].0 + merged[i].1) / 2.0;
            merged[i - 1].1 = mid;
            merged[i + 1].0 = mid;
            merged.remove(i);
        } else {
            i += 1;
        }
    }
    merged
}

/// Merges pairs of unlabelled segments that continue one line (nearly collinear, ends close, not
/// overlapping much), until none is left.
fn merge_continuations(
    segments: &mut Vec<LineSegment>,
    hints: &mut Vec<Vec<Vector2<f64>>>,
    extent: f64,
) {
    let gap_tol = 0.025 * extent;
    let off_tol = 0.02 * extent;
    loop {
        let mut found = None;
        'outer: for i in 0..segments.len() {
            for j in i + 1..segments.len() {
                let (s, t) = (&segments[i], &segments[j]);
                if s.part.is_some() || t.part.is_some() {
                    continue;
                }
                if angle_between(&s.direction(), &t.direction()) > COLLINEAR_DEG
                    && angle_between(&s.direction(), &(-t.direction())) > COLLINEAR_DEG
                {
                    continue;
                }
                let ends = [(s.a, t.a), (s.a, t.b), (s.b, t.a), (s.b, t.b)];
                let gap = ends
                    .iter()
                    .map(|(p, q)| (p - q).norm())
                    .fold(f64::INFINITY, f64::min);
                if gap > gap_tol {
                    continue;
                }
                // Not through a junction: where other lines also end (a pelvis with legs, a neck
                // with arms), two collinear pieces are two parts.
                let (p, q) = ends
                    .iter()
                    .copied()
                    .min_by(|x, y| (x.0 - x.1).norm().total_cmp(&(y.0 - y.1).norm()))
                    .unwrap_or((s.a, t.a));
                let joint = (p + q) / 2.0;
                let junction = segments.iter().enumerate().any(|(k, o)| {
                    k != i
                        && k != j
                        && ((o.a - joint).norm() < 2.0 * gap_tol
                            || (o.b - joint).norm() < 2.0 * gap_tol)
                });
                if junction {
                    continue;
                }
                if point_line_distance(&t.a, &s.a, &s.b) > off_tol
                    || point_line_distance(&t.b, &s.a, &s.b) > off_tol
                {
                    continue;
                }
                // The merged line must be longer than either piece (they continue, not overlap).
                let pts = [s.a, s.b, t.a, t.b];
                let (a, b) = principal_extremes(&pts);
                let merged = (b - a).norm();
                if merged < 0.9 * (s.length() + t.length()) {
                    continue;
                }
                found = Some((i, j, a, b, joint));
                break 'outer;
            }
        }
        match found {
            Some((i, j, a, b, joint)) => {
                segments[i] = LineSegment { a, b, part: None };
                segments.remove(j);
                let merged = hints.remove(j);
                hints[i].extend(merged);
                hints[i].push(joint);
            }
            None => return,
        }
    }
}

/// Reads the sketch's strokes as straight segments and head circles; more than [`MAX_LINES`] of
/// them, before merging, is not a stick figure ([`SketchError::TooManyLines`]).
pub fn extract(sketch: &Sketch) -> Result<Drawing, SketchError> {
    let extent = sketch.extent_px().max(1.0);
    let eps = (0.03 * extent).max(1.5);
    let mut segments = Vec::new();
    let mut circles = Vec::new();
    let mut labelled: Vec<(Part, Vec<Vector2<f64>>)> = Vec::new();
    let mut hints = Vec::new();
    let mut tails = Vec::new();
    for stroke in &sketch.strokes {
        let pts = thin(&stroke.points, 0.25, 4000);
        if let Some(part) = stroke.part {
            match labelled.iter_mut().find(|(p, _)| *p == part) {
                Some((_, all)) => all.extend(pts),
                None => labelled.push((part, pts)),
            }
            continue;
        }
        if pts.len() < 2 || path_length(&pts) < 0.02 * extent {
            continue; // a dot or a speck
        }
        if let Some(c) = as_circle(&pts, extent) {
            circles.push(c);
            continue;
        }
        let verts = rdp(&pts, eps);
        let mut ends = Vec::new();
        for (a, b) in polyline_pieces(&verts, extent, &mut ends) {
            hints.push(slight_bend(&pts, &a, &b, extent).into_iter().collect());
            segments.push(LineSegment { a, b, part: None });
        }
        tails.extend(
            ends.into_iter()
                .filter(|(a, b)| (b - a).norm() >= 0.015 * extent)
                .map(|(a, b)| LineSegment { a, b, part: None }),
        );
    }
    let count = segments.len() + circles.len() + labelled.len();
    if count > MAX_LINES {
        return Err(SketchError::TooManyLines { count });
    }
    merge_continuations(&mut segments, &mut hints, extent);
    for (part, pts) in labelled {
        if pts.len() < 2 {
            continue;
        }
        if part == Part::Head {
            if let Some(c) = as_circle(&pts, extent) {
                circles.push(c);
                continue;
            }
        }
        let (a, b) = principal_extremes(&pts);
        if (b - a).norm() > 1e-6 {
            segments.push(LineSegment {
                a,
                b,
                part: Some(part),
            });
            hints.push(Vec::new());
        }
    }
    Ok(Drawing {
        segments,
        circles,
        extent_px: extent,
        joint_hints: hints,
        tails,
    })
}

/// The point of a stroke's straight piece (a, b) that stands farthest off its chord, when it
/// stands off more than 1 % of the figure's extent in the piece's middle (between 15 % and 85 % of
/// its length): a slight bend, where a nearly straight limb's middle joint is. A hand's wobble is
/// a fraction of that.
fn slight_bend(
    points: &[Vector2<f64>],
    a: &Vector2<f64>,
    b: &Vector2<f64>,
    extent: f64,
) -> Option<Vector2<f64>> {
    let d = b - a;
    let len = d.norm();
    if len < 0.1 * extent {
        return None;
    }
    let u = d / len;
    let mut best: Option<(f64, Vector2<f64>)> = None;
    for p in points {
        let t = (p - a).dot(&u) / len;
        if !(0.15..=0.85).contains(&t) {
            continue;
        }
        let off = (p - a).perp(&u).abs();
        // Points of other pieces of the stroke are far off this one.
        if off > BEND_MAX_OFF * extent {
            continue;
        }
        if best.is_none_or(|(o, _)| off > o) {
            best = Some((off, *p));
        }
    }
    best.filter(|(o, _)| *o > 0.01 * extent).map(|(_, p)| p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sketch::Stroke;

    fn v(x: f64, y: f64) -> Vector2<f64> {
        Vector2::new(x, y)
    }

    fn sketch(strokes: Vec<Vec<Vector2<f64>>>) -> Sketch {
        Sketch::new(
            800.0,
            600.0,
            40.0,
            strokes
                .into_iter()
                .map(|points| Stroke { points, part: None })
                .collect(),
        )
        .expect("valid sketch")
    }

    /// Points along a polyline every `step` px, with a deterministic sideways wobble.
    fn dense(verts: &[Vector2<f64>], step: f64, wobble: f64) -> Vec<Vector2<f64>> {
        let mut out = Vec::new();
        let mut k = 0usize;
        for w in verts.windows(2) {
            let d = w[1] - w[0];
            let n = (d.norm() / step).ceil().max(1.0) as usize;
            let perp = v(-d.y, d.x).normalize();
            for i in 0..n {
                k += 1;
                let off = wobble * ((k as f64) * 1.7).sin();
                out.push(w[0] + d * (i as f64 / n as f64) + perp * off);
            }
        }
        out.push(*verts.last().expect("non-empty"));
        out
    }

    /// The lines of a sketch that reads.
    fn read(s: &Sketch) -> Drawing {
        extract(s).expect("a stick figure's lines")
    }

    fn near(p: Vector2<f64>, q: Vector2<f64>, tol: f64) -> bool {
        (p - q).norm() < tol
    }

    fn has_segment(d: &Drawing, a: Vector2<f64>, b: Vector2<f64>, tol: f64) -> bool {
        d.segments.iter().any(|s| {
            (near(s.a, a, tol) && near(s.b, b, tol)) || (near(s.a, b, tol) && near(s.b, a, tol))
        })
    }

    #[test]
    fn rdp_keeps_corners_and_drops_collinear_points() {
        let pts = vec![
            v(0.0, 0.0),
            v(1.0, 0.01),
            v(2.0, 0.0),
            v(2.0, 1.0),
            v(2.0, 2.0),
        ];
        let s = rdp(&pts, 0.1);
        assert_eq!(s, vec![v(0.0, 0.0), v(2.0, 0.0), v(2.0, 2.0)]);
    }

    #[test]
    fn an_arm_drawn_as_one_bent_stroke_is_two_segments() {
        // shoulder → elbow → wrist, wobbly, drawn in one go, plus a torso so the figure is big enough.
        let (sh, el, wr) = (v(300.0, 200.0), v(380.0, 260.0), v(460.0, 200.0));
        let d = read(&sketch(vec![
            dense(&[sh, el, wr], 3.0, 1.5),
            dense(&[v(300.0, 150.0), v(300.0, 400.0)], 3.0, 0.0),
        ]));
        assert_eq!(d.segments.len(), 3, "{:?}", d.segments);
        assert!(has_segment(&d, sh, el, 8.0), "{:?}", d.segments);
        assert!(has_segment(&d, el, wr, 8.0), "{:?}", d.segments);
        // Drawn backwards, the same pieces come out.
        let d2 = read(&sketch(vec![
            dense(&[wr, el, sh], 3.0, 1.5),
            dense(&[v(300.0, 400.0), v(300.0, 150.0)], 3.0, 0.0),
        ]));
        assert!(has_segment(&d2, sh, el, 8.0) && has_segment(&d2, el, wr, 8.0));
    }

    #[test]
    fn a_line_drawn_in_two_strokes_is_merged_and_a_hook_is_dropped() {
        let d = read(&sketch(vec![
            dense(&[v(100.0, 100.0), v(100.0, 240.0)], 4.0, 0.5),
            // continues the line after a small gap, drawn the other way, with a flick at its end
            dense(
                &[v(101.0, 400.0), v(100.0, 245.0), v(110.0, 252.0)],
                4.0,
                0.5,
            ),
        ]));
        assert_eq!(d.segments.len(), 1, "{:?}", d.segments);
        assert!(
            has_segment(&d, v(100.0, 100.0), v(101.0, 400.0), 6.0),
            "{:?}",
            d.segments
        );
    }

    #[test]
    fn a_closed_stroke_is_a_head_circle() {
        let circle: Vec<_> = (0..=40)
            .map(|i| {
                let t = i as f64 / 40.0 * std::f64::consts::TAU;
                v(
                    400.0 + 30.0 * t.cos(),
                    100.0 + 30.0 * t.sin() + 1.5 * (5.0 * t).sin(),
                )
            })
            .collect();
        let d = read(&sketch(vec![
            circle,
            dense(&[v(400.0, 130.0), v(400.0, 330.0)], 4.0, 0.0),
        ]));
        assert_eq!(d.circles.len(), 1);
        assert!(near(d.circles[0].centre, v(400.0, 100.0), 2.0));
        assert!((d.circles[0].radius - 30.0).abs() < 3.0);
        assert_eq!(d.segments.len(), 1);
    }

    #[test]
    fn a_labelled_stroke_is_one_segment_of_that_part() {
        let s = Sketch::new(
            800.0,
            600.0,
            40.0,
            vec![
                Stroke {
                    points: dense(
                        &[v(300.0, 200.0), v(380.0, 260.0), v(460.0, 200.0)],
                        3.0,
                        0.0,
                    ),
                    part: Some(Part::UpperArmL),
                },
                Stroke {
                    points: vec![v(300.0, 150.0), v(300.0, 400.0)],
                    part: None,
                },
            ],
        )
        .expect("valid");
        let d = read(&s);
        let labelled: Vec<_> = d.segments.iter().filter(|s| s.part.is_some()).collect();
        assert_eq!(labelled.len(), 1);
        assert_eq!(labelled[0].part, Some(Part::UpperArmL));
        assert!((labelled[0].length() - 160.0).abs() < 1.0);
    }

    #[test]
    fn joints_inside_straight_lines_are_kept_as_hints_and_end_hooks_as_tails() {
        // A straight arm drawn as two strokes meeting at the elbow: one line, the elbow a hint.
        let d = read(&sketch(vec![
            vec![v(100.0, 100.0), v(180.0, 100.0)],
            vec![v(180.0, 100.0), v(300.0, 102.0)],
            vec![v(100.0, 150.0), v(100.0, 400.0)],
        ]));
        assert_eq!(d.segments.len(), 2, "{:?}", d.segments);
        assert!(
            d.joint_hints
                .iter()
                .flatten()
                .any(|h| near(*h, v(180.0, 100.0), 1.0)),
            "{:?}",
            d.joint_hints
        );
        // One stroke bending by 8° at (200, 300): below the corner angle, so one line, but the
        // bend is a hint. A 16 px flick at its end (over the simplification's 10.5 px, under the
        // hook's 17.5 px) is dropped as a hook and kept as a tail.
        let bend = v(200.0, 300.0);
        let end = bend + v(150.0, 0.0);
        let tip = bend
            + v(
                -150.0 * 8f64.to_radians().cos(),
                -150.0 * 8f64.to_radians().sin(),
            );
        let flick = end + v(0.0, 16.0);
        let d = read(&sketch(vec![
            dense(&[tip, bend, end, flick], 3.0, 0.0),
            vec![v(100.0, 50.0), v(100.0, 400.0)],
        ]));
        assert_eq!(d.segments.len(), 2, "{:?}", d.segments);
        assert!(
            d.joint_hints.iter().flatten().any(|h| near(*h, bend, 3.0)),
            "{:?}",
            d.joint_hints
        );
        assert!(
            d.tails
                .iter()
                .any(|t| near(t.a, end, 3.0) && near(t.b, flick, 3.0)),
            "{:?}",
            d.tails
        );
    }

    #[test]
    fn crossing_lines_are_not_merged() {
        let d = read(&sketch(vec![
            vec![v(100.0, 100.0), v(300.0, 300.0)],
            vec![v(100.0, 300.0), v(300.0, 100.0)],
            vec![v(100.0, 310.0), v(300.0, 330.0)],
        ]));
        assert_eq!(d.segments.len(), 3);
    }

    #[test]
    fn a_scribble_of_more_lines_than_a_figure_has_is_refused_before_the_merge() {
        // Zigzags of 20 pieces each: 12 read (240 pieces), 13 are refused with their count.
        let zigzag = |row: usize| -> Vec<Vector2<f64>> {
            let y = 20.0 + 45.0 * row as f64;
            (0..21)
                .map(|i| {
                    v(
                        20.0 + 30.0 * i as f64,
                        y + if i % 2 == 0 { 0.0 } else { 40.0 },
                    )
                })
                .collect()
        };
        let rows = |n: usize| sketch((0..n).map(zigzag).collect());
        let d = read(&rows(12));
        assert_eq!(
            d.segments.len(),
            12 * 20,
            "every zigzag piece is its own line"
        );
        match extract(&rows(13)) {
            Err(SketchError::TooManyLines { count }) => assert_eq!(count, 13 * 20),
            other => panic!("13 zigzags read as {other:?}"),
        }
        let message = SketchError::TooManyLines { count: 260 }.to_string();
        assert!(
            message.contains("260") && message.contains("256"),
            "{message}"
        );
    }
}
