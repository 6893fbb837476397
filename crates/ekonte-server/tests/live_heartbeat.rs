//! The live channel's heartbeat: a connection that answers neither messages nor pings for the
//! allowed silence is closed and leaves the storyboard's presence; one that answers stays. (Its own
//! test binary: the silence is shortened for the whole process, through its environment.)

#[path = "api/common/mod.rs"]
mod common;

use common::ws::{connect_as, next_where, until};
use common::{board, spawn_apps, Client, TestApp};
use futures::{SinkExt, StreamExt};
use serde_json::json;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

#[tokio::test]
async fn a_silent_client_is_dropped_and_leaves_presence() {
    std::env::set_var("EKONTE_LIVE_SILENCE_SECS", "3");
    // The backends side by side: the test is mostly waiting out the silence.
    let apps = spawn_apps().await;
    futures::future::join_all(apps.iter().map(silent_client_on)).await;
}

async fn silent_client_on(app: &TestApp) {
    let b = app.backend;
    let ann = Client::register(app, "ann@example.com", "Ann").await;
    let (_pid, _cid, sid, panel) = board(&ann).await;
    let presence = json!({"type": "presence", "panel_id": panel}).to_string();
    let mut gone = connect_as(app, &ann, &sid, None, "gone").await;
    let mut here = connect_as(app, &ann, &sid, None, "here").await;
    until(&mut gone, "snapshot").await;
    until(&mut here, "snapshot").await;
    gone.send(Message::Text(presence.clone().into()))
        .await
        .unwrap();
    here.send(Message::Text(presence.into())).await.unwrap();
    // Both are on the storyboard (the two presence messages may be handled in either order).
    next_where(&mut here, |m| {
        m["type"] == "presence" && m["members"].as_array().is_some_and(|ms| ms.len() == 2)
    })
    .await;
    // `gone` is never read again, so it never answers a ping; `here` is read (and answers).
    let start = Instant::now();
    let left = next_where(&mut here, |m| {
        m["type"] == "presence"
            && m["members"]
                .as_array()
                .is_some_and(|ms| ms.iter().all(|x| x["client_id"] != "gone"))
            && m["members"].as_array().is_some_and(|ms| !ms.is_empty())
    })
    .await;
    let waited = start.elapsed();
    assert_eq!(left["members"][0]["client_id"], "here", "{b}: {left}");
    assert!(
        waited >= Duration::from_secs(2),
        "{b}: dropped only after its silence ({waited:?})"
    );
    // The one that answers (reading is what answers pings here) is still connected well
    // past the silence.
    let until_then = Instant::now() + Duration::from_secs(4);
    while Instant::now() < until_then {
        let _ = tokio::time::timeout_at(until_then.into(), here.next()).await;
    }
    here.send(Message::Text(json!({"type": "ping"}).to_string().into()))
        .await
        .unwrap();
    let (pong, _) = until(&mut here, "pong").await;
    assert_eq!(pong["type"], "pong", "{b}");
}
