//! Motion generation over REST with a real worker and the built-in library: two panels with a
//! pose each become one continuous motion over both, downloadable as BVH and glTF; a storyboard
//! with nothing drawn fails with a message saying so.

mod common;

use common::{expect, spawn_apps, Client};
use ekonte_motion::{Joint, Pose, Skeleton};
use ekonte_worker::{Pool, WorkerConfig};
use nalgebra::{UnitQuaternion, Vector3};
use serde_json::json;
use std::time::Duration;

/// A figure 4 m in front of the default panel camera (which stands at (0, 1, 4) looking at the
/// origin), in that camera's space.
fn standing(arm: f64) -> serde_json::Value {
    let mut pose = Pose::rest();
    pose.root = Vector3::new(0.0, -0.05, -4.0);
    pose.rotations[Joint::ShoulderL.index()] =
        UnitQuaternion::from_euler_angles(0.0, 0.0, -1.3 + arm);
    pose.rotations[Joint::ShoulderR.index()] =
        UnitQuaternion::from_euler_angles(0.0, 0.0, 1.3 - arm);
    let joints = Skeleton::standard().forward(&pose);
    json!({"joints": joints, "score": 1.0})
}

#[tokio::test]
async fn a_storyboard_becomes_motion() {
    for app in spawn_apps().await {
        let b = app.backend;
        app.libraries.ensure_builtin(&app.store).await.unwrap();
        let config = WorkerConfig {
            concurrency: 1,
            lease: Duration::from_secs(20),
            poll: Duration::from_millis(20),
            backoff_base: Duration::from_millis(50),
        };
        let pool = Pool::start(
            app.store.clone(),
            ekonte_worker::kinds::registry(app.libraries.clone()),
            config,
        );
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let pid = ann
            .post("/api/v1/projects", json!({"name": "P", "fps": 30}))
            .await
            .field("id");
        let cid = ann
            .post(
                &format!("/api/v1/projects/{pid}/characters"),
                json!({"name": "Hero", "color": "#ff0000"}),
            )
            .await
            .field("id");
        let sid = ann
            .post(
                &format!("/api/v1/projects/{pid}/storyboards"),
                json!({"title": "S"}),
            )
            .await
            .field("id");
        let p1 = ann
            .post(
                &format!("/api/v1/storyboards/{sid}/panels"),
                json!({"duration_frames": 30}),
            )
            .await
            .field("id");
        let p2 = ann
            .post(
                &format!("/api/v1/storyboards/{sid}/panels"),
                json!({"duration_frames": 45}),
            )
            .await
            .field("id");

        // Nothing drawn yet: the job fails and says why.
        let r = ann
            .post(&format!("/api/v1/storyboards/{sid}/motion"), json!({}))
            .await;
        expect(&r, 202, b);
        let failed = ann.wait_job(&r.field("id")).await;
        assert_eq!(failed["state"], "failed", "{b}: {failed}");
        assert!(
            failed["error"]
                .as_str()
                .unwrap()
                .contains("draw the characters"),
            "{failed}"
        );

        // A pose on each panel (as estimation would store it); the second move runs late in its panel.
        for (panel, arm) in [(&p1, 0.2), (&p2, 1.0)] {
            let strokes = json!([{"points": [[600, 200], [600, 400]]}]);
            app.store.put_figure(panel, &cid, &strokes).await.unwrap();
            let pose = standing(arm);
            app.store
                .set_figure_pose(panel, &cid, &pose, &json!([pose]))
                .await
                .unwrap();
        }
        expect(
            &ann.post(
                &format!("/api/v1/panels/{p2}/clips"),
                json!({"character_id": cid, "start_frame": 15, "end_frame": 40}),
            )
            .await,
            201,
            b,
        );

        let r = ann
            .post(&format!("/api/v1/storyboards/{sid}/motion"), json!({}))
            .await;
        expect(&r, 202, b);
        let done = ann.wait_job(&r.field("id")).await;
        assert_eq!(done["state"], "succeeded", "{b}: {done}");
        assert_eq!(
            done["result"]["frames"], 75,
            "{b}: both panels, 30 + 45 frames"
        );

        let m = ann.get(&format!("/api/v1/storyboards/{sid}/motion")).await;
        expect(&m, 200, b);
        assert_eq!(m.body["frames"], 75);
        let chars = m.body["motion"]["characters"].as_array().unwrap();
        assert_eq!(chars.len(), 1);
        assert_eq!(chars[0]["character"], cid.as_str());
        assert_eq!(
            chars[0]["motion"]["poses"].as_array().unwrap().len(),
            75,
            "{b}: one pose per frame"
        );

        let bvh = ann
            .get(&format!(
                "/api/v1/storyboards/{sid}/motion/bvh?character_id={cid}"
            ))
            .await;
        expect(&bvh, 200, b);
        let (clip, _) =
            ekonte_motion::retarget::import_bvh_text(bvh.body.as_str().unwrap(), "out.bvh")
                .unwrap();
        assert_eq!(clip.poses.len(), 75);
        expect(
            &ann.get(&format!(
                "/api/v1/storyboards/{sid}/motion/bvh?character_id=nobody"
            ))
            .await,
            404,
            b,
        );

        let http = reqwest::Client::new();
        let cookie = match &ann.auth {
            common::Auth::Session { cookie, .. } => cookie.clone(),
            _ => unreachable!("ann signed in with a password"),
        };
        let glb = http
            .get(format!("{}/api/v1/storyboards/{sid}/motion/glb", app.base))
            .header("cookie", cookie)
            .send()
            .await
            .unwrap();
        assert_eq!(glb.status(), 200);
        assert_eq!(glb.headers()["content-type"], "model/gltf-binary");
        let bytes = glb.bytes().await.unwrap();
        assert_eq!(&bytes[..4], b"glTF", "{b}: a glTF binary");
        assert_eq!(
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            bytes.len()
        );

        // One panel alone.
        let r = ann
            .post(&format!("/api/v1/panels/{p1}/motion"), json!({}))
            .await;
        expect(&r, 202, b);
        assert_eq!(ann.wait_job(&r.field("id")).await["state"], "succeeded");
        let m = ann
            .get(&format!("/api/v1/storyboards/{sid}/motion?panel_id={p1}"))
            .await;
        assert_eq!(m.body["frames"], 30, "{b}");
        pool.shutdown(Duration::from_secs(5)).await;
    }
}
