//! The live channel, on every backend: operations are acknowledged with their revision and pushed
//! to everyone (REST writes too); viewers are refused; a re-sent operation is not applied twice;
//! an edit to a deleted panel is rejected; a reconnecting client resumes from its revision; a
//! removed member is disconnected; and several clients editing at once all end with the server's
//! state.

mod common;

use common::{expect, spawn_apps, Auth, Client, TestApp};
use futures::{SinkExt, StreamExt};
use rand::{Rng, SeedableRng};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::time::Duration;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn connect(app: &TestApp, c: &Client, sb: &str, since: Option<i64>) -> Ws {
    let q = since.map(|s| format!("?since={s}")).unwrap_or_default();
    let url = format!(
        "{}/api/v1/storyboards/{sb}/live{q}",
        app.base.replace("http://", "ws://")
    );
    let mut req = url.into_client_request().unwrap();
    if let Auth::Session { cookie, .. } = &c.auth {
        req.headers_mut().insert("cookie", cookie.parse().unwrap());
    }
    let (ws, _) = tokio_tungstenite::connect_async(req)
        .await
        .expect("websocket connects");
    ws
}

async fn next(ws: &mut Ws) -> Value {
    loop {
        let msg = tokio::time::timeout(Duration::from_secs(10), ws.next())
            .await
            .expect("a message within 10 s")
            .expect("open")
            .expect("ok");
        if let Message::Text(t) = msg {
            return serde_json::from_str(&t).unwrap();
        }
    }
}

/// Reads until a message of `kind` arrives (others are returned too, in order).
async fn until(ws: &mut Ws, kind: &str) -> (Value, Vec<Value>) {
    let mut before = Vec::new();
    loop {
        let m = next(ws).await;
        if m["type"] == kind {
            return (m, before);
        }
        before.push(m);
    }
}

async fn send_op(ws: &mut Ws, op_id: &str, op: Value) {
    ws.send(Message::Text(
        json!({"type": "op", "op_id": op_id, "op": op})
            .to_string()
            .into(),
    ))
    .await
    .unwrap();
}

#[tokio::test]
async fn edits_are_ordered_acknowledged_and_pushed() {
    for app in spawn_apps().await {
        let b = app.backend;
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let bob = Client::register(&app, "bob@example.com", "Bob").await;
        let vic = Client::register(&app, "vic@example.com", "Vic").await;
        let pid = ann
            .post("/api/v1/projects", json!({"name": "P"}))
            .await
            .field("id");
        for (email, role) in [("bob@example.com", "editor"), ("vic@example.com", "viewer")] {
            expect(
                &ann.post(
                    &format!("/api/v1/projects/{pid}/members"),
                    json!({"email": email, "role": role}),
                )
                .await,
                201,
                b,
            );
        }
        let sid = ann
            .post(
                &format!("/api/v1/projects/{pid}/storyboards"),
                json!({"title": "S"}),
            )
            .await
            .field("id");
        // Not a websocket request: a clear 426.
        expect(
            &ann.get(&format!("/api/v1/storyboards/{sid}/live")).await,
            426,
            b,
        );

        let mut a = connect(&app, &ann, &sid, None).await;
        let mut bb = connect(&app, &bob, &sid, None).await;
        let mut v = connect(&app, &vic, &sid, None).await;
        for ws in [&mut a, &mut bb, &mut v] {
            assert_eq!(next(ws).await["type"], "hello");
            assert_eq!(next(ws).await["type"], "snapshot");
        }
        send_op(
            &mut a,
            "op-1",
            json!({"kind": "panel.create", "dialogue": "hello"}),
        )
        .await;
        let (ack, _) = until(&mut a, "ack").await;
        assert_eq!(ack["op_id"], "op-1");
        let rev = ack["revision"].as_i64().unwrap();
        let (change, _) = until(&mut bb, "change").await;
        assert_eq!(change["revision"], rev, "{b}");
        assert_eq!(change["data"]["dialogue"], "hello");
        assert_eq!(change["op_id"], "op-1");
        let panel = change["data"]["id"].as_str().unwrap().to_string();

        // The same operation sent again is acknowledged with its first revision, not applied twice.
        send_op(
            &mut a,
            "op-1",
            json!({"kind": "panel.create", "dialogue": "hello"}),
        )
        .await;
        let (again, _) = until(&mut a, "ack").await;
        assert_eq!(again["revision"], rev, "{b}");
        let panels = ann.get(&format!("/api/v1/storyboards/{sid}/panels")).await;
        assert_eq!(panels.body["items"].as_array().unwrap().len(), 1);

        // A viewer's edit is rejected.
        send_op(
            &mut v,
            "v-1",
            json!({"kind": "panel.update", "id": panel, "notes": "mine"}),
        )
        .await;
        let (rej, _) = until(&mut v, "reject").await;
        assert_eq!(rej["code"], "forbidden", "{b}: {rej}");
        // An invalid operation is rejected with the field.
        send_op(
            &mut bb,
            "b-0",
            json!({"kind": "panel.update", "id": panel, "duration_frames": 0}),
        )
        .await;
        let (rej, _) = until(&mut bb, "reject").await;
        assert_eq!(rej["code"], "invalid");
        assert!(
            rej["reason"].as_str().unwrap().contains("between 1 and"),
            "{rej}"
        );

        // A REST write is pushed the same way.
        expect(
            &ann.patch(
                &format!("/api/v1/panels/{panel}"),
                json!({"notes": "from REST"}),
            )
            .await,
            200,
            b,
        );
        loop {
            let (change, _) = until(&mut v, "change").await;
            if change["data"]["notes"] == "from REST" {
                assert_eq!(
                    change["client_id"],
                    Value::Null,
                    "{b}: a REST write has no live client"
                );
                break;
            }
        }

        // Presence: who is here and on which panel.
        bb.send(Message::Text(
            json!({"type": "presence", "panel_id": panel})
                .to_string()
                .into(),
        ))
        .await
        .unwrap();
        let (p, _) = until(&mut a, "presence").await;
        assert!(
            p["members"]
                .as_array()
                .unwrap()
                .iter()
                .any(|m| m["panel_id"] == panel.as_str()),
            "{p}"
        );

        // Delete, then an edit to the deleted panel is rejected, not resurrected.
        send_op(&mut a, "op-2", json!({"kind": "panel.delete", "id": panel})).await;
        let (ack2, _) = until(&mut a, "ack").await;
        send_op(
            &mut bb,
            "b-1",
            json!({"kind": "panel.update", "id": panel, "notes": "late"}),
        )
        .await;
        let (rej, _) = until(&mut bb, "reject").await;
        assert_eq!(rej["code"], "target_deleted", "{b}: {rej}");
        expect(&ann.get(&format!("/api/v1/panels/{panel}")).await, 404, b);

        // Resume from a revision: exactly the changes after it arrive.
        let mut c = connect(&app, &bob, &sid, Some(rev)).await;
        assert_eq!(next(&mut c).await["type"], "hello");
        let mut revs = Vec::new();
        let end = ack2["revision"].as_i64().unwrap();
        while revs.last().copied().unwrap_or(rev) < end {
            let m = next(&mut c).await;
            assert_eq!(m["type"], "change", "{b}: {m}");
            revs.push(m["revision"].as_i64().unwrap());
        }
        assert!(
            revs.windows(2).all(|w| w[0] < w[1]) && revs[0] > rev,
            "{b}: {revs:?}"
        );

        // A member removed from the project is disconnected.
        let vid = vic.user_id.clone().unwrap();
        expect(
            &ann.delete(&format!("/api/v1/projects/{pid}/members/{vid}"))
                .await,
            204,
            b,
        );
        let (bye, _) = until(&mut v, "error").await;
        assert_eq!(bye["code"], "forbidden", "{b}");
    }
}

/// Applies pushed changes to a client's copy of the panels.
fn apply(state: &mut BTreeMap<String, Value>, m: &Value) {
    if m["type"] == "snapshot" {
        state.clear();
        for p in m["panels"].as_array().unwrap() {
            state.insert(p["id"].as_str().unwrap().to_string(), p.clone());
        }
    } else if m["type"] == "change" && m["event"]["entity"] == "panel" {
        let id = m["event"]["id"].as_str().unwrap().to_string();
        if m["data"].is_null() {
            state.remove(&id);
        } else {
            state.insert(id, m["data"].clone());
        }
    }
}

#[tokio::test]
async fn concurrent_editors_converge() {
    const CLIENTS: usize = 6;
    const OPS: usize = 30;
    for app in spawn_apps().await {
        let b = app.backend;
        let owner = Client::register(&app, "owner@example.com", "Owner").await;
        let pid = owner
            .post("/api/v1/projects", json!({"name": "P"}))
            .await
            .field("id");
        let sid = owner
            .post(
                &format!("/api/v1/projects/{pid}/storyboards"),
                json!({"title": "S"}),
            )
            .await
            .field("id");
        let mut seed_panels = Vec::new();
        for _ in 0..3 {
            seed_panels.push(
                owner
                    .post(&format!("/api/v1/storyboards/{sid}/panels"), json!({}))
                    .await
                    .field("id"),
            );
        }
        let mut tasks = Vec::new();
        for i in 0..CLIENTS {
            let mut ws = connect(&app, &owner, &sid, None).await;
            let known = seed_panels.clone();
            tasks.push(tokio::spawn(async move {
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(i as u64);
                let mut state = BTreeMap::new();
                let mut acked = 0;
                let mut sent = 0;
                let mut last_rev = 0;
                while acked < OPS {
                    if sent < OPS && sent - acked < 4 {
                        let target = known[rng.gen_range(0..known.len())].clone();
                        let op = match rng.gen_range(0..4) {
                            0 => json!({"kind": "panel.create", "dialogue": format!("c{i}-{sent}")}),
                            1 => json!({"kind": "panel.move", "id": target, "after": known[rng.gen_range(0..known.len())]}),
                            _ => json!({"kind": "panel.update", "id": target, "dialogue": format!("u{i}-{sent}"), "duration_frames": rng.gen_range(1..200)}),
                        };
                        send_op(&mut ws, &format!("{i}-{sent}"), op).await;
                        sent += 1;
                    }
                    let m = next(&mut ws).await;
                    match m["type"].as_str() {
                        Some("ack") | Some("reject") => acked += 1,
                        _ => {}
                    }
                    if m["type"] == "change" || m["type"] == "snapshot" {
                        last_rev = last_rev.max(m["revision"].as_i64().unwrap_or(0));
                    }
                    apply(&mut state, &m);
                }
                (ws, state, last_rev)
            }));
        }
        let mut clients = Vec::new();
        for t in tasks {
            clients.push(t.await.unwrap());
        }
        let final_rev = app.store.storyboard(&sid).await.unwrap().revision;
        let truth = owner
            .get(&format!("/api/v1/storyboards/{sid}/panels?limit=200"))
            .await;
        let truth: BTreeMap<String, Value> = truth.body["items"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| (p["id"].as_str().unwrap().to_string(), p.clone()))
            .collect();
        for (ws, state, last) in clients.iter_mut() {
            // Drain pushes up to the final revision.
            while *last < final_rev {
                let m = next(ws).await;
                if m["type"] == "change" || m["type"] == "snapshot" {
                    *last = (*last).max(m["revision"].as_i64().unwrap_or(0));
                }
                apply(state, &m);
            }
            assert_eq!(state.len(), truth.len(), "{b}");
            for (id, p) in &truth {
                let mine = &state[id];
                for field in ["position", "dialogue", "duration_frames", "notes"] {
                    assert_eq!(mine[field], p[field], "{b}: panel {id} field {field}");
                }
            }
        }
    }
}

/// Jobs about the storyboard (here the estimate its new strokes start) report on its channel.
#[tokio::test]
async fn job_progress_is_pushed() {
    for app in spawn_apps().await {
        let b = app.backend;
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let pid = ann
            .post("/api/v1/projects", json!({"name": "P"}))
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
        let panel = ann
            .post(&format!("/api/v1/storyboards/{sid}/panels"), json!({}))
            .await
            .field("id");
        let mut ws = connect(&app, &ann, &sid, None).await;
        until(&mut ws, "snapshot").await;
        // A standing stick figure: torso, head, arms and legs as straight strokes.
        let strokes = json!([
            {"points": [[640, 400], [640, 250]]}, {"points": [[640, 250], [640, 210]]},
            {"points": [[640, 255], [600, 330]]}, {"points": [[600, 330], [590, 400]]},
            {"points": [[640, 255], [680, 330]]}, {"points": [[680, 330], [690, 400]]},
            {"points": [[640, 400], [620, 480]]}, {"points": [[620, 480], [615, 560]]},
            {"points": [[640, 400], [660, 480]]}, {"points": [[660, 480], [665, 560]]}
        ]);
        send_op(&mut ws, "s-1", json!({"kind": "figure.strokes", "panel_id": panel, "character_id": cid, "strokes": strokes})).await;
        let (job, _) = until(&mut ws, "job").await;
        assert_eq!(job["job"]["kind"], "pose.estimate", "{b}: {job}");
        assert_eq!(job["job"]["state"], "queued");
        // Cancelling it is pushed too.
        let id = job["job"]["id"].as_str().unwrap().to_string();
        expect(
            &ann.post(&format!("/api/v1/jobs/{id}/cancel"), json!({}))
                .await,
            200,
            b,
        );
        loop {
            let (m, _) = until(&mut ws, "job").await;
            if m["job"]["id"] == id.as_str() && m["job"]["state"] == "cancelled" {
                break;
            }
        }
    }
}
