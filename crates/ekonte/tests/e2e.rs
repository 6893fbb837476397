//! End-to-end tests that start the real `ekonte` binary: the server on each backend, job workers
//! as separate processes (1,000 jobs across two workers, each run exactly once), and a worker killed
//! with SIGKILL mid-job whose job another process finishes after the lease lapses.

#[path = "live_support/mod.rs"]
mod live_support;

use ekonte_store::jobs::{JobState, NewJob};
use ekonte_store::Store;
use live_support::{ekonte, start_serve, Proc};
use serde_json::json;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Starts `ekonte serve` on an ephemeral port and returns it with its base URL.
fn start_server(db: &str, extra: &[&str]) -> (Proc, String) {
    start_serve(db, extra, &[]).expect("ekonte serve")
}

fn start_worker(db: &str, extra: &[&str]) -> Proc {
    let mut args = vec!["worker", "--db", db];
    args.extend_from_slice(extra);
    Proc(
        ekonte(&args)
            .stdout(Stdio::null())
            .spawn()
            .expect("start ekonte worker"),
    )
}

fn sigterm(p: &Proc) {
    let _ = Command::new("kill")
        .args(["-TERM", &p.0.id().to_string()])
        .status();
}

/// `ekonte ARGS…` run to its end, its output captured.
fn run_cli(args: &[&str]) -> std::process::Output {
    ekonte(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .output()
        .unwrap()
}

/// The JSON `ekonte ARGS…` prints, once it has succeeded.
fn cli_json(args: &[&str]) -> serde_json::Value {
    let out = run_cli(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

async fn wait_until<F, Fut>(what: &str, timeout: Duration, mut check: F)
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = bool>,
{
    let start = Instant::now();
    while start.elapsed() < timeout {
        if check().await {
            return;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("timed out waiting for {what}");
}

#[tokio::test]
async fn the_binary_serves_and_stops_gracefully() {
    for db in ekonte_store::testing::fresh_databases().await {
        let (mut server, base) = start_server(&db.url, &["--workers", "1"]);
        let http = reqwest::Client::new();
        let health = http.get(format!("{base}/healthz")).send().await.unwrap();
        assert_eq!(health.status(), 200, "{}", db.backend);
        // Without a built web client, / says where the API is.
        let home = http.get(format!("{base}/")).send().await.unwrap();
        assert_eq!(home.status(), 200);
        assert!(home.text().await.unwrap().contains("/api/v1/openapi.json"));
        let r = http
            .post(format!("{base}/api/v1/auth/register"))
            .json(&json!({"email": "ann@example.com", "name": "Ann", "password": "password123"}))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 201);
        let openapi: serde_json::Value = http
            .get(format!("{base}/api/v1/openapi.json"))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        assert!(openapi["openapi"].as_str().unwrap().starts_with("3."));
        assert!(openapi["paths"]["/api/v1/projects"].is_object());
        // A character's proportions are documented field by field, its build among them.
        let proportions = &openapi["components"]["schemas"]["Proportions"]["properties"];
        assert!(
            proportions["body"]["description"]
                .as_str()
                .is_some_and(|d| d.contains("shoulder_width")),
            "{proportions}"
        );
        assert!(
            openapi["paths"]["/api/v1/characters/{character_id}/read-body"]["post"].is_object()
        );
        sigterm(&server);
        let status = server.0.wait().unwrap();
        assert!(status.success(), "{}: exit {status:?}", db.backend);
        // Restarting on the same database keeps the account (migrations are not re-applied).
        let (_server, base) = start_server(&db.url, &[]);
        let r = http
            .post(format!("{base}/api/v1/auth/login"))
            .json(&json!({"email": "ann@example.com", "password": "password123"}))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200, "{}", db.backend);
    }
}

#[tokio::test]
async fn a_bad_database_url_is_a_clear_error() {
    let out = run_cli(&["serve", "--db", "mysql://nope"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("sqlite: or postgres://"), "{err}");
}

/// Two worker processes drain 1,000 jobs; every job runs to completion exactly once.
#[tokio::test]
async fn two_workers_run_a_thousand_jobs_exactly_once() {
    for db in ekonte_store::testing::fresh_databases().await {
        let store = Store::connect(&db.url).await.unwrap();
        let mut ids = Vec::new();
        for _ in 0..1000 {
            ids.push(
                store
                    .enqueue(NewJob::new("noop", json!({})))
                    .await
                    .unwrap()
                    .id,
            );
        }
        let fast = ["--workers", "4", "--poll-ms", "20"];
        let _a = start_worker(&db.url, &fast);
        let _b = start_worker(&db.url, &fast);
        let s = store.clone();
        wait_until("1,000 jobs to succeed", Duration::from_secs(120), || {
            let s = s.clone();
            async move {
                s.job_counts()
                    .await
                    .unwrap()
                    .iter()
                    .any(|(st, n)| st == "succeeded" && *n == 1000)
            }
        })
        .await;
        for id in &ids {
            let job = store.job(id).await.unwrap();
            assert_eq!(
                (job.state, job.attempts),
                (JobState::Succeeded, 1),
                "{}: {id}",
                db.backend
            );
            assert_eq!(
                store.noop_effects(id).await.unwrap(),
                1,
                "{}: effects of {id}",
                db.backend
            );
        }
        // Both processes took part (leases are cleared on completion, so look at the effect rows).
        let rows = store.noop_workers().await.unwrap();
        assert_eq!(rows.len(), 2, "{}: jobs ran on {rows:?}", db.backend);
    }
}

/// A worker killed mid-job: another process finishes the job after the lease lapses, once.
#[tokio::test]
async fn a_killed_worker_loses_its_job_to_another() {
    for db in ekonte_store::testing::fresh_databases().await {
        let store = Store::connect(&db.url).await.unwrap();
        let id = store
            .enqueue(NewJob::new("noop", json!({"sleep_ms": 3000})))
            .await
            .unwrap()
            .id;
        let lease = ["--workers", "1", "--lease-secs", "1.5", "--poll-ms", "20"];
        // On SQLite the other process is a restarted server (one server process at a time).
        let mut first = match db.backend {
            "sqlite" => start_server(&db.url, &lease).0,
            _ => start_worker(&db.url, &lease),
        };
        let s = store.clone();
        let jid = id.clone();
        wait_until("the job to start", Duration::from_secs(20), || {
            let (s, jid) = (s.clone(), jid.clone());
            async move { s.job(&jid).await.unwrap().progress > 0.0 }
        })
        .await;
        first.0.kill().unwrap(); // SIGKILL
        first.0.wait().unwrap();
        let _second = match db.backend {
            "sqlite" => start_server(&db.url, &lease).0,
            _ => start_worker(&db.url, &lease),
        };
        let s = store.clone();
        let jid = id.clone();
        wait_until(
            "the job to finish elsewhere",
            Duration::from_secs(30),
            || {
                let (s, jid) = (s.clone(), jid.clone());
                async move { s.job(&jid).await.unwrap().state.is_finished() }
            },
        )
        .await;
        let job = store.job(&id).await.unwrap();
        assert_eq!(
            (job.state, job.attempts),
            (JobState::Succeeded, 2),
            "{}: {job:?}",
            db.backend
        );
        assert_eq!(
            store.noop_effects(&id).await.unwrap(),
            1,
            "{}: no duplicated effect",
            db.backend
        );
    }
}

/// `ekonte motion import` stores clips in the database's library, and a broken file stops the
/// import with its file and line, storing nothing.
#[tokio::test]
async fn the_command_line_imports_motion() {
    let Some(dir) = ekonte_motion::testdata::motion_dir() else {
        return;
    };
    let db = ekonte_store::testing::fresh_sqlite();
    let walk = dir.join("bandai-namco-1/dataset-1_walk_normal_001.bvh");
    let bow = dir.join("bandai-namco-1/dataset-1_bow_normal_001.bvh");
    let out = run_cli(&[
        "motion",
        "import",
        walk.to_str().unwrap(),
        bow.to_str().unwrap(),
        "--db",
        &db.url,
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(said.contains("imported 2 clips"), "{said}");

    let tmp = tempfile::tempdir().unwrap();
    let broken = tmp.path().join("broken.bvh");
    let text = std::fs::read_to_string(&walk).unwrap();
    std::fs::write(
        &broken,
        text.lines().take(30).collect::<Vec<_>>().join("\n"),
    )
    .unwrap();
    let out = run_cli(&[
        "motion",
        "import",
        walk.to_str().unwrap(),
        broken.to_str().unwrap(),
        "--db",
        &db.url,
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("broken.bvh:30"), "the file and line: {err}");
    let out = run_cli(&[
        "motion",
        "import",
        walk.to_str().unwrap(),
        "--db",
        &db.url,
        "--project",
        "nope",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("project nope not found"), "{err}");
    let store = Store::connect(&db.url).await.unwrap();
    let (_, project) = ekonte_store::testing::seed_project(&store).await;
    assert_eq!(
        store
            .list_motion_clips(&project, 50, None)
            .await
            .unwrap()
            .items
            .len(),
        2,
        "the failed import stored nothing"
    );
}

/// Two server processes on one database: an edit made through one reaches a client of the other
/// (the pushes come from the shared operation log).
#[tokio::test]
async fn two_servers_push_each_others_edits() {
    use futures::{SinkExt, StreamExt};
    use tokio_tungstenite::tungstenite::{client::IntoClientRequest, Message};
    for db in ekonte_store::testing::fresh_databases().await {
        if db.backend != "postgres" {
            continue; // several servers share a database on PostgreSQL
        }
        let (_one, base1) = start_server(&db.url, &["--workers", "0"]);
        let (_two, base2) = start_server(&db.url, &["--workers", "0"]);
        let http = reqwest::Client::new();
        let r = http
            .post(format!("{base1}/api/v1/auth/register"))
            .json(&json!({"email": "ann@example.com", "name": "Ann", "password": "password123"}))
            .send()
            .await
            .unwrap();
        let cookie = r
            .headers()
            .get_all("set-cookie")
            .iter()
            .filter_map(|v| v.to_str().ok())
            .find(|c| c.starts_with("ekonte_session="))
            .unwrap()
            .split(';')
            .next()
            .unwrap()
            .to_string();
        let body: serde_json::Value = r.json().await.unwrap();
        let csrf = body["csrf_token"].as_str().unwrap().to_string();
        let post = |url: String, b: serde_json::Value| {
            http.post(url)
                .header("cookie", &cookie)
                .header("x-csrf-token", &csrf)
                .json(&b)
                .send()
        };
        let pid: serde_json::Value = post(format!("{base1}/api/v1/projects"), json!({"name": "P"}))
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        let pid = pid["id"].as_str().unwrap().to_string();
        let sb: serde_json::Value = post(
            format!("{base1}/api/v1/projects/{pid}/storyboards"),
            json!({"title": "S"}),
        )
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
        let sid = sb["id"].as_str().unwrap().to_string();
        let connect = |base: &str| {
            let mut req = format!(
                "{}/api/v1/storyboards/{sid}/live",
                base.replace("http://", "ws://")
            )
            .into_client_request()
            .unwrap();
            req.headers_mut().insert("cookie", cookie.parse().unwrap());
            tokio_tungstenite::connect_async(req)
        };
        let (mut a, _) = connect(&base1).await.unwrap();
        let (mut b, _) = connect(&base2).await.unwrap();
        // Wait until the second server has this client subscribed (its snapshot has come).
        loop {
            let Some(Ok(Message::Text(t))) = b.next().await else {
                panic!("the second server closed the socket")
            };
            if serde_json::from_str::<serde_json::Value>(&t).unwrap()["type"] == "snapshot" {
                break;
            }
        }
        let op = json!({"type": "op", "op_id": "x1", "op": {"kind": "panel.create", "dialogue": "across"}});
        a.send(Message::Text(op.to_string().into())).await.unwrap();
        let deadline = Instant::now() + Duration::from_secs(10);
        let mut seen = false;
        while Instant::now() < deadline && !seen {
            let Ok(Some(Ok(Message::Text(t)))) =
                tokio::time::timeout(Duration::from_secs(5), b.next()).await
            else {
                continue;
            };
            let m: serde_json::Value = serde_json::from_str(&t).unwrap();
            seen = m["type"] == "change" && m["data"]["dialogue"] == "across";
        }
        assert!(
            seen,
            "a client of the second server saw the first server's edit"
        );
    }
}

#[test]
fn the_command_line_estimates_a_pose_on_the_typical_body_or_on_the_body_drawn_at_a_height() {
    // A labelled stick figure, facing the camera, with long forearms and short shins.
    let line = |part: &str, a: [f64; 2], b: [f64; 2]| json!({"points": [a, b], "part": part});
    let sketch = json!({
        "width": 800, "height": 600, "camera": {"fov_y_deg": 40},
        "strokes": [
            line("torso", [400.0, 330.0], [400.0, 200.0]),
            line("head", [400.0, 200.0], [400.0, 170.0]),
            line("upper_arm_l", [425.0, 205.0], [440.0, 270.0]),
            line("forearm_l", [440.0, 270.0], [450.0, 350.0]),
            line("upper_arm_r", [375.0, 205.0], [360.0, 270.0]),
            line("forearm_r", [360.0, 270.0], [350.0, 350.0]),
            line("thigh_l", [412.0, 335.0], [418.0, 430.0]),
            line("shin_l", [418.0, 430.0], [420.0, 500.0]),
            line("thigh_r", [388.0, 335.0], [382.0, 430.0]),
            line("shin_r", [382.0, 430.0], [380.0, 500.0]),
        ]
    });
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("figure.json");
    std::fs::write(&path, sketch.to_string()).unwrap();
    let run = |extra: &[&str]| {
        let mut args = vec!["pose", "estimate", path.to_str().unwrap(), "--json"];
        args.extend(extra);
        let pose = cli_json(&args);
        let joints = pose["joints"].as_object().expect("joints by name").clone();
        assert_eq!(joints.len(), 15, "{pose}");
        let at = |name: &str| -> [f64; 3] {
            let v = joints[name].as_array().expect("a point");
            [0, 1, 2].map(|i| v[i].as_f64().unwrap())
        };
        let length = |a: &str, b: &str| {
            let (p, q) = (at(a), at(b));
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
        };
        // The forearm over the shin: the typical body's, or the drawing's.
        (
            length("elbow_l", "wrist_l") / length("knee_l", "ankle_l"),
            pose,
        )
    };
    let (typical, plain) = run(&[]);
    let (read, said) = run(&["--read-body"]);
    // The pose says the build it was read on, when it is not the typical body.
    assert!(said["body"]["forearm"].as_f64().unwrap() > 1.0, "{said}");
    assert!(plain.get("body").is_none(), "{plain}");
    assert!(
        read > typical * 1.03,
        "forearm/shin {typical:.3} → {read:.3}"
    );
    // The same figure twice as a character's drawings: its body read from them, and the figure
    // read on it, the forearm longer than the typical body's again.
    let figure = path.to_str().unwrap();
    let body = cli_json(&["pose", "body", figure, figure, "--json"]);
    assert_eq!(body["measures"][3], "forearm", "{body}");
    let factors: Vec<String> = body["factors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_f64().unwrap().to_string())
        .collect();
    assert_eq!(factors.len(), 8, "{body}");
    let (on_body, _) = run(&["--body", &factors.join(",")]);
    assert!(
        on_body > typical * 1.03,
        "forearm/shin {typical:.3} → {on_body:.3}"
    );
    // At a height: every joint scaled about the camera's centre by the height over the body's
    // stature (the built-in typical body's 1.75 m; the read body's own), the build unchanged.
    let scale_of = |pose: &serde_json::Value, of: &serde_json::Value| -> f64 {
        let ratios: Vec<f64> = of["joints"]
            .as_object()
            .unwrap()
            .iter()
            .flat_map(|(name, p)| {
                let q = &pose["joints"][name];
                (0..3)
                    .filter(|&i| p[i].as_f64().unwrap().abs() > 1e-6)
                    .map(move |i| q[i].as_f64().unwrap() / p[i].as_f64().unwrap())
            })
            .collect();
        let (lo, hi) = ratios
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), &r| (l.min(r), h.max(r)));
        assert!(hi - lo < 1e-6, "not one scale: {lo}–{hi}");
        lo
    };
    let (_, short) = run(&["--height", "1.2"]);
    let s = scale_of(&short, &plain);
    assert!((s - 1.2 / 1.75).abs() < 1e-3, "scaled {s}");
    let (_, short_read) = run(&["--read-body", "--height", "1.2"]);
    assert_eq!(short_read["body"], said["body"]);
    let s = scale_of(&short_read, &said);
    // The body read has the drawing's short shins, so stands shorter than 1.75 m: scaled less
    // far down to stand 1.2 m (1.2 / 1.638 m in this run).
    assert!(said["body"]["shin"].as_f64().unwrap() < 1.0, "{said}");
    assert!(s > 1.2 / 1.75 * 1.01 && s < 1.2 / 1.75 * 1.2, "scaled {s}");
    // Several sketches in one call: the library built once, one JSON object a line, in order,
    // each as the sketch read alone; one that cannot be read is reported in its place, and the
    // command fails.
    let bad = tmp.path().join("bad.json");
    std::fs::write(&bad, r#"{"width": 800, "height": 600, "strokes": []}"#).unwrap();
    let out = run_cli(&[
        "pose",
        "estimate",
        figure,
        bad.to_str().unwrap(),
        figure,
        "--json",
    ]);
    assert!(!out.status.success());
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("one JSON object a line"))
        .collect();
    assert_eq!(lines.len(), 3);
    for k in [0, 2] {
        assert_eq!(lines[k]["sketch"], figure);
        assert_eq!(lines[k]["pose"], plain, "as read alone");
    }
    let error = lines[1]["error"].as_str().unwrap_or_default();
    assert!(
        error.contains("bad.json") && error.contains("no strokes"),
        "{error}"
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("1 of 3 sketches could not be read"), "{err}");
    let out = run_cli(&["pose", "estimate", figure, "--height", "5"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--height must be between 0.3 and 3 m (got 5)"),
        "{err}"
    );
    let out = run_cli(&["pose", "estimate", figure, "--body", "1,2"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--body: 2 factors given"), "{err}");
    let out = run_cli(&[
        "pose",
        "estimate",
        "/nonexistent/figure.json",
        "--read-body",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/figure.json"));
}

/// `ekonte pose estimate --db` and `ekonte motion inbetween --db` read with the database's motion
/// library, as the server's routes and jobs do, on each backend: the built-in library stored on
/// the database's first use, or a project's.
#[tokio::test]
async fn the_command_line_reads_with_a_databases_library() {
    let line = |a: [f64; 2], b: [f64; 2]| json!({"points": [a, b]});
    let sketch = json!({
        "width": 800, "height": 600, "camera": {"fov_y_deg": 40},
        "strokes": [
            line([400.0, 330.0], [400.0, 200.0]),
            line([400.0, 200.0], [400.0, 170.0]),
            line([425.0, 205.0], [450.0, 265.0]),
            line([450.0, 265.0], [470.0, 320.0]),
            line([375.0, 205.0], [360.0, 270.0]),
            line([360.0, 270.0], [350.0, 340.0]),
            line([412.0, 335.0], [425.0, 425.0]),
            line([425.0, 425.0], [430.0, 500.0]),
            line([388.0, 335.0], [382.0, 430.0]),
            line([382.0, 430.0], [380.0, 500.0]),
        ]
    });
    let tmp = tempfile::tempdir().unwrap();
    let figure = tmp.path().join("figure.json");
    std::fs::write(&figure, sketch.to_string()).unwrap();
    let figure = figure.to_str().unwrap();
    let joints = |pose: &serde_json::Value| -> Vec<f64> {
        let j = pose["joints"].as_object().expect("joints");
        assert_eq!(j.len(), 15, "{pose}");
        j.values()
            .flat_map(|p| p.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()))
            .collect()
    };
    let builtin = cli_json(&["pose", "estimate", figure, "--json"]);
    for db in ekonte_store::testing::fresh_databases().await {
        let b = db.backend;
        // The built-in library, stored on the database's first use and read back: the same
        // reading as the command's own built-in library, but for the stored clips' rounding.
        let stored = cli_json(&["pose", "estimate", figure, "--json", "--db", &db.url]);
        let apart = joints(&builtin)
            .iter()
            .zip(joints(&stored))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(apart < 1e-6, "{b}: {apart} m apart");
        assert_eq!(
            stored["alternatives"].as_array().map(Vec::len),
            builtin["alternatives"].as_array().map(Vec::len),
            "{b}"
        );
        // Stored once: a second run finds it there.
        let store = Store::connect(&db.url).await.unwrap();
        let clips = store.builtin_clip_count().await.unwrap();
        assert!(clips > 0, "{b}");
        cli_json(&["pose", "estimate", figure, "--json", "--db", &db.url]);
        assert_eq!(store.builtin_clip_count().await.unwrap(), clips, "{b}");

        // A project without clips of its own reads with the site-wide library; one that is not
        // there is an error that names it.
        let (_, project) = ekonte_store::testing::seed_project(&store).await;
        let own = cli_json(&[
            "pose",
            "estimate",
            figure,
            "--json",
            "--db",
            &db.url,
            "--project",
            &project,
        ]);
        assert_eq!(joints(&own), joints(&stored), "{b}");
        let out = run_cli(&[
            "pose",
            "estimate",
            figure,
            "--db",
            &db.url,
            "--project",
            "nope",
        ]);
        assert!(!out.status.success(), "{b}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("--project nope: no such project"),
            "{b}: {err}"
        );

        // In-betweens from the same library: every frame from the first key to the last.
        let keys = json!({"fps": 30, "keys": [
            {"frame": 0, "joints": stored["joints"]},
            {"frame": 20, "joints": stored["alternatives"][0]["joints"]},
        ]});
        let keys_path = tmp.path().join(format!("keys-{b}.json"));
        std::fs::write(&keys_path, keys.to_string()).unwrap();
        let between = cli_json(&[
            "motion",
            "inbetween",
            keys_path.to_str().unwrap(),
            "--db",
            &db.url,
        ]);
        assert_eq!(between["frames"].as_array().map(Vec::len), Some(21), "{b}");
    }
    // A database and library paths at once, or a project without a database: refused.
    let out = run_cli(&[
        "pose",
        "estimate",
        figure,
        "--db",
        "sqlite://x.db",
        "--library",
        "builtin",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot be used with"));
    let out = run_cli(&["pose", "estimate", figure, "--project", "p"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--db"));
}
