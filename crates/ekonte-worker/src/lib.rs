//! The job runner: a pool of workers that claim jobs from the database, run them, renew their
//! leases while they run, and record the outcome. `ekonte serve` runs a pool inside itself;
//! `ekonte worker` runs one on its own against the same database.
//!
//! CPU-heavy handlers run their work with `spawn_blocking`, so the async threads stay free for
//! lease renewals and HTTP.

pub mod digest;
pub mod kinds;
pub mod mail;
pub mod raster;

use ekonte_store::jobs::{Job, JobState};
use ekonte_store::Store;
use futures::future::BoxFuture;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{watch, Semaphore};

/// Why a job failed.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    /// Worth retrying (a service was down, a transient database error).
    #[error("{0}")]
    Retry(String),
    /// Retrying will not help (bad payload, missing rows).
    #[error("{0}")]
    Permanent(String),
}

impl From<ekonte_store::StoreError> for JobError {
    fn from(e: ekonte_store::StoreError) -> Self {
        match e {
            ekonte_store::StoreError::NotFound(w) => JobError::Permanent(format!("{w} not found")),
            ekonte_store::StoreError::Invalid(m) => JobError::Permanent(m),
            other => JobError::Retry(other.to_string()),
        }
    }
}

/// What a handler sees of its job while it runs.
#[derive(Clone)]
pub struct JobContext {
    pub store: Store,
    pub job: Job,
    pub worker_id: String,
    progress: Arc<Mutex<(f64, String)>>,
    lost: Arc<AtomicBool>,
}

impl JobContext {
    /// Reports progress (0–1 and a message); stored at the next lease renewal.
    pub fn progress(&self, fraction: f64, message: impl Into<String>) {
        let mut p = self.progress.lock().unwrap_or_else(|e| e.into_inner());
        *p = (fraction, message.into());
    }

    /// True once the job was cancelled or its lease lost: the handler should stop.
    pub fn should_stop(&self) -> bool {
        self.lost.load(Ordering::Relaxed)
    }
}

/// Runs one kind of job. The returned value is stored as the job's result.
pub trait JobHandler: Send + Sync {
    fn run(&self, ctx: JobContext) -> BoxFuture<'static, Result<serde_json::Value, JobError>>;

    /// Whether success is recorded by the handler itself in its own transaction (true only for
    /// kinds whose effect must commit atomically with completion).
    fn completes_itself(&self) -> bool {
        false
    }
}

/// Worker settings.
#[derive(Clone, Debug)]
pub struct WorkerConfig {
    /// Jobs run at once by this pool.
    pub concurrency: usize,
    /// How long a claim holds a job without renewal; renewed every third of it.
    pub lease: Duration,
    /// Wait between polls when the queue is empty.
    pub poll: Duration,
    /// First retry delay; doubles with each attempt, capped at five minutes.
    pub backoff_base: Duration,
}

impl Default for WorkerConfig {
    fn default() -> Self {
        WorkerConfig {
            concurrency: std::thread::available_parallelism().map_or(2, |n| n.get()),
            lease: Duration::from_secs(30),
            poll: Duration::from_millis(250),
            backoff_base: Duration::from_secs(2),
        }
    }
}

/// The handlers by kind.
pub type Registry = HashMap<String, Arc<dyn JobHandler>>;

/// A running pool; dropping the handle does not stop it, `shutdown` does.
pub struct Pool {
    stop: watch::Sender<bool>,
    task: tokio::task::JoinHandle<()>,
    wake: Arc<tokio::sync::Notify>,
    pub worker_id: String,
}

impl Pool {
    /// Starts a pool of `config.concurrency` workers.
    pub fn start(store: Store, registry: Registry, config: WorkerConfig) -> Pool {
        let worker_id = format!(
            "{}-{}-{}",
            std::env::var("HOSTNAME").unwrap_or_else(|_| "worker".into()),
            std::process::id(),
            &ekonte_store::new_id()[24..]
        );
        let (stop, stop_rx) = watch::channel(false);
        let wake = Arc::new(tokio::sync::Notify::new());
        let task = tokio::spawn(run_pool(
            store,
            Arc::new(registry),
            config,
            worker_id.clone(),
            stop_rx,
            wake.clone(),
        ));
        Pool {
            stop,
            task,
            wake,
            worker_id,
        }
    }

    /// Wakes the pool to look for work now (after an enqueue in the same process).
    pub fn nudge(&self) {
        self.wake.notify_one();
    }

    /// A handle that nudges the pool, for the server.
    pub fn waker(&self) -> Arc<tokio::sync::Notify> {
        self.wake.clone()
    }

    /// Stops claiming, and waits up to `grace` for running jobs; the rest keep their lease and
    /// are picked up again after it lapses.
    pub async fn shutdown(self, grace: Duration) {
        let _ = self.stop.send(true);
        let _ = tokio::time::timeout(grace, self.task).await;
    }
}

async fn run_pool(
    store: Store,
    registry: Arc<Registry>,
    config: WorkerConfig,
    worker_id: String,
    mut stop: watch::Receiver<bool>,
    wake: Arc<tokio::sync::Notify>,
) {
    let slots = Arc::new(Semaphore::new(config.concurrency.max(1)));
    let mut running = tokio::task::JoinSet::new();
    loop {
        if *stop.borrow() {
            break;
        }
        let permit = tokio::select! {
            p = slots.clone().acquire_owned() => match p { Ok(p) => p, Err(_) => break },
            _ = stop.changed() => break,
        };
        match store
            .claim_job(&worker_id, config.lease.as_millis() as i64)
            .await
        {
            Ok(Some(job)) => {
                let (store, registry, config, worker_id) = (
                    store.clone(),
                    registry.clone(),
                    config.clone(),
                    worker_id.clone(),
                );
                running.spawn(async move {
                    run_job(store, &registry, &config, &worker_id, job).await;
                    drop(permit);
                });
            }
            Ok(None) => {
                drop(permit);
                tokio::select! {
                    _ = tokio::time::sleep(config.poll) => {},
                    _ = wake.notified() => {},
                    _ = stop.changed() => break,
                }
            }
            Err(e) => {
                drop(permit);
                tracing::warn!(error = %e, "claiming a job failed; retrying");
                tokio::time::sleep(config.poll * 4).await;
            }
        }
        // Reap finished tasks so the set does not grow.
        while running.try_join_next().is_some() {}
    }
    while running.join_next().await.is_some() {}
}

async fn run_job(
    store: Store,
    registry: &Registry,
    config: &WorkerConfig,
    worker_id: &str,
    job: Job,
) {
    use tracing::Instrument;
    let span = tracing::info_span!("job", id = %job.id, kind = %job.kind, attempt = job.attempts);
    run_job_inner(store, registry, config, worker_id, job)
        .instrument(span)
        .await
}

async fn run_job_inner(
    store: Store,
    registry: &Registry,
    config: &WorkerConfig,
    worker_id: &str,
    job: Job,
) {
    let Some(handler) = registry.get(&job.kind).cloned() else {
        let msg = format!("no handler for job kind {:?}", job.kind);
        let _ = store.fail_job(&job.id, worker_id, &msg, 0, true).await;
        tracing::warn!("{msg}");
        return;
    };
    let ctx = JobContext {
        store: store.clone(),
        job: job.clone(),
        worker_id: worker_id.to_string(),
        progress: Arc::new(Mutex::new((job.progress, String::new()))),
        lost: Arc::new(AtomicBool::new(false)),
    };
    // Renew the lease while the handler works.
    let renewer = {
        let ctx = ctx.clone();
        let lease_ms = config.lease.as_millis() as i64;
        let every = config.lease / 3;
        tokio::spawn(async move {
            loop {
                tokio::time::sleep(every).await;
                let (p, m) = ctx
                    .progress
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .clone();
                match ctx
                    .store
                    .renew_job(&ctx.job.id, &ctx.worker_id, lease_ms, p, &m)
                    .await
                {
                    Ok(true) => {}
                    Ok(false) => {
                        ctx.lost.store(true, Ordering::Relaxed);
                        break;
                    }
                    Err(e) => tracing::warn!(error = %e, "renewing a lease failed"),
                }
            }
        })
    };
    let outcome = handler.run(ctx.clone()).await;
    renewer.abort();
    if ctx.should_stop() {
        tracing::info!("job was cancelled or taken over; its outcome is dropped");
        return;
    }
    match outcome {
        Ok(result) => {
            if handler.completes_itself() {
                return;
            }
            match store.complete_job(&job.id, worker_id, &result).await {
                Ok(true) => tracing::info!("job succeeded"),
                Ok(false) => tracing::info!("job finished after losing its lease; outcome dropped"),
                Err(e) => {
                    tracing::warn!(error = %e, "recording success failed; the job will run again")
                }
            }
        }
        Err(err) => {
            let permanent = matches!(err, JobError::Permanent(_));
            let delay = backoff(config.backoff_base, job.attempts);
            match store
                .fail_job(
                    &job.id,
                    worker_id,
                    &err.to_string(),
                    delay.as_millis() as i64,
                    permanent,
                )
                .await
            {
                Ok(Some(JobState::Failed)) => tracing::warn!(error = %err, "job failed"),
                Ok(_) => {
                    tracing::info!(error = %err, retry_in_ms = delay.as_millis() as u64, "job will retry")
                }
                Err(e) => tracing::warn!(error = %e, "recording a failure failed"),
            }
        }
    }
}

/// The wait before retry `attempt` (1-based): base × 2^(attempt−1), at most five minutes.
pub fn backoff(base: Duration, attempt: i64) -> Duration {
    let exp = (attempt.max(1) - 1).min(16) as u32;
    (base * 2u32.pow(exp)).min(Duration::from_secs(300))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_and_caps() {
        let b = Duration::from_millis(100);
        assert_eq!(backoff(b, 1), Duration::from_millis(100));
        assert_eq!(backoff(b, 2), Duration::from_millis(200));
        assert_eq!(backoff(b, 4), Duration::from_millis(800));
        assert_eq!(backoff(b, 40), Duration::from_secs(300));
    }
}

/// Worker settings as flags and environment variables (shared by `serve` and `worker`).
#[derive(Clone, Debug, clap::Args)]
pub struct WorkerSettings {
    /// Jobs run at once (default: the number of cores; 0 runs no worker in `serve`).
    #[arg(long, env = "EKONTE_WORKERS")]
    pub workers: Option<usize>,
    /// Seconds a claimed job is held without renewal; a worker that dies loses its jobs after this.
    #[arg(long, env = "EKONTE_JOB_LEASE_SECS", default_value_t = 30.0)]
    pub lease_secs: f64,
    /// First retry delay in milliseconds, doubling with each attempt.
    #[arg(long, env = "EKONTE_JOB_BACKOFF_MS", default_value_t = 2000)]
    pub backoff_ms: u64,
    /// Milliseconds between polls of an empty queue.
    #[arg(long, env = "EKONTE_JOB_POLL_MS", default_value_t = 250)]
    pub poll_ms: u64,
    /// The From address of ekonte's mail (the SMTP server itself is `--smtp`).
    #[arg(
        long,
        env = "EKONTE_MAIL_FROM",
        default_value = "ekonte <ekonte@localhost>"
    )]
    pub mail_from: String,
    /// Seconds to wait for the SMTP server before an attempt counts as failed (and is retried).
    #[arg(long, env = "EKONTE_SMTP_TIMEOUT_SECS", default_value_t = 20)]
    pub smtp_timeout_secs: u64,
    /// The hour of the day (UTC, 0–23) at which members who chose a daily digest get it, or `off`.
    #[arg(long, env = "EKONTE_DIGEST_HOUR", default_value = "7")]
    pub digest_hour: digest::DigestHour,
}

impl WorkerSettings {
    /// How this worker sends mail through the SMTP server `smtp` (`--smtp`), if one is set.
    pub fn mail(&self, smtp: Option<&str>) -> Option<mail::MailConfig> {
        smtp.filter(|s| !s.is_empty()).map(|url| mail::MailConfig {
            smtp_url: url.to_string(),
            from: self.mail_from.clone(),
            timeout: Duration::from_secs(self.smtp_timeout_secs.clamp(1, 600)),
        })
    }

    /// The pool configuration, or none when workers are disabled.
    pub fn config(&self) -> Option<WorkerConfig> {
        let default = WorkerConfig::default();
        let concurrency = self.workers.unwrap_or(default.concurrency);
        if concurrency == 0 {
            return None;
        }
        let lease = if self.lease_secs.is_finite() && self.lease_secs >= 0.3 {
            self.lease_secs
        } else {
            30.0
        };
        Some(WorkerConfig {
            concurrency,
            lease: Duration::from_secs_f64(lease),
            poll: Duration::from_millis(self.poll_ms.clamp(5, 60_000)),
            backoff_base: Duration::from_millis(self.backoff_ms.min(300_000)),
        })
    }
}
