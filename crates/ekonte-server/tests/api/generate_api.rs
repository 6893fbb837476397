//! Motion generation over REST with a real worker and the built-in library: two panels with a
//! pose each become one continuous motion over both, downloadable as BVH and glTF; a storyboard
//! with nothing drawn fails with a message saying so. Variation models: built by name from several
//! library clips of one action, sampled as BVH, and used by a timeline clip (`motion_ref`
//! `variation:<id>`, seed, amount) so generation changes between the keys and keeps the keys.

use crate::common::{expect, hero_and_storyboard, spawn_apps, Auth, Client};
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
        let (cid, sid) = hero_and_storyboard(&ann, &pid).await;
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
            Auth::Session { cookie, .. } => cookie.clone(),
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

/// The ids of `n` built-in clips showing `content`.
async fn library_clips(ann: &Client, pid: &str, content: &str, n: usize) -> Vec<String> {
    let mut out = Vec::new();
    let mut cursor = String::new();
    loop {
        let page = ann
            .get(&format!(
                "/api/v1/projects/{pid}/motion/clips?limit=200{cursor}"
            ))
            .await;
        for c in page.body["items"].as_array().unwrap() {
            if c["content"] == content && out.len() < n {
                out.push(c["id"].as_str().unwrap().to_string());
            }
        }
        match page.body["next_cursor"].as_str() {
            Some(next) if out.len() < n => cursor = format!("&cursor={next}"),
            _ => return out,
        }
    }
}

#[tokio::test]
async fn variations_are_built_sampled_and_used_by_timeline_clips() {
    for app in spawn_apps().await {
        let b = app.backend;
        app.libraries.ensure_builtin(&app.store).await.unwrap();
        let pool = Pool::start(
            app.store.clone(),
            ekonte_worker::kinds::registry(app.libraries.clone()),
            WorkerConfig {
                concurrency: 1,
                lease: Duration::from_secs(20),
                poll: Duration::from_millis(20),
                backoff_base: Duration::from_millis(50),
            },
        );
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let pid = ann
            .post("/api/v1/projects", json!({"name": "P", "fps": 30}))
            .await
            .field("id");
        let waves = library_clips(&ann, &pid, "wave", 3).await;
        assert_eq!(waves.len(), 3, "{b}: the built-in library has waves");
        let base = format!("/api/v1/projects/{pid}/motion/variations");

        let r = ann
            .post(&base, json!({"name": "waves", "clip_ids": waves}))
            .await;
        expect(&r, 201, b);
        let vid = r.field("id");
        assert_eq!(r.body["motion_ref"], format!("variation:{vid}"));
        assert_eq!(r.body["content"], "wave");
        assert_eq!(r.body["clip_ids"], json!(waves));
        assert!(
            waves.contains(&r.field("medoid_clip_id")),
            "{b}: {}",
            r.body
        );
        let frames = r.body["frames"].as_u64().unwrap() as usize;
        assert!(frames > 10, "{b}: {}", r.body);
        assert_eq!(r.body["spread"].as_array().unwrap().len(), frames);
        let sigmas = r.body["sigmas"].as_array().unwrap();
        assert!(
            !sigmas.is_empty() && sigmas.len() <= 2,
            "{b}: three performances span one or two modes: {sigmas:?}"
        );
        assert!(sigmas[0].as_f64().unwrap() > 0.0);

        // Bad requests say what is wrong.
        let again = ann
            .post(&base, json!({"name": "waves", "clip_ids": waves}))
            .await;
        expect(&again, 409, b);
        let one = ann
            .post(&base, json!({"name": "one", "clip_ids": [waves[0]]}))
            .await;
        expect(&one, 422, b);
        let twice = ann
            .post(
                &base,
                json!({"name": "twice", "clip_ids": [waves[0], waves[0]]}),
            )
            .await;
        expect(&twice, 422, b);
        assert!(
            twice.body.to_string().contains("given twice"),
            "{}",
            twice.body
        );
        let unknown = ann
            .post(&base, json!({"name": "u", "clip_ids": [waves[0], "nope"]}))
            .await;
        expect(&unknown, 422, b);
        assert!(
            unknown.body.to_string().contains("clip_ids[1]"),
            "{}",
            unknown.body
        );
        expect(
            &ann.post(&base, json!({"name": " ", "clip_ids": waves}))
                .await,
            422,
            b,
        );

        let list = ann.get(&base).await;
        expect(&list, 200, b);
        assert_eq!(list.body["items"].as_array().unwrap().len(), 1);
        expect(&ann.get(&format!("{base}/{vid}")).await, 200, b);
        expect(&ann.get(&format!("{base}/nope")).await, 404, b);

        // Samples: seeded, so repeatable; a sample is a BVH of the common timeline's length.
        let sample = |seed: u64, amount: f64| {
            let url = format!("{base}/{vid}/sample?seed={seed}&amount={amount}");
            let ann = &ann;
            async move { ann.get(&url).await }
        };
        let s1 = sample(3, 1.0).await;
        expect(&s1, 200, b);
        let text = s1.body.as_str().unwrap().to_string();
        let (clip, _) = ekonte_motion::retarget::import_bvh_text(&text, "s.bvh").unwrap();
        assert_eq!(clip.poses.len(), frames, "{b}");
        assert_eq!(sample(3, 1.0).await.body.as_str().unwrap(), text);
        assert_ne!(sample(4, 1.0).await.body.as_str().unwrap(), text);
        expect(&sample(3, 5.0).await, 422, b);

        // A storyboard with two posed panels; the bar on the second names the variation.
        let (cid, sid) = hero_and_storyboard(&ann, &pid).await;
        let mut panels = Vec::new();
        for (arm, duration) in [(0.2, 30), (1.0, 60)] {
            let panel = ann
                .post(
                    &format!("/api/v1/storyboards/{sid}/panels"),
                    json!({"duration_frames": duration}),
                )
                .await
                .field("id");
            let strokes = json!([{"points": [[600, 200], [600, 400]]}]);
            app.store.put_figure(&panel, &cid, &strokes).await.unwrap();
            let pose = standing(arm);
            app.store
                .set_figure_pose(&panel, &cid, &pose, &json!([pose]))
                .await
                .unwrap();
            panels.push(panel);
        }
        let bar = |amount: f64, motion_ref: &str| {
            json!({"character_id": cid, "start_frame": 5, "end_frame": 50,
                   "motion_ref": motion_ref, "variation_seed": 11, "variation_amount": amount})
        };
        let clip = ann
            .post(
                &format!("/api/v1/panels/{}/clips", panels[1]),
                bar(0.0, &format!("variation:{vid}")),
            )
            .await;
        expect(&clip, 201, b);
        let clip_id = clip.field("id");
        let generate = || async {
            let r = ann
                .post(&format!("/api/v1/storyboards/{sid}/motion"), json!({}))
                .await;
            expect(&r, 202, b);
            let done = ann.wait_job(&r.field("id")).await;
            if done["state"] != "succeeded" {
                return Err(done);
            }
            let m = ann.get(&format!("/api/v1/storyboards/{sid}/motion")).await;
            Ok(m.body["motion"]["characters"][0]["motion"]["poses"]
                .as_array()
                .unwrap()
                .clone())
        };
        let plain = generate().await.unwrap();
        assert_eq!(plain.len(), 90, "{b}");
        expect(
            &ann.put(
                &format!("/api/v1/clips/{clip_id}"),
                bar(1.5, &format!("variation:{vid}")),
            )
            .await,
            200,
            b,
        );
        let varied = generate().await.unwrap();
        let again = generate().await.unwrap();
        assert_eq!(varied, again, "{b}: the same seed gives the same motion");
        // The bar runs over global frames 35..=80; its end is the panel's key pose.
        let changed = (36..80).filter(|&f| varied[f] != plain[f]).count();
        assert!(
            changed > 30,
            "{b}: the variation changed {changed} frames of the bar"
        );
        for f in [0, 29, 35, 80, 89] {
            assert_eq!(
                varied[f], plain[f],
                "{b}: frame {f} is outside the bar or a key"
            );
        }

        // A clip may only name a variation the project has.
        let bad = ann
            .put(
                &format!("/api/v1/clips/{clip_id}"),
                bar(1.0, "variation:nope"),
            )
            .await;
        expect(&bad, 422, b);
        assert_eq!(
            bad.body["error"]["details"]["field"], "motion_ref",
            "{}",
            bad.body
        );

        // Once the variation is deleted, generating the clip that names it fails and says so.
        expect(&ann.delete(&format!("{base}/{vid}")).await, 204, b);
        expect(&ann.get(&format!("{base}/{vid}")).await, 404, b);
        let failed = generate().await.unwrap_err();
        assert!(
            failed["error"].as_str().unwrap().contains("does not have"),
            "{b}: {failed}"
        );
        pool.shutdown(Duration::from_secs(5)).await;
    }
}
