//! Storms on one storyboard's live channel, asserting convergence (never timing):
//! - 20 clients × 200 random operations at once (panel create/move/update/delete, status, stroke
//!   add/remove, clip create/update/delete) against an in-process server on SQLite: afterwards
//!   every client's mirror equals the server's state and a fresh load, changes arrived in revision
//!   order without gaps, and stroke adds and removes commuted (no removed id is on a figure, every
//!   other acknowledged add is);
//! - the same with the clients split across two `ekonte serve` processes on one PostgreSQL
//!   database (pushes between them by LISTEN/NOTIFY and the shared log); and there a member
//!   lowered to viewer through one server has the next edit on the other rejected;
//! - the real binary killed with SIGKILL mid-storm and restarted: every acknowledged operation is
//!   there at its acknowledged revision, clients that reconnect with `since` and their `client_id`
//!   and re-send what had no answer lose nothing, and nothing is applied twice.

mod live_support;

use ekonte_server::{AppState, ServeSettings};
use ekonte_store::Store;
use live_support::*;
use std::collections::{HashMap, HashSet};
use std::time::Duration;

/// Starts `ekonte serve` (no job workers) on an ephemeral port; returns it and its base URL.
fn start_server(db: &str) -> (Proc, String) {
    start_serve(db, &["--workers", "0"], &[]).expect("ekonte serve")
}

/// Starts the router in this process on an ephemeral port.
async fn start_in_process(url: &str) -> (Store, String, tokio::sync::oneshot::Sender<()>) {
    let store = Store::connect(url).await.expect("connect");
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let addr = listener.local_addr().expect("addr");
    let state = AppState::new(store.clone(), ServeSettings::for_database(url));
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(async move {
        let _ = ekonte_server::serve(listener, state, async move {
            let _ = rx.await;
        })
        .await;
    });
    (store, format!("http://{addr}"), tx)
}

const STORM: StormPlan = StormPlan {
    ops: 200,
    window: 4,
    pace: Duration::from_millis(25),
    checkable: false,
};

/// Runs `clients` storm clients split across `bases`, then checks convergence.
async fn storm(what: &str, store: &Store, bases: &[String], clients: usize) {
    let owner = Session::register(&bases[0], "storm@example.com").await;
    let board = setup_board(&bases[0], &owner, 5).await;
    let sid = board.storyboard.clone();
    let mut tasks = Vec::new();
    for i in 0..clients {
        let base = bases[i % bases.len()].clone();
        let cookie = owner.cookie.clone();
        let board = board.clone();
        tasks.push(tokio::spawn(async move {
            let mut c = StormClient::new(i, board, STORM, 42);
            let mut ws = connect(
                &base,
                &cookie,
                &c.board.storyboard,
                None,
                Some(&c.client_id),
            )
            .await
            .expect("connect");
            c.start(&mut ws).await.expect("hello");
            c.run(&mut ws, None).await.expect("the storm runs");
            (c, ws)
        }));
    }
    let mut done = Vec::new();
    for t in tasks {
        done.push(t.await.expect("client task"));
    }
    let last = store.storyboard(&sid).await.expect("storyboard").revision;
    let mut truth = Mirror::default();
    truth.apply(
        &ekonte_server::live::snapshot(store, &sid)
            .await
            .expect("snapshot"),
    );
    assert_eq!(truth.revision, last, "{what}: no writes after the storm");
    let mut acked = 0;
    let mut codes: HashMap<String, usize> = HashMap::new();
    let mut added: HashMap<String, HashSet<String>> = HashMap::new();
    let mut removed: HashMap<String, HashSet<String>> = HashMap::new();
    for (c, ws) in done.iter_mut() {
        c.drain_to(ws, last).await.expect("drain");
        assert_eq!(
            c.acked.len() + c.rejected.len(),
            STORM.ops,
            "{what}: client {} got an answer for every operation",
            c.index
        );
        assert!(
            !c.rejected.values().any(|code| code == "rate_limited"),
            "{what}: the paced clients stay under the rate limit"
        );
        assert_eq!(
            c.out_of_order, 0,
            "{what}: client {} saw changes out of order or with gaps",
            c.index
        );
        assert!(
            c.mirror.content() == truth.content(),
            "{what}: client {} differs from the server:\n{}",
            c.index,
            diff(&c.mirror, &truth)
        );
        acked += c.acked.len();
        for (id, code) in &c.rejected {
            let kind = c.ops[id]["kind"].as_str().unwrap_or_default();
            *codes.entry(format!("{kind} {code}")).or_default() += 1;
        }
        for (id, op) in &c.ops {
            if !c.acked.contains_key(id) {
                continue;
            }
            let key = format!(
                "{}/{}",
                op["panel_id"].as_str().unwrap_or_default(),
                op["character_id"].as_str().unwrap_or_default()
            );
            match op["kind"].as_str() {
                Some("figure.stroke_add") => {
                    let sid = op["stroke"]["id"].as_str().unwrap_or_default().to_string();
                    added.entry(key).or_default().insert(sid);
                }
                Some("figure.stroke_remove") => {
                    let sid = op["stroke_id"].as_str().unwrap_or_default().to_string();
                    removed.entry(key).or_default().insert(sid);
                }
                _ => {}
            }
        }
    }
    eprintln!(
        "{what}: {acked} acknowledged; rejects {codes:?}; {} panels, {} figures, {} clips",
        truth.panels.len(),
        truth.figures.len(),
        truth.clips.len()
    );
    assert!(
        acked > clients * STORM.ops / 2,
        "{what}: most operations were applied ({acked}; rejects: {codes:?})"
    );
    for base in bases {
        let fresh = fresh_load(base, &owner.cookie, &sid)
            .await
            .expect("fresh load");
        assert!(
            fresh.content() == truth.content(),
            "{what}: a fresh load from {base} differs:\n{}",
            diff(&fresh, &truth)
        );
    }
    // Stroke adds and removes commuted: the strokes of every figure are the acknowledged adds
    // minus the ids ever removed (of those whose panel survived).
    let mut strokes = 0;
    let mut tombstoned = 0;
    for (key, ids) in &added {
        let have: HashSet<String> = truth.stroke_ids(key).into_iter().collect();
        let gone = removed.get(key).cloned().unwrap_or_default();
        let panel = key.split('/').next().unwrap_or_default();
        if !truth.panels.contains_key(panel) {
            assert!(have.is_empty(), "{what}: a deleted panel's figure is gone");
            continue;
        }
        let want: HashSet<String> = ids.difference(&gone).cloned().collect();
        assert_eq!(have, want, "{what}: strokes of figure {key}");
        strokes += have.len();
        tombstoned += ids.intersection(&gone).count();
    }
    assert!(
        strokes > 0 && tombstoned > 0,
        "{what}: the storm added and removed strokes"
    );
    assert!(
        truth.clips.len() + truth.panels.len() > 5,
        "{what}: the storm made things"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn twenty_clients_converge_on_sqlite() {
    let db = ekonte_store::testing::fresh_sqlite();
    let (store, base, _stop) = start_in_process(&db.url).await;
    storm("sqlite, in process", &store, &[base], 20).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn twenty_clients_converge_across_two_servers_on_postgres() {
    let mut ran = false;
    for db in ekonte_store::testing::fresh_databases().await {
        if db.backend != "postgres" {
            continue;
        }
        let store = Store::connect(&db.url).await.expect("connect");
        let (_one, base1) = start_server(&db.url);
        let (_two, base2) = start_server(&db.url);
        storm("postgres, two processes", &store, &[base1, base2], 20).await;
        ran = true;
    }
    if !ran {
        eprintln!("skipped: set EKONTE_TEST_POSTGRES_URL to run the two-server storm");
    }
}

/// The next answer to an operation (`ack` or `reject`), skipping pushes.
async fn answer(ws: &mut Ws) -> serde_json::Value {
    loop {
        let m = next_json(ws, Duration::from_secs(10))
            .await
            .expect("an answer");
        if m["type"] == "ack" || m["type"] == "reject" {
            return m;
        }
    }
}

/// On PostgreSQL a role lowered through one server reaches the other by its `NOTIFY`: a member
/// whose edit the other server has just accepted (a check it is told to trust for 60 s) has the
/// next one rejected.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_role_lowered_on_one_server_stops_edits_on_the_other() {
    let mut ran = false;
    for db in ekonte_store::testing::fresh_databases().await {
        if db.backend != "postgres" {
            continue;
        }
        let (_one, base1) = start_server(&db.url);
        // Only the notice can end the trust in Bob's check within the test.
        let (_two, base2) = start_serve(
            &db.url,
            &["--workers", "0"],
            &[("EKONTE_LIVE_WRITE_CHECK_MS", "60000")],
        )
        .expect("ekonte serve");
        let owner = Session::register(&base1, "owner@example.com").await;
        let bob = Session::register(&base1, "bob@example.com").await;
        let board = setup_board(&base1, &owner, 1).await;
        let members = format!("{base1}/api/v1/projects/{}/members", board.project);
        let member = owner
            .post(
                &members,
                serde_json::json!({"email": "bob@example.com", "role": "editor"}),
            )
            .await;
        let bid = member["user_id"].as_str().expect("user id").to_string();
        let mut ws = connect(&base2, &bob.cookie, &board.storyboard, None, None)
            .await
            .expect("connect");
        let op = |id: &str| {
            let m = serde_json::json!({"type": "op", "op_id": id, "op": {"kind": "panel.create"}});
            tokio_tungstenite::tungstenite::Message::Text(m.to_string().into())
        };
        use futures::SinkExt;
        ws.send(op("b-1")).await.expect("send");
        let ack = answer(&mut ws).await;
        assert_eq!(
            (ack["type"].as_str(), ack["op_id"].as_str()),
            (Some("ack"), Some("b-1")),
            "{ack}"
        );
        owner
            .patch(
                &format!("{members}/{bid}"),
                serde_json::json!({"role": "viewer"}),
            )
            .await;
        // The notice travels through PostgreSQL to the other server; give it a moment (well
        // inside the 60 s the check is trusted without it, and long enough on a busy machine).
        tokio::time::sleep(Duration::from_secs(2)).await;
        ws.send(op("b-2")).await.expect("send");
        let rej = answer(&mut ws).await;
        assert_eq!(
            (
                rej["type"].as_str(),
                rej["op_id"].as_str(),
                rej["code"].as_str()
            ),
            (Some("reject"), Some("b-2"), Some("forbidden")),
            "{rej}"
        );
        ran = true;
    }
    if !ran {
        eprintln!("skipped: set EKONTE_TEST_POSTGRES_URL to run the two-server role test");
    }
}

/// Kill -9 mid-storm, restart, resume: every acknowledged operation is there at its revision,
/// every operation is applied exactly once.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_server_killed_mid_storm_loses_nothing_and_applies_nothing_twice() {
    const CLIENTS: usize = 10;
    let plan = StormPlan {
        ops: 80,
        window: 4,
        pace: Duration::from_millis(10),
        checkable: true,
    };
    for db in ekonte_store::testing::fresh_databases().await {
        let b = db.backend;
        let store = Store::connect(&db.url).await.expect("connect");
        let (mut server, base) = start_server(&db.url);
        let owner = Session::register(&base, "kill@example.com").await;
        let board = setup_board(&base, &owner, 3).await;
        let sid = board.storyboard.clone();
        let mut tasks = Vec::new();
        for i in 0..CLIENTS {
            let (base, cookie, board) = (base.clone(), owner.cookie.clone(), board.clone());
            tasks.push(tokio::spawn(async move {
                let mut c = StormClient::new(i, board, plan, 7);
                let mut ws = connect(
                    &base,
                    &cookie,
                    &c.board.storyboard,
                    None,
                    Some(&c.client_id),
                )
                .await
                .expect("connect");
                c.start(&mut ws).await.expect("hello");
                let ended = c.run(&mut ws, None).await;
                (c, ended)
            }));
        }
        // Kill the server once a third of the storm is committed.
        let target = (CLIENTS * plan.ops / 3) as i64;
        loop {
            let rev = store.storyboard(&sid).await.expect("storyboard").revision;
            if rev >= target {
                break;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        server.0.kill().expect("SIGKILL");
        server.0.wait().expect("wait");
        let mut clients = Vec::new();
        let mut interrupted = 0;
        for t in tasks {
            let (c, ended) = t.await.expect("client task");
            if ended.is_err() {
                interrupted += 1;
            }
            clients.push(c);
        }
        assert!(interrupted > 0, "{b}: the kill came mid-storm");
        // Every acknowledgement is durable: logged at the revision it named.
        let logged: HashMap<(String, String), i64> = store
            .ops_after(&sid, 0, 1_000_000)
            .await
            .expect("log")
            .into_iter()
            .filter_map(|o| Some(((o.client_id?, o.op_id?), o.revision)))
            .collect();
        for c in &clients {
            for (op, rev) in &c.acked {
                assert_eq!(
                    logged.get(&(c.client_id.clone(), op.clone())),
                    Some(rev),
                    "{b}: acknowledged {op} is in the log at its revision"
                );
            }
        }
        let acked_before: usize = clients.iter().map(|c| c.acked.len()).sum();
        let unanswered: usize = clients.iter().map(|c| c.pending.len()).sum();

        // Restart; every client resumes from its revision with its id and re-sends.
        let (_server, base) = start_server(&db.url);
        let mut tasks = Vec::new();
        for mut c in clients {
            let (base, cookie) = (base.clone(), owner.cookie.clone());
            tasks.push(tokio::spawn(async move {
                let since = c.mirror.revision;
                let mut ws = connect(
                    &base,
                    &cookie,
                    &c.board.storyboard,
                    Some(since),
                    Some(&c.client_id),
                )
                .await
                .expect("reconnect");
                c.start(&mut ws).await.expect("hello");
                c.resend(&mut ws).await.expect("re-send");
                c.run(&mut ws, None).await.expect("the storm finishes");
                (c, ws)
            }));
        }
        let mut done = Vec::new();
        for t in tasks {
            done.push(t.await.expect("client task"));
        }
        let last = store.storyboard(&sid).await.expect("storyboard").revision;
        let log = store.ops_after(&sid, 0, 1_000_000).await.expect("log");
        let mut per_op: HashMap<(String, String), usize> = HashMap::new();
        for o in &log {
            if let (Some(c), Some(op)) = (&o.client_id, &o.op_id) {
                *per_op.entry((c.clone(), op.clone())).or_default() += 1;
            }
        }
        let mut truth = Mirror::default();
        truth.apply(
            &ekonte_server::live::snapshot(&store, &sid)
                .await
                .expect("snapshot"),
        );
        let figure = format!("{}/{}", board.panels[0], board.characters[0]);
        let strokes = truth.stroke_ids(&figure);
        let mut total = 0;
        for (c, ws) in done.iter_mut() {
            c.drain_to(ws, last).await.expect("drain");
            assert!(
                c.rejected.is_empty(),
                "{b}: client {} had rejects {:?}",
                c.index,
                c.rejected
            );
            assert_eq!(c.acked.len(), plan.ops, "{b}: every operation acknowledged");
            assert!(
                c.mirror.content() == truth.content(),
                "{b}: client {} resumed to the server's state:\n{}",
                c.index,
                diff(&c.mirror, &truth)
            );
            for (id, op) in &c.ops {
                total += 1;
                assert_eq!(
                    per_op.get(&(c.client_id.clone(), id.clone())),
                    Some(&1),
                    "{b}: {id} logged exactly once"
                );
                assert_eq!(
                    logged_rev(&log, &c.client_id, id),
                    c.acked.get(id).copied(),
                    "{b}: {id} acknowledged at its logged revision"
                );
                match op["kind"].as_str() {
                    Some("panel.create") => {
                        let text = op["dialogue"].as_str().unwrap_or_default();
                        let n = truth
                            .panels
                            .values()
                            .filter(|p| p["dialogue"] == text)
                            .count();
                        assert_eq!(n, 1, "{b}: panel {text} created exactly once");
                    }
                    Some("figure.stroke_add") => {
                        let sid = op["stroke"]["id"].as_str().unwrap_or_default();
                        let n = strokes.iter().filter(|s| *s == sid).count();
                        assert_eq!(n, 1, "{b}: stroke {sid} added exactly once");
                    }
                    _ => {}
                }
            }
        }
        assert_eq!(total, CLIENTS * plan.ops);
        let from_clients: usize = per_op.len();
        assert_eq!(
            from_clients, total,
            "{b}: the log holds each operation once"
        );
        eprintln!(
            "{b}: {acked_before} acknowledged before the kill, {unanswered} unanswered and re-sent"
        );
        let fresh = fresh_load(&base, &owner.cookie, &sid).await.expect("fresh");
        assert!(fresh.content() == truth.content(), "{b}: a fresh load");
    }
}

fn logged_rev(log: &[ekonte_store::oplog::LoggedOp], client: &str, op: &str) -> Option<i64> {
    log.iter()
        .find(|o| o.client_id.as_deref() == Some(client) && o.op_id.as_deref() == Some(op))
        .map(|o| o.revision)
}
