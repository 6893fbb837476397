//! The motion library: clips, one eigenspace fitted over all of them, and their MDL segments, with
//! an index that finds the segments nearest to a sequence of eigenspace points (ARCHITECTURE.md,
//! "Motion generation": "choose the stored segment … with the smallest distance to them in order").
//!
//! A segment's distance to points p₁…pₙ is the smallest Σᵢ |pᵢ − g_{tᵢ}| over frames
//! t₁ ≤ t₂ ≤ … ≤ tₙ of its curve (a monotone alignment, found by dynamic programming in O(n·m)).
//! The index keeps each segment's bounding box in the eigenspace; Σᵢ dist(pᵢ, box) is a lower bound
//! of that distance, so segments are visited in order of their bound and the search stops once the
//! bound exceeds the current best results (branch and bound).

use crate::body::Pose;
use crate::clip::{Clip, Label};
use crate::eigenspace::{EigenError, Eigenspace, KChoice};
use crate::features::{self, PoseVector};
use crate::retarget::{self, ImportError};
use crate::segment::{segment_curve, SegmentParams};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One stored segment: where it comes from and its eigen-curve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmentEntry {
    /// Index of the source clip in [`Library::clips`].
    pub clip: usize,
    /// The source clip's name (file stem).
    pub source: String,
    /// Frame range in the clip, start inclusive, end exclusive.
    pub start: usize,
    pub end: usize,
    pub fps: f64,
    pub label: Label,
    /// The eigen-curve g_t of every frame of the segment (k numbers each).
    pub samples: Vec<Vec<f64>>,
    /// Per eigen-coordinate, (a, b, c) of a + bτ + cτ², τ = (frame − start) / (end − start).
    pub coefficients: Vec<[f64; 3]>,
    /// Smallest and largest sample per eigen-coordinate (the index's bounding box).
    pub bbox: Vec<(f64, f64)>,
}

/// A segment found by [`Library::nearest`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmentMatch {
    /// Index into [`Library::segments`].
    pub segment: usize,
    /// Σᵢ |pᵢ − g_{tᵢ}| of the best monotone alignment.
    pub distance: f64,
    /// The aligned frame of each query point, as offsets from the segment's start.
    pub frames: Vec<usize>,
}

/// Why a library could not be built.
#[derive(Debug, thiserror::Error)]
pub enum LibraryError {
    #[error("{0}")]
    Import(ImportError),
    #[error("{0}: not a BVH file or a folder")]
    NotBvh(String),
    #[error("{path}: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("the library has no frames")]
    Empty,
    #[error("eigenspace: {0}")]
    Eigen(EigenError),
}

/// Clips, their shared eigenspace and their segments.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Library {
    pub eigenspace: Eigenspace,
    pub params: SegmentParams,
    pub clips: Vec<Clip>,
    pub segments: Vec<SegmentEntry>,
}

/// Every `.bvh` file under a folder (recursively), sorted.
pub fn bvh_files_under(dir: &Path) -> Result<Vec<PathBuf>, LibraryError> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let entries = std::fs::read_dir(&d).map_err(|error| LibraryError::Io {
            path: d.display().to_string(),
            error,
        })?;
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if is_bvh(&p) {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}

fn is_bvh(p: &Path) -> bool {
    p.extension().is_some_and(|x| x.eq_ignore_ascii_case("bvh"))
}

impl Library {
    /// Builds the library: fits one eigenspace over every frame of every clip, then segments each
    /// clip's curve in it.
    pub fn from_clips(
        clips: Vec<Clip>,
        k: KChoice,
        params: &SegmentParams,
    ) -> Result<Library, LibraryError> {
        let per_clip: Vec<Vec<PoseVector>> = clips.iter().map(features::clip_vectors).collect();
        let all: Vec<&PoseVector> = per_clip.iter().flatten().collect();
        if all.is_empty() {
            return Err(LibraryError::Empty);
        }
        let rows: Vec<&[f64]> = all.iter().map(|v| &v[..]).collect();
        let eigenspace = Eigenspace::fit(&rows, k).map_err(LibraryError::Eigen)?;
        let scale = eigenspace
            .eigenvalues
            .first()
            .copied()
            .unwrap_or(1.0)
            .sqrt();
        let mut segments = Vec::new();
        for (ci, (clip, vectors)) in clips.iter().zip(&per_clip).enumerate() {
            if vectors.is_empty() {
                continue;
            }
            let curve = eigenspace.curve(vectors);
            let seg = segment_curve(&curve, clip.fps, &eigenspace.range, scale, params);
            for s in seg.segments {
                let samples = curve[s.start..s.end].to_vec();
                let bbox = bounding_box(&samples, eigenspace.k());
                segments.push(SegmentEntry {
                    clip: ci,
                    source: clip.name.clone(),
                    start: s.start,
                    end: s.end,
                    fps: clip.fps,
                    label: clip.label.clone(),
                    samples,
                    coefficients: s.coefficients,
                    bbox,
                });
            }
        }
        Ok(Library {
            eigenspace,
            params: *params,
            clips,
            segments,
        })
    }

    /// Builds the library from BVH files and folders of BVH files (searched recursively).
    pub fn from_paths<P: AsRef<Path>>(
        paths: &[P],
        k: KChoice,
        params: &SegmentParams,
    ) -> Result<Library, LibraryError> {
        let mut files = Vec::new();
        for p in paths {
            let p = p.as_ref();
            if p.is_dir() {
                files.extend(bvh_files_under(p)?);
            } else if is_bvh(p) || p.is_file() {
                files.push(p.to_path_buf());
            } else {
                return Err(LibraryError::NotBvh(p.display().to_string()));
            }
        }
        let mut clips = Vec::with_capacity(files.len());
        for f in &files {
            let (clip, _report) = retarget::read_bvh_file(f).map_err(LibraryError::Import)?;
            clips.push(clip);
        }
        Library::from_clips(clips, k, params)
    }

    /// The library ekonte ships: the built-in parametric motions (see [`crate::builtin`]).
    pub fn builtin(seed: u64) -> Result<Library, LibraryError> {
        Library::from_clips(
            crate::builtin::clips(seed),
            KChoice::default(),
            &SegmentParams::default(),
        )
    }

    /// Total frames over all clips.
    pub fn frame_count(&self) -> usize {
        self.clips.iter().map(|c| c.poses.len()).sum()
    }

    /// The poses of a segment.
    pub fn segment_poses(&self, segment: usize) -> &[Pose] {
        let s = &self.segments[segment];
        &self.clips[s.clip].poses[s.start..s.end]
    }

    /// The pose vectors of a segment (root motion from the clip's own frames, so the last frame
    /// of a segment sees the clip's next frame).
    pub fn segment_vectors(&self, segment: usize) -> Vec<PoseVector> {
        let s = &self.segments[segment];
        let clip = &self.clips[s.clip];
        let end = (s.end + 1).min(clip.poses.len());
        let mut v = features::pose_vectors(&clip.poses[s.start..end], clip.fps);
        v.truncate(s.end - s.start);
        v
    }

    /// Eigen-coordinates of one pose with no root motion (a key pose).
    pub fn project_pose(&self, pose: &Pose) -> Vec<f64> {
        self.eigenspace
            .project(&features::pose_vector(pose, [0.0, 0.0], 0.0))
    }

    /// The eigen-curve of any sequence of poses at `fps` (root motion included).
    pub fn curve_of(&self, poses: &[Pose], fps: f64) -> Vec<Vec<f64>> {
        self.eigenspace.curve(&features::pose_vectors(poses, fps))
    }

    /// The `count` segments nearest to the points in order (best first); ties are broken by
    /// segment index, so the answer is deterministic.
    pub fn nearest(&self, points: &[Vec<f64>], count: usize) -> Vec<SegmentMatch> {
        if points.is_empty() || count == 0 {
            return Vec::new();
        }
        let mut bounds: Vec<(f64, usize)> = self
            .segments
            .iter()
            .enumerate()
            .map(|(i, s)| (points.iter().map(|p| box_distance(p, &s.bbox)).sum(), i))
            .collect();
        bounds.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut best: Vec<SegmentMatch> = Vec::new();
        for (bound, i) in bounds {
            if best.len() >= count && bound > best[best.len() - 1].distance {
                break;
            }
            let (distance, frames) = align(points, &self.segments[i].samples);
            let m = SegmentMatch {
                segment: i,
                distance,
                frames,
            };
            let pos = best
                .iter()
                .position(|b| (m.distance, m.segment) < (b.distance, b.segment))
                .unwrap_or(best.len());
            best.insert(pos, m);
            best.truncate(count);
        }
        best
    }
}

fn bounding_box(samples: &[Vec<f64>], k: usize) -> Vec<(f64, f64)> {
    let mut b = vec![(f64::INFINITY, f64::NEG_INFINITY); k];
    for s in samples {
        for (bb, v) in b.iter_mut().zip(s) {
            bb.0 = bb.0.min(*v);
            bb.1 = bb.1.max(*v);
        }
    }
    b
}

fn box_distance(p: &[f64], bbox: &[(f64, f64)]) -> f64 {
    p.iter()
        .zip(bbox)
        .map(|(v, (lo, hi))| {
            let d = if v < lo {
                lo - v
            } else if v > hi {
                v - hi
            } else {
                0.0
            };
            d * d
        })
        .sum::<f64>()
        .sqrt()
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// Best monotone alignment of points to samples: min Σᵢ |pᵢ − s_{tᵢ}|, t non-decreasing.
fn align(points: &[Vec<f64>], samples: &[Vec<f64>]) -> (f64, Vec<usize>) {
    let (n, m) = (points.len(), samples.len());
    if m == 0 {
        return (f64::INFINITY, vec![0; n]);
    }
    // cost[i][t]: best sum for points 0..=i with point i at frame t; prefix minima make it O(n·m).
    let mut choice = vec![vec![0usize; m]; n];
    let mut prev: Vec<(f64, usize)> = vec![(0.0, 0); m];
    for (i, p) in points.iter().enumerate() {
        let mut cur = vec![(0.0, 0); m];
        let mut run = (f64::INFINITY, 0usize);
        for t in 0..m {
            if i == 0 {
                run = (0.0, t);
            } else if prev[t].0 < run.0 {
                run = (prev[t].0, t);
            }
            cur[t] = (run.0 + dist(p, &samples[t]), run.1);
            choice[i][t] = run.1;
        }
        prev = cur;
    }
    let (mut t, mut total) = (0, f64::INFINITY);
    for (k, c) in prev.iter().enumerate() {
        if c.0 < total {
            total = c.0;
            t = k;
        }
    }
    let mut frames = vec![0; n];
    for i in (0..n).rev() {
        frames[i] = t;
        t = choice[i][t];
    }
    (total, frames)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testdata;

    fn entry(samples: Vec<Vec<f64>>) -> SegmentEntry {
        SegmentEntry {
            clip: 0,
            source: "x".into(),
            start: 0,
            end: samples.len(),
            fps: 30.0,
            label: Label::default(),
            bbox: bounding_box(&samples, 2),
            coefficients: vec![[0.0; 3]; 2],
            samples,
        }
    }

    #[test]
    fn alignment_respects_order() {
        let samples: Vec<Vec<f64>> = (0..10).map(|i| vec![i as f64, 0.0]).collect();
        let (d, f) = align(&[vec![2.0, 0.0], vec![7.0, 0.0]], &samples);
        assert_eq!((d, f), (0.0, vec![2, 7]));
        // Out of order: the second point must not come before the first.
        let (d, f) = align(&[vec![7.0, 0.0], vec![2.0, 0.0]], &samples);
        assert!(f[0] <= f[1]);
        assert!((d - 5.0).abs() < 1e-12, "{d} {f:?}");
    }

    /// Branch and bound returns the same answer as checking every segment.
    #[test]
    fn nearest_matches_brute_force() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let segments: Vec<SegmentEntry> = (0..300)
            .map(|_| {
                let (x, y) = (rng.gen_range(-5.0..5.0), rng.gen_range(-5.0..5.0));
                let (dx, dy) = (rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2));
                entry(
                    (0..20)
                        .map(|t| vec![x + dx * t as f64, y + dy * t as f64])
                        .collect(),
                )
            })
            .collect();
        let lib = Library {
            eigenspace: Eigenspace::fit(
                &[vec![0.0, 0.0], vec![1.0, 1.0], vec![1.0, 0.0]],
                KChoice::Fixed(2),
            )
            .unwrap(),
            params: SegmentParams::default(),
            clips: Vec::new(),
            segments,
        };
        for _ in 0..20 {
            let pts: Vec<Vec<f64>> = (0..3)
                .map(|_| vec![rng.gen_range(-5.0..5.0), rng.gen_range(-5.0..5.0)])
                .collect();
            let got = lib.nearest(&pts, 5);
            let mut all: Vec<(f64, usize)> = lib
                .segments
                .iter()
                .enumerate()
                .map(|(i, s)| (align(&pts, &s.samples).0, i))
                .collect();
            all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let want: Vec<usize> = all.iter().take(5).map(|x| x.1).collect();
            assert_eq!(got.iter().map(|m| m.segment).collect::<Vec<_>>(), want);
        }
    }

    #[test]
    fn real_library_finds_a_segment_from_its_own_frames_and_serialises() {
        let Some(dir) = testdata::motion_dir() else {
            return;
        };
        let files: Vec<PathBuf> = testdata::list_bvh(&dir.join("bandai-namco-1"))
            .into_iter()
            .filter(|f| f.to_string_lossy().contains("_normal_"))
            .collect();
        let lib =
            Library::from_paths(&files, KChoice::default(), &SegmentParams::default()).unwrap();
        assert_eq!(lib.clips.len(), files.len());
        assert!(lib.segments.len() > lib.clips.len());
        // Per clip, the segments cover every frame in order.
        for (ci, clip) in lib.clips.iter().enumerate() {
            let segs: Vec<&SegmentEntry> = lib.segments.iter().filter(|s| s.clip == ci).collect();
            assert_eq!(segs[0].start, 0);
            assert_eq!(segs.last().unwrap().end, clip.poses.len());
        }
        // Points sampled from one segment find that segment first, at distance ~0.
        let target = lib.segments.len() / 2;
        let s = &lib.segments[target];
        let n = s.samples.len();
        let pts = vec![
            s.samples[0].clone(),
            s.samples[n / 2].clone(),
            s.samples[n - 1].clone(),
        ];
        let found = lib.nearest(&pts, 3);
        assert!(found[0].distance < 1e-9);
        assert_eq!(
            lib.segments[found[0].segment].samples[found[0].frames[1]],
            s.samples[n / 2]
        );
        assert_eq!(lib.segment_poses(target).len(), n);
        assert_eq!(lib.segment_vectors(target).len(), n);
        let json = serde_json::to_string(&lib.segments[target]).unwrap();
        let back: SegmentEntry = serde_json::from_str(&json).unwrap();
        assert_eq!(&back, s);
    }
}

#[cfg(test)]
mod builtin_tests {
    use super::*;

    /// The built-in library segments every clip; motions made of phases (down, hold, up) get more
    /// than one segment.
    #[test]
    fn builtin_library_segments_every_clip() {
        let lib = Library::builtin(1).unwrap();
        for (ci, clip) in lib.clips.iter().enumerate() {
            let n = lib.segments.iter().filter(|s| s.clip == ci).count();
            if std::env::var_os("LIB_DEBUG").is_some() {
                eprintln!("{:32} {:5.1} s {n} segments", clip.name, clip.duration_s());
            }
            assert!(n >= 1);
            if ["sit-down", "jump", "pick-up", "bow"].contains(&clip.label.content.as_str()) {
                assert!(n >= 2, "{}: {n} segments", clip.name);
            }
        }
    }
}
