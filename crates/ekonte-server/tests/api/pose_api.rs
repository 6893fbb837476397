//! Pose estimation over REST against the built-in library: a sketch in, a pose out; a figure's
//! strokes estimated by a job and stored with alternatives; a stale job skipped; a limb flipped.

use crate::common::{board, expect, spawn_apps, Client};
use ekonte_motion::{Joint, JointPositions, Part, Pose, Skeleton};
use ekonte_worker::{Pool, WorkerConfig};
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use serde_json::{json, Value};
use std::time::Duration;

/// A standing figure, arms half raised, 4 m in front of a 1280×720 camera with a 40° field of view.
fn figure(arm_raise: f64) -> JointPositions {
    let mut pose = Pose::rest();
    pose.root = Vector3::new(0.0, -0.1, -4.0);
    pose.rotations[Joint::ShoulderL.index()] =
        UnitQuaternion::from_euler_angles(0.0, 0.0, -1.2 + arm_raise);
    pose.rotations[Joint::ShoulderR.index()] =
        UnitQuaternion::from_euler_angles(0.0, 0.0, 1.2 - arm_raise);
    Skeleton::standard().forward(&pose)
}

fn project(p: Vector3<f64>) -> [f64; 2] {
    let f = 360.0 / (20.0f64).to_radians().tan();
    [640.0 + f * p.x / -p.z, 360.0 - f * p.y / -p.z]
}

/// One unlabelled stroke per part, drawn from its proximal to its distal joint.
fn strokes(j: &JointPositions) -> Value {
    let strokes: Vec<Value> = Part::ALL
        .iter()
        .map(|p| {
            let (a, b) = p.joints();
            json!({"points": [project(j.get(a)), project(j.get(b))]})
        })
        .collect();
    Value::Array(strokes)
}

#[tokio::test]
async fn sketches_become_poses() {
    for app in spawn_apps().await {
        let b = app.backend;
        app.libraries.ensure_builtin(&app.store).await.unwrap();
        let ann = Client::register(&app, "ann@example.com", "Ann").await;

        let sketch = json!({"width": 1280, "height": 720, "camera": {"fov_y_deg": 40}, "strokes": strokes(&figure(0.6))});
        let r = ann.post("/api/v1/pose/estimate", sketch).await;
        expect(&r, 200, b);
        assert_eq!(r.body["joints"].as_object().unwrap().len(), 15);
        let err = r.body["reprojection_error_px"].as_f64().unwrap();
        assert!(
            err.is_finite() && err < 25.0,
            "{b}: reprojection error {err}"
        );
        assert!(
            r.body["joints"]["pelvis"][2].as_f64().unwrap() < 0.0,
            "in front of the camera"
        );
        assert!(r.body["alternatives"].is_array());
        // Each alternative says its own fit to the drawing and what it took from the prior.
        for a in r.body["alternatives"].as_array().unwrap() {
            let e = a["reprojection_error_px"].as_f64().unwrap_or(f64::NAN);
            assert!(e.is_finite() && e >= 0.0, "{b}: {a}");
            assert!(a["inferred"].is_array(), "{b}: {a}");
        }

        // The body read from the drawing too: another reading of the same strokes, still a whole
        // pose in front of the camera; a flag that is not a boolean is a 400 naming it.
        let sketch = json!({"width": 1280, "height": 720, "camera": {"fov_y_deg": 40}, "strokes": strokes(&figure(0.6))});
        let read = ann
            .post("/api/v1/pose/estimate?read_body=true", sketch.clone())
            .await;
        expect(&read, 200, b);
        assert_eq!(read.body["joints"].as_object().unwrap().len(), 15, "{b}");
        assert!(
            read.body["joints"]["pelvis"][2].as_f64().unwrap() < 0.0,
            "{b}"
        );
        let err = read.body["reprojection_error_px"].as_f64().unwrap();
        assert!(err.is_finite() && err < 25.0, "{b}: {err}");
        // It says the build it read, by measure; a figure read on the typical body says none.
        assert_eq!(
            read.body["body"].as_object().map(|m| m.len()),
            Some(8),
            "{b}: {}",
            read.body
        );
        assert!(read.body["body"]["forearm"].is_f64(), "{b}");
        assert!(r.body.get("body").is_none(), "{b}: {}", r.body);
        let bad = ann
            .post("/api/v1/pose/estimate?read_body=maybe", sketch.clone())
            .await;
        expect(&bad, 400, b);
        let message = bad.body["error"]["message"].as_str().unwrap_or_default();
        assert!(message.contains("read_body"), "{b}: {message}");

        // A character's body read from two of its drawings, and a drawing read on it.
        let two = json!({"sketches": [
            {"width": 1280, "height": 720, "camera": {"fov_y_deg": 40}, "strokes": strokes(&figure(0.6))},
            {"width": 1280, "height": 720, "camera": {"fov_y_deg": 40}, "strokes": strokes(&figure(0.2))},
        ]});
        let body = ann.post("/api/v1/pose/body", two).await;
        expect(&body, 200, b);
        assert_eq!(body.body["measures"][3], "forearm", "{b}");
        let factors: Vec<f64> = body.body["factors"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f.as_f64().unwrap())
            .collect();
        assert_eq!(factors.len(), 8, "{b}");
        assert!(
            factors.iter().all(|f| (0.8..1.25).contains(f)),
            "{b}: {factors:?}"
        );
        let list = factors
            .iter()
            .map(|f| f.to_string())
            .collect::<Vec<_>>()
            .join(",");
        let on = ann
            .post(
                &format!("/api/v1/pose/estimate?body={list}"),
                sketch.clone(),
            )
            .await;
        expect(&on, 200, b);
        assert_eq!(on.body["joints"].as_object().unwrap().len(), 15, "{b}");
        let given = ann
            .post(
                "/api/v1/pose/estimate?body=1,1,1,1.1,1,1,1,1",
                sketch.clone(),
            )
            .await;
        expect(&given, 200, b);
        assert_eq!(given.body["body"]["forearm"], 1.1, "{b}: {}", given.body);
        assert_eq!(given.body["body"]["torso"], 1.0, "{b}");

        // At a character's height: the same readings scaled about the camera's centre by 1.2 m
        // over the built-in typical body's 1.75 m, each joint, best and alternatives alike.
        let short = ann
            .post("/api/v1/pose/estimate?height_m=1.2", sketch.clone())
            .await;
        expect(&short, 200, b);
        let (tall, small) = (joints_of(&r.body), joints_of(&short.body));
        for k in 0..tall.0.len() {
            let off = (small.0[k] - tall.0[k] * (1.2 / 1.75)).norm();
            assert!(off < 1e-3, "{b}: joint {k} off by {off} m");
        }
        assert_eq!(readings_of(&short.body).len(), readings_of(&r.body).len());
        for bad in ["height_m=0.1", "height_m=NaN", "height_m=4"] {
            let r = ann
                .post(&format!("/api/v1/pose/estimate?{bad}"), sketch.clone())
                .await;
            expect(&r, 422, b);
            assert_eq!(
                r.body["error"]["details"]["field"], "height_m",
                "{b}: {bad}"
            );
            let message = r.body["error"]["message"].as_str().unwrap_or_default();
            assert!(message.contains("must be"), "{b}: {bad}: {message}");
        }
        for (query, says) in [
            ("body=1,1", "2 factors given"),
            ("body=1,1,1,3,1,1,1,1", "forearm factor is 3"),
            ("body=1,1,1,x,1,1,1,1", "`x` is not a number"),
            ("body=1,1,1,1,1,1,1,1&read_body=true", "not both"),
        ] {
            let r = ann
                .post(&format!("/api/v1/pose/estimate?{query}"), sketch.clone())
                .await;
            expect(&r, 422, b);
            assert_eq!(r.body["error"]["details"]["field"], "body", "{b}: {query}");
            let message = r.body["error"]["message"].as_str().unwrap_or_default();
            assert!(message.contains(says), "{b}: {query}: {message}");
        }
        let none = ann.post("/api/v1/pose/body", json!({"sketches": []})).await;
        expect(&none, 422, b);
        assert_eq!(none.body["error"]["details"]["field"], "sketches", "{b}");
        let bad = ann
            .post(
                "/api/v1/pose/body",
                json!({"sketches": [{"width": 1280, "height": 720, "strokes": []}]}),
            )
            .await;
        expect(&bad, 422, b);
        assert_eq!(
            bad.body["error"]["details"]["field"], "sketches[0].strokes",
            "{b}"
        );
        expect(
            &Client::anonymous(&app)
                .post("/api/v1/pose/body", json!({"sketches": []}))
                .await,
            401,
            b,
        );

        // The camera's orientation says which way is up: looking 20° down on the same drawing,
        // the reading is another, and still in the camera's own space (in front of it).
        let down = json!([
            -(10f64.to_radians().sin()),
            0.0,
            0.0,
            10f64.to_radians().cos()
        ]);
        let tilted = json!({"width": 1280, "height": 720, "camera": {"fov_y_deg": 40, "orientation": down}, "strokes": strokes(&figure(0.6))});
        let t = ann.post("/api/v1/pose/estimate", tilted).await;
        expect(&t, 200, b);
        assert_ne!(t.body["joints"], r.body["joints"], "{b}");
        assert!(t.body["joints"]["pelvis"][2].as_f64().unwrap() < 0.0, "{b}");
        let err = t.body["reprojection_error_px"].as_f64().unwrap();
        assert!(err.is_finite() && err < 25.0, "{b}: {err}");
        let r = ann
            .post(
                "/api/v1/pose/estimate",
                json!({"width": 1280, "height": 720, "camera": {"orientation": [0, 0, 0, 2]}, "strokes": strokes(&figure(0.6))}),
            )
            .await;
        expect(&r, 422, b);
        assert_eq!(
            r.body["error"]["details"]["field"], "camera.orientation",
            "{b}"
        );

        // Bad sketches: a clear 422 naming the field.
        let r = ann
            .post(
                "/api/v1/pose/estimate",
                json!({"width": 1280, "height": 720, "strokes": []}),
            )
            .await;
        expect(&r, 422, b);
        assert_eq!(r.body["error"]["details"]["field"], "strokes");
        let r = ann
            .send_text(
                reqwest::Method::POST,
                "/api/v1/pose/estimate",
                r#"{"width": 1280, "height": 720, "strokes": [{"points": [[1, NaN]]}]}"#,
            )
            .await;
        expect(&r, 422, b);
        let r = ann
            .post(
                "/api/v1/pose/estimate",
                json!({"width": 1280, "height": 720, "strokes": [{"points": [[5, 5]]}]}),
            )
            .await;
        expect(&r, 422, b);
        // A scribble: 300 zigzag pieces, more lines than a figure has, refused at once.
        let scribble: Vec<Value> = (0..12)
            .map(|row| {
                let y = 40.0 + 55.0 * row as f64;
                let points: Vec<[f64; 2]> = (0..26)
                    .map(|i| {
                        [
                            40.0 + 40.0 * i as f64,
                            y + if i % 2 == 0 { 0.0 } else { 50.0 },
                        ]
                    })
                    .collect();
                json!({ "points": points })
            })
            .collect();
        let r = ann
            .post(
                "/api/v1/pose/estimate",
                json!({"width": 1280, "height": 720, "strokes": scribble}),
            )
            .await;
        expect(&r, 422, b);
        assert_eq!(r.body["error"]["details"]["field"], "strokes", "{b}");
        let message = r.body["error"]["message"].as_str().unwrap_or_default();
        assert!(message.contains("300 straight lines"), "{b}: {message}");
        expect(
            &Client::anonymous(&app)
                .post("/api/v1/pose/estimate", json!({}))
                .await,
            401,
            b,
        );

        // A figure on a panel: strokes stored, a job estimates them.
        let (pid, cid, sid, panel) = board(&ann).await;
        let fig = format!("/api/v1/panels/{panel}/figures/{cid}");
        let first = ann
            .put(&fig, json!({"strokes": strokes(&figure(0.2))}))
            .await;
        expect(&first, 200, b);
        let stale_job = first.field("estimate_job_id");
        let second = ann
            .put(&fig, json!({"strokes": strokes(&figure(0.9))}))
            .await;
        let job = second.field("estimate_job_id");
        // A dot is stored but starts no estimate; a character of no project is refused.
        let other = ann
            .post(&format!("/api/v1/storyboards/{sid}/panels"), json!({}))
            .await
            .field("id");
        let dot = ann
            .put(
                &format!("/api/v1/panels/{other}/figures/{cid}"),
                json!({"strokes": [{"points": [[3, 3]]}]}),
            )
            .await;
        expect(&dot, 200, b);
        assert!(dot.body["estimate_job_id"].is_null(), "{b}: {}", dot.body);
        let r = ann
            .put(
                &format!("/api/v1/panels/{panel}/figures/{cid}x"),
                json!({"strokes": [{"points": [[3, 3]]}]}),
            )
            .await;
        expect(&r, 422, b);

        let config = WorkerConfig {
            concurrency: 1,
            lease: Duration::from_secs(10),
            poll: Duration::from_millis(20),
            backoff_base: Duration::from_millis(50),
        };
        let pool = Pool::start(
            app.store.clone(),
            ekonte_worker::kinds::registry(app.libraries.clone()),
            config,
        );
        let stale = ann.wait_job(&stale_job).await;
        assert_eq!(stale["state"], "succeeded", "{b}: {stale}");
        assert!(
            stale["result"]["skipped"].is_string(),
            "{b}: the stale estimate is skipped: {stale}"
        );
        let done = ann.wait_job(&job).await;
        assert_eq!(done["state"], "succeeded", "{b}: {done}");
        assert_eq!(done["result"]["stored"], true);
        let f = ann.get(&fig).await;
        let pose = &f.body["pose"];
        assert_eq!(
            pose["joints"].as_object().unwrap().len(),
            15,
            "{b}: {}",
            f.body
        );
        let alts = f.body["alternatives"].as_array().unwrap();
        assert!(!alts.is_empty());
        assert_eq!(
            alts[0]["joints"], pose["joints"],
            "the best reading comes first"
        );

        // Flip the left forearm: the wrist moves in depth, the elbow stays.
        let r = ann
            .post(&format!("{fig}/flip"), json!({"part": "forearm_l"}))
            .await;
        expect(&r, 200, b);
        let before = &pose["joints"];
        let after = &r.body["pose"]["joints"];
        assert_eq!(before["elbow_l"], after["elbow_l"]);
        assert_ne!(before["wrist_l"], after["wrist_l"], "{b}");
        let r = ann
            .post(&format!("{fig}/flip"), json!({"part": "torso"}))
            .await;
        expect(&r, 422, b);
        assert_eq!(r.body["error"]["details"]["field"], "part");

        // Re-estimation on demand is a 202 job.
        let r = ann.post(&format!("{fig}/estimate"), json!({})).await;
        expect(&r, 202, b);
        assert_eq!(ann.wait_job(&r.field("id")).await["state"], "succeeded");

        // A new lens on the panel reads the drawing again: through a wider view the same drawing
        // is a nearer figure. The same lens again queues nothing.
        let jobs_url = format!("/api/v1/projects/{pid}/jobs?limit=200");
        let before = estimate_ids(&ann.get(&jobs_url).await.body);
        let depth =
            |f: &serde_json::Value| f["pose"]["joints"]["pelvis"][2].as_f64().unwrap_or(0.0);
        let depth_before = depth(&ann.get(&fig).await.body);
        let camera = json!({"camera": {"position": [0.0, 1.0, 4.0], "orientation": [0.0, 0.0, 0.0, 1.0], "fov_y_deg": 70.0}});
        expect(
            &ann.patch(&format!("/api/v1/panels/{panel}"), camera.clone())
                .await,
            200,
            b,
        );
        let after: Vec<String> = estimate_ids(&ann.get(&jobs_url).await.body)
            .into_iter()
            .filter(|id| !before.contains(id))
            .collect();
        assert_eq!(
            after.len(),
            1,
            "{b}: one figure on the panel, one new estimate"
        );
        assert_eq!(ann.wait_job(&after[0]).await["state"], "succeeded");
        let depth_after = depth(&ann.get(&fig).await.body);
        assert!(
            depth_after > depth_before,
            "{b}: a 70° lens brings the figure nearer ({depth_before} → {depth_after})"
        );
        expect(
            &ann.patch(&format!("/api/v1/panels/{panel}"), camera).await,
            200,
            b,
        );
        assert_eq!(
            estimate_ids(&ann.get(&jobs_url).await.body).len(),
            before.len() + 1,
            "{b}: the same lens queues nothing"
        );
        // Moved, or turned about the world's vertical, the camera reads the drawing alike:
        // nothing is queued. Turned to look down, it reads it another way: one estimate, and a
        // new pose.
        let (s, c) = (0.4f64.sin(), 0.4f64.cos());
        let turned = json!({"camera": {"position": [1.0, 1.5, 3.0], "orientation": [0.0, s, 0.0, c], "fov_y_deg": 70.0}});
        expect(
            &ann.patch(&format!("/api/v1/panels/{panel}"), turned).await,
            200,
            b,
        );
        assert_eq!(
            estimate_ids(&ann.get(&jobs_url).await.body).len(),
            before.len() + 1,
            "{b}: a camera moved and turned about the vertical queues nothing"
        );
        let pose_before = ann.get(&fig).await.body["pose"]["joints"].clone();
        let (s, c) = (10f64.to_radians().sin(), 10f64.to_radians().cos());
        let down = json!({"camera": {"position": [0.0, 2.5, 4.0], "orientation": [-s, 0.0, 0.0, c], "fov_y_deg": 70.0}});
        expect(
            &ann.patch(&format!("/api/v1/panels/{panel}"), down).await,
            200,
            b,
        );
        let tilted: Vec<String> = estimate_ids(&ann.get(&jobs_url).await.body)
            .into_iter()
            .filter(|id| !before.contains(id) && !after.contains(id))
            .collect();
        assert_eq!(tilted.len(), 1, "{b}: a camera looking down reads again");
        assert_eq!(ann.wait_job(&tilted[0]).await["state"], "succeeded");
        let pose_after = ann.get(&fig).await.body["pose"]["joints"].clone();
        assert!(pose_after.is_object(), "{b}");
        assert_ne!(
            pose_after, pose_before,
            "{b}: read from above, another pose"
        );

        // Strokes that cannot be read hold no pose: a scribble is estimated and fails, and the
        // pose read from the figure before goes (the thumbnail and the animatic would show it);
        // a dot starts no estimate and empties the pose at once.
        let r = ann.put(&fig, json!({"strokes": scribble})).await;
        expect(&r, 200, b);
        assert!(r.body["pose"].is_object(), "{b}: kept while estimating");
        let failed = ann.wait_job(&r.field("estimate_job_id")).await;
        assert_eq!(failed["state"], "failed", "{b}: {failed}");
        let f = ann.get(&fig).await;
        assert!(f.body["pose"].is_null(), "{b}: {}", f.body["pose"]);
        assert_eq!(f.body["alternatives"], json!([]), "{b}");
        let r = ann
            .put(&fig, json!({"strokes": strokes(&figure(0.9))}))
            .await;
        let done = ann.wait_job(&r.field("estimate_job_id")).await;
        assert_eq!(done["state"], "succeeded", "{b}: {done}");
        assert!(
            ann.get(&fig).await.body["pose"]["joints"].is_object(),
            "{b}"
        );
        let r = ann
            .put(&fig, json!({"strokes": [{"points": [[3, 3]]}]}))
            .await;
        expect(&r, 200, b);
        assert!(r.body["estimate_job_id"].is_null(), "{b}");
        assert!(r.body["pose"].is_null(), "{b}: {}", r.body["pose"]);
        pool.shutdown(Duration::from_secs(5)).await;
    }
}

/// A build a little off the library's typical body: shorter torso, longer forearms, shorter
/// shins, wider shoulders (the pose crate's `OTHER_BODY`).
const OTHER_BODY: [f64; 8] = [0.92, 1.0, 1.0, 1.12, 1.0, 0.9, 1.15, 1.0];

/// Labelled strokes of `joints` (camera space) on the 1280×720 canvas through a 40° lens.
fn labelled_strokes(joints: &JointPositions) -> Value {
    let camera = ekonte_pose::Camera::new(1280.0, 720.0, 40.0);
    let strokes: Vec<Value> = Part::ALL
        .iter()
        .map(|p| {
            let (a, b) = p.joints();
            let (a, b) = (
                camera.project(&joints.get(a)),
                camera.project(&joints.get(b)),
            );
            json!({"points": [[a.x, a.y], [b.x, b.y]], "part": p.name()})
        })
        .collect();
    Value::Array(strokes)
}

/// The ratio of a stored pose's left forearm to its left upper arm.
fn forearm_ratio(figure: &Value) -> f64 {
    let j = &figure["pose"]["joints"];
    let at = |name: &str| Vector3::from_iterator((0..3).map(|i| j[name][i].as_f64().unwrap()));
    (at("wrist_l") - at("elbow_l")).norm() / (at("elbow_l") - at("shoulder_l")).norm()
}

#[tokio::test]
async fn a_characters_figures_are_read_on_its_build_and_its_build_is_read_from_its_drawings() {
    for app in spawn_apps().await {
        let b = app.backend;
        app.libraries.ensure_builtin(&app.store).await.unwrap();
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let (pid, cid, sid, first) = board(&ann).await;
        let kit = app.libraries.for_project(&app.store, &pid).await.unwrap();
        let typical = kit.estimator.prior().body.clone();
        let drawn = typical.reshaped(&OTHER_BODY);
        let character = format!("/api/v1/characters/{cid}");
        assert!(
            ann.get(&character).await.body["proportions"]["body"].is_null(),
            "{b}: a new character has the typical build"
        );

        // Nothing drawn yet: nothing to read a build from.
        let r = ann.post(&format!("{character}/read-body"), json!({})).await;
        expect(&r, 422, b);
        assert!(
            r.body["error"]["message"]
                .as_str()
                .unwrap()
                .contains("no drawing of Hero"),
            "{b}: {}",
            r.body
        );

        // Six drawings of the character, each a library pose on its own build, turned a new way.
        let mut panels = vec![first];
        for _ in 1..6 {
            panels.push(
                ann.post(&format!("/api/v1/storyboards/{sid}/panels"), json!({}))
                    .await
                    .field("id"),
            );
        }
        let mut jobs = Vec::new();
        for (k, panel) in panels.iter().enumerate() {
            let pose = kit.estimator.prior().poses[37 * k + 5];
            let yaw = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.5 + 0.9 * k as f64);
            let on_body = drawn.pose(&pose);
            let joints = JointPositions(on_body.0.map(|x| yaw * x + Vector3::new(0.0, 0.0, -4.5)));
            let r = ann
                .put(
                    &format!("/api/v1/panels/{panel}/figures/{cid}"),
                    json!({"strokes": labelled_strokes(&joints)}),
                )
                .await;
            expect(&r, 200, b);
            jobs.push(r.field("estimate_job_id"));
        }
        let pool = worker(&app);
        for job in &jobs {
            assert_eq!(ann.wait_job(job).await["state"], "succeeded", "{b}");
        }
        let figure = |panel: &str| format!("/api/v1/panels/{panel}/figures/{cid}");
        let typical_ratio = typical.length(Joint::WristL) / typical.length(Joint::ElbowL);
        for panel in &panels {
            let ratio = forearm_ratio(&ann.get(&figure(panel)).await.body);
            assert!(
                (ratio / typical_ratio - 1.0).abs() < 0.02,
                "{b}: read on the typical body: forearm/upper arm {ratio:.3} vs {typical_ratio:.3}"
            );
        }

        // Read its build: nearer the one drawn than the typical body is, stored on the character,
        // and every figure read again on it.
        let r = ann.post(&format!("{character}/read-body"), json!({})).await;
        expect(&r, 202, b);
        let done = ann.wait_job(&r.field("id")).await;
        assert_eq!(done["state"], "succeeded", "{b}: {done}");
        assert_eq!(done["result"]["drawings"], 6, "{b}: {done}");
        let names = ekonte_pose::prior::BODY_SHAPE.map(|m| m.name());
        let read: Vec<f64> = names
            .iter()
            .map(|n| done["result"]["body"][n].as_f64().unwrap())
            .collect();
        let off = |f: &[f64]| {
            f.iter()
                .zip(OTHER_BODY)
                .map(|(a, o)| (a / o).ln().powi(2))
                .sum::<f64>()
                .sqrt()
        };
        eprintln!(
            "{b}: build read {read:.3?}, {:.3} off the drawn one (the typical body {:.3})",
            off(&read),
            off(&[1.0; 8])
        );
        assert!(
            off(&read) < 0.75 * off(&[1.0; 8]),
            "{b}: read {read:.3?}, {:.3} off the drawn build against the typical body's {:.3}",
            off(&read),
            off(&[1.0; 8])
        );
        assert!(read[3] > read[2], "{b}: forearms read longer: {read:.3?}");
        let stored = ann.get(&character).await.body;
        assert_eq!(stored["proportions"]["body"], done["result"]["body"], "{b}");
        let estimates = done["result"]["estimates"].as_array().unwrap();
        assert_eq!(estimates.len(), 6, "{b}: {done}");
        for job in estimates {
            let job = ann.wait_job(job.as_str().unwrap()).await;
            assert_eq!(job["state"], "succeeded", "{b}: {job}");
        }
        let expected_ratio = typical_ratio * read[3] / read[2];
        for panel in &panels {
            let stored = ann.get(&figure(panel)).await.body;
            assert_eq!(
                stored["pose"]["body"], done["result"]["body"],
                "{b}: the pose says the build it was read on"
            );
            let ratio = forearm_ratio(&stored);
            assert!(
                (ratio / expected_ratio - 1.0).abs() < 0.02,
                "{b}: read on its build: forearm/upper arm {ratio:.3} vs {expected_ratio:.3}"
            );
        }

        // A change of name reads nothing again; a change of build reads every figure again.
        let jobs_url = format!("/api/v1/projects/{pid}/jobs?limit=200");
        let estimate_count = |page: &Value| estimate_ids(page).len();
        let before = estimate_count(&ann.get(&jobs_url).await.body);
        expect(
            &ann.patch(&character, json!({"name": "Heroine"})).await,
            200,
            b,
        );
        assert_eq!(
            estimate_count(&ann.get(&jobs_url).await.body),
            before,
            "{b}"
        );
        let r = ann
            .patch(
                &character,
                json!({"proportions": {"arm_scale": 1.0, "body": {"forearm": 1.3}}}),
            )
            .await;
        expect(&r, 200, b);
        assert_eq!(r.body["proportions"]["body"]["forearm"], 1.3, "{b}");
        assert_eq!(r.body["proportions"]["body"]["torso"], 1.0, "{b}");
        assert_eq!(
            estimate_count(&ann.get(&jobs_url).await.body),
            before + 6,
            "{b}: each figure read on the new build"
        );

        // A build that is not one is refused, and the character keeps its own.
        for (bad, says) in [
            (json!({"body": {"elbow": 1.1}}), "no measure `elbow`"),
            (json!({"body": {"shin": 3.0}}), "within 0.5–2"),
        ] {
            let r = ann.patch(&character, json!({"proportions": bad})).await;
            expect(&r, 422, b);
            assert!(r.body.to_string().contains(says), "{b}: {}", r.body);
        }
        assert_eq!(
            ann.get(&character).await.body["proportions"]["body"]["forearm"],
            1.3,
            "{b}"
        );
        pool.shutdown(Duration::from_secs(5)).await;
    }
}

/// A stored reading's joints.
fn joints_of(reading: &Value) -> JointPositions {
    serde_json::from_value(reading["joints"].clone()).expect("joints")
}

/// A stored figure's readings, the best first.
fn readings_of(figure: &Value) -> Vec<JointPositions> {
    figure["alternatives"]
        .as_array()
        .unwrap()
        .iter()
        .map(joints_of)
        .collect()
}

/// The ids of the `pose.estimate` jobs in a page of a project's jobs.
fn estimate_ids(page: &Value) -> Vec<String> {
    page["items"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|j| j["kind"] == "pose.estimate")
        .map(|j| j["id"].as_str().unwrap().to_string())
        .collect()
}

/// A worker pool on the app's store, one job at a time.
fn worker(app: &crate::common::TestApp) -> Pool {
    Pool::start(
        app.store.clone(),
        ekonte_worker::kinds::registry(app.libraries.clone()),
        WorkerConfig {
            concurrency: 1,
            lease: Duration::from_secs(30),
            poll: Duration::from_millis(20),
            backoff_base: Duration::from_millis(50),
        },
    )
}

#[tokio::test]
async fn a_reading_picked_stays_picked_when_its_drawing_is_read_again() {
    for app in spawn_apps().await {
        let b = app.backend;
        app.libraries.ensure_builtin(&app.store).await.unwrap();
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let (pid, hero, _, panel) = board(&ann).await;
        let kid = ann
            .post(
                &format!("/api/v1/projects/{pid}/characters"),
                json!({"name": "Kid", "color": "#00ff00"}),
            )
            .await
            .field("id");
        let figure_url = |c: &str| format!("/api/v1/panels/{panel}/figures/{c}");
        let mut jobs = Vec::new();
        for (c, raise) in [(&hero, 0.6), (&kid, 0.2)] {
            let r = ann
                .put(&figure_url(c), json!({"strokes": strokes(&figure(raise))}))
                .await;
            expect(&r, 200, b);
            jobs.push(r.field("estimate_job_id"));
        }
        let pool = worker(&app);
        let jobs_url = format!("/api/v1/projects/{pid}/jobs?limit=200");
        // Waits for the estimates queued since `before`, `n` of them.
        let read_again = |before: Vec<String>, n: usize| {
            let ann = &ann;
            let jobs_url = &jobs_url;
            async move {
                let queued: Vec<String> = estimate_ids(&ann.get(jobs_url).await.body)
                    .into_iter()
                    .filter(|id| !before.contains(id))
                    .collect();
                assert_eq!(queued.len(), n, "{b}: {queued:?}");
                for job in &queued {
                    let done = ann.wait_job(job).await;
                    assert_eq!(done["state"], "succeeded", "{b}: {done}");
                }
            }
        };
        for job in &jobs {
            assert_eq!(ann.wait_job(job).await["state"], "succeeded", "{b}");
        }

        // Ann picks the hero's reading farthest from the best (an unlabelled drawing always
        // offers its mirror) and flips its left forearm.
        let f = ann.get(&figure_url(&hero)).await.body;
        let alts = readings_of(&f);
        assert!(alts.len() >= 2, "{b}: {f}");
        let off = |a: &JointPositions, b: &JointPositions| ekonte_pose::metrics::mpjpe(a, b);
        let k = (1..alts.len())
            .max_by(|&i, &j| off(&alts[i], &alts[0]).total_cmp(&off(&alts[j], &alts[0])))
            .unwrap();
        let r = ann
            .post(
                &format!("{}/choose", figure_url(&hero)),
                json!({"index": k}),
            )
            .await;
        expect(&r, 200, b);
        // The pose picked says its own fit to the drawing, and what the estimate said of it all.
        let (chosen, offered) = (&r.body["pose"], &f["alternatives"][k]);
        assert_eq!(chosen["joints"], offered["joints"], "{b}");
        let error = chosen["reprojection_error_px"].as_f64();
        assert!(error.is_some_and(|e| e > 0.0 && e < 25.0), "{b}: {chosen}");
        assert_eq!(error, offered["reprojection_error_px"].as_f64(), "{b}");
        assert_eq!(chosen["inferred"], offered["inferred"], "{b}");
        assert!(chosen["inferred"].is_array(), "{b}: {chosen}");
        assert_eq!(chosen["low_confidence"], f["pose"]["low_confidence"], "{b}");
        assert!(chosen["low_confidence"].is_boolean(), "{b}: {chosen}");
        let r = ann
            .post(
                &format!("{}/flip", figure_url(&hero)),
                json!({"part": "forearm_l"}),
            )
            .await;
        expect(&r, 200, b);
        let picked = joints_of(&r.body["pose"]);

        // A new lens reads both drawings again. The kid's, where nothing was picked, stands at
        // the best reading; the hero's at the new reading that stands for the one picked, as
        // near it as any reading is and far nearer than the new best.
        let kept = |what: &str, picked: JointPositions| {
            let ann = &ann;
            let figure_url = &figure_url;
            let hero = &hero;
            let kid = &kid;
            let what = what.to_string();
            async move {
                let picked = &picked;
                let f = ann.get(&figure_url(kid)).await.body;
                assert_eq!(f["chosen"], 0, "{b}: {what}");
                assert_eq!(
                    f["pose"]["joints"], f["alternatives"][0]["joints"],
                    "{b}: {what}"
                );
                let f = ann.get(&figure_url(hero)).await.body;
                let error = f["pose"]["reprojection_error_px"].as_f64();
                assert!(error.is_some_and(|e| e > 0.0), "{b}: {what}: {}", f["pose"]);
                assert!(f["pose"]["low_confidence"].is_boolean(), "{b}: {what}");
                let pose = joints_of(&f["pose"]);
                let alts = readings_of(&f);
                let chosen = f["chosen"].as_u64().unwrap() as usize;
                let (near, best) = (off(&pose, picked), off(&alts[0], picked));
                eprintln!(
                    "{b}: {what}: chosen {chosen} of {}, {:.1} mm from the pick, the best {:.1} mm",
                    alts.len(),
                    near * 1000.0,
                    best * 1000.0
                );
                assert!(chosen > 0, "{b}: {what}: the pick is kept, not reset: {f}");
                assert!(
                    alts.iter().all(|a| near <= off(a, picked) + 1e-9),
                    "{b}: {what}"
                );
                assert!(near < 0.5 * best, "{b}: {what}: {near} vs {best}");
                pose
            }
        };
        let before = estimate_ids(&ann.get(&jobs_url).await.body);
        let camera = json!({"camera": {"position": [0.0, 1.0, 4.0], "orientation": [0.0, 0.0, 0.0, 1.0], "fov_y_deg": 48.0}});
        expect(
            &ann.patch(&format!("/api/v1/panels/{panel}"), camera).await,
            200,
            b,
        );
        read_again(before, 2).await;
        let picked = kept("a new lens", picked).await;

        // So does a new build of the hero, who alone is read again: the pick as it now stands
        // stays picked.
        let before = estimate_ids(&ann.get(&jobs_url).await.body);
        let r = ann
            .patch(
                &format!("/api/v1/characters/{hero}"),
                json!({"proportions": {"body": {"forearm": 1.1, "thigh": 0.95}}}),
            )
            .await;
        expect(&r, 200, b);
        read_again(before, 1).await;
        kept("a new build", picked).await;

        // Drawn anew, the figure is another drawing: its best reading is its pose again.
        let before = estimate_ids(&ann.get(&jobs_url).await.body);
        let r = ann
            .put(
                &figure_url(&hero),
                json!({"strokes": strokes(&figure(0.5))}),
            )
            .await;
        expect(&r, 200, b);
        read_again(before, 1).await;
        let f = ann.get(&figure_url(&hero)).await.body;
        assert_eq!(f["chosen"], 0, "{b}: {f}");
        assert_eq!(f["pose"]["joints"], f["alternatives"][0]["joints"], "{b}");
        pool.shutdown(Duration::from_secs(5)).await;
    }
}

#[tokio::test]
async fn a_character_is_read_at_its_height() {
    for app in spawn_apps().await {
        let b = app.backend;
        app.libraries.ensure_builtin(&app.store).await.unwrap();
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let (pid, hero, _, panel) = board(&ann).await;
        let kit = app.libraries.for_project(&app.store, &pid).await.unwrap();
        let stature = kit.estimator.prior().body.stature();
        eprintln!("{b}: the built-in library's typical body stands {stature:.3} m");
        assert!(
            (stature - 1.75).abs() < 0.02,
            "{b}: the built-in body is the standard skeleton's: {stature}"
        );
        let kid = ann
            .post(
                &format!("/api/v1/projects/{pid}/characters"),
                json!({"name": "Kid", "color": "#00ff00", "proportions": {"height_m": 1.2, "arm_scale": 1.0, "leg_scale": 1.0}}),
            )
            .await
            .field("id");
        // The same drawing of each: the drawing cannot tell a child near the camera from an
        // adult farther off; their heights do.
        let figure_url = |c: &str| format!("/api/v1/panels/{panel}/figures/{c}");
        let mut jobs = Vec::new();
        for c in [&hero, &kid] {
            let r = ann
                .put(&figure_url(c), json!({"strokes": strokes(&figure(0.6))}))
                .await;
            expect(&r, 200, b);
            jobs.push(r.field("estimate_job_id"));
        }
        let pool = worker(&app);
        for job in &jobs {
            assert_eq!(ann.wait_job(job).await["state"], "succeeded", "{b}");
        }
        let apart = |a: &JointPositions, k: f64, b: &JointPositions| {
            (0..15)
                .map(|j| (a.0[j] * k - b.0[j]).norm())
                .fold(0.0, f64::max)
        };
        let hero_fig = ann.get(&figure_url(&hero)).await.body;
        let hero_readings = readings_of(&hero_fig);
        let kid_fig = ann.get(&figure_url(&kid)).await.body;
        let kid_readings = readings_of(&kid_fig);
        assert_eq!(kid_readings.len(), hero_readings.len(), "{b}");
        // Every reading of the kid's is the hero's at 1.2 / 1.75 the size and the depth.
        let s = 1.2 / 1.75;
        for (h, k) in hero_readings.iter().zip(&kid_readings) {
            assert!(apart(h, s, k) < 1e-6, "{b}: {}", apart(h, s, k));
        }
        let depth = |j: &JointPositions| -j.get(Joint::Pelvis).z;
        eprintln!(
            "{b}: the hero stands {:.2} m from the camera, the kid {:.2} m",
            depth(&hero_readings[0]),
            depth(&kid_readings[0])
        );
        let arm = |j: &JointPositions| (j.get(Joint::WristL) - j.get(Joint::ElbowL)).norm();
        assert!((arm(&kid_readings[0]) / arm(&hero_readings[0]) - s).abs() < 1e-6);

        // Ann picks the kid's second reading; the kid grows to 1.5 m: read again at that height,
        // the second reading still picked. The hero is not read again.
        let r = ann
            .post(&format!("{}/choose", figure_url(&kid)), json!({"index": 1}))
            .await;
        expect(&r, 200, b);
        let jobs_url = format!("/api/v1/projects/{pid}/jobs?limit=200");
        let before = estimate_ids(&ann.get(&jobs_url).await.body);
        let r = ann
            .patch(
                &format!("/api/v1/characters/{kid}"),
                json!({"proportions": {"height_m": 1.5, "arm_scale": 1.0, "leg_scale": 1.0}}),
            )
            .await;
        expect(&r, 200, b);
        let queued: Vec<String> = estimate_ids(&ann.get(&jobs_url).await.body)
            .into_iter()
            .filter(|id| !before.contains(id))
            .collect();
        assert_eq!(queued.len(), 1, "{b}: the kid alone is read again");
        assert_eq!(ann.wait_job(&queued[0]).await["state"], "succeeded", "{b}");
        let kid_fig = ann.get(&figure_url(&kid)).await.body;
        let pose = joints_of(&kid_fig["pose"]);
        let s = 1.5 / 1.75;
        eprintln!(
            "{b}: at 1.5 m, chosen {} of {}, {:.2e} m off the hero's second reading at that size",
            kid_fig["chosen"],
            readings_of(&kid_fig).len(),
            apart(&hero_readings[1], s, &pose)
        );
        assert!(apart(&hero_readings[1], s, &pose) < 5e-3, "{b}: {kid_fig}");
        assert!(
            apart(&hero_readings[0], s, &readings_of(&kid_fig)[0]) < 1e-6,
            "{b}"
        );

        // A pick no reading stands for: the kid's reading farthest from its best, its left
        // forearm flipped, then a new build, so the pick is read again and kept last. A change
        // of height alone reads the drawing as before at another size, and the pick is then
        // itself at that size, exactly, not refitted: back at 1.5 m it is where it was.
        let patch_kid = |proportions: Value| {
            let ann = &ann;
            let jobs_url = &jobs_url;
            let kid = &kid;
            async move {
                let before = estimate_ids(&ann.get(jobs_url).await.body);
                let r = ann
                    .patch(
                        &format!("/api/v1/characters/{kid}"),
                        json!({ "proportions": proportions }),
                    )
                    .await;
                expect(&r, 200, b);
                let queued: Vec<String> = estimate_ids(&ann.get(jobs_url).await.body)
                    .into_iter()
                    .filter(|id| !before.contains(id))
                    .collect();
                assert_eq!(queued.len(), 1, "{b}");
                assert_eq!(ann.wait_job(&queued[0]).await["state"], "succeeded", "{b}");
                ann.get(&figure_url(kid)).await.body
            }
        };
        let alts = readings_of(&kid_fig);
        let off = |a: &JointPositions, b: &JointPositions| ekonte_pose::metrics::mpjpe(a, b);
        let k = (1..alts.len())
            .max_by(|&i, &j| off(&alts[i], &alts[0]).total_cmp(&off(&alts[j], &alts[0])))
            .unwrap();
        let url = figure_url(&kid);
        expect(
            &ann.post(&format!("{url}/choose"), json!({"index": k}))
                .await,
            200,
            b,
        );
        let r = ann
            .post(&format!("{url}/flip"), json!({"part": "forearm_l"}))
            .await;
        expect(&r, 200, b);
        let build = json!({"height_m": 1.5, "body": {"forearm": 1.1, "thigh": 0.95}});
        let f = patch_kid(build).await;
        let last = readings_of(&f).len() - 1;
        assert_eq!(f["chosen"], last, "{b}: the pick read again is kept: {f}");
        let picked = joints_of(&f["pose"]);
        let f = patch_kid(json!({"height_m": 1.3, "body": {"forearm": 1.1, "thigh": 0.95}})).await;
        assert_eq!(f["chosen"], last, "{b}: {f}");
        let shorter = joints_of(&f["pose"]);
        eprintln!(
            "{b}: a re-read pick at 1.3 m is {:.1e} m off itself at 1.5 m scaled",
            apart(&picked, 1.3 / 1.5, &shorter)
        );
        assert!(apart(&picked, 1.3 / 1.5, &shorter) < 1e-9, "{b}");
        assert!(f["pose"]["reprojection_error_px"].as_f64().is_some(), "{b}");
        let f = patch_kid(json!({"height_m": 1.5, "body": {"forearm": 1.1, "thigh": 0.95}})).await;
        assert!(
            apart(&picked, 1.0, &joints_of(&f["pose"])) < 1e-9,
            "{b}: {f}"
        );
        pool.shutdown(Duration::from_secs(5)).await;
    }
}
