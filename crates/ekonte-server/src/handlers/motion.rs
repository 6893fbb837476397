//! A project's motion library over REST: upload BVH files (imported and segmented by a job), list
//! clips and segments, fetch a segment's eigen-curve for plotting, export a clip as BVH, delete.

use super::{no_content, page_of};
use crate::auth::{Caller, Need};
use crate::error::{ApiError, ApiResult, ErrorBody};
use crate::extract::{ApiQuery, UPLOAD_LIMIT};
use crate::AppState;
use axum::extract::{Multipart, Path, State};
use axum::http::{header, StatusCode};
use axum::response::IntoResponse;
use axum::Json;
use ekonte_store::jobs::{Job, NewJob};
use ekonte_store::motion::{MotionClip, MotionSegment, SegmentCurve};
use ekonte_store::{Page, PageRequest};
use serde::Deserialize;
use utoipa::IntoParams;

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
