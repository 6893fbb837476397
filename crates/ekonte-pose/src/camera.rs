//! The pinhole camera of a sketch: image size and vertical field of view.
//!
//! Camera space is right-handed, metres, Y up, and the camera looks down its −Z (as three.js does);
//! image space is pixels, origin top-left, x right, y down. The focal length in pixels is
//! f = (H / 2) / tan(fov_y / 2), the principal point the image centre. A drawn segment Q′ = (q₁′, q₂′)
//! and the camera centre span a plane with unit normal n = q₁′ × q₂′ / |q₁′ × q₂′| (JP4812063), where
//! q′ is the image point as a ray in camera space.

use nalgebra::{Vector2, Vector3};

/// The default vertical field of view of a sketch, in degrees.
pub const DEFAULT_FOV_Y_DEG: f64 = 40.0;

/// A pinhole camera at the origin of camera space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub width: f64,
    pub height: f64,
    /// Focal length in pixels.
    pub focal_px: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Camera {
    /// A camera for an image of `width` × `height` pixels with a vertical field of view in degrees.
    /// The caller has validated the inputs (positive, finite, 0 < fov < 180).
    pub fn new(width: f64, height: f64, fov_y_deg: f64) -> Self {
        let half = (fov_y_deg.to_radians() / 2.0).tan();
        Camera {
            width,
            height,
            focal_px: height / 2.0 / half,
            cx: width / 2.0,
            cy: height / 2.0,
        }
    }

    /// The image point of a camera-space point. Points at or behind the camera are pushed just in
    /// front of it, so the result is always finite.
    pub fn project(&self, p: &Vector3<f64>) -> Vector2<f64> {
        let depth = (-p.z).max(1e-6);
        Vector2::new(
            self.cx + self.focal_px * p.x / depth,
            self.cy - self.focal_px * p.y / depth,
        )
    }

    /// The gradients of [`Camera::project`]'s u and v in the camera-space point: the pinhole's
    /// u = c_x + f x / d and v = c_y − f y / d at depth d = −z, so ∇u = (f/d, 0, f x/d²) and
    /// ∇v = (0, −f/d, −f y/d²). Where `project` pushes a point to just in front of the camera,
    /// its depth is held there and moves nothing.
    pub fn project_gradients(&self, p: &Vector3<f64>) -> [Vector3<f64>; 2] {
        let d = -p.z;
        if d < 1e-6 {
            let f = self.focal_px / 1e-6;
            return [Vector3::new(f, 0.0, 0.0), Vector3::new(0.0, -f, 0.0)];
        }
        let f = self.focal_px / d;
        [
            Vector3::new(f, 0.0, f * p.x / d),
            Vector3::new(0.0, -f, -f * p.y / d),
        ]
    }

    /// The unit ray from the camera centre through an image point.
    pub fn ray(&self, q: &Vector2<f64>) -> Vector3<f64> {
        Vector3::new(
            (q.x - self.cx) / self.focal_px,
            -(q.y - self.cy) / self.focal_px,
            -1.0,
        )
        .normalize()
    }

    /// The point on the ray through `q` at depth `depth` (distance along −Z).
    pub fn back_project(&self, q: &Vector2<f64>, depth: f64) -> Vector3<f64> {
        Vector3::new(
            (q.x - self.cx) / self.focal_px * depth,
            -(q.y - self.cy) / self.focal_px * depth,
            -depth,
        )
    }

    /// Unit normal of the plane through the camera centre and the image segment (q1, q2), or `None`
    /// when the segment is too short to define a plane.
    pub fn plane_normal(&self, q1: &Vector2<f64>, q2: &Vector2<f64>) -> Option<Vector3<f64>> {
        let n = self.ray(q1).cross(&self.ray(q2));
        let len = n.norm();
        (len > 1e-9).then(|| n / len)
    }

    /// Metres per pixel at a given depth (for converting pixel noise to point-to-plane distances).
    pub fn metres_per_px(&self, depth: f64) -> f64 {
        depth.abs() / self.focal_px
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn focal_length_from_fov() {
        let cam = Camera::new(800.0, 600.0, 90.0);
        assert!((cam.focal_px - 300.0).abs() < 1e-9);
        let cam = Camera::new(640.0, 480.0, 40.0);
        assert!((cam.focal_px - 240.0 / 20f64.to_radians().tan()).abs() < 1e-9);
    }

    #[test]
    fn projection_conventions() {
        let cam = Camera::new(800.0, 600.0, 90.0);
        // On the optical axis: the image centre.
        let c = cam.project(&Vector3::new(0.0, 0.0, -5.0));
        assert!((c - Vector2::new(400.0, 300.0)).norm() < 1e-12);
        // Up in space is up in the image (smaller y), right is right.
        let p = cam.project(&Vector3::new(1.0, 1.0, -2.0));
        assert!((p - Vector2::new(550.0, 150.0)).norm() < 1e-9, "{p:?}");
        // Back-projection inverts projection.
        let q = Vector2::new(123.0, 456.0);
        let x = cam.back_project(&q, 3.5);
        assert!((cam.project(&x) - q).norm() < 1e-9);
        assert!((cam.ray(&q) - x.normalize()).norm() < 1e-12);
    }

    #[test]
    fn the_projection_s_gradients_are_its_central_differences() {
        // Known answer: central differences of `project` itself, at points off the axis, near
        // and far; behind the camera the depth is held, so only x and y move the image.
        let cam = Camera::new(800.0, 600.0, 40.0);
        let h = 1e-6;
        for p in [
            Vector3::new(0.4, -0.7, -3.0),
            Vector3::new(-1.2, 0.9, -7.5),
            Vector3::new(0.3, 0.2, 0.5),
        ] {
            let g = cam.project_gradients(&p);
            for axis in 0..3 {
                let mut e = Vector3::zeros();
                e[axis] = h;
                let d = (cam.project(&(p + e)) - cam.project(&(p - e))) / (2.0 * h);
                for (row, want) in [(0, d.x), (1, d.y)] {
                    let got = g[row][axis];
                    assert!(
                        (got - want).abs() <= 1e-6 * want.abs().max(1.0),
                        "{p:?}, row {row}, axis {axis}: {got} against {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn plane_normal_is_perpendicular_to_both_rays_and_contains_the_3d_segment() {
        let cam = Camera::new(800.0, 600.0, 40.0);
        let a = Vector3::new(-0.3, 0.4, -4.0);
        let b = Vector3::new(0.5, -0.2, -6.0);
        let n = cam
            .plane_normal(&cam.project(&a), &cam.project(&b))
            .expect("a long segment");
        assert!((n.norm() - 1.0).abs() < 1e-12);
        assert!(n.dot(&a).abs() < 1e-9 && n.dot(&b).abs() < 1e-9);
        // Any point on the 3D segment lies in the plane too.
        assert!(n.dot(&(0.3 * a + 0.7 * b)).abs() < 1e-9);
        let q = Vector2::new(10.0, 10.0);
        assert!(cam.plane_normal(&q, &q).is_none());
    }
}
