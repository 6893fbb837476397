//! Validated values. Each type checks its invariant when it is deserialised or built, so the rest of
//! the program only ever holds valid values, and a bad request is rejected with a message that says
//! what was wrong (serde reports it under the field's path).

use ekonte_pose::estimate::BodyFactors;
pub use ekonte_pose::prior::Build;
use ekonte_pose::prior::BODY_SHAPE;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Declares a text newtype of `min..=max` characters (after trimming), with no control characters
/// except newlines and tabs when `multiline`.
macro_rules! text_type {
    ($(#[$doc:meta])* $name:ident, $min:expr, $max:expr, $multiline:expr) => {
        $(#[$doc])*
        #[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
        #[serde(try_from = "String", into = "String")]
        pub struct $name(String);

        impl $name {
            pub const MIN: usize = $min;
            pub const MAX: usize = $max;
            pub fn as_str(&self) -> &str {
                &self.0
            }
        }

        impl TryFrom<String> for $name {
            type Error = String;
            fn try_from(value: String) -> Result<Self, Self::Error> {
                check_text(&value, $min, $max, $multiline).map(|s| $name(s))
            }
        }

        impl TryFrom<&str> for $name {
            type Error = String;
            fn try_from(value: &str) -> Result<Self, Self::Error> {
                Self::try_from(value.to_string())
            }
        }

        impl From<$name> for String {
            fn from(value: $name) -> String {
                value.0
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(&self.0)
            }
        }
    };
}

fn check_text(value: &str, min: usize, max: usize, multiline: bool) -> Result<String, String> {
    let trimmed = if multiline {
        value.trim_end()
    } else {
        value.trim()
    };
    let n = trimmed.chars().count();
    if n < min {
        return Err(if min == 1 {
            "must not be empty".to_string()
        } else {
            format!("must be at least {min} characters")
        });
    }
    if n > max {
        return Err(format!("must be at most {max} characters (got {n})"));
    }
    if let Some(c) = trimmed
        .chars()
        .find(|c| c.is_control() && !(multiline && (*c == '\n' || *c == '\t' || *c == '\r')))
    {
        return Err(format!("must not contain the control character {:?}", c));
    }
    Ok(trimmed.to_string())
}

text_type!(
    /// A short name: a project, a character, a status, a token, a person.
    Name, 1, 100, false
);
text_type!(
    /// A storyboard's title.
    Title, 1, 200, false
);
text_type!(
    /// Free text on a panel: dialogue, action, notes; a status change's comment.
    LongText, 0, 10_000, true
);

/// A password: 8 to 1024 characters (long enough to be worth hashing, short enough not to be an attack).
#[derive(Clone, Deserialize)]
#[serde(try_from = "String")]
pub struct Password(String);

impl Password {
    pub fn expose(&self) -> &str {
        &self.0
    }
}

impl TryFrom<String> for Password {
    type Error = String;
    fn try_from(value: String) -> Result<Self, Self::Error> {
        let n = value.chars().count();
        if n < 8 {
            Err("must be at least 8 characters".into())
        } else if n > 1024 {
            Err("must be at most 1024 characters".into())
        } else {
            Ok(Password(value))
        }
    }
}

impl fmt::Debug for Password {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Password(…)")
    }
}

/// An e-mail address, kept lower-case so that lookups are case-insensitive.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Email(String);

impl Email {
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl TryFrom<String> for Email {
    type Error = String;
    fn try_from(value: String) -> Result<Self, Self::Error> {
        let v = value.trim().to_lowercase();
        let ok = v.len() <= 254
            && v.split_once('@').is_some_and(|(local, domain)| {
                !local.is_empty()
                    && !domain.is_empty()
                    && !domain.starts_with('.')
                    && !domain.ends_with('.')
                    && !domain.contains('@')
            })
            && !v.chars().any(|c| c.is_whitespace() || c.is_control());
        if ok {
            Ok(Email(v))
        } else {
            Err("must be an e-mail address such as name@example.com".into())
        }
    }
}

impl From<Email> for String {
    fn from(value: Email) -> String {
        value.0
    }
}

/// A colour as `#rrggbb` (stored lower-case).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Color(String);

impl Color {
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl TryFrom<String> for Color {
    type Error = String;
    fn try_from(value: String) -> Result<Self, Self::Error> {
        let ok = value.len() == 7
            && value.starts_with('#')
            && value[1..].chars().all(|c| c.is_ascii_hexdigit());
        if ok {
            Ok(Color(value.to_lowercase()))
        } else {
            Err(format!("must be a colour as #rrggbb (got {value:?})"))
        }
    }
}

impl TryFrom<&str> for Color {
    type Error = String;
    fn try_from(value: &str) -> Result<Self, Self::Error> {
        Self::try_from(value.to_string())
    }
}

impl From<Color> for String {
    fn from(value: Color) -> String {
        value.0
    }
}

/// Declares an integer newtype limited to `min..=max`.
macro_rules! int_type {
    ($(#[$doc:meta])* $name:ident, $min:expr, $max:expr) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
        #[serde(try_from = "i64", into = "i64")]
        pub struct $name(i64);

        impl $name {
            pub const MIN: i64 = $min;
            pub const MAX: i64 = $max;
            pub fn get(self) -> i64 {
                self.0
            }
        }

        impl TryFrom<i64> for $name {
            type Error = String;
            fn try_from(value: i64) -> Result<Self, Self::Error> {
                if ($min..=$max).contains(&value) {
                    Ok($name(value))
                } else {
                    Err(format!("must be between {} and {} (got {value})", $min, $max))
                }
            }
        }

        impl From<$name> for i64 {
            fn from(value: $name) -> i64 {
                value.0
            }
        }
    };
}

int_type!(
    /// Frames per second of a project's storyboards.
    Fps, 12, 120
);
int_type!(
    /// A panel's duration in frames (up to an hour at 120 fps).
    DurationFrames, 1, 432_000
);
int_type!(
    /// A frame number within a panel.
    Frame, 0, 432_000
);

/// A finite number within a range, for the fields that take reals.
pub fn check_real(value: f64, min: f64, max: f64) -> Result<f64, String> {
    if !value.is_finite() {
        Err("must be a finite number".into())
    } else if value < min || value > max {
        Err(format!("must be between {min} and {max} (got {value})"))
    } else {
        Ok(value)
    }
}

/// Playback speed of a timeline clip: 1 is the motion's own pace; a longer bar is slower.
#[derive(Clone, Copy, Debug, PartialEq, PartialOrd, Serialize, Deserialize)]
#[serde(try_from = "f64", into = "f64")]
pub struct Speed(f64);

impl Speed {
    pub fn get(self) -> f64 {
        self.0
    }
}

impl TryFrom<f64> for Speed {
    type Error = String;
    fn try_from(value: f64) -> Result<Self, Self::Error> {
        check_real(value, 0.05, 20.0).map(Speed)
    }
}

impl From<Speed> for f64 {
    fn from(value: Speed) -> f64 {
        value.0
    }
}

/// How much a timeline clip departs from the mean motion: 0 is the mean, 1 one standard spread.
#[derive(Clone, Copy, Debug, PartialEq, PartialOrd, Serialize, Deserialize)]
#[serde(try_from = "f64", into = "f64")]
pub struct Amount(f64);

impl Amount {
    pub fn get(self) -> f64 {
        self.0
    }
}

impl TryFrom<f64> for Amount {
    type Error = String;
    fn try_from(value: f64) -> Result<Self, Self::Error> {
        check_real(value, 0.0, 3.0).map(Amount)
    }
}

impl From<Amount> for f64 {
    fn from(value: Amount) -> f64 {
        value.0
    }
}

/// A member's role in a project. Owners manage members and statuses; editors change content;
/// viewers read.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    Deserialize,
    utoipa::ToSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    Viewer,
    Editor,
    Owner,
}

impl Role {
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Viewer => "viewer",
            Role::Editor => "editor",
            Role::Owner => "owner",
        }
    }

    pub fn parse(s: &str) -> Option<Role> {
        match s {
            "viewer" => Some(Role::Viewer),
            "editor" => Some(Role::Editor),
            "owner" => Some(Role::Owner),
            _ => None,
        }
    }
}

/// What an API token may do in its projects.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum TokenScope {
    Read,
    Write,
}

impl TokenScope {
    pub fn as_str(self) -> &'static str {
        match self {
            TokenScope::Read => "read",
            TokenScope::Write => "write",
        }
    }

    pub fn parse(s: &str) -> Option<TokenScope> {
        match s {
            "read" => Some(TokenScope::Read),
            "write" => Some(TokenScope::Write),
            _ => None,
        }
    }
}

/// A panel's camera: where it stands, which way it looks (a unit quaternion `[x, y, z, w]`; the
/// camera looks down its own −Z with +Y up), and its vertical field of view.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "CameraFields")]
pub struct Camera {
    pub position: [f64; 3],
    pub orientation: [f64; 4],
    pub fov_y_deg: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraFields {
    position: [f64; 3],
    #[serde(default = "identity_quaternion")]
    orientation: [f64; 4],
    #[serde(default = "default_fov")]
    fov_y_deg: f64,
}

fn identity_quaternion() -> [f64; 4] {
    [0.0, 0.0, 0.0, 1.0]
}

fn default_fov() -> f64 {
    40.0
}

impl TryFrom<CameraFields> for Camera {
    type Error = String;
    fn try_from(f: CameraFields) -> Result<Self, Self::Error> {
        for (i, v) in f.position.iter().enumerate() {
            check_real(*v, -1.0e4, 1.0e4).map_err(|e| format!("position[{i}] {e}"))?;
        }
        for (i, v) in f.orientation.iter().enumerate() {
            check_real(*v, -2.0, 2.0).map_err(|e| format!("orientation[{i}] {e}"))?;
        }
        let norm = f.orientation.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > 1e-3 {
            return Err(format!(
                "orientation must be a unit quaternion [x, y, z, w] (its length is {norm:.4})"
            ));
        }
        let fov = check_real(f.fov_y_deg, 1.0, 170.0).map_err(|e| format!("fov_y_deg {e}"))?;
        Ok(Camera {
            position: f.position,
            orientation: f.orientation.map(|v| v / norm),
            fov_y_deg: fov,
        })
    }
}

impl Default for Camera {
    /// A camera at eye height 4 m in front of the origin, looking at the character.
    fn default() -> Self {
        Camera {
            position: [0.0, 1.0, 4.0],
            orientation: identity_quaternion(),
            fov_y_deg: default_fov(),
        }
    }
}

/// A character's body proportions: overall height and the share of it taken by arms and legs,
/// relative to the standard body (1 = standard), and optionally its build as the pose estimator
/// reads it (`body`, set by reading the character's drawings or by hand).
///
/// The figures of a character are read on [`Proportions::body_factors`]: `body` when it is set,
/// else the library's typical body with its upper arms and forearms scaled by `arm_scale` and its
/// thighs and shins by `leg_scale`. The object is replaced whole when it is changed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(try_from = "ProportionFields")]
pub struct Proportions {
    /// Standing height, metres (0.3–3; default 1.75).
    #[schema(example = 1.75)]
    pub height_m: f64,
    /// The arms' length against the typical body's (0.5–2; default 1).
    #[schema(example = 1.0)]
    pub arm_scale: f64,
    /// The legs' length against the typical body's (0.5–2; default 1).
    #[schema(example = 1.0)]
    pub leg_scale: f64,
    /// The build the character's figures are read on: a factor (0.5–2) on each of the typical
    /// body's measures `torso`, `head`, `upper_arm`, `forearm`, `thigh`, `shin`,
    /// `shoulder_width`, `hip_width` (one left out is 1); read by
    /// `POST /characters/{id}/read-body`. None: the typical body with the arm and leg scales.
    #[schema(value_type = Option<Object>, example = json!({"torso": 0.95, "head": 1.0, "upper_arm": 1.0, "forearm": 1.08, "thigh": 1.0, "shin": 0.97, "shoulder_width": 1.1, "hip_width": 1.0}))]
    pub body: Option<Build>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ProportionFields {
    #[serde(default = "default_height")]
    height_m: f64,
    #[serde(default = "one")]
    arm_scale: f64,
    #[serde(default = "one")]
    leg_scale: f64,
    #[serde(default)]
    body: Option<Build>,
}

fn default_height() -> f64 {
    1.75
}

fn one() -> f64 {
    1.0
}

impl TryFrom<ProportionFields> for Proportions {
    type Error = String;
    fn try_from(f: ProportionFields) -> Result<Self, Self::Error> {
        Ok(Proportions {
            height_m: ekonte_pose::prior::height_m(f.height_m)
                .map_err(|e| format!("height_m {e}"))?,
            arm_scale: check_real(f.arm_scale, 0.5, 2.0).map_err(|e| format!("arm_scale {e}"))?,
            leg_scale: check_real(f.leg_scale, 0.5, 2.0).map_err(|e| format!("leg_scale {e}"))?,
            body: f.body,
        })
    }
}

impl Default for Proportions {
    fn default() -> Self {
        Proportions {
            height_m: default_height(),
            arm_scale: 1.0,
            leg_scale: 1.0,
            body: None,
        }
    }
}

impl Proportions {
    /// The factors on the typical body's measures ([`BODY_SHAPE`]) this character's figures are
    /// read on: its `body`, or its arm and leg scales on the limbs' bones.
    pub fn body_factors(&self) -> BodyFactors {
        if let Some(b) = self.body {
            return b.0;
        }
        use ekonte_motion::Joint::{AnkleL, ElbowL, KneeL, WristL};
        use ekonte_pose::prior::BodyMeasure::Bone;
        BODY_SHAPE.map(|measure| match measure {
            Bone(ElbowL | WristL) => self.arm_scale,
            Bone(KneeL | AnkleL) => self.leg_scale,
            _ => 1.0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_limits_and_trimming() {
        assert_eq!(Title::try_from("  Act 1 ").unwrap().as_str(), "Act 1");
        assert!(Title::try_from("   ").unwrap_err().contains("empty"));
        assert!(Title::try_from("x".repeat(201))
            .unwrap_err()
            .contains("at most 200"));
        assert!(Name::try_from("a\u{7}b").is_err());
        assert_eq!(
            LongText::try_from("line one\nline two\n").unwrap().as_str(),
            "line one\nline two"
        );
        assert!(LongText::try_from("").is_ok());
    }

    #[test]
    fn emails_colours_numbers() {
        assert_eq!(
            Email::try_from("Ann@Example.COM ".to_string())
                .unwrap()
                .as_str(),
            "ann@example.com"
        );
        for bad in ["", "ann", "@x.org", "ann@", "a b@x.org", "a@b@c"] {
            assert!(Email::try_from(bad.to_string()).is_err(), "{bad}");
        }
        assert_eq!(Color::try_from("#AB26FF").unwrap().as_str(), "#ab26ff");
        assert!(Color::try_from("#ab26f").is_err());
        assert!(Color::try_from("red").is_err());
        assert!(Fps::try_from(11).is_err());
        assert!(Fps::try_from(120).is_ok());
        assert!(Speed::try_from(f64::NAN).unwrap_err().contains("finite"));
        assert!(Speed::try_from(0.0).is_err());
    }

    #[test]
    fn a_body_is_eight_named_factors_and_the_limb_scales_stand_in_for_it() {
        let p: Proportions = serde_json::from_str(r#"{"arm_scale":1.1,"leg_scale":0.9}"#).unwrap();
        assert_eq!(p.body, None);
        assert_eq!(
            p.body_factors(),
            [1.0, 1.0, 1.1, 1.1, 0.9, 0.9, 1.0, 1.0],
            "the arms' and legs' bones scaled"
        );
        let p: Proportions =
            serde_json::from_str(r#"{"arm_scale":1.1,"body":{"forearm":1.2,"hip_width":0.8}}"#)
                .unwrap();
        assert_eq!(
            p.body_factors(),
            [1.0, 1.0, 1.0, 1.2, 1.0, 1.0, 1.0, 0.8],
            "a body given is read as given"
        );
        let written = serde_json::to_value(p).unwrap();
        assert_eq!(written["body"]["forearm"], 1.2);
        assert_eq!(written["body"]["torso"], 1.0, "every measure written");
        let back: Proportions = serde_json::from_value(written).unwrap();
        assert_eq!(back, p);
        let searched = Build([0.94 * 0.97, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]);
        assert_eq!(
            serde_json::to_value(searched).unwrap()["torso"],
            0.9118,
            "written to four decimals"
        );
        let err = serde_json::from_str::<Proportions>(r#"{"body":{"elbow":1.1}}"#).unwrap_err();
        assert!(err.to_string().contains("no measure `elbow`"), "{err}");
        assert!(err.to_string().contains("shoulder_width"), "{err}");
        let err = serde_json::from_str::<Proportions>(r#"{"body":{"shin":2.5}}"#).unwrap_err();
        assert!(err.to_string().contains("shin factor is 2.5"), "{err}");
        let err = serde_json::from_str::<Proportions>(r#"{"body":{"shin":"long"}}"#).unwrap_err();
        assert!(err.to_string().contains("invalid type"), "{err}");
    }

    #[test]
    fn camera_validates_and_normalises() {
        let c: Camera = serde_json::from_str(r#"{"position":[0,1,4]}"#).unwrap();
        assert_eq!(c.fov_y_deg, 40.0);
        let err = serde_json::from_str::<Camera>(r#"{"position":[0,1,4],"orientation":[0,0,0,2]}"#)
            .unwrap_err();
        assert!(err.to_string().contains("unit quaternion"), "{err}");
        let err =
            serde_json::from_str::<Camera>(r#"{"position":[0,1,4],"fov_y_deg":400}"#).unwrap_err();
        assert!(err.to_string().contains("fov_y_deg"), "{err}");
    }
}
