//! Projects, members and roles, characters, and the project's statuses.

use super::{no_content, page_of};
use crate::auth::{Caller, Credential, Need};
use crate::error::{ApiError, ApiResult, ErrorBody};
use crate::extract::{ApiJson, ApiQuery};
use crate::AppState;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::Json;
use ekonte_store::boards::Owned;
use ekonte_store::domain::{Color, Email, Fps, Name, Proportions, Role};
use ekonte_store::models::{Character, Member, Project, Status};
use ekonte_store::projects::{StatusFlags, StatusPatch};
use ekonte_store::{Page, PageRequest};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ProjectRequest {
    #[schema(value_type = String)]
    name: Name,
    /// Frames per second, 12–120 (default 24).
    #[schema(value_type = Option<i64>)]
    fps: Option<Fps>,
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ProjectUpdate {
    #[schema(value_type = Option<String>)]
    name: Option<Name>,
    #[schema(value_type = Option<i64>)]
    fps: Option<Fps>,
}

/// Projects you belong to (for an API token: its projects).
#[utoipa::path(get, path = "/projects", tag = "projects", params(PageRequest), responses((status = 200, body = Page<Project>), (status = 401, body = ErrorBody)))]
pub async fn list_projects(
    State(state): State<AppState>,
    caller: Caller,
    ApiQuery(q): ApiQuery<PageRequest>,
) -> ApiResult<Json<Page<Project>>> {
    let (limit, after) = page_of(&q)?;
    let only = match &caller.credential {
        Credential::Token { projects, .. } => Some(projects.as_slice()),
        Credential::Session { .. } => None,
    };
    Ok(Json(
        state
            .store
            .list_projects(&caller.user_id, only, limit, after.as_deref())
            .await?,
    ))
}

/// Create a project; you become its owner.
#[utoipa::path(post, path = "/projects", tag = "projects", request_body = ProjectRequest, responses((status = 201, body = Project), (status = 422, body = ErrorBody)))]
pub async fn create_project(
    State(state): State<AppState>,
    caller: Caller,
    ApiJson(req): ApiJson<ProjectRequest>,
) -> ApiResult<(StatusCode, Json<Project>)> {
    caller.require_session()?;
    let fps = req
        .fps
        .unwrap_or(Fps::try_from(24).map_err(ApiError::Unprocessable)?);
    Ok((
        StatusCode::CREATED,
        Json(
            state
                .store
                .create_project(&caller.user_id, &req.name, fps)
                .await?,
        ),
    ))
}

#[utoipa::path(get, path = "/projects/{project_id}", tag = "projects", params(("project_id" = String, Path)), responses((status = 200, body = Project), (status = 404, body = ErrorBody)))]
pub async fn get_project(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
) -> ApiResult<Json<Project>> {
    caller.access(&state, &project_id, Need::Read).await?;
    Ok(Json(
        state.store.project(&project_id, &caller.user_id).await?,
    ))
}

/// Rename a project or change its frame rate (owners).
#[utoipa::path(patch, path = "/projects/{project_id}", tag = "projects", params(("project_id" = String, Path)), request_body = ProjectUpdate, responses((status = 200, body = Project), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn update_project(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
    ApiJson(req): ApiJson<ProjectUpdate>,
) -> ApiResult<Json<Project>> {
    caller.access(&state, &project_id, Need::Own).await?;
    state
        .store
        .update_project(&project_id, req.name.as_ref(), req.fps)
        .await?;
    Ok(Json(
        state.store.project(&project_id, &caller.user_id).await?,
    ))
}

/// Delete a project and everything in it (owners).
#[utoipa::path(delete, path = "/projects/{project_id}", tag = "projects", params(("project_id" = String, Path)), responses((status = 204), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn delete_project(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
) -> ApiResult<StatusCode> {
    caller.access(&state, &project_id, Need::Own).await?;
    state.store.delete_project(&project_id).await?;
    state.hub.members_changed();
    Ok(no_content())
}

// --- members ---

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MemberRequest {
    /// The e-mail address of an existing account.
    #[schema(value_type = String)]
    email: Email,
    role: Role,
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RoleUpdate {
    role: Role,
}

#[utoipa::path(get, path = "/projects/{project_id}/members", tag = "projects", params(("project_id" = String, Path), PageRequest), responses((status = 200, body = Page<Member>), (status = 404, body = ErrorBody)))]
pub async fn list_members(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
    ApiQuery(q): ApiQuery<PageRequest>,
) -> ApiResult<Json<Page<Member>>> {
    caller.access(&state, &project_id, Need::Read).await?;
    let (limit, after) = page_of(&q)?;
    Ok(Json(
        state
            .store
            .list_members(&project_id, limit, after.as_deref())
            .await?,
    ))
}

/// Add a member by e-mail address (owners).
#[utoipa::path(post, path = "/projects/{project_id}/members", tag = "projects", params(("project_id" = String, Path)), request_body = MemberRequest, responses((status = 201, body = Member), (status = 403, body = ErrorBody), (status = 409, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn add_member(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
    ApiJson(req): ApiJson<MemberRequest>,
) -> ApiResult<(StatusCode, Json<Member>)> {
    caller.access(&state, &project_id, Need::Own).await?;
    let user = state
        .store
        .user_by_email(&req.email)
        .await?
        .ok_or_else(|| {
            ApiError::invalid(
                "email",
                "no ekonte account uses this address; ask them to sign up first",
            )
        })?;
    Ok((
        StatusCode::CREATED,
        Json(
            state
                .store
                .add_member(&project_id, &user.id, req.role)
                .await?,
        ),
    ))
}

/// Change a member's role (owners).
#[utoipa::path(patch, path = "/projects/{project_id}/members/{user_id}", tag = "projects", params(("project_id" = String, Path), ("user_id" = String, Path)), request_body = RoleUpdate, responses((status = 200, body = Member), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn set_role(
    State(state): State<AppState>,
    caller: Caller,
    Path((project_id, user_id)): Path<(String, String)>,
    ApiJson(req): ApiJson<RoleUpdate>,
) -> ApiResult<Json<Member>> {
    caller.access(&state, &project_id, Need::Own).await?;
    let member = state
        .store
        .set_role(&project_id, &user_id, req.role)
        .await?;
    // Open live connections check their rights again at once (a role lowered to viewer).
    state.hub.members_changed();
    Ok(Json(member))
}

/// Remove a member (owners), or leave the project yourself.
#[utoipa::path(delete, path = "/projects/{project_id}/members/{user_id}", tag = "projects", params(("project_id" = String, Path), ("user_id" = String, Path)), responses((status = 204), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn remove_member(
    State(state): State<AppState>,
    caller: Caller,
    Path((project_id, user_id)): Path<(String, String)>,
) -> ApiResult<StatusCode> {
    let need = if user_id == caller.user_id {
        Need::Read
    } else {
        Need::Own
    };
    if need == Need::Read {
        caller.require_session()?;
    }
    caller.access(&state, &project_id, need).await?;
    state.store.remove_member(&project_id, &user_id).await?;
    // The removed member's open live connections close at once.
    state.hub.members_changed();
    Ok(no_content())
}

// --- characters ---

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CharacterRequest {
    #[schema(value_type = String)]
    name: Name,
    /// `#rrggbb`
    #[schema(value_type = String, example = "#e4572e")]
    color: Color,
    proportions: Option<Proportions>,
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CharacterUpdate {
    #[schema(value_type = Option<String>)]
    name: Option<Name>,
    #[schema(value_type = Option<String>)]
    color: Option<Color>,
    proportions: Option<Proportions>,
}

#[utoipa::path(get, path = "/projects/{project_id}/characters", tag = "characters", params(("project_id" = String, Path), PageRequest), responses((status = 200, body = Page<Character>), (status = 404, body = ErrorBody)))]
pub async fn list_characters(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
    ApiQuery(q): ApiQuery<PageRequest>,
) -> ApiResult<Json<Page<Character>>> {
    caller.access(&state, &project_id, Need::Read).await?;
    let (limit, after) = page_of(&q)?;
    Ok(Json(
        state
            .store
            .list_characters(&project_id, limit, after.as_deref())
            .await?,
    ))
}

#[utoipa::path(post, path = "/projects/{project_id}/characters", tag = "characters", params(("project_id" = String, Path)), request_body = CharacterRequest, responses((status = 201, body = Character), (status = 403, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn create_character(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
    ApiJson(req): ApiJson<CharacterRequest>,
) -> ApiResult<(StatusCode, Json<Character>)> {
    caller.access(&state, &project_id, Need::Write).await?;
    let c = state
        .store
        .create_character(
            &project_id,
            &req.name,
            &req.color,
            &req.proportions.unwrap_or_default(),
        )
        .await?;
    Ok((StatusCode::CREATED, Json(c)))
}

#[utoipa::path(get, path = "/characters/{character_id}", tag = "characters", params(("character_id" = String, Path)), responses((status = 200, body = Character), (status = 404, body = ErrorBody)))]
pub async fn get_character(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<Json<Character>> {
    caller
        .access_to(&state, Owned::Character(&id), Need::Read)
        .await?;
    Ok(Json(state.store.character(&id).await?))
}

/// Change a character's name, colour or proportions (an object replaced whole: its `height_m`,
/// `arm_scale`, `leg_scale` and `body`). When its build changes, each of its figures is estimated
/// again on the new one.
#[utoipa::path(patch, path = "/characters/{character_id}", tag = "characters", params(("character_id" = String, Path)), request_body = CharacterUpdate, responses((status = 200, body = Character), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn update_character(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiJson(req): ApiJson<CharacterUpdate>,
) -> ApiResult<Json<Character>> {
    caller
        .access_to(&state, Owned::Character(&id), Need::Write)
        .await?;
    let before = state.store.character(&id).await?;
    let c = state
        .store
        .update_character(
            &id,
            req.name.as_ref(),
            req.color.as_ref(),
            req.proportions.as_ref(),
        )
        .await?;
    // Its figures were read on its old build.
    crate::handlers::pose::reestimate_after_body_change(
        &state,
        &caller,
        &id,
        &before.proportions,
        &c.proportions,
    )
    .await?;
    Ok(Json(c))
}

#[utoipa::path(delete, path = "/characters/{character_id}", tag = "characters", params(("character_id" = String, Path)), responses((status = 204), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn delete_character(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<StatusCode> {
    caller
        .access_to(&state, Owned::Character(&id), Need::Write)
        .await?;
    state.store.delete_character(&id).await?;
    Ok(no_content())
}

// --- statuses ---

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StatusRequest {
    #[schema(value_type = String)]
    name: Name,
    #[schema(value_type = String)]
    color: Color,
    #[serde(default)]
    flags: StatusFlags,
    sort_order: Option<i64>,
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StatusUpdate {
    #[schema(value_type = Option<String>)]
    name: Option<Name>,
    #[schema(value_type = Option<String>)]
    color: Option<Color>,
    flags: Option<StatusFlags>,
    sort_order: Option<i64>,
}

#[derive(Serialize, ToSchema)]
pub struct StatusList {
    items: Vec<Status>,
}

fn check_order(order: Option<i64>) -> ApiResult<()> {
    match order {
        Some(o) if !(0..=10_000).contains(&o) => Err(ApiError::invalid(
            "sort_order",
            "must be between 0 and 10000",
        )),
        _ => Ok(()),
    }
}

/// The project's statuses in order (a short list, not paginated beyond one page).
#[utoipa::path(get, path = "/projects/{project_id}/statuses", tag = "statuses", params(("project_id" = String, Path)), responses((status = 200, body = StatusList), (status = 404, body = ErrorBody)))]
pub async fn list_statuses(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
) -> ApiResult<Json<StatusList>> {
    caller.access(&state, &project_id, Need::Read).await?;
    Ok(Json(StatusList {
        items: state.store.list_statuses(&project_id).await?,
    }))
}

/// Add a status (owners).
#[utoipa::path(post, path = "/projects/{project_id}/statuses", tag = "statuses", params(("project_id" = String, Path)), request_body = StatusRequest, responses((status = 201, body = Status), (status = 403, body = ErrorBody), (status = 409, body = ErrorBody)))]
pub async fn create_status(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
    ApiJson(req): ApiJson<StatusRequest>,
) -> ApiResult<(StatusCode, Json<Status>)> {
    caller.access(&state, &project_id, Need::Own).await?;
    check_order(req.sort_order)?;
    if state.store.list_statuses(&project_id).await?.len() >= 50 {
        return Err(ApiError::Unprocessable(
            "a project has at most 50 statuses".into(),
        ));
    }
    let s = state
        .store
        .create_status(
            &project_id,
            &req.name,
            &req.color,
            req.flags,
            req.sort_order,
        )
        .await?;
    Ok((StatusCode::CREATED, Json(s)))
}

/// Change a status's name, colour, flags or order (owners).
#[utoipa::path(patch, path = "/statuses/{status_id}", tag = "statuses", params(("status_id" = String, Path)), request_body = StatusUpdate, responses((status = 200, body = Status), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn update_status(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiJson(req): ApiJson<StatusUpdate>,
) -> ApiResult<Json<Status>> {
    caller
        .access_to(&state, Owned::Status(&id), Need::Own)
        .await?;
    check_order(req.sort_order)?;
    let patch = StatusPatch {
        name: req.name,
        color: req.color,
        flags: req.flags,
        sort_order: req.sort_order,
    };
    Ok(Json(state.store.update_status(&id, patch).await?))
}

/// Delete a status; its panels move to the default status (owners).
#[utoipa::path(delete, path = "/statuses/{status_id}", tag = "statuses", params(("status_id" = String, Path)), responses((status = 204), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn delete_status(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<StatusCode> {
    caller
        .access_to(&state, Owned::Status(&id), Need::Own)
        .await?;
    state.store.delete_status(&id).await?;
    Ok(no_content())
}
