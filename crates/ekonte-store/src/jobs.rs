//! The job queue: rows that workers claim with a lease.
//!
//! A job is `queued` until a worker claims it (`running`, with `lease_owner` and
//! `lease_expires_at`). The worker renews the lease while it works and records progress; it ends
//! the job `succeeded` or, on error, puts it back `queued` with an exponential backoff until its
//! attempts run out (`failed`). A job whose lease lapses — its worker died — is claimed again, and
//! when that happens with no attempts left it fails with the reason. Every write after the claim is
//! conditional on still holding the lease, so a worker that lost its job cannot complete it.
//!
//! Claiming is one statement: on PostgreSQL it picks the row `FOR UPDATE SKIP LOCKED`, so many
//! workers claim in parallel without waiting on each other; on SQLite the statement runs in the
//! single writer's transaction.

use crate::models::to_json;
use crate::{new_id, now, Backend, Page, Result, Store, StoreError};
use serde::Serialize;
use sqlx::any::AnyRow;
use sqlx::Row;
use utoipa::ToSchema;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum JobState {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

impl JobState {
    pub fn as_str(self) -> &'static str {
        match self {
            JobState::Queued => "queued",
            JobState::Running => "running",
            JobState::Succeeded => "succeeded",
            JobState::Failed => "failed",
            JobState::Cancelled => "cancelled",
        }
    }

    pub fn parse(s: &str) -> Option<JobState> {
        Some(match s {
            "queued" => JobState::Queued,
            "running" => JobState::Running,
            "succeeded" => JobState::Succeeded,
            "failed" => JobState::Failed,
            "cancelled" => JobState::Cancelled,
            _ => return None,
        })
    }

    pub fn is_finished(self) -> bool {
        matches!(
            self,
            JobState::Succeeded | JobState::Failed | JobState::Cancelled
        )
    }
}

#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct Job {
    pub id: String,
    pub project_id: Option<String>,
    pub kind: String,
    #[schema(value_type = Object)]
    pub payload: serde_json::Value,
    pub state: JobState,
    pub attempts: i64,
    pub max_attempts: i64,
    /// 0 to 1.
    pub progress: f64,
    pub progress_message: String,
    #[schema(value_type = Option<Object>)]
    pub result: Option<serde_json::Value>,
    /// The last error (kept while a retry is pending, and on failure).
    pub error: Option<String>,
    /// Not claimed before this time (backoff).
    pub run_after: String,
    pub lease_owner: Option<String>,
    pub lease_expires_at: Option<String>,
    pub created_by: Option<String>,
    pub created_at: String,
    pub updated_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
}

/// A job to enqueue.
#[derive(Clone, Debug)]
pub struct NewJob {
    pub project_id: Option<String>,
    pub kind: String,
    pub payload: serde_json::Value,
    pub max_attempts: i64,
    pub created_by: Option<String>,
    /// The storyboard the job is about, whose live channel pushes its progress.
    pub storyboard_id: Option<String>,
}

impl NewJob {
    pub fn new(kind: &str, payload: serde_json::Value) -> NewJob {
        NewJob {
            storyboard_id: None,
            project_id: None,
            kind: kind.to_string(),
            payload,
            max_attempts: 3,
            created_by: None,
        }
    }

    pub fn in_project(mut self, project_id: &str) -> NewJob {
        self.project_id = Some(project_id.to_string());
        self
    }

    pub fn about_storyboard(mut self, storyboard_id: &str) -> NewJob {
        self.storyboard_id = Some(storyboard_id.to_string());
        self
    }

    pub fn by(mut self, user_id: &str) -> NewJob {
        self.created_by = Some(user_id.to_string());
        self
    }

    pub fn attempts(mut self, n: i64) -> NewJob {
        self.max_attempts = n.clamp(1, 100);
        self
    }
}

/// Filters for listing a project's jobs.
#[derive(Clone, Debug, Default)]
pub struct JobFilter {
    pub state: Option<JobState>,
    pub kind: Option<String>,
}

const JOB_COLUMNS: &str = "id, project_id, kind, payload, state, attempts, max_attempts, progress, progress_message, \
    result, error, run_after, lease_owner, lease_expires_at, created_by, created_at, updated_at, started_at, finished_at";

fn job_from_row(row: &AnyRow) -> Result<Job> {
    let payload: String = row.try_get("payload")?;
    let result: Option<String> = row.try_get("result")?;
    let state: String = row.try_get("state")?;
    Ok(Job {
        id: row.try_get("id")?,
        project_id: row.try_get("project_id")?,
        kind: row.try_get("kind")?,
        payload: crate::models::from_json(&payload)?,
        state: JobState::parse(&state)
            .ok_or_else(|| StoreError::Corrupt(format!("job state {state}")))?,
        attempts: row.try_get("attempts")?,
        max_attempts: row.try_get("max_attempts")?,
        progress: row.try_get("progress")?,
        progress_message: row.try_get("progress_message")?,
        result: result
            .as_deref()
            .map(crate::models::from_json)
            .transpose()?,
        error: row.try_get("error")?,
        run_after: row.try_get("run_after")?,
        lease_owner: row.try_get("lease_owner")?,
        lease_expires_at: row.try_get("lease_expires_at")?,
        created_by: row.try_get("created_by")?,
        created_at: row.try_get("created_at")?,
        updated_at: row.try_get("updated_at")?,
        started_at: row.try_get("started_at")?,
        finished_at: row.try_get("finished_at")?,
    })
}

/// A time `ms` milliseconds from now, in the stored format.
fn now_plus_ms(ms: i64) -> String {
    (chrono::Utc::now() + chrono::Duration::milliseconds(ms))
        .to_rfc3339_opts(chrono::SecondsFormat::Millis, true)
}

impl Store {
    pub async fn enqueue(&self, job: NewJob) -> Result<Job> {
        let id = new_id();
        let at = now();
        sqlx::query(
            "INSERT INTO jobs (id, project_id, kind, payload, state, attempts, max_attempts, run_after, created_by, created_at, updated_at, storyboard_id) \
             VALUES ($1, $2, $3, $4, 'queued', 0, $5, $6, $7, $6, $6, $8)",
        )
        .bind(&id)
        .bind(&job.project_id)
        .bind(&job.kind)
        .bind(to_json(&job.payload))
        .bind(job.max_attempts)
        .bind(&at)
        .bind(&job.created_by)
        .bind(&job.storyboard_id)
        .execute(&mut *self.conn().await?)
        .await?;
        self.job(&id).await
    }

    pub async fn job(&self, id: &str) -> Result<Job> {
        let row = sqlx::query(&format!("SELECT {JOB_COLUMNS} FROM jobs WHERE id = $1"))
            .bind(id)
            .fetch_optional(&mut *self.conn().await?)
            .await?
            .ok_or(StoreError::NotFound("job"))?;
        job_from_row(&row)
    }

    /// A project's jobs, newest first.
    pub async fn list_jobs(
        &self,
        project_id: &str,
        filter: &JobFilter,
        limit: i64,
        before: Option<&str>,
    ) -> Result<Page<Job>> {
        let rows = sqlx::query(&format!(
            "SELECT {JOB_COLUMNS} FROM jobs WHERE project_id = $1 AND ($2 = '' OR state = $2) AND ($3 = '' OR kind = $3) \
             AND ($4 = '' OR id < $4) ORDER BY id DESC LIMIT $5"
        ))
        .bind(project_id)
        .bind(filter.state.map_or("", JobState::as_str))
        .bind(filter.kind.as_deref().unwrap_or(""))
        .bind(before.unwrap_or(""))
        .bind(limit + 1)
        .fetch_all(&mut *self.conn().await?)
        .await?;
        let jobs = rows.iter().map(job_from_row).collect::<Result<Vec<_>>>()?;
        Ok(Page::from_rows(jobs, limit, |j| j.id.clone()))
    }

    /// Claims the next runnable job for `worker`, holding it for `lease_ms`. Jobs whose lease
    /// lapsed with no attempts left are failed first.
    pub async fn claim_job(&self, worker: &str, lease_ms: i64) -> Result<Option<Job>> {
        let at = now();
        let mut conn = self.conn_unflushed().await?;
        sqlx::query(
            "UPDATE jobs SET state = 'failed', finished_at = $1, updated_at = $1, lease_owner = NULL, \
             error = COALESCE(error || '; ', '') || 'the worker running it stopped (lease lapsed) and no attempts are left' \
             WHERE state = 'running' AND lease_expires_at < $1 AND attempts >= max_attempts",
        )
        .bind(&at)
        .execute(&mut *conn)
        .await?;
        let lock = match self.backend() {
            Backend::Postgres => "FOR UPDATE SKIP LOCKED",
            Backend::Sqlite => "",
        };
        let row = sqlx::query(&format!(
            "UPDATE jobs SET state = 'running', lease_owner = $1, lease_expires_at = $2, attempts = attempts + 1, \
             started_at = COALESCE(started_at, $3), updated_at = $3 \
             WHERE id = (SELECT id FROM jobs WHERE (state = 'queued' AND run_after <= $3) \
                 OR (state = 'running' AND lease_expires_at < $3) ORDER BY run_after, id LIMIT 1 {lock}) \
             RETURNING {JOB_COLUMNS}"
        ))
        .bind(worker)
        .bind(now_plus_ms(lease_ms))
        .bind(&at)
        .fetch_optional(&mut *conn)
        .await?;
        row.as_ref().map(job_from_row).transpose()
    }

    /// Extends the lease and records progress; false when the worker no longer holds the job
    /// (it was cancelled, or its lease lapsed and another worker took it).
    pub async fn renew_job(
        &self,
        id: &str,
        worker: &str,
        lease_ms: i64,
        progress: f64,
        message: &str,
    ) -> Result<bool> {
        let progress = if progress.is_finite() {
            progress.clamp(0.0, 1.0)
        } else {
            0.0
        };
        let done = sqlx::query(
            "UPDATE jobs SET lease_expires_at = $1, progress = $2, progress_message = $3, updated_at = $4 \
             WHERE id = $5 AND lease_owner = $6 AND state = 'running'",
        )
        .bind(now_plus_ms(lease_ms))
        .bind(progress)
        .bind(message)
        .bind(now())
        .bind(id)
        .bind(worker)
        .execute(&mut *self.conn().await?)
        .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Ends a job successfully; false when the worker no longer held it.
    pub async fn complete_job(
        &self,
        id: &str,
        worker: &str,
        result: &serde_json::Value,
    ) -> Result<bool> {
        let mut tx = self.begin_write().await?;
        let ok = complete_in(&mut tx, id, worker, result).await?;
        tx.commit().await?;
        Ok(ok)
    }

    /// Completes a no-op job together with its effect row, in one transaction.
    pub async fn complete_noop_job(
        &self,
        id: &str,
        worker: &str,
        result: &serde_json::Value,
    ) -> Result<bool> {
        let mut tx = self.begin_write().await?;
        if !complete_in(&mut tx, id, worker, result).await? {
            return Ok(false);
        }
        sqlx::query("INSERT INTO noop_runs (job_id, worker, created_at) VALUES ($1, $2, $3)")
            .bind(id)
            .bind(worker)
            .bind(now())
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(true)
    }

    /// How many times each no-op job took effect (for tests and benchmarks).
    pub async fn noop_effects(&self, job_id: &str) -> Result<i64> {
        Ok(
            sqlx::query_scalar("SELECT COUNT(*) FROM noop_runs WHERE job_id = $1")
                .bind(job_id)
                .fetch_one(&mut *self.conn().await?)
                .await?,
        )
    }

    /// The workers that completed no-op jobs, with how many each.
    pub async fn noop_workers(&self) -> Result<Vec<(String, i64)>> {
        let rows = sqlx::query(
            "SELECT worker, COUNT(*) AS n FROM noop_runs GROUP BY worker ORDER BY worker",
        )
        .fetch_all(&mut *self.conn().await?)
        .await?;
        rows.iter()
            .map(|r| Ok((r.try_get("worker")?, r.try_get("n")?)))
            .collect()
    }

    /// Records a failed attempt: back to the queue after `retry_in_ms`, or failed for good when
    /// no attempts are left (or `permanent`). Returns the job's new state, or none when the
    /// worker no longer held it.
    pub async fn fail_job(
        &self,
        id: &str,
        worker: &str,
        error: &str,
        retry_in_ms: i64,
        permanent: bool,
    ) -> Result<Option<JobState>> {
        let at = now();
        let error: String = error.chars().take(4000).collect();
        let row = sqlx::query(
            "UPDATE jobs SET \
               state = CASE WHEN $1 = 1 OR attempts >= max_attempts THEN 'failed' ELSE 'queued' END, \
               finished_at = CASE WHEN $1 = 1 OR attempts >= max_attempts THEN $2 ELSE NULL END, \
               run_after = $3, error = $4, lease_owner = NULL, lease_expires_at = NULL, updated_at = $2 \
             WHERE id = $5 AND lease_owner = $6 AND state = 'running' RETURNING state",
        )
        .bind(permanent as i64)
        .bind(&at)
        .bind(now_plus_ms(retry_in_ms.max(0)))
        .bind(&error)
        .bind(id)
        .bind(worker)
        .fetch_optional(&mut *self.conn().await?)
        .await?;
        Ok(match row {
            Some(r) => JobState::parse(&r.try_get::<String, _>("state")?),
            None => None,
        })
    }

    /// Cancels a job that has not finished; a running worker notices at its next renewal.
    pub async fn cancel_job(&self, id: &str) -> Result<Job> {
        let at = now();
        sqlx::query(
            "UPDATE jobs SET state = 'cancelled', finished_at = $1, updated_at = $1, lease_owner = NULL \
             WHERE id = $2 AND state IN ('queued', 'running')",
        )
        .bind(&at)
        .bind(id)
        .execute(&mut *self.conn().await?)
        .await?;
        self.job(id).await
    }

    /// A storyboard's jobs changed after `since` (a stored timestamp), oldest change first.
    pub async fn storyboard_jobs_since(
        &self,
        storyboard_id: &str,
        since: &str,
    ) -> Result<Vec<Job>> {
        let rows = sqlx::query(&format!(
            "SELECT {JOB_COLUMNS} FROM jobs WHERE storyboard_id = $1 AND updated_at >= $2 ORDER BY updated_at, id LIMIT 200"
        ))
        .bind(storyboard_id)
        .bind(since)
        .fetch_all(&mut *self.conn().await?)
        .await?;
        rows.iter().map(job_from_row).collect()
    }

    /// Counts of jobs by state (for benchmarks and the health page).
    pub async fn job_counts(&self) -> Result<Vec<(String, i64)>> {
        let rows =
            sqlx::query("SELECT state, COUNT(*) AS n FROM jobs GROUP BY state ORDER BY state")
                .fetch_all(&mut *self.conn().await?)
                .await?;
        rows.iter()
            .map(|r| Ok((r.try_get("state")?, r.try_get("n")?)))
            .collect()
    }
}

async fn complete_in(
    tx: &mut crate::WriteTx,
    id: &str,
    worker: &str,
    result: &serde_json::Value,
) -> Result<bool> {
    let at = now();
    let done = sqlx::query(
        "UPDATE jobs SET state = 'succeeded', result = $1, progress = 1, finished_at = $2, updated_at = $2, \
         lease_owner = NULL, lease_expires_at = NULL WHERE id = $3 AND lease_owner = $4 AND state = 'running'",
    )
    .bind(to_json(result))
    .bind(&at)
    .bind(id)
    .bind(worker)
    .execute(&mut **tx)
    .await?;
    Ok(done.rows_affected() == 1)
}
