//! Websocket helpers for the live tests: connect (as a chosen client id), read the next
//! message, read until one of a kind, send an operation.

use super::{Auth, Client, TestApp};
use futures::{SinkExt, StreamExt};
use serde_json::{json, Value};
use std::time::Duration;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

pub type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

pub async fn connect(app: &TestApp, c: &Client, sb: &str, since: Option<i64>) -> Ws {
    open(app, c, sb, since, None).await
}

/// Opens the storyboard's live socket with the caller's session, from `since`, as `client`.
async fn open(app: &TestApp, c: &Client, sb: &str, since: Option<i64>, client: Option<&str>) -> Ws {
    let mut query = Vec::new();
    if let Some(s) = since {
        query.push(format!("since={s}"));
    }
    if let Some(id) = client {
        query.push(format!("client_id={id}"));
    }
    let q = if query.is_empty() {
        String::new()
    } else {
        format!("?{}", query.join("&"))
    };
    let url = format!(
        "{}/api/v1/storyboards/{sb}/live{q}",
        app.base.replace("http://", "ws://")
    );
    let mut req = url.into_client_request().unwrap();
    if let Auth::Session { cookie, .. } = &c.auth {
        req.headers_mut().insert("cookie", cookie.parse().unwrap());
    }
    tokio_tungstenite::connect_async(req)
        .await
        .expect("websocket connects")
        .0
}

pub async fn next(ws: &mut Ws) -> Value {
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

/// The next message `is` accepts (the ones before it are dropped).
pub async fn next_where(ws: &mut Ws, is: impl Fn(&Value) -> bool) -> Value {
    loop {
        let m = next(ws).await;
        if is(&m) {
            return m;
        }
    }
}

/// Reads until a message of `kind` arrives (others are returned too, in order).
pub async fn until(ws: &mut Ws, kind: &str) -> (Value, Vec<Value>) {
    let mut before = Vec::new();
    loop {
        let m = next(ws).await;
        if m["type"] == kind {
            return (m, before);
        }
        before.push(m);
    }
}

/// Reads until the `ack` of `op_id` and the change it made (at the ack's revision) have both
/// arrived: they come on one socket from two tasks, in either order.
pub async fn ack_and_change(ws: &mut Ws, op_id: &str) -> (Value, Value) {
    let (mut ack, mut change) = (None::<Value>, Vec::new());
    loop {
        let m = next(ws).await;
        if m["type"] == "ack" && m["op_id"] == op_id {
            ack = Some(m);
        } else if m["type"] == "change" {
            change.push(m);
        }
        if let Some(a) = &ack {
            if let Some(c) = change.iter().find(|c| c["revision"] == a["revision"]) {
                return (a.clone(), c.clone());
            }
        }
    }
}

pub async fn send_op(ws: &mut Ws, op_id: &str, op: Value) {
    ws.send(Message::Text(
        json!({"type": "op", "op_id": op_id, "op": op})
            .to_string()
            .into(),
    ))
    .await
    .unwrap();
}

/// Connects with a client-chosen id (kept across reconnections).
pub async fn connect_as(
    app: &TestApp,
    c: &Client,
    sb: &str,
    since: Option<i64>,
    client: &str,
) -> Ws {
    open(app, c, sb, since, Some(client)).await
}
