//! The kinds of job, each a [`JobHandler`](crate::JobHandler).

use crate::{JobContext, JobError, JobHandler, Registry};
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

/// Every kind this build knows.
pub fn registry() -> Registry {
    let mut r = Registry::new();
    r.insert("noop".into(), Arc::new(Noop));
    r
}
