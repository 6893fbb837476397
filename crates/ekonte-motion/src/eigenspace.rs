//! The eigenspace of pose vectors: principal component analysis (ARCHITECTURE.md, "Eigenspace").
//!
//! Mean c = (1/N) Σ x_t; covariance S = (1/N) Σ (x_t − c)(x_t − c)ᵀ; its symmetric eigen
//! decomposition S = E Λ Eᵀ with eigenvalues sorted descending. The first k eigenvectors span the
//! eigenspace; the motion curve is g_t = E_kᵀ (x_t − c) and a point maps back as x = c + E_k g.
//! k is fixed or the smallest k whose cumulative contribution ratio Σ_{i≤k} λ_i / Σ λ_i reaches a
//! threshold (the design uses k = 2; see [`KChoice`]).

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use serde::{Deserialize, Serialize};

/// How many eigenvectors to keep.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum KChoice {
    /// Exactly this many (clamped to the data's dimension).
    Fixed(usize),
    /// The fewest whose cumulative contribution ratio reaches this share (0–1].
    Contribution(f64),
}

impl Default for KChoice {
    /// The design's k = 2.
    fn default() -> Self {
        KChoice::Fixed(2)
    }
}

/// Why an eigenspace could not be fitted.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EigenError {
    #[error("no data to fit an eigenspace to")]
    Empty,
    #[error("row {row} has {found} values, expected {expected}")]
    Ragged {
        row: usize,
        found: usize,
        expected: usize,
    },
    #[error("the data contain non-finite values")]
    NotFinite,
}

/// A fitted eigenspace.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Eigenspace {
    /// The mean pose vector c.
    pub mean: DVector<f64>,
    /// The first k eigenvectors as columns (dims × k).
    pub basis: DMatrix<f64>,
    /// Every eigenvalue, descending (variance along each axis).
    pub eigenvalues: Vec<f64>,
    /// Smallest and largest projected coordinate of the fitting data, per eigen-axis.
    pub range: Vec<(f64, f64)>,
}

impl Eigenspace {
    /// Fits the eigenspace of the given rows (each a pose vector).
    pub fn fit<R: AsRef<[f64]>>(rows: &[R], k: KChoice) -> Result<Eigenspace, EigenError> {
        let first = rows.first().ok_or(EigenError::Empty)?;
        let d = first.as_ref().len();
        if d == 0 {
            return Err(EigenError::Empty);
        }
        let n = rows.len();
        let mut mean = DVector::zeros(d);
        for (i, r) in rows.iter().enumerate() {
            let r = r.as_ref();
            if r.len() != d {
                return Err(EigenError::Ragged {
                    row: i,
                    found: r.len(),
                    expected: d,
                });
            }
            for (m, v) in mean.iter_mut().zip(r) {
                *m += v;
            }
        }
        mean /= n as f64;
        if !mean.iter().all(|v| v.is_finite()) {
            return Err(EigenError::NotFinite);
        }
        // Covariance, accumulated on the upper triangle.
        let mut cov = DMatrix::<f64>::zeros(d, d);
        let mut c = vec![0.0; d];
        for r in rows {
            for (ci, (v, m)) in c.iter_mut().zip(r.as_ref().iter().zip(mean.iter())) {
                *ci = v - m;
            }
            for i in 0..d {
                let ci = c[i];
                if ci == 0.0 {
                    continue;
                }
                for j in i..d {
                    cov[(i, j)] += ci * c[j];
                }
            }
        }
        for i in 0..d {
            for j in i..d {
                let v = cov[(i, j)] / n as f64;
                cov[(i, j)] = v;
                cov[(j, i)] = v;
            }
        }
        let eig = SymmetricEigen::new(cov);
        let mut order: Vec<usize> = (0..d).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let eigenvalues: Vec<f64> = order.iter().map(|&i| eig.eigenvalues[i].max(0.0)).collect();
        let total: f64 = eigenvalues.iter().sum();
        let k = match k {
            KChoice::Fixed(k) => k.clamp(1, d),
            KChoice::Contribution(share) => {
                let mut acc = 0.0;
                let mut k = d;
                for (i, l) in eigenvalues.iter().enumerate() {
                    acc += l;
                    if total <= 0.0 || acc / total >= share - 1e-12 {
                        k = i + 1;
                        break;
                    }
                }
                k
            }
        };
        let mut basis = DMatrix::zeros(d, k);
        for (col, &i) in order.iter().take(k).enumerate() {
            let mut v = eig.eigenvectors.column(i).into_owned();
            // A deterministic sign: the largest-magnitude component is positive.
            let big = v.iamax();
            if v[big] < 0.0 {
                v = -v;
            }
            basis.set_column(col, &v);
        }
        let mut es = Eigenspace {
            mean,
            basis,
            eigenvalues,
            range: vec![(f64::INFINITY, f64::NEG_INFINITY); k],
        };
        for r in rows {
            let g = es.project(r.as_ref());
            for (rg, v) in es.range.iter_mut().zip(&g) {
                rg.0 = rg.0.min(*v);
                rg.1 = rg.1.max(*v);
            }
        }
        Ok(es)
    }

    /// Number of eigen-axes kept.
    pub fn k(&self) -> usize {
        self.basis.ncols()
    }

    /// Dimension of the pose vectors.
    pub fn dims(&self) -> usize {
        self.mean.len()
    }

    /// g = Eᵀ (x − c).
    pub fn project(&self, x: &[f64]) -> Vec<f64> {
        let k = self.k();
        let mut g = vec![0.0; k];
        for (col, gi) in g.iter_mut().enumerate() {
            let e = self.basis.column(col);
            let mut s = 0.0;
            for i in 0..self.dims() {
                s += e[i] * (x[i] - self.mean[i]);
            }
            *gi = s;
        }
        g
    }

    /// x = c + E g.
    pub fn reconstruct(&self, g: &[f64]) -> Vec<f64> {
        let mut x: Vec<f64> = self.mean.iter().copied().collect();
        for (col, gi) in g.iter().enumerate().take(self.k()) {
            let e = self.basis.column(col);
            for (xi, ei) in x.iter_mut().zip(e.iter()) {
                *xi += ei * gi;
            }
        }
        x
    }

    /// Cumulative contribution ratio of the kept axes, Σ_{i≤k} λ_i / Σ λ_i.
    pub fn contribution_ratio(&self) -> f64 {
        let total: f64 = self.eigenvalues.iter().sum();
        if total <= 0.0 {
            return 1.0;
        }
        self.eigenvalues.iter().take(self.k()).sum::<f64>() / total
    }

    /// Cumulative contribution ratio after each axis (length = dims).
    pub fn cumulative_contributions(&self) -> Vec<f64> {
        let total: f64 = self.eigenvalues.iter().sum::<f64>().max(f64::MIN_POSITIVE);
        let mut acc = 0.0;
        self.eigenvalues
            .iter()
            .map(|l| {
                acc += l;
                acc / total
            })
            .collect()
    }

    /// The motion curve of a sequence of vectors.
    pub fn curve<R: AsRef<[f64]>>(&self, rows: &[R]) -> Vec<Vec<f64>> {
        rows.iter().map(|r| self.project(r.as_ref())).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Points on a known plane in 5-D: the first two axes span it, ordered by spread.
    #[test]
    fn recovers_a_known_plane() {
        // A full grid, so the two in-plane coordinates are exactly uncorrelated.
        let u = [0.6, 0.8, 0.0, 0.0, 0.0];
        let v = [0.0, 0.0, 0.0, 1.0, 0.0];
        let c = [1.0, -2.0, 3.0, 0.5, 7.0];
        let mut rows: Vec<Vec<f64>> = Vec::new();
        for ia in 0..25 {
            for ib in 0..11 {
                let a = -3.0 + 6.0 * ia as f64 / 24.0;
                let b = -1.0 + 2.0 * ib as f64 / 10.0;
                rows.push((0..5).map(|i| c[i] + a * u[i] + b * v[i]).collect());
            }
        }
        // Shuffle, so nothing depends on the order.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for i in (1..rows.len()).rev() {
            rows.swap(i, rng.gen_range(0..=i));
        }
        let es = Eigenspace::fit(&rows, KChoice::Contribution(0.999)).unwrap();
        assert_eq!(es.k(), 2);
        assert!((es.contribution_ratio() - 1.0).abs() < 1e-9);
        let e0: Vec<f64> = es.basis.column(0).iter().copied().collect();
        let dot_u: f64 = e0.iter().zip(&u).map(|(a, b)| a * b).sum();
        assert!((dot_u.abs() - 1.0).abs() < 1e-9, "{e0:?}");
        let e1: Vec<f64> = es.basis.column(1).iter().copied().collect();
        assert!((e1[3].abs() - 1.0).abs() < 1e-9);
        for (m, ci) in es.mean.iter().zip(&c) {
            assert!((m - ci).abs() < 1e-9);
        }
        // On-plane points reconstruct exactly.
        for r in rows.iter().take(20) {
            let back = es.reconstruct(&es.project(r));
            for (a, b) in back.iter().zip(r) {
                assert!((a - b).abs() < 1e-9);
            }
        }
        assert!(es.eigenvalues[0] > es.eigenvalues[1] && es.eigenvalues[2] < 1e-12);
        // 25 evenly spaced values on [-3, 3]: variance (1/25) Σ a² = 3.25.
        assert!(
            (es.eigenvalues[0] - 3.25).abs() < 1e-9,
            "{}",
            es.eigenvalues[0]
        );
    }

    #[test]
    fn fixed_k_and_errors() {
        let rows = vec![vec![0.0, 0.0], vec![2.0, 0.0], vec![1.0, 1.0]];
        let es = Eigenspace::fit(&rows, KChoice::Fixed(1)).unwrap();
        assert_eq!(es.k(), 1);
        assert!(es.contribution_ratio() > 0.5 && es.contribution_ratio() < 1.0);
        assert_eq!(es.cumulative_contributions().len(), 2);
        assert_eq!(
            Eigenspace::fit::<Vec<f64>>(&[], KChoice::default()).unwrap_err(),
            EigenError::Empty
        );
        let ragged = vec![vec![0.0, 0.0], vec![1.0]];
        assert!(matches!(
            Eigenspace::fit(&ragged, KChoice::default()),
            Err(EigenError::Ragged { row: 1, .. })
        ));
    }
}
