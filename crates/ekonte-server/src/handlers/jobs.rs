//! Jobs over REST: read one, list a project's, cancel; and enqueue the test kind. Endpoints that
//! start heavy work elsewhere answer 202 with the job at once.

use super::page_of;
use crate::auth::{Caller, Need};
use crate::error::{ApiError, ApiResult, ErrorBody};
use crate::extract::{ApiJson, ApiQuery};
use crate::AppState;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::Json;
use ekonte_store::jobs::{Job, JobFilter, JobState, NewJob};
use ekonte_store::{Page, PageRequest};
use serde::Deserialize;
use utoipa::{IntoParams, ToSchema};

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct JobQuery {
    /// Only jobs in this state.
    state: Option<JobState>,
    /// Only jobs of this kind.
    kind: Option<String>,
    limit: Option<i64>,
    cursor: Option<String>,
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct JobRequest {
    /// Only `noop` may be enqueued directly; other kinds start from their own endpoints.
    kind: String,
    #[schema(value_type = Option<Object>)]
    payload: Option<serde_json::Value>,
    /// Attempts before the job stays failed (1–10, default 3).
    max_attempts: Option<i64>,
}

/// A job the caller may read (its project's member), or not found.
async fn job_for(state: &AppState, caller: &Caller, id: &str, need: Need) -> ApiResult<Job> {
    let job = state.store.job(id).await?;
    let project = job
        .project_id
        .as_deref()
        .ok_or_else(|| ApiError::not_found("job"))?;
    caller
        .access(state, project, need)
        .await
        .map_err(|e| e.hiding_as("job"))?;
    Ok(job)
}

#[utoipa::path(get, path = "/jobs/{job_id}", tag = "jobs", params(("job_id" = String, Path)), responses((status = 200, body = Job), (status = 404, body = ErrorBody)))]
pub async fn get_job(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<Json<Job>> {
    Ok(Json(job_for(&state, &caller, &id, Need::Read).await?))
}

/// Cancel a job that has not finished.
#[utoipa::path(post, path = "/jobs/{job_id}/cancel", tag = "jobs", params(("job_id" = String, Path)), responses((status = 200, body = Job), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody), (status = 409, body = ErrorBody)))]
pub async fn cancel_job(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<Json<Job>> {
    let job = job_for(&state, &caller, &id, Need::Write).await?;
    if job.state.is_finished() {
        return Err(ApiError::Conflict(format!(
            "the job already ended ({})",
            job.state.as_str()
        )));
    }
    Ok(Json(state.store.cancel_job(&id).await?))
}

/// A project's jobs, newest first.
#[utoipa::path(get, path = "/projects/{project_id}/jobs", tag = "jobs", params(("project_id" = String, Path), JobQuery), responses((status = 200, body = Page<Job>), (status = 404, body = ErrorBody)))]
pub async fn list_jobs(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
    ApiQuery(q): ApiQuery<JobQuery>,
) -> ApiResult<Json<Page<Job>>> {
    caller.access(&state, &project_id, Need::Read).await?;
    let (limit, before) = page_of(&PageRequest {
        limit: q.limit,
        cursor: q.cursor,
    })?;
    let filter = JobFilter {
        state: q.state,
        kind: q.kind,
    };
    Ok(Json(
        state
            .store
            .list_jobs(&project_id, &filter, limit, before.as_deref())
            .await?,
    ))
}

/// Enqueue a no-op job (for checking a deployment's workers end to end).
#[utoipa::path(post, path = "/projects/{project_id}/jobs", tag = "jobs", params(("project_id" = String, Path)), request_body = JobRequest, responses((status = 202, body = Job), (status = 403, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn create_job(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
    ApiJson(req): ApiJson<JobRequest>,
) -> ApiResult<(StatusCode, Json<Job>)> {
    caller.access(&state, &project_id, Need::Write).await?;
    if req.kind != "noop" {
        return Err(ApiError::invalid(
            "kind",
            "only `noop` jobs can be enqueued here; other jobs start from their own endpoints",
        ));
    }
    let payload = req.payload.unwrap_or_else(|| serde_json::json!({}));
    let ok_payload = payload.as_object().is_some_and(|o| {
        o.iter().all(|(k, v)| match k.as_str() {
            "sleep_ms" => v.as_u64().is_some_and(|ms| ms <= 600_000),
            "fail" => v.is_boolean(),
            _ => false,
        })
    });
    if !ok_payload {
        return Err(ApiError::invalid(
            "payload",
            "a noop payload is {\"sleep_ms\": 0–600000, \"fail\": bool}",
        ));
    }
    let attempts = req.max_attempts.unwrap_or(3);
    if !(1..=10).contains(&attempts) {
        return Err(ApiError::invalid(
            "max_attempts",
            "must be between 1 and 10",
        ));
    }
    let job = NewJob::new("noop", payload)
        .in_project(&project_id)
        .by(&caller.user_id)
        .attempts(attempts);
    Ok((StatusCode::ACCEPTED, Json(state.enqueue(job).await?)))
}
