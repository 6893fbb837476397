//! Segmentation of a motion curve by minimum description length (ARCHITECTURE.md,
//! "Segmentation by minimum description length"; Rissanen, "Modeling by shortest data
//! description", Automatica 14, 1978).
//!
//! Over a candidate segment every coordinate d of the eigenspace curve g_t is fitted with a
//! quadratic y(τ) = a + bτ + cτ² (τ ∈ [0, 1) across the segment) by robust least squares:
//! iteratively reweighted least squares with Cauchy weights w = 1 / (1 + (r / c)²), c = 2.385 σ
//! (Holland & Welsch, 1977), at most [`SegmentParams::irls_iterations`] rounds. The segment's
//! description length, in bits, is
//!
//! - **model**: per coordinate its three coefficients and the segment's two end points, each a value
//!   within the coordinate's range R_d at resolution ε: 5 · log₂(R_d / ε); plus log₂ N for where
//!   the segment ends;
//! - **outliers**: a frame whose residual in any coordinate exceeds `outlier_threshold · σ` is coded
//!   as a free point in the eigenspace's range, Σ_d log₂(R_d / ε), plus which of the segment's m
//!   frames it is, log₂ m;
//! - **residuals**: every value of the other frames under a Gaussian at resolution ε:
//!   (r/σ)² · log₂e / 2 + log₂(σ/ε) + log₂(2π) / 2.
//!
//! A segment is split at the point that most reduces the total length, recursively, while
//! L(whole) > L(left) + L(right). Finding that point exactly would refit every candidate robustly;
//! instead the candidates are ranked by their plain least-squares length, which prefix sums of
//! τʲ and τʲ·y give in O(1) per candidate, and the best few are then compared with the robust
//! length, which also decides whether to split. Because the robust length saturates once residuals
//! pass the outlier threshold (a curve of many pieces may not shorten with any single split), a
//! split is also made when the uncapped Gaussian length falls; afterwards every boundary is moved
//! to its best place between its neighbours and neighbouring segments are merged, largest saving
//! first, while L(left) + L(right) > L(union) under the robust length — so the final segmentation
//! satisfies the architecture's criterion at every boundary. The curve is first decimated to about
//! [`SegmentParams::work_fps`] (integer step), so capture at 120 fps and at 30 fps is treated alike;
//! boundaries are mapped back to the input frames. Everything is deterministic.
//!
//! ε and σ are given relative to a scale (the square root of the eigenspace's first eigenvalue, see
//! [`segment_curve`]), so the defaults suit any library.

use crate::clip::Clip;
use crate::eigenspace::{EigenError, Eigenspace, KChoice};
use crate::features;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Parameters of the segmentation, with documented defaults ([`SegmentParams::default`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmentParams {
    /// Coding resolution ε, relative to the scale. Default 0.001.
    pub epsilon: f64,
    /// Residual noise σ, relative to the scale. Default 0.05.
    pub sigma: f64,
    /// A frame whose residual in any coordinate passes this many σ is an outlier. Default 3.
    pub outlier_threshold: f64,
    /// Shortest segment, seconds. Default 0.3 s.
    pub min_length_s: f64,
    /// The curve is decimated to about this rate before segmenting. Default 30 fps.
    pub work_fps: f64,
    /// Most IRLS rounds per fit. Default 4.
    pub irls_iterations: usize,
    /// How many of the best least-squares split candidates are refitted robustly. Default 3.
    pub robust_candidates: usize,
}

impl Default for SegmentParams {
    fn default() -> Self {
        SegmentParams {
            epsilon: 0.001,
            sigma: 0.05,
            outlier_threshold: 3.0,
            min_length_s: 0.3,
            work_fps: 30.0,
            irls_iterations: 4,
            robust_candidates: 3,
        }
    }
}

/// One segment: frames `start..end` of the input, with its quadratic per coordinate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    pub start: usize,
    pub end: usize,
    /// Per coordinate, (a, b, c) of y(τ) = a + bτ + cτ² with τ = (frame − start) / (end − start).
    pub coefficients: Vec<[f64; 3]>,
    /// Description length of the segment, bits.
    pub bits: f64,
}

/// The segments of a curve, covering every frame in order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Segmentation {
    pub fps: f64,
    pub frames: usize,
    pub dims: usize,
    pub segments: Vec<Segment>,
}

/// The contract's segments JSON: `{"fps","frames","dims","segments":[{"start","end"}]}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmentsJson {
    pub fps: f64,
    pub frames: usize,
    pub dims: usize,
    pub segments: Vec<Span>,
}

/// A frame range, start inclusive, end exclusive.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Span {
    pub start: usize,
    pub end: usize,
}

impl Segmentation {
    pub fn to_contract(&self) -> SegmentsJson {
        SegmentsJson {
            fps: self.fps,
            frames: self.frames,
            dims: self.dims,
            segments: self
                .segments
                .iter()
                .map(|s| Span {
                    start: s.start,
                    end: s.end,
                })
                .collect(),
        }
    }

    /// Interior boundaries (the start frame of every segment but the first).
    pub fn boundaries(&self) -> Vec<usize> {
        self.segments.iter().skip(1).map(|s| s.start).collect()
    }
}

/// Constants of the description length for one curve.
struct Coder {
    sigma: f64,
    cauchy_c: f64,
    outlier_r: f64,
    /// log₂(R_d / ε) per coordinate.
    value_bits: Vec<f64>,
    /// log₂(σ/ε) + log₂(2π)/2.
    inlier_const: f64,
    /// log₂ N.
    boundary_bits: f64,
    irls: usize,
}

const LOG2_E: f64 = std::f64::consts::LOG2_E;

impl Coder {
    fn model_bits(&self) -> f64 {
        5.0 * self.value_bits.iter().sum::<f64>() + self.boundary_bits
    }

    /// Bits of one frame's residuals (one per coordinate) in a segment of `m` frames: a free
    /// point in the eigenspace's range (plus which frame it is) when any residual passes the
    /// outlier threshold, the Gaussian code of each residual otherwise.
    fn frame_bits(&self, residuals: impl Iterator<Item = f64> + Clone, m: usize) -> f64 {
        if residuals.clone().any(|r| r.abs() > self.outlier_r) {
            self.value_bits.iter().sum::<f64>() + (m.max(2) as f64).log2()
        } else {
            residuals
                .map(|r| {
                    let z = r / self.sigma;
                    z * z * LOG2_E * 0.5 + self.inlier_const
                })
                .sum()
        }
    }
}

/// Solves the 3×3 normal equations of a (weighted) quadratic fit from its moments.
fn solve_quadratic(s: &[f64; 5], v: &[f64; 3]) -> [f64; 3] {
    let m = Matrix3::new(s[0], s[1], s[2], s[1], s[2], s[3], s[2], s[3], s[4]);
    let rhs = Vector3::new(v[0], v[1], v[2]);
    if let Some(inv) = m.try_inverse() {
        let b = inv * rhs;
        if b.iter().all(|x| x.is_finite()) {
            return [b[0], b[1], b[2]];
        }
    }
    // Degenerate (too few distinct times): the weighted mean.
    if s[0] > 0.0 {
        [v[0] / s[0], 0.0, 0.0]
    } else {
        [0.0; 3]
    }
}

fn eval(c: &[f64; 3], t: f64) -> f64 {
    c[0] + t * (c[1] + t * c[2])
}

/// Robust (IRLS, Cauchy) quadratic fit of `ys` at times `ts`; returns coefficients and bits of
/// the residuals (outliers included) for coordinate `d`.
fn robust_fit(ts: &[f64], ys: &[f64], coder: &Coder) -> [f64; 3] {
    let fit = |weights: Option<&[f64]>| {
        let mut s = [0.0; 5];
        let mut v = [0.0; 3];
        for (i, (&t, &y)) in ts.iter().zip(ys).enumerate() {
            let w = weights.map_or(1.0, |w| w[i]);
            let t2 = t * t;
            s[0] += w;
            s[1] += w * t;
            s[2] += w * t2;
            s[3] += w * t2 * t;
            s[4] += w * t2 * t2;
            v[0] += w * y;
            v[1] += w * y * t;
            v[2] += w * y * t2;
        }
        solve_quadratic(&s, &v)
    };
    let mut coef = fit(None);
    let mut w = vec![1.0; ts.len()];
    for _ in 0..coder.irls {
        let mut change = 0.0;
        for ((wi, &t), &y) in w.iter_mut().zip(ts).zip(ys) {
            let r = (y - eval(&coef, t)) / coder.cauchy_c;
            let nw = 1.0 / (1.0 + r * r);
            change += (nw - *wi).abs();
            *wi = nw;
        }
        coef = fit(Some(&w));
        if change < 1e-6 * ts.len() as f64 {
            break;
        }
    }
    coef
}

/// Robust description length of frames `a..b` of a curve, with the fitted coefficients.
fn segment_bits(curve: &[Vec<f64>], a: usize, b: usize, coder: &Coder) -> (f64, Vec<[f64; 3]>) {
    let m = b - a;
    let dims = coder.value_bits.len();
    let ts: Vec<f64> = (0..m).map(|i| i as f64 / m as f64).collect();
    let mut ys = vec![0.0; m];
    let mut residuals = vec![vec![0.0; m]; dims];
    let mut coefficients = Vec::with_capacity(dims);
    for (d, res) in residuals.iter_mut().enumerate() {
        for (y, row) in ys.iter_mut().zip(&curve[a..b]) {
            *y = row[d];
        }
        let c = robust_fit(&ts, &ys, coder);
        for ((r, &t), &y) in res.iter_mut().zip(&ts).zip(&ys) {
            *r = y - eval(&c, t);
        }
        coefficients.push(c);
    }
    let mut bits = coder.model_bits();
    for i in 0..m {
        bits += coder.frame_bits(residuals.iter().map(|r| r[i]), m);
    }
    (bits, coefficients)
}

/// Robust description length of frames `a..b` of the (work-rate) curve.
fn robust_length(curve: &[Vec<f64>], a: usize, b: usize, coder: &Coder) -> f64 {
    segment_bits(curve, a, b, coder).0
}

/// Prefix sums over one segment for O(1) least-squares fits of any sub-interval.
struct Prefix {
    /// Σ τʲ, j = 0..=4, one entry per position 0..=m.
    p: Vec<[f64; 5]>,
    /// Per coordinate: Σ τʲ y (j = 0..=2) and Σ y².
    q: Vec<Vec<[f64; 4]>>,
}

impl Prefix {
    fn new(curve: &[Vec<f64>], a: usize, b: usize, dims: usize) -> Prefix {
        let m = b - a;
        let mut p = Vec::with_capacity(m + 1);
        let mut acc = [0.0; 5];
        p.push(acc);
        let mut q = vec![Vec::with_capacity(m + 1); dims];
        let mut qa = vec![[0.0; 4]; dims];
        for qd in q.iter_mut() {
            qd.push([0.0; 4]);
        }
        for i in 0..m {
            let t = i as f64 / m as f64;
            let t2 = t * t;
            let pw = [1.0, t, t2, t2 * t, t2 * t2];
            for j in 0..5 {
                acc[j] += pw[j];
            }
            p.push(acc);
            for d in 0..dims {
                let y = curve[a + i][d];
                qa[d][0] += y;
                qa[d][1] += y * t;
                qa[d][2] += y * t2;
                qa[d][3] += y * y;
                q[d].push(qa[d]);
            }
        }
        Prefix { p, q }
    }

    /// Residual sum of squares of the least-squares quadratic over positions `i..j`.
    fn rss(&self, i: usize, j: usize) -> f64 {
        let mut s = [0.0; 5];
        for (k, sk) in s.iter_mut().enumerate() {
            *sk = self.p[j][k] - self.p[i][k];
        }
        let mut total = 0.0;
        for qd in &self.q {
            let v = [
                qd[j][0] - qd[i][0],
                qd[j][1] - qd[i][1],
                qd[j][2] - qd[i][2],
            ];
            let y2 = qd[j][3] - qd[i][3];
            let c = solve_quadratic(&s, &v);
            total += (y2 - (c[0] * v[0] + c[1] * v[1] + c[2] * v[2])).max(0.0);
        }
        total
    }
}

/// Splits the (work-rate) curve recursively; returns interior boundaries (work-rate indices).
fn split_all(curve: &[Vec<f64>], min_len: usize, coder: &Coder, top: usize) -> Vec<usize> {
    let n = curve.len();
    let dims = coder.value_bits.len();
    let mut boundaries = Vec::new();
    // (a, b, robust length of a..b)
    let mut stack = vec![(0usize, n, robust_length(curve, 0, n, coder))];
    while let Some((a, b, whole)) = stack.pop() {
        let m = b - a;
        if m < 2 * min_len {
            continue;
        }
        let pre = Prefix::new(curve, a, b, dims);
        let mut cands: Vec<(f64, usize)> = (min_len..=m - min_len)
            .map(|i| (pre.rss(0, i) + pre.rss(i, m), i))
            .collect();
        let take = top.max(1).min(cands.len());
        if take == 0 {
            continue;
        }
        cands.select_nth_unstable_by(take - 1, |x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        cands.truncate(take);
        cands.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        let mut best: Option<(f64, usize, f64, f64)> = None;
        for &(_, i) in &cands {
            let l = robust_length(curve, a, a + i, coder);
            let r = robust_length(curve, a + i, b, coder);
            if best.is_none_or(|bst| l + r < bst.0) {
                best = Some((l + r, i, l, r));
            }
        }
        // The robust length saturates once residuals pass the outlier threshold, so a curve of
        // many pieces may not shorten with any single split; the uncapped Gaussian length keeps
        // splitting there, and the merge pass below undoes splits the robust length rejects.
        let ls_len =
            |rss: f64| coder.model_bits() + rss / (coder.sigma * coder.sigma) * LOG2_E * 0.5;
        let ls_whole = ls_len(pre.rss(0, m));
        if let Some((sum, i, l, r)) = best {
            let ls_split = ls_len(pre.rss(0, i)) + ls_len(pre.rss(i, m));
            if whole > sum || ls_whole > ls_split {
                boundaries.push(a + i);
                stack.push((a + i, b, r));
                stack.push((a, a + i, l));
            }
        }
    }
    boundaries.sort_unstable();
    // Top-down splits of a curve with many pieces can land between joins and then need extra
    // splits to repair; move boundaries to their best place and merge neighbours whose union
    // codes shorter, until nothing changes (bounded).
    for _ in 0..4 {
        refine(curve, &mut boundaries, min_len, dims);
        if !merge(curve, &mut boundaries, coder) {
            break;
        }
    }
    boundaries
}

/// Removes the boundary whose removal saves the most bits, while any saves; returns whether any
/// boundary was removed. Segment lengths and merge savings are cached and updated locally.
fn merge(curve: &[Vec<f64>], boundaries: &mut Vec<usize>, coder: &Coder) -> bool {
    let n = curve.len();
    let mut edges: Vec<usize> = std::iter::once(0)
        .chain(boundaries.iter().copied())
        .chain(std::iter::once(n))
        .collect();
    let mut lens: Vec<f64> = edges
        .windows(2)
        .map(|w| robust_length(curve, w[0], w[1], coder))
        .collect();
    // merged[k]: robust length of segments k and k+1 together.
    let mut merged: Vec<f64> = (0..lens.len().saturating_sub(1))
        .map(|k| robust_length(curve, edges[k], edges[k + 2], coder))
        .collect();
    let mut changed = false;
    loop {
        let mut best: Option<(f64, usize)> = None;
        for k in 0..merged.len() {
            let saving = lens[k] + lens[k + 1] - merged[k];
            if saving > 0.0 && best.is_none_or(|b| saving > b.0) {
                best = Some((saving, k));
            }
        }
        let Some((_, k)) = best else { break };
        changed = true;
        // Segments k and k+1 become one; edge k+1 disappears.
        edges.remove(k + 1);
        lens[k] = merged[k];
        lens.remove(k + 1);
        merged.remove(k);
        if k > 0 {
            merged[k - 1] = robust_length(curve, edges[k - 1], edges[k + 1], coder);
        }
        if k < merged.len() {
            merged[k] = robust_length(curve, edges[k], edges[k + 2], coder);
        }
    }
    *boundaries = edges[1..edges.len() - 1].to_vec();
    changed
}

/// Moves each boundary to the best place between its neighbours (least-squares length of the two
/// segments it separates), repairing the greedy top-down splits; two sweeps.
fn refine(curve: &[Vec<f64>], boundaries: &mut [usize], min_len: usize, dims: usize) {
    let n = curve.len();
    for _ in 0..2 {
        for k in 0..boundaries.len() {
            let a = if k == 0 { 0 } else { boundaries[k - 1] };
            let b = if k + 1 < boundaries.len() {
                boundaries[k + 1]
            } else {
                n
            };
            if b - a < 2 * min_len {
                continue;
            }
            let pre = Prefix::new(curve, a, b, dims);
            let m = b - a;
            let mut best = (f64::INFINITY, boundaries[k] - a);
            for i in min_len..=m - min_len {
                let cost = pre.rss(0, i) + pre.rss(i, m);
                if cost < best.0 {
                    best = (cost, i);
                }
            }
            boundaries[k] = a + best.1;
        }
    }
}

/// Segments a motion curve (one row of `k` eigen-coordinates per frame) at `fps`.
///
/// `ranges` are the eigenspace's coordinate ranges (for the outlier and model codes) and `scale`
/// the unit of `params.epsilon` and `params.sigma` (use √λ₁ of the eigenspace, see
/// [`Eigenspace::eigenvalues`]).
pub fn segment_curve(
    curve: &[Vec<f64>],
    fps: f64,
    ranges: &[(f64, f64)],
    scale: f64,
    params: &SegmentParams,
) -> Segmentation {
    let n = curve.len();
    let dims = curve.first().map_or(ranges.len(), Vec::len);
    if n == 0 {
        return Segmentation {
            fps,
            frames: 0,
            dims,
            segments: Vec::new(),
        };
    }
    let scale = if scale.is_finite() && scale > 0.0 {
        scale
    } else {
        1.0
    };
    let (sigma, eps) = (params.sigma * scale, params.epsilon * scale);
    let value_bits: Vec<f64> = (0..dims)
        .map(|d| {
            let (lo, hi) = ranges.get(d).copied().unwrap_or((-scale, scale));
            let width = if (hi - lo).is_finite() {
                hi - lo
            } else {
                2.0 * scale
            };
            (width.max(eps) / eps).log2().max(1.0)
        })
        .collect();
    let coder = Coder {
        sigma,
        cauchy_c: 2.385 * sigma,
        outlier_r: params.outlier_threshold * sigma,
        value_bits,
        inlier_const: (sigma / eps).log2() + (2.0 * std::f64::consts::PI).log2() * 0.5,
        boundary_bits: (n as f64).log2().max(1.0),
        irls: params.irls_iterations,
    };
    let fps_ok = if fps.is_finite() && fps > 0.0 {
        fps
    } else {
        30.0
    };
    let step = ((fps_ok / params.work_fps.max(1.0)).round() as usize).max(1);
    let work: Vec<Vec<f64>> = curve.iter().step_by(step).cloned().collect();
    let min_len = ((params.min_length_s * fps_ok / step as f64).round() as usize).max(3);
    let inner = split_all(&work, min_len, &coder, params.robust_candidates);
    let mut cuts: Vec<usize> = inner.iter().map(|&b| (b * step).min(n)).collect();
    cuts.dedup();
    let mut edges = vec![0];
    edges.extend(cuts.into_iter().filter(|&c| c > 0 && c < n));
    edges.push(n);
    let segments = edges
        .windows(2)
        .map(|w| {
            let (start, end) = (w[0], w[1]);
            let (bits, coefficients) = segment_bits(curve, start, end, &coder);
            Segment {
                start,
                end,
                coefficients,
                bits,
            }
        })
        .collect();
    Segmentation {
        fps,
        frames: n,
        dims,
        segments,
    }
}

/// Fits the clip's own eigenspace and segments its motion curve.
pub fn segment_clip(
    clip: &Clip,
    k: KChoice,
    params: &SegmentParams,
) -> Result<(Eigenspace, Segmentation), EigenError> {
    let vectors = features::clip_vectors(clip);
    let es = Eigenspace::fit(&vectors, k)?;
    let curve = es.curve(&vectors);
    let scale = es.eigenvalues.first().copied().unwrap_or(1.0).sqrt();
    let seg = segment_curve(&curve, clip.fps, &es.range, scale, params);
    Ok((es, seg))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A 2-D curve made of known quadratics joined continuously at known frames, plus noise.
    fn known_curve(seed: u64) -> (Vec<Vec<f64>>, Vec<usize>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let lens = [45usize, 60, 38, 70, 52];
        let mut curve = Vec::new();
        let mut joins = Vec::new();
        let mut start = [0.0f64, 0.0];
        for (s, &len) in lens.iter().enumerate() {
            if s > 0 {
                joins.push(curve.len());
            }
            // Different curvature and direction in each piece.
            let b = [rng.gen_range(-2.0..2.0), rng.gen_range(-2.0..2.0)];
            let c = [
                if s % 2 == 0 { 3.0 } else { -3.0 } * rng.gen_range(0.7..1.3),
                rng.gen_range(-3.0..3.0),
            ];
            let mut end = start;
            for i in 0..len {
                let t = i as f64 / len as f64;
                let row: Vec<f64> = (0..2)
                    .map(|d| start[d] + b[d] * t + c[d] * t * t + rng.gen_range(-0.01..0.01))
                    .collect();
                end = [start[0] + b[0] + c[0], start[1] + b[1] + c[1]];
                curve.push(row);
            }
            start = end;
        }
        (curve, joins)
    }

    #[test]
    fn splits_known_quadratics_at_the_joins() {
        for seed in 0..5 {
            let (curve, joins) = known_curve(seed);
            let seg = segment_curve(
                &curve,
                30.0,
                &[(-10.0, 10.0), (-10.0, 10.0)],
                1.0,
                &SegmentParams::default(),
            );
            let b = seg.boundaries();
            assert_eq!(b.len(), joins.len(), "seed {seed}: {b:?} vs {joins:?}");
            for (x, y) in b.iter().zip(&joins) {
                assert!(
                    x.abs_diff(*y) <= 2,
                    "seed {seed}: boundary {x} for join {y}"
                );
            }
        }
    }

    #[test]
    fn one_quadratic_is_not_split_even_with_outliers() {
        let mut curve: Vec<Vec<f64>> = (0..200)
            .map(|i| {
                let t = i as f64 / 200.0;
                vec![1.0 + 2.0 * t - 3.0 * t * t, -t * t]
            })
            .collect();
        for i in [17, 80, 81, 150] {
            curve[i][0] += 4.0;
        }
        let seg = segment_curve(
            &curve,
            30.0,
            &[(-5.0, 5.0), (-5.0, 5.0)],
            1.0,
            &SegmentParams::default(),
        );
        assert_eq!(seg.segments.len(), 1, "{:?}", seg.boundaries());
        let c = seg.segments[0].coefficients[0];
        // The robust fit ignores the outliers: 1 + 2τ − 3τ².
        assert!(
            (c[0] - 1.0).abs() < 1e-3 && (c[1] - 2.0).abs() < 1e-2 && (c[2] + 3.0).abs() < 1e-2,
            "{c:?}"
        );
    }

    #[test]
    fn segments_cover_every_frame_in_order_and_are_deterministic() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for trial in 0..20 {
            let n = rng.gen_range(1..400);
            let curve: Vec<Vec<f64>> = (0..n)
                .map(|i| {
                    vec![
                        (i as f64 * 0.05).sin() * 2.0 + rng.gen_range(-0.1..0.1),
                        rng.gen_range(-1.0..1.0),
                    ]
                })
                .collect();
            let fps = [30.0, 60.0, 120.0][trial % 3];
            let p = SegmentParams::default();
            let a = segment_curve(&curve, fps, &[(-3.0, 3.0), (-1.0, 1.0)], 1.0, &p);
            let b = segment_curve(&curve, fps, &[(-3.0, 3.0), (-1.0, 1.0)], 1.0, &p);
            assert_eq!(a, b);
            assert_eq!(a.frames, n);
            assert_eq!(a.segments.first().map(|s| s.start), Some(0));
            assert_eq!(a.segments.last().map(|s| s.end), Some(n));
            for w in a.segments.windows(2) {
                assert_eq!(w[0].end, w[1].start);
            }
            assert!(a.segments.iter().all(|s| s.end > s.start));
        }
        let empty = segment_curve(&[], 30.0, &[], 1.0, &SegmentParams::default());
        assert!(empty.segments.is_empty());
    }

    #[test]
    fn contract_json_shape() {
        let (curve, _) = known_curve(1);
        let seg = segment_curve(
            &curve,
            30.0,
            &[(-10.0, 10.0), (-10.0, 10.0)],
            1.0,
            &SegmentParams::default(),
        );
        let v = serde_json::to_value(seg.to_contract()).unwrap();
        assert_eq!(v["fps"], 30.0);
        assert_eq!(v["frames"], curve.len());
        assert_eq!(v["dims"], 2);
        assert_eq!(v["segments"][0]["start"], 0);
        assert!(v["segments"][0].get("coefficients").is_none());
    }
}

#[cfg(test)]
mod real_data_tests {
    use super::*;
    use crate::{retarget, testdata};

    /// Every shared file imports, retargets with a small residual, and segments into a covering,
    /// ordered list of segments that are neither one per frame nor one for a long file.
    #[test]
    fn every_real_file_imports_retargets_and_segments() {
        let Some(files) = testdata::all_bvh_files() else {
            return;
        };
        for f in files {
            let (clip, report) = retarget::read_bvh_file(&f).unwrap_or_else(|e| panic!("{e}"));
            assert!(report.residual_mean_m < 0.02, "{}: {report}", f.display());
            let (es, seg) = segment_clip(&clip, KChoice::default(), &SegmentParams::default())
                .unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            assert_eq!(es.k(), 2);
            assert_eq!(seg.frames, clip.poses.len());
            assert_eq!(seg.segments.first().map(|s| s.start), Some(0));
            assert_eq!(seg.segments.last().map(|s| s.end), Some(clip.poses.len()));
            for w in seg.segments.windows(2) {
                assert_eq!(w[0].end, w[1].start);
            }
            let min_frames = (0.3 * clip.fps).round() as usize;
            let step = (clip.fps / 30.0).round() as usize;
            for s in &seg.segments {
                assert!(
                    s.end - s.start + step >= min_frames,
                    "{}: short segment {s:?}",
                    f.display()
                );
                assert!(s.coefficients.iter().flatten().all(|c| c.is_finite()));
            }
            if clip.duration_s() > 20.0 {
                assert!(
                    seg.segments.len() > 3,
                    "{}: {} segments",
                    f.display(),
                    seg.segments.len()
                );
            }
        }
    }
}

#[cfg(test)]
mod properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// Any curve: segments start at 0, end at N, touch, are non-empty, and the same input
        /// always gives the same output.
        #[test]
        fn segments_partition_the_frames(
            dims in 1usize..4,
            values in prop::collection::vec(-5.0f64..5.0, 1..900),
            fps in prop::sample::select(vec![24.0, 30.0, 60.0, 120.0]),
            sigma in 0.01f64..0.2,
        ) {
            let n = values.len() / dims;
            prop_assume!(n >= 1);
            let curve: Vec<Vec<f64>> = values.chunks(dims).take(n).map(<[f64]>::to_vec).collect();
            let ranges = vec![(-5.0, 5.0); dims];
            let params = SegmentParams { sigma, ..SegmentParams::default() };
            let a = segment_curve(&curve, fps, &ranges, 1.0, &params);
            let b = segment_curve(&curve, fps, &ranges, 1.0, &params);
            prop_assert_eq!(&a, &b);
            prop_assert_eq!(a.frames, n);
            prop_assert_eq!(a.dims, dims);
            prop_assert_eq!(a.segments[0].start, 0);
            prop_assert_eq!(a.segments[a.segments.len() - 1].end, n);
            for w in a.segments.windows(2) {
                prop_assert_eq!(w[0].end, w[1].start);
            }
            for s in &a.segments {
                prop_assert!(s.end > s.start);
                prop_assert!(s.bits.is_finite());
                prop_assert_eq!(s.coefficients.len(), dims);
            }
        }
    }
}
