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
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3};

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
        let x = joints.get(row.joint);
        h[i] = x.dot(&row.normal);
        if moving.contains(&row.joint) {
            let dr = (x - pivot).cross(&row.normal);
            for k in 0..3 {
                jac[(i, k)] = dr[k];
            }
            if dim == 6 {
                for k in 0..3 {
                    jac[(i, 3 + k)] = row.normal[k];
                }
            }
        }
    }
    (h, jac)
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
    let dim = prior_cov.nrows();
    if rows.is_empty() || (dim != 3 && dim != 6) {
        return None;
    }
    let start = *joints;
    let b = DMatrix::from_diagonal(&DVector::from_iterator(
        rows.len(),
        rows.iter().map(|r| r.var.max(1e-12)),
    ));
    let mut a = DVector::<f64>::zeros(dim);
    let mut last_kh = DMatrix::<f64>::zeros(dim, dim);
    for _ in 0..iterations.max(1) {
        let rot = Vector3::new(a[0], a[1], a[2]);
        let t = if dim == 6 {
            Vector3::new(a[3], a[4], a[5])
        } else {
            Vector3::zeros()
        };
        let current = apply(&start, moving, &pivot, &rot, &t);
        let (h, jac) = linearise(&current, moving, &(pivot + t), dim, rows);
        let s = &jac * prior_cov * jac.transpose() + &b;
        let s_inv = s.try_inverse()?;
        let k = prior_cov * jac.transpose() * s_inv;
        let next = &k * (-h + &jac * &a);
        last_kh = &k * &jac;
        if !next.iter().all(|v| v.is_finite()) {
            return None;
        }
        let step = (&next - &a).norm();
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
    let t = if dim == 6 {
        Vector3::new(a[3], a[4], a[5])
    } else {
        Vector3::zeros()
    };
    *joints = apply(&start, moving, &pivot, &rot, &t);
    let cov = (DMatrix::identity(dim, dim) - last_kh) * prior_cov;
    Some(Update {
        cov,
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
}
