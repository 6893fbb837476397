//! Joint refinement of a whole reading on its drawn joints: a damped Gauss–Newton
//! (Levenberg–Marquardt, Nocedal & Wright, *Numerical Optimization*, 2nd ed., §10.3) over the
//! body's root translation, every part's rotation about its proximal joint, four symmetric
//! bone-length factors (upper arms, forearms, thighs, shins) and shifts of the neck and of each
//! shoulder off the rigid torso.
//!
//! The filter of [`crate::filter`] fits part by part, torso first: the torso's update sees only
//! the torso line and the drawn shoulders and hips, so it fixes the figure's depth and turn before
//! any limb is read, and a limb then takes the direction that best reaches its drawn end from
//! there with the library pose's bone lengths. When the person drawn has other proportions than
//! the library pose the reading started from (or the torso was placed a little too far), the
//! limbs cannot reach their drawn ends and the reading misfits the drawing, and a reading that
//! fits worse is also ranked worse. This step minimises, over θ = [t, r_torso, r_part…, s_group…],
//!
//!   E(θ) = Σ_j ‖π(X_j(θ)) − q_j‖² / σ² + Σ_k (θ_k / σ_k)²,
//!
//! the drawn joints' reprojection error plus a Gaussian prior on the change from the reading
//! (each rotation vector within σ_r, each length factor within σ_s of 1, the translation within
//! its own spreads), with the forward kinematics X(θ) applied parents first: the torso turns the
//! whole body about the pelvis and shifts it; each part's bone is stretched by its group's factor
//! and then turned about its (moved) proximal joint, carrying the joints that hang from it. The
//! Jacobian is the chain rule through those stages (`tangent`, with SO(3)'s left Jacobian for
//! each rotation vector) and the pinhole's gradients; each step solves
//! (JᵀJ + λ diag(JᵀJ)) δ = −Jᵀr and λ shrinks on a step that lowers E, grows on one that does
//! not. Two limb chains' parameters move no joint in common, so that system is block arrowhead
//! and is solved chain by chain through the Schur complement on the parameters they share
//! (`Blocks`).
//!
//! The estimator holds the bone lengths (σ_s = 0, [`crate::EstimatorConfig::polish_length`]): on
//! the bench, free length factors let a reading's mirror redraw the drawing as well as the
//! reading does, and under perspective how nearly the two draw alike is much of what tells the
//! facing (unlabelled N-MPJPE 64.8 mm held, 70.2 mm at σ_s = 0.06).
//!
//! The shifts are for the person's torso, which is not rigid: a shrug, a shoulder brought
//! forward, a spine bent shorter move the neck and the shoulders by a centimetre or two from
//! where the body's rigid torso has them (on the bench's held-out capture, 1 cm RMS for a
//! shoulder, 0.5 cm for the neck), and an arm hung from a shoulder a centimetre off its drawn
//! start reads its depth wrong. The neck's shift carries the head, the shoulders and the arms; a
//! shoulder's carries its arm. The estimator frees them (σ = 2 cm each) only once the readings
//! are ranked, for the same reason it holds the lengths: ranked with them free, a reading's
//! mirror redraws the drawing as well as the reading does. A parameter whose spread is 0 is held:
//! the solve runs over the free parameters only, and a limb parameter's derivatives are carried
//! only from that limb's stage on, through the stages that move its joints.

use crate::camera::Camera;
use ekonte_motion::{Joint, JointPositions, Part, JOINT_COUNT};
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector2, Vector3};

/// Spreads of the prior on the change from the reading, and the drawn joints' noise.
#[derive(Clone, Copy, Debug)]
pub struct Spreads {
    /// σ of a drawn joint, pixels.
    pub pixel: f64,
    /// σ of the torso's and each limb's rotation change, radians.
    pub torso: f64,
    pub limb: f64,
    /// σ of a bone-length factor about 1.
    pub length: f64,
    /// σ of the neck's shift (carrying the head, the shoulders and the arms) and of the left and
    /// right shoulder's (carrying its arm), metres: the torso is rigid in the body, not in the
    /// person.
    pub neck: f64,
    pub shoulders: [f64; 2],
    /// σ of the sideways and depth translation, metres.
    pub lateral: f64,
    pub depth: f64,
    /// Levenberg–Marquardt steps at most.
    pub iterations: usize,
}

/// The parts below the torso, parents first ([`Part::ALL`] without the torso, which leads it).
const LIMB_PARTS: &[Part] = Part::ALL.split_at(1).1;

/// Translation, torso rotation, nine part rotations, four length factors, the neck's shift and
/// each shoulder's.
const DIM: usize = 3 + 3 + 3 * LIMB_PARTS.len() + 4 + 9;
/// Where the length factors and the shifts start in θ.
const LENGTHS: usize = 6 + 3 * LIMB_PARTS.len();
const SHIFTS: usize = LENGTHS + 4;

/// The joints the neck's shift carries (the neck, head and both arms: [`Joint::ALL`]'s second to
/// ninth), and each shoulder's.
const ABOVE_NECK: &[Joint] = Joint::ALL.split_at(9).0.split_at(1).1;
const ARM_L: [Joint; 3] = [Joint::ShoulderL, Joint::ElbowL, Joint::WristL];
const ARM_R: [Joint; 3] = [Joint::ShoulderR, Joint::ElbowR, Joint::WristR];

/// Which length factor stretches a part's bone (the head keeps its length).
fn length_group(p: Part) -> Option<usize> {
    match p {
        Part::UpperArmL | Part::UpperArmR => Some(0),
        Part::ForearmL | Part::ForearmR => Some(1),
        Part::ThighL | Part::ThighR => Some(2),
        Part::ShinL | Part::ShinR => Some(3),
        _ => None,
    }
}

/// The torso's and each limb part's rotation in θ.
type Rotations = [Rotation3<f64>; 1 + LIMB_PARTS.len()];

/// θ's rotation vector at `o`.
fn turn(th: &DVector<f64>, o: usize) -> Vector3<f64> {
    Vector3::new(th[o], th[o + 1], th[o + 2])
}

fn rotation(th: &DVector<f64>, o: usize) -> Rotation3<f64> {
    Rotation3::new(turn(th, o))
}

/// The left Jacobian of SO(3) at the rotation vector ω (Barfoot, *State Estimation for
/// Robotics*, 2017, §7.1.3): exp(ω + δ) ≈ exp(J_l(ω) δ) exp(ω), so
/// ∂(exp(ω) v)/∂ω = −[exp(ω) v]× J_l(ω), with
/// J_l = I + (1 − cos θ)/θ² [ω]× + (θ − sin θ)/θ³ [ω]×² at θ = |ω| (its series near 0, where
/// the closed form cancels).
fn left_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = w.norm_squared();
    let (a, b) = if t2 < 1e-6 {
        (0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0)
    } else {
        let t = t2.sqrt();
        ((1.0 - t.cos()) / t2, (t - t.sin()) / (t2 * t))
    };
    let k = w.cross_matrix();
    Matrix3::identity() + k * a + k * k * b
}

/// The left Jacobians of θ's rotations, as [`Rotations`].
type Jacobians = [Matrix3<f64>; 1 + LIMB_PARTS.len()];

fn left_jacobians(th: &DVector<f64>) -> Jacobians {
    std::array::from_fn(|i| left_jacobian(&turn(th, 3 + 3 * i)))
}

fn rotations(th: &DVector<f64>) -> Rotations {
    std::array::from_fn(|i| rotation(th, 3 + 3 * i))
}

/// The pose before each limb stage of [`pose_with`].
type Stages = [JointPositions; LIMB_PARTS.len()];

/// Joints as bits of [`Joint::index`].
fn bits(joints: &[Joint]) -> u32 {
    joints.iter().fold(0u32, |b, j| b | 1 << j.index())
}

/// The joints θ's parameter `k` can move, as bits of [`Joint::index`]: a limb part's rotation
/// and its bone's length factor move the joints hanging from it, a shift the joints it carries,
/// the translation and the torso's rotation every joint.
fn moved_by(k: usize) -> u32 {
    let part = |p: Part| bits(crate::estimate::moving_joints(p));
    match k {
        k if k < 6 => (1 << Joint::ALL.len()) - 1,
        k if k < LENGTHS => part(LIMB_PARTS[(k - 6) / 3]),
        k if k < SHIFTS => LIMB_PARTS
            .iter()
            .filter(|&&p| length_group(p) == Some(k - LENGTHS))
            .fold(0, |b, &p| b | part(p)),
        k if k < SHIFTS + 3 => bits(ABOVE_NECK),
        k if k < SHIFTS + 6 => bits(&ARM_L),
        _ => bits(&ARM_R),
    }
}

/// The forward kinematics X(θ) from `start`.
#[cfg(test)]
fn pose(start: &JointPositions, th: &DVector<f64>) -> JointPositions {
    pose_with(start, th, &rotations(th))
}

/// The forward kinematics X(θ) from `start`, with θ's rotations built.
fn pose_with(start: &JointPositions, th: &DVector<f64>, rots: &Rotations) -> JointPositions {
    let mut j = torso_stage(start, th, rots);
    for i in 0..LIMB_PARTS.len() {
        limb_stage(&mut j, i, th, rots);
    }
    j
}

/// [`pose_with`]'s first stage: the torso's turn about the pelvis and the translation of every
/// joint, then the neck's and shoulders' shifts.
fn torso_stage(start: &JointPositions, th: &DVector<f64>, rots: &Rotations) -> JointPositions {
    let mut j = *start;
    let pelvis = start.get(Joint::Pelvis);
    let t = Vector3::new(th[0], th[1], th[2]);
    let rt = &rots[0];
    for k in Joint::ALL {
        j.set(k, pelvis + rt * (start.get(k) - pelvis) + t);
    }
    let shift = |k: usize| Vector3::new(th[SHIFTS + k], th[SHIFTS + k + 1], th[SHIFTS + k + 2]);
    for (joints, k) in [(ABOVE_NECK, 0), (&ARM_L[..], 3), (&ARM_R[..], 6)] {
        let d = shift(k);
        for &m in joints {
            j.set(m, j.get(m) + d);
        }
    }
    j
}

/// [`pose_with`]'s stage for the limb part `LIMB_PARTS[i]`: its bone stretched by its group's
/// factor, then turned about its proximal joint, carrying the joints that hang from it.
fn limb_stage(j: &mut JointPositions, i: usize, th: &DVector<f64>, rots: &Rotations) {
    let p = LIMB_PARTS[i];
    let (prox, distal) = p.joints();
    let moving = crate::estimate::moving_joints(p);
    if let Some(g) = length_group(p) {
        let stretch = (j.get(distal) - j.get(prox)) * th[LENGTHS + g];
        for &m in moving {
            j.set(m, j.get(m) + stretch);
        }
    }
    let r = &rots[1 + i];
    let pivot = j.get(prox);
    for &m in moving {
        j.set(m, pivot + r * (j.get(m) - pivot));
    }
}

/// The first limb stage that reads θ's parameter `k` (a limb part's rotation or a length
/// factor), if it is one.
fn first_stage(k: usize) -> Option<usize> {
    match k {
        k if (6..LENGTHS).contains(&k) => Some((k - 6) / 3),
        k if (LENGTHS..SHIFTS).contains(&k) => LIMB_PARTS
            .iter()
            .position(|&p| length_group(p) == Some(k - LENGTHS)),
        _ => None,
    }
}

/// The poses [`pose_with`] has built before each limb stage: the stages before a limb
/// parameter's first one do not read it, so its derivative starts from there.
fn staged(start: &JointPositions, th: &DVector<f64>, rots: &Rotations) -> Stages {
    let mut stages = [torso_stage(start, th, rots); LIMB_PARTS.len()];
    for i in 1..LIMB_PARTS.len() {
        stages[i] = stages[i - 1];
        limb_stage(&mut stages[i], i - 1, th, rots);
    }
    stages
}

/// ∂X(θ)/∂θ_k, each joint's derivative in θ's parameter `k` (0 at the joints `k` does not move),
/// by the chain rule through [`pose_with`]'s stages, given the unchanged θ's rotations, their left
/// Jacobians, the poses before each limb stage, the pose they end at, and the joints `k` moves
/// ([`moved_by`], which the polish holds for each free parameter).
///
/// The torso's stage starts it: a unit along its axis for the translation, (J_l e) × R(s − p)
/// for a component of the torso's turn (s the start's joint, p its pelvis, e the component's
/// axis), a unit along its axis for a shift at the joints it carries. A limb's stage, y = x +
/// σ (x_d − x_p) and x′ = x_p + R (y − x_p) at each joint it moves (x_p its proximal joint, x_d
/// its distal), carries the derivatives as dx′ = dx_p + R (dy − dx_p), with
/// dy = dx + σ (dx_d − dx_p) + [k is σ] (x_d − x_p), and adds (J_l e) × (x′ − x_p) for a
/// component of its own turn. A stage that moves none of `k`'s joints changes none of their
/// derivatives and is skipped.
fn tangent(
    start: &JointPositions,
    th: &DVector<f64>,
    (rots, jls): (&Rotations, &Jacobians),
    stages: &Stages,
    end: &JointPositions,
    (k, moved): (usize, u32),
) -> [Vector3<f64>; JOINT_COUNT] {
    let mut d = [Vector3::zeros(); JOINT_COUNT];
    let unit = |axis: usize| Vector3::ith(axis, 1.0);
    match k {
        k if k < 3 => d = [unit(k); JOINT_COUNT],
        k if k < 6 => {
            let axis = jls[0].column(k - 3).into_owned();
            let pelvis = start.get(Joint::Pelvis);
            for j in Joint::ALL {
                d[j.index()] = axis.cross(&(rots[0] * (start.get(j) - pelvis)));
            }
        }
        k if k >= SHIFTS => {
            let carried: &[Joint] = match (k - SHIFTS) / 3 {
                0 => ABOVE_NECK,
                1 => &ARM_L,
                _ => &ARM_R,
            };
            for &j in carried {
                d[j.index()] = unit((k - SHIFTS) % 3);
            }
        }
        _ => {}
    }
    for (i, &part) in LIMB_PARTS
        .iter()
        .enumerate()
        .skip(first_stage(k).unwrap_or(0))
    {
        let moving = crate::estimate::moving_joints(part);
        if bits(moving) & moved == 0 {
            continue;
        }
        let (prox, distal) = part.joints();
        let (dp, dd) = (d[prox.index()], d[distal.index()]);
        let before = &stages[i];
        let after = stages.get(i + 1).unwrap_or(end);
        let group = length_group(part);
        let own_turn = (6 + 3 * i..9 + 3 * i)
            .contains(&k)
            .then(|| jls[1 + i].column(k - 6 - 3 * i));
        for &m in moving {
            let mut dy = d[m.index()];
            if let Some(g) = group {
                dy += (dd - dp) * th[LENGTHS + g];
                if k == LENGTHS + g {
                    dy += before.get(distal) - before.get(prox);
                }
            }
            let mut out = dp + rots[1 + i] * (dy - dp);
            if let Some(axis) = &own_turn {
                out += axis.cross(&(after.get(m) - after.get(prox)));
            }
            d[m.index()] = out;
        }
    }
    d
}

/// One drawn joint's image error over σ for the pose `j`.
fn image_error(
    cam: &Camera,
    j: &JointPositions,
    (joint, q): &(Joint, Vector2<f64>),
    sp: &Spreads,
) -> Vector2<f64> {
    (cam.project(&j.get(*joint)) - q) / sp.pixel
}

/// The drawn joints' image errors over σ, r(θ), for the pose `j` = X(θ).
fn residuals(
    cam: &Camera,
    j: &JointPositions,
    targets: &[(Joint, Vector2<f64>)],
    sp: &Spreads,
) -> DVector<f64> {
    let mut r = DVector::zeros(2 * targets.len());
    for (i, target) in targets.iter().enumerate() {
        let e = image_error(cam, j, target, sp);
        r[2 * i] = e.x;
        r[2 * i + 1] = e.y;
    }
    r
}

/// The prior's precisions, diag(1/σ_k²) (the translation: sideways and along −Z).
fn precisions(sp: &Spreads) -> DVector<f64> {
    DVector::from_fn(DIM, |k, _| {
        let s = match k {
            0 | 1 => sp.lateral,
            2 => sp.depth,
            3..=5 => sp.torso,
            k if k < LENGTHS => sp.limb,
            k if k < SHIFTS => sp.length,
            k if k < SHIFTS + 3 => sp.neck,
            k if k < SHIFTS + 6 => sp.shoulders[0],
            _ => sp.shoulders[1],
        };
        // A spread of 0 holds the parameter (bones keep their lengths).
        1.0 / (s * s).max(1e-18)
    })
}

/// The free parameters as they split the normal matrix: those whose joints lie in more than one
/// limb chain (the translation, the torso's turn, the neck's shift, a length factor: `shared`)
/// and each chain's own (the head's turn; an arm's two parts and its shoulder's shift; a leg's
/// two parts). Two chains' parameters move no drawn joint in common, so the normal matrix's
/// entries between them are 0 and it is block arrowhead: each chain's block couples only to the
/// shared parameters.
struct Blocks {
    shared: Vec<usize>,
    chains: Vec<Vec<usize>>,
    /// Each chain's factor L, W (a row per shared parameter) and z, written over by every solve
    /// (which reads only what it wrote: a chain's first rows and columns).
    scratch: Vec<Solved>,
}

/// A chain's factor L, W and z ([`Blocks::solve`]).
type Solved = (
    [[f64; MAX_CHAIN]; MAX_CHAIN],
    [[f64; MAX_CHAIN]; MAX_SHARED],
    [f64; MAX_CHAIN],
);

impl Blocks {
    /// From each free parameter's joints ([`moved_by`], as bits).
    fn of(moves: &[u32]) -> Blocks {
        use Joint::*;
        let chains = [
            bits(&[Head]),
            bits(&ARM_L),
            bits(&ARM_R),
            bits(&[KneeL, AnkleL]),
            bits(&[KneeR, AnkleR]),
        ];
        let mut blocks = Blocks {
            shared: Vec::new(),
            chains: vec![Vec::new(); chains.len()],
            scratch: Vec::new(),
        };
        for (i, &m) in moves.iter().enumerate() {
            match chains.iter().position(|&c| m & !c == 0) {
                Some(c) => blocks.chains[c].push(i),
                None => blocks.shared.push(i),
            }
        }
        blocks.chains.retain(|c| !c.is_empty());
        blocks.scratch = vec![
            (
                [[0.0; MAX_CHAIN]; MAX_CHAIN],
                [[0.0; MAX_CHAIN]; MAX_SHARED],
                [0.0; MAX_CHAIN]
            );
            blocks.chains.len()
        ];
        blocks
    }

    /// Solves `m` x = `b` for the symmetric positive-definite, block-arrowhead `m` by the Schur
    /// complement on the shared parameters (Golub & Van Loan, *Matrix Computations*, 4th ed.,
    /// §§3.2.11, 4.2): each chain's block D_c = L Lᵀ factored on its own, W = L⁻¹ B_c and
    /// z = L⁻¹ b_c, then S = A − Σ WᵀW solved for the shared parameters and each chain's from
    /// L⁻ᵀ (z − W x_shared); `None` when `m` is not positive-definite (a D_c or S is not). The
    /// same answer as factoring `m` whole, in about a quarter of its multiplications (for the
    /// polish's 33 free parameters) and in small fixed arrays.
    ///
    /// `m`'s diagonal is read damped, m_ii + `lambda` m_ii (Levenberg–Marquardt's), so the
    /// undamped matrix is never copied.
    fn solve(&mut self, m: &DMatrix<f64>, lambda: f64, b: &DVector<f64>) -> Option<DVector<f64>> {
        let at = |p: usize, q: usize| {
            let v = m[(p, q)];
            if p == q {
                v + lambda * v
            } else {
                v
            }
        };
        let shared = &self.shared;
        let g = shared.len();
        let mut s = [[0.0; MAX_SHARED]; MAX_SHARED];
        let mut rhs = [0.0; MAX_SHARED];
        for (i, &p) in shared.iter().enumerate() {
            rhs[i] = b[p];
            for (j, &q) in shared.iter().enumerate() {
                s[i][j] = at(p, q);
            }
        }
        for (c, (l, w, z)) in self.chains.iter().zip(&mut self.scratch) {
            let n = c.len();
            for (i, &p) in c.iter().enumerate() {
                for (j, &q) in c.iter().enumerate().take(i + 1) {
                    l[i][j] = at(p, q);
                }
            }
            if !factor(l, n) {
                return None;
            }
            for (row, &q) in w.iter_mut().zip(shared) {
                for (v, &p) in row.iter_mut().zip(c) {
                    *v = at(p, q);
                }
                forward(l, n, row);
            }
            for (v, &p) in z.iter_mut().zip(c) {
                *v = b[p];
            }
            forward(l, n, z);
            for i in 0..g {
                rhs[i] -= dot(&w[i][..n], &z[..n]);
                for j in 0..=i {
                    s[i][j] -= dot(&w[i][..n], &w[j][..n]);
                }
            }
        }
        if !factor(&mut s, g) {
            return None;
        }
        forward(&s, g, &mut rhs);
        backward(&s, g, &mut rhs);
        let mut out = DVector::zeros(b.len());
        for (k, &i) in shared.iter().enumerate() {
            out[i] = rhs[k];
        }
        for (c, (l, w, z)) in self.chains.iter().zip(&mut self.scratch) {
            let n = c.len();
            for (row, x) in w.iter().zip(&rhs[..g]) {
                for (v, wv) in z[..n].iter_mut().zip(&row[..n]) {
                    *v -= wv * x;
                }
            }
            backward(l, n, z);
            for (k, &i) in c.iter().enumerate() {
                out[i] = z[k];
            }
        }
        out.iter().all(|v| v.is_finite()).then_some(out)
    }
}

/// Most parameters a chain holds ([`Blocks`]: an arm's two parts and its shoulder's shift) and
/// most the chains share (the translation, the torso's turn, the four length factors and the
/// neck's shift).
const MAX_CHAIN: usize = 9;
const MAX_SHARED: usize = 13;

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The Cholesky factor L of the symmetric matrix in the lower triangle of `a`'s first `n` rows
/// and columns, in place there; `false` when it is not positive-definite.
fn factor<const N: usize>(a: &mut [[f64; N]; N], n: usize) -> bool {
    for j in 0..n {
        let d = a[j][j] - dot(&a[j][..j], &a[j][..j]);
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        a[j][j] = d;
        for i in j + 1..n {
            let (above, below) = a.split_at_mut(i);
            below[0][j] = (below[0][j] - dot(&below[0][..j], &above[j][..j])) / d;
        }
    }
    true
}

/// v ← L⁻¹ v for the factor in `l`'s first `n` rows ([`factor`]).
fn forward<const N: usize>(l: &[[f64; N]; N], n: usize, v: &mut [f64]) {
    for i in 0..n {
        v[i] = (v[i] - dot(&l[i][..i], &v[..i])) / l[i][i];
    }
}

/// v ← L⁻ᵀ v for the factor in `l`'s first `n` rows ([`factor`]).
fn backward<const N: usize>(l: &[[f64; N]; N], n: usize, v: &mut [f64]) {
    for i in (0..n).rev() {
        let t: f64 = (i + 1..n).map(|k| l[k][i] * v[k]).sum();
        v[i] = (v[i] - t) / l[i][i];
    }
}

/// The reading that minimises E(θ) from `start` (see the module's doc), or `None` when there is
/// nothing to fit or the solve fails. A parameter whose spread is 0 is held at 0: the solve runs
/// over the free ones only.
pub fn polish(
    cam: &Camera,
    start: &JointPositions,
    targets: &[(Joint, Vector2<f64>)],
    sp: &Spreads,
) -> Option<JointPositions> {
    if targets.is_empty() || !start.is_finite() || sp.pixel <= 0.0 {
        return None;
    }
    let all_prec = precisions(sp);
    let free: Vec<usize> = (0..DIM).filter(|&k| all_prec[k] < 1e17).collect();
    let n = free.len();
    let prec = DVector::from_iterator(n, free.iter().map(|&k| all_prec[k]));
    // θ in full from its free parameters.
    let full = |x: &DVector<f64>| {
        let mut th = DVector::<f64>::zeros(DIM);
        for (i, &k) in free.iter().enumerate() {
            th[k] = x[i];
        }
        th
    };
    let energy =
        |r: &DVector<f64>, x: &DVector<f64>| r.norm_squared() + x.component_mul(x).dot(&prec);
    let mut x = DVector::<f64>::zeros(n);
    let mut th = full(&x);
    let mut rots = rotations(&th);
    let mut now = pose_with(start, &th, &rots);
    let mut r = residuals(cam, &now, targets, sp);
    let mut e = energy(&r, &x);
    let mut lambda = 1e-3;
    let mut jac = DMatrix::<f64>::zeros(r.len(), n);
    // A drawn joint a parameter cannot move has a zero derivative: its rows stay 0.
    let moves: Vec<u32> = free.iter().map(|&k| moved_by(k)).collect();
    let mut blocks = Blocks::of(&moves);
    for _ in 0..sp.iterations {
        let stages = staged(start, &th, &rots);
        let jls = left_jacobians(&th);
        let gradients: Vec<[Vector3<f64>; 2]> = targets
            .iter()
            .map(|(j, _)| cam.project_gradients(&now.get(*j)).map(|g| g / sp.pixel))
            .collect();
        for (i, &k) in free.iter().enumerate() {
            let d = tangent(start, &th, (&rots, &jls), &stages, &now, (k, moves[i]));
            for (row, ((joint, _), [gu, gv])) in targets.iter().zip(&gradients).enumerate() {
                if moves[i] & (1 << joint.index()) == 0 {
                    continue;
                }
                let dj = &d[joint.index()];
                jac[(2 * row, i)] = gu.dot(dj);
                jac[(2 * row + 1, i)] = gv.dot(dj);
            }
        }
        // Normal equations of the image rows plus the prior's (diagonal) rows.
        let mut a = jac.transpose() * &jac;
        let mut g = jac.transpose() * &r;
        for i in 0..n {
            a[(i, i)] += prec[i];
            g[i] += prec[i] * x[i];
        }
        let mut improved = false;
        let downhill = -g;
        for _ in 0..4 {
            let Some(delta) = blocks.solve(&a, lambda, &downhill) else {
                lambda *= 4.0;
                continue;
            };
            let x2 = &x + delta;
            let t2 = full(&x2);
            let rots2 = rotations(&t2);
            let pose2 = pose_with(start, &t2, &rots2);
            let r2 = residuals(cam, &pose2, targets, sp);
            let e2 = energy(&r2, &x2);
            if e2.is_finite() && e2 < e {
                let gain = e - e2;
                x = x2;
                th = t2;
                rots = rots2;
                now = pose2;
                r = r2;
                e = e2;
                lambda = (lambda / 3.0).max(1e-9);
                improved = gain > 1e-6 * e.max(1.0);
                break;
            }
            lambda *= 4.0;
        }
        if !improved {
            break;
        }
    }
    now.is_finite().then_some(now)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic;

    #[test]
    fn a_parameter_moves_only_the_joints_it_is_said_to_move() {
        // Known answer: from a pose turned and stretched a little everywhere, each parameter
        // nudged on its own; every joint that moves is among the joints `moved_by` names (the
        // Jacobian's rows left at 0 are truly 0), and a forearm's turn moves its wrist alone.
        let start = crate::synthetic::poses(1, 5)[0];
        let th = DVector::from_fn(DIM, |k, _| 0.01 * ((k * 7 % 11) as f64 - 5.0));
        let base = pose(&start, &th);
        for k in 0..DIM {
            let mut t = th.clone();
            t[k] += 1e-3;
            let moved = pose(&start, &t);
            for j in Joint::ALL {
                if (moved.get(j) - base.get(j)).norm() > 1e-12 {
                    assert!(
                        moved_by(k) & (1 << j.index()) != 0,
                        "parameter {k} moves {j:?}"
                    );
                }
            }
        }
        let forearm = LIMB_PARTS
            .iter()
            .position(|&p| p == Part::ForearmL)
            .unwrap();
        assert_eq!(moved_by(6 + 3 * forearm), 1 << Joint::WristL.index());
    }

    #[test]
    fn each_parameter_s_derivative_is_the_kinematics_central_difference() {
        // Known answer: central differences of the forward kinematics run in full. From a pose
        // turned (up to 0.12 rad a rotation, where the left Jacobian is far from I), stretched
        // and shifted everywhere, each parameter's derivative at every joint matches them to
        // 1e-7 m a unit, and is exactly 0 at the joints it does not move.
        let start = crate::synthetic::poses(1, 11)[0];
        let th = DVector::from_fn(DIM, |k, _| 0.02 * ((k * 5 % 13) as f64 - 6.0));
        let rots = rotations(&th);
        let jls = left_jacobians(&th);
        let stages = staged(&start, &th, &rots);
        let end = pose_with(&start, &th, &rots);
        let h = 1e-6;
        for k in 0..DIM {
            let d = tangent(&start, &th, (&rots, &jls), &stages, &end, (k, moved_by(k)));
            let (mut up, mut down) = (th.clone(), th.clone());
            up[k] += h;
            down[k] -= h;
            let (up, down) = (pose(&start, &up), pose(&start, &down));
            let mut moved = 0;
            for j in Joint::ALL {
                let want = (up.get(j) - down.get(j)) / (2.0 * h);
                let got = d[j.index()];
                assert!(
                    (got - want).norm() < 1e-7,
                    "parameter {k}, {j:?}: {got:?} against {want:?}"
                );
                if moved_by(k) & (1 << j.index()) == 0 {
                    assert_eq!(got, Vector3::zeros(), "parameter {k} moves {j:?}");
                } else if got.norm() > 1e-3 {
                    moved += 1;
                }
            }
            assert!(moved > 0, "parameter {k} moves nothing");
        }
        let forearm = LIMB_PARTS.iter().position(|&p| p == Part::ForearmL);
        assert_eq!(first_stage(6 + 3 * forearm.unwrap()), forearm);
        assert_eq!(first_stage(0), None);
    }

    #[test]
    fn the_left_jacobian_is_the_rotation_s_derivative_near_and_far_from_0() {
        // Known answer: ∂(exp(ω) v)/∂ω by central differences, at a turn of 1e-5 rad (the
        // series), 0.8 rad and 2.5 rad.
        let v = Vector3::new(0.3, -0.5, 0.7);
        for w in [
            Vector3::new(1e-5, -2e-6, 4e-6),
            Vector3::new(0.5, -0.2, 0.6),
            Vector3::new(-1.4, 1.9, 0.6),
        ] {
            let got = -(Rotation3::new(w) * v).cross_matrix() * left_jacobian(&w);
            let h = 1e-6;
            for axis in 0..3 {
                let e = Vector3::ith(axis, h);
                let want = (Rotation3::new(w + e) * v - Rotation3::new(w - e) * v) / (2.0 * h);
                let off = (got.column(axis) - want).norm();
                assert!(off < 1e-8, "{w:?}, axis {axis}: {off}");
            }
        }
    }

    #[test]
    fn the_block_solve_gives_the_whole_factor_s_answer_and_fails_where_it_fails() {
        // Known answer: nalgebra's Cholesky of the whole matrix. Every parameter free, every
        // joint drawn, a Jacobian with made-up entries wherever a parameter moves the joint (0
        // elsewhere, as the polish's): the normal matrix is 0 between two chains' parameters,
        // and the block solve matches the whole factor's to 1e-9, undamped and with its
        // diagonal damped.
        let moves: Vec<u32> = (0..DIM).map(moved_by).collect();
        let mut blocks = Blocks::of(&moves);
        let sizes: Vec<usize> = blocks.chains.iter().map(Vec::len).collect();
        assert_eq!(
            sizes,
            [3, 9, 9, 6, 6],
            "head, arms with their shoulders' shifts, legs"
        );
        assert_eq!(blocks.shared.len(), 13, "translation, torso, lengths, neck");
        let rows = 2 * Joint::ALL.len();
        let jac = DMatrix::from_fn(rows, DIM, |r, k| {
            let moved = moves[k] & (1 << Joint::ALL[r / 2].index()) != 0;
            if moved {
                ((r * 37 + k * 11) % 17) as f64 / 5.0 - 1.6
            } else {
                0.0
            }
        });
        let mut m = jac.transpose() * &jac;
        for i in 0..DIM {
            m[(i, i)] += 0.5 + (i % 3) as f64;
        }
        for (a, ca) in blocks.chains.iter().enumerate() {
            for cb in &blocks.chains[a + 1..] {
                for (&i, &j) in ca.iter().flat_map(|i| cb.iter().map(move |j| (i, j))) {
                    assert_eq!(m[(i, j)], 0.0, "chains couple at {i}, {j}");
                }
            }
        }
        let b = DVector::from_fn(DIM, |i, _| (i as f64 * 0.7).sin());
        let whole = m.clone().cholesky().expect("positive-definite").solve(&b);
        let split = blocks.solve(&m, 0.0, &b).expect("positive-definite");
        let off = (&whole - &split).amax();
        assert!(off < 1e-9 * whole.amax(), "{off}");
        // Damped: the diagonal read as m_ii (1 + λ), as if the damped matrix were factored.
        let mut damped = m.clone();
        for i in 0..DIM {
            damped[(i, i)] *= 1.7;
        }
        let whole = damped.cholesky().expect("positive-definite").solve(&b);
        let split = blocks.solve(&m, 0.7, &b).expect("positive-definite");
        let off = (&whole - &split).amax();
        assert!(off < 1e-9 * whole.amax(), "damped: {off}");
        assert!((&whole - blocks.solve(&m, 0.0, &b).unwrap()).amax() > 1e-3);
        // Not positive-definite in one chain's block, or only in the shared one: no answer.
        let forearm = 6 + 3 * LIMB_PARTS
            .iter()
            .position(|&p| p == Part::ForearmL)
            .unwrap();
        for k in [forearm, 0] {
            let mut bad = m.clone();
            bad[(k, k)] = -1.0;
            assert!(bad.clone().cholesky().is_none());
            assert!(blocks.solve(&bad, 0.0, &b).is_none(), "parameter {k}");
        }
    }

    #[test]
    fn the_necks_shift_carries_the_neck_head_and_arms() {
        use Joint::*;
        let want = [
            Neck, Head, ShoulderL, ElbowL, WristL, ShoulderR, ElbowR, WristR,
        ];
        assert_eq!(ABOVE_NECK, &want[..]);
    }

    fn spreads() -> Spreads {
        Spreads {
            pixel: 0.5,
            torso: 0.3,
            limb: 0.5,
            length: 0.08,
            neck: 0.0,
            shoulders: [0.0; 2],
            lateral: 0.2,
            depth: 0.5,
            iterations: 20,
        }
    }

    fn in_view(p: &JointPositions) -> JointPositions {
        JointPositions(p.0.map(|x| x + Vector3::new(0.1, 0.0, -4.5)))
    }

    #[test]
    fn with_no_change_needed_the_reading_stays() {
        let cam = Camera::new(800.0, 600.0, 40.0);
        let truth = in_view(&synthetic::poses(1, 5)[0]);
        let targets: Vec<_> = Joint::ALL
            .iter()
            .map(|&j| (j, cam.project(&truth.get(j))))
            .collect();
        let out = polish(&cam, &truth, &targets, &spreads()).expect("polished");
        assert!(
            out.mean_distance(&truth) < 1e-6,
            "{}",
            out.mean_distance(&truth)
        );
    }

    #[test]
    fn a_bent_elbow_and_a_turned_torso_are_recovered_from_the_drawn_joints_with_rigid_bones() {
        // The drawing is of the reading with its torso turned 0.15 rad, shifted 5 cm and its left
        // elbow bent 0.4 rad more; the reading misfits it by many pixels. With the bone lengths
        // held (σ = 0), the polish redraws it and finds those joints.
        let cam = Camera::new(800.0, 600.0, 40.0);
        let start = in_view(&synthetic::poses(1, 7)[0]);
        let mut th = DVector::zeros(DIM);
        th[0] = 0.05;
        th[4] = 0.15;
        let fl = 6 + 3 * LIMB_PARTS
            .iter()
            .position(|&p| p == Part::ForearmL)
            .expect("a limb part");
        th[fl] = 0.4;
        let truth = pose(&start, &th);
        let targets: Vec<_> = Joint::ALL
            .iter()
            .map(|&j| (j, cam.project(&truth.get(j))))
            .collect();
        let px = |p: &JointPositions| {
            targets
                .iter()
                .map(|(j, q)| (cam.project(&p.get(*j)) - q).norm())
                .fold(0.0, f64::max)
        };
        assert!(px(&start) > 10.0, "the start already fits: {}", px(&start));
        let rigid = Spreads {
            length: 0.0,
            ..spreads()
        };
        let out = polish(&cam, &start, &targets, &rigid).expect("polished");
        assert!(px(&out) < 0.5, "worst joint still {} px off", px(&out));
        for j in Joint::ALL {
            let Some(parent) = j.parent() else { continue };
            let len = |p: &JointPositions| (p.get(j) - p.get(parent)).norm();
            assert!(
                (len(&out) - len(&start)).abs() < 1e-9,
                "{j:?} changed length"
            );
        }
        assert!(
            (out.get(Joint::WristL) - truth.get(Joint::WristL)).norm() < 0.02,
            "{:?} vs {:?}",
            out.get(Joint::WristL),
            truth.get(Joint::WristL)
        );
        assert!(
            out.mean_distance(&truth) < 0.01,
            "{}",
            out.mean_distance(&truth)
        );
    }

    #[test]
    fn without_drawn_joints_there_is_nothing_to_polish() {
        let cam = Camera::new(800.0, 600.0, 40.0);
        let start = in_view(&synthetic::poses(1, 7)[0]);
        assert!(polish(&cam, &start, &[], &spreads()).is_none());
    }
}
