//! The kinds of job, each a [`JobHandler`].

use crate::{JobContext, JobError, JobHandler, Registry};
use ekonte_pose::estimate::Alternative;
use ekonte_store::motion::LibraryCache;
use futures::future::BoxFuture;
use serde::Deserialize;
use std::sync::Arc;

/// `noop`: does nothing but wait and report progress; its effect (one row) commits in the same
/// transaction that completes it. Payload: `{"sleep_ms": N?, "fail": bool?}`; a failing no-op
/// always fails, to exercise retries.
pub struct Noop;

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct NoopPayload {
    #[serde(default)]
    pub sleep_ms: u64,
    #[serde(default)]
    pub fail: bool,
}

impl JobHandler for Noop {
    fn run(&self, ctx: JobContext) -> BoxFuture<'static, Result<serde_json::Value, JobError>> {
        Box::pin(async move {
            let p: NoopPayload = serde_json::from_value(ctx.job.payload.clone())
                .map_err(|e| JobError::Permanent(format!("bad noop payload: {e}")))?;
            let steps = 10u64;
            for i in 0..steps {
                if p.sleep_ms > 0 {
                    tokio::time::sleep(std::time::Duration::from_millis(p.sleep_ms / steps)).await;
                }
                if ctx.should_stop() {
                    return Err(JobError::Permanent("stopped".into()));
                }
                ctx.progress(
                    (i + 1) as f64 / steps as f64,
                    format!("step {} of {steps}", i + 1),
                );
            }
            if p.fail {
                return Err(JobError::Retry("this no-op job was asked to fail".into()));
            }
            let result = serde_json::json!({"ok": true});
            if !ctx
                .store
                .complete_noop_job(&ctx.job.id, &ctx.worker_id, &result)
                .await?
            {
                tracing::info!("no-op finished after losing its lease; no effect recorded");
            }
            Ok(result)
        })
    }

    fn completes_itself(&self) -> bool {
        true
    }
}

/// `motion.import`: BVH files into a project's library. Every file is parsed and retargeted
/// first (off the async threads); only if all succeed are the clips stored — replacing what an
/// earlier run of the same job stored — and the project's library rebuilt and segmented.
/// Payload: `{"files": [{"name": "walk.bvh", "bvh": "HIERARCHY …"}, …]}`.
pub struct MotionImport {
    pub libraries: LibraryCache,
}

#[derive(Deserialize)]
struct ImportFile {
    name: String,
    bvh: String,
}

#[derive(Deserialize)]
struct ImportPayload {
    files: Vec<ImportFile>,
}

impl JobHandler for MotionImport {
    fn run(&self, ctx: JobContext) -> BoxFuture<'static, Result<serde_json::Value, JobError>> {
        let libraries = self.libraries.clone();
        Box::pin(async move {
            let project = ctx
                .job
                .project_id
                .clone()
                .ok_or_else(|| JobError::Permanent("an import needs a project".into()))?;
            let p: ImportPayload = serde_json::from_value(ctx.job.payload.clone())
                .map_err(|e| JobError::Permanent(format!("bad import payload: {e}")))?;
            let total = p.files.len().max(1);
            let mut clips = Vec::new();
            let mut reports = Vec::new();
            for (i, f) in p.files.into_iter().enumerate() {
                if ctx.should_stop() {
                    return Err(JobError::Permanent("stopped".into()));
                }
                ctx.progress(
                    0.8 * i as f64 / total as f64,
                    format!("importing {}", f.name),
                );
                let name = f.name.clone();
                let imported = tokio::task::spawn_blocking(move || {
                    ekonte_motion::retarget::import_bvh_text(&f.bvh, &f.name)
                })
                .await
                .map_err(|e| JobError::Retry(format!("import stopped: {e}")))?;
                let (clip, report) = imported.map_err(|e| JobError::Permanent(e.to_string()))?;
                reports.push(serde_json::json!({"file": name, "frames": clip.poses.len(), "fps": clip.fps, "residual_m": report.residual_mean_m, "family": format!("{:?}", report.family)}));
                clips.push((name, clip));
            }
            ctx.progress(0.85, "storing clips");
            let stored = ctx
                .store
                .replace_import(Some(&project), &ctx.job.id, &clips)
                .await?;
            ctx.progress(0.9, "segmenting the library");
            let library = libraries.for_project(&ctx.store, &project).await?;
            Ok(serde_json::json!({
                "clips": stored.iter().map(|c| &c.id).collect::<Vec<_>>(),
                "files": reports,
                "library_segments": library.library.segments.len(),
            }))
        })
    }
}

/// `pose.estimate`: a figure's strokes become its 3D pose and ranked alternatives, stored on the
/// figure — unless its strokes changed since the job was made, when a newer job will do it.
/// Payload: `{"panel_id", "character_id", "fingerprint", "keep_choice"}` (the fingerprint of the
/// strokes to estimate; `keep_choice` when they are read again after a camera, build or height change,
/// so that the reading someone picked stays picked).
pub struct PoseEstimate {
    pub libraries: LibraryCache,
}

#[derive(Deserialize)]
struct PosePayload {
    panel_id: String,
    character_id: String,
    fingerprint: String,
    /// The same strokes read again (another camera, build or height): keep what was picked.
    #[serde(default)]
    keep_choice: bool,
}

impl JobHandler for PoseEstimate {
    fn run(&self, ctx: JobContext) -> BoxFuture<'static, Result<serde_json::Value, JobError>> {
        let libraries = self.libraries.clone();
        Box::pin(async move {
            use ekonte_store::boards::{figure_sketch, strokes_fingerprint};
            let p: PosePayload = serde_json::from_value(ctx.job.payload.clone())
                .map_err(|e| JobError::Permanent(format!("bad pose.estimate payload: {e}")))?;
            let figure = ctx.store.figure(&p.panel_id, &p.character_id).await?;
            if strokes_fingerprint(&figure.strokes) != p.fingerprint {
                return Ok(
                    serde_json::json!({"skipped": "the strokes changed; a newer estimate follows"}),
                );
            }
            let panel = ctx.store.panel(&p.panel_id).await?;
            ctx.progress(0.1, "loading the motion library");
            let kit = libraries.for_project(&ctx.store, &panel.project_id).await?;
            let strokes = serde_json::from_value(figure.strokes.clone())
                .map_err(|e| JobError::Permanent(format!("stored strokes are unreadable: {e}")))?;
            let raw = figure_sketch(strokes, &panel.camera);
            // Read on the character's build (its body, or its limbs' scales), at its height.
            let proportions = ctx.store.character(&p.character_id).await?.proportions;
            let (factors, height) = (proportions.body_factors(), proportions.height_m);
            // Read again after a camera, build or height change, the reading someone picked is read
            // again too (refined against the drawing as the best reading reads it), so that it
            // can stay picked where none of the new readings stands for it.
            let picked = p
                .keep_choice
                .then(|| ekonte_store::boards::picked_reading(&figure))
                .flatten();
            ctx.progress(0.3, "estimating");
            let estimate = tokio::task::spawn_blocking(move || {
                let sketch = ekonte_pose::Sketch::validate(raw)?;
                kit.estimator.on_factors(&factors).estimate_at_height(
                    &sketch,
                    height,
                    picked.as_slice(),
                )
            })
            .await
            .map_err(|e| JobError::Retry(format!("estimation stopped: {e}")))?;
            let (estimate, probed) = match estimate {
                Ok(estimate) => estimate,
                Err(e) => {
                    // The drawing as it now is cannot be read: the pose read from earlier strokes
                    // no longer stands for it (in the thumbnail, in the animatic).
                    ctx.store
                        .clear_figure_pose_if_current(&p.panel_id, &p.character_id, &p.fingerprint)
                        .await?;
                    return Err(JobError::Permanent(e.to_string()));
                }
            };
            let pose =
                serde_json::to_value(&estimate).map_err(|e| JobError::Permanent(e.to_string()))?;
            // The alternatives a person picks from: the best reading first, then the others.
            let alternatives: Vec<Alternative> = std::iter::once(estimate.best())
                .chain(estimate.alternatives.iter().cloned())
                .collect();
            // The pick read again, scored by its share beside the readings returned (the best
            // one's probe is the first), fitted to the drawing's lines as the best reading is.
            // Read as before at another size (the character's height alone changed), the pick
            // is itself at that size, exactly: refitted, it would drift a little each time.
            let now: Vec<ekonte_motion::JointPositions> =
                alternatives.iter().map(|a| a.joints).collect();
            let before = ekonte_store::boards::stored_readings(&figure);
            let resized_pick = picked
                .zip(ekonte_pose::common_scale(&before, &now))
                .and_then(|(pick, s)| {
                    let mut was: Alternative = serde_json::from_value(figure.pose.clone()?).ok()?;
                    was.joints = ekonte_motion::JointPositions(pick.0.map(|q| q * s));
                    Some(was)
                });
            let re_read: Vec<Alternative> = match (resized_pick, probed.as_slice()) {
                (Some(pick), _) => vec![pick],
                (None, [best, pick, ..]) => {
                    let weight = (-(pick.cost - best.cost).max(0.0) / 2.0).exp();
                    let total = 1.0 / estimate.score.max(1e-12);
                    vec![Alternative {
                        joints: pick.joints,
                        score: weight / (total + weight),
                        reprojection_error_px: pick.reprojection_px,
                        inferred: estimate.inferred.clone(),
                    }]
                }
                (None, _) => Vec::new(),
            };
            let json = |v: &[Alternative]| {
                serde_json::to_value(v).map_err(|e| JobError::Permanent(e.to_string()))
            };
            let (alternatives, re_read) = (json(&alternatives)?, json(&re_read)?);
            let re_read = re_read.as_array().cloned().unwrap_or_default();
            let stored = ctx
                .store
                .set_figure_pose_if_current(
                    &p.panel_id,
                    &p.character_id,
                    &p.fingerprint,
                    &pose,
                    &alternatives,
                    p.keep_choice.then_some(re_read.as_slice()),
                )
                .await?;
            Ok(serde_json::json!({
                "stored": stored,
                "reprojection_error_px": estimate.reprojection_error_px,
                "alternatives": estimate.alternatives.len(),
                "low_confidence": estimate.low_confidence,
            }))
        })
    }
}

/// The most of a character's drawings `character.body` reads its build from (the most recently
/// changed): each is read some 33 times in the search.
pub const MAX_BODY_DRAWINGS: usize = 32;

/// `character.body`: a character's build read from its drawings on every panel of its project
/// (`Estimator::read_body_of`: the one body whose readings of them all cost least), stored as its
/// `proportions.body`, and each of its readable figures estimated again on it (a `pose.estimate`
/// job each). Payload: `{"character_id"}`.
pub struct CharacterBody {
    pub libraries: LibraryCache,
}

#[derive(Deserialize)]
struct CharacterBodyPayload {
    character_id: String,
}

impl JobHandler for CharacterBody {
    fn run(&self, ctx: JobContext) -> BoxFuture<'static, Result<serde_json::Value, JobError>> {
        let libraries = self.libraries.clone();
        Box::pin(async move {
            use ekonte_store::boards::{figure_sketch, pose_reestimate_job};
            let p: CharacterBodyPayload = serde_json::from_value(ctx.job.payload.clone())
                .map_err(|e| JobError::Permanent(format!("bad character.body payload: {e}")))?;
            let character = ctx.store.character(&p.character_id).await?;
            let figures: Vec<_> = ctx
                .store
                .list_character_figures(&p.character_id)
                .await?
                .into_iter()
                .filter(|f| f.readable())
                .collect();
            let mut sketches = Vec::new();
            let mut panels = Vec::new();
            for f in figures.iter().take(MAX_BODY_DRAWINGS) {
                let panel = ctx.store.panel(&f.panel_id).await?;
                let strokes = serde_json::from_value(f.strokes.clone()).map_err(|e| {
                    JobError::Permanent(format!("stored strokes are unreadable: {e}"))
                })?;
                if let Ok(s) = ekonte_pose::Sketch::validate(figure_sketch(strokes, &panel.camera))
                {
                    sketches.push(s);
                }
                panels.push(panel);
            }
            if sketches.is_empty() {
                return Err(JobError::Permanent(format!(
                    "no drawing of {} can be read yet: draw the character on a panel first",
                    character.name
                )));
            }
            ctx.progress(0.1, "loading the motion library");
            let kit = libraries
                .for_project(&ctx.store, &character.project_id)
                .await?;
            let drawings = sketches.len();
            ctx.progress(
                0.2,
                format!(
                    "reading the build from {drawings} drawing{}",
                    if drawings == 1 { "" } else { "s" }
                ),
            );
            let factors = tokio::task::spawn_blocking(move || {
                kit.estimator.reading_bodies().read_body_of(&sketches)
            })
            .await
            .map_err(|e| JobError::Retry(format!("reading the build stopped: {e}")))?
            .map_err(|e| JobError::Permanent(e.to_string()))?;
            // The proportions as they are now (a change since the job started is kept).
            let now = ctx.store.character(&p.character_id).await?;
            let proportions = ekonte_store::domain::Proportions {
                body: Some(ekonte_store::domain::Build(factors)),
                ..now.proportions
            };
            let stored = ctx
                .store
                .update_character(&p.character_id, None, None, Some(&proportions))
                .await?;
            let mut estimates = Vec::new();
            if now.proportions.body_factors() != proportions.body_factors() {
                // The figures as they are now: one whose strokes changed while the build was
                // read is estimated from its new strokes, on the new build.
                let figures = ctx.store.list_character_figures(&p.character_id).await?;
                for f in figures.iter().filter(|f| f.readable()) {
                    let panel = match panels.iter().find(|panel| panel.id == f.panel_id) {
                        Some(panel) => panel.clone(),
                        None => ctx.store.panel(&f.panel_id).await?,
                    };
                    let mut job = pose_reestimate_job(f, &panel);
                    job.created_by = ctx.job.created_by.clone();
                    estimates.push(ctx.store.enqueue(job).await?.id);
                }
            }
            Ok(serde_json::json!({
                "body": stored.proportions.body,
                "drawings": drawings,
                "estimates": estimates,
            }))
        })
    }
}

/// `motion.generate`: a storyboard's (or one panel's) motion. Each figure's estimated pose is a
/// key, moved from its panel's camera space into the world; each character's timeline bar on a
/// panel says when its move starts and ends; the gaps are filled from the project's library and
/// the result stored (replacing the previous one). A bar whose `motion_ref` is `variation:<id>` adds
/// that variation model's sampled spread (its seed and amount) over the bar, keys kept exact.
/// Payload: `{"storyboard_id", "panel_id"?}`.
pub struct MotionGenerate {
    pub libraries: LibraryCache,
}

#[derive(Deserialize)]
struct GeneratePayload {
    storyboard_id: String,
    #[serde(default)]
    panel_id: Option<String>,
}

/// A pose seen from a panel camera, in world space: p_world = R p_camera + position.
fn camera_to_world(
    joints: &ekonte_motion::JointPositions,
    camera: &ekonte_store::domain::Camera,
) -> ekonte_motion::JointPositions {
    use nalgebra::{Quaternion, UnitQuaternion, Vector3};
    let [x, y, z, w] = camera.orientation;
    let r = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
    let t = Vector3::from(camera.position);
    ekonte_motion::JointPositions(joints.0.map(|p| r * p + t))
}

impl JobHandler for MotionGenerate {
    fn run(&self, ctx: JobContext) -> BoxFuture<'static, Result<serde_json::Value, JobError>> {
        let libraries = self.libraries.clone();
        Box::pin(async move {
            use ekonte_motion::timeline;
            let p: GeneratePayload = serde_json::from_value(ctx.job.payload.clone())
                .map_err(|e| JobError::Permanent(format!("bad motion.generate payload: {e}")))?;
            let sb = ctx.store.storyboard(&p.storyboard_id).await?;
            let fps = ctx.store.project_fps(&sb.project_id).await?;
            let mut panels = ctx.store.all_panels(&sb.id).await?;
            if let Some(only) = &p.panel_id {
                panels.retain(|x| &x.id == only);
                if panels.is_empty() {
                    return Err(JobError::Permanent(format!(
                        "panel {only} is not in this storyboard"
                    )));
                }
            }
            ctx.progress(0.1, "collecting key poses and timelines");
            let mut board = timeline::Storyboard {
                fps: fps as f64,
                panels: Vec::new(),
            };
            let mut keys = 0;
            // Variation models the timeline clips name (`motion_ref` = `variation:<id>`), by id.
            let mut models = std::collections::BTreeMap::new();
            for panel in &panels {
                let figures = ctx.store.list_figures(&panel.id).await?;
                let clips = ctx.store.list_clips(&panel.id).await?;
                let duration = panel.duration_frames.clamp(1, u32::MAX as i64) as u32;
                let mut tracks = Vec::new();
                for f in figures {
                    let Some(joints) = f
                        .pose
                        .as_ref()
                        .and_then(|pose| serde_json::from_value(pose["joints"].clone()).ok())
                    else {
                        continue;
                    };
                    let clip = clips
                        .iter()
                        .find(|c| c.character_id == f.character_id)
                        .and_then(|c| {
                            let start = c.start_frame.max(0) as u32;
                            let end = (c.end_frame.max(0) as u32).min(duration.saturating_sub(1));
                            let variation = c
                                .motion_ref
                                .as_deref()
                                .and_then(ekonte_store::motion::variation_of_ref)
                                .map(|id| timeline::ClipVariation {
                                    model: id.to_string(),
                                    // Seeds are stored signed; any 64 bits make a seed.
                                    seed: c.variation_seed.unwrap_or(0) as u64,
                                    amount: c.variation_amount,
                                });
                            (start < end).then_some(timeline::TimelineClip {
                                start,
                                end,
                                variation,
                            })
                        });
                    if let Some(v) = clip.as_ref().and_then(|c| c.variation.as_ref()) {
                        if !models.contains_key(&v.model) {
                            let missing = || {
                                JobError::Permanent(format!(
                                    "panel {}: the timeline clip names variation {}, which this project does not have",
                                    panel.id, v.model
                                ))
                            };
                            let (meta, model) = match ctx.store.variation_model(&v.model).await {
                                Ok(found) => found,
                                Err(ekonte_store::StoreError::NotFound(_)) => return Err(missing()),
                                Err(e) => return Err(e.into()),
                            };
                            if meta.project_id != sb.project_id {
                                return Err(missing());
                            }
                            models.insert(v.model.clone(), model);
                        }
                    }
                    tracks.push(timeline::Track {
                        character: f.character_id.clone(),
                        keys: vec![timeline::TrackKey {
                            frame: 0,
                            joints: camera_to_world(&joints, &panel.camera),
                        }],
                        clip,
                    });
                    keys += 1;
                }
                board.panels.push(timeline::Panel {
                    id: panel.id.clone(),
                    duration,
                    tracks,
                });
            }
            if keys == 0 {
                return Err(JobError::Permanent(
                    "no panel has an estimated pose yet: draw the characters first".into(),
                ));
            }
            ctx.progress(0.3, "loading the motion library");
            let kit = libraries.for_project(&ctx.store, &sb.project_id).await?;
            ctx.progress(0.5, "generating");
            let motion = tokio::task::spawn_blocking(move || {
                timeline::generate_storyboard(&board, &kit.index, &models, &Default::default())
            })
            .await
            .map_err(|e| JobError::Retry(format!("generation stopped: {e}")))?
            .map_err(|e| JobError::Permanent(e.to_string()))?;
            ctx.store
                .put_generated_motion(
                    &sb.id,
                    p.panel_id.as_deref(),
                    &ctx.job.id,
                    sb.revision,
                    &motion,
                )
                .await?;
            let gaps: Vec<_> = motion
                .characters
                .iter()
                .flat_map(|c| {
                    c.motion
                        .gaps
                        .iter()
                        .map(|g| serde_json::to_value(g).unwrap_or_default())
                })
                .collect();
            Ok(serde_json::json!({
                "frames": motion.frames,
                "fps": motion.fps,
                "characters": motion.characters.len(),
                "keys": keys,
                "gaps": gaps,
            }))
        })
    }
}

/// `mail.send`: sends one outbox mail over SMTP, with a PNG of the message's panel (its figures
/// and the message's annotation) when the message is anchored to one. Payload: `{"outbox_id"}`.
///
/// Never twice: the row is sent only while it is `queued`, and marked `sent` right after the
/// SMTP server accepted it, here, before anything else. What remains is the window between the
/// server's acceptance and that update's commit: a crash (or a lost database) there leaves the
/// row queued and the job's lease lapses, so the mail goes out again — with the same Message-ID
/// (derived from the outbox id), which lets mail clients and the recipient's server drop it as a
/// duplicate. The same holds for a worker that stalls past its job's lease while talking to the
/// SMTP server: the worker that takes the job over may send too. Keeping `--smtp-timeout-secs`
/// (20 s) below the job lease (30 s) makes that unlikely.
/// While the SMTP server is unreachable the job fails with a retry and the worker's
/// backoff spaces the attempts; after the last one the row is marked `failed`.
pub struct MailSend {
    /// Where to send; none leaves the mail in the outbox (the job fails saying so).
    pub mail: Option<crate::mail::MailConfig>,
}

#[derive(Deserialize)]
struct MailPayload {
    outbox_id: String,
}

/// Size of the panel picture in mail: half the drawing space.
const MAIL_PNG_SIZE: (u32, u32) = (640, 360);

/// The PNG of a message's panel, or none when the message has no panel.
async fn message_png(
    store: &ekonte_store::Store,
    message_id: &str,
) -> Result<Option<Vec<u8>>, JobError> {
    use ekonte_pose::sketch::StrokeJson;
    use ekonte_store::boards::{CANVAS_HEIGHT, CANVAS_WIDTH};
    let message = store.message(message_id).await?;
    let Some(panel_id) = &message.panel_id else {
        return Ok(None);
    };
    let mut figures = Vec::new();
    for f in store.list_figures(panel_id).await? {
        let strokes: Vec<StrokeJson> =
            serde_json::from_value(f.strokes.clone()).unwrap_or_default();
        let color = store
            .character(&f.character_id)
            .await
            .map(|c| c.color)
            .unwrap_or_default();
        figures.push((strokes, color));
    }
    let annotation: Vec<StrokeJson> =
        serde_json::from_value(message.annotation.clone()).unwrap_or_default();
    let png = tokio::task::spawn_blocking(move || {
        crate::raster::render_panel(
            &figures,
            &annotation,
            (CANVAS_WIDTH, CANVAS_HEIGHT),
            MAIL_PNG_SIZE,
        )
    })
    .await
    .map_err(|e| JobError::Retry(format!("rendering stopped: {e}")))?
    .map_err(|e| JobError::Permanent(format!("cannot render the panel: {e}")))?;
    Ok(Some(png))
}

impl JobHandler for MailSend {
    fn run(&self, ctx: JobContext) -> BoxFuture<'static, Result<serde_json::Value, JobError>> {
        let config = self.mail.clone();
        Box::pin(async move {
            use crate::mail::SendError;
            let p: MailPayload = serde_json::from_value(ctx.job.payload.clone())
                .map_err(|e| JobError::Permanent(format!("bad mail.send payload: {e}")))?;
            let Some(config) = config else {
                return Err(JobError::Permanent(
                    "this worker has no SMTP server (--smtp); the mail stays in the outbox".into(),
                ));
            };
            let Some(row) = ctx.store.begin_mail_attempt(&p.outbox_id).await? else {
                let row = ctx.store.outbox_mail(&p.outbox_id).await?;
                return Ok(
                    serde_json::json!({"skipped": format!("the mail is already {}", row.state)}),
                );
            };
            let png = match &row.message_id {
                Some(m) => message_png(&ctx.store, m).await?,
                None => None,
            };
            let last_try = ctx.job.attempts >= ctx.job.max_attempts;
            let outcome = match crate::mail::build(&config, &row, png) {
                Ok(message) => crate::mail::send(&config, message).await,
                Err(e) => Err(e),
            };
            match outcome {
                Ok(()) => {
                    // Recorded at once: this is the only place that decides the mail went out.
                    let mut recorded = ctx.store.mark_mail_sent(&row.id).await;
                    for _ in 0..5 {
                        if recorded.is_ok() {
                            break;
                        }
                        tokio::time::sleep(std::time::Duration::from_millis(200)).await;
                        recorded = ctx.store.mark_mail_sent(&row.id).await;
                    }
                    if let Err(e) = recorded {
                        // Succeeding without the record keeps the job from sending it again;
                        // the row stays `queued` for a person to look at.
                        tracing::error!(error = %e, outbox = %row.id, "mail sent but not recorded as sent");
                    }
                    Ok(
                        serde_json::json!({"sent": row.id, "to": row.to_email, "message_id": row.smtp_message_id}),
                    )
                }
                Err(SendError::Transient(m)) if !last_try => {
                    ctx.store.note_mail_error(&row.id, &m, false).await?;
                    Err(JobError::Retry(m))
                }
                Err(SendError::Transient(m) | SendError::Permanent(m)) => {
                    ctx.store.note_mail_error(&row.id, &m, true).await?;
                    Err(JobError::Permanent(m))
                }
            }
        })
    }
}

/// `mail.digest`: queues one digest mail for each `daily` member of the job's project (see
/// `Store::queue_digests`) and starts their `mail.send` jobs when this worker can send. Payload:
/// `{"public_url"}` (the server's address, for links). A crash between queuing and starting the
/// sends leaves those digests `queued` in the outbox, where they show.
pub struct MailDigest {
    pub mail: Option<crate::mail::MailConfig>,
}

#[derive(Deserialize)]
struct DigestPayload {
    public_url: String,
}

impl JobHandler for MailDigest {
    fn run(&self, ctx: JobContext) -> BoxFuture<'static, Result<serde_json::Value, JobError>> {
        let can_send = self.mail.is_some();
        Box::pin(async move {
            use ekonte_store::jobs::NewJob;
            let project = ctx
                .job
                .project_id
                .clone()
                .ok_or_else(|| JobError::Permanent("a digest needs a project".into()))?;
            let p: DigestPayload = serde_json::from_value(ctx.job.payload.clone())
                .map_err(|e| JobError::Permanent(format!("bad mail.digest payload: {e}")))?;
            let rows = ctx.store.queue_digests(&project, &p.public_url).await?;
            if can_send {
                for r in &rows {
                    let mut job = NewJob::new("mail.send", serde_json::json!({"outbox_id": r.id}))
                        .in_project(&project)
                        .attempts(ekonte_store::messages::MAIL_ATTEMPTS);
                    job.created_by = ctx.job.created_by.clone();
                    ctx.store.enqueue(job).await?;
                }
            }
            Ok(serde_json::json!({
                "digests": rows.iter().map(|r| &r.id).collect::<Vec<_>>(),
                "sending": can_send,
            }))
        })
    }
}

/// Every kind this build knows, with no SMTP server (mail stays in the outbox).
pub fn registry(libraries: LibraryCache) -> Registry {
    registry_with_mail(libraries, None)
}

/// Every kind this build knows, sending mail through `mail` when given.
pub fn registry_with_mail(
    libraries: LibraryCache,
    mail: Option<crate::mail::MailConfig>,
) -> Registry {
    let mut r = Registry::new();
    r.insert(
        "mail.digest".into(),
        Arc::new(MailDigest { mail: mail.clone() }),
    );
    r.insert("mail.send".into(), Arc::new(MailSend { mail }));
    r.insert("noop".into(), Arc::new(Noop));
    r.insert(
        "motion.import".into(),
        Arc::new(MotionImport {
            libraries: libraries.clone(),
        }),
    );
    r.insert(
        "pose.estimate".into(),
        Arc::new(PoseEstimate {
            libraries: libraries.clone(),
        }),
    );
    r.insert(
        "character.body".into(),
        Arc::new(CharacterBody {
            libraries: libraries.clone(),
        }),
    );
    r.insert(
        "motion.generate".into(),
        Arc::new(MotionGenerate { libraries }),
    );
    r
}
