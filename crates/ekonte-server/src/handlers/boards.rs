//! Storyboards, panels (ordered, movable), panel status and its history, figures and timeline clips.

use super::{no_content, page_of};
use crate::auth::{Caller, Need};
use crate::error::{ApiError, ApiResult, ErrorBody};
use crate::extract::{ApiJson, ApiQuery};
use crate::AppState;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::Json;
use ekonte_store::boards::{ClipFields, Owned, PanelFields, Placement};
use ekonte_store::domain::{Amount, Camera, DurationFrames, Frame, LongText, Speed, Title};
use ekonte_store::models::{Figure, Panel, StatusChange, Storyboard, TimelineClip};
use ekonte_store::{Page, PageRequest};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StoryboardRequest {
    #[schema(value_type = String)]
    title: Title,
}

#[utoipa::path(get, path = "/projects/{project_id}/storyboards", tag = "storyboards", params(("project_id" = String, Path), PageRequest), responses((status = 200, body = Page<Storyboard>), (status = 404, body = ErrorBody)))]
pub async fn list_storyboards(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
    ApiQuery(q): ApiQuery<PageRequest>,
) -> ApiResult<Json<Page<Storyboard>>> {
    caller.access(&state, &project_id, Need::Read).await?;
    let (limit, after) = page_of(&q)?;
    Ok(Json(
        state
            .store
            .list_storyboards(&project_id, limit, after.as_deref())
            .await?,
    ))
}

#[utoipa::path(post, path = "/projects/{project_id}/storyboards", tag = "storyboards", params(("project_id" = String, Path)), request_body = StoryboardRequest, responses((status = 201, body = Storyboard), (status = 403, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn create_storyboard(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
    ApiJson(req): ApiJson<StoryboardRequest>,
) -> ApiResult<(StatusCode, Json<Storyboard>)> {
    caller.access(&state, &project_id, Need::Write).await?;
    Ok((
        StatusCode::CREATED,
        Json(
            state
                .store
                .create_storyboard(&project_id, &req.title)
                .await?,
        ),
    ))
}

async fn storyboard_access(
    state: &AppState,
    caller: &Caller,
    id: &str,
    need: Need,
) -> ApiResult<()> {
    caller.access_to(state, Owned::Storyboard(id), need).await?;
    Ok(())
}

async fn panel_access(state: &AppState, caller: &Caller, id: &str, need: Need) -> ApiResult<()> {
    caller.access_to(state, Owned::Panel(id), need).await?;
    Ok(())
}

#[utoipa::path(get, path = "/storyboards/{storyboard_id}", tag = "storyboards", params(("storyboard_id" = String, Path)), responses((status = 200, body = Storyboard), (status = 404, body = ErrorBody)))]
pub async fn get_storyboard(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<Json<Storyboard>> {
    storyboard_access(&state, &caller, &id, Need::Read).await?;
    Ok(Json(state.store.storyboard(&id).await?))
}

#[utoipa::path(patch, path = "/storyboards/{storyboard_id}", tag = "storyboards", params(("storyboard_id" = String, Path)), request_body = StoryboardRequest, responses((status = 200, body = Storyboard), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn rename_storyboard(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiJson(req): ApiJson<StoryboardRequest>,
) -> ApiResult<Json<Storyboard>> {
    storyboard_access(&state, &caller, &id, Need::Write).await?;
    Ok(Json(state.store.rename_storyboard(&id, &req.title).await?))
}

#[utoipa::path(delete, path = "/storyboards/{storyboard_id}", tag = "storyboards", params(("storyboard_id" = String, Path)), responses((status = 204), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn delete_storyboard(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<StatusCode> {
    storyboard_access(&state, &caller, &id, Need::Write).await?;
    state.store.delete_storyboard(&id).await?;
    Ok(no_content())
}

// --- panels ---

#[derive(Deserialize, ToSchema, Default)]
#[serde(deny_unknown_fields)]
pub struct PanelRequest {
    /// Insert after this panel (default: at the end).
    after: Option<String>,
    /// Insert before this panel.
    before: Option<String>,
    #[schema(value_type = Option<i64>)]
    duration_frames: Option<DurationFrames>,
    #[schema(value_type = Option<String>)]
    dialogue: Option<LongText>,
    #[schema(value_type = Option<String>)]
    action: Option<LongText>,
    #[schema(value_type = Option<String>)]
    notes: Option<LongText>,
    #[schema(value_type = Option<Object>)]
    camera: Option<Camera>,
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PanelUpdate {
    #[schema(value_type = Option<i64>)]
    duration_frames: Option<DurationFrames>,
    #[schema(value_type = Option<String>)]
    dialogue: Option<LongText>,
    #[schema(value_type = Option<String>)]
    action: Option<LongText>,
    #[schema(value_type = Option<String>)]
    notes: Option<LongText>,
    #[schema(value_type = Option<Object>)]
    camera: Option<Camera>,
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PanelMove {
    /// Put the panel after this one; with neither `after` nor `before`, at the end.
    after: Option<String>,
    before: Option<String>,
}

fn placement(after: Option<String>, before: Option<String>) -> ApiResult<Placement> {
    if after.is_some() && before.is_some() {
        return Err(ApiError::invalid(
            "before",
            "give either `after` or `before`, not both",
        ));
    }
    Ok(Placement { after, before })
}

#[utoipa::path(get, path = "/storyboards/{storyboard_id}/panels", tag = "panels", params(("storyboard_id" = String, Path), PageRequest), responses((status = 200, body = Page<Panel>), (status = 404, body = ErrorBody)))]
pub async fn list_panels(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<PageRequest>,
) -> ApiResult<Json<Page<Panel>>> {
    storyboard_access(&state, &caller, &id, Need::Read).await?;
    let (limit, after) = page_of(&q)?;
    Ok(Json(
        state
            .store
            .list_panels(&id, limit, after.as_deref())
            .await?,
    ))
}

#[utoipa::path(post, path = "/storyboards/{storyboard_id}/panels", tag = "panels", params(("storyboard_id" = String, Path)), request_body = PanelRequest, responses((status = 201, body = Panel), (status = 403, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn create_panel(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiJson(req): ApiJson<PanelRequest>,
) -> ApiResult<(StatusCode, Json<Panel>)> {
    storyboard_access(&state, &caller, &id, Need::Write).await?;
    let at = placement(req.after, req.before)?;
    let fields = PanelFields {
        duration_frames: req.duration_frames,
        dialogue: req.dialogue,
        action: req.action,
        notes: req.notes,
        camera: req.camera,
    };
    Ok((
        StatusCode::CREATED,
        Json(state.store.create_panel(&id, &at, &fields).await?),
    ))
}

#[utoipa::path(get, path = "/panels/{panel_id}", tag = "panels", params(("panel_id" = String, Path)), responses((status = 200, body = Panel), (status = 404, body = ErrorBody)))]
pub async fn get_panel(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<Json<Panel>> {
    panel_access(&state, &caller, &id, Need::Read).await?;
    Ok(Json(state.store.panel(&id).await?))
}

#[utoipa::path(patch, path = "/panels/{panel_id}", tag = "panels", params(("panel_id" = String, Path)), request_body = PanelUpdate, responses((status = 200, body = Panel), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn update_panel(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiJson(req): ApiJson<PanelUpdate>,
) -> ApiResult<Json<Panel>> {
    panel_access(&state, &caller, &id, Need::Write).await?;
    let camera_before = state.store.panel(&id).await?.camera;
    let fields = PanelFields {
        duration_frames: req.duration_frames,
        dialogue: req.dialogue,
        action: req.action,
        notes: req.notes,
        camera: req.camera,
    };
    let panel = state.store.update_panel(&id, &fields).await?;
    crate::handlers::pose::reestimate_after_camera_change(
        &state,
        &caller,
        &id,
        &camera_before,
        &panel.camera,
    )
    .await?;
    Ok(Json(panel))
}

/// Move a panel to another place in its storyboard.
#[utoipa::path(post, path = "/panels/{panel_id}/move", tag = "panels", params(("panel_id" = String, Path)), request_body = PanelMove, responses((status = 200, body = Panel), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn move_panel(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiJson(req): ApiJson<PanelMove>,
) -> ApiResult<Json<Panel>> {
    panel_access(&state, &caller, &id, Need::Write).await?;
    let to = placement(req.after, req.before)?;
    Ok(Json(state.store.move_panel(&id, &to).await?))
}

#[utoipa::path(delete, path = "/panels/{panel_id}", tag = "panels", params(("panel_id" = String, Path)), responses((status = 204), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn delete_panel(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<StatusCode> {
    panel_access(&state, &caller, &id, Need::Write).await?;
    state.store.delete_panel(&id).await?;
    Ok(no_content())
}

// --- status ---

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PanelStatusRequest {
    status_id: String,
    #[schema(value_type = Option<String>)]
    comment: Option<LongText>,
}

/// Move a panel to one of the project's statuses; the change is kept in its history.
#[utoipa::path(put, path = "/panels/{panel_id}/status", tag = "panels", params(("panel_id" = String, Path)), request_body = PanelStatusRequest, responses((status = 200, body = StatusChange), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn set_panel_status(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiJson(req): ApiJson<PanelStatusRequest>,
) -> ApiResult<Json<StatusChange>> {
    panel_access(&state, &caller, &id, Need::Write).await?;
    let comment = req
        .comment
        .unwrap_or(LongText::try_from("").map_err(ApiError::Unprocessable)?);
    Ok(Json(
        state
            .store
            .set_panel_status(&id, &req.status_id, Some(&caller.user_id), &comment)
            .await?,
    ))
}

#[utoipa::path(get, path = "/panels/{panel_id}/status-history", tag = "panels", params(("panel_id" = String, Path), PageRequest), responses((status = 200, body = Page<StatusChange>), (status = 404, body = ErrorBody)))]
pub async fn status_history(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<PageRequest>,
) -> ApiResult<Json<Page<StatusChange>>> {
    panel_access(&state, &caller, &id, Need::Read).await?;
    let (limit, after) = page_of(&q)?;
    Ok(Json(
        state
            .store
            .status_history(&id, limit, after.as_deref())
            .await?,
    ))
}

// --- figures ---

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FigureRequest {
    /// Strokes as in the sketch JSON, in the panel's drawing space
    /// (`ekonte_store::boards::CANVAS_WIDTH` × `CANVAS_HEIGHT` pixels).
    #[schema(value_type = Vec<Object>)]
    strokes: Vec<ekonte_pose::sketch::StrokeJson>,
}

/// A figure after a write, with the estimation job its new strokes started (if any).
#[derive(Serialize, ToSchema)]
pub struct FigureWrite {
    #[serde(flatten)]
    figure: Figure,
    /// The `pose.estimate` job that will store the figure's pose.
    estimate_job_id: Option<String>,
}

#[derive(Serialize, ToSchema)]
pub struct FigureList {
    items: Vec<Figure>,
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ChooseRequest {
    /// Index into the figure's `alternatives`.
    index: i64,
}

/// The figures on a panel (one per character).
#[utoipa::path(get, path = "/panels/{panel_id}/figures", tag = "figures", params(("panel_id" = String, Path)), responses((status = 200, body = FigureList), (status = 404, body = ErrorBody)))]
pub async fn list_figures(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<Json<FigureList>> {
    panel_access(&state, &caller, &id, Need::Read).await?;
    Ok(Json(FigureList {
        items: state.store.list_figures(&id).await?,
    }))
}

#[utoipa::path(get, path = "/panels/{panel_id}/figures/{character_id}", tag = "figures", params(("panel_id" = String, Path), ("character_id" = String, Path)), responses((status = 200, body = Figure), (status = 404, body = ErrorBody)))]
pub async fn get_figure(
    State(state): State<AppState>,
    caller: Caller,
    Path((id, character)): Path<(String, String)>,
) -> ApiResult<Json<Figure>> {
    panel_access(&state, &caller, &id, Need::Read).await?;
    Ok(Json(state.store.figure(&id, &character).await?))
}

/// Set a character's strokes on a panel; a `pose.estimate` job then stores the figure's pose
/// and its alternatives. Strokes that cannot be read (none, a dot, a figure too small) start no
/// job and empty the pose, as does an estimate that fails.
#[utoipa::path(put, path = "/panels/{panel_id}/figures/{character_id}", tag = "figures", params(("panel_id" = String, Path), ("character_id" = String, Path)), request_body = FigureRequest, responses((status = 200, body = FigureWrite), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn put_figure(
    State(state): State<AppState>,
    caller: Caller,
    Path((id, character)): Path<(String, String)>,
    ApiJson(req): ApiJson<FigureRequest>,
) -> ApiResult<Json<FigureWrite>> {
    panel_access(&state, &caller, &id, Need::Write).await?;
    let strokes = serde_json::to_value(&req.strokes).map_err(|e| ApiError::Internal(e.into()))?;
    // The store checks the strokes (a malformed one is refused with its stroke and point named)
    // and says whether they can be read.
    let ekonte_store::boards::FigurePut { figure, readable } =
        state.store.put_figure(&id, &character, &strokes).await?;
    let estimate_job_id = if readable {
        Some(
            crate::handlers::pose::enqueue_estimate(&state, &caller, &figure)
                .await?
                .id,
        )
    } else {
        None
    };
    Ok(Json(FigureWrite {
        figure,
        estimate_job_id,
    }))
}

/// Pick one of the figure's estimated alternatives as its pose.
#[utoipa::path(post, path = "/panels/{panel_id}/figures/{character_id}/choose", tag = "figures", params(("panel_id" = String, Path), ("character_id" = String, Path)), request_body = ChooseRequest, responses((status = 200, body = Figure), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn choose_alternative(
    State(state): State<AppState>,
    caller: Caller,
    Path((id, character)): Path<(String, String)>,
    ApiJson(req): ApiJson<ChooseRequest>,
) -> ApiResult<Json<Figure>> {
    panel_access(&state, &caller, &id, Need::Write).await?;
    Ok(Json(
        state
            .store
            .choose_alternative(&id, &character, req.index)
            .await?,
    ))
}

#[utoipa::path(delete, path = "/panels/{panel_id}/figures/{character_id}", tag = "figures", params(("panel_id" = String, Path), ("character_id" = String, Path)), responses((status = 204), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn delete_figure(
    State(state): State<AppState>,
    caller: Caller,
    Path((id, character)): Path<(String, String)>,
) -> ApiResult<StatusCode> {
    panel_access(&state, &caller, &id, Need::Write).await?;
    state.store.delete_figure(&id, &character).await?;
    Ok(no_content())
}

// --- timeline clips ---

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ClipRequest {
    character_id: String,
    #[schema(value_type = i64)]
    start_frame: Frame,
    #[schema(value_type = i64)]
    end_frame: Frame,
    /// 1 is the motion's own pace (default).
    #[schema(value_type = Option<f64>)]
    speed: Option<Speed>,
    /// `variation:<id>` adds that variation model's sampled spread over the bar.
    motion_ref: Option<String>,
    /// Seed of the variation's sample (0 when none).
    variation_seed: Option<i64>,
    /// 0 (default) is no variation, 1 the performers' own spread, up to 3.
    #[schema(value_type = Option<f64>)]
    variation_amount: Option<Amount>,
}

impl ClipRequest {
    fn into_fields(self) -> ApiResult<ClipFields> {
        if self.motion_ref.as_ref().is_some_and(|m| m.len() > 200) {
            return Err(ApiError::invalid(
                "motion_ref",
                "must be at most 200 characters",
            ));
        }
        Ok(ClipFields {
            character_id: self.character_id,
            start_frame: self.start_frame,
            end_frame: self.end_frame,
            speed: self
                .speed
                .unwrap_or(Speed::try_from(1.0).map_err(ApiError::Unprocessable)?),
            motion_ref: self.motion_ref,
            variation_seed: self.variation_seed,
            variation_amount: self
                .variation_amount
                .unwrap_or(Amount::try_from(0.0).map_err(ApiError::Unprocessable)?),
        })
    }
}

#[derive(Serialize, ToSchema)]
pub struct ClipList {
    items: Vec<TimelineClip>,
}

#[utoipa::path(get, path = "/panels/{panel_id}/clips", tag = "timeline", params(("panel_id" = String, Path)), responses((status = 200, body = ClipList), (status = 404, body = ErrorBody)))]
pub async fn list_clips(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<Json<ClipList>> {
    panel_access(&state, &caller, &id, Need::Read).await?;
    Ok(Json(ClipList {
        items: state.store.list_clips(&id).await?,
    }))
}

#[utoipa::path(post, path = "/panels/{panel_id}/clips", tag = "timeline", params(("panel_id" = String, Path)), request_body = ClipRequest, responses((status = 201, body = TimelineClip), (status = 403, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn create_clip(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiJson(req): ApiJson<ClipRequest>,
) -> ApiResult<(StatusCode, Json<TimelineClip>)> {
    let project = caller
        .access_to(&state, Owned::Panel(&id), Need::Write)
        .await?;
    check_motion_ref(&state, &project, req.motion_ref.as_deref()).await?;
    Ok((
        StatusCode::CREATED,
        Json(state.store.create_clip(&id, &req.into_fields()?).await?),
    ))
}

/// A `motion_ref` of the form `variation:<id>` must name one of the project's variation models.
pub(crate) async fn check_motion_ref(
    state: &AppState,
    project: &str,
    motion_ref: Option<&str>,
) -> ApiResult<()> {
    let Some(id) = motion_ref.and_then(ekonte_store::motion::variation_of_ref) else {
        return Ok(());
    };
    match state.store.variation(id).await {
        Ok(v) if v.project_id == project => Ok(()),
        Ok(_) | Err(ekonte_store::StoreError::NotFound(_)) => Err(ApiError::invalid(
            "motion_ref",
            format!("the project has no variation {id} (see /projects/{{id}}/motion/variations)"),
        )),
        Err(e) => Err(e.into()),
    }
}

async fn clip_access(state: &AppState, caller: &Caller, id: &str, need: Need) -> ApiResult<()> {
    caller.access_to(state, Owned::Clip(id), need).await?;
    Ok(())
}

#[utoipa::path(get, path = "/clips/{clip_id}", tag = "timeline", params(("clip_id" = String, Path)), responses((status = 200, body = TimelineClip), (status = 404, body = ErrorBody)))]
pub async fn get_clip(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<Json<TimelineClip>> {
    clip_access(&state, &caller, &id, Need::Read).await?;
    Ok(Json(state.store.clip(&id).await?))
}

/// Replace a clip's timing and motion.
#[utoipa::path(put, path = "/clips/{clip_id}", tag = "timeline", params(("clip_id" = String, Path)), request_body = ClipRequest, responses((status = 200, body = TimelineClip), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn update_clip(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiJson(req): ApiJson<ClipRequest>,
) -> ApiResult<Json<TimelineClip>> {
    let project = caller
        .access_to(&state, Owned::Clip(&id), Need::Write)
        .await?;
    check_motion_ref(&state, &project, req.motion_ref.as_deref()).await?;
    Ok(Json(
        state.store.update_clip(&id, &req.into_fields()?).await?,
    ))
}

#[utoipa::path(delete, path = "/clips/{clip_id}", tag = "timeline", params(("clip_id" = String, Path)), responses((status = 204), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn delete_clip(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<StatusCode> {
    clip_access(&state, &caller, &id, Need::Write).await?;
    state.store.delete_clip(&id).await?;
    Ok(no_content())
}
