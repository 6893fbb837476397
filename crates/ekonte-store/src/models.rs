//! The rows the storage API returns, as the REST API shows them.

use crate::domain::{Camera, Proportions, Role, TokenScope};
use crate::StoreError;
use serde::Serialize;
use utoipa::ToSchema;

/// A JSON document kept in a text column.
pub(crate) fn from_json<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, StoreError> {
    serde_json::from_str(text).map_err(|e| StoreError::Corrupt(e.to_string()))
}

pub(crate) fn to_json<T: Serialize>(value: &T) -> String {
    // Serialising our own plain data types cannot fail (no maps with non-string keys, no NaN:
    // every float was validated finite at the boundary).
    serde_json::to_string(value).unwrap_or_else(|_| "null".to_string())
}

#[derive(Clone, Debug, Serialize, ToSchema, sqlx::FromRow)]
pub struct User {
    pub id: String,
    pub email: String,
    pub name: String,
    /// How the user wants mail: `each`, `daily` or `never`.
    pub mail_pref: String,
    pub created_at: String,
}

/// A signed-in browser session, found by the hash of its cookie.
#[derive(Clone, Debug)]
pub struct Session {
    pub user_id: String,
    pub csrf_token: String,
    pub expires_at: String,
}

#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct ApiToken {
    pub id: String,
    pub user_id: String,
    pub name: String,
    pub scope: TokenScope,
    /// The projects the token may reach.
    pub projects: Vec<String>,
    pub created_at: String,
    pub last_used_at: Option<String>,
    pub revoked_at: Option<String>,
}

#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct Project {
    pub id: String,
    pub name: String,
    pub fps: i64,
    /// The caller's role in the project.
    pub role: Role,
    pub created_at: String,
    pub updated_at: String,
}

#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct Member {
    pub user_id: String,
    pub email: String,
    pub name: String,
    pub role: Role,
    pub created_at: String,
}

#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct Character {
    pub id: String,
    pub project_id: String,
    pub name: String,
    pub color: String,
    pub proportions: Proportions,
    pub created_at: String,
    pub updated_at: String,
}

#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct Status {
    pub id: String,
    pub project_id: String,
    pub name: String,
    pub color: String,
    /// New panels start here.
    pub is_default: bool,
    pub is_wip: bool,
    /// Waiting for someone's feedback or approval.
    pub is_feedback: bool,
    pub is_retake: bool,
    pub is_done: bool,
    pub sort_order: i64,
}

#[derive(Clone, Debug, Serialize, ToSchema, sqlx::FromRow)]
pub struct Storyboard {
    pub id: String,
    pub project_id: String,
    pub title: String,
    /// Goes up by one with every change to the storyboard or its panels.
    pub revision: i64,
    pub created_at: String,
    pub updated_at: String,
}

#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct Panel {
    pub id: String,
    pub storyboard_id: String,
    pub project_id: String,
    /// Fractional order key: panels sort by it.
    pub position: String,
    pub duration_frames: i64,
    pub dialogue: String,
    pub action: String,
    pub notes: String,
    #[schema(value_type = Object)]
    pub camera: Camera,
    pub status_id: Option<String>,
    pub created_at: String,
    pub updated_at: String,
}

#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct Figure {
    pub id: String,
    pub panel_id: String,
    pub character_id: String,
    /// Strokes as in the sketch JSON: `[{"points": [[x, y, …], …], "part"?: "forearm_l"}, …]`.
    #[schema(value_type = Vec<Object>)]
    pub strokes: serde_json::Value,
    /// The estimated pose (the chosen alternative), once estimated; none while the strokes cannot
    /// be read or their estimate failed.
    #[schema(value_type = Option<Object>)]
    pub pose: Option<serde_json::Value>,
    #[schema(value_type = Vec<Object>)]
    pub alternatives: serde_json::Value,
    /// Index of the chosen alternative.
    pub chosen: i64,
    pub created_at: String,
    pub updated_at: String,
}

impl Figure {
    /// Whether its strokes can be read as a figure ([`crate::boards::strokes_readable`]), so
    /// that an estimate of them is worth starting.
    pub fn readable(&self) -> bool {
        self.strokes
            .as_array()
            .is_some_and(|s| crate::boards::strokes_readable(s))
    }
}

#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct TimelineClip {
    pub id: String,
    pub panel_id: String,
    pub character_id: String,
    pub start_frame: i64,
    pub end_frame: i64,
    /// 1 is the motion's own pace; a longer bar at the same motion is slower.
    pub speed: f64,
    /// The motion to use, or none to choose automatically; `variation:<id>` adds that variation
    /// model's spread over the bar, sampled with `variation_seed` (0 when none) and
    /// `variation_amount` (0 = no variation, 1 = the performers' own spread).
    pub motion_ref: Option<String>,
    pub variation_seed: Option<i64>,
    pub variation_amount: f64,
    pub created_at: String,
    pub updated_at: String,
}

#[derive(Clone, Debug, Serialize, ToSchema, sqlx::FromRow)]
pub struct StatusChange {
    pub id: String,
    pub panel_id: String,
    pub from_status_id: Option<String>,
    pub to_status_id: Option<String>,
    pub user_id: Option<String>,
    pub comment: String,
    pub created_at: String,
}
