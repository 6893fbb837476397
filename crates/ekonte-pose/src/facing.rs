//! Which way a figure faces, from whether its limbs can reach their drawn joints under
//! perspective.
//!
//! A pose and its mirror seen from the other side (depths reflected about the pelvis, left and
//! right swapped) draw alike under orthographic projection, and the ranking's prior terms cannot
//! tell them apart (the mirror is a valid mirror-image body). Under a pinhole camera they do not
//! draw alike: the parts nearer the camera are drawn larger. A limb drawn at nearly its full
//! length from the near shoulder (or hip) cannot be drawn that long from the far one with the same
//! bone: read facing the other way, that shoulder is the far one, and the bone falls short of its
//! drawn end.
//!
//! The same holds within a pair: seen from the side, the leg toward the camera hangs from the
//! nearer hip, and a reading with the other leg toward the camera hangs it from the farther one.
//!
//! For a body B (a reading, camera space) and the joints q it reads in the drawing, the test
//! computes:
//!
//! 1. the rigid torso (pelvis, shoulders and hips, in the body's own shape) fitted to the drawn
//!    torso joints by Levenberg–Marquardt over its rotation about its centroid and its translation,
//!    minimising Σ‖π(R(sₖ − c) + c + t) − qₖ‖² (π the pinhole projection; Nocedal & Wright,
//!    *Numerical Optimization*, 2nd ed., §10.3), each step a turn applied after the current one,
//!    with the pinhole's derivatives in closed form;
//! 2. each shoulder or hip P is put on its drawn point's ray at the fitted torso's depth for it
//!    (the drawn point is exact where the torso's shape, a library pose's, is not; the facing acts
//!    through which of them is nearer); from P the drawn elbow or knee is reached along its
//!    viewing ray r with the body's bone length l: the ray passes at h = ‖P − (P·r) r‖ from P, so
//!    the bone falls short by e = max(0, h − l) (it meets the ray at P·r ± √(l² − h²) when it
//!    reaches); the wrist or ankle likewise from the elbow's or knee's reachable point that falls
//!    short least;
//! 3. the shortfall S = Σ (e · f / z_P)² in squared pixels (f the focal length, z_P the depth of
//!    the limb's shoulder or hip).
//!
//! Under weak perspective a body and its mirror fall short alike. The estimator adds S / σ² to
//! the cost of every reading of a clean drawing, each with its own body, torso and naming of the
//! drawn joints ([`crate::EstimatorConfig::reach_sigma`]).

use crate::camera::Camera;
use ekonte_motion::{Joint, JointPositions, Part, JOINT_COUNT};
use nalgebra::{Matrix6, Rotation3, Vector2, Vector3, Vector6};

/// The rigid torso's joints fitted to the drawing: the pelvis, shoulders and hips. (The neck is
/// left out: where the head line runs on from the torso line, a parse puts the drawn neck at the
/// shoulders' level, a few pixels off.)
pub const TORSO: [Joint; 5] = [
    Joint::Pelvis,
    Joint::ShoulderL,
    Joint::ShoulderR,
    Joint::HipL,
    Joint::HipR,
];

/// Each limb chain: shoulder or hip, elbow or knee, wrist or ankle.
const CHAINS: [(Joint, Joint, Joint); 4] = [
    (Joint::ShoulderL, Joint::ElbowL, Joint::WristL),
    (Joint::ShoulderR, Joint::ElbowR, Joint::WristR),
    (Joint::HipL, Joint::KneeL, Joint::AnkleL),
    (Joint::HipR, Joint::KneeR, Joint::AnkleR),
];

/// Drawn image points by joint (`None`: not drawn).
pub type Drawn = [Option<Vector2<f64>>; JOINT_COUNT];

/// The body's torso, turned and shifted rigidly to fit the drawn torso joints (all five must be
/// drawn); its joints in [`TORSO`] order, and the RMS reprojection error in pixels.
pub fn fit_torso(
    cam: &Camera,
    body: &JointPositions,
    drawn: &Drawn,
) -> Option<([Vector3<f64>; 5], f64)> {
    let shape = TORSO.map(|j| body.get(j));
    let q: Vec<Vector2<f64>> = TORSO
        .iter()
        .map(|j| drawn[j.index()])
        .collect::<Option<_>>()?;
    let c = shape.iter().sum::<Vector3<f64>>() / shape.len() as f64;
    let arms = shape.map(|s| s - c);
    // The torso turned by `r` about its centroid and shifted by `t`: its joints, each one's
    // arm from the centroid as turned, and the residuals of their images.
    let placed = |r: &Rotation3<f64>, t: &Vector3<f64>| {
        let a = arms.map(|s| r * s);
        let p = a.map(|a| c + a + t);
        let mut res = [0.0; 10];
        for k in 0..5 {
            let d = cam.project(&p[k]) - q[k];
            res[2 * k] = d.x;
            res[2 * k + 1] = d.y;
        }
        (a, p, res)
    };
    let energy = |r: &[f64; 10]| r.iter().map(|x| x * x).sum::<f64>();
    let mut rot = Rotation3::identity();
    let mut t = Vector3::zeros();
    let (mut a0, mut p0, mut r0) = placed(&rot, &t);
    let mut e0 = energy(&r0);
    let mut lambda = 1e-3;
    for _ in 0..60 {
        let jac = torso_jacobian(cam, &p0, &a0);
        let mut jtj = Matrix6::<f64>::zeros();
        let mut g = Vector6::<f64>::zeros();
        for k in 0..10 {
            for a in 0..6 {
                g[a] += jac[k][a] * r0[k];
                for b in 0..6 {
                    jtj[(a, b)] += jac[k][a] * jac[k][b];
                }
            }
        }
        let mut damped = jtj;
        for i in 0..6 {
            damped[(i, i)] += lambda * jtj[(i, i)].max(1e-12);
        }
        let Some(step) = damped.lu().solve(&(-g)) else {
            break;
        };
        let rot2 = Rotation3::new(Vector3::new(step[0], step[1], step[2])) * rot;
        let t2 = t + Vector3::new(step[3], step[4], step[5]);
        let (a1, p1, r1) = placed(&rot2, &t2);
        let e1 = energy(&r1);
        if e1 < e0 {
            let gain = e0 - e1;
            (rot, t, a0, p0, r0, e0) = (rot2, t2, a1, p1, r1, e1);
            lambda *= 0.3;
            // Converged: another step would move the fit by less than a billionth of its error
            // (or of a pixel²). Quadratic near the minimum, so this costs a step or two.
            if gain < 1e-9 * (1.0 + e0) {
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e12 {
                break;
            }
        }
    }
    p0.iter()
        .all(|x| x.iter().all(|v| v.is_finite()))
        .then(|| (p0, (e0 / 5.0).sqrt()))
}

/// The Jacobian of the torso's image residuals (u, v per joint, [`TORSO`] order) in a turn ω
/// applied after the current one and in a shift, at joints `p` whose arms from the centroid are
/// `a`: p = c + exp(ω) a + t, so ∂p/∂ω = −[a]×, and the pinhole's gradients
/// ([`Camera::project_gradients`]) by the chain rule. A joint at or behind the camera has rows
/// of 0.
fn torso_jacobian(cam: &Camera, p: &[Vector3<f64>; 5], a: &[Vector3<f64>; 5]) -> [[f64; 6]; 10] {
    let mut jac = [[0.0; 6]; 10];
    for k in 0..5 {
        let d = -p[k].z;
        if d <= 1e-6 {
            continue;
        }
        let [du, dv] = cam.project_gradients(&p[k]);
        for (row, dp) in [(2 * k, du), (2 * k + 1, dv)] {
            // ∂/∂ω of dp · (ω × a) = (a × dp) · ω.
            let w = a[k].cross(&dp);
            jac[row] = [w.x, w.y, w.z, dp.x, dp.y, dp.z];
        }
    }
    jac
}

/// The squared pixels by which the body's limbs, hung from its fitted torso at its bone lengths,
/// fall short of their drawn elbows, knees, wrists and ankles (module doc, steps 1–3). `None`
/// when the torso's five joints are not all drawn.
pub fn shortfall(cam: &Camera, body: &JointPositions, drawn: &Drawn) -> Option<f64> {
    let (torso, _) = fit_torso(cam, body, drawn)?;
    let mut total = 0.0;
    for (k, (root, mid, end)) in CHAINS.into_iter().enumerate() {
        let depth = -torso[1 + k].z;
        if depth <= 1e-6 {
            continue;
        }
        // The shoulder or hip where it is drawn, at its fitted depth: the facing acts through
        // which of them is nearer, and the drawn point is exact where the torso's shape is not.
        let p = drawn[root.index()].map_or(torso[1 + k], |q| cam.back_project(&q, depth));
        let px = cam.focal_px / depth;
        let Some(q1) = drawn[mid.index()] else {
            continue;
        };
        let l1 = (body.get(mid) - body.get(root)).norm();
        let r1 = cam.ray(&q1);
        let s0 = p.dot(&r1);
        let h1 = (p - r1 * s0).norm();
        total += ((h1 - l1).max(0.0) * px).powi(2);
        let Some(q2) = drawn[end.index()] else {
            continue;
        };
        let l2 = (body.get(end) - body.get(mid)).norm();
        let r2 = cam.ray(&q2);
        let reach = |m: Vector3<f64>| ((m - r2 * m.dot(&r2)).norm() - l2).max(0.0);
        let e2 = if h1 < l1 {
            let w = (l1 * l1 - h1 * h1).sqrt();
            reach(r1 * (s0 - w)).min(reach(r1 * (s0 + w)))
        } else {
            reach(r1 * s0)
        };
        total += (e2 * px).powi(2);
    }
    total.is_finite().then_some(total)
}

/// The body's mirror redrawn as closely as its bones allow, and what it still misses the body's
/// image by: the reading a drawing of the body cannot tell from it except by perspective. The
/// body is reflected in the plane through its pelvis perpendicular to the pelvis's viewing ray,
/// left and right swapped (so each joint starts on its mirror joint's image, not only under
/// orthographic projection as in [`mirrored`]), and then polished ([`crate::polish`]) onto those
/// images with its bones at their lengths and every part, its turn and its place free. `counts`
/// says how many drawn points each joint's image has (a joint two strokes end at is drawn
/// twice; 0: not drawn); the miss is the squared pixels summed over them. `None` when nothing is
/// drawn or the solve fails.
pub fn redrawn_mirror(
    cam: &Camera,
    body: &JointPositions,
    counts: &[usize; JOINT_COUNT],
) -> Option<(JointPositions, f64)> {
    let start = ray_reflected(body)?;
    let targets: Vec<(Joint, Vector2<f64>)> = Joint::ALL
        .iter()
        .flat_map(|&k| {
            std::iter::repeat_n((k, cam.project(&body.get(k.mirror()))), counts[k.index()])
        })
        .collect();
    // Free within any reach: the spreads only keep the solve well posed.
    let free = crate::polish::Spreads {
        pixel: 1.0,
        torso: 10.0,
        limb: 10.0,
        length: 0.0,
        neck: 0.0,
        shoulders: [0.0, 0.0],
        lateral: 10.0,
        depth: 10.0,
        iterations: 60,
    };
    let mirror = crate::polish::polish(cam, &start, &targets, &free)?;
    let miss = targets
        .iter()
        .map(|(k, q)| (cam.project(&mirror.get(*k)) - q).norm_squared())
        .sum();
    Some((mirror, miss))
}

/// The body reflected in the plane through its pelvis perpendicular to the pelvis's viewing ray,
/// left and right swapped: each joint lands near its mirror joint's image under perspective too
/// (`None` for a pelvis at the camera).
pub fn ray_reflected(body: &JointPositions) -> Option<JointPositions> {
    let c = body.get(Joint::Pelvis);
    let d = c.try_normalize(1e-9)?;
    let mut out = JointPositions::zeros();
    for k in Joint::ALL {
        let q = body.get(k.mirror()) - c;
        out.set(k, c + q - d * (2.0 * q.dot(&d)));
    }
    Some(out)
}

/// The body's mirror seen from the other side: depths reflected about the pelvis, left and right
/// swapped (it draws as the body does under orthographic projection).
pub fn mirrored(j: &JointPositions) -> JointPositions {
    let z0 = j.get(Joint::Pelvis).z;
    let mut out = JointPositions::zeros();
    for k in Joint::ALL {
        let p = j.get(k.mirror());
        out.set(k, Vector3::new(p.x, p.y, 2.0 * z0 - p.z));
    }
    out
}

/// Whether two readings face within 90° of each other (their facing yaws about the vertical,
/// [`crate::prior::facing_yaw`]): a reading and its mirror seen from behind do not.
pub fn faces_alike(a: &JointPositions, b: &JointPositions) -> bool {
    let d = (crate::prior::facing_yaw(a) - crate::prior::facing_yaw(b))
        .rem_euclid(std::f64::consts::TAU);
    !(std::f64::consts::FRAC_PI_2..=3.0 * std::f64::consts::FRAC_PI_2).contains(&d)
}

/// What a reading pays for the drawing its limbs' directions explain: Σ ln(z² + c²) over the
/// drawn bones `parts` (each part's proximal to distal joint), z the cosine between the bone and
/// the viewing ray through its middle, c the `floor`.
///
/// The prior's terms weigh a bone by its direction, per unit of solid angle (the library's
/// chains and poses). A drawing shows the direction only through the image of the bone's far
/// end, and seen along the ray the directions of a bone are a hemisphere over its disc: a
/// patch dΩ of directions draws a patch |z| dΩ of the disc. So a direction's density becomes
/// the drawing's by dividing by |z|, and −2 ln of that adds ln z² to a reading's cost. A bone
/// drawn nearly along the ray draws a patch as wide as its turn and pays most (ln(1 + c²)); one
/// drawn at nearly its full length lies at the disc's rim, where the drawing is the less
/// sensitive to its depth, and pays least. There the drawing's own precision, not the ideal
/// projection, says how well the depth is known, hence the floor: ln c², not −∞.
///
/// A limb flipped toward or away from the camera keeps its |z| (to within perspective), so the
/// term does not choose between flips. It does choose between a pose and its mirror seen from
/// the other side ([`redrawn_mirror`]): of the two, the one whose limbs are nearer the camera is
/// drawn larger, and draws alike only by holding those limbs more along their rays.
pub fn foreshortening(
    body: &JointPositions,
    parts: impl IntoIterator<Item = Part>,
    floor: f64,
) -> f64 {
    let c2 = floor * floor;
    parts
        .into_iter()
        .filter_map(|part| {
            let (a, b) = part.joints();
            let (pa, pb) = (body.get(a), body.get(b));
            let bone = (pb - pa).try_normalize(1e-9)?;
            let ray = (pa + pb).try_normalize(1e-9)?;
            let z = bone.dot(&ray);
            Some((z * z + c2).ln())
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::estimate::LIMBS;
    use crate::synthetic::flat_body;

    /// The body turned by `yaw` about the vertical and placed `depth` metres in front of the
    /// camera.
    fn placed(p: &JointPositions, yaw: f64, depth: f64) -> JointPositions {
        let r = Rotation3::from_axis_angle(&Vector3::y_axis(), yaw);
        let t = Vector3::new(0.15, -0.1, -depth);
        JointPositions(p.0.map(|x| r * x + t))
    }

    fn drawing(cam: &Camera, p: &JointPositions) -> Drawn {
        std::array::from_fn(|i| Some(cam.project(&p.get(Joint::ALL[i]))))
    }

    fn camera() -> Camera {
        Camera::new(800.0, 600.0, 40.0)
    }

    /// The shortfall of the body as read and of its mirror with the drawing named the other way
    /// round.
    fn evidence(cam: &Camera, body: &JointPositions, drawn: &Drawn) -> Option<(f64, f64)> {
        let swapped: Drawn = std::array::from_fn(|i| drawn[Joint::ALL[i].mirror().index()]);
        Some((
            shortfall(cam, body, drawn)?,
            shortfall(cam, &mirrored(body), &swapped)?,
        ))
    }

    #[test]
    fn the_torso_fit_s_jacobian_is_its_residuals_finite_differences() {
        // Known answer: central differences of the projected joints under a small turn after
        // the current one and a small shift, at a torso turned and placed off the axis.
        let cam = camera();
        let body = placed(&flat_body(), 0.6, 4.0);
        let p = TORSO.map(|j| body.get(j));
        let c = p.iter().sum::<Vector3<f64>>() / 5.0;
        let a = p.map(|x| x - c);
        let jac = torso_jacobian(&cam, &p, &a);
        let h = 1e-6;
        for i in 0..6 {
            let image = |sign: f64| {
                let mut w = Vector3::zeros();
                let mut t = Vector3::zeros();
                if i < 3 {
                    w[i] = sign * h;
                } else {
                    t[i - 3] = sign * h;
                }
                let r = Rotation3::new(w);
                a.map(|a| cam.project(&(c + r * a + t)))
            };
            let (plus, minus) = (image(1.0), image(-1.0));
            for k in 0..5 {
                let d = (plus[k] - minus[k]) / (2.0 * h);
                for (row, want) in [(2 * k, d.x), (2 * k + 1, d.y)] {
                    let got = jac[row][i];
                    assert!(
                        (got - want).abs() < 1e-4 * (1.0 + want.abs()),
                        "row {row}, parameter {i}: {got} against {want}"
                    );
                }
            }
        }
        assert!(jac.iter().flatten().any(|v| v.abs() > 1.0));
    }

    #[test]
    fn the_torso_fit_recovers_a_torso_drawn_through_the_camera() {
        // Known answer: the body's own torso, started 0.1 rad and 20 cm off, is fitted back onto
        // its exact drawing: every joint where it was, no residual.
        let cam = camera();
        let truth = placed(&flat_body(), 0.6, 4.0);
        let drawn = drawing(&cam, &truth);
        let off = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.1);
        let pelvis = truth.get(Joint::Pelvis);
        let start = JointPositions(
            truth
                .0
                .map(|x| pelvis + off * (x - pelvis) + Vector3::new(0.05, 0.0, -0.2)),
        );
        let (fitted, rms) = fit_torso(&cam, &start, &drawn).expect("all five drawn");
        assert!(rms < 1e-4, "rms {rms}");
        for (k, j) in TORSO.iter().enumerate() {
            let d = (fitted[k] - truth.get(*j)).norm();
            assert!(d < 1e-4, "{j}: {d} m off");
        }
        // Without a drawn hip there is nothing to fit.
        let mut partial = drawn;
        partial[Joint::HipL.index()] = None;
        assert!(fit_torso(&cam, &truth, &partial).is_none());
        assert!(shortfall(&cam, &truth, &partial).is_none());
    }

    #[test]
    fn a_turned_figure_reaches_its_drawing_facing_its_own_way_and_falls_short_facing_the_other() {
        // Known answer: a figure turned 30° from the camera, limbs at full length in its frontal
        // plane, drawn through a 40° pinhole from 4 m. Read facing its own way every limb
        // reaches its drawn joints exactly (no shortfall); its mirror seen from the other side,
        // which draws alike under orthographic projection (the ranking's chain and joint-limit
        // terms tie on it), hangs the limbs from the far shoulder and hip and falls short by
        // about 10 px² in all (a pixel or two per limb: f·l·Δz / z² with Δz the shoulders' and
        // hips' depth spread). Read from the mirror (the drawing named the other way round) the
        // test picks the figure again.
        let cam = camera();
        let truth = placed(&flat_body(), 0.52, 4.0);
        let drawn = drawing(&cam, &truth);
        let (own, other) = evidence(&cam, &truth, &drawn).expect("drawn torso");
        assert!(own < 1e-6, "own facing falls short by {own} px²");
        assert!(other > 5.0, "the mirror falls short by only {other} px²");
        let mirror = mirrored(&truth);
        let swapped: Drawn = std::array::from_fn(|i| drawn[Joint::ALL[i].mirror().index()]);
        let (m_own, m_other) = evidence(&cam, &mirror, &swapped).expect("drawn torso");
        assert!(
            m_other < 1e-6 && m_own > 5.0,
            "from the mirror: {m_own} px² its way, {m_other} px² the figure's way"
        );
    }

    #[test]
    fn seen_from_the_side_the_leg_toward_the_camera_reaches_only_from_the_nearer_hip() {
        // Known answer: the flat body striding (its left leg 30° forward, its right 30° back, both
        // straight), seen from its left side 4 m away: each leg lies in a plane facing the
        // camera, drawn at its full length, the left one from the hip 0.2 m nearer (3.9 against
        // 4.1 m). Read as drawn, every limb reaches. Read with the legs named the other way round
        // (the drawn left leg's knee and ankle taken for the right leg's), the right hip, the
        // farther one, must reach a leg drawn at the nearer hip's scale, 4.1 / 3.9 = 5 % larger:
        // the 0.45 m thigh falls short by about 2.3 cm, some 4.5 px at f ≈ 824 px (about 18 px²
        // in all with the shin); the near hip reaches the far leg's smaller drawing. Over 10 px²
        // where reading as drawn gives none.
        let cam = camera();
        let mut body = flat_body();
        for (hip, knee, ankle, swing) in [
            (Joint::HipL, Joint::KneeL, Joint::AnkleL, 0.52f64),
            (Joint::HipR, Joint::KneeR, Joint::AnkleR, -0.52),
        ] {
            let h = body.get(hip);
            let dir = Vector3::new(0.0, -swing.cos(), swing.sin());
            body.set(knee, h + dir * 0.45);
            body.set(ankle, h + dir * 0.88);
        }
        // Turned so that its left (+X) faces the camera (+Z toward the camera after the turn).
        let truth = placed(&body, -std::f64::consts::FRAC_PI_2, 4.0);
        let drawn = drawing(&cam, &truth);
        let own = shortfall(&cam, &truth, &drawn).expect("drawn torso");
        assert!(
            own < 1e-6,
            "read as drawn, the legs fall short by {own} px²"
        );
        let mut swapped = drawn;
        swapped.swap(Joint::KneeL.index(), Joint::KneeR.index());
        swapped.swap(Joint::AnkleL.index(), Joint::AnkleR.index());
        let other = shortfall(&cam, &truth, &swapped).expect("drawn torso");
        assert!(
            other > 10.0,
            "the legs named the other way fall short by only {other} px²"
        );
    }

    #[test]
    fn a_turned_figure_s_mirror_redraws_it_to_within_its_perspective_and_no_closer() {
        // Known answer: the figure turned 30°, limbs at full length in its frontal plane, 4 m
        // from a 40° pinhole. Its mirror faces the other way and starts on the mirror joints'
        // images only as nearly as the reflection in the pelvis's ray plane allows; polished, it
        // misses them by a fifth of what it started at (24 px² against 218), and still by over
        // 10 px²: its limbs hang from the farther shoulders and hips and cannot reach full-length
        // drawings (as in the reach test above). Seen from 400 m through a lens 100 times longer
        // (the same image size) it misses by a thousandth of that. A joint drawn twice counts
        // twice; nothing drawn, nothing to fit.
        let near = camera();
        let truth = placed(&flat_body(), 0.52, 4.0);
        let once = [1; JOINT_COUNT];
        let (mirror, miss) = redrawn_mirror(&near, &truth, &once).expect("drawn");
        // Turned θ from the camera, the mirror is turned π − θ: 2.1 rad apart, either way round.
        let turned = (crate::prior::facing_yaw(&mirror) - crate::prior::facing_yaw(&truth))
            .rem_euclid(std::f64::consts::TAU);
        let apart = turned.min(std::f64::consts::TAU - turned);
        assert!(
            (apart - (std::f64::consts::PI - 2.0 * 0.52)).abs() < 0.2,
            "the mirror faces {turned} rad from the figure"
        );
        for k in Joint::ALL {
            let bone =
                |j: &JointPositions| k.parent().map_or(0.0, |p| (j.get(k) - j.get(p)).norm());
            assert!((bone(&mirror) - bone(&truth)).abs() < 1e-9, "{k}'s bone");
        }
        let start = ray_reflected(&truth).expect("pelvis off the camera");
        let reflected_miss: f64 = Joint::ALL
            .iter()
            .map(|&k| {
                (near.project(&start.get(k)) - near.project(&truth.get(k.mirror()))).norm_squared()
            })
            .sum();
        assert!(
            miss > 10.0 && miss < reflected_miss / 5.0,
            "polished {miss} px², reflected {reflected_miss} px²"
        );
        let mut twice = once;
        twice[Joint::Neck.index()] = 2;
        let (_, miss_twice) = redrawn_mirror(&near, &truth, &twice).expect("drawn");
        assert!(miss_twice >= miss - 1e-9, "{miss_twice} against {miss}");
        let far = Camera {
            focal_px: near.focal_px * 100.0,
            ..near
        };
        let distant = placed(&flat_body(), 0.52, 400.0);
        let (_, miss_far) = redrawn_mirror(&far, &distant, &once).expect("drawn");
        assert!(
            miss_far < miss / 1000.0,
            "from 400 m the mirror misses by {miss_far} px², from 4 m by {miss}"
        );
        assert!(redrawn_mirror(&near, &truth, &[0; JOINT_COUNT]).is_none());
    }

    /// A body reaching forward (+Z, the way it faces) with both arms, its knees bent forward.
    fn reaching_body() -> JointPositions {
        let mut j = flat_body();
        for side in [1.0, -1.0] {
            let [s, e, w, h, k, a] = if side > 0.0 {
                use Joint::*;
                [ShoulderL, ElbowL, WristL, HipL, KneeL, AnkleL]
            } else {
                use Joint::*;
                [ShoulderR, ElbowR, WristR, HipR, KneeR, AnkleR]
            };
            let elbow = j.get(s) + Vector3::new(0.05 * side, -0.1, 0.25);
            j.set(e, elbow);
            j.set(w, elbow + Vector3::new(0.02 * side, 0.0, 0.25));
            let knee = j.get(h) + Vector3::new(0.02 * side, -0.38, 0.2);
            j.set(k, knee);
            j.set(a, knee + Vector3::new(0.0, -0.43, -0.05));
        }
        j
    }

    #[test]
    fn a_bone_along_its_ray_pays_the_most_and_one_across_it_the_least() {
        // Known answer: a forearm 25 cm long, 4 m down the optical axis, pays ln(1 + c²) along
        // the axis (z = 1) and ln(z² + c²) across it, z the cosine to the ray through its middle
        // (0.125 m off the axis at 4 m: z = 0.125 / √(0.125² + 4²)); with no bone drawn nothing.
        let mut along = JointPositions::zeros();
        along.set(Joint::ElbowL, Vector3::new(0.0, 0.0, -4.0));
        along.set(Joint::WristL, Vector3::new(0.0, 0.0, -4.25));
        let mut across = along;
        across.set(Joint::WristL, Vector3::new(0.25, 0.0, -4.0));
        let c: f64 = 0.6;
        let forearm = [Part::ForearmL];
        let z = 0.125 / (0.125f64.powi(2) + 16.0).sqrt();
        assert!((foreshortening(&along, forearm, c) - (1.0 + c * c).ln()).abs() < 1e-12);
        assert!((foreshortening(&across, forearm, c) - (z * z + c * c).ln()).abs() < 1e-12);
        assert_eq!(foreshortening(&along, [], c), 0.0);
        // Turned the other way in depth it pays the same.
        let mut back = along;
        back.set(Joint::WristL, Vector3::new(0.0, 0.0, -3.75));
        assert!((foreshortening(&back, forearm, c) - (1.0 + c * c).ln()).abs() < 1e-12);
    }

    #[test]
    fn a_back_view_s_mirror_holds_its_limbs_along_the_rays_and_a_front_view_s_across_them() {
        // Known answer: a figure reaching forward with its knees bent, 4 m from a 40° pinhole.
        // Seen from behind, its limbs reach away from the camera; its mirror (`redrawn_mirror`)
        // faces the camera with those limbs nearer, drawn larger, and draws alike only with them
        // turned more along their rays: it pays more foreshortening than the figure. Seen from
        // the front it is the other way round. From 400 m through a lens 100 times longer (the
        // same image) both draw alike as they are, and what they pay differs by under a
        // fiftieth of the difference at 4 m (when written: 1.10 at 4 m, 0.012 at 400 m).
        let cam = camera();
        let body = reaching_body();
        let c = 0.6;
        let paid = |cam: &Camera, truth: &JointPositions| {
            let (mirror, _) = redrawn_mirror(cam, truth, &[1; JOINT_COUNT]).expect("drawn");
            (
                foreshortening(truth, LIMBS, c),
                foreshortening(&mirror, LIMBS, c),
            )
        };
        let (back, back_mirror) = paid(&cam, &placed(&body, std::f64::consts::PI, 4.0));
        let (front, front_mirror) = paid(&cam, &placed(&body, 0.0, 4.0));
        eprintln!("back {back:.3}, its mirror {back_mirror:.3}; front {front:.3}, its mirror {front_mirror:.3}");
        assert!(
            back_mirror > back + 0.1,
            "back {back}, its mirror {back_mirror}"
        );
        assert!(
            front_mirror < front - 0.1,
            "front {front}, its mirror {front_mirror}"
        );
        let far = Camera {
            focal_px: cam.focal_px * 100.0,
            ..cam
        };
        let (distant, distant_mirror) = paid(&far, &placed(&body, std::f64::consts::PI, 400.0));
        assert!(
            (distant - distant_mirror).abs() < (back_mirror - back) / 50.0,
            "from 400 m: {distant} against its mirror's {distant_mirror}"
        );
    }

    #[test]
    fn under_weak_perspective_both_facings_fall_short_alike() {
        // Known answer: seen from 400 m through a lens 100 times longer (the same image size),
        // the projection is all but orthographic, and the figure and its mirror draw alike: the
        // test says nothing (both shortfalls within a hundredth of a pixel², where at 4 m the
        // mirror's is about 10 px²).
        let near = camera();
        let cam = Camera {
            focal_px: near.focal_px * 100.0,
            ..near
        };
        let truth = placed(&flat_body(), 0.52, 400.0);
        let drawn = drawing(&cam, &truth);
        let (own, other) = evidence(&cam, &truth, &drawn).expect("drawn torso");
        assert!(own < 1e-6 && other < 1e-2, "{own} {other}");
    }
}
