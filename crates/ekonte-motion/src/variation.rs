//! Variation ("individuality", JP4812063): the mean and spread of several performances of one
//! action, and new performances sampled from that spread.
//!
//! 1. Every performance becomes pose vectors ([`crate::features`]) and a curve in one eigenspace
//!    fitted to all of them ([`crate::eigenspace`]).
//! 2. The medoid performance (least total dynamic-time-warping cost to the others) is the time
//!    reference; every performance is aligned to it by DTW on the eigenspace curves (Sakoe & Chiba
//!    1978, symmetric step pattern), each reference frame taking the mean of the frames matched to it.
//!    The common timeline is then resampled to the performances' mean length.
//! 3. The mean motion m(t) is the frame-wise mean of the aligned pose vectors; the deviations
//!    D_p(t) = x_p(t) − m(t) give the spread. Its principal modes come from the P×P Gram matrix of
//!    the deviations (functional PCA, the "snapshot" method of Sirovich 1987): modes
//!    V_i = Σ_p u_ip D_p / √λ_i with variances σ_i² = λ_i / (P − 1). Their sum of outer products is
//!    the per-frame covariance of the performances.
//! 4. A sample is m + amount · Σ_i z_i σ_i V_i with z_i ~ N(0, 1) drawn from a ChaCha8 generator
//!    seeded by `seed` (Box–Muller), so the same seed and amount give the same motion and amount 0
//!    gives the mean.

use crate::body::Pose;
use crate::clip::{Clip, Label};
use crate::eigenspace::{Eigenspace, KChoice};
use crate::features::{self, PoseVector, RootStart, DIMS};
use crate::inbetween::resample;
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Why a variation model could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VariationError {
    #[error("variation needs at least two performances, got {0}")]
    TooFew(usize),
    #[error("performance `{0}` has fewer than two frames")]
    TooShort(String),
    #[error("performance `{name}` has no usable frame rate ({fps})")]
    Fps { name: String, fps: f64 },
    #[error("eigenspace: {0}")]
    Eigen(#[from] crate::eigenspace::EigenError),
    #[error("amount must be a finite number from 0 to 3, got {0}")]
    Amount(f64),
}

/// A seed and an amount (0 = the mean motion, 1 = the performers' own spread).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct VariationSpec {
    pub seed: u64,
    pub amount: f64,
}

/// Mean motion and spread of several performances. Serialises (for storage) as
/// [`VariationData`], whose vectors are checked for length when read back.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(into = "VariationData", try_from = "VariationData")]
pub struct VariationModel {
    pub fps: f64,
    /// Label of the first performance (what the action is).
    pub label: Label,
    /// Skeleton and root start the samples are given on (the medoid performance's).
    pub reference: Clip,
    /// Mean pose vector per frame of the common timeline.
    pub mean: Vec<PoseVector>,
    /// Principal modes of the deviations, each one vector per frame (unit norm over all frames).
    pub modes: Vec<Vec<PoseVector>>,
    /// Standard deviation along each mode.
    pub sigmas: Vec<f64>,
    /// Which performance was the time reference.
    pub medoid: usize,
}

/// The stored form of a [`VariationModel`]: the same fields with pose vectors as plain lists.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct VariationData {
    pub fps: f64,
    pub label: Label,
    pub reference: Clip,
    pub mean: Vec<Vec<f64>>,
    pub modes: Vec<Vec<Vec<f64>>>,
    pub sigmas: Vec<f64>,
    pub medoid: usize,
}

impl From<VariationModel> for VariationData {
    fn from(m: VariationModel) -> Self {
        VariationData {
            fps: m.fps,
            label: m.label,
            reference: m.reference,
            mean: m.mean.iter().map(|x| x.to_vec()).collect(),
            modes: m
                .modes
                .iter()
                .map(|mode| mode.iter().map(|x| x.to_vec()).collect())
                .collect(),
            sigmas: m.sigmas,
            medoid: m.medoid,
        }
    }
}

impl TryFrom<VariationData> for VariationModel {
    type Error = String;
    fn try_from(d: VariationData) -> Result<Self, String> {
        let vector = |v: &Vec<f64>| -> Result<PoseVector, String> {
            let x: PoseVector = v
                .as_slice()
                .try_into()
                .map_err(|_| format!("a pose vector has {} numbers, not {DIMS}", v.len()))?;
            if x.iter().all(|v| v.is_finite()) {
                Ok(x)
            } else {
                Err("a pose vector is not finite".into())
            }
        };
        let mean = d.mean.iter().map(vector).collect::<Result<Vec<_>, _>>()?;
        let mut modes = Vec::with_capacity(d.modes.len());
        for mode in &d.modes {
            if mode.len() != mean.len() {
                return Err(format!(
                    "a mode has {} frames, the mean {}",
                    mode.len(),
                    mean.len()
                ));
            }
            modes.push(mode.iter().map(vector).collect::<Result<Vec<_>, _>>()?);
        }
        if d.sigmas.len() != modes.len() || !d.sigmas.iter().all(|s| s.is_finite()) {
            return Err("one finite sigma per mode is needed".into());
        }
        if mean.is_empty() || !d.fps.is_finite() || d.fps <= 0.0 {
            return Err("a model needs frames and a frame rate".into());
        }
        Ok(VariationModel {
            fps: d.fps,
            label: d.label,
            reference: d.reference,
            mean,
            modes,
            sigmas: d.sigmas,
            medoid: d.medoid,
        })
    }
}

/// DTW of two curves (Euclidean frame distance): the warping path as (i, j) pairs from (0, 0) to
/// (n − 1, m − 1), and its total cost.
pub fn dtw(a: &[Vec<f64>], b: &[Vec<f64>]) -> (Vec<(usize, usize)>, f64) {
    let (n, m) = (a.len(), b.len());
    if n == 0 || m == 0 {
        return (Vec::new(), 0.0);
    }
    let d = |i: usize, j: usize| -> f64 {
        a[i].iter()
            .zip(&b[j])
            .map(|(x, y)| (x - y) * (x - y))
            .sum::<f64>()
            .sqrt()
    };
    let mut acc = vec![f64::INFINITY; n * m];
    for i in 0..n {
        for j in 0..m {
            let here = d(i, j);
            let best = if i == 0 && j == 0 {
                0.0
            } else {
                let mut b = f64::INFINITY;
                if i > 0 {
                    b = b.min(acc[(i - 1) * m + j]);
                }
                if j > 0 {
                    b = b.min(acc[i * m + j - 1]);
                }
                if i > 0 && j > 0 {
                    b = b.min(acc[(i - 1) * m + j - 1]);
                }
                b
            };
            acc[i * m + j] = here + best;
        }
    }
    let mut path = vec![(n - 1, m - 1)];
    let (mut i, mut j) = (n - 1, m - 1);
    while i > 0 || j > 0 {
        let mut step = (usize::MAX, usize::MAX, f64::INFINITY);
        if i > 0 && j > 0 && acc[(i - 1) * m + j - 1] <= step.2 {
            step = (i - 1, j - 1, acc[(i - 1) * m + j - 1]);
        }
        if i > 0 && acc[(i - 1) * m + j] < step.2 {
            step = (i - 1, j, acc[(i - 1) * m + j]);
        }
        if j > 0 && acc[i * m + j - 1] < step.2 {
            step = (i, j - 1, acc[i * m + j - 1]);
        }
        i = step.0;
        j = step.1;
        path.push((i, j));
    }
    path.reverse();
    (path, acc[n * m - 1])
}

fn resample_vectors(v: &[PoseVector], len: usize) -> Vec<PoseVector> {
    if v.len() == len || v.len() < 2 {
        return v.to_vec();
    }
    (0..len)
        .map(|i| {
            let t = i as f64 * (v.len() - 1) as f64 / (len.max(2) - 1) as f64;
            let a = (t.floor() as usize).min(v.len() - 1);
            let b = (a + 1).min(v.len() - 1);
            let f = t - a as f64;
            let mut x = [0.0; DIMS];
            for k in 0..DIMS {
                x[k] = v[a][k] * (1.0 - f) + v[b][k] * f;
            }
            x
        })
        .collect()
}

/// Standard normal draws by Box–Muller.
fn normals(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    (0..n)
        .map(|_| {
            let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
            let u2: f64 = rng.gen::<f64>();
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        })
        .collect()
}

impl VariationModel {
    /// Builds the model from performances of one action (any rates: all are resampled to the
    /// first one's).
    pub fn fit(performances: &[Clip]) -> Result<VariationModel, VariationError> {
        if performances.len() < 2 {
            return Err(VariationError::TooFew(performances.len()));
        }
        let fps = performances[0].fps;
        for p in performances {
            if !p.fps.is_finite() || p.fps <= 0.0 {
                return Err(VariationError::Fps {
                    name: p.name.clone(),
                    fps: p.fps,
                });
            }
            if p.poses.len() < 2 {
                return Err(VariationError::TooShort(p.name.clone()));
            }
        }
        let clips: Vec<Clip> = performances
            .iter()
            .map(|p| Clip {
                poses: resample(&p.poses, p.fps, fps),
                fps,
                ..p.clone()
            })
            .collect();
        let vectors: Vec<Vec<PoseVector>> = clips.iter().map(features::clip_vectors).collect();
        let all: Vec<&[f64]> = vectors.iter().flatten().map(|x| x.as_slice()).collect();
        let space = Eigenspace::fit(&all, KChoice::Contribution(0.95))?;
        let curves: Vec<Vec<Vec<f64>>> = vectors
            .iter()
            .map(|v| v.iter().map(|x| space.project(x)).collect())
            .collect();
        let p = clips.len();
        // Medoid by total DTW cost (normalised by path length).
        let mut cost = vec![0.0; p];
        for a in 0..p {
            for b in a + 1..p {
                let (path, c) = dtw(&curves[a], &curves[b]);
                let c = c / path.len().max(1) as f64;
                cost[a] += c;
                cost[b] += c;
            }
        }
        let medoid = (0..p)
            .min_by(|&a, &b| cost[a].total_cmp(&cost[b]))
            .unwrap_or(0);
        let ref_len = vectors[medoid].len();
        let mean_len = (clips.iter().map(|c| c.poses.len()).sum::<usize>() as f64 / p as f64)
            .round()
            .max(2.0) as usize;
        // Align every performance to the medoid's frames, then to the common length.
        let aligned: Vec<Vec<PoseVector>> = (0..p)
            .map(|q| {
                let mut sum = vec![[0.0; DIMS]; ref_len];
                let mut count = vec![0usize; ref_len];
                if q == medoid {
                    return resample_vectors(&vectors[q], mean_len);
                }
                let (path, _) = dtw(&curves[medoid], &curves[q]);
                for (i, j) in path {
                    for k in 0..DIMS {
                        sum[i][k] += vectors[q][j][k];
                    }
                    count[i] += 1;
                }
                let on_ref: Vec<PoseVector> = sum
                    .into_iter()
                    .zip(count)
                    .map(|(mut s, c)| {
                        for v in s.iter_mut() {
                            *v /= c.max(1) as f64;
                        }
                        s
                    })
                    .collect();
                resample_vectors(&on_ref, mean_len)
            })
            .collect();
        let mut mean = vec![[0.0; DIMS]; mean_len];
        for a in &aligned {
            for (m, x) in mean.iter_mut().zip(a) {
                for k in 0..DIMS {
                    m[k] += x[k] / p as f64;
                }
            }
        }
        let dev: Vec<Vec<PoseVector>> = aligned
            .iter()
            .map(|a| {
                a.iter()
                    .zip(&mean)
                    .map(|(x, m)| {
                        let mut d = [0.0; DIMS];
                        for k in 0..DIMS {
                            d[k] = x[k] - m[k];
                        }
                        d
                    })
                    .collect()
            })
            .collect();
        let mut gram = DMatrix::<f64>::zeros(p, p);
        for a in 0..p {
            for b in a..p {
                let s: f64 = dev[a]
                    .iter()
                    .zip(&dev[b])
                    .map(|(x, y)| x.iter().zip(y).map(|(u, v)| u * v).sum::<f64>())
                    .sum();
                gram[(a, b)] = s;
                gram[(b, a)] = s;
            }
        }
        let eig = nalgebra::SymmetricEigen::new(gram);
        let mut order: Vec<usize> = (0..p).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let total: f64 = eig.eigenvalues.iter().map(|l| l.max(0.0)).sum();
        let mut modes = Vec::new();
        let mut sigmas = Vec::new();
        for &o in &order {
            let lambda = eig.eigenvalues[o];
            if lambda <= 1e-12 * total.max(1e-300) || lambda <= 0.0 {
                continue;
            }
            let mut mode = vec![[0.0; DIMS]; mean_len];
            for (q, dq) in dev.iter().enumerate() {
                let u = eig.eigenvectors[(q, o)] / lambda.sqrt();
                for (m, d) in mode.iter_mut().zip(dq) {
                    for k in 0..DIMS {
                        m[k] += u * d[k];
                    }
                }
            }
            modes.push(mode);
            sigmas.push((lambda / (p - 1) as f64).sqrt());
        }
        Ok(VariationModel {
            fps,
            label: clips[0].label.clone(),
            reference: clips[medoid].clone(),
            mean,
            modes,
            sigmas,
            medoid,
        })
    }

    /// Number of frames of the common timeline.
    pub fn frames(&self) -> usize {
        self.mean.len()
    }

    /// Per-frame standard deviation of each pose-vector coordinate (the diagonal of the per-frame
    /// covariance Σ_i σ_i² V_i(t) V_i(t)ᵀ).
    pub fn spread(&self) -> Vec<PoseVector> {
        let mut out = vec![[0.0; DIMS]; self.frames()];
        for (mode, s) in self.modes.iter().zip(&self.sigmas) {
            for (o, v) in out.iter_mut().zip(mode) {
                for k in 0..DIMS {
                    o[k] += (s * v[k]).powi(2);
                }
            }
        }
        for o in out.iter_mut() {
            for v in o.iter_mut() {
                *v = v.sqrt();
            }
        }
        out
    }

    /// The spread per frame of the common timeline, one number: the root mean square over the
    /// pose-vector coordinates of [`VariationModel::spread`] (for plotting where the performers
    /// differ most).
    pub fn spread_per_frame(&self) -> Vec<f64> {
        self.spread()
            .iter()
            .map(|s| (s.iter().map(|v| v * v).sum::<f64>() / DIMS as f64).sqrt())
            .collect()
    }

    /// The sampled deviation from the mean, one vector per frame of the common timeline.
    pub fn deviation(&self, spec: VariationSpec) -> Result<Vec<PoseVector>, VariationError> {
        if !spec.amount.is_finite() || !(0.0..=3.0).contains(&spec.amount) {
            return Err(VariationError::Amount(spec.amount));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
        let z = normals(&mut rng, self.modes.len());
        let mut out = vec![[0.0; DIMS]; self.frames()];
        for ((mode, s), zi) in self.modes.iter().zip(&self.sigmas).zip(&z) {
            let c = spec.amount * s * zi;
            for (o, v) in out.iter_mut().zip(mode) {
                for k in 0..DIMS {
                    o[k] += c * v[k];
                }
            }
        }
        Ok(out)
    }

    /// The pose vectors of a sample: mean plus the sampled deviation.
    pub fn sample_vectors(&self, spec: VariationSpec) -> Result<Vec<PoseVector>, VariationError> {
        let dev = self.deviation(spec)?;
        Ok(self
            .mean
            .iter()
            .zip(&dev)
            .map(|(m, d)| {
                let mut x = *m;
                for k in 0..DIMS {
                    x[k] += d[k];
                }
                x
            })
            .collect())
    }

    /// A new performance, on the reference skeleton, starting where the reference starts.
    pub fn sample(&self, spec: VariationSpec) -> Result<Clip, VariationError> {
        let x = self.sample_vectors(spec)?;
        let start = self
            .reference
            .poses
            .first()
            .map(RootStart::of)
            .unwrap_or_else(RootStart::origin);
        let poses = features::poses_from_vectors(&x, self.fps, start);
        Ok(Clip {
            name: format!("{}~seed{}x{}", self.reference.name, spec.seed, spec.amount),
            label: self.label.clone(),
            fps: self.fps,
            skeleton: self.reference.skeleton.clone(),
            poses,
        })
    }
}

/// Adds a sampled deviation to `poses` (a stretch of generated motion) over frames `from..=to`,
/// mapping the model's timeline onto that stretch and tapering the deviation to zero at each of
/// `keep` (key frames, which must stay exact) and at both ends. Only joint rotations and the root
/// height change; the root's ground path and the leaf rotations stay.
pub fn apply_deviation(
    poses: &mut [Pose],
    from: usize,
    to: usize,
    deviation: &[PoseVector],
    keep: &[usize],
) {
    if deviation.is_empty() || to <= from || to >= poses.len() {
        return;
    }
    let mut anchors: Vec<usize> = keep
        .iter()
        .copied()
        .filter(|&k| k > from && k < to)
        .collect();
    anchors.push(from);
    anchors.push(to);
    anchors.sort_unstable();
    anchors.dedup();
    let dev = resample_vectors(deviation, to - from + 1);
    for w in anchors.windows(2) {
        let (a, b) = (w[0], w[1]);
        for f in a + 1..b {
            let taper = (std::f64::consts::PI * (f - a) as f64 / (b - a) as f64).sin();
            let pose = poses[f];
            let mut x = features::pose_vector(&pose, [0.0, 0.0], 0.0);
            for k in 0..=features::ROOT_HEIGHT {
                x[k] += taper * dev[f - from][k];
            }
            let h = features::heading(&pose.rotations[0]);
            let mut out = features::pose_from_vector(&x, [pose.root.x, pose.root.z], h);
            for j in crate::body::Joint::ALL {
                if !features::ROTATED_JOINTS.contains(&j) {
                    out.rotations[j.index()] = pose.rotations[j.index()];
                }
            }
            poses[f] = out;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::Skeleton;
    use crate::inbetween::tests::synthetic_walk;

    fn performances() -> Vec<Clip> {
        // The same walk at three speeds and stride lengths: different timing, same action.
        [(1.0, 60), (1.3, 48), (0.8, 75)]
            .iter()
            .enumerate()
            .map(|(i, &(speed, frames))| {
                let poses = synthetic_walk(frames, 30.0 * frames as f64 / 60.0, speed, 0.0);
                Clip {
                    name: format!("walk{i}"),
                    label: Label::new("walk", Some("test")),
                    fps: 30.0,
                    skeleton: Skeleton::standard(),
                    poses,
                }
            })
            .collect()
    }

    #[test]
    fn dtw_recovers_a_known_time_warp() {
        let a: Vec<Vec<f64>> = (0..20).map(|i| vec![(i as f64 * 0.3).sin()]).collect();
        // b plays a at half speed: b[j] = a[j / 2].
        let b: Vec<Vec<f64>> = (0..40).map(|j| a[j / 2].clone()).collect();
        let (path, cost) = dtw(&a, &b);
        assert!(cost < 1e-12, "{cost}");
        assert_eq!(path.first(), Some(&(0, 0)));
        assert_eq!(path.last(), Some(&(19, 39)));
        for (i, j) in path {
            assert_eq!(a[i], b[j]);
        }
    }

    #[test]
    fn amount_zero_is_the_mean_and_seeds_repeat() {
        let model = VariationModel::fit(&performances()).unwrap();
        assert_eq!(model.frames(), 61);
        let zero = model
            .sample_vectors(VariationSpec {
                seed: 7,
                amount: 0.0,
            })
            .unwrap();
        assert_eq!(zero, model.mean);
        let a = model
            .sample(VariationSpec {
                seed: 7,
                amount: 1.0,
            })
            .unwrap();
        let b = model
            .sample(VariationSpec {
                seed: 7,
                amount: 1.0,
            })
            .unwrap();
        let c = model
            .sample(VariationSpec {
                seed: 8,
                amount: 1.0,
            })
            .unwrap();
        assert_eq!(a.poses, b.poses);
        assert_ne!(a.poses, c.poses);
        // The spread is real: the samples differ from the mean by about the performers' spread.
        let spread: f64 = model.spread().iter().flatten().map(|v| v * v).sum::<f64>();
        assert!(spread > 1e-6, "{spread}");
        assert!(
            model.sigmas.len() <= 2,
            "three performances span at most two modes"
        );
        assert!(model
            .deviation(VariationSpec {
                seed: 1,
                amount: f64::NAN
            })
            .is_err());
        assert_eq!(
            VariationModel::fit(&performances()[..1]).unwrap_err(),
            VariationError::TooFew(1)
        );
    }

    #[test]
    fn a_model_survives_its_stored_form_and_bad_data_is_refused() {
        let model = VariationModel::fit(&performances()).unwrap();
        let text = serde_json::to_string(&model).unwrap();
        let back: VariationModel = serde_json::from_str(&text).unwrap();
        let spec = VariationSpec {
            seed: 5,
            amount: 1.5,
        };
        assert_eq!(
            back.deviation(spec).unwrap(),
            model.deviation(spec).unwrap()
        );
        assert_eq!(back.spread_per_frame(), model.spread_per_frame());
        assert_eq!(model.spread_per_frame().len(), model.frames());
        let mut data = VariationData::from(model);
        data.mean[3].pop();
        let e = serde_json::from_value::<VariationModel>(serde_json::to_value(&data).unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.contains("63 numbers, not 64"), "{e}");
    }

    #[test]
    fn applied_deviation_leaves_keys_and_ends_exact() {
        let model = VariationModel::fit(&performances()).unwrap();
        let dev = model
            .deviation(VariationSpec {
                seed: 3,
                amount: 1.0,
            })
            .unwrap();
        let original = synthetic_walk(50, 30.0, 1.0, 0.0);
        let mut poses = original.clone();
        apply_deviation(&mut poses, 5, 45, &dev, &[20]);
        for f in [0, 5, 20, 45, 49] {
            assert_eq!(poses[f], original[f], "frame {f}");
        }
        assert!(poses[12] != original[12]);
    }
}
