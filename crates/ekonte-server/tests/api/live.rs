//! The live channel, on every backend: operations are acknowledged with their revision and pushed
//! to everyone (REST writes too); viewers are refused; a re-sent operation is not applied twice;
//! an edit to a deleted panel is rejected; a reconnecting client resumes from its revision; a
//! removed member is disconnected; a role lowered to viewer stops edits at once; and several
//! clients editing at once all end with the server's state.

use crate::common::ws::{ack_and_change, connect, connect_as, next, next_where, send_op, until};
use crate::common::{board, expect, spawn_apps, Client};
use futures::SinkExt;
use rand::{Rng, SeedableRng};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use tokio_tungstenite::tungstenite::Message;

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
        ann.add_member(&pid, "bob@example.com", "editor").await;
        ann.add_member(&pid, "vic@example.com", "viewer").await;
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

/// A role lowered to viewer stops the member's next edit at once, though a check made just before
/// would still be trusted for a while; raised again, the member edits again.
#[tokio::test]
async fn a_lowered_role_stops_edits_at_once() {
    for app in spawn_apps().await {
        let b = app.backend;
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let bob = Client::register(&app, "bob@example.com", "Bob").await;
        let (pid, _, sid, _) = board(&ann).await;
        ann.add_member(&pid, "bob@example.com", "editor").await;
        let mut bb = connect(&app, &bob, &sid, None).await;
        assert_eq!(next(&mut bb).await["type"], "hello");
        assert_eq!(next(&mut bb).await["type"], "snapshot");
        send_op(&mut bb, "b-1", json!({"kind": "panel.create"})).await;
        let (ack, _) = until(&mut bb, "ack").await;
        assert_eq!(ack["op_id"], "b-1", "{b}");
        let bid = bob.user_id.clone().unwrap();
        let role = |r: &str| json!({"role": r});
        let path = format!("/api/v1/projects/{pid}/members/{bid}");
        expect(&ann.patch(&path, role("viewer")).await, 200, b);
        send_op(&mut bb, "b-2", json!({"kind": "panel.create"})).await;
        let (rej, _) = until(&mut bb, "reject").await;
        assert_eq!(
            (rej["op_id"].as_str(), rej["code"].as_str()),
            (Some("b-2"), Some("forbidden")),
            "{b}: {rej}"
        );
        expect(&ann.patch(&path, role("editor")).await, 200, b);
        send_op(&mut bb, "b-3", json!({"kind": "panel.create"})).await;
        let (ack, _) = until(&mut bb, "ack").await;
        assert_eq!(ack["op_id"], "b-3", "{b}");
        let panels = ann.get(&format!("/api/v1/storyboards/{sid}/panels")).await;
        // The board's own panel and two of Bob's.
        assert_eq!(panels.body["items"].as_array().unwrap().len(), 3, "{b}");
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

/// A standing stick figure: torso, head, arms and legs as straight two-point strokes.
const STANDING: [[[i64; 2]; 2]; 10] = [
    [[640, 400], [640, 250]],
    [[640, 250], [640, 210]],
    [[640, 255], [600, 330]],
    [[600, 330], [590, 400]],
    [[640, 255], [680, 330]],
    [[680, 330], [690, 400]],
    [[640, 400], [620, 480]],
    [[620, 480], [615, 560]],
    [[640, 400], [660, 480]],
    [[660, 480], [665, 560]],
];

/// Jobs about the storyboard (here the estimate its new strokes start) report on its channel.
#[tokio::test]
async fn job_progress_is_pushed() {
    for app in spawn_apps().await {
        let b = app.backend;
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let (_, cid, sid, panel) = board(&ann).await;
        let mut ws = connect(&app, &ann, &sid, None).await;
        until(&mut ws, "snapshot").await;
        let strokes: Vec<Value> = STANDING.iter().map(|l| json!({"points": l})).collect();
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

/// A stroke edit starts an estimate when it leaves the figure's strokes changed and readable,
/// and only then: not for a dot, not for erasing it, not for an add that changes nothing.
#[tokio::test]
async fn a_stroke_edit_starts_an_estimate_only_when_the_figure_reads() {
    for app in spawn_apps().await {
        let b = app.backend;
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let (pid, cid, sid, panel) = board(&ann).await;
        let mut ws = connect(&app, &ann, &sid, None).await;
        until(&mut ws, "snapshot").await;
        let estimates = || async {
            let page = ann
                .get(&format!("/api/v1/projects/{pid}/jobs?kind=pose.estimate"))
                .await;
            expect(&page, 200, b);
            page.body["items"].as_array().map_or(0, |a| a.len())
        };
        let mut op = 0;
        let mut edit = |kind: &str, body: Value| {
            op += 1;
            let mut o = json!({"kind": kind, "panel_id": panel, "character_id": cid});
            for (k, v) in body.as_object().unwrap() {
                o[k] = v.clone();
            }
            (format!("e-{op}"), o)
        };
        // A dot, then its removal: the strokes change but never read.
        for (id, o) in [
            edit(
                "figure.stroke_add",
                json!({"stroke": {"id": "dot", "points": [[640, 300], [640, 300]]}}),
            ),
            edit("figure.stroke_remove", json!({"stroke_id": "dot"})),
        ] {
            send_op(&mut ws, &id, o).await;
            ack_and_change(&mut ws, &id).await;
        }
        assert_eq!(estimates().await, 0, "{b}: a dot is not a figure");
        // A standing stick figure, a stroke at a time: it reads once enough of it is drawn.
        for (k, l) in STANDING.iter().enumerate() {
            let (id, o) = edit(
                "figure.stroke_add",
                json!({"stroke": {"id": format!("s{k}"), "points": l}}),
            );
            send_op(&mut ws, &id, o).await;
            ack_and_change(&mut ws, &id).await;
        }
        let drawn = estimates().await;
        assert!(drawn >= 1, "{b}: the figure reads, so an estimate started");
        // The same stroke again changes nothing: no estimate.
        let (id, o) = edit(
            "figure.stroke_add",
            json!({"stroke": {"id": "s0", "points": STANDING[0]}}),
        );
        send_op(&mut ws, &id, o).await;
        until(&mut ws, "ack").await;
        assert_eq!(estimates().await, drawn, "{b}: nothing changed");
        // Erasing a leg leaves a figure that reads: one more.
        let (id, o) = edit("figure.stroke_remove", json!({"stroke_id": "s9"}));
        send_op(&mut ws, &id, o).await;
        ack_and_change(&mut ws, &id).await;
        assert_eq!(
            estimates().await,
            drawn + 1,
            "{b}: the strokes changed and still read"
        );
    }
}

fn stroke_ids(figure: &Value) -> Vec<String> {
    figure["strokes"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|s| s["id"].as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default()
}

/// Stroke adds and removes commute: a remove that arrives before its add leaves a tombstone, a
/// repeated add changes nothing, and every client's figure ends the same.
#[tokio::test]
async fn stroke_adds_and_removes_commute() {
    for app in spawn_apps().await {
        let b = app.backend;
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let (_pid, cid, sid, panel) = board(&ann).await;
        let mut a = connect(&app, &ann, &sid, None).await;
        until(&mut a, "snapshot").await;
        let add = |id: &str, x: f64| {
            json!({"kind": "figure.stroke_add", "panel_id": panel, "character_id": cid,
                   "stroke": {"id": id, "points": [[x, 100.0], [x, 300.0]], "part": "torso"}})
        };
        let remove = |id: &str| json!({"kind": "figure.stroke_remove", "panel_id": panel, "character_id": cid, "stroke_id": id});
        // Removing a stroke that has not arrived: acknowledged, changes nothing, figure absent.
        send_op(&mut a, "r-late", remove("s2")).await;
        let (ack, ch) = ack_and_change(&mut a, "r-late").await;
        assert_eq!(ack["op_id"], "r-late", "{b}");
        assert_eq!(ch["event"]["entity"], "figure", "{b}");
        assert!(ch["data"].is_null(), "{b}: no figure yet: {ch}");
        for (op_id, op) in [
            ("a1", add("s1", 400.0)),
            ("a2", add("s2", 500.0)), // removed before it arrived: stays removed
            ("a3", add("s3", 600.0)),
            ("a1-again", add("s1", 999.0)), // an id already present: no change
            ("r3", remove("s3")),
        ] {
            send_op(&mut a, op_id, op).await;
            let (ack, _) = until(&mut a, "ack").await;
            assert_eq!(ack["op_id"], op_id, "{b}: {ack}");
        }
        let fig = ann
            .get(&format!("/api/v1/panels/{panel}/figures/{cid}"))
            .await;
        expect(&fig, 200, b);
        assert_eq!(stroke_ids(&fig.body), vec!["s1"], "{b}: {}", fig.body);
        assert_eq!(fig.body["strokes"][0]["points"][0][0], 400.0, "{b}");
        // An add of an id removed earlier stays removed, in any order.
        send_op(&mut a, "a3-again", add("s3", 600.0)).await;
        until(&mut a, "ack").await;
        // A stroke without an id, or with bad points, is rejected.
        send_op(
            &mut a,
            "bad-1",
            json!({"kind": "figure.stroke_add", "panel_id": panel, "character_id": cid, "stroke": {"points": [[1, 2], [3, 4]]}}),
        )
        .await;
        let (rej, _) = until(&mut a, "reject").await;
        assert_eq!(rej["code"], "invalid", "{b}: {rej}");
        send_op(
            &mut a,
            "bad-2",
            json!({"kind": "figure.stroke_add", "panel_id": panel, "character_id": cid, "stroke": {"id": "x", "points": []}}),
        )
        .await;
        let (rej, _) = until(&mut a, "reject").await;
        assert_eq!(rej["code"], "invalid", "{b}: {rej}");

        // Two clients adding and removing the same strokes in opposite orders end equal.
        let mut one = connect(&app, &ann, &sid, None).await;
        let mut two = connect(&app, &ann, &sid, None).await;
        until(&mut one, "snapshot").await;
        until(&mut two, "snapshot").await;
        let ones = [add("t1", 410.0), remove("t2"), add("t3", 430.0)];
        let twos = [add("t2", 420.0), remove("t1"), add("t4", 440.0)];
        for (i, (x, y)) in ones.iter().zip(twos.iter()).enumerate() {
            send_op(&mut one, &format!("o{i}"), x.clone()).await;
            send_op(&mut two, &format!("t{i}"), y.clone()).await;
        }
        // Each client's last figure change, once it has seen the final revision.
        let mut seen = [(0i64, Value::Null), (0i64, Value::Null)];
        for (k, ws) in [&mut one, &mut two].into_iter().enumerate() {
            let mut acks = 0;
            while acks < 3 {
                let m = next(ws).await;
                if m["type"] == "ack" {
                    acks += 1;
                }
                if m["type"] == "change" {
                    seen[k] = (m["revision"].as_i64().unwrap(), m["data"].clone());
                }
            }
        }
        let final_rev = app.store.storyboard(&sid).await.unwrap().revision;
        for (k, ws) in [&mut one, &mut two].into_iter().enumerate() {
            while seen[k].0 < final_rev {
                let m = next(ws).await;
                if m["type"] == "change" {
                    seen[k] = (m["revision"].as_i64().unwrap(), m["data"].clone());
                }
            }
        }
        assert_eq!(stroke_ids(&seen[0].1), stroke_ids(&seen[1].1), "{b}");
        let last = seen[0].1.clone();
        let mut ids = stroke_ids(&last);
        ids.sort();
        assert_eq!(ids, vec!["s1", "t3", "t4"], "{b}: {last}");
        // figure.strokes replaces the list and keeps the ids it is given.
        send_op(
            &mut a,
            "replace",
            json!({"kind": "figure.strokes", "panel_id": panel, "character_id": cid,
                   "strokes": [{"id": "k1", "points": [[1, 1], [2, 2]]}, {"points": [[3, 3], [4, 4]]}]}),
        )
        .await;
        until(&mut a, "ack").await;
        let fig = ann
            .get(&format!("/api/v1/panels/{panel}/figures/{cid}"))
            .await;
        assert_eq!(stroke_ids(&fig.body), vec!["k1"], "{b}: {}", fig.body);
        assert_eq!(fig.body["strokes"].as_array().unwrap().len(), 2, "{b}");

        // A figure holds what one sketch may: a stroke added past 500 strokes, or past 100,000
        // points, is refused and the figure stays as it was.
        let many: Vec<Value> = (0..500)
            .map(|i| json!({"id": format!("m{i}"), "points": [[i, 1], [i, 2]]}))
            .collect();
        send_op(
            &mut a,
            "full",
            json!({"kind": "figure.strokes", "panel_id": panel, "character_id": cid, "strokes": many}),
        )
        .await;
        until(&mut a, "ack").await;
        send_op(&mut a, "one-more", add("m500", 700.0)).await;
        let (rej, _) = until(&mut a, "reject").await;
        assert_eq!(rej["op_id"], "one-more", "{b}: {rej}");
        let reason = rej["reason"].as_str().unwrap_or_default();
        assert!(reason.contains("already has 500 strokes"), "{b}: {rej}");
        let long = |id: &str, n: usize| {
            let points: Vec<[f64; 2]> = (0..n).map(|i| [i as f64 * 0.01, 5.0]).collect();
            json!({"kind": "figure.stroke_add", "panel_id": panel, "character_id": cid,
                   "stroke": {"id": id, "points": points}})
        };
        send_op(
            &mut a,
            "empty",
            json!({"kind": "figure.strokes", "panel_id": panel, "character_id": cid, "strokes": []}),
        )
        .await;
        until(&mut a, "ack").await;
        send_op(&mut a, "long-1", long("p1", 60_000)).await;
        until(&mut a, "ack").await;
        send_op(&mut a, "long-2", long("p2", 40_001)).await;
        let (rej, _) = until(&mut a, "reject").await;
        let reason = rej["reason"].as_str().unwrap_or_default();
        assert!(reason.contains("would hold 100001 points"), "{b}: {rej}");
        let fig = ann
            .get(&format!("/api/v1/panels/{panel}/figures/{cid}"))
            .await;
        assert_eq!(stroke_ids(&fig.body), vec!["p1"], "{b}: {}", fig.body);
    }
}

/// The message board's changes are pushed on the storyboard's channel as `message` changes.
#[tokio::test]
async fn messages_are_pushed_live() {
    for app in spawn_apps().await {
        let b = app.backend;
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let (_pid, _cid, sid, panel) = board(&ann).await;
        let mut ws = connect(&app, &ann, &sid, None).await;
        until(&mut ws, "snapshot").await;
        let message_change = |m: &Value| m["type"] == "change" && m["event"]["entity"] == "message";
        let posted = ann
            .post(
                &format!("/api/v1/storyboards/{sid}/messages"),
                json!({"body": "Look at this", "panel_id": panel}),
            )
            .await;
        expect(&posted, 201, b);
        let mid = posted.field("id");
        let m = next_where(&mut ws, message_change).await;
        assert_eq!(m["event"]["id"], mid.as_str(), "{b}: {m}");
        let shown = ann.get(&format!("/api/v1/messages/{mid}")).await;
        assert_eq!(m["data"], shown.body, "{b}: the row as REST returns it");
        assert_eq!(m["data"]["body"], "Look at this");
        let reply = ann
            .post(
                &format!("/api/v1/storyboards/{sid}/messages"),
                json!({"body": "Done", "parent_id": mid}),
            )
            .await;
        expect(&reply, 201, b);
        let m = next_where(&mut ws, message_change).await;
        assert_eq!(m["data"]["parent_id"], mid.as_str(), "{b}: a reply");
        expect(
            &ann.patch(
                &format!("/api/v1/messages/{mid}"),
                json!({"body": "Look here"}),
            )
            .await,
            200,
            b,
        );
        let m = next_where(&mut ws, message_change).await;
        assert_eq!(m["data"]["body"], "Look here", "{b}: an edit");
        assert!(m["data"]["edited_at"].is_string());
        expect(
            &ann.post(&format!("/api/v1/messages/{mid}/resolve"), json!({}))
                .await,
            200,
            b,
        );
        let m = next_where(&mut ws, message_change).await;
        assert!(m["data"]["resolved_at"].is_string(), "{b}: resolved: {m}");
        let rid = reply.field("id");
        expect(
            &ann.delete(&format!("/api/v1/messages/{rid}")).await,
            204,
            b,
        );
        let m = next_where(&mut ws, message_change).await;
        assert_eq!(m["event"]["id"], rid.as_str());
        assert!(m["data"]["deleted_at"].is_string(), "{b}: deleted: {m}");
        assert_eq!(m["data"]["body"], "");
        let shown = ann.get(&format!("/api/v1/messages/{rid}")).await;
        assert_eq!(m["data"], shown.body, "{b}: as REST shows it");
    }
}

/// An operation re-sent after a reconnection with the same client id is answered with its first
/// revision, not applied again; a bad client id is refused.
#[tokio::test]
async fn a_resent_operation_after_reconnecting_is_not_applied_twice() {
    for app in spawn_apps().await {
        let b = app.backend;
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let bob = Client::register(&app, "bob@example.com", "Bob").await;
        let (pid, _cid, sid, _panel) = board(&ann).await;
        ann.add_member(&pid, "bob@example.com", "editor").await;
        expect(
            &ann.get(&format!(
                "/api/v1/storyboards/{sid}/live?client_id=no%20spaces"
            ))
            .await,
            422,
            b,
        );
        let mut ws = connect_as(&app, &ann, &sid, None, "tab-1").await;
        let (hello, _) = until(&mut ws, "hello").await;
        assert_eq!(hello["client_id"], "tab-1", "{b}");
        let op = json!({"kind": "panel.create", "dialogue": "once"});
        send_op(&mut ws, "x-1", op.clone()).await;
        let (ack, _) = until(&mut ws, "ack").await;
        let rev = ack["revision"].as_i64().unwrap();
        drop(ws);
        let mut ws = connect_as(&app, &ann, &sid, Some(rev), "tab-1").await;
        send_op(&mut ws, "x-1", op.clone()).await;
        let (again, _) = until(&mut ws, "ack").await;
        assert_eq!(again["revision"], rev, "{b}: the first revision");
        // Another user with the same client and op ids is not taken for the first.
        let mut other = connect_as(&app, &bob, &sid, None, "tab-1").await;
        send_op(&mut other, "x-1", op.clone()).await;
        let (answer, _) = until(&mut other, "reject").await;
        assert_eq!(answer["code"], "invalid", "{b}: {answer}");
        let panels = ann.get(&format!("/api/v1/storyboards/{sid}/panels")).await;
        let n = panels.body["items"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|p| p["dialogue"] == "once")
            .count();
        assert_eq!(n, 1, "{b}: applied once");
    }
}

/// Characters are the project's: adding or changing one (live or by REST) reaches the clients of
/// every storyboard of the project; a character of another project cannot be changed, and a bad
/// colour is rejected with its field.
#[tokio::test]
async fn character_changes_reach_every_storyboard_of_the_project() {
    for app in spawn_apps().await {
        let b = app.backend;
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let (pid, hero, sid, panel) = board(&ann).await;
        let other = ann
            .post(
                &format!("/api/v1/projects/{pid}/storyboards"),
                json!({"title": "Other"}),
            )
            .await
            .field("id");
        let (_p2, foreign, _s2, _) = board(&ann).await;
        let mut a = connect(&app, &ann, &sid, None).await;
        let mut o = connect(&app, &ann, &other, None).await;
        let (snap, _) = until(&mut a, "snapshot").await;
        assert_eq!(snap["characters"][0]["id"], hero.as_str(), "{b}: {snap}");
        until(&mut o, "snapshot").await;
        let is_character = |m: &Value| m["type"] == "change" && m["event"]["entity"] == "character";

        send_op(
            &mut a,
            "c-1",
            json!({"kind": "character.create", "name": "Villain", "color": "#223344"}),
        )
        .await;
        let (ack, here) = ack_and_change(&mut a, "c-1").await;
        let rev = ack["revision"].as_i64().unwrap();
        assert_eq!(
            here["revision"], rev,
            "{b}: acknowledged at this storyboard's revision"
        );
        assert_eq!(here["data"]["name"], "Villain");
        let there = next_where(&mut o, is_character).await;
        assert_eq!(
            there["data"]["id"], here["data"]["id"],
            "{b}: the other storyboard too"
        );
        let villain = here["data"]["id"].as_str().unwrap().to_string();

        // Re-sent: acknowledged with the first revision, and no second villain.
        send_op(
            &mut a,
            "c-1",
            json!({"kind": "character.create", "name": "Villain", "color": "#223344"}),
        )
        .await;
        let (again, _) = until(&mut a, "ack").await;
        assert_eq!(again["revision"], rev, "{b}");
        let listed = ann.get(&format!("/api/v1/projects/{pid}/characters")).await;
        assert_eq!(listed.body["items"].as_array().unwrap().len(), 2, "{b}");

        // The villain drawn on the panel: its figure is read again when its build changes, not
        // when its colour does.
        let strokes: Vec<Value> = STANDING.iter().map(|l| json!({"points": l})).collect();
        let r = ann
            .put(
                &format!("/api/v1/panels/{panel}/figures/{villain}"),
                json!({ "strokes": strokes }),
            )
            .await;
        expect(&r, 200, b);
        let estimates = || async {
            let jobs = ann
                .get(&format!(
                    "/api/v1/projects/{pid}/jobs?kind=pose.estimate&limit=200"
                ))
                .await;
            jobs.body["items"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|j| j["payload"]["character_id"] == villain.as_str())
                .count()
        };
        assert_eq!(estimates().await, 1, "{b}");
        send_op(
            &mut a,
            "c-2",
            json!({"kind": "character.update", "id": villain, "color": "#00ff00"}),
        )
        .await;
        until(&mut a, "ack").await;
        let changed = next_where(&mut o, is_character).await;
        assert_eq!(changed["data"]["color"], "#00ff00", "{b}");
        assert_eq!(changed["data"]["name"], "Villain", "{b}: the name is kept");
        assert_eq!(estimates().await, 1, "{b}: a colour reads nothing again");
        send_op(
            &mut a,
            "c-2b",
            json!({"kind": "character.update", "id": villain,
                   "proportions": {"body": {"forearm": 1.2}}}),
        )
        .await;
        until(&mut a, "ack").await;
        let changed = next_where(&mut o, is_character).await;
        assert_eq!(
            changed["data"]["proportions"]["body"]["forearm"], 1.2,
            "{b}"
        );
        assert_eq!(
            estimates().await,
            2,
            "{b}: a new build reads the figure again"
        );

        // A REST change is pushed the same way.
        expect(
            &ann.patch(
                &format!("/api/v1/characters/{hero}"),
                json!({"name": "Heroine"}),
            )
            .await,
            200,
            b,
        );
        let pushed = next_where(&mut o, is_character).await;
        assert_eq!(pushed["data"]["name"], "Heroine", "{b}");
        assert_eq!(
            pushed["data"]["color"], "#ff0000",
            "{b}: the colour is kept"
        );

        // Another project's character is not this storyboard's to change; a bad colour is named.
        send_op(
            &mut a,
            "c-3",
            json!({"kind": "character.update", "id": foreign, "name": "Stolen"}),
        )
        .await;
        let (rej, _) = until(&mut a, "reject").await;
        assert_eq!(rej["code"], "target_deleted", "{b}: {rej}");
        let kept = ann.get(&format!("/api/v1/characters/{foreign}")).await;
        assert_eq!(kept.body["name"], "Hero", "{b}");
        send_op(
            &mut a,
            "c-4",
            json!({"kind": "character.create", "name": "X", "color": "red"}),
        )
        .await;
        let (rej, _) = until(&mut a, "reject").await;
        assert_eq!(rej["code"], "invalid", "{b}");
        assert!(
            rej["reason"].as_str().unwrap().starts_with("color: "),
            "{b}: the field is named: {rej}"
        );
        // Any operation's errors name the field, nested ones with their path.
        for (op, field) in [
            (
                json!({"kind": "panel.update", "id": panel, "camera": {"position": [0, 1, "x"], "orientation": [0, 0, 0, 1], "fov_y_deg": 40}}),
                "camera.position[2]: ",
            ),
            (
                json!({"kind": "panel.update", "id": panel, "duration_frames": 0}),
                "duration_frames: ",
            ),
            (json!({"kind": "panel.explode"}), "kind: "),
            // A clip's variation model must be one of the project's, as over REST.
            (
                json!({"kind": "clip.create", "panel_id": panel, "character_id": hero, "start_frame": 0, "end_frame": 12, "motion_ref": "variation:nope"}),
                "motion_ref: ",
            ),
            (json!({"dialogue": "no kind"}), "kind: "),
        ] {
            send_op(&mut a, "c-5", op).await;
            let (rej, _) = until(&mut a, "reject").await;
            assert!(
                rej["reason"].as_str().unwrap().starts_with(field),
                "{b}: {field} {rej}"
            );
        }
    }
}

/// Presence is kept per connection: a tab's old connection closing after its new one arrived (the
/// same client id) does not take the tab off the storyboard.
#[tokio::test]
async fn presence_survives_an_old_connection_of_the_same_client_closing() {
    for app in spawn_apps().await {
        let b = app.backend;
        let ann = Client::register(&app, "ann@example.com", "Ann").await;
        let (_pid, _cid, sid, panel) = board(&ann).await;
        let presence = json!({"type": "presence", "panel_id": panel}).to_string();
        let mut old = connect_as(&app, &ann, &sid, None, "tab-1").await;
        until(&mut old, "snapshot").await;
        old.send(Message::Text(presence.clone().into()))
            .await
            .unwrap();
        until(&mut old, "presence").await;
        let mut new = connect_as(&app, &ann, &sid, None, "tab-1").await;
        until(&mut new, "snapshot").await;
        new.send(Message::Text(presence.into())).await.unwrap();
        until(&mut new, "presence").await;
        old.close(None).await.unwrap();
        // The broadcast that follows the old connection's leaving still has the tab, on the panel.
        let after = loop {
            let (p, _) = until(&mut new, "presence").await;
            if p["members"].as_array().unwrap().len() == 1 {
                break p;
            }
        };
        assert_eq!(after["members"][0]["client_id"], "tab-1", "{b}: {after}");
        assert_eq!(after["members"][0]["panel_id"], panel.as_str(), "{b}");
    }
}

/// Operations sent at the same instant by many clients are committed together (group commit);
/// one among them that cannot apply (its panel was deleted) is rejected alone, and every other
/// one is acknowledged, once, with its own revision, and kept.
#[tokio::test]
async fn a_failing_operation_among_simultaneous_ones_rejects_only_itself() {
    const CLIENTS: usize = 8;
    const OPS: usize = 6;
    for app in spawn_apps().await {
        let b = app.backend;
        let owner = Client::register(&app, "owner@example.com", "Owner").await;
        let (_, _, sid, first) = board(&owner).await;
        let mut panels = vec![first];
        for _ in 0..CLIENTS {
            panels.push(
                owner
                    .post(&format!("/api/v1/storyboards/{sid}/panels"), json!({}))
                    .await
                    .field("id"),
            );
        }
        let gone = panels.pop().unwrap();
        expect(
            &owner.delete(&format!("/api/v1/panels/{gone}")).await,
            204,
            b,
        );
        let mut sockets = Vec::new();
        for _ in 0..CLIENTS {
            let mut ws = connect(&app, &owner, &sid, None).await;
            until(&mut ws, "snapshot").await;
            sockets.push(ws);
        }
        // Every client sends all its operations at once; the odd-numbered ones of client 0 edit
        // the deleted panel.
        let barrier = std::sync::Arc::new(tokio::sync::Barrier::new(CLIENTS));
        let mut tasks = Vec::new();
        for (i, mut ws) in sockets.into_iter().enumerate() {
            let (mine, gone, barrier) = (panels[i].clone(), gone.clone(), barrier.clone());
            tasks.push(tokio::spawn(async move {
                barrier.wait().await;
                for k in 0..OPS {
                    let id = if i == 0 && k % 2 == 1 { &gone } else { &mine };
                    send_op(
                        &mut ws,
                        &format!("{i}-{k}"),
                        json!({"kind": "panel.update", "id": id, "dialogue": format!("d{i}-{k}")}),
                    )
                    .await;
                }
                let mut answers = BTreeMap::new();
                while answers.len() < OPS {
                    let m = next(&mut ws).await;
                    if m["type"] == "ack" || m["type"] == "reject" {
                        answers.insert(m["op_id"].as_str().unwrap().to_string(), m);
                    }
                }
                answers
            }));
        }
        let mut revisions = Vec::new();
        for (i, t) in tasks.into_iter().enumerate() {
            let answers = t.await.unwrap();
            for k in 0..OPS {
                let a = &answers[&format!("{i}-{k}")];
                if i == 0 && k % 2 == 1 {
                    assert_eq!(a["type"], "reject", "{b}: {a}");
                    assert_eq!(a["code"], "target_deleted", "{b}: {a}");
                } else {
                    assert_eq!(a["type"], "ack", "{b}: {a}");
                    revisions.push(a["revision"].as_i64().unwrap());
                }
            }
        }
        let applied = revisions.len();
        revisions.sort();
        revisions.dedup();
        assert_eq!(
            revisions.len(),
            applied,
            "{b}: every operation its own revision"
        );
        for (i, panel) in panels.iter().enumerate() {
            let p = owner.get(&format!("/api/v1/panels/{panel}")).await;
            let last = if i == 0 { OPS - 2 } else { OPS - 1 };
            assert_eq!(p.body["dialogue"], format!("d{i}-{last}"), "{b}: panel {i}");
        }
        // Each acknowledged operation is logged once, and nothing else was.
        let logged = app
            .store
            .ops_after(&sid, revisions[0] - 1, 1000)
            .await
            .unwrap();
        assert_eq!(logged.len(), applied, "{b}");
    }
}

/// Updates of the same panels sent at the same instant by many clients, each setting one of
/// several properties, end as if applied one by one in the order of their revisions: each
/// property holds the value of the last operation (by revision) that set it. Every operation is
/// acknowledged once at its own revision and logged once, and another client receives a change
/// for every revision, in order, the last of each panel showing its final row.
#[tokio::test]
async fn simultaneous_updates_of_the_same_panels_end_as_applied_in_revision_order() {
    const CLIENTS: usize = 6;
    const OPS: usize = 8;
    for app in spawn_apps().await {
        let b = app.backend;
        let owner = Client::register(&app, "owner@example.com", "Owner").await;
        let (_, _, sid, first) = board(&owner).await;
        let second: String = owner
            .post(&format!("/api/v1/storyboards/{sid}/panels"), json!({}))
            .await
            .field("id");
        let panels = [first, second];
        let mut observer = connect(&app, &owner, &sid, None).await;
        let (snapshot, _) = until(&mut observer, "snapshot").await;
        let start = snapshot["revision"].as_i64().unwrap();
        let mut sockets = Vec::new();
        for _ in 0..CLIENTS {
            let mut ws = connect(&app, &owner, &sid, None).await;
            until(&mut ws, "snapshot").await;
            sockets.push(ws);
        }
        // Operation (i, k): panel k % 2; property by (i + k) % 3; value names the operation.
        let op_of = |i: usize, k: usize| {
            let prop = ["dialogue", "action", "notes"][(i + k) % 3];
            let mut op = json!({"kind": "panel.update", "id": panels[k % 2]});
            op[prop] = json!(format!("{i}-{k}"));
            (k % 2, prop, op)
        };
        let barrier = std::sync::Arc::new(tokio::sync::Barrier::new(CLIENTS));
        let mut tasks = Vec::new();
        for (i, mut ws) in sockets.into_iter().enumerate() {
            let barrier = barrier.clone();
            let ops: Vec<Value> = (0..OPS).map(|k| op_of(i, k).2).collect();
            tasks.push(tokio::spawn(async move {
                barrier.wait().await;
                for (k, op) in ops.into_iter().enumerate() {
                    send_op(&mut ws, &format!("{i}-{k}"), op).await;
                }
                let mut acks = BTreeMap::new();
                while acks.len() < OPS {
                    let m = next(&mut ws).await;
                    if m["type"] == "reject" {
                        panic!("rejected: {m}");
                    }
                    if m["type"] == "ack" {
                        acks.insert(
                            m["op_id"].as_str().unwrap().to_string(),
                            m["revision"].as_i64().unwrap(),
                        );
                    }
                }
                acks
            }));
        }
        // (revision, panel, property, value) of every operation.
        let mut applied = Vec::new();
        for (i, t) in tasks.into_iter().enumerate() {
            let acks = t.await.unwrap();
            for k in 0..OPS {
                let (panel, prop, _) = op_of(i, k);
                applied.push((acks[&format!("{i}-{k}")], panel, prop, format!("{i}-{k}")));
            }
        }
        applied.sort();
        let revisions: Vec<i64> = applied.iter().map(|a| a.0).collect();
        let want: Vec<i64> = (start + 1..=start + (CLIENTS * OPS) as i64).collect();
        assert_eq!(revisions, want, "{b}: one revision each, none skipped");
        for (n, panel) in panels.iter().enumerate() {
            let row = owner.get(&format!("/api/v1/panels/{panel}")).await.body;
            for prop in ["dialogue", "action", "notes"] {
                let last = applied.iter().rev().find(|a| a.1 == n && a.2 == prop);
                let expected = last.map_or("".to_string(), |a| a.3.clone());
                assert_eq!(row[prop], expected, "{b}: panel {n} {prop}");
            }
        }
        // The observer gets every revision in order; each panel's last change is its final row.
        let mut last_seen: BTreeMap<String, Value> = BTreeMap::new();
        let mut seen = start;
        while seen < *want.last().unwrap() {
            let m = next(&mut observer).await;
            if m["type"] != "change" {
                continue;
            }
            let r = m["revision"].as_i64().unwrap();
            assert_eq!(r, seen + 1, "{b}: pushed in order");
            seen = r;
            last_seen.insert(
                m["data"]["id"].as_str().unwrap().to_string(),
                m["data"].clone(),
            );
        }
        for panel in &panels {
            let row = owner.get(&format!("/api/v1/panels/{panel}")).await.body;
            for prop in ["dialogue", "action", "notes"] {
                assert_eq!(last_seen[panel][prop], row[prop], "{b}: pushed {prop}");
            }
        }
        let logged = app.store.ops_after(&sid, start, 1000).await.unwrap();
        assert_eq!(logged.len(), CLIENTS * OPS, "{b}: logged once each");
    }
}
