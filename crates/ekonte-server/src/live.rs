//! Live storyboards: one websocket per open storyboard (`/api/v1/storyboards/{id}/live`).
//!
//! A client's edits arrive as operations with ids it chose; each is validated, applied through
//! the storage API (which orders it with the storyboard's next revision and logs it in the same
//! transaction) and answered `ack` with that revision, or `reject` with the reason. Operations
//! queued on a storyboard at once are committed together, one transaction and one flush to disk
//! for the batch (group commit: `settle`, `commit_batch`). Pushes come
//! from the operation log, not from the request that made a change: one task per open storyboard
//! in each process tails the log and sends every change — the changed row as it is now — to all of
//! that storyboard's clients. So REST writes, other processes' writes and websocket writes reach
//! everyone the same way, in revision order. A client that reconnects with `?since=R` receives
//! every change after R, or a snapshot when the log cannot serve it. The protocol is documented in
//! `docs/realtime.md`.

use crate::auth::{Caller, Need};
use crate::error::{ApiError, ApiResult, ErrorBody};
use crate::extract::{parse_json, ApiQuery};
use crate::AppState;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, State};
use axum::response::{IntoResponse, Response};
use ekonte_store::boards::{ClipFields, Owned, PanelFields, PanelUpdate, Placement};
use ekonte_store::domain::{
    Amount, Camera, Color, DurationFrames, Frame, LongText, Name, Proportions, Speed, Title,
};
use ekonte_store::oplog::{Event, LoggedOp, Notice, Origin};
use ekonte_store::{Store, StoreError};
use futures::SinkExt;
use serde::Deserialize;
use serde_json::{json, Value};
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{broadcast, Notify};

/// Clients one storyboard accepts in one process.
pub const MAX_CLIENTS: usize = 200;
/// Largest message a client may send.
pub const MAX_MESSAGE_BYTES: usize = 2 * 1024 * 1024;
/// Operations per second one client may send (a burst of twice that is allowed), unless
/// `EKONTE_LIVE_OPS_PER_SECOND` says otherwise (the live benchmark raises it to find the highest
/// sustained rate).
pub const OPS_PER_SECOND: f64 = 50.0;

fn ops_per_second() -> f64 {
    static RATE: std::sync::OnceLock<f64> = std::sync::OnceLock::new();
    *RATE.get_or_init(|| {
        std::env::var("EKONTE_LIVE_OPS_PER_SECOND")
            .ok()
            .and_then(|v| v.parse::<f64>().ok())
            .filter(|r| r.is_finite() && *r > 0.0)
            .unwrap_or(OPS_PER_SECOND)
    })
}
/// How often a storyboard's task looks at the log when nothing woke it (other processes' writes
/// and REST writes).
const POLL: Duration = Duration::from_millis(50);
/// How long a connection may stay silent (no message, no answer to the server's pings) before it
/// is closed: 45 s, or `EKONTE_LIVE_SILENCE_SECS`.
fn allowed_silence() -> Duration {
    let secs = std::env::var("EKONTE_LIVE_SILENCE_SECS")
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
        .filter(|s| *s >= 1)
        .unwrap_or(45);
    Duration::from_secs(secs)
}

/// How often a connection re-checks that its member still belongs to the project.
const RECHECK: Duration = Duration::from_secs(5);
/// Most pushes written to one client before its socket is flushed.
const MAX_FEED: usize = 64;
/// Most changes replayed to a reconnecting client before it gets a snapshot instead.
const MAX_REPLAY: i64 = 1000;

/// The open storyboards of this process.
#[derive(Default)]
pub struct Hub {
    rooms: Mutex<HashMap<String, Arc<Room>>>,
    /// Counts changes of members that take a right away (a role lowered, a member removed, a
    /// project deleted), here or, on PostgreSQL, in any process: each open connection checks
    /// its member's rights again when it moves.
    members: tokio::sync::watch::Sender<u64>,
    /// Whether the task listening for other processes' commits (PostgreSQL) was started.
    listening: std::sync::atomic::AtomicBool,
}

/// A message for every client of a room, serialised once.
struct Pushed {
    /// The revision of a `change` (none for other messages).
    revision: Option<i64>,
    /// Shared by every client's send (a reference count, not a copy per client).
    text: axum::extract::ws::Utf8Bytes,
}

impl Pushed {
    fn change(revision: i64, msg: &Value) -> Arc<Pushed> {
        Arc::new(Pushed {
            revision: Some(revision),
            text: msg.to_string().into(),
        })
    }

    fn other(msg: &Value) -> Arc<Pushed> {
        Arc::new(Pushed {
            revision: None,
            text: msg.to_string().into(),
        })
    }
}

struct Room {
    id: String,
    tx: broadcast::Sender<Arc<Pushed>>,
    wake: Notify,
    /// The last revision pushed.
    pushed: AtomicI64,
    clients: AtomicUsize,
    /// Where each connection is, by connection (not client id: a reconnecting tab's old
    /// connection may close after its new one arrived, and a client id is the client's to choose).
    presence: Mutex<HashMap<u64, Value>>,
    /// Operations waiting for the storyboard's next batch, oldest first (see [`Applier::answer`]).
    pending: Mutex<std::collections::VecDeque<Queued>>,
    /// Held by the connection committing a batch of this storyboard's operations: one at a time
    /// per process (the storyboard's revision is a single row, so batches serialise anyway).
    leader: Arc<tokio::sync::Mutex<()>>,
    /// The changes this process's operations made, by revision, as their storage calls returned
    /// them, once committed: the tail pushes these as they are, in order, without reading the
    /// log or the rows again.
    ready: Mutex<HashMap<i64, (LoggedOp, Value)>>,
    /// Whether the log may hold changes not in `ready` (another process's, a REST write's, an
    /// operation that returned no row): the tail then reads the log.
    unread: AtomicBool,
    /// Panels known to belong to this storyboard (a panel never moves to another one), so an
    /// operation's target is looked up once, not on every edit. A deleted panel may stay here: the
    /// storage call then finds it gone and the operation is rejected as `target_deleted`.
    panels: Mutex<std::collections::HashSet<String>>,
}

impl Hub {
    /// The room of a storyboard, starting its log tail if it is not open yet.
    fn join(
        self: &Arc<Self>,
        store: &Store,
        storyboard_id: &str,
        revision: i64,
    ) -> Option<Arc<Room>> {
        if !self.listening.swap(true, Ordering::SeqCst) {
            tokio::spawn(listen(Arc::downgrade(self), store.clone()));
        }
        let mut rooms = self.rooms.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(room) = rooms.get(storyboard_id) {
            if room.clients.load(Ordering::SeqCst) >= MAX_CLIENTS {
                return None;
            }
            room.clients.fetch_add(1, Ordering::SeqCst);
            return Some(room.clone());
        }
        let (tx, _) = broadcast::channel(4096);
        let room = Arc::new(Room {
            id: storyboard_id.to_string(),
            tx,
            wake: Notify::new(),
            pushed: AtomicI64::new(revision),
            clients: AtomicUsize::new(1),
            presence: Mutex::new(HashMap::new()),
            pending: Mutex::new(Default::default()),
            leader: Arc::new(tokio::sync::Mutex::new(())),
            ready: Mutex::new(HashMap::new()),
            unread: AtomicBool::new(true),
            panels: Mutex::new(Default::default()),
        });
        rooms.insert(storyboard_id.to_string(), room.clone());
        tokio::spawn(tail(self.clone(), store.clone(), room.clone()));
        Some(room)
    }

    fn leave(&self, room: &Room, connection: u64) {
        room.presence
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(&connection);
        room.clients.fetch_sub(1, Ordering::SeqCst);
        broadcast_presence(room);
    }

    /// Tells every open connection to check its member's rights again (see `Hub::members`).
    pub fn members_changed(&self) {
        self.members.send_modify(|n| *n += 1);
    }

    /// Wakes every open storyboard's task (after a write whose storyboard is not known here).
    pub fn wake_all(&self) {
        for room in self
            .rooms
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .values()
        {
            room.unread.store(true, Ordering::SeqCst);
            room.wake.notify_one();
        }
    }

    /// Wakes a storyboard's task after a local write, so its change goes out at once.
    pub fn changed(&self, storyboard_id: &str) {
        if let Some(room) = self
            .rooms
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(storyboard_id)
        {
            room.unread.store(true, Ordering::SeqCst);
            room.wake.notify_one();
        }
    }
}

/// Wakes a room whenever any process commits a change to its storyboard (PostgreSQL `LISTEN`);
/// reconnects after a lost connection. Returns at once on SQLite, where one process writes and
/// local writes wake their room themselves.
async fn listen(hub: std::sync::Weak<Hub>, store: Store) {
    loop {
        match store.op_listener().await {
            Ok(None) => return,
            Ok(Some(mut listener)) => {
                // Listening from now on: what was announced before it (the listener starts
                // with the first connection, and starts again after a failure) is looked at
                // again, as after a lost connection.
                let mut notice = Ok(Notice::Resumed);
                loop {
                    match notice {
                        Ok(notice) => match (hub.upgrade(), notice) {
                            (Some(hub), Notice::Change { storyboard_id, .. }) => {
                                hub.changed(&storyboard_id)
                            }
                            (Some(hub), Notice::Members { .. }) => hub.members_changed(),
                            (Some(hub), Notice::Resumed) => {
                                hub.members_changed();
                                hub.wake_all();
                            }
                            (None, _) => return,
                        },
                        Err(e) => {
                            tracing::warn!(error = %e, "listening for committed changes failed");
                            break;
                        }
                    }
                    notice = listener.recv().await;
                }
            }
            Err(e) => tracing::warn!(error = %e, "could not listen for committed changes"),
        }
        if hub.strong_count() == 0 {
            return;
        }
        tokio::time::sleep(Duration::from_secs(1)).await;
    }
}

/// Tails a storyboard's log and pushes each change, until its last client leaves.
async fn tail(hub: Arc<Hub>, store: Store, room: Arc<Room>) {
    // Job progress: the newest update time pushed, and the jobs already pushed at that time (the
    // stored times have millisecond resolution, so several updates can share one).
    let mut jobs_since = ekonte_store::now();
    let mut jobs_at_since: Vec<String> = Vec::new();
    let mut jobs_read = Instant::now();
    loop {
        let polled = tokio::select! {
            _ = room.wake.notified() => false,
            _ = tokio::time::sleep(POLL) => true,
        };
        let unread = room.unread.swap(false, Ordering::SeqCst) || polled;
        // This process's own committed changes, in revision order, go out as they are.
        loop {
            let next = room.pushed.load(Ordering::SeqCst) + 1;
            let ready = room
                .ready
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .remove(&next);
            let Some((op, data)) = ready else { break };
            let _ = room.tx.send(Pushed::change(next, &change_json(&op, data)));
            room.pushed.store(next, Ordering::SeqCst);
        }
        // A revision missing before the ready ones was committed elsewhere: read the log. (One
        // already pushed from the log, before its batch put it here, is dropped.)
        let gap = {
            let pushed = room.pushed.load(Ordering::SeqCst);
            let mut ready = room.ready.lock().unwrap_or_else(|e| e.into_inner());
            ready.retain(|rev, _| *rev > pushed);
            !ready.is_empty()
        };
        if unread || gap {
            let after = room.pushed.load(Ordering::SeqCst);
            match store.ops_after(&room.id, after, 500).await {
                Ok(ops) => {
                    for op in ops {
                        let ready = room
                            .ready
                            .lock()
                            .unwrap_or_else(|e| e.into_inner())
                            .remove(&op.revision);
                        let msg = match ready {
                            Some((mine, data)) if mine.event == op.event => change_json(&op, data),
                            _ => change_message(&store, &room.id, &op).await,
                        };
                        let _ = room.tx.send(Pushed::change(op.revision, &msg));
                        room.pushed.store(op.revision, Ordering::SeqCst);
                    }
                    let pushed = room.pushed.load(Ordering::SeqCst);
                    room.ready
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .retain(|rev, _| *rev > pushed);
                }
                Err(e) => {
                    tracing::warn!(error = %e, storyboard = %room.id, "reading the operation log failed")
                }
            }
        }
        // Job progress is read at the poll's pace, not on every change.
        if jobs_read.elapsed() >= POLL {
            jobs_read = Instant::now();
            push_jobs(&store, &room, &mut jobs_since, &mut jobs_at_since).await;
        }
        let mut rooms = hub.rooms.lock().unwrap_or_else(|e| e.into_inner());
        if room.clients.load(Ordering::SeqCst) == 0 {
            rooms.remove(&room.id);
            return;
        }
    }
}

/// Pushes the storyboard's jobs updated since the last look.
async fn push_jobs(
    store: &Store,
    room: &Room,
    jobs_since: &mut String,
    jobs_at_since: &mut Vec<String>,
) {
    match store.storyboard_jobs_since(&room.id, jobs_since).await {
        Ok(jobs) => {
            for job in jobs {
                let key = format!("{}@{}", job.id, job.updated_at);
                if job.updated_at == *jobs_since && jobs_at_since.contains(&key) {
                    continue;
                }
                if job.updated_at != *jobs_since {
                    *jobs_since = job.updated_at.clone();
                    jobs_at_since.clear();
                }
                jobs_at_since.push(key);
                let msg = json!({"type": "job", "job": {
                    "id": job.id, "kind": job.kind, "payload": job.payload, "state": job.state, "progress": job.progress,
                    "progress_message": job.progress_message, "error": job.error, "result": job.result,
                }});
                let _ = room.tx.send(Pushed::other(&msg));
            }
        }
        Err(e) => {
            tracing::warn!(error = %e, storyboard = %room.id, "reading job progress failed")
        }
    }
}

/// The push for one logged change: the event and the changed row as it is now (null if gone).
async fn change_message(store: &Store, storyboard_id: &str, op: &LoggedOp) -> Value {
    let e = &op.event;
    let data = if e.deleted {
        Value::Null
    } else {
        let found = match e.entity.as_str() {
            "storyboard" => store.storyboard(storyboard_id).await.map(|x| json!(x)),
            "panel" => store.panel(&e.id).await.map(|x| json!(x)),
            "figure" => match (&e.panel_id, &e.character_id) {
                (Some(p), Some(c)) => store.figure(p, c).await.map(|x| json!(x)),
                _ => Ok(Value::Null),
            },
            "clip" => store.clip(&e.id).await.map(|x| json!(x)),
            "message" => store.message(&e.id).await.map(|x| json!(x)),
            "character" => store.character(&e.id).await.map(|x| json!(x)),
            _ => Ok(Value::Null),
        };
        found.unwrap_or(Value::Null)
    };
    change_json(op, data)
}

fn change_json(op: &LoggedOp, data: Value) -> Value {
    json!({
        "type": "change",
        "revision": op.revision,
        "event": op.event,
        "data": data,
        "client_id": op.client_id,
        "op_id": op.op_id,
        "user_id": op.user_id,
    })
}

fn broadcast_presence(room: &Room) {
    let members: Vec<Value> = room
        .presence
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .values()
        .cloned()
        .collect();
    let _ = room.tx.send(Pushed::other(
        &json!({"type": "presence", "members": members}),
    ));
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct LiveQuery {
    /// The last revision this client saw: it receives every change after it (or a snapshot).
    since: Option<i64>,
    /// This client's id, chosen by the client (1–100 letters, digits, `-`, `_`, `.`, `:`) and kept
    /// across reconnections, so an operation re-sent after a reconnection is recognised (answered
    /// with its first `ack`, not applied twice). Default: a new id for each connection.
    client_id: Option<String>,
}

fn valid_client_id(id: &str) -> bool {
    !id.is_empty()
        && id.len() <= 100
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.' | ':'))
}

/// Open the storyboard's live channel (a websocket). See `docs/realtime.md` for the messages.
#[utoipa::path(get, path = "/storyboards/{storyboard_id}/live", tag = "storyboards", params(("storyboard_id" = String, Path), LiveQuery),
    responses((status = 101, description = "switching to the websocket protocol"), (status = 404, body = ErrorBody), (status = 426, body = ErrorBody)))]
pub async fn live(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<LiveQuery>,
    upgrade: Result<WebSocketUpgrade, axum::extract::ws::rejection::WebSocketUpgradeRejection>,
) -> ApiResult<Response> {
    let project = caller
        .access_to(&state, Owned::Storyboard(&id), Need::Read)
        .await?;
    if let Some(c) = &q.client_id {
        if !valid_client_id(c) {
            return Err(ApiError::invalid(
                "client_id",
                "1–100 letters, digits, '-', '_', '.' or ':'",
            ));
        }
    }
    let upgrade = upgrade.map_err(|_| ApiError::UpgradeRequired)?;
    let sb = state.store.storyboard(&id).await?;
    let room = state
        .hub
        .join(&state.store, &id, sb.revision)
        .ok_or_else(|| ApiError::TooManyRequests {
            message: format!("this storyboard already has {MAX_CLIENTS} clients connected"),
            retry_after_secs: 30,
        })?;
    Ok(upgrade
        .max_message_size(MAX_MESSAGE_BYTES)
        // Each read zeroes this much buffer first: keep it near the size of one operation.
        .read_buffer_size(16 * 1024)
        .on_upgrade(move |socket| {
            connection(state, caller, project, room, q.since, q.client_id, socket)
        })
        .into_response())
}

/// A token bucket for a client's operations.
struct Bucket {
    tokens: f64,
    last: Instant,
}

impl Bucket {
    fn take(&mut self) -> bool {
        let now = Instant::now();
        let rate = ops_per_second();
        self.tokens =
            (self.tokens + now.duration_since(self.last).as_secs_f64() * rate).min(2.0 * rate);
        self.last = now;
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

async fn connection(
    state: AppState,
    caller: Caller,
    project: String,
    room: Arc<Room>,
    since: Option<i64>,
    client_id: Option<String>,
    mut socket: WebSocket,
) {
    let client_id = client_id.unwrap_or_else(ekonte_store::new_id);
    static CONNECTIONS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let connection_no = CONNECTIONS.fetch_add(1, Ordering::Relaxed);
    // Subscribe before reading the catch-up, so nothing falls between the two.
    let mut rx = room.tx.subscribe();
    let mut members = state.hub.members.subscribe();
    let mut seen = match catch_up(&state.store, &room.id, since, &client_id, &mut socket).await {
        Ok(rev) => rev,
        Err(()) => {
            state.hub.leave(&room, connection_no);
            return;
        }
    };
    let mut bucket = Bucket {
        tokens: 2.0 * ops_per_second(),
        last: Instant::now(),
    };
    // Operations are checked and queued in order by a task of their own, and their answers
    // awaited in order by another, so that pushes keep flowing to this client while its
    // operations wait for the database, and its next operations join the same batch.
    let (ops_tx, mut ops_rx) = tokio::sync::mpsc::channel::<(String, Value)>(256);
    let (submitted_tx, mut submitted_rx) = tokio::sync::mpsc::channel::<Submitted>(256);
    let (answers_tx, mut answers_rx) = tokio::sync::mpsc::channel::<Value>(256);
    let submitter = {
        let mut applier = Applier {
            state: state.clone(),
            caller: caller.clone(),
            project: project.clone(),
            room: room.clone(),
            client_id: client_id.clone(),
            may_write_until: None,
            members: state.hub.members.subscribe(),
        };
        tokio::spawn(async move {
            while let Some((op_id, op)) = ops_rx.recv().await {
                let submitted = applier.submit(op_id, op).await;
                if submitted_tx.send(submitted).await.is_err() {
                    break;
                }
            }
        })
    };
    let settler = {
        let (state, room, client_id, caller) = (
            state.clone(),
            room.clone(),
            client_id.clone(),
            caller.clone(),
        );
        tokio::spawn(async move {
            while let Some(submitted) = submitted_rx.recv().await {
                let answer = settle(&state, &room, &client_id, &caller, submitted).await;
                if answers_tx.send(answer).await.is_err() {
                    break;
                }
            }
        })
    };
    let mut recheck = tokio::time::interval(RECHECK);
    // The heartbeat: a ping every third of the allowed silence; a client heard from in none of
    // that time (no message, no pong) is gone, and leaves the storyboard's presence.
    let silence = allowed_silence();
    let mut ping = tokio::time::interval(silence / 3);
    let mut heard = Instant::now();
    loop {
        tokio::select! {
            incoming = socket.recv() => {
                let Some(Ok(msg)) = incoming else { break };
                heard = Instant::now();
                let text = match msg {
                    Message::Text(t) => t.to_string(),
                    Message::Close(_) => break,
                    _ => continue,
                };
                match handle(&caller, &room, connection_no, &client_id, &mut bucket, &text) {
                    Handled::Reply(reply) => {
                        if socket.send(Message::Text(reply.to_string().into())).await.is_err() {
                            break;
                        }
                    }
                    Handled::Nothing => {}
                    Handled::Apply(op_id, op) => {
                        if ops_tx.send((op_id, op)).await.is_err() {
                            break;
                        }
                    }
                }
            }
            answer = answers_rx.recv() => {
                let Some(answer) = answer else { break };
                // The answers already waiting (a batch answers many at once) go out with it, in
                // one write.
                let mut open = socket.feed(Message::Text(answer.to_string().into())).await.is_ok();
                for _ in 1..MAX_FEED {
                    if !open { break; }
                    let Ok(answer) = answers_rx.try_recv() else { break };
                    open = socket.feed(Message::Text(answer.to_string().into())).await.is_ok();
                }
                if !open || socket.flush().await.is_err() { break; }
            }
            pushed = rx.recv() => {
                // Whatever else is already waiting goes out with it, in one write.
                let mut next = Some(pushed);
                let mut open = true;
                let mut fed = 0;
                while let Some(pushed) = next.take() {
                    match pushed {
                        Ok(msg) => {
                            // Changes already sent in the catch-up are not sent again.
                            let fresh = match msg.revision {
                                Some(rev) if rev <= seen => false,
                                Some(rev) => { seen = rev; true }
                                None => true,
                            };
                            if fresh {
                                if socket.feed(Message::Text(msg.text.clone())).await.is_err() { open = false; break; }
                                fed += 1;
                            }
                        }
                        Err(broadcast::error::RecvError::Lagged(_)) => {
                            // Too slow to follow: start again from what it has seen.
                            match catch_up(&state.store, &room.id, Some(seen), &client_id, &mut socket).await {
                                Ok(rev) => seen = rev,
                                Err(()) => { open = false; break; }
                            }
                        }
                        Err(broadcast::error::RecvError::Closed) => { open = false; break; }
                    }
                    if fed < MAX_FEED {
                        next = match rx.try_recv() {
                            Ok(msg) => Some(Ok(msg)),
                            Err(broadcast::error::TryRecvError::Lagged(n)) => Some(Err(broadcast::error::RecvError::Lagged(n))),
                            Err(_) => None,
                        };
                    }
                }
                if !open || socket.flush().await.is_err() { break; }
            }
            _ = recheck.tick() => {
                if caller.access(&state, &project, Need::Read).await.is_err() {
                    let bye = json!({"type": "error", "code": "forbidden", "message": "you are no longer a member of this project"});
                    let _ = socket.send(Message::Text(bye.to_string().into())).await;
                    break;
                }
            }
            changed = members.changed() => {
                // A member lost a right somewhere: is it this one's?
                if changed.is_err() || caller.access(&state, &project, Need::Read).await.is_err() {
                    let bye = json!({"type": "error", "code": "forbidden", "message": "you are no longer a member of this project"});
                    let _ = socket.send(Message::Text(bye.to_string().into())).await;
                    break;
                }
            }
            _ = ping.tick() => {
                if heard.elapsed() > silence {
                    let bye = json!({"type": "error", "code": "timeout", "message": format!("nothing heard from this client for {} s", silence.as_secs())});
                    let _ = socket.send(Message::Text(bye.to_string().into())).await;
                    break;
                }
                if socket.send(Message::Ping(Vec::new().into())).await.is_err() { break; }
            }
        }
    }
    submitter.abort();
    settler.abort();
    state.hub.leave(&room, connection_no);
}

/// Sends `hello` and what the client missed since `since` (or a snapshot); returns the revision
/// the client is now at.
async fn catch_up(
    store: &Store,
    storyboard_id: &str,
    since: Option<i64>,
    client_id: &str,
    socket: &mut WebSocket,
) -> Result<i64, ()> {
    let send = |v: Value| Message::Text(v.to_string().into());
    let sb = store.storyboard(storyboard_id).await.map_err(|_| ())?;
    socket
        .send(send(
            json!({"type": "hello", "client_id": client_id, "revision": sb.revision}),
        ))
        .await
        .map_err(|_| ())?;
    let oldest = store.oldest_logged(storyboard_id).await.map_err(|_| ())?;
    let replayable = match (since, oldest) {
        (Some(s), _) if s == sb.revision => true,
        (Some(s), Some(o)) => s >= o - 1 && s < sb.revision && sb.revision - s <= MAX_REPLAY,
        _ => false,
    };
    if replayable {
        let since = since.unwrap_or(sb.revision);
        let mut at = since;
        loop {
            let ops = store
                .ops_after(storyboard_id, at, 500)
                .await
                .map_err(|_| ())?;
            if ops.is_empty() {
                break;
            }
            for op in &ops {
                socket
                    .send(send(change_message(store, storyboard_id, op).await))
                    .await
                    .map_err(|_| ())?;
                at = op.revision;
            }
        }
        return Ok(at);
    }
    let snap = snapshot(store, storyboard_id).await.map_err(|_| ())?;
    let rev = snap["revision"].as_i64().unwrap_or(0);
    socket.send(send(snap)).await.map_err(|_| ())?;
    Ok(rev)
}

/// The whole storyboard as it is now.
pub async fn snapshot(store: &Store, storyboard_id: &str) -> Result<Value, StoreError> {
    // Read the revision first: anything after it arrives as changes, applied on top.
    let sb = store.storyboard(storyboard_id).await?;
    let panels = store.all_panels(storyboard_id).await?;
    let mut figures = Vec::new();
    let mut clips = Vec::new();
    for p in &panels {
        figures.extend(store.list_figures(&p.id).await?);
        clips.extend(store.list_clips(&p.id).await?);
    }
    // The project's characters too: their changes are logged in this storyboard's log.
    let characters = store.all_characters(&sb.project_id).await?;
    Ok(
        json!({"type": "snapshot", "revision": sb.revision, "storyboard": sb, "panels": panels, "figures": figures, "clips": clips, "characters": characters}),
    )
}

/// A client message.
#[derive(Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
enum ClientMessage {
    Op { op_id: String, op: Value },
    Presence { panel_id: Option<String> },
    Ping,
}

/// What to do with one client message.
enum Handled {
    /// Answer it at once.
    Reply(Value),
    /// Nothing to answer (presence is broadcast instead).
    Nothing,
    /// An operation to apply (in this connection's applier task, in order).
    Apply(String, Value),
}

/// Reads one client message: answers pings, broadcasts presence, and checks an operation's id
/// and the client's rate before it is queued for applying.
fn handle(
    caller: &Caller,
    room: &Room,
    connection: u64,
    client_id: &str,
    bucket: &mut Bucket,
    text: &str,
) -> Handled {
    let msg: ClientMessage = match parse_json(text.as_bytes()) {
        Ok(m) => m,
        Err(e) => {
            return Handled::Reply(
                json!({"type": "error", "code": "invalid", "message": e.to_string()}),
            )
        }
    };
    match msg {
        ClientMessage::Ping => Handled::Reply(json!({"type": "pong"})),
        ClientMessage::Presence { panel_id } => {
            let entry =
                json!({"client_id": client_id, "user_id": caller.user_id, "panel_id": panel_id});
            room.presence
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .insert(connection, entry);
            broadcast_presence(room);
            Handled::Nothing
        }
        ClientMessage::Op { op_id, op } => {
            if op_id.is_empty() || op_id.len() > 100 {
                return Handled::Reply(
                    json!({"type": "reject", "op_id": op_id, "code": "invalid", "reason": "op_id must be 1–100 characters"}),
                );
            }
            if !bucket.take() {
                return Handled::Reply(
                    json!({"type": "reject", "op_id": op_id, "code": "rate_limited", "reason": format!("more than {} operations per second", ops_per_second())}),
                );
            }
            Handled::Apply(op_id, op)
        }
    }
}

/// How long a connection trusts a check that its member may write. A role lowered to viewer, or a
/// member removed, stops that member's edits at once when the change is made through this
/// process (or, on PostgreSQL, any process: its `NOTIFY`; a listener that starts or reconnects
/// re-checks everything, since notices sent meanwhile are lost), and within this time otherwise
/// (a change made straight in the database).
/// `EKONTE_LIVE_WRITE_CHECK_MS` changes it (the tests lengthen it to show the notification alone
/// stops the edits).
const WRITE_CHECK: Duration = Duration::from_secs(1);

fn write_check() -> Duration {
    static TRUST: std::sync::OnceLock<Duration> = std::sync::OnceLock::new();
    *TRUST.get_or_init(|| {
        std::env::var("EKONTE_LIVE_WRITE_CHECK_MS")
            .ok()
            .and_then(|v| v.parse::<u64>().ok())
            .map_or(WRITE_CHECK, Duration::from_millis)
    })
}

/// Applies one connection's operations, in order.
struct Applier {
    state: AppState,
    caller: Caller,
    project: String,
    room: Arc<Room>,
    client_id: String,
    /// Until when the last check that the caller may write holds (at most [`WRITE_CHECK`], and
    /// only while no member loses a right).
    may_write_until: Option<Instant>,
    members: tokio::sync::watch::Receiver<u64>,
}

/// An operation on its way: answered at once (refused before queueing), or waiting for its batch.
enum Submitted {
    Answered(Value),
    Waiting {
        op_id: String,
        answer: tokio::sync::oneshot::Receiver<ApiResult<i64>>,
    },
}

/// The `reject` answer for an error.
fn rejection(op_id: &str, e: ApiError) -> Value {
    let code = match &e {
        ApiError::Forbidden(_) => "forbidden",
        ApiError::NotFound(_) => "target_deleted",
        _ => "invalid",
    };
    json!({"type": "reject", "op_id": op_id, "code": code, "reason": e.to_string()})
}

impl Applier {
    /// Checks an operation (the right to write, its shape) and queues it for the storyboard's
    /// next batch; it does not wait for the batch, so a client's next operations can join the
    /// same one.
    async fn submit(&mut self, op_id: String, op: Value) -> Submitted {
        let (state, caller, room) = (&self.state, &self.caller, &*self.room);
        // Checks that need no order run before queueing: the role, then the shape.
        // A change of members anywhere ends the trust in the last check (`has_changed` errs only
        // once the hub is gone, and then nothing is trusted).
        if self.members.has_changed().unwrap_or(true) {
            self.members.mark_unchanged();
            self.may_write_until = None;
        }
        if self.may_write_until.is_none_or(|t| Instant::now() >= t) {
            if let Err(e) = caller.access(state, &self.project, Need::Write).await {
                self.may_write_until = None;
                return Submitted::Answered(rejection(&op_id, e));
            }
            self.may_write_until = Some(Instant::now() + write_check());
        }
        let op = match parse_op(op) {
            Ok(op) => op,
            Err(e) => return Submitted::Answered(rejection(&op_id, e)),
        };
        // An operation re-sent after a reconnect is not looked up first: logging it again breaks
        // the log's unique (client, operation) key, and `settle` then answers the first
        // application's revision.
        let (tx, rx) = tokio::sync::oneshot::channel();
        room.pending
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push_back(Queued {
                caller: caller.clone(),
                project: self.project.clone(),
                client_id: self.client_id.clone(),
                op_id: op_id.clone(),
                op,
                answer: tx,
            });
        Submitted::Waiting { op_id, answer: rx }
    }
}

/// Waits for a submitted operation's batch and answers `ack` or `reject`.
///
/// Group commit: whichever connection holds the storyboard's leader lock next commits everything
/// queued by then in one transaction and answers each operation's waiter. So while one batch
/// commits, the next gathers, and a commit (with its flush to disk) is paid once per batch, not
/// once per operation.
async fn settle(
    state: &AppState,
    room: &Arc<Room>,
    client_id: &str,
    caller: &Caller,
    s: Submitted,
) -> Value {
    let (op_id, mut rx) = match s {
        Submitted::Answered(v) => return v,
        Submitted::Waiting { op_id, answer } => (op_id, answer),
    };
    let applied = loop {
        // The answer, when a batch led by another connection carried it; else the lead.
        let leader = tokio::select! {
            biased;
            applied = &mut rx => break applied.unwrap_or_else(|_| {
                Err(ApiError::Internal(anyhow::anyhow!("the operation was dropped")))
            }),
            leader = room.leader.clone().lock_owned() => leader,
        };
        let batch: Vec<Queued> = {
            let mut pending = room.pending.lock().unwrap_or_else(|e| e.into_inner());
            let n = pending.len().min(MAX_BATCH_OPS);
            pending.drain(..n).collect()
        };
        if batch.is_empty() {
            // This operation is in a batch already (committed, its flush or answer on the way).
            drop(leader);
            break (&mut rx).await.unwrap_or_else(|_| {
                Err(ApiError::Internal(anyhow::anyhow!(
                    "the operation was dropped"
                )))
            });
        }
        // Its own task: the batch carries other connections' operations, so closing this
        // connection (which aborts its tasks) must not cancel it.
        let (state, room) = (state.clone(), room.clone());
        let _ = tokio::spawn(async move {
            commit_batch(&state, &room, batch, leader).await;
        })
        .await;
    };
    match applied {
        Ok(revision) => json!({"type": "ack", "op_id": op_id, "revision": revision}),
        // Applied before (re-sent, perhaps on another connection of this client).
        Err(e) => match state
            .store
            .op_revision(&room.id, client_id, &op_id, &caller.user_id)
            .await
        {
            Ok(Some(rev)) => json!({"type": "ack", "op_id": op_id, "revision": rev}),
            _ => rejection(&op_id, e),
        },
    }
}

/// Most operations committed in one transaction. With many operations in flight a larger batch
/// pays a storyboard's one-batch-at-a-time commit for more of them: at 10 clients with 64
/// unacknowledged each, 256 took PostgreSQL from about 12,500 to 18,300 updates/s and SQLite from
/// 19,200 to 22,400 (medians of 4 A/B runs, session 10); 1024 was no better than 256.
const MAX_BATCH_OPS: usize = 256;

/// An operation waiting for its storyboard's next batch.
struct Queued {
    caller: Caller,
    project: String,
    client_id: String,
    op_id: String,
    op: Op,
    /// Its revision once committed, or why it was not applied.
    answer: tokio::sync::oneshot::Sender<ApiResult<i64>>,
}

/// Commits a batch of operations in one transaction and answers each. A batch is all or nothing
/// (see [`ekonte_store::Batch`]): when one operation fails, nothing of it is kept and each is
/// applied again alone, so the failing one is rejected and the others succeed as they would have.
///
/// `leader` (the storyboard's leader lock) is let go once the batch is stored, before its
/// operations are answered, so the next batch begins while this one's answers go out (the tail
/// pushes the two in revision order whichever reaches `ready` first).
async fn commit_batch(
    state: &AppState,
    room: &Room,
    batch: Vec<Queued>,
    leader: tokio::sync::OwnedMutexGuard<()>,
) {
    let mut results: Vec<ApiResult<Applied>> = Vec::with_capacity(batch.len());
    // The results each batch's flush to disk stands behind, and whether it enqueued jobs.
    let mut flushes: Vec<(std::ops::Range<usize>, ekonte_store::Flush, bool)> = Vec::new();
    let mut together = |results: &mut Vec<ApiResult<Applied>>, stored: Stored| {
        let from = results.len();
        results.extend(stored.applied.into_iter().map(Ok));
        flushes.push((from..results.len(), stored.flush, stored.jobs));
    };
    let mut rest = &batch[..];
    while !rest.is_empty() {
        if rest.len() == 1 {
            results.push(apply_alone(state, room, &rest[0]).await);
            break;
        }
        match apply_together(state, room, rest).await {
            Ok(stored) => {
                together(&mut results, stored);
                break;
            }
            // The operations before the failing one applied: they go again together, the
            // failing one alone (for its answer), and the batch goes on after it.
            Err(Failed::At(k)) => {
                if k > 0 {
                    match apply_together(state, room, &rest[..k]).await {
                        Ok(stored) => together(&mut results, stored),
                        Err(_) => {
                            for q in &rest[..k] {
                                results.push(apply_alone(state, room, q).await);
                            }
                        }
                    }
                }
                results.push(apply_alone(state, room, &rest[k]).await);
                rest = &rest[k + 1..];
            }
            Err(Failed::Commit) => {
                for q in rest {
                    results.push(apply_alone(state, room, q).await);
                }
                break;
            }
        }
    }
    // Stored: the next batch may begin while this one's flushes run and its answers go out.
    drop(leader);
    for (range, flush, jobs) in flushes {
        let flushed = flush.flushed().await;
        if jobs {
            state.job_waker.notify_one();
        }
        if let Err(e) = flushed {
            tracing::error!(error = %e, "a batch could not be flushed to disk");
            for r in &mut results[range] {
                *r = Err(ApiError::Internal(anyhow::anyhow!(
                    "the change could not be flushed to disk"
                )));
            }
        }
    }
    // Changes the tail cannot push as they are: logged without a row to push, or in the other
    // storyboards of the project.
    let mut unread = false;
    for (q, result) in batch.into_iter().zip(results) {
        unread |= matches!(
            q.op,
            Op::CreateCharacter { .. } | Op::UpdateCharacter { .. }
        );
        let answer = result.map(|Applied { revision, change }| {
            match change {
                Some((event, data)) => {
                    let op = LoggedOp {
                        revision,
                        event,
                        client_id: Some(q.client_id.clone()),
                        op_id: Some(q.op_id.clone()),
                        user_id: Some(q.caller.user_id.clone()),
                        created_at: ekonte_store::now(),
                    };
                    room.ready
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .insert(revision, (op, data));
                }
                None => unread = true,
            }
            revision
        });
        let _ = q.answer.send(answer);
    }
    if unread {
        state.hub.wake_all();
    } else {
        room.wake.notify_one();
    }
}

/// A batch's operations as applied and committed, and its flush to disk still to wait for.
struct Stored {
    applied: Vec<Applied>,
    flush: ekonte_store::Flush,
    /// Whether it enqueued jobs (the workers are woken once it is on disk).
    jobs: bool,
}

/// Why a batch kept nothing.
enum Failed {
    /// The operation at this index failed (those before it applied).
    At(usize),
    /// The transaction could not start or commit.
    Commit,
}

/// Applies every operation of a batch in one transaction; when one of them fails (or the
/// transaction does), nothing is kept.
async fn apply_together(state: &AppState, room: &Room, batch: &[Queued]) -> Result<Stored, Failed> {
    let tx = match state.store.batch_on(&room.id).await {
        Ok(tx) => tx,
        Err(e) => {
            tracing::warn!(error = %e, "could not start a batch");
            return Err(Failed::Commit);
        }
    };
    // Every call the operations make, checks and job enqueues included, joins the transaction.
    // Workers are woken for the batch's new jobs only once it is on disk (woken before its
    // commit, they would find nothing yet and wait for their next poll).
    let mut joined = state.clone();
    joined.store = tx.store().clone();
    let enqueued = Arc::new(Notify::new());
    joined.job_waker = enqueued.clone();
    let mut applied = Vec::with_capacity(batch.len());
    let mut k = 0;
    while k < batch.len() {
        // Panel updates in a row are merged per panel (see `apply_panel_updates`).
        let run = batch[k..]
            .iter()
            .take_while(|q| matches!(q.op, Op::UpdatePanel { .. }))
            .count();
        let (one, failed_at) = if run >= 2 {
            match apply_panel_updates(&joined, room, &batch[k..k + run]).await {
                Ok(v) => (Ok(v), k),
                Err(i) => (Err(()), k + i),
            }
        } else {
            let one = apply_queued(&joined, room, &batch[k]).await;
            (one.map(|a| vec![a]).map_err(|_| ()), k)
        };
        match one {
            Ok(v) if !tx.poisoned() => {
                k += v.len();
                applied.extend(v);
            }
            _ => {
                drop(joined);
                let _ = tx.rollback().await;
                return Err(Failed::At(failed_at));
            }
        }
    }
    drop(joined);
    match tx.commit_written().await {
        Ok((ekonte_store::Committed::All, flush)) => {
            use futures::FutureExt;
            Ok(Stored {
                applied,
                flush,
                jobs: enqueued.notified().now_or_never().is_some(),
            })
        }
        Ok((ekonte_store::Committed::RolledBack, _)) => Err(Failed::Commit),
        Err(e) => {
            tracing::warn!(error = %e, "a batch's commit failed");
            Err(Failed::Commit)
        }
    }
}

/// Applies consecutive `panel.update`s (from any clients) with one update of each panel they
/// touch, all in one statement (a lens change alone: it re-estimates the panel's figures): each
/// panel's fields merged in their order (each property as the last of them set it), each
/// operation still logged at its own revision. Updates of different panels commute and per-
/// property last writer wins makes the merged update the same row as the updates one after
/// another, so this is the same result as applying them in turn; a camera drag or several
/// clients typing send many updates of few panels. A failure gives the index of the first
/// operation on the failing panel (the batch then applies that one alone for its answer).
async fn apply_panel_updates(
    state: &AppState,
    room: &Room,
    run: &[Queued],
) -> Result<Vec<Applied>, usize> {
    /// One panel's operations (indices into `run`), their fields merged, and who last moved
    /// its camera (while none did, the first operation's sender).
    struct Merged<'a> {
        id: &'a str,
        ops: Vec<usize>,
        fields: PanelFields,
        lens_by: &'a Caller,
    }
    // Each panel, in the order of its first operation.
    let mut panels: Vec<Merged> = Vec::new();
    for (i, q) in run.iter().enumerate() {
        let Op::UpdatePanel {
            id,
            duration_frames,
            dialogue,
            action,
            notes,
            camera,
        } = &q.op
        else {
            return Err(i);
        };
        let k = match panels.iter().position(|m| m.id == id) {
            Some(k) => k,
            None => {
                panels.push(Merged {
                    id,
                    ops: Vec::new(),
                    fields: PanelFields::default(),
                    lens_by: &q.caller,
                });
                panels.len() - 1
            }
        };
        let m = &mut panels[k];
        m.ops.push(i);
        if camera.is_some() {
            m.lens_by = &q.caller;
        }
        m.fields = std::mem::take(&mut m.fields).then(PanelFields {
            duration_frames: *duration_frames,
            dialogue: dialogue.clone(),
            action: action.clone(),
            notes: notes.clone(),
            camera: *camera,
        });
    }
    let mut applied: Vec<Option<Applied>> = run.iter().map(|_| None).collect();
    let mut record =
        |id: &str, ops: &[usize], p: &ekonte_store::models::Panel, revisions: Vec<i64>| {
            let change = row(Event::panel(id), p);
            for (&i, revision) in ops.iter().zip(revisions) {
                applied[i] = Some(Applied {
                    revision,
                    change: change.clone(),
                });
            }
        };
    for m in &panels {
        in_storyboard(&state.store, room, m.id)
            .await
            .map_err(|_| m.ops[0])?;
    }
    let origins = |ops: &[usize]| {
        ops.iter()
            .map(|&i| Origin::new(&run[i].client_id, &run[i].op_id, &run[i].caller.user_id))
            .collect::<Vec<_>>()
    };
    // The panels whose camera stays as it was go in one statement; a lens change also
    // re-estimates the panel's figures, so those go one by one after.
    let (plain, lens): (Vec<Merged>, Vec<Merged>) =
        panels.into_iter().partition(|m| m.fields.camera.is_none());
    let updates = plain
        .iter()
        .map(|m| PanelUpdate {
            id: m.id,
            fields: m.fields.clone(),
            origins: origins(&m.ops),
        })
        .collect();
    let mut updated = state
        .store
        .update_panels_for(updates)
        .await
        .map_err(|_| plain.first().map_or(0, |m| m.ops[0]))?
        .into_iter()
        .peekable();
    for m in &plain {
        // A panel left out of the answer was deleted meanwhile.
        match updated.next_if(|(p, _)| p.id == m.id) {
            Some((p, revisions)) => record(m.id, &m.ops, &p, revisions),
            None => return Err(m.ops[0]),
        }
    }
    for Merged {
        id,
        ops,
        fields,
        lens_by,
    } in lens
    {
        let (p, revisions) =
            update_one_panel(state, &state.store, lens_by, id, &fields, origins(&ops))
                .await
                .map_err(|_| ops[0])?;
        record(id, &ops, &p, revisions);
    }
    applied.into_iter().collect::<Option<Vec<_>>>().ok_or(0)
}

/// Updates one panel for its operations (`origins`; none: logged with `store`'s own) and, when
/// its camera is set, re-estimates its figures for the new camera (as `caller`).
async fn update_one_panel(
    state: &AppState,
    store: &Store,
    caller: &Caller,
    id: &str,
    fields: &PanelFields,
    origins: Vec<Origin>,
) -> ApiResult<(ekonte_store::models::Panel, Vec<i64>)> {
    let camera_before = match fields.camera {
        Some(_) => Some(store.panel(id).await?.camera),
        None => None,
    };
    let (p, revisions) = store.update_panel_for(id, fields, origins).await?;
    if let Some(before) = camera_before {
        crate::handlers::pose::reestimate_after_camera_change(
            state, caller, id, &before, &p.camera,
        )
        .await?;
    }
    Ok((p, revisions))
}

async fn apply_queued(state: &AppState, room: &Room, q: &Queued) -> ApiResult<Applied> {
    let (caller, project, client_id, op_id) = (&q.caller, &q.project, &q.client_id, &q.op_id);
    apply(state, caller, project, room, client_id, op_id, q.op.clone()).await
}

/// Applies one operation in its own transaction. Two transactions on one storyboard can lock the
/// same rows in opposite orders (PostgreSQL then aborts one): the aborted one is applied again.
async fn apply_alone(state: &AppState, room: &Room, q: &Queued) -> ApiResult<Applied> {
    let mut retries = 0;
    loop {
        let applied = apply_queued(state, room, q).await;
        match &applied {
            Err(e) if lost_a_race(e) && retries < 3 => retries += 1,
            _ => return applied,
        }
    }
}

/// Whether an operation failed only because the database aborted it to break a deadlock or a
/// serialisation conflict, so that applying it again can succeed.
fn lost_a_race(e: &ApiError) -> bool {
    let ApiError::Internal(e) = e else {
        return false;
    };
    e.downcast_ref::<StoreError>()
        .is_some_and(StoreError::lost_a_race)
}

/// Reads an operation: `{"kind": K, fields…}` is read as the variant K of [`Op`] with those
/// fields, so that an error names the field at fault (`color`, `camera.position[2]`), which an
/// internally tagged enum loses.
fn parse_op(mut op: Value) -> ApiResult<Op> {
    let kind = match op.as_object_mut().map(|o| o.remove("kind")) {
        None => return Err(ApiError::invalid("op", "must be a JSON object")),
        Some(None) => return Err(ApiError::invalid("kind", "missing field `kind`")),
        Some(Some(Value::String(k))) => k,
        Some(Some(_)) => {
            return Err(ApiError::invalid(
                "kind",
                "must be a string naming the operation",
            ))
        }
    };
    let prefix = format!("{kind}.");
    match parse_json::<Op>(json!({ kind: op }).to_string().as_bytes()) {
        Ok(op) => Ok(op),
        Err(ApiError::Invalid { field, message }) => {
            let field = match field.strip_prefix(&prefix) {
                Some(f) => f.to_string(),
                // Not one of the operations: the message lists them.
                None if message.starts_with("unknown variant") => "kind".to_string(),
                None => field,
            };
            Err(ApiError::Invalid { field, message })
        }
        Err(e) => Err(e),
    }
}

/// The operations a client can send (see `docs/realtime.md`), read by [`parse_op`] from the
/// `kind`-tagged form clients send.
#[derive(Clone, Deserialize)]
#[serde(deny_unknown_fields)]
enum Op {
    #[serde(rename = "storyboard.rename")]
    RenameStoryboard { title: Title },
    #[serde(rename = "panel.create")]
    CreatePanel {
        after: Option<String>,
        before: Option<String>,
        duration_frames: Option<DurationFrames>,
        dialogue: Option<LongText>,
        action: Option<LongText>,
        notes: Option<LongText>,
        camera: Option<Camera>,
    },
    #[serde(rename = "panel.move")]
    MovePanel {
        id: String,
        after: Option<String>,
        before: Option<String>,
    },
    #[serde(rename = "panel.update")]
    UpdatePanel {
        id: String,
        duration_frames: Option<DurationFrames>,
        dialogue: Option<LongText>,
        action: Option<LongText>,
        notes: Option<LongText>,
        camera: Option<Camera>,
    },
    #[serde(rename = "panel.delete")]
    DeletePanel { id: String },
    #[serde(rename = "panel.status")]
    SetStatus {
        panel_id: String,
        status_id: String,
        comment: Option<LongText>,
    },
    #[serde(rename = "figure.strokes")]
    Strokes {
        panel_id: String,
        character_id: String,
        strokes: Vec<LiveStroke>,
    },
    #[serde(rename = "figure.stroke_add")]
    StrokeAdd {
        panel_id: String,
        character_id: String,
        stroke: LiveStroke,
    },
    #[serde(rename = "figure.stroke_remove")]
    StrokeRemove {
        panel_id: String,
        character_id: String,
        stroke_id: String,
    },
    #[serde(rename = "figure.choose")]
    Choose {
        panel_id: String,
        character_id: String,
        index: i64,
    },
    #[serde(rename = "clip.create")]
    CreateClip {
        panel_id: String,
        character_id: String,
        start_frame: Frame,
        end_frame: Frame,
        speed: Option<Speed>,
        motion_ref: Option<String>,
    },
    #[serde(rename = "clip.update")]
    UpdateClip {
        id: String,
        character_id: String,
        start_frame: Frame,
        end_frame: Frame,
        speed: Option<Speed>,
        motion_ref: Option<String>,
    },
    #[serde(rename = "clip.delete")]
    DeleteClip { id: String },
    /// A character of the project (every storyboard of the project receives the change).
    #[serde(rename = "character.create")]
    CreateCharacter {
        name: Name,
        color: Color,
        proportions: Option<Proportions>,
    },
    #[serde(rename = "character.update")]
    UpdateCharacter {
        id: String,
        name: Option<Name>,
        color: Option<Color>,
        proportions: Option<Proportions>,
    },
}

/// A sketch JSON stroke with the id its client gave it (required by `figure.stroke_add`, optional
/// in `figure.strokes`; kept in the figure's strokes either way).
#[derive(Clone, Deserialize, serde::Serialize)]
struct LiveStroke {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    id: Option<String>,
    #[serde(flatten)]
    stroke: ekonte_pose::sketch::StrokeJson,
}

/// The change to push for a stroke edit, after starting an estimate when the strokes changed and
/// can be read (the store has already emptied the pose of strokes that cannot, and said which).
async fn stroke_edited(
    state: &AppState,
    caller: &Caller,
    event: Event,
    edit: ekonte_store::boards::StrokeEdit,
) -> ApiResult<Option<(Event, Value)>> {
    let change = match &edit.figure {
        Some(f) => row(event, f),
        None => Some((event, Value::Null)),
    };
    if let (Some(figure), true) = (&edit.figure, edit.changed && edit.readable) {
        crate::handlers::pose::enqueue_estimate(state, caller, figure).await?;
    }
    Ok(change)
}

/// The row an operation targets must be in this storyboard.
async fn in_storyboard(store: &Store, room: &Room, panel_id: &str) -> ApiResult<()> {
    let known = |r: &Room| {
        r.panels
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .contains(panel_id)
    };
    if known(room) {
        return Ok(());
    }
    let p = store.panel(panel_id).await?;
    if p.storyboard_id != room.id {
        return Err(ApiError::not_found("panel"));
    }
    room.panels
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .insert(p.id);
    Ok(())
}

/// What an applied operation changed: its revision and, when the storage call returned the
/// changed row, the change to push (so the log's tail need not read the row again).
struct Applied {
    revision: i64,
    change: Option<(Event, Value)>,
}

fn row<T: serde::Serialize>(event: Event, row: &T) -> Option<(Event, Value)> {
    serde_json::to_value(row).ok().map(|v| (event, v))
}

/// Applies a validated operation (the caller may write; it was not applied before) and returns
/// the revision it was committed at.
async fn apply(
    state: &AppState,
    caller: &Caller,
    project: &str,
    room: &Room,
    client_id: &str,
    op_id: &str,
    op: Op,
) -> ApiResult<Applied> {
    let storyboard_id = room.id.as_str();
    let origin = Origin::new(client_id, op_id, &caller.user_id);
    let committed = origin.revision.clone();
    let store = state.store.with_origin(origin);
    let mut project_wide = false;
    let one = |s: Option<Speed>| {
        s.map_or_else(|| Speed::try_from(1.0).map_err(ApiError::Unprocessable), Ok)
    };
    let change = match op {
        Op::RenameStoryboard { title } => {
            let sb = store.rename_storyboard(storyboard_id, &title).await?;
            row(Event::storyboard(), &sb)
        }
        Op::CreatePanel {
            after,
            before,
            duration_frames,
            dialogue,
            action,
            notes,
            camera,
        } => {
            let fields = PanelFields {
                duration_frames,
                dialogue,
                action,
                notes,
                camera,
            };
            let p = store
                .create_panel(storyboard_id, &Placement { after, before }, &fields)
                .await?;
            row(Event::panel(&p.id), &p)
        }
        Op::MovePanel { id, after, before } => {
            in_storyboard(&store, room, &id).await?;
            let p = store.move_panel(&id, &Placement { after, before }).await?;
            row(Event::panel(&id), &p)
        }
        Op::UpdatePanel {
            id,
            duration_frames,
            dialogue,
            action,
            notes,
            camera,
        } => {
            in_storyboard(&store, room, &id).await?;
            let fields = PanelFields {
                duration_frames,
                dialogue,
                action,
                notes,
                camera,
            };
            let (p, _) = update_one_panel(state, &store, caller, &id, &fields, Vec::new()).await?;
            row(Event::panel(&id), &p)
        }
        Op::DeletePanel { id } => {
            in_storyboard(&store, room, &id).await?;
            store.delete_panel(&id).await?;
            Some((Event::panel(&id).deleted(), Value::Null))
        }
        Op::SetStatus {
            panel_id,
            status_id,
            comment,
        } => {
            in_storyboard(&store, room, &panel_id).await?;
            let comment =
                comment.unwrap_or(LongText::try_from("").map_err(ApiError::Unprocessable)?);
            store
                .set_panel_status(&panel_id, &status_id, Some(&caller.user_id), &comment)
                .await?;
            None
        }
        Op::Strokes {
            panel_id,
            character_id,
            strokes,
        } => {
            in_storyboard(&store, room, &panel_id).await?;
            let value = serde_json::to_value(&strokes).map_err(|e| ApiError::Internal(e.into()))?;
            let ekonte_store::boards::FigurePut { figure, readable } =
                store.put_figure(&panel_id, &character_id, &value).await?;
            let change = row(Event::figure(&panel_id, &character_id), &figure);
            if readable {
                crate::handlers::pose::enqueue_estimate(state, caller, &figure).await?;
            }
            change
        }
        Op::StrokeAdd {
            panel_id,
            character_id,
            stroke,
        } => {
            in_storyboard(&store, room, &panel_id).await?;
            if stroke.id.is_none() {
                return Err(ApiError::invalid("stroke.id", "a string id is required"));
            }
            // The stroke alone must be well formed (points, part); readability is the figure's.
            crate::handlers::pose::check_strokes(std::slice::from_ref(&stroke.stroke))?;
            let value = serde_json::to_value(&stroke).map_err(|e| ApiError::Internal(e.into()))?;
            let edit = store.add_stroke(&panel_id, &character_id, &value).await?;
            stroke_edited(state, caller, Event::figure(&panel_id, &character_id), edit).await?
        }
        Op::StrokeRemove {
            panel_id,
            character_id,
            stroke_id,
        } => {
            in_storyboard(&store, room, &panel_id).await?;
            let edit = store
                .remove_stroke(&panel_id, &character_id, &stroke_id)
                .await?;
            stroke_edited(state, caller, Event::figure(&panel_id, &character_id), edit).await?
        }
        Op::Choose {
            panel_id,
            character_id,
            index,
        } => {
            in_storyboard(&store, room, &panel_id).await?;
            let f = store
                .choose_alternative(&panel_id, &character_id, index)
                .await?;
            row(Event::figure(&panel_id, &character_id), &f)
        }
        Op::CreateClip {
            panel_id,
            character_id,
            start_frame,
            end_frame,
            speed,
            motion_ref,
        } => {
            in_storyboard(&store, room, &panel_id).await?;
            crate::handlers::boards::check_motion_ref(state, project, motion_ref.as_deref())
                .await?;
            let fields = ClipFields {
                character_id,
                start_frame,
                end_frame,
                speed: one(speed)?,
                motion_ref,
                variation_seed: None,
                variation_amount: Amount::try_from(0.0).map_err(ApiError::Unprocessable)?,
            };
            let c = store.create_clip(&panel_id, &fields).await?;
            row(Event::clip(&c.id, &panel_id), &c)
        }
        Op::UpdateClip {
            id,
            character_id,
            start_frame,
            end_frame,
            speed,
            motion_ref,
        } => {
            let clip = store.clip(&id).await?;
            in_storyboard(&store, room, &clip.panel_id).await?;
            crate::handlers::boards::check_motion_ref(state, project, motion_ref.as_deref())
                .await?;
            let fields = ClipFields {
                character_id,
                start_frame,
                end_frame,
                speed: one(speed)?,
                motion_ref,
                variation_seed: clip.variation_seed,
                variation_amount: Amount::try_from(clip.variation_amount)
                    .map_err(ApiError::Unprocessable)?,
            };
            let c = store.update_clip(&id, &fields).await?;
            row(Event::clip(&id, &c.panel_id), &c)
        }
        Op::DeleteClip { id } => {
            let clip = store.clip(&id).await?;
            in_storyboard(&store, room, &clip.panel_id).await?;
            store.delete_clip(&id).await?;
            Some((Event::clip(&id, &clip.panel_id).deleted(), Value::Null))
        }
        Op::CreateCharacter {
            name,
            color,
            proportions,
        } => {
            project_wide = true;
            let c = store
                .create_character(project, &name, &color, &proportions.unwrap_or_default())
                .await?;
            row(Event::character(&c.id), &c)
        }
        Op::UpdateCharacter {
            id,
            name,
            color,
            proportions,
        } => {
            project_wide = true;
            let before = store.character(&id).await?;
            if before.project_id != project {
                return Err(ApiError::not_found("character"));
            }
            let c = store
                .update_character(&id, name.as_ref(), color.as_ref(), proportions.as_ref())
                .await?;
            crate::handlers::pose::reestimate_after_body_change(
                state,
                caller,
                &id,
                &before.proportions,
                &c.proportions,
            )
            .await?;
            row(Event::character(&id), &c)
        }
    };
    // A project-wide change is logged in every storyboard of the project: the revision that
    // matters to this client is this storyboard's.
    let last = if project_wide {
        0
    } else {
        committed.load(Ordering::SeqCst)
    };
    let revision = match last {
        0 => state
            .store
            .op_revision(storyboard_id, client_id, op_id, &caller.user_id)
            .await?
            .ok_or_else(|| {
                ApiError::Internal(anyhow::anyhow!("an applied operation was not logged"))
            })?,
        r => r,
    };
    Ok(Applied { revision, change })
}
