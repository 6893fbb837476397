//! The sketch contract (ARCHITECTURE.md, "JSON shapes"): one figure's free-hand strokes on a panel,
//! and its validation.
//!
//! `{"width": W, "height": H, "camera": {"fov_y_deg": 40, "orientation": [x, y, z, w]?},
//! "strokes": [{"points": [[x, y, …], …], "part": "forearm_l"?}, …]}` — a point may carry more
//! numbers after x and y (pressure, time); they are ignored. The camera's `orientation`, when
//! given, is a panel camera's (a unit quaternion turning camera space into the world, Y up): it
//! says which way is up in the drawing, and a camera looking down on a figure or up at it is read
//! as such. Without it the camera is taken as level. Validation turns the raw JSON into a [`Sketch`] whose every number is finite and whose
//! size is bounded, or into a [`SketchError`] that says what was wrong; estimation never sees
//! unvalidated input.

use crate::camera::{Camera, DEFAULT_FOV_Y_DEG};
use ekonte_motion::Part;
use nalgebra::{Quaternion, Rotation3, UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// At most this many points over all strokes of one figure (a hand-drawn figure has hundreds).
pub const MAX_POINTS: usize = 100_000;
/// At most this many strokes in one figure.
pub const MAX_STROKES: usize = 500;
/// At most this many straight pieces and circles read from one figure's strokes, before pieces
/// that continue one line are merged (the merge compares every pair). A stick figure drawn in
/// wobbly polylines reads as a dozen or two; random scribbles of the largest accepted sketch read
/// as 100,000, and merging those took minutes.
pub const MAX_LINES: usize = 256;
/// The smallest figure (largest side of the strokes' bounding box, pixels) that can be read.
pub const MIN_FIGURE_PX: f64 = 16.0;
/// The largest image side accepted, pixels.
pub const MAX_IMAGE_PX: f64 = 100_000.0;

/// Everything that can be wrong with a sketch.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SketchError {
    #[error("invalid sketch JSON at line {line}, column {column}: {message}")]
    Json {
        line: usize,
        column: usize,
        message: String,
    },
    #[error("image size must be positive and at most {MAX_IMAGE_PX} px, got {width} × {height}")]
    ImageSize { width: f64, height: f64 },
    #[error("camera.fov_y_deg must be between 1 and 170 degrees, got {0}")]
    FieldOfView(f64),
    #[error(
        "camera.orientation must be a unit quaternion [x, y, z, w] of finite numbers, got {0:?}"
    )]
    Orientation([f64; 4]),
    #[error("the sketch has no strokes")]
    NoStrokes,
    #[error("the sketch has {count} strokes; at most {MAX_STROKES} are accepted")]
    TooManyStrokes { count: usize },
    #[error("stroke {stroke} has no points")]
    EmptyStroke { stroke: usize },
    #[error("stroke {stroke}, point {point}: a point needs at least two numbers [x, y]")]
    ShortPoint { stroke: usize, point: usize },
    #[error("stroke {stroke}, point {point}: coordinates must be finite numbers")]
    NonFinite { stroke: usize, point: usize },
    #[error("stroke {stroke}, point {point}: ({}, {}) lies farther out than {limit} px, ten times the image's larger side (a point may lie a little outside the image, not arbitrarily far)", coordinate(*x), coordinate(*y))]
    OutOfImage {
        stroke: usize,
        point: usize,
        x: f64,
        y: f64,
        limit: f64,
    },
    #[error("the sketch has {count} points; at most {MAX_POINTS} are accepted")]
    TooManyPoints { count: usize },
    #[error("stroke {stroke}: unknown part `{name}` (expected one of torso, head, upper_arm_l, forearm_l, upper_arm_r, forearm_r, thigh_l, shin_l, thigh_r, shin_r)")]
    UnknownPart { stroke: usize, name: String },
    #[error("the figure is {extent_px:.1} px across; at least {MIN_FIGURE_PX} px is needed to read it (a single dot or a scribble is not a figure)")]
    TooSmall { extent_px: f64 },
    #[error("the strokes read as {count} straight lines and circles; at most {MAX_LINES} are read (a stick figure is a few dozen: shading, hatching or a scribble cannot be read, so draw each body part as one line)")]
    TooManyLines { count: usize },
    #[error("no body could be read from the strokes: {0}")]
    Unreadable(String),
}

/// A coordinate as an error message gives it: as written, or in exponent form when it is too
/// large to read digit by digit (4e152, not 153 digits).
fn coordinate(v: f64) -> String {
    if v.abs() < 1e12 {
        v.to_string()
    } else {
        format!("{v:e}")
    }
}

impl SketchError {
    fn from_json(err: &serde_json::Error) -> Self {
        // serde_json's message ends with its own " at line L column C"; the variant carries both.
        let text = err.to_string();
        let message = match text.rsplit_once(" at line ") {
            Some((m, _)) => m.to_string(),
            None => text,
        };
        SketchError::Json {
            line: err.line(),
            column: err.column(),
            message,
        }
    }
}

/// The sketch JSON as it arrives, before validation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SketchJson {
    pub width: f64,
    pub height: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraJson>,
    pub strokes: Vec<StrokeJson>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CameraJson {
    #[serde(default = "default_fov")]
    pub fov_y_deg: f64,
    /// How the camera is turned in the world: a unit quaternion `[x, y, z, w]` taking camera space
    /// into world space (Y up), as a panel's camera has it. Only which way is up matters to the
    /// reading; without it the camera is level.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation: Option<[f64; 4]>,
}

fn default_fov() -> f64 {
    DEFAULT_FOV_Y_DEG
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StrokeJson {
    /// A client-chosen id (the browser client names every stroke, so that adds and removes from
    /// several people commute); kept as given, not read by estimation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<String>,
    pub points: Vec<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub part: Option<String>,
}

/// One validated free-hand stroke: image points in drawing order, and the part it was labelled with.
#[derive(Clone, Debug, PartialEq)]
pub struct Stroke {
    pub points: Vec<Vector2<f64>>,
    pub part: Option<Part>,
}

/// A validated sketch of one figure.
#[derive(Clone, Debug, PartialEq)]
pub struct Sketch {
    pub width: f64,
    pub height: f64,
    pub fov_y_deg: f64,
    pub strokes: Vec<Stroke>,
    /// The camera's orientation in the world (camera space into world space, Y up), unit;
    /// `None`: a level camera.
    pub orientation: Option<UnitQuaternion<f64>>,
}

/// The largest turn [`Sketch::levelled`] gives a camera: a camera looking down on a figure from
/// overhead, turned level, would see it at the edge of its view (its rays 90° off the axis).
pub const MAX_LEVELLING_DEG: f64 = 60.0;

/// Bounding box (min, max) of some points; both at the origin when there are none.
pub fn bounds_of(points: impl IntoIterator<Item = Vector2<f64>>) -> (Vector2<f64>, Vector2<f64>) {
    let mut lo = Vector2::repeat(f64::INFINITY);
    let mut hi = Vector2::repeat(f64::NEG_INFINITY);
    for p in points {
        lo = lo.inf(&p);
        hi = hi.sup(&p);
    }
    if lo.x > hi.x {
        return (Vector2::zeros(), Vector2::zeros());
    }
    (lo, hi)
}

impl Sketch {
    /// Parses and validates the contract's JSON. JSON errors carry the line and column.
    pub fn from_json_str(text: &str) -> Result<Sketch, SketchError> {
        let raw: SketchJson = serde_json::from_str(text).map_err(|e| SketchError::from_json(&e))?;
        Sketch::validate(raw)
    }

    /// Validates a sketch that arrived as JSON (for instance through a REST body).
    pub fn validate(raw: SketchJson) -> Result<Sketch, SketchError> {
        let fov = raw
            .camera
            .as_ref()
            .map_or(DEFAULT_FOV_Y_DEG, |c| c.fov_y_deg);
        if raw.strokes.len() > MAX_STROKES {
            return Err(SketchError::TooManyStrokes {
                count: raw.strokes.len(),
            });
        }
        let count: usize = raw.strokes.iter().map(|s| s.points.len()).sum();
        if count > MAX_POINTS {
            return Err(SketchError::TooManyPoints { count });
        }
        let mut strokes = Vec::with_capacity(raw.strokes.len());
        for (si, s) in raw.strokes.into_iter().enumerate() {
            let part = match s.part {
                None => None,
                Some(name) => Some(
                    Part::from_name(&name).ok_or(SketchError::UnknownPart { stroke: si, name })?,
                ),
            };
            let mut points = Vec::with_capacity(s.points.len());
            for (pi, p) in s.points.iter().enumerate() {
                if p.len() < 2 {
                    return Err(SketchError::ShortPoint {
                        stroke: si,
                        point: pi,
                    });
                }
                points.push(Vector2::new(p[0], p[1]));
            }
            strokes.push(Stroke { points, part });
        }
        let sketch = Sketch::new(raw.width, raw.height, fov, strokes)?;
        match raw.camera.and_then(|c| c.orientation) {
            Some(q) => sketch.with_orientation(q),
            None => Ok(sketch),
        }
    }

    /// The sketch drawn by a camera turned as the unit quaternion `[x, y, z, w]` says (camera
    /// space into world space, Y up): which way is up in the drawing.
    pub fn with_orientation(mut self, q: [f64; 4]) -> Result<Sketch, SketchError> {
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !q.iter().all(|v| v.is_finite()) || (norm - 1.0).abs() > 1e-3 {
            return Err(SketchError::Orientation(q));
        }
        self.orientation = Some(unit_quaternion(q));
        Ok(self)
    }

    /// The world's up direction in camera space: +Y for a level camera.
    pub fn up(&self) -> Vector3<f64> {
        self.orientation
            .map_or(Vector3::y(), |q| q.inverse_transform_vector(&Vector3::y()))
    }

    /// The sketch as a level camera at the same place would draw it, and the turn `L` from this
    /// camera's space into that one's (a point p here is L p there): the least turn that brings
    /// the world's up onto the camera's +Y, at most [`MAX_LEVELLING_DEG`]. A camera turned about
    /// its centre sees the same rays, so each drawn point moves as its ray turns (exact for a
    /// pinhole), and a pose read in the level camera's space is this one's once turned back by
    /// L⁻¹. `None` when the camera is level (within 0.1°) or some drawn point's ray would turn to
    /// within 3° of the level camera's image plane.
    pub fn levelled(&self) -> Option<(Sketch, Rotation3<f64>)> {
        let up = self.up();
        let angle = up.angle(&Vector3::y());
        if angle < 0.1f64.to_radians() {
            return None;
        }
        let axis =
            nalgebra::Unit::try_new(up.cross(&Vector3::y()), 1e-12).unwrap_or(Vector3::x_axis());
        let turn = Rotation3::from_axis_angle(&axis, angle.min(MAX_LEVELLING_DEG.to_radians()));
        let cam = self.camera();
        let mut strokes = self.strokes.clone();
        for p in strokes.iter_mut().flat_map(|s| s.points.iter_mut()) {
            let ray = turn * cam.ray(p);
            if ray.z > -3f64.to_radians().sin() {
                return None;
            }
            *p = cam.project(&ray);
        }
        let level = Sketch {
            strokes,
            orientation: None,
            ..self.clone()
        };
        Some((level, turn))
    }

    /// Builds a sketch from strokes in memory, with the same checks as [`Sketch::validate`].
    pub fn new(
        width: f64,
        height: f64,
        fov_y_deg: f64,
        strokes: Vec<Stroke>,
    ) -> Result<Sketch, SketchError> {
        let size_ok = |v: f64| v.is_finite() && v > 0.0 && v <= MAX_IMAGE_PX;
        if !size_ok(width) || !size_ok(height) {
            return Err(SketchError::ImageSize { width, height });
        }
        if !(fov_y_deg.is_finite() && (1.0..=170.0).contains(&fov_y_deg)) {
            return Err(SketchError::FieldOfView(fov_y_deg));
        }
        if strokes.is_empty() {
            return Err(SketchError::NoStrokes);
        }
        if strokes.len() > MAX_STROKES {
            return Err(SketchError::TooManyStrokes {
                count: strokes.len(),
            });
        }
        let count: usize = strokes.iter().map(|s| s.points.len()).sum();
        if count > MAX_POINTS {
            return Err(SketchError::TooManyPoints { count });
        }
        // Points may lie a little outside the image (a limb drawn over the edge), not arbitrarily far.
        let limit = 10.0 * width.max(height);
        for (si, s) in strokes.iter().enumerate() {
            if s.points.is_empty() {
                return Err(SketchError::EmptyStroke { stroke: si });
            }
            for (pi, p) in s.points.iter().enumerate() {
                if !(p.x.is_finite() && p.y.is_finite()) {
                    return Err(SketchError::NonFinite {
                        stroke: si,
                        point: pi,
                    });
                }
                if p.x.abs() > limit || p.y.abs() > limit {
                    return Err(SketchError::OutOfImage {
                        stroke: si,
                        point: pi,
                        x: p.x,
                        y: p.y,
                        limit,
                    });
                }
            }
        }
        let sketch = Sketch {
            width,
            height,
            fov_y_deg,
            strokes,
            orientation: None,
        };
        let extent = sketch.extent_px();
        if extent < MIN_FIGURE_PX {
            return Err(SketchError::TooSmall { extent_px: extent });
        }
        Ok(sketch)
    }

    /// The sketch's camera.
    pub fn camera(&self) -> Camera {
        Camera::new(self.width, self.height, self.fov_y_deg)
    }

    /// The larger side of the bounding box of all points, pixels.
    pub fn extent_px(&self) -> f64 {
        let (lo, hi) = self.bounds();
        (hi - lo).max()
    }

    /// Bounding box (min, max) of all points.
    pub fn bounds(&self) -> (Vector2<f64>, Vector2<f64>) {
        bounds_of(self.strokes.iter().flat_map(|s| s.points.iter().copied()))
    }

    /// The contract's JSON form.
    pub fn to_json(&self) -> SketchJson {
        SketchJson {
            width: self.width,
            height: self.height,
            camera: Some(CameraJson {
                fov_y_deg: self.fov_y_deg,
                orientation: self.orientation.map(|q| [q.i, q.j, q.k, q.w]),
            }),
            strokes: self
                .strokes
                .iter()
                .map(|s| StrokeJson {
                    id: None,
                    points: s.points.iter().map(|p| vec![p.x, p.y]).collect(),
                    part: s.part.map(|p| p.name().to_string()),
                })
                .collect(),
        }
    }
}

/// The world's up direction (+Y) in the space of a camera turned as the quaternion `[x, y, z, w]`
/// says (camera space into world space; normalised here).
pub fn camera_up(orientation: [f64; 4]) -> Vector3<f64> {
    unit_quaternion(orientation).inverse_transform_vector(&Vector3::y())
}

/// The quaternion `[x, y, z, w]` (the JSON's order), normalised.
fn unit_quaternion([x, y, z, w]: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ok_json() -> String {
        r#"{"width": 800, "height": 600, "camera": {"fov_y_deg": 40},
            "strokes": [{"points": [[400, 100, 0.5, 12], [400, 300]], "part": "torso"},
                        {"points": [[400, 300], [380, 450]]}]}"#
            .to_string()
    }

    #[test]
    fn parses_the_contract_and_ignores_extra_point_numbers() {
        let s = Sketch::from_json_str(&ok_json()).expect("valid");
        assert_eq!(s.strokes.len(), 2);
        assert_eq!(s.strokes[0].part, Some(Part::Torso));
        assert_eq!(s.strokes[1].part, None);
        assert_eq!(s.strokes[0].points[0], Vector2::new(400.0, 100.0));
        assert!((s.extent_px() - 350.0).abs() < 1e-9);
        // The camera is optional and defaults to 40°.
        let no_cam = ok_json().replace(r#""camera": {"fov_y_deg": 40},"#, "");
        assert_eq!(
            Sketch::from_json_str(&no_cam).expect("valid").fov_y_deg,
            40.0
        );
    }

    #[test]
    fn json_errors_carry_line_and_column() {
        let err = Sketch::from_json_str("{\n  \"width\": 800,\n  \"height\": oops}").unwrap_err();
        match err {
            SketchError::Json { line, column, .. } => {
                assert_eq!(line, 3);
                assert!(column > 10, "{column}");
            }
            other => panic!("expected a JSON error, got {other:?}"),
        }
    }

    #[test]
    fn bad_sketches_get_clear_errors() {
        let stroke = |pts: Vec<(f64, f64)>| Stroke {
            points: pts.into_iter().map(|(x, y)| Vector2::new(x, y)).collect(),
            part: None,
        };
        assert_eq!(
            Sketch::new(800.0, 600.0, 40.0, vec![]),
            Err(SketchError::NoStrokes)
        );
        let dot = Sketch::new(800.0, 600.0, 40.0, vec![stroke(vec![(5.0, 5.0)])]);
        assert!(matches!(dot, Err(SketchError::TooSmall { .. })), "{dot:?}");
        let tiny = Sketch::new(
            800.0,
            600.0,
            40.0,
            vec![stroke(vec![(5.0, 5.0), (9.0, 12.0)])],
        );
        assert!(matches!(tiny, Err(SketchError::TooSmall { .. })));
        let nan = Sketch::new(
            800.0,
            600.0,
            40.0,
            vec![stroke(vec![(5.0, 5.0), (f64::NAN, 100.0)])],
        );
        assert_eq!(
            nan,
            Err(SketchError::NonFinite {
                stroke: 0,
                point: 1
            })
        );
        let far = Sketch::new(
            800.0,
            600.0,
            40.0,
            vec![stroke(vec![(5.0, 5.0), (100.0, 1e9)])],
        );
        assert_eq!(
            far,
            Err(SketchError::OutOfImage {
                stroke: 0,
                point: 1,
                x: 100.0,
                y: 1e9,
                limit: 8000.0
            })
        );
        let message = far.unwrap_err().to_string();
        assert!(
            message.contains("(100, 1000000000)") && message.contains("8000 px"),
            "{message}"
        );
        // Too large to read digit by digit, a coordinate is said in exponent form.
        let far = Sketch::new(800.0, 600.0, 40.0, vec![stroke(vec![(4e152, -3.3e151)])]);
        let message = far.unwrap_err().to_string();
        assert!(message.contains("(4e152, -3.3e151)"), "{message}");
        let huge = Sketch::new(
            800.0,
            600.0,
            40.0,
            vec![stroke(vec![(0.0, 0.0); MAX_POINTS + 1])],
        );
        assert_eq!(
            huge,
            Err(SketchError::TooManyPoints {
                count: MAX_POINTS + 1
            })
        );
        assert!(matches!(
            Sketch::new(0.0, 600.0, 40.0, vec![stroke(vec![(0.0, 0.0)])]),
            Err(SketchError::ImageSize { .. })
        ));
        assert!(matches!(
            Sketch::new(800.0, 600.0, 0.0, vec![stroke(vec![(0.0, 0.0)])]),
            Err(SketchError::FieldOfView(_))
        ));
        let unknown = ok_json().replace("torso", "tail");
        let err = Sketch::from_json_str(&unknown).unwrap_err();
        assert!(err.to_string().contains("unknown part `tail`"), "{err}");
        let short = ok_json().replace("[400, 300]]", "[400]]");
        assert!(matches!(
            Sketch::from_json_str(&short),
            Err(SketchError::ShortPoint {
                stroke: 0,
                point: 1
            })
        ));
    }

    #[test]
    fn a_camera_orientation_is_read_checked_and_written_back() {
        let turned = ok_json().replace(
            r#""fov_y_deg": 40}"#,
            r#""fov_y_deg": 40, "orientation": [-0.2588190451, 0, 0, 0.9659258263]}"#,
        );
        let s = Sketch::from_json_str(&turned).expect("valid");
        // 30° down (the camera's −Z turned toward the ground): in the camera's space the world's
        // up leans toward its back, +Z.
        let up = s.up();
        assert!(
            (up.angle(&Vector3::y()) - 30f64.to_radians()).abs() < 1e-6,
            "{up}"
        );
        assert!(up.z > 0.4, "{up}");
        let back = Sketch::validate(s.to_json()).expect("round trip");
        assert_eq!(back, s);
        for bad in ["[0, 0, 0, 2]", "[0, 0, 0, 0]"] {
            let text = ok_json().replace(
                r#""fov_y_deg": 40}"#,
                &format!(r#""fov_y_deg": 40, "orientation": {bad}}}"#),
            );
            let err = Sketch::from_json_str(&text).unwrap_err();
            assert!(matches!(err, SketchError::Orientation(_)), "{bad}: {err}");
            assert!(err.to_string().contains("unit quaternion"), "{err}");
        }
        assert!(matches!(
            Sketch::from_json_str(&ok_json())
                .unwrap()
                .with_orientation([f64::NAN, 0.0, 0.0, 1.0]),
            Err(SketchError::Orientation(_))
        ));
    }

    /// The sketch of world points seen by a camera at the origin turned as `q` (camera space
    /// into the world).
    fn drawn_through(q: &UnitQuaternion<f64>, world: &[Vector3<f64>]) -> Sketch {
        let cam = Camera::new(800.0, 600.0, 40.0);
        let points = world
            .iter()
            .map(|w| cam.project(&q.inverse_transform_vector(w)))
            .collect();
        let sketch = Sketch::new(800.0, 600.0, 40.0, vec![Stroke { points, part: None }]);
        let [x, y, z, w] = [q.i, q.j, q.k, q.w];
        sketch.unwrap().with_orientation([x, y, z, w]).unwrap()
    }

    #[test]
    fn a_levelled_sketch_is_what_a_level_camera_at_the_same_place_draws() {
        let cam = Camera::new(800.0, 600.0, 40.0);
        // A figure's worth of points 4–5 m ahead and below the camera's height.
        let world: Vec<Vector3<f64>> = (0..8)
            .map(|i| {
                Vector3::new(
                    0.3 * (i % 3) as f64 - 0.3,
                    -0.2 * i as f64,
                    -4.0 - 0.1 * i as f64,
                )
            })
            .collect();
        let level_cam = |w: &Vector3<f64>| cam.project(w);
        // Looking down 25°, up 15°, rolled 10°, and down 25° while turned 40° about the vertical
        // (the turn about the vertical does not matter: the level camera turns with it).
        let yaw = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.7);
        let cases = [
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -25f64.to_radians()),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 15f64.to_radians()),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 10f64.to_radians()),
            yaw * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -25f64.to_radians()),
        ];
        for (k, q) in cases.iter().enumerate() {
            let sketch = drawn_through(q, &world);
            let (level, turn) = sketch.levelled().expect("a turned camera is levelled");
            assert!(level.orientation.is_none());
            // The turn brings the world's up onto the level camera's +Y.
            assert!(
                (turn * sketch.up() - Vector3::y()).norm() < 1e-9,
                "case {k}"
            );
            // Each point lands where a level camera, turned about the vertical as this one is,
            // draws its world point.
            let heading =
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), if k == 3 { 0.7 } else { 0.0 });
            for (p, w) in level.strokes[0].points.iter().zip(&world) {
                let want = level_cam(&heading.inverse_transform_vector(w));
                assert!((p - want).norm() < 1e-6, "case {k}: {p} against {want}");
            }
        }
        // A level camera, or one within 0.1° of level, is left as it is.
        let flat = drawn_through(&UnitQuaternion::identity(), &world);
        assert!(flat.levelled().is_none());
        let nearly = drawn_through(
            &UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.001),
            &world,
        );
        assert!(nearly.levelled().is_none());
        // Looking straight down, the camera is turned at most 60°.
        let overhead = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -80f64.to_radians());
        let below: Vec<Vector3<f64>> = world
            .iter()
            .map(|w| Vector3::new(w.x, w.z, -w.y - 0.5))
            .collect();
        let (_, turn) = drawn_through(&overhead, &below)
            .levelled()
            .expect("levelled");
        assert!((turn.angle() - MAX_LEVELLING_DEG.to_radians()).abs() < 1e-9);
    }
}
