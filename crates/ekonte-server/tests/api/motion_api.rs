//! The motion library over REST, with a real worker: BVH uploads are imported and segmented by a
//! job, clips and segments are listed, a segment's eigen-curve is served for plotting, a clip
//! exports as BVH; a broken file fails the whole job with its file and line, storing nothing.

use crate::common::{expect, spawn_apps, Client};
use ekonte_store::motion::LibraryCache;
use ekonte_worker::{Pool, WorkerConfig};
use serde_json::json;
use std::time::Duration;

#[tokio::test]
async fn upload_segment_plot_export_delete() {
    let Some(dir) = ekonte_motion::testdata::motion_dir() else {
        return;
    };
    let walk =
        std::fs::read_to_string(dir.join("bandai-namco-1/dataset-1_walk_normal_001.bvh")).unwrap();
    let bow =
        std::fs::read_to_string(dir.join("bandai-namco-1/dataset-1_bow_normal_001.bvh")).unwrap();
    for app in spawn_apps().await {
        let b = app.backend;
        let config = WorkerConfig {
            concurrency: 1,
            lease: Duration::from_secs(10),
            poll: Duration::from_millis(20),
            backoff_base: Duration::from_millis(50),
        };
        let libraries = LibraryCache::default();
        let pool = Pool::start(
            app.store.clone(),
            ekonte_worker::kinds::registry(libraries),
            config,
        );
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let pid = ann
            .post("/api/v1/projects", json!({"name": "P"}))
            .await
            .field("id");
        let base = format!("/api/v1/projects/{pid}/motion");

        // A broken file: the job fails naming the file and line; nothing is stored.
        let broken: String = walk.lines().take(40).collect::<Vec<_>>().join("\n");
        let r = ann
            .send_file(&format!("{base}/clips"), "broken.bvh", broken)
            .await;
        expect(&r, 202, b);
        let job = ann.wait_job(&r.field("id")).await;
        assert_eq!(job["state"], "failed", "{b}: {job}");
        let err = job["error"].as_str().unwrap();
        assert!(
            err.contains("broken.bvh:40"),
            "{b}: the file and line: {err}"
        );
        let clips = ann.get(&format!("{base}/clips")).await;
        assert!(clips.body["items"].as_array().unwrap().is_empty());
        // Not a BVH file at all is refused at once.
        let r = ann
            .send_file(&format!("{base}/clips"), "notes.txt", "hello".into())
            .await;
        expect(&r, 422, b);

        let r = ann
            .send_file(&format!("{base}/clips"), "walk.bvh", walk.clone())
            .await;
        expect(&r, 202, b);
        let job = ann.wait_job(&r.field("id")).await;
        assert_eq!(job["state"], "succeeded", "{b}: {job}");
        assert!(job["result"]["files"][0]["residual_m"].as_f64().unwrap() < 0.02);
        let r = ann
            .send_file(&format!("{base}/clips"), "bow.bvh", bow.clone())
            .await;
        let job = ann.wait_job(&r.field("id")).await;
        assert_eq!(job["state"], "succeeded", "{b}: {job}");

        let clips = ann.get(&format!("{base}/clips")).await;
        let items = clips.body["items"].as_array().unwrap();
        assert_eq!(items.len(), 2, "{b}");
        assert_eq!(items[0]["content"], "walk");
        assert_eq!(items[0]["fps"], 30.0);
        let walk_id = items[0]["id"].as_str().unwrap().to_string();

        let segs = ann.get(&format!("{base}/segments?clip_id={walk_id}")).await;
        expect(&segs, 200, b);
        let segs = segs.body["items"].as_array().unwrap().clone();
        assert!(!segs.is_empty(), "{b}: the walk was segmented");
        // Segments of one clip tile it.
        let mut spans: Vec<(i64, i64)> = segs
            .iter()
            .map(|s| {
                (
                    s["start_frame"].as_i64().unwrap(),
                    s["end_frame"].as_i64().unwrap(),
                )
            })
            .collect();
        spans.sort();
        assert_eq!(spans[0].0, 0);
        assert!(spans.windows(2).all(|w| w[0].1 == w[1].0), "{b}: {spans:?}");
        assert_eq!(
            spans.last().unwrap().1,
            items[0]["frames"].as_i64().unwrap()
        );
        let curve = ann
            .get(&format!(
                "{base}/segments/{}",
                segs[0]["id"].as_str().unwrap()
            ))
            .await;
        expect(&curve, 200, b);
        let n =
            curve.body["end_frame"].as_i64().unwrap() - curve.body["start_frame"].as_i64().unwrap();
        assert_eq!(curve.body["samples"].as_array().unwrap().len() as i64, n);

        let bvh = ann.get(&format!("{base}/clips/{walk_id}/bvh")).await;
        expect(&bvh, 200, b);
        let text = bvh.body.as_str().unwrap();
        let (back, _) = ekonte_motion::retarget::import_bvh_text(text, "back.bvh").unwrap();
        assert_eq!(
            back.poses.len() as i64,
            items[0]["frames"].as_i64().unwrap()
        );

        expect(
            &ann.delete(&format!("{base}/clips/{walk_id}")).await,
            204,
            b,
        );
        expect(&ann.get(&format!("{base}/clips/{walk_id}")).await, 404, b);
        pool.shutdown(Duration::from_secs(5)).await;
    }
}
