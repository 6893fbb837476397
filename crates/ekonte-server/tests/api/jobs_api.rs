//! Jobs over REST with a real worker pool: a job runs and its result is readable; a job that
//! always fails ends failed after its retries with its error readable; a queued job can be
//! cancelled and is then never run.

use crate::common::{expect, spawn_apps, Client};
use ekonte_worker::{Pool, WorkerConfig};
use serde_json::json;
use std::time::Duration;

#[tokio::test]
async fn jobs_run_fail_and_cancel() {
    for app in spawn_apps().await {
        let b = app.backend;
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let pid = ann
            .post("/api/v1/projects", json!({"name": "P"}))
            .await
            .field("id");

        // Cancelled while queued (no worker yet): it never runs.
        let queued = ann
            .post(
                &format!("/api/v1/projects/{pid}/jobs"),
                json!({"kind": "noop"}),
            )
            .await;
        expect(&queued, 202, b);
        let qid = queued.field("id");
        let c = ann
            .post(&format!("/api/v1/jobs/{qid}/cancel"), json!({}))
            .await;
        expect(&c, 200, b);
        assert_eq!(c.body["state"], "cancelled");
        expect(
            &ann.post(&format!("/api/v1/jobs/{qid}/cancel"), json!({}))
                .await,
            409,
            b,
        );

        let config = WorkerConfig {
            concurrency: 2,
            lease: Duration::from_secs(5),
            poll: Duration::from_millis(20),
            backoff_base: Duration::from_millis(50),
        };
        let pool = Pool::start(
            app.store.clone(),
            ekonte_worker::kinds::registry(Default::default()),
            config,
        );

        let ok = ann
            .post(
                &format!("/api/v1/projects/{pid}/jobs"),
                json!({"kind": "noop", "payload": {"sleep_ms": 50}}),
            )
            .await;
        expect(&ok, 202, b);
        let done = ann.wait_job(&ok.field("id")).await;
        assert_eq!(done["state"], "succeeded", "{b}: {done}");
        assert_eq!(done["result"]["ok"], true);
        assert_eq!(done["progress"], 1.0);
        assert_eq!(done["attempts"], 1);
        assert_eq!(app.store.noop_effects(&ok.field("id")).await.unwrap(), 1);

        let bad = ann
            .post(
                &format!("/api/v1/projects/{pid}/jobs"),
                json!({"kind": "noop", "payload": {"fail": true}, "max_attempts": 3}),
            )
            .await;
        expect(&bad, 202, b);
        let failed = ann.wait_job(&bad.field("id")).await;
        assert_eq!(failed["state"], "failed", "{b}: {failed}");
        assert_eq!(failed["attempts"], 3);
        assert!(
            failed["error"].as_str().unwrap().contains("asked to fail"),
            "{failed}"
        );
        assert_eq!(app.store.noop_effects(&bad.field("id")).await.unwrap(), 0);

        // The project's job list filters by state and kind.
        let list = ann
            .get(&format!("/api/v1/projects/{pid}/jobs?state=failed"))
            .await;
        expect(&list, 200, b);
        assert_eq!(list.body["items"].as_array().unwrap().len(), 1);
        let list = ann
            .get(&format!("/api/v1/projects/{pid}/jobs?kind=noop"))
            .await;
        assert_eq!(list.body["items"].as_array().unwrap().len(), 3);
        expect(
            &ann.get(&format!("/api/v1/projects/{pid}/jobs?state=sleeping"))
                .await,
            400,
            b,
        );

        // Only the test kind may be enqueued directly; payloads are checked.
        let r = ann
            .post(
                &format!("/api/v1/projects/{pid}/jobs"),
                json!({"kind": "motion.import"}),
            )
            .await;
        expect(&r, 422, b);
        let r = ann
            .post(
                &format!("/api/v1/projects/{pid}/jobs"),
                json!({"kind": "noop", "payload": {"sleep_ms": -1}}),
            )
            .await;
        expect(&r, 422, b);
        assert_eq!(r.body["error"]["details"]["field"], "payload");
        pool.shutdown(Duration::from_secs(5)).await;
    }
}
