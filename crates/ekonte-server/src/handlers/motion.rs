//! A project's motion library over REST: upload BVH files (imported and segmented by a job), list
//! clips and segments, fetch a segment's eigen-curve for plotting, export a clip as BVH, delete;
//! and variation models: several performances of one action from the library, aligned in time,
//! their mean and spread stored by name (`ekonte_motion::variation`), sampled as BVH with a seed
//! and an amount, and used by timeline clips whose `motion_ref` is `variation:<id>`.

use super::{no_content, page_of};
use crate::auth::{Caller, Need};
use crate::error::{ApiError, ApiResult, ErrorBody};
use crate::extract::{ApiJson, ApiQuery, UPLOAD_LIMIT};
use crate::AppState;
use axum::extract::{Multipart, Path, State};
use axum::http::{header, StatusCode};
use axum::response::IntoResponse;
use axum::Json;
use ekonte_motion::variation::{VariationModel, VariationSpec};
use ekonte_store::jobs::{Job, NewJob};
use ekonte_store::motion::{MotionClip, MotionSegment, MotionVariation, SegmentCurve};
use ekonte_store::{Page, PageRequest};
use serde::Deserialize;
use utoipa::{IntoParams, ToSchema};

/// Most files one upload may carry.
const MAX_FILES: usize = 200;

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct SegmentQuery {
    /// Only the segments of this clip.
    clip_id: Option<String>,
    limit: Option<i64>,
    cursor: Option<String>,
}

/// Upload BVH files (multipart, one or more `file` parts, 64 MiB in all) to the project's library.
/// They are imported, retargeted and segmented by a `motion.import` job; nothing is stored unless
/// every file imports.
#[utoipa::path(post, path = "/projects/{project_id}/motion/clips", tag = "motion", params(("project_id" = String, Path)),
    request_body(content_type = "multipart/form-data", description = "one or more `file` parts, each a BVH file"),
    responses((status = 202, body = Job), (status = 403, body = ErrorBody), (status = 413, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn upload_clips(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
    mut form: Multipart,
) -> ApiResult<(StatusCode, Json<Job>)> {
    caller.access(&state, &project_id, Need::Write).await?;
    let mut files = Vec::new();
    loop {
        let field = match form.next_field().await {
            Ok(Some(f)) => f,
            Ok(None) => break,
            Err(e) if e.status() == StatusCode::PAYLOAD_TOO_LARGE => {
                return Err(ApiError::TooLarge(UPLOAD_LIMIT))
            }
            Err(e) => {
                return Err(ApiError::BadRequest(format!(
                    "malformed multipart body: {}",
                    e.body_text()
                )))
            }
        };
        let name = field
            .file_name()
            .map(str::to_string)
            .unwrap_or_else(|| format!("upload-{}.bvh", files.len() + 1));
        let bytes = field.bytes().await.map_err(|e| match e.status() {
            StatusCode::PAYLOAD_TOO_LARGE => ApiError::TooLarge(UPLOAD_LIMIT),
            _ => ApiError::BadRequest(format!("could not read {name}: {}", e.body_text())),
        })?;
        let text = String::from_utf8(bytes.to_vec()).map_err(|_| {
            ApiError::invalid(format!("file {name}"), "is not a text BVH file (not UTF-8)")
        })?;
        // A cheap check here; the job parses properly and reports the line of any error.
        if !text.trim_start().starts_with("HIERARCHY") {
            return Err(ApiError::invalid(
                format!("file {name}"),
                "is not a BVH file (it does not start with HIERARCHY)",
            ));
        }
        files.push(serde_json::json!({"name": name, "bvh": text}));
        if files.len() > MAX_FILES {
            return Err(ApiError::invalid(
                "file",
                format!("at most {MAX_FILES} files per upload"),
            ));
        }
    }
    if files.is_empty() {
        return Err(ApiError::invalid(
            "file",
            "attach at least one BVH file as a `file` part",
        ));
    }
    let job = NewJob::new("motion.import", serde_json::json!({"files": files}))
        .in_project(&project_id)
        .by(&caller.user_id)
        .attempts(2);
    Ok((StatusCode::ACCEPTED, Json(state.enqueue(job).await?)))
}

/// The clips the project's motion draws on: the built-in library and the project's uploads.
#[utoipa::path(get, path = "/projects/{project_id}/motion/clips", tag = "motion", params(("project_id" = String, Path), PageRequest), responses((status = 200, body = Page<MotionClip>), (status = 404, body = ErrorBody)))]
pub async fn list_clips(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
    ApiQuery(q): ApiQuery<PageRequest>,
) -> ApiResult<Json<Page<MotionClip>>> {
    caller.access(&state, &project_id, Need::Read).await?;
    let (limit, after) = page_of(&q)?;
    Ok(Json(
        state
            .store
            .list_motion_clips(&project_id, limit, after.as_deref())
            .await?,
    ))
}

/// A clip the project can see (built-in or its own), or not found.
async fn visible_clip(state: &AppState, project_id: &str, clip_id: &str) -> ApiResult<MotionClip> {
    let clip = state.store.motion_clip(clip_id).await?;
    match clip.project_id.as_deref() {
        None => Ok(clip),
        Some(p) if p == project_id => Ok(clip),
        Some(_) => Err(ApiError::not_found("motion clip")),
    }
}

#[utoipa::path(get, path = "/projects/{project_id}/motion/clips/{clip_id}", tag = "motion", params(("project_id" = String, Path), ("clip_id" = String, Path)), responses((status = 200, body = MotionClip), (status = 404, body = ErrorBody)))]
pub async fn get_clip(
    State(state): State<AppState>,
    caller: Caller,
    Path((project_id, clip_id)): Path<(String, String)>,
) -> ApiResult<Json<MotionClip>> {
    caller.access(&state, &project_id, Need::Read).await?;
    Ok(Json(visible_clip(&state, &project_id, &clip_id).await?))
}

/// The clip on the canonical skeleton, as a BVH file.
#[utoipa::path(get, path = "/projects/{project_id}/motion/clips/{clip_id}/bvh", tag = "motion", params(("project_id" = String, Path), ("clip_id" = String, Path)), responses((status = 200, content_type = "text/plain", body = String), (status = 404, body = ErrorBody)))]
pub async fn export_clip(
    State(state): State<AppState>,
    caller: Caller,
    Path((project_id, clip_id)): Path<(String, String)>,
) -> ApiResult<impl IntoResponse> {
    caller.access(&state, &project_id, Need::Read).await?;
    let meta = visible_clip(&state, &project_id, &clip_id).await?;
    let clip = state.store.motion_clip_data(&clip_id).await?;
    let text = ekonte_motion::retarget::clip_to_bvh(&clip).to_bvh_string();
    let disposition = format!(
        "attachment; filename=\"{}.bvh\"",
        meta.name.replace(['"', '\\', '/'], "_")
    );
    Ok((
        [
            (
                header::CONTENT_TYPE,
                "text/plain; charset=utf-8".to_string(),
            ),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        text,
    ))
}

/// Delete one of the project's uploaded clips (built-in clips stay).
#[utoipa::path(delete, path = "/projects/{project_id}/motion/clips/{clip_id}", tag = "motion", params(("project_id" = String, Path), ("clip_id" = String, Path)), responses((status = 204), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn delete_clip(
    State(state): State<AppState>,
    caller: Caller,
    Path((project_id, clip_id)): Path<(String, String)>,
) -> ApiResult<StatusCode> {
    caller.access(&state, &project_id, Need::Write).await?;
    let clip = visible_clip(&state, &project_id, &clip_id).await?;
    if clip.project_id.is_none() {
        return Err(ApiError::forbidden("built-in clips cannot be deleted"));
    }
    state.store.delete_motion_clip(&clip_id).await?;
    Ok(no_content())
}

/// The segments of the project's library (built when first asked for).
#[utoipa::path(get, path = "/projects/{project_id}/motion/segments", tag = "motion", params(("project_id" = String, Path), SegmentQuery), responses((status = 200, body = Page<MotionSegment>), (status = 404, body = ErrorBody)))]
pub async fn list_segments(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
    ApiQuery(q): ApiQuery<SegmentQuery>,
) -> ApiResult<Json<Page<MotionSegment>>> {
    caller.access(&state, &project_id, Need::Read).await?;
    let (limit, after) = page_of(&PageRequest {
        limit: q.limit,
        cursor: q.cursor,
    })?;
    let key = state.store.library_key(&project_id).await?;
    // Make sure the stored segments belong to the library as it is now.
    state.libraries.get(&state.store, &key).await?;
    Ok(Json(
        state
            .store
            .list_segments(&key, q.clip_id.as_deref(), limit, after.as_deref())
            .await?,
    ))
}

/// One segment with its eigen-curve samples and fitted polynomials, for plotting.
#[utoipa::path(get, path = "/projects/{project_id}/motion/segments/{segment_id}", tag = "motion", params(("project_id" = String, Path), ("segment_id" = String, Path)), responses((status = 200, body = SegmentCurve), (status = 404, body = ErrorBody)))]
pub async fn get_segment(
    State(state): State<AppState>,
    caller: Caller,
    Path((project_id, segment_id)): Path<(String, String)>,
) -> ApiResult<Json<SegmentCurve>> {
    caller.access(&state, &project_id, Need::Read).await?;
    let key = state.store.library_key(&project_id).await?;
    let curve = state.store.segment_curve(&segment_id).await?;
    if curve.segment.library != key {
        return Err(ApiError::not_found("segment"));
    }
    Ok(Json(curve))
}

// --- variations ---

/// Most performances one variation model is built from (alignment costs grow with their square).
const MAX_PERFORMANCES: usize = 20;
/// Longest performance, in frames at the first performance's rate.
const MAX_PERFORMANCE_FRAMES: f64 = 1800.0;
/// Longest variation name.
const MAX_NAME: usize = 100;

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct VariationRequest {
    /// Unique in the project, 1–100 characters.
    name: String,
    /// Two to twenty distinct clips of the project's library (built-in or uploaded), performances
    /// of one action; the first one's frame rate is the model's.
    clip_ids: Vec<String>,
}

/// Build a variation model from several performances of one action in the project's library:
/// each is aligned in time to the medoid performance (dynamic time warping), and their mean motion
/// and spread in the eigenspace are stored under the name.
#[utoipa::path(post, path = "/projects/{project_id}/motion/variations", tag = "motion", params(("project_id" = String, Path)),
    request_body = VariationRequest,
    responses((status = 201, body = MotionVariation), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody), (status = 409, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn create_variation(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
    ApiJson(req): ApiJson<VariationRequest>,
) -> ApiResult<(StatusCode, Json<MotionVariation>)> {
    caller.access(&state, &project_id, Need::Write).await?;
    let name = req.name.trim().to_string();
    if name.is_empty() || name.chars().count() > MAX_NAME {
        return Err(ApiError::invalid(
            "name",
            format!("must be 1 to {MAX_NAME} characters"),
        ));
    }
    let n = req.clip_ids.len();
    if !(2..=MAX_PERFORMANCES).contains(&n) {
        return Err(ApiError::invalid(
            "clip_ids",
            format!("give 2 to {MAX_PERFORMANCES} clips (performances of one action), got {n}"),
        ));
    }
    let mut clips = Vec::with_capacity(n);
    for (i, id) in req.clip_ids.iter().enumerate() {
        if req.clip_ids[..i].contains(id) {
            return Err(ApiError::invalid(
                format!("clip_ids[{i}]"),
                format!("clip {id} is given twice"),
            ));
        }
        let unknown = || {
            ApiError::invalid(
                format!("clip_ids[{i}]"),
                format!("no motion clip {id} in this project's library"),
            )
        };
        match visible_clip(&state, &project_id, id).await {
            Ok(_) => {}
            Err(ApiError::NotFound(_)) => return Err(unknown()),
            Err(e) => return Err(e),
        }
        let clip = state.store.motion_clip_data(id).await?;
        clips.push(clip);
    }
    let fps = clips[0].fps;
    for (i, c) in clips.iter().enumerate() {
        if c.poses.len() as f64 * fps / c.fps > MAX_PERFORMANCE_FRAMES {
            return Err(ApiError::invalid(
                format!("clip_ids[{i}]"),
                format!(
                    "clip {} is longer than {MAX_PERFORMANCE_FRAMES} frames at {fps} fps: use a take of the one action",
                    req.clip_ids[i]
                ),
            ));
        }
    }
    let model = tokio::task::spawn_blocking(move || VariationModel::fit(&clips))
        .await
        .map_err(|e| ApiError::Internal(e.into()))?
        .map_err(|e| ApiError::invalid("clip_ids", e.to_string()))?;
    let stored = state
        .store
        .create_variation(&project_id, &name, &req.clip_ids, &model)
        .await?;
    Ok((StatusCode::CREATED, Json(stored)))
}

/// The project's variation models.
#[utoipa::path(get, path = "/projects/{project_id}/motion/variations", tag = "motion", params(("project_id" = String, Path), PageRequest),
    responses((status = 200, body = Page<MotionVariation>), (status = 404, body = ErrorBody)))]
pub async fn list_variations(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
    ApiQuery(q): ApiQuery<PageRequest>,
) -> ApiResult<Json<Page<MotionVariation>>> {
    caller.access(&state, &project_id, Need::Read).await?;
    let (limit, after) = page_of(&q)?;
    Ok(Json(
        state
            .store
            .list_variations(&project_id, limit, after.as_deref())
            .await?,
    ))
}

/// A variation of the project, or not found.
async fn project_variation(
    state: &AppState,
    project_id: &str,
    id: &str,
) -> ApiResult<MotionVariation> {
    let v = state.store.variation(id).await?;
    if v.project_id != project_id {
        return Err(ApiError::not_found("motion variation"));
    }
    Ok(v)
}

#[utoipa::path(get, path = "/projects/{project_id}/motion/variations/{variation_id}", tag = "motion", params(("project_id" = String, Path), ("variation_id" = String, Path)),
    responses((status = 200, body = MotionVariation), (status = 404, body = ErrorBody)))]
pub async fn get_variation(
    State(state): State<AppState>,
    caller: Caller,
    Path((project_id, id)): Path<(String, String)>,
) -> ApiResult<Json<MotionVariation>> {
    caller.access(&state, &project_id, Need::Read).await?;
    Ok(Json(project_variation(&state, &project_id, &id).await?))
}

/// Delete a variation model (timeline clips that name it then fail to generate, saying so).
#[utoipa::path(delete, path = "/projects/{project_id}/motion/variations/{variation_id}", tag = "motion", params(("project_id" = String, Path), ("variation_id" = String, Path)),
    responses((status = 204), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn delete_variation(
    State(state): State<AppState>,
    caller: Caller,
    Path((project_id, id)): Path<(String, String)>,
) -> ApiResult<StatusCode> {
    caller.access(&state, &project_id, Need::Write).await?;
    project_variation(&state, &project_id, &id).await?;
    state.store.delete_variation(&id).await?;
    Ok(no_content())
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct SampleQuery {
    /// Seed of the sample (default 0): the same seed and amount give the same motion.
    seed: Option<u64>,
    /// 0 is the mean motion, 1 the performers' own spread (default), up to 3.
    amount: Option<f64>,
}

/// A new performance sampled from the variation's spread, as BVH of the canonical skeleton.
#[utoipa::path(get, path = "/projects/{project_id}/motion/variations/{variation_id}/sample", tag = "motion", params(("project_id" = String, Path), ("variation_id" = String, Path), SampleQuery),
    responses((status = 200, content_type = "text/plain", body = String), (status = 404, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn sample_variation(
    State(state): State<AppState>,
    caller: Caller,
    Path((project_id, id)): Path<(String, String)>,
    ApiQuery(q): ApiQuery<SampleQuery>,
) -> ApiResult<impl IntoResponse> {
    caller.access(&state, &project_id, Need::Read).await?;
    let meta = project_variation(&state, &project_id, &id).await?;
    let (_, model) = state.store.variation_model(&id).await?;
    let spec = VariationSpec {
        seed: q.seed.unwrap_or(0),
        amount: q.amount.unwrap_or(1.0),
    };
    let clip = model
        .sample(spec)
        .map_err(|e| ApiError::invalid("amount", e.to_string()))?;
    let text = ekonte_motion::retarget::clip_to_bvh(&clip).to_bvh_string();
    let disposition = format!(
        "attachment; filename=\"{}-seed{}.bvh\"",
        meta.name.replace(['"', '\\', '/'], "_"),
        spec.seed
    );
    Ok((
        [
            (
                header::CONTENT_TYPE,
                "text/plain; charset=utf-8".to_string(),
            ),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        text,
    ))
}
