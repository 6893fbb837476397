//! The extended Kalman filter of one body part on the point-to-plane error (JP4812063).
//!
//! A part is a rigid group of joints (the part's distal joint and everything that hangs from it; for
//! the torso, the whole body) with pose a = [r, d]: a rotation vector r about the part's proximal
//! joint and, for the torso only, a translation d. Children are attached to their parent's end, so
//! their d is fixed. Each measurement row says a joint X should lie in a plane through the camera
//! centre with unit normal n; its error is h = X(a)·n, zero in the plane — the design's
//! h(a, l) = [(R p₁ + d)·n, (R p₂ + d)·n]ᵀ, one row per end point. Linearised with a left
//! perturbation, ∂h/∂r = ((X − pivot) × n)ᵀ and ∂h/∂d = nᵀ; the gain is K = Σ Hᵀ(HΣHᵀ + B)⁻¹ and the
//! update is iterated (the iterated EKF: re-linearise at the new estimate, innovation
//! −h(aᵢ) + H aᵢ), with posterior Σ′ = (I − K H) Σ.

use ekonte_motion::{Joint, JointPositions};
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, SMatrix, SVector, Vector3};

/// One point-to-plane measurement: `joint` should lie in the plane through the camera centre with
/// unit normal `normal`, with error variance `var` (m²).
#[derive(Clone, Copy, Debug)]
pub struct Row {
    pub joint: Joint,
    pub normal: Vector3<f64>,
    pub var: f64,
}

/// The result of one part's update.
#[derive(Clone, Debug)]
pub struct Update {
    /// Posterior covariance of \[r\] or \[r, d\].
    pub cov: DMatrix<f64>,
    /// Rotation (vector) and translation applied.
    pub rotation: Vector3<f64>,
    pub translation: Vector3<f64>,
}

impl Update {
    /// The position covariance of a moved joint at `v` from the pivot: it moves by ω × v (+ t),
    /// so J = \[−\[v\]× | I\] (no I without the translation) and the covariance is J Σ Jᵀ.
    pub fn position_cov(&self, v: &Vector3<f64>) -> Matrix3<f64> {
        let jr = -skew(v);
        if self.cov.nrows() == 6 {
            let cov = SMatrix::<f64, 6, 6>::from_fn(|r, c| self.cov[(r, c)]);
            let mut jac = SMatrix::<f64, 3, 6>::zeros();
            jac.fixed_view_mut::<3, 3>(0, 0).copy_from(&jr);
            jac.fixed_view_mut::<3, 3>(0, 3).fill_with_identity();
            jac * cov * jac.transpose()
        } else {
            let turn = Matrix3::from_fn(|r, c| self.cov[(r, c)]);
            jr * turn * jr.transpose()
        }
    }
}

/// The skew matrix \[v\]× with \[v\]× w = v × w.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Moves `moving` joints of `joints` rigidly: rotation about `pivot`, then translation.
fn apply(
    start: &JointPositions,
    moving: &[Joint],
    pivot: &Vector3<f64>,
    rot: &Vector3<f64>,
    t: &Vector3<f64>,
) -> JointPositions {
    let r = Rotation3::new(*rot);
    let mut out = *start;
    for &j in moving {
        out.set(j, pivot + r * (start.get(j) - pivot) + t);
    }
    out
}

/// The point-to-plane errors of `rows` and their Jacobian for a group rotating about `pivot`
/// (and translating when `dim` is 6). Rows on joints outside the group have zero Jacobian.
pub fn linearise(
    joints: &JointPositions,
    moving: &[Joint],
    pivot: &Vector3<f64>,
    dim: usize,
    rows: &[Row],
) -> (DVector<f64>, DMatrix<f64>) {
    let mut h = DVector::zeros(rows.len());
    let mut jac = DMatrix::zeros(rows.len(), dim);
    for (i, row) in rows.iter().enumerate() {
        // The rotation's three columns, then the translation's when `dim` is 6.
        let (hi, ji) = linearise_row::<6>(joints, moving, pivot, row);
        h[i] = hi;
        for k in 0..dim.min(6) {
            jac[(i, k)] = ji[k];
        }
    }
    (h, jac)
}

/// One row of [`linearise`]: its point-to-plane error and its Jacobian row for a group of `D`
/// parameters (rotation, then translation when `D` is 6), 0 for a joint outside the group.
fn linearise_row<const D: usize>(
    joints: &JointPositions,
    moving: &[Joint],
    pivot: &Vector3<f64>,
    row: &Row,
) -> (f64, SVector<f64, D>) {
    let x = joints.get(row.joint);
    let mut ji = SVector::<f64, D>::zeros();
    if moving.contains(&row.joint) {
        let dr = (x - pivot).cross(&row.normal);
        for k in 0..3 {
            ji[k] = dr[k];
        }
        if D == 6 {
            for k in 0..3 {
                ji[3 + k] = row.normal[k];
            }
        }
    }
    (x.dot(&row.normal), ji)
}

/// The iterated EKF update of one part. `prior_cov` is 3×3 (rotation only) or 6×6 (rotation and
/// translation). Returns `None` if the innovation covariance cannot be inverted (no information).
pub fn update_part(
    joints: &mut JointPositions,
    moving: &[Joint],
    pivot: Vector3<f64>,
    rows: &[Row],
    prior_cov: &DMatrix<f64>,
    iterations: usize,
) -> Option<Update> {
    match (prior_cov.nrows(), prior_cov.ncols()) {
        (3, 3) => {
            let p = SMatrix::<f64, 3, 3>::from_fn(|r, c| prior_cov[(r, c)]);
            update(joints, moving, pivot, rows, &p, iterations)
        }
        (6, 6) => {
            let p = SMatrix::<f64, 6, 6>::from_fn(|r, c| prior_cov[(r, c)]);
            update(joints, moving, pivot, rows, &p, iterations)
        }
        _ => None,
    }
}

/// [`update_part`] for a part of `D` parameters. The gain K = ΣHᵀ(HΣHᵀ + B)⁻¹ is taken in its
/// equal form Σ(MΣ + I)⁻¹HᵀB⁻¹ with M = HᵀB⁻¹H (B is diagonal): a D×D inverse, whatever the
/// number of rows, and MΣ + I is invertible for any covariance Σ.
fn update<const D: usize>(
    joints: &mut JointPositions,
    moving: &[Joint],
    pivot: Vector3<f64>,
    rows: &[Row],
    p: &SMatrix<f64, D, D>,
    iterations: usize,
) -> Option<Update> {
    if rows.is_empty() {
        return None;
    }
    let start = *joints;
    let translation = |a: &SVector<f64, D>| {
        if D == 6 {
            Vector3::new(a[3], a[4], a[5])
        } else {
            Vector3::zeros()
        }
    };
    let mut a = SVector::<f64, D>::zeros();
    let mut last_kh = SMatrix::<f64, D, D>::zeros();
    for _ in 0..iterations.max(1) {
        let rot = Vector3::new(a[0], a[1], a[2]);
        let t = translation(&a);
        let current = apply(&start, moving, &pivot, &rot, &t);
        let mut m = SMatrix::<f64, D, D>::zeros();
        let mut v = SVector::<f64, D>::zeros();
        for row in rows {
            let (h, hi) = linearise_row::<D>(&current, moving, &(pivot + t), row);
            let w = 1.0 / row.var.max(1e-12);
            m += hi * hi.transpose() * w;
            v += hi * ((hi.dot(&a) - h) * w);
        }
        let pg = p * (m * p + SMatrix::<f64, D, D>::identity()).try_inverse()?;
        let next = pg * v;
        last_kh = pg * m;
        if !next.iter().all(|v| v.is_finite()) {
            return None;
        }
        let step = (next - a).norm();
        a = next;
        if step < 1e-7 {
            break;
        }
    }
    // Keep the rotation moderate: a linearised filter cannot be trusted beyond ~90°.
    let mut rot = Vector3::new(a[0], a[1], a[2]);
    if rot.norm() > 1.6 {
        rot *= 1.6 / rot.norm();
    }
    let t = translation(&a);
    *joints = apply(&start, moving, &pivot, &rot, &t);
    let cov = (SMatrix::<f64, D, D>::identity() - last_kh) * p;
    Some(Update {
        cov: DMatrix::from_fn(D, D, |r, c| cov[(r, c)]),
        rotation: rot,
        translation: t,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_limb_is_rotated_into_the_plane_and_onto_the_ray() {
        // Elbow at (0, 0, -5), wrist 0.3 m to the right; the drawing says the wrist is straight
        // below the elbow at the same depth: line plane x = 0 (normal +X) and an end plane
        // y = -0.3·z/5 → we give the exact planes of the target wrist.
        let mut j = JointPositions::zeros();
        let elbow = Vector3::new(0.0, 0.0, -5.0);
        j.set(Joint::ElbowL, elbow);
        j.set(Joint::WristL, elbow + Vector3::new(0.3, 0.0, 0.0));
        let target = elbow + Vector3::new(0.0, -0.3, 0.0);
        let line_n = Vector3::x(); // plane through the origin containing elbow and target
        let ray = target.normalize();
        let end_n = line_n.cross(&ray).normalize();
        let rows = [
            Row {
                joint: Joint::WristL,
                normal: line_n,
                var: 1e-6,
            },
            Row {
                joint: Joint::WristL,
                normal: end_n,
                var: 1e-6,
            },
        ];
        let cov = DMatrix::identity(3, 3) * 1.0;
        let up = update_part(&mut j, &[Joint::WristL], elbow, &rows, &cov, 10).expect("update");
        let w = j.get(Joint::WristL);
        // On the drawn ray (near or far intersection: both are readings of the drawing).
        assert!(w.normalize().cross(&ray).norm() < 1e-3, "{w:?}");
        assert!(w.dot(&line_n).abs() < 1e-3, "{w:?}");
        // Bone length kept; uncertainty shrank.
        assert!(((w - elbow).norm() - 0.3).abs() < 1e-9);
        assert!(up.cov.trace() < cov.trace());
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let mut j = JointPositions::zeros();
        let pivot = Vector3::new(0.1, 0.2, -4.0);
        j.set(Joint::Neck, pivot + Vector3::new(0.05, 0.5, 0.1));
        let n = Vector3::new(0.3, -0.4, 0.5).normalize();
        let rows = [Row {
            joint: Joint::Neck,
            normal: n,
            var: 1.0,
        }];
        let (h0, jac) = linearise(&j, &[Joint::Neck], &pivot, 6, &rows);
        for k in 0..6 {
            let mut rot = Vector3::zeros();
            let mut t = Vector3::zeros();
            if k < 3 {
                rot[k] = 1e-6;
            } else {
                t[k - 3] = 1e-6;
            }
            let moved = apply(&j, &[Joint::Neck], &pivot, &rot, &t);
            let (h1, _) = linearise(&moved, &[Joint::Neck], &pivot, 6, &rows);
            let fd = (h1[0] - h0[0]) / 1e-6;
            assert!(
                (fd - jac[(0, k)]).abs() < 1e-5,
                "{k}: {fd} vs {}",
                jac[(0, k)]
            );
        }
    }

    #[test]
    fn one_update_is_the_kalman_update_with_the_gain_from_the_innovation_covariance() {
        // Known answer, the textbook form: K = ΣHᵀ(HΣHᵀ + B)⁻¹, a = K(−h + H·0), Σ′ = (I − KH)Σ,
        // from a correlated covariance, a row on a joint outside the group among them.
        let mut j = JointPositions::zeros();
        let pivot = Vector3::new(0.1, -0.2, -4.0);
        j.set(Joint::Neck, pivot + Vector3::new(0.05, 0.5, 0.1));
        j.set(Joint::Head, pivot + Vector3::new(-0.1, 0.7, 0.0));
        j.set(Joint::WristL, pivot + Vector3::new(0.6, 0.2, 0.3));
        let moving = [Joint::Neck, Joint::Head];
        let rows: Vec<Row> = [
            (Joint::Neck, Vector3::new(0.3, -0.4, 0.5), 0.5),
            (Joint::Neck, Vector3::new(0.9, 0.1, 0.1), 1.0),
            (Joint::Head, Vector3::new(-0.2, 0.8, 0.3), 0.5),
            (Joint::WristL, Vector3::new(0.1, 0.2, 0.9), 0.5),
        ]
        .into_iter()
        .map(|(joint, n, var)| Row {
            joint,
            normal: n.normalize(),
            var,
        })
        .collect();
        for dim in [3, 6] {
            let l = DMatrix::from_fn(dim, dim, |r, c| {
                if r >= c {
                    0.2 + 0.1 * r as f64 - 0.05 * c as f64
                } else {
                    0.0
                }
            });
            let cov = &l * l.transpose();
            let (h, jac) = linearise(&j, &moving, &pivot, dim, &rows);
            let b = DMatrix::from_diagonal(&DVector::from_iterator(
                rows.len(),
                rows.iter().map(|r| r.var),
            ));
            let s = &jac * &cov * jac.transpose() + b;
            let k = &cov * jac.transpose() * s.try_inverse().expect("invertible");
            let want = &k * (-&h);
            // A step the filter takes whole (it caps a turn at 1.6 rad).
            assert!(want.rows(0, 3).norm() < 1.0, "{want}");
            let want_cov = (DMatrix::identity(dim, dim) - &k * &jac) * &cov;
            let mut moved = j;
            let up = update_part(&mut moved, &moving, pivot, &rows, &cov, 1).expect("update");
            let got = if dim == 6 {
                DVector::from_iterator(6, up.rotation.iter().chain(up.translation.iter()).copied())
            } else {
                DVector::from_iterator(3, up.rotation.iter().copied())
            };
            assert!(
                (&got - &want).norm() < 1e-9 * (1.0 + want.norm()),
                "{dim}: {got} {want}"
            );
            assert!(
                (&up.cov - &want_cov).norm() < 1e-9,
                "{dim}: {} {want_cov}",
                up.cov
            );
            // The wrist is not in the group: it stays where it was.
            assert_eq!(moved.get(Joint::WristL), j.get(Joint::WristL));
        }
    }
}
