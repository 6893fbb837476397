//! Progress: each panel's status and its derived pipeline state (drawing, pose, motion, model; see
//! `ekonte_store::progress` for how each is derived), and a storyboard's counts per status (with
//! the statuses' colours, for a bar) and per pipeline step.

use crate::auth::{Caller, Need};
use crate::error::{ApiResult, ErrorBody};
use crate::AppState;
use axum::extract::{Path, State};
use axum::Json;
use ekonte_store::boards::Owned;
use ekonte_store::progress::{PanelProgress, StoryboardProgress};

#[utoipa::path(get, path = "/panels/{panel_id}/progress", tag = "progress", params(("panel_id" = String, Path)),
    responses((status = 200, body = PanelProgress), (status = 404, body = ErrorBody)))]
pub async fn panel_progress(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<Json<PanelProgress>> {
    caller
        .access_to(&state, Owned::Panel(&id), Need::Read)
        .await?;
    Ok(Json(state.store.panel_progress(&id).await?))
}

#[utoipa::path(get, path = "/storyboards/{storyboard_id}/progress", tag = "progress", params(("storyboard_id" = String, Path)),
    responses((status = 200, body = StoryboardProgress), (status = 404, body = ErrorBody)))]
pub async fn storyboard_progress(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<Json<StoryboardProgress>> {
    caller
        .access_to(&state, Owned::Storyboard(&id), Need::Read)
        .await?;
    Ok(Json(state.store.storyboard_progress(&id).await?))
}
