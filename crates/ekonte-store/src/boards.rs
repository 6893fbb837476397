//! Storyboards and what hangs from them: panels (in fractional-key order), figures (one per
//! character per panel), timeline clips and each panel's status with its history. Every change to a
//! storyboard's content raises its revision in the same transaction.

use crate::domain::{Amount, Camera, DurationFrames, Frame, LongText, Speed, Title};
use crate::error::on_unique;
use crate::fractional;
use crate::models::{from_json, to_json, Figure, Panel, StatusChange, Storyboard, TimelineClip};
use crate::oplog::Event;
use crate::{new_id, now, Page, Result, Store, StoreError};
use sqlx::any::AnyRow;
use sqlx::Row;

/// The fields of a panel a client may set; absent ones keep their value (or the default on create).
#[derive(Clone, Debug, Default)]
pub struct PanelFields {
    pub duration_frames: Option<DurationFrames>,
    pub dialogue: Option<LongText>,
    pub action: Option<LongText>,
    pub notes: Option<LongText>,
    pub camera: Option<Camera>,
}

impl PanelFields {
    /// These fields, then `later`'s over them: what applying one update after the other sets.
    pub fn then(self, later: PanelFields) -> PanelFields {
        PanelFields {
            duration_frames: later.duration_frames.or(self.duration_frames),
            dialogue: later.dialogue.or(self.dialogue),
            action: later.action.or(self.action),
            notes: later.notes.or(self.notes),
            camera: later.camera.or(self.camera),
        }
    }
}

/// One panel's part of [`Store::update_panels_for`]: its operations' fields merged in their
/// order ([`PanelFields::then`]) and who sent each of them.
#[derive(Clone, Debug)]
pub struct PanelUpdate<'a> {
    pub id: &'a str,
    pub fields: PanelFields,
    pub origins: Vec<crate::oplog::Origin>,
}

/// Where to put a panel: after one panel, before another, or at the end when neither is given.
#[derive(Clone, Debug, Default)]
pub struct Placement {
    pub after: Option<String>,
    pub before: Option<String>,
}

/// A timeline clip as a client writes it.
#[derive(Clone, Debug)]
pub struct ClipFields {
    pub character_id: String,
    pub start_frame: Frame,
    pub end_frame: Frame,
    pub speed: Speed,
    pub motion_ref: Option<String>,
    pub variation_seed: Option<i64>,
    pub variation_amount: Amount,
}

/// What a row belongs to, for authorisation: every row resolves to its project.
#[derive(Clone, Copy, Debug)]
pub enum Owned<'a> {
    Storyboard(&'a str),
    Panel(&'a str),
    Character(&'a str),
    Clip(&'a str),
    Status(&'a str),
}

const PANEL_COLUMNS: &str = "id, storyboard_id, project_id, position, duration_frames, dialogue, action, notes, camera, status_id, created_at, updated_at";
const FIGURE_COLUMNS: &str =
    "id, panel_id, character_id, strokes, pose, alternatives, chosen, created_at, updated_at";
const CLIP_COLUMNS: &str = "id, panel_id, character_id, start_frame, end_frame, speed, motion_ref, variation_seed, variation_amount, created_at, updated_at";

/// The drawing space of every panel, in pixels: strokes are stored in it and pose estimation reads
/// them in it, with the panel camera's vertical field of view.
pub const CANVAS_WIDTH: f64 = 1280.0;
pub const CANVAS_HEIGHT: f64 = 720.0;

/// A figure's strokes as a sketch in the panel's drawing space, seen through `camera` (none: the
/// default lens).
pub fn panel_sketch(
    strokes: Vec<ekonte_pose::sketch::StrokeJson>,
    camera: Option<ekonte_pose::sketch::CameraJson>,
) -> ekonte_pose::SketchJson {
    ekonte_pose::SketchJson {
        width: CANVAS_WIDTH,
        height: CANVAS_HEIGHT,
        camera,
        strokes,
    }
}

/// A figure's drawing as its panel's camera sees it: the strokes, read through the camera's field
/// of view and with the world's up the way the camera has it (a camera looking down on the figure
/// or up at it reads it as such: `Sketch::levelled`).
pub fn figure_sketch(
    strokes: Vec<ekonte_pose::sketch::StrokeJson>,
    camera: &Camera,
) -> ekonte_pose::SketchJson {
    panel_sketch(
        strokes,
        Some(ekonte_pose::sketch::CameraJson {
            fov_y_deg: camera.fov_y_deg,
            orientation: Some(camera.orientation),
        }),
    )
}

/// The `pose.estimate` job that reads a figure's current strokes and stores its pose (skipped
/// when the strokes changed before it ran).
pub fn pose_estimate_job(figure: &Figure, panel: &Panel) -> crate::jobs::NewJob {
    estimate_job(figure, panel, false)
}

/// The `pose.estimate` job that reads a figure's strokes again after its panel's camera or its
/// character's build or height changed: the reading someone picked of it stays picked
/// ([`Store::set_figure_pose_if_current`] with `keep_choice`).
pub fn pose_reestimate_job(figure: &Figure, panel: &Panel) -> crate::jobs::NewJob {
    estimate_job(figure, panel, true)
}

fn estimate_job(figure: &Figure, panel: &Panel, keep_choice: bool) -> crate::jobs::NewJob {
    let payload = serde_json::json!({
        "panel_id": figure.panel_id,
        "character_id": figure.character_id,
        "fingerprint": strokes_fingerprint(&figure.strokes),
        "keep_choice": keep_choice,
    });
    crate::jobs::NewJob::new("pose.estimate", payload)
        .in_project(&panel.project_id)
        .about_storyboard(&panel.storyboard_id)
}

/// The reading someone picked of `figure` as its pose now stands — one of its alternatives
/// chosen, or a limb flipped — or none when its pose is its best reading as read (or there is
/// none, or it does not parse).
pub fn picked_reading(figure: &Figure) -> Option<ekonte_motion::JointPositions> {
    let picked = reading_joints(figure.pose.as_ref()?)?;
    (figure.chosen != 0 || best_reading(figure) != Some(picked)).then_some(picked)
}

/// The readings stored on `figure`, the best first (with the pick read again last, when it was
/// kept so); none when one does not parse.
pub fn stored_readings(figure: &Figure) -> Vec<ekonte_motion::JointPositions> {
    let alts = figure
        .alternatives
        .as_array()
        .map_or(&[][..], |a| a.as_slice());
    let readings: Vec<_> = alts.iter().filter_map(reading_joints).collect();
    if readings.len() == alts.len() {
        readings
    } else {
        Vec::new()
    }
}

/// The best reading of `figure`'s estimate (its first alternative).
fn best_reading(figure: &Figure) -> Option<ekonte_motion::JointPositions> {
    figure
        .alternatives
        .as_array()
        .and_then(|a| a.first())
        .and_then(reading_joints)
}

fn reading_joints(reading: &serde_json::Value) -> Option<ekonte_motion::JointPositions> {
    serde_json::from_value(reading.get("joints")?.clone()).ok()
}

/// What a new estimate of `figure`'s drawing keeps of the reading picked on it
/// ([`picked_reading`]): of its `alternatives` (the best first) and the `re_read` ones (the pick
/// read again, offered last), the one that stands for it, its limbs flipped as picked
/// ([`ekonte_pose::nearest_reading`]). The pose to store — as [`Store::choose_alternative`] and a
/// flip store it: the estimate's own pose or the alternative ([`pose_of_reading`]), with the
/// joints as picked — its
/// index, and the alternatives to store. None when nothing was picked or a reading does not
/// parse.
fn carried_choice(
    figure: &Figure,
    pose: &serde_json::Value,
    alternatives: &serde_json::Value,
    re_read: &[serde_json::Value],
) -> Option<(serde_json::Value, i64, serde_json::Value)> {
    let picked = picked_reading(figure)?;
    let mut alts = alternatives.as_array()?.clone();
    let offered = alts.len();
    alts.extend(re_read.iter().cloned());
    let readings: Vec<ekonte_motion::JointPositions> =
        alts.iter().filter_map(reading_joints).collect();
    if readings.len() != alts.len() {
        return None;
    }
    let (k, joints) = ekonte_pose::nearest_reading(&picked, &readings)?;
    let mut stored = if k == 0 {
        pose.clone()
    } else {
        pose_of_reading(pose, &alts[k])
    };
    stored["joints"] = serde_json::to_value(joints).ok()?;
    // A re-read pick is offered only when it is the one kept.
    let kept = alts[k].clone();
    alts.truncate(offered);
    let chosen = if k < offered {
        k
    } else {
        alts.push(kept);
        offered
    };
    Some((stored, chosen as i64, serde_json::Value::Array(alts)))
}

/// A figure's pose as one of its readings: the reading's own fields (its joints, score,
/// reprojection error and inferred parts) beside those of the estimate it was read in that hold
/// for every reading (`low_confidence`, `body`).
fn pose_of_reading(estimate: &serde_json::Value, reading: &serde_json::Value) -> serde_json::Value {
    let mut pose = reading.clone();
    if let (Some(p), Some(e)) = (pose.as_object_mut(), estimate.as_object()) {
        for key in ["low_confidence", "body"] {
            if let Some(v) = e.get(key) {
                p.entry(key).or_insert_with(|| v.clone());
            }
        }
    }
    pose
}

/// What a stroke edit ([`Store::add_stroke`], [`Store::remove_stroke`]) did: the figure as it now
/// is (none when it does not exist), whether its strokes changed, and whether the changed strokes
/// can be read ([`strokes_readable`]; false when they did not change), so that the caller starts
/// an estimate without reading them again.
#[derive(Debug)]
pub struct StrokeEdit {
    pub figure: Option<Figure>,
    pub changed: bool,
    pub readable: bool,
}

/// What [`Store::put_figure`] wrote: the figure, and whether its strokes can be read
/// ([`strokes_readable`]), so that the caller starts an estimate without reading them again.
#[derive(Debug)]
pub struct FigurePut {
    pub figure: Figure,
    pub readable: bool,
}

/// Whether a figure's strokes make a sketch the estimator can read in the panel's drawing space
/// (some stroke, not a dot or a figure too small, nothing unreadable): only then is an estimate
/// started, and a figure whose strokes are not holds no pose.
pub fn strokes_readable(strokes: &[serde_json::Value]) -> bool {
    use serde::Deserialize;
    let parsed: std::result::Result<Vec<_>, _> = strokes
        .iter()
        .map(ekonte_pose::sketch::StrokeJson::deserialize)
        .collect();
    parsed.is_ok_and(|strokes| matches!(readability(strokes), Ok(true)))
}

/// A figure's strokes checked with the estimator's own rules: an error when one is malformed (a
/// point that is not two finite numbers inside the image, an unknown part), else whether they
/// can be read ([`strokes_readable`]). Strokes that are well formed but not (yet) a readable
/// figure — none, a dot, a figure too small — may be stored all the same, and hold no pose.
pub fn readability(
    strokes: Vec<ekonte_pose::sketch::StrokeJson>,
) -> std::result::Result<bool, ekonte_pose::SketchError> {
    use ekonte_pose::SketchError;
    match ekonte_pose::Sketch::validate(panel_sketch(strokes, None)) {
        Ok(_) => Ok(true),
        Err(SketchError::NoStrokes | SketchError::TooSmall { .. } | SketchError::Unreadable(_)) => {
            Ok(false)
        }
        Err(e) => Err(e),
    }
}

/// A short fingerprint of a figure's strokes, to tell whether they changed since a job started.
pub fn strokes_fingerprint(strokes: &serde_json::Value) -> String {
    crate::hash_token(&to_json(strokes))[..16].to_string()
}

/// Default panel length: two seconds at the default 24 fps.
pub const DEFAULT_DURATION_FRAMES: i64 = 48;

fn panel_from_row(row: &AnyRow) -> Result<Panel> {
    let camera: String = row.try_get("camera")?;
    Ok(Panel {
        id: row.try_get("id")?,
        storyboard_id: row.try_get("storyboard_id")?,
        project_id: row.try_get("project_id")?,
        position: row.try_get("position")?,
        duration_frames: row.try_get("duration_frames")?,
        dialogue: row.try_get("dialogue")?,
        action: row.try_get("action")?,
        notes: row.try_get("notes")?,
        camera: from_json(&camera)?,
        status_id: row.try_get("status_id")?,
        created_at: row.try_get("created_at")?,
        updated_at: row.try_get("updated_at")?,
    })
}

fn figure_from_row(row: &AnyRow) -> Result<Figure> {
    let strokes: String = row.try_get("strokes")?;
    let pose: Option<String> = row.try_get("pose")?;
    let alternatives: String = row.try_get("alternatives")?;
    Ok(Figure {
        id: row.try_get("id")?,
        panel_id: row.try_get("panel_id")?,
        character_id: row.try_get("character_id")?,
        strokes: from_json(&strokes)?,
        pose: pose.as_deref().map(from_json).transpose()?,
        alternatives: from_json(&alternatives)?,
        chosen: row.try_get("chosen")?,
        created_at: row.try_get("created_at")?,
        updated_at: row.try_get("updated_at")?,
    })
}

fn clip_from_row(row: &AnyRow) -> Result<TimelineClip> {
    Ok(TimelineClip {
        id: row.try_get("id")?,
        panel_id: row.try_get("panel_id")?,
        character_id: row.try_get("character_id")?,
        start_frame: row.try_get("start_frame")?,
        end_frame: row.try_get("end_frame")?,
        speed: row.try_get("speed")?,
        motion_ref: row.try_get("motion_ref")?,
        variation_seed: row.try_get("variation_seed")?,
        variation_amount: row.try_get("variation_amount")?,
        created_at: row.try_get("created_at")?,
        updated_at: row.try_get("updated_at")?,
    })
}

type Tx = crate::WriteTx;

async fn panel_storyboard(tx: &mut Tx, panel_id: &str) -> Result<String> {
    let sb: Option<String> = sqlx::query_scalar("SELECT storyboard_id FROM panels WHERE id = $1")
        .bind(panel_id)
        .fetch_optional(&mut **tx)
        .await?;
    sb.ok_or(StoreError::NotFound("panel"))
}

/// The order key of a panel that must be in `storyboard_id`.
async fn panel_key(tx: &mut Tx, panel_id: &str, storyboard_id: &str) -> Result<String> {
    let row: Option<(String, String)> =
        sqlx::query_as("SELECT position, storyboard_id FROM panels WHERE id = $1")
            .bind(panel_id)
            .fetch_optional(&mut **tx)
            .await?;
    match row {
        Some((pos, sb)) if sb == storyboard_id => Ok(pos),
        _ => Err(StoreError::Invalid(format!(
            "panel {panel_id} is not in this storyboard"
        ))),
    }
}

impl Owned<'_> {
    /// What the row is, in messages ("panel not found").
    pub fn what(&self) -> &'static str {
        match self {
            Owned::Storyboard(_) => "storyboard",
            Owned::Panel(_) => "panel",
            Owned::Character(_) => "character",
            Owned::Clip(_) => "timeline clip",
            Owned::Status(_) => "status",
        }
    }
}

impl Store {
    /// The project a row belongs to, or not-found.
    pub async fn project_of(&self, owned: Owned<'_>) -> Result<String> {
        let (sql, id) = match owned {
            Owned::Storyboard(id) => ("SELECT project_id FROM storyboards WHERE id = $1", id),
            Owned::Panel(id) => ("SELECT project_id FROM panels WHERE id = $1", id),
            Owned::Character(id) => ("SELECT project_id FROM characters WHERE id = $1", id),
            Owned::Clip(id) => (
                "SELECT p.project_id FROM timeline_clips c JOIN panels p ON p.id = c.panel_id WHERE c.id = $1",
                id,
            ),
            Owned::Status(id) => ("SELECT project_id FROM statuses WHERE id = $1", id),
        };
        let project: Option<String> = sqlx::query_scalar(sql)
            .bind(id)
            .fetch_optional(&mut *self.conn().await?)
            .await?;
        project.ok_or(StoreError::NotFound(owned.what()))
    }

    // --- storyboards ---

    pub async fn create_storyboard(&self, project_id: &str, title: &Title) -> Result<Storyboard> {
        let id = new_id();
        let at = now();
        sqlx::query(
            "INSERT INTO storyboards (id, project_id, title, revision, created_at, updated_at) VALUES ($1, $2, $3, 0, $4, $4)",
        )
        .bind(&id)
        .bind(project_id)
        .bind(title.as_str())
        .bind(&at)
        .execute(&mut *self.conn().await?)
        .await?;
        self.storyboard(&id).await
    }

    pub async fn storyboard(&self, id: &str) -> Result<Storyboard> {
        let mut sb = sqlx::query_as::<_, Storyboard>(
            "SELECT id, project_id, title, revision, created_at, updated_at FROM storyboards WHERE id = $1",
        )
        .bind(id)
        .fetch_optional(&mut *self.conn().await?)
        .await?
        .ok_or(StoreError::NotFound("storyboard"))?;
        // Inside a batch, the revision its changes have reached (raised at its commit).
        if let Some(p) = &self.pinned {
            let log = p.log();
            if let Some(last) = log.last(id) {
                sb.revision = last.revision;
                sb.updated_at = last.created_at.clone();
            }
        }
        Ok(sb)
    }

    pub async fn list_storyboards(
        &self,
        project_id: &str,
        limit: i64,
        after: Option<&str>,
    ) -> Result<Page<Storyboard>> {
        self.keyset_page(
            "SELECT id, project_id, title, revision, created_at, updated_at FROM storyboards \
             WHERE project_id = $1 AND id > $2 ORDER BY id LIMIT $3",
            project_id,
            after,
            limit,
            |r| Ok(sqlx::FromRow::from_row(r)?),
            |s: &Storyboard| s.id.clone(),
        )
        .await
    }

    pub async fn rename_storyboard(&self, id: &str, title: &Title) -> Result<Storyboard> {
        let mut tx = self.begin_write().await?;
        sqlx::query("UPDATE storyboards SET title = $1 WHERE id = $2")
            .bind(title.as_str())
            .bind(id)
            .execute(&mut *tx)
            .await?;
        self.bump(&mut tx, id, Event::storyboard()).await?;
        tx.commit().await?;
        self.storyboard(id).await
    }

    pub async fn delete_storyboard(&self, id: &str) -> Result<()> {
        sqlx::query("DELETE FROM storyboards WHERE id = $1")
            .bind(id)
            .execute(&mut *self.conn().await?)
            .await?;
        Ok(())
    }

    // --- panels ---

    /// The order key for a placement in a storyboard.
    async fn place(
        tx: &mut Tx,
        storyboard_id: &str,
        at: &Placement,
        moving: Option<&str>,
    ) -> Result<String> {
        let exclude = moving.unwrap_or("");
        let (lo, hi) = match (&at.after, &at.before) {
            (Some(a), _) => {
                let lo = panel_key(tx, a, storyboard_id).await?;
                let hi: Option<String> = sqlx::query_scalar(
                    "SELECT position FROM panels WHERE storyboard_id = $1 AND position > $2 AND id <> $3 ORDER BY position LIMIT 1",
                )
                .bind(storyboard_id)
                .bind(&lo)
                .bind(exclude)
                .fetch_optional(&mut **tx)
                .await?;
                (Some(lo), hi)
            }
            (None, Some(b)) => {
                let hi = panel_key(tx, b, storyboard_id).await?;
                let lo: Option<String> = sqlx::query_scalar(
                    "SELECT position FROM panels WHERE storyboard_id = $1 AND position < $2 AND id <> $3 ORDER BY position DESC LIMIT 1",
                )
                .bind(storyboard_id)
                .bind(&hi)
                .bind(exclude)
                .fetch_optional(&mut **tx)
                .await?;
                (lo, Some(hi))
            }
            (None, None) => {
                let lo: Option<String> = sqlx::query_scalar(
                    "SELECT position FROM panels WHERE storyboard_id = $1 AND id <> $2 ORDER BY position DESC LIMIT 1",
                )
                .bind(storyboard_id)
                .bind(exclude)
                .fetch_optional(&mut **tx)
                .await?;
                (lo, None)
            }
        };
        fractional::between(lo.as_deref(), hi.as_deref())
            .ok_or_else(|| StoreError::Invalid("cannot place a panel there".into()))
    }

    pub async fn create_panel(
        &self,
        storyboard_id: &str,
        at: &Placement,
        fields: &PanelFields,
    ) -> Result<Panel> {
        let sb = self.storyboard(storyboard_id).await?;
        let status = self.default_status(&sb.project_id).await?;
        let id = new_id();
        // Two clients inserting between the same neighbours get different random tails; retry in
        // the rare case they still collide.
        for attempt in 0..5 {
            let mut tx = self.begin_write().await?;
            let position = Self::place(&mut tx, storyboard_id, at, None).await?;
            let at_time = now();
            let inserted = sqlx::query(&format!(
                "INSERT INTO panels ({PANEL_COLUMNS}) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $11)"
            ))
            .bind(&id)
            .bind(storyboard_id)
            .bind(&sb.project_id)
            .bind(&position)
            .bind(fields.duration_frames.map_or(DEFAULT_DURATION_FRAMES, DurationFrames::get))
            .bind(fields.dialogue.as_ref().map_or("", |t| t.as_str()))
            .bind(fields.action.as_ref().map_or("", |t| t.as_str()))
            .bind(fields.notes.as_ref().map_or("", |t| t.as_str()))
            .bind(to_json(&fields.camera.unwrap_or_default()))
            .bind(&status)
            .bind(&at_time)
            .execute(&mut *tx)
            .await
            .map_err(on_unique("panel position taken"));
            match inserted {
                Ok(_) => {
                    self.bump(&mut tx, storyboard_id, Event::panel(&id)).await?;
                    tx.commit().await?;
                    return self.panel(&id).await;
                }
                Err(StoreError::Conflict(_)) if attempt < 4 => continue,
                Err(e) => return Err(e),
            }
        }
        Err(StoreError::Conflict(
            "could not find a free panel position; try again".into(),
        ))
    }

    pub async fn panel(&self, id: &str) -> Result<Panel> {
        let row = sqlx::query(&format!("SELECT {PANEL_COLUMNS} FROM panels WHERE id = $1"))
            .bind(id)
            .fetch_optional(&mut *self.conn().await?)
            .await?
            .ok_or(StoreError::NotFound("panel"))?;
        panel_from_row(&row)
    }

    /// A storyboard's panels in order.
    pub async fn list_panels(
        &self,
        storyboard_id: &str,
        limit: i64,
        after: Option<&str>,
    ) -> Result<Page<Panel>> {
        self.keyset_page(
            &format!(
            "SELECT {PANEL_COLUMNS} FROM panels WHERE storyboard_id = $1 AND position > $2 ORDER BY position LIMIT $3"
        ),
            storyboard_id,
            after,
            limit,
            panel_from_row,
            |p| p.position.clone(),
        )
        .await
    }

    pub async fn update_panel(&self, id: &str, fields: &PanelFields) -> Result<Panel> {
        Ok(self.update_panel_for(id, fields, Vec::new()).await?.0)
    }

    /// Updates a panel once for several operations: `fields` are theirs merged (each property
    /// as the last of them set it), and each is logged at its own revision, in the order given,
    /// as if applied one after another (per-property last writer wins gives the same row). With
    /// no origins, the one change is logged with this store's own. Returns the panel and the
    /// revisions.
    pub async fn update_panel_for(
        &self,
        id: &str,
        fields: &PanelFields,
        origins: Vec<crate::oplog::Origin>,
    ) -> Result<(Panel, Vec<i64>)> {
        let update = PanelUpdate {
            id,
            fields: fields.clone(),
            origins,
        };
        self.update_panels(vec![update], true)
            .await?
            .pop()
            .ok_or(StoreError::NotFound("panel"))
    }

    /// Updates several panels in one statement, each as [`Store::update_panel_for`] would: its
    /// operations logged in the order given, panel after panel. Panels that do not exist (deleted
    /// meanwhile) are left out of the answer and log nothing; the others come back in the order
    /// given, each with its revisions.
    pub async fn update_panels_for(
        &self,
        updates: Vec<PanelUpdate<'_>>,
    ) -> Result<Vec<(Panel, Vec<i64>)>> {
        self.update_panels(updates, false).await
    }

    /// [`Store::update_panels_for`]; with `all`, a missing panel fails the call before it
    /// commits (in a batch, that leaves the batch to roll back), as a write of one panel does.
    async fn update_panels(
        &self,
        updates: Vec<PanelUpdate<'_>>,
        all: bool,
    ) -> Result<Vec<(Panel, Vec<i64>)>> {
        if updates.is_empty() {
            return Ok(Vec::new());
        }
        for (i, u) in updates.iter().enumerate() {
            if updates[..i].iter().any(|earlier| earlier.id == u.id) {
                return Err(StoreError::Invalid(format!(
                    "panel {} is updated twice in one call; merge its fields first",
                    u.id
                )));
            }
        }
        // Only the given properties change (COALESCE keeps the others), so concurrent updates of
        // different properties of one panel all survive (per-property last writer wins). The
        // panels go in as one JSON array: one statement, the same text whatever their number
        // (prepared once per connection), and the rows come back from it.
        let rows: Vec<serde_json::Value> = updates
            .iter()
            .map(|u| {
                let f = &u.fields;
                serde_json::json!({
                    "i": u.id,
                    "d": f.duration_frames.map(|d| d.get()),
                    "g": f.dialogue.as_ref().map(|t| t.to_string()),
                    "a": f.action.as_ref().map(|t| t.to_string()),
                    "n": f.notes.as_ref().map(|t| t.to_string()),
                    "c": f.camera.as_ref().map(to_json),
                })
            })
            .collect();
        let given = match self.backend() {
            crate::Backend::Sqlite => {
                "SELECT value ->> '$.i' AS u_id, value ->> '$.d' AS u_duration, value ->> '$.g' AS u_dialogue, \
                 value ->> '$.a' AS u_action, value ->> '$.n' AS u_notes, value ->> '$.c' AS u_camera FROM json_each($2)"
            }
            crate::Backend::Postgres => {
                "SELECT i AS u_id, d AS u_duration, g AS u_dialogue, a AS u_action, n AS u_notes, c AS u_camera \
                 FROM jsonb_to_recordset($2::jsonb) AS x(i TEXT, d INTEGER, g TEXT, a TEXT, n TEXT, c TEXT)"
            }
        };
        // The given rows' columns are named apart from the panel's, so the SET and RETURNING lists
        // name the panel's own. (SQLite numbers `$n` parameters in the order they first appear.)
        let sql = format!(
            "UPDATE panels SET duration_frames = COALESCE(u.u_duration, panels.duration_frames), \
             dialogue = COALESCE(u.u_dialogue, panels.dialogue), action = COALESCE(u.u_action, panels.action), \
             notes = COALESCE(u.u_notes, panels.notes), camera = COALESCE(u.u_camera, panels.camera), updated_at = $1 \
             FROM ({given}) AS u WHERE panels.id = u.u_id RETURNING {PANEL_COLUMNS}"
        );
        let mut tx = self.begin_write().await?;
        let changed = sqlx::query(&sql)
            .bind(now())
            .bind(serde_json::Value::Array(rows).to_string())
            .fetch_all(&mut *tx)
            .await?
            .iter()
            .map(panel_from_row)
            .collect::<Result<Vec<Panel>>>()?;
        let mut out = Vec::with_capacity(changed.len());
        for u in updates {
            let Some(p) = changed.iter().find(|p| p.id == u.id) else {
                if all {
                    return Err(StoreError::NotFound("panel"));
                }
                continue;
            };
            let mut revisions = Vec::with_capacity(u.origins.len().max(1));
            if u.origins.is_empty() {
                revisions.push(
                    self.bump(&mut tx, &p.storyboard_id, Event::panel(u.id))
                        .await?,
                );
            }
            for origin in u.origins {
                let by = self.with_origin(origin);
                revisions.push(
                    by.bump(&mut tx, &p.storyboard_id, Event::panel(u.id))
                        .await?,
                );
            }
            out.push((p.clone(), revisions));
        }
        tx.commit().await?;
        Ok(out)
    }

    /// Moves a panel to a new place in its storyboard.
    pub async fn move_panel(&self, id: &str, to: &Placement) -> Result<Panel> {
        let p = self.panel(id).await?;
        if to.after.as_deref() == Some(id) || to.before.as_deref() == Some(id) {
            return Err(StoreError::Invalid(
                "a panel cannot be placed next to itself".into(),
            ));
        }
        for attempt in 0..5 {
            let mut tx = self.begin_write().await?;
            let position = Self::place(&mut tx, &p.storyboard_id, to, Some(id)).await?;
            let moved =
                sqlx::query("UPDATE panels SET position = $1, updated_at = $2 WHERE id = $3")
                    .bind(&position)
                    .bind(now())
                    .bind(id)
                    .execute(&mut *tx)
                    .await
                    .map_err(on_unique("panel position taken"));
            match moved {
                Ok(_) => {
                    self.bump(&mut tx, &p.storyboard_id, Event::panel(id))
                        .await?;
                    tx.commit().await?;
                    return self.panel(id).await;
                }
                Err(StoreError::Conflict(_)) if attempt < 4 => continue,
                Err(e) => return Err(e),
            }
        }
        Err(StoreError::Conflict(
            "could not find a free panel position; try again".into(),
        ))
    }

    pub async fn delete_panel(&self, id: &str) -> Result<()> {
        let mut tx = self.begin_write().await?;
        let sb = panel_storyboard(&mut tx, id).await?;
        sqlx::query("DELETE FROM panels WHERE id = $1")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        self.bump(&mut tx, &sb, Event::panel(id).deleted()).await?;
        tx.commit().await?;
        Ok(())
    }

    // --- panel status ---

    /// Moves a panel to a status of its project and records the change.
    pub async fn set_panel_status(
        &self,
        panel_id: &str,
        status_id: &str,
        user_id: Option<&str>,
        comment: &LongText,
    ) -> Result<StatusChange> {
        let p = self.panel(panel_id).await?;
        let status_project = self.project_of(Owned::Status(status_id)).await;
        if status_project.ok().as_deref() != Some(p.project_id.as_str()) {
            return Err(StoreError::Invalid(format!(
                "status {status_id} is not one of this project's statuses"
            )));
        }
        let change = StatusChange {
            id: new_id(),
            panel_id: panel_id.to_string(),
            from_status_id: p.status_id.clone(),
            to_status_id: Some(status_id.to_string()),
            user_id: user_id.map(str::to_string),
            comment: comment.to_string(),
            created_at: now(),
        };
        let mut tx = self.begin_write().await?;
        sqlx::query("UPDATE panels SET status_id = $1, updated_at = $2 WHERE id = $3")
            .bind(status_id)
            .bind(&change.created_at)
            .bind(panel_id)
            .execute(&mut *tx)
            .await?;
        sqlx::query(
            "INSERT INTO status_history (id, panel_id, from_status_id, to_status_id, user_id, comment, created_at) \
             VALUES ($1, $2, $3, $4, $5, $6, $7)",
        )
        .bind(&change.id)
        .bind(panel_id)
        .bind(&change.from_status_id)
        .bind(&change.to_status_id)
        .bind(&change.user_id)
        .bind(&change.comment)
        .bind(&change.created_at)
        .execute(&mut *tx)
        .await?;
        self.bump(&mut tx, &p.storyboard_id, Event::panel(panel_id))
            .await?;
        tx.commit().await?;
        Ok(change)
    }

    pub async fn status_history(
        &self,
        panel_id: &str,
        limit: i64,
        after: Option<&str>,
    ) -> Result<Page<StatusChange>> {
        self.keyset_page(
            "SELECT id, panel_id, from_status_id, to_status_id, user_id, comment, created_at \
             FROM status_history WHERE panel_id = $1 AND id > $2 ORDER BY id LIMIT $3",
            panel_id,
            after,
            limit,
            |r| Ok(sqlx::FromRow::from_row(r)?),
            |c: &StatusChange| c.id.clone(),
        )
        .await
    }

    // --- figures ---

    /// Sets a character's strokes on a panel, creating the figure if needed, and says whether they
    /// can be read. The estimated pose is kept until a new estimate replaces it; strokes that
    /// cannot be read hold none. Malformed strokes are refused and change nothing
    /// ([`StoreError::Strokes`] names the stroke and point).
    pub async fn put_figure(
        &self,
        panel_id: &str,
        character_id: &str,
        strokes: &serde_json::Value,
    ) -> Result<FigurePut> {
        let p = self.panel(panel_id).await?;
        let c_project = self.project_of(Owned::Character(character_id)).await;
        if c_project.ok().as_deref() != Some(p.project_id.as_str()) {
            return Err(StoreError::Invalid(format!(
                "character {character_id} is not in this project"
            )));
        }
        let Some(strokes) = strokes.as_array() else {
            return Err(StoreError::Invalid(
                "strokes must be a list of strokes".into(),
            ));
        };
        let stored = StoredStrokes::checked(strokes)?;
        let at = now();
        let mut tx = self.begin_write().await?;
        let readable = upsert_strokes(&mut tx, panel_id, character_id, &stored, &at).await?;
        self.bump(
            &mut tx,
            &p.storyboard_id,
            Event::figure(panel_id, character_id),
        )
        .await?;
        tx.commit().await?;
        Ok(FigurePut {
            figure: self.figure(panel_id, character_id).await?,
            readable,
        })
    }

    /// Adds one stroke (a sketch JSON stroke carrying a client-chosen string `id`) to a figure,
    /// creating the figure if needed; refused, changing nothing, when the figure would hold more
    /// strokes or points than one sketch may. Stroke edits commute: an id already present, or removed
    /// before (a tombstone, see [`Store::remove_stroke`]), changes nothing. The revision is raised
    /// and logged either way, so the operation is acknowledged like any other. Returns the figure
    /// as it now is (none when it does not exist), whether the strokes changed, and if so whether
    /// they can now be read.
    pub async fn add_stroke(
        &self,
        panel_id: &str,
        character_id: &str,
        stroke: &serde_json::Value,
    ) -> Result<StrokeEdit> {
        let stroke_id = stroke_id_of(stroke)?;
        let p = self.figure_target(panel_id, character_id).await?;
        let at = now();
        let mut tx = self.begin_write().await?;
        // Raising the revision first takes the storyboard's row lock (PostgreSQL) or the write
        // lock (SQLite), so the read-modify-write of the strokes below is serialised.
        self.bump(
            &mut tx,
            &p.storyboard_id,
            Event::figure(panel_id, character_id),
        )
        .await?;
        let removed: Option<i64> = sqlx::query_scalar(
            "SELECT 1 FROM figure_stroke_tombstones WHERE panel_id = $1 AND character_id = $2 AND stroke_id = $3",
        )
        .bind(panel_id)
        .bind(character_id)
        .bind(&stroke_id)
        .fetch_optional(&mut *tx)
        .await?;
        let mut strokes = current_strokes(&mut tx, panel_id, character_id).await?;
        let present = strokes
            .iter()
            .any(|s| s.get("id").and_then(|v| v.as_str()) == Some(stroke_id.as_str()));
        let changed = removed.is_none() && !present;
        let mut readable = false;
        if changed {
            // A figure holds what one sketch may (a figure of more could never be estimated).
            use ekonte_pose::sketch::{MAX_POINTS, MAX_STROKES};
            if strokes.len() >= MAX_STROKES {
                return Err(StoreError::Invalid(format!(
                    "the figure already has {} strokes, the most one figure holds: erase some before drawing more",
                    strokes.len()
                )));
            }
            let points = |s: &serde_json::Value| {
                s.get("points")
                    .and_then(|p| p.as_array())
                    .map_or(0, |p| p.len())
            };
            let total = strokes.iter().map(points).sum::<usize>() + points(stroke);
            if total > MAX_POINTS {
                return Err(StoreError::Invalid(format!(
                    "the figure would hold {total} points, more than the {MAX_POINTS} one figure holds: erase some strokes before drawing more"
                )));
            }
            strokes.push(stroke.clone());
            let stored = StoredStrokes::of(&strokes);
            readable = upsert_strokes(&mut tx, panel_id, character_id, &stored, &at).await?;
        }
        tx.commit().await?;
        Ok(StrokeEdit {
            figure: self.figure_if_any(panel_id, character_id).await?,
            changed,
            readable,
        })
    }

    /// Removes the stroke `stroke_id` from a figure and remembers the removal (a tombstone), so
    /// that an add of the same id arriving later stays removed. Removing an unknown id changes no
    /// strokes (but leaves the tombstone). Returns the figure as it now is, whether its strokes
    /// changed, and if so whether they can now be read.
    pub async fn remove_stroke(
        &self,
        panel_id: &str,
        character_id: &str,
        stroke_id: &str,
    ) -> Result<StrokeEdit> {
        check_stroke_id(stroke_id)?;
        let p = self.figure_target(panel_id, character_id).await?;
        let at = now();
        let mut tx = self.begin_write().await?;
        self.bump(
            &mut tx,
            &p.storyboard_id,
            Event::figure(panel_id, character_id),
        )
        .await?;
        sqlx::query(
            "INSERT INTO figure_stroke_tombstones (panel_id, character_id, stroke_id, created_at) VALUES ($1, $2, $3, $4) \
             ON CONFLICT (panel_id, character_id, stroke_id) DO NOTHING",
        )
        .bind(panel_id)
        .bind(character_id)
        .bind(stroke_id)
        .bind(&at)
        .execute(&mut *tx)
        .await?;
        let strokes = current_strokes(&mut tx, panel_id, character_id).await?;
        let kept: Vec<serde_json::Value> = strokes
            .iter()
            .filter(|s| s.get("id").and_then(|v| v.as_str()) != Some(stroke_id))
            .cloned()
            .collect();
        let changed = kept.len() != strokes.len();
        let readable = if changed {
            let stored = StoredStrokes::of(&kept);
            upsert_strokes(&mut tx, panel_id, character_id, &stored, &at).await?
        } else {
            false
        };
        tx.commit().await?;
        Ok(StrokeEdit {
            figure: self.figure_if_any(panel_id, character_id).await?,
            changed,
            readable,
        })
    }

    /// The panel a figure edit targets, after checking the character is in its project.
    async fn figure_target(&self, panel_id: &str, character_id: &str) -> Result<Panel> {
        let p = self.panel(panel_id).await?;
        let c_project = self.project_of(Owned::Character(character_id)).await;
        if c_project.ok().as_deref() != Some(p.project_id.as_str()) {
            return Err(StoreError::Invalid(format!(
                "character {character_id} is not in this project"
            )));
        }
        Ok(p)
    }

    async fn figure_if_any(&self, panel_id: &str, character_id: &str) -> Result<Option<Figure>> {
        match self.figure(panel_id, character_id).await {
            Ok(f) => Ok(Some(f)),
            Err(StoreError::NotFound(_)) => Ok(None),
            Err(e) => Err(e),
        }
    }

    pub async fn figure(&self, panel_id: &str, character_id: &str) -> Result<Figure> {
        let row = sqlx::query(&format!(
            "SELECT {FIGURE_COLUMNS} FROM figures WHERE panel_id = $1 AND character_id = $2"
        ))
        .bind(panel_id)
        .bind(character_id)
        .fetch_optional(&mut *self.conn().await?)
        .await?
        .ok_or(StoreError::NotFound("figure"))?;
        figure_from_row(&row)
    }

    pub async fn list_figures(&self, panel_id: &str) -> Result<Vec<Figure>> {
        let rows = sqlx::query(&format!(
            "SELECT {FIGURE_COLUMNS} FROM figures WHERE panel_id = $1 ORDER BY id"
        ))
        .bind(panel_id)
        .fetch_all(&mut *self.conn().await?)
        .await?;
        rows.iter().map(figure_from_row).collect()
    }

    /// Every figure of a character, on any panel of its project, the most recently changed
    /// first.
    pub async fn list_character_figures(&self, character_id: &str) -> Result<Vec<Figure>> {
        let rows = sqlx::query(&format!(
            "SELECT {FIGURE_COLUMNS} FROM figures WHERE character_id = $1 \
             ORDER BY updated_at DESC, id"
        ))
        .bind(character_id)
        .fetch_all(&mut *self.conn().await?)
        .await?;
        rows.iter().map(figure_from_row).collect()
    }

    /// Stores an estimate (the best pose and its alternatives) on a figure.
    pub async fn set_figure_pose(
        &self,
        panel_id: &str,
        character_id: &str,
        pose: &serde_json::Value,
        alternatives: &serde_json::Value,
    ) -> Result<Figure> {
        let mut tx = self.begin_write().await?;
        if !self
            .write_estimate(&mut tx, panel_id, character_id, pose, alternatives, 0)
            .await?
        {
            return Err(StoreError::NotFound("figure"));
        }
        tx.commit().await?;
        self.figure(panel_id, character_id).await
    }

    /// Stores an estimate only if the figure's strokes are still those it was made from; returns
    /// false (storing nothing) when they changed meanwhile (a newer estimate is on its way).
    /// With `keep_choice` (the same strokes read again, through another camera or on another
    /// build), a reading someone picked ([`Store::choose_alternative`], a limb flipped) stays
    /// picked: of the new readings and those in `keep_choice` (the pick read again, kept as the
    /// last alternative if it is the one), the one that stands for it
    /// ([`ekonte_pose::nearest_reading`]) is chosen, its limbs flipped as picked; otherwise, and
    /// with `None`, the best is.
    pub async fn set_figure_pose_if_current(
        &self,
        panel_id: &str,
        character_id: &str,
        fingerprint: &str,
        pose: &serde_json::Value,
        alternatives: &serde_json::Value,
        keep_choice: Option<&[serde_json::Value]>,
    ) -> Result<bool> {
        self.estimate_if_current(
            panel_id,
            character_id,
            fingerprint,
            Some((pose, alternatives, keep_choice)),
        )
        .await
    }

    /// Empties a figure's estimate (no pose, no alternatives) if its strokes are still those of
    /// `fingerprint`, whose estimate failed: the pose read from earlier strokes no longer stands
    /// for the drawing. False (changing nothing) when they changed meanwhile.
    pub async fn clear_figure_pose_if_current(
        &self,
        panel_id: &str,
        character_id: &str,
        fingerprint: &str,
    ) -> Result<bool> {
        self.estimate_if_current(panel_id, character_id, fingerprint, None)
            .await
    }

    /// Writes an estimate, or empties it (`None`), if the figure's strokes have `fingerprint`.
    async fn estimate_if_current(
        &self,
        panel_id: &str,
        character_id: &str,
        fingerprint: &str,
        estimate: Option<(
            &serde_json::Value,
            &serde_json::Value,
            Option<&[serde_json::Value]>,
        )>,
    ) -> Result<bool> {
        let mut tx = self.begin_write().await?;
        let row = sqlx::query(&format!(
            "SELECT {FIGURE_COLUMNS} FROM figures WHERE panel_id = $1 AND character_id = $2"
        ))
        .bind(panel_id)
        .bind(character_id)
        .fetch_optional(&mut *tx)
        .await?;
        let Some(row) = row else {
            return Err(StoreError::NotFound("figure"));
        };
        let figure = figure_from_row(&row)?;
        if strokes_fingerprint(&figure.strokes) != fingerprint {
            return Ok(false);
        }
        match estimate {
            Some((pose, alternatives, keep_choice)) => {
                let carried = keep_choice
                    .and_then(|re_read| carried_choice(&figure, pose, alternatives, re_read));
                let (pose, chosen, alternatives) = match &carried {
                    Some((pose, chosen, alternatives)) => (pose, *chosen, alternatives),
                    None => (pose, 0, alternatives),
                };
                self.write_estimate(&mut tx, panel_id, character_id, pose, alternatives, chosen)
                    .await?;
            }
            None => {
                let sb = panel_storyboard(&mut tx, panel_id).await?;
                drop_estimate(&mut tx, panel_id, character_id).await?;
                self.bump(&mut tx, &sb, Event::figure(panel_id, character_id))
                    .await?;
            }
        }
        tx.commit().await?;
        Ok(true)
    }

    /// Writes an estimate (pose, alternatives, which of them is chosen) on a figure in `tx`,
    /// logging the change; false when there is no such figure.
    async fn write_estimate(
        &self,
        tx: &mut Tx,
        panel_id: &str,
        character_id: &str,
        pose: &serde_json::Value,
        alternatives: &serde_json::Value,
        chosen: i64,
    ) -> Result<bool> {
        let sb = panel_storyboard(tx, panel_id).await?;
        let done = sqlx::query(
            "UPDATE figures SET pose = $1, alternatives = $2, chosen = $3, updated_at = $4 WHERE panel_id = $5 AND character_id = $6",
        )
        .bind(to_json(pose))
        .bind(to_json(alternatives))
        .bind(chosen)
        .bind(now())
        .bind(panel_id)
        .bind(character_id)
        .execute(&mut **tx)
        .await?;
        if done.rows_affected() == 0 {
            return Ok(false);
        }
        self.bump(tx, &sb, Event::figure(panel_id, character_id))
            .await?;
        Ok(true)
    }

    /// Replaces a figure's chosen pose (after a limb flip), keeping its alternatives.
    pub async fn replace_figure_pose(
        &self,
        panel_id: &str,
        character_id: &str,
        pose: &serde_json::Value,
    ) -> Result<Figure> {
        let mut tx = self.begin_write().await?;
        let sb = panel_storyboard(&mut tx, panel_id).await?;
        let done = sqlx::query("UPDATE figures SET pose = $1, updated_at = $2 WHERE panel_id = $3 AND character_id = $4")
            .bind(to_json(pose))
            .bind(now())
            .bind(panel_id)
            .bind(character_id)
            .execute(&mut *tx)
            .await?;
        if done.rows_affected() == 0 {
            return Err(StoreError::NotFound("figure"));
        }
        self.bump(&mut tx, &sb, Event::figure(panel_id, character_id))
            .await?;
        tx.commit().await?;
        self.figure(panel_id, character_id).await
    }

    /// Picks one of a figure's alternatives as its pose.
    pub async fn choose_alternative(
        &self,
        panel_id: &str,
        character_id: &str,
        index: i64,
    ) -> Result<Figure> {
        let f = self.figure(panel_id, character_id).await?;
        let alts = f.alternatives.as_array().cloned().unwrap_or_default();
        let Some(alt) = usize::try_from(index).ok().and_then(|i| alts.get(i)) else {
            return Err(StoreError::Invalid(format!(
                "alternative {index} does not exist (the figure has {})",
                alts.len()
            )));
        };
        let pose = match &f.pose {
            Some(estimate) => pose_of_reading(estimate, alt),
            None => alt.clone(),
        };
        let mut tx = self.begin_write().await?;
        let sb = panel_storyboard(&mut tx, panel_id).await?;
        sqlx::query("UPDATE figures SET pose = $1, chosen = $2, updated_at = $3 WHERE id = $4")
            .bind(to_json(&pose))
            .bind(index)
            .bind(now())
            .bind(&f.id)
            .execute(&mut *tx)
            .await?;
        self.bump(&mut tx, &sb, Event::figure(panel_id, character_id))
            .await?;
        tx.commit().await?;
        self.figure(panel_id, character_id).await
    }

    pub async fn delete_figure(&self, panel_id: &str, character_id: &str) -> Result<()> {
        let mut tx = self.begin_write().await?;
        let sb = panel_storyboard(&mut tx, panel_id).await?;
        let done = sqlx::query("DELETE FROM figures WHERE panel_id = $1 AND character_id = $2")
            .bind(panel_id)
            .bind(character_id)
            .execute(&mut *tx)
            .await?;
        if done.rows_affected() == 0 {
            return Err(StoreError::NotFound("figure"));
        }
        self.bump(
            &mut tx,
            &sb,
            Event::figure(panel_id, character_id).deleted(),
        )
        .await?;
        tx.commit().await?;
        Ok(())
    }

    // --- timeline clips ---

    async fn check_clip(&self, panel: &Panel, fields: &ClipFields) -> Result<()> {
        let c_project = self
            .project_of(Owned::Character(&fields.character_id))
            .await;
        if c_project.ok().as_deref() != Some(panel.project_id.as_str()) {
            return Err(StoreError::Invalid(format!(
                "character {} is not in this project",
                fields.character_id
            )));
        }
        if fields.end_frame <= fields.start_frame {
            return Err(StoreError::Invalid(
                "end_frame must be after start_frame".into(),
            ));
        }
        if fields.end_frame.get() > panel.duration_frames {
            return Err(StoreError::Invalid(format!(
                "end_frame {} is past the panel's end ({} frames)",
                fields.end_frame.get(),
                panel.duration_frames
            )));
        }
        Ok(())
    }

    pub async fn create_clip(&self, panel_id: &str, fields: &ClipFields) -> Result<TimelineClip> {
        let p = self.panel(panel_id).await?;
        self.check_clip(&p, fields).await?;
        let id = new_id();
        let at = now();
        let mut tx = self.begin_write().await?;
        sqlx::query(&format!(
            "INSERT INTO timeline_clips ({CLIP_COLUMNS}) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $10)"
        ))
        .bind(&id)
        .bind(panel_id)
        .bind(&fields.character_id)
        .bind(fields.start_frame.get())
        .bind(fields.end_frame.get())
        .bind(fields.speed.get())
        .bind(&fields.motion_ref)
        .bind(fields.variation_seed)
        .bind(fields.variation_amount.get())
        .bind(&at)
        .execute(&mut *tx)
        .await?;
        self.bump(&mut tx, &p.storyboard_id, Event::clip(&id, panel_id))
            .await?;
        tx.commit().await?;
        self.clip(&id).await
    }

    pub async fn clip(&self, id: &str) -> Result<TimelineClip> {
        let row = sqlx::query(&format!(
            "SELECT {CLIP_COLUMNS} FROM timeline_clips WHERE id = $1"
        ))
        .bind(id)
        .fetch_optional(&mut *self.conn().await?)
        .await?
        .ok_or(StoreError::NotFound("timeline clip"))?;
        clip_from_row(&row)
    }

    pub async fn list_clips(&self, panel_id: &str) -> Result<Vec<TimelineClip>> {
        let rows = sqlx::query(&format!(
            "SELECT {CLIP_COLUMNS} FROM timeline_clips WHERE panel_id = $1 ORDER BY start_frame, id"
        ))
        .bind(panel_id)
        .fetch_all(&mut *self.conn().await?)
        .await?;
        rows.iter().map(clip_from_row).collect()
    }

    pub async fn update_clip(&self, id: &str, fields: &ClipFields) -> Result<TimelineClip> {
        let c = self.clip(id).await?;
        let p = self.panel(&c.panel_id).await?;
        self.check_clip(&p, fields).await?;
        let mut tx = self.begin_write().await?;
        sqlx::query(
            "UPDATE timeline_clips SET character_id = $1, start_frame = $2, end_frame = $3, speed = $4, motion_ref = $5, \
             variation_seed = $6, variation_amount = $7, updated_at = $8 WHERE id = $9",
        )
        .bind(&fields.character_id)
        .bind(fields.start_frame.get())
        .bind(fields.end_frame.get())
        .bind(fields.speed.get())
        .bind(&fields.motion_ref)
        .bind(fields.variation_seed)
        .bind(fields.variation_amount.get())
        .bind(now())
        .bind(id)
        .execute(&mut *tx)
        .await?;
        self.bump(&mut tx, &p.storyboard_id, Event::clip(id, &c.panel_id))
            .await?;
        tx.commit().await?;
        self.clip(id).await
    }

    pub async fn delete_clip(&self, id: &str) -> Result<()> {
        let c = self.clip(id).await?;
        let mut tx = self.begin_write().await?;
        let sb = panel_storyboard(&mut tx, &c.panel_id).await?;
        sqlx::query("DELETE FROM timeline_clips WHERE id = $1")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        self.bump(&mut tx, &sb, Event::clip(id, &c.panel_id).deleted())
            .await?;
        tx.commit().await?;
        Ok(())
    }
}

/// Longest client-chosen stroke id.
pub const MAX_STROKE_ID: usize = 100;

fn check_stroke_id(id: &str) -> Result<()> {
    if id.is_empty() || id.len() > MAX_STROKE_ID {
        return Err(StoreError::Invalid(format!(
            "stroke id must be 1–{MAX_STROKE_ID} characters"
        )));
    }
    Ok(())
}

/// The `id` string of a stroke to add.
fn stroke_id_of(stroke: &serde_json::Value) -> Result<String> {
    let id = stroke
        .get("id")
        .and_then(|v| v.as_str())
        .ok_or_else(|| StoreError::Invalid("stroke.id: a string is required".into()))?;
    check_stroke_id(id)?;
    Ok(id.to_string())
}

/// A figure's strokes inside a write transaction (empty when it has no figure yet).
async fn current_strokes(
    tx: &mut crate::WriteTx,
    panel_id: &str,
    character_id: &str,
) -> Result<Vec<serde_json::Value>> {
    let text: Option<String> =
        sqlx::query_scalar("SELECT strokes FROM figures WHERE panel_id = $1 AND character_id = $2")
            .bind(panel_id)
            .bind(character_id)
            .fetch_optional(&mut **tx)
            .await?;
    Ok(match text {
        Some(t) => match from_json::<serde_json::Value>(&t)? {
            serde_json::Value::Array(a) => a,
            _ => Vec::new(),
        },
        None => Vec::new(),
    })
}

/// A figure's strokes ready to store: their JSON, and whether they can be read
/// ([`strokes_readable`]). Both take time on a large figure (some 12 ms each at 100,000 points,
/// the most a figure holds), so a write that replaces the strokes works them out before it opens
/// its transaction; a stroke edit, whose strokes are the row's as its transaction reads them,
/// works them out inside.
struct StoredStrokes {
    json: String,
    readable: bool,
}

impl StoredStrokes {
    fn of(strokes: &[serde_json::Value]) -> StoredStrokes {
        StoredStrokes {
            json: to_json(&strokes),
            readable: strokes_readable(strokes),
        }
    }

    /// The strokes of a write that replaces a figure's, refused when one is malformed (not a
    /// stroke, a point that is not two finite numbers inside the image, an unknown part).
    /// Strokes that are well formed but not a readable figure (none, a dot, a figure too small)
    /// are stored all the same, and hold no pose.
    fn checked(strokes: &[serde_json::Value]) -> Result<StoredStrokes> {
        use serde::Deserialize;
        let parsed = strokes
            .iter()
            .enumerate()
            .map(|(i, s)| {
                ekonte_pose::sketch::StrokeJson::deserialize(s)
                    .map_err(|e| StoreError::Invalid(format!("strokes[{i}]: {e}")))
            })
            .collect::<Result<Vec<_>>>()?;
        let readable = readability(parsed).map_err(StoreError::Strokes)?;
        Ok(StoredStrokes {
            json: to_json(&strokes),
            readable,
        })
    }
}

/// Writes a figure's strokes (creating the figure if needed) and says whether they can be read
/// ([`strokes_readable`]); strokes that cannot hold no pose.
async fn upsert_strokes(
    tx: &mut crate::WriteTx,
    panel_id: &str,
    character_id: &str,
    strokes: &StoredStrokes,
    at: &str,
) -> Result<bool> {
    sqlx::query(
        "INSERT INTO figures (id, panel_id, character_id, strokes, alternatives, chosen, created_at, updated_at) \
         VALUES ($1, $2, $3, $4, '[]', 0, $5, $5) \
         ON CONFLICT (panel_id, character_id) DO UPDATE SET strokes = excluded.strokes, updated_at = excluded.updated_at",
    )
    .bind(new_id())
    .bind(panel_id)
    .bind(character_id)
    .bind(&strokes.json)
    .bind(at)
    .execute(&mut **tx)
    .await?;
    // A pose read from strokes that are no longer there would stand for a drawing nobody sees (in
    // the board's thumbnail, in the animatic): strokes that cannot be read hold none.
    if !strokes.readable {
        drop_estimate(tx, panel_id, character_id).await?;
    }
    Ok(strokes.readable)
}

/// Empties a figure's estimate: no pose, no alternatives.
async fn drop_estimate(tx: &mut Tx, panel_id: &str, character_id: &str) -> Result<()> {
    sqlx::query(
        "UPDATE figures SET pose = NULL, alternatives = '[]', chosen = 0, updated_at = $1 WHERE panel_id = $2 AND character_id = $3",
    )
    .bind(now())
    .bind(panel_id)
    .bind(character_id)
    .execute(&mut **tx)
    .await?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ekonte_motion::{Joint, JointPositions};
    use nalgebra::Vector3;
    use serde_json::json;

    /// A body 4 m in front of the camera, its left forearm turned `a` radians toward the camera
    /// from hanging straight down (away for a < 0).
    fn body(a: f64) -> JointPositions {
        let mut j = JointPositions(std::array::from_fn(|k| {
            Vector3::new(0.1 * k as f64, 0.05 * k as f64, -4.0)
        }));
        j.set(
            Joint::WristL,
            j.get(Joint::ElbowL) + Vector3::new(0.0, -a.cos(), a.sin()) * 0.25,
        );
        j
    }

    fn reading(j: &JointPositions, score: f64) -> serde_json::Value {
        json!({"joints": j, "score": score})
    }

    fn figure(pose: &serde_json::Value, alternatives: &[serde_json::Value], chosen: i64) -> Figure {
        Figure {
            id: "f".into(),
            panel_id: "p".into(),
            character_id: "c".into(),
            strokes: json!([]),
            pose: Some(pose.clone()),
            alternatives: serde_json::Value::Array(alternatives.to_vec()),
            chosen,
            created_at: String::new(),
            updated_at: String::new(),
        }
    }

    #[test]
    fn a_pick_carries_over_to_the_new_reading_that_stands_for_it() {
        // Known answer: readings with the left forearm turned 0.4 rad toward the camera, 0.4
        // away and 1.2 toward it; read again (through another lens, say), each 0.02 rad further.
        let (a, b, c) = (body(0.4), body(-0.4), body(1.2));
        let again = |t: f64| body(t + 0.02);
        let before = [reading(&a, 0.6), reading(&b, 0.3), reading(&c, 0.1)];
        let pose = json!({"joints": again(0.4), "score": 0.5, "reprojection_error_px": 1.0});
        let after = json!([
            reading(&again(0.4), 0.5),
            reading(&again(-0.4), 0.4),
            reading(&again(1.2), 0.1)
        ]);
        // The best as read: nothing picked, nothing carried.
        let best = figure(&before[0], &before, 0);
        assert!(picked_reading(&best).is_none());
        assert!(carried_choice(&best, &pose, &after, &[]).is_none());
        // The second picked: the second again, as the alternative is stored.
        let second = figure(&before[1], &before, 1);
        let (stored, chosen, alts) = carried_choice(&second, &pose, &after, &[]).unwrap();
        assert_eq!(chosen, 1);
        assert_eq!(stored, after[1]);
        assert_eq!(alts, after);
        // The best picked with its forearm turned as the third reading's: the third, as read.
        let flipped = figure(&reading(&c, 0.6), &before, 0);
        assert_eq!(picked_reading(&flipped), Some(c));
        let (_, chosen, _) = carried_choice(&flipped, &pose, &after, &[]).unwrap();
        assert_eq!(chosen, 2);
        // A re-read pick nearer than any new reading is kept, offered last; a farther one is not
        // offered.
        let odd = body(-1.3);
        let picked_odd = figure(&reading(&odd, 0.1), &before, 2);
        let re_read = [reading(&body(-1.29), 0.05)];
        let (stored, chosen, alts) = carried_choice(&picked_odd, &pose, &after, &re_read).unwrap();
        assert_eq!(chosen, 3);
        assert_eq!(stored, re_read[0]);
        assert_eq!(alts.as_array().unwrap().len(), 4);
        assert_eq!(alts[3], re_read[0]);
        let far = [reading(&body(0.6), 0.05)];
        let (_, chosen, alts) = carried_choice(&picked_odd, &pose, &after, &far).unwrap();
        assert!(chosen < 3);
        assert_eq!(alts, after);
        // Kept as the best, the stored pose is the estimate's own, with all its fields.
        let (stored, chosen, _) =
            carried_choice(&figure(&reading(&a, 0.6), &before, 1), &pose, &after, &[]).unwrap();
        assert_eq!(chosen, 0);
        assert_eq!(stored["reprojection_error_px"], 1.0);
    }
}
