//! Motion generation over REST: start it for a storyboard or a panel (a `motion.generate` job,
//! 202), read the result, and download it as BVH (one character) or glTF binary (everyone).

use crate::auth::{Caller, Need};
use crate::error::{ApiError, ApiResult, ErrorBody};
use crate::extract::ApiQuery;
use crate::AppState;
use axum::extract::{Path, State};
use axum::http::{header, StatusCode};
use axum::response::IntoResponse;
use axum::Json;
use ekonte_motion::timeline::StoryboardMotion;
use ekonte_store::boards::Owned;
use ekonte_store::jobs::{Job, NewJob};
use ekonte_store::motion::GeneratedMotion;
use serde::Deserialize;
use utoipa::IntoParams;

async fn storyboard_project(
    state: &AppState,
    caller: &Caller,
    id: &str,
    need: Need,
) -> ApiResult<String> {
    let project = caller.access_to(state, Owned::Storyboard(id), need).await?;
    Ok(project)
}

async fn start(
    state: &AppState,
    caller: &Caller,
    project: &str,
    storyboard: &str,
    panel: Option<&str>,
) -> ApiResult<Job> {
    let payload = serde_json::json!({"storyboard_id": storyboard, "panel_id": panel});
    Ok(state
        .enqueue(
            NewJob::new("motion.generate", payload)
                .in_project(project)
                .about_storyboard(storyboard)
                .by(&caller.user_id)
                .attempts(2),
        )
        .await?)
}

/// Generate the motion of the whole storyboard: every character across every panel.
#[utoipa::path(post, path = "/storyboards/{storyboard_id}/motion", tag = "motion", params(("storyboard_id" = String, Path)),
    responses((status = 202, body = Job), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn generate_storyboard(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<(StatusCode, Json<Job>)> {
    let project = storyboard_project(&state, &caller, &id, Need::Write).await?;
    Ok((
        StatusCode::ACCEPTED,
        Json(start(&state, &caller, &project, &id, None).await?),
    ))
}

/// Generate the motion of one panel.
#[utoipa::path(post, path = "/panels/{panel_id}/motion", tag = "motion", params(("panel_id" = String, Path)),
    responses((status = 202, body = Job), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn generate_panel(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<(StatusCode, Json<Job>)> {
    let project = caller
        .access_to(&state, Owned::Panel(&id), Need::Write)
        .await?;
    let panel = state.store.panel(&id).await?;
    Ok((
        StatusCode::ACCEPTED,
        Json(start(&state, &caller, &project, &panel.storyboard_id, Some(&id)).await?),
    ))
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct MotionQuery {
    /// The result of one panel's generation instead of the whole storyboard's.
    panel_id: Option<String>,
    /// For BVH: whose motion (default: the first character).
    character_id: Option<String>,
}

async fn stored(
    state: &AppState,
    caller: &Caller,
    id: &str,
    q: &MotionQuery,
) -> ApiResult<GeneratedMotion> {
    storyboard_project(state, caller, id, Need::Read).await?;
    Ok(state
        .store
        .generated_motion(id, q.panel_id.as_deref())
        .await?)
}

fn parse(g: &GeneratedMotion) -> ApiResult<StoryboardMotion> {
    serde_json::from_value(g.motion.clone()).map_err(|e| ApiError::Internal(e.into()))
}

/// The latest generated motion (per character: poses per frame, where each bar landed, and how
/// each gap was filled).
#[utoipa::path(get, path = "/storyboards/{storyboard_id}/motion", tag = "motion", params(("storyboard_id" = String, Path), MotionQuery),
    responses((status = 200, body = GeneratedMotion), (status = 404, body = ErrorBody)))]
pub async fn get_motion(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<MotionQuery>,
) -> ApiResult<Json<GeneratedMotion>> {
    Ok(Json(stored(&state, &caller, &id, &q).await?))
}

/// One character's generated motion as BVH of the canonical skeleton.
#[utoipa::path(get, path = "/storyboards/{storyboard_id}/motion/bvh", tag = "motion", params(("storyboard_id" = String, Path), MotionQuery),
    responses((status = 200, content_type = "text/plain", body = String), (status = 404, body = ErrorBody)))]
pub async fn motion_bvh(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<MotionQuery>,
) -> ApiResult<impl IntoResponse> {
    let g = stored(&state, &caller, &id, &q).await?;
    let motion = parse(&g)?;
    let character = match &q.character_id {
        Some(c) => motion
            .characters
            .iter()
            .find(|m| &m.character == c)
            .ok_or_else(|| ApiError::not_found("character's motion"))?,
        None => motion
            .characters
            .first()
            .ok_or_else(|| ApiError::not_found("character's motion"))?,
    };
    let text = ekonte_motion::export::motion_to_bvh(&character.motion);
    let disposition = format!("attachment; filename=\"{}.bvh\"", character.character);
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

/// Every character's generated motion as one glTF 2.0 binary (skinned figures with animations).
#[utoipa::path(get, path = "/storyboards/{storyboard_id}/motion/glb", tag = "motion", params(("storyboard_id" = String, Path), MotionQuery),
    responses((status = 200, content_type = "model/gltf-binary", body = Vec<u8>), (status = 404, body = ErrorBody)))]
pub async fn motion_glb(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<MotionQuery>,
) -> ApiResult<impl IntoResponse> {
    let g = stored(&state, &caller, &id, &q).await?;
    let motion = parse(&g)?;
    let bytes =
        tokio::task::spawn_blocking(move || ekonte_motion::gltf::storyboard_to_glb(&motion))
            .await
            .map_err(|e| ApiError::Internal(e.into()))?;
    let disposition = format!("attachment; filename=\"storyboard-{id}.glb\"");
    Ok((
        [
            (header::CONTENT_TYPE, "model/gltf-binary".to_string()),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        bytes,
    ))
}
