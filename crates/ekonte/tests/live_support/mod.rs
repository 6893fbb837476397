//! A live-channel client for the storm tests (`tests/storm.rs`) and the live benchmark
//! (`benches/live.rs`): signing in over HTTP, setting up a storyboard, websocket connections, a
//! client-side mirror of a storyboard built from `snapshot` and `change` messages exactly as the
//! protocol says (`docs/realtime.md`), and a storm client that sends random operations with
//! client-chosen ids and records every `ack`.

#![allow(dead_code)]

use futures::{SinkExt, StreamExt};
use rand::{Rng, SeedableRng};
use serde_json::{json, Value};
use std::collections::{BTreeMap, HashMap};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

/// A child process, killed (and reaped) when dropped.
pub struct Proc(pub std::process::Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The `ekonte` binary with `args`, logging warnings only, stdin and stderr closed.
pub fn ekonte(args: &[&str]) -> std::process::Command {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_ekonte"));
    c.args(args)
        .env("EKONTE_LOG", "warn")
        .stdin(std::process::Stdio::null())
        .stderr(std::process::Stdio::null());
    c
}

/// Starts `ekonte serve` on `db` and an ephemeral port, with `extra` arguments and `envs`;
/// returns it and the base URL it prints first.
pub fn start_serve(
    db: &str,
    extra: &[&str],
    envs: &[(&str, &str)],
) -> Result<(Proc, String), String> {
    use std::io::BufRead;
    let mut args = vec!["serve", "--db", db, "--bind", "127.0.0.1:0"];
    args.extend_from_slice(extra);
    let mut cmd = ekonte(&args);
    cmd.envs(envs.iter().copied())
        .stdout(std::process::Stdio::piped());
    let mut child = Proc(
        cmd.spawn()
            .map_err(|e| format!("start ekonte serve: {e}"))?,
    );
    let stdout = child.0.stdout.take().ok_or("no stdout")?;
    let mut line = String::new();
    std::io::BufReader::new(stdout)
        .read_line(&mut line)
        .map_err(|e| format!("read the listening line: {e}"))?;
    let base = line
        .trim()
        .strip_prefix("listening on ")
        .ok_or_else(|| format!("unexpected first line {line:?}"))?
        .to_string();
    Ok((child, base))
}

pub type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// One signed-in person: the session cookie and the CSRF token its unsafe requests echo.
#[derive(Clone)]
pub struct Session {
    pub http: reqwest::Client,
    pub cookie: String,
    pub csrf: String,
}

impl Session {
    pub async fn register(base: &str, email: &str) -> Session {
        let http = reqwest::Client::new();
        let r = http
            .post(format!("{base}/api/v1/auth/register"))
            .json(&json!({"email": email, "name": "Storm", "password": "password123"}))
            .send()
            .await
            .expect("register");
        assert_eq!(r.status(), 201, "register");
        let cookie = r
            .headers()
            .get_all("set-cookie")
            .iter()
            .filter_map(|v| v.to_str().ok())
            .find(|c| c.starts_with("ekonte_session="))
            .and_then(|c| c.split(';').next())
            .expect("a session cookie")
            .to_string();
        let body: Value = r.json().await.expect("json");
        let csrf = body["csrf_token"].as_str().expect("csrf").to_string();
        Session { http, cookie, csrf }
    }

    pub async fn post(&self, url: &str, body: Value) -> Value {
        self.write(reqwest::Method::POST, url, body).await
    }

    pub async fn patch(&self, url: &str, body: Value) -> Value {
        self.write(reqwest::Method::PATCH, url, body).await
    }

    /// An unsafe request (with the CSRF token) that must succeed; its JSON answer.
    async fn write(&self, method: reqwest::Method, url: &str, body: Value) -> Value {
        let r = self
            .http
            .request(method.clone(), url)
            .header("cookie", &self.cookie)
            .header("x-csrf-token", &self.csrf)
            .json(&body)
            .send()
            .await
            .expect("request");
        let status = r.status();
        let v: Value = r.json().await.unwrap_or(Value::Null);
        assert!(status.is_success(), "{method} {url}: {status} {v}");
        v
    }

    pub async fn get(&self, url: &str) -> Value {
        let r = self
            .http
            .get(url)
            .header("cookie", &self.cookie)
            .send()
            .await
            .expect("request");
        let status = r.status();
        let v: Value = r.json().await.unwrap_or(Value::Null);
        assert!(status.is_success(), "GET {url}: {status} {v}");
        v
    }
}

/// A storyboard to storm: its project's characters and statuses, and a few panels.
#[derive(Clone, Debug)]
pub struct Board {
    pub project: String,
    pub storyboard: String,
    pub characters: Vec<String>,
    pub statuses: Vec<String>,
    pub panels: Vec<String>,
}

pub async fn setup_board(base: &str, s: &Session, panels: usize) -> Board {
    let api = format!("{base}/api/v1");
    let project = s
        .post(&format!("{api}/projects"), json!({"name": "Storm"}))
        .await["id"]
        .as_str()
        .expect("project id")
        .to_string();
    let mut characters = Vec::new();
    for (name, color) in [("Hero", "#ff0000"), ("Sidekick", "#00ff00")] {
        characters.push(
            s.post(
                &format!("{api}/projects/{project}/characters"),
                json!({"name": name, "color": color}),
            )
            .await["id"]
                .as_str()
                .expect("character id")
                .to_string(),
        );
    }
    let statuses = s.get(&format!("{api}/projects/{project}/statuses")).await;
    let statuses = statuses["items"]
        .as_array()
        .or_else(|| statuses.as_array())
        .expect("statuses")
        .iter()
        .filter_map(|x| x["id"].as_str().map(String::from))
        .collect();
    let storyboard = s
        .post(
            &format!("{api}/projects/{project}/storyboards"),
            json!({"title": "Storm"}),
        )
        .await["id"]
        .as_str()
        .expect("storyboard id")
        .to_string();
    let mut ids = Vec::new();
    for _ in 0..panels {
        ids.push(
            s.post(&format!("{api}/storyboards/{storyboard}/panels"), json!({}))
                .await["id"]
                .as_str()
                .expect("panel id")
                .to_string(),
        );
    }
    Board {
        project,
        storyboard,
        characters,
        statuses,
        panels: ids,
    }
}

/// Opens a storyboard's live channel.
pub async fn connect(
    base: &str,
    cookie: &str,
    storyboard: &str,
    since: Option<i64>,
    client_id: Option<&str>,
) -> Result<Ws, String> {
    let mut q = Vec::new();
    if let Some(s) = since {
        q.push(format!("since={s}"));
    }
    if let Some(c) = client_id {
        q.push(format!("client_id={c}"));
    }
    let q = if q.is_empty() {
        String::new()
    } else {
        format!("?{}", q.join("&"))
    };
    let url = format!(
        "{}/api/v1/storyboards/{storyboard}/live{q}",
        base.replace("http://", "ws://")
    );
    let mut req = url.into_client_request().map_err(|e| e.to_string())?;
    let cookie = tokio_tungstenite::tungstenite::http::HeaderValue::from_str(cookie)
        .map_err(|e| e.to_string())?;
    req.headers_mut().insert("cookie", cookie);
    let (ws, _) = tokio_tungstenite::connect_async_with_config(req, Some(small_reads()), true)
        .await
        .map_err(|e| e.to_string())?;
    Ok(ws)
}

/// The next JSON message (pings and other frames are skipped).
pub async fn next_json(ws: &mut Ws, wait: Duration) -> Result<Value, String> {
    loop {
        match tokio::time::timeout(wait, ws.next()).await {
            Err(_) => return Err("timed out waiting for a message".into()),
            Ok(None) => return Err("the socket closed".into()),
            Ok(Some(Err(e))) => return Err(e.to_string()),
            Ok(Some(Ok(Message::Text(t)))) => {
                return serde_json::from_str(&t).map_err(|e| e.to_string())
            }
            Ok(Some(Ok(_))) => continue,
        }
    }
}

pub async fn send_op(ws: &mut Ws, op_id: &str, op: &Value) -> Result<(), String> {
    ws.send(Message::Text(
        json!({"type": "op", "op_id": op_id, "op": op})
            .to_string()
            .into(),
    ))
    .await
    .map_err(|e| e.to_string())
}

/// A client's copy of a storyboard, kept by applying `snapshot` and `change` messages.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mirror {
    pub revision: i64,
    pub panels: BTreeMap<String, Value>,
    /// By `<panel id>/<character id>`.
    pub figures: BTreeMap<String, Value>,
    pub clips: BTreeMap<String, Value>,
}

impl Mirror {
    /// Applies a server message (only `snapshot` and `change` change the mirror).
    pub fn apply(&mut self, m: &Value) {
        match m["type"].as_str() {
            Some("snapshot") => {
                *self = Mirror::default();
                self.revision = m["revision"].as_i64().unwrap_or(0);
                for p in m["panels"].as_array().into_iter().flatten() {
                    self.panels.insert(str_of(&p["id"]), p.clone());
                }
                for f in m["figures"].as_array().into_iter().flatten() {
                    let key = format!("{}/{}", str_of(&f["panel_id"]), str_of(&f["character_id"]));
                    self.figures.insert(key, f.clone());
                }
                for c in m["clips"].as_array().into_iter().flatten() {
                    self.clips.insert(str_of(&c["id"]), c.clone());
                }
            }
            Some("change") => {
                let rev = m["revision"].as_i64().unwrap_or(0);
                if rev <= self.revision {
                    return;
                }
                self.revision = rev;
                let e = &m["event"];
                let id = str_of(&e["id"]);
                let data = &m["data"];
                let gone = data.is_null() || e["deleted"] == true;
                let map = match e["entity"].as_str() {
                    Some("panel") => {
                        if gone {
                            // A panel's figures and clips go with it.
                            self.figures.retain(|_, f| f["panel_id"] != id.as_str());
                            self.clips.retain(|_, c| c["panel_id"] != id.as_str());
                        }
                        &mut self.panels
                    }
                    Some("figure") => &mut self.figures,
                    Some("clip") => &mut self.clips,
                    _ => return,
                };
                if gone {
                    map.remove(&id);
                } else {
                    map.insert(id, data.clone());
                }
            }
            _ => {}
        }
    }

    /// The content, without the revision, for comparisons.
    pub fn content(&self) -> [&BTreeMap<String, Value>; 3] {
        [&self.panels, &self.figures, &self.clips]
    }

    /// The ids of a figure's strokes, in order.
    pub fn stroke_ids(&self, key: &str) -> Vec<String> {
        self.figures
            .get(key)
            .and_then(|f| f["strokes"].as_array())
            .into_iter()
            .flatten()
            .filter_map(|s| s["id"].as_str().map(String::from))
            .collect()
    }
}

fn str_of(v: &Value) -> String {
    v.as_str().unwrap_or_default().to_string()
}

/// The first differences between two mirrors, for an assertion message.
pub fn diff(a: &Mirror, b: &Mirror) -> String {
    let mut out = Vec::new();
    for (name, x, y) in [
        ("panel", &a.panels, &b.panels),
        ("figure", &a.figures, &b.figures),
        ("clip", &a.clips, &b.clips),
    ] {
        for (k, v) in x {
            match y.get(k) {
                None => out.push(format!("{name} {k} only in the first")),
                Some(w) if w != v => out.push(format!("{name} {k}: {v} vs {w}")),
                _ => {}
            }
        }
        for k in y.keys() {
            if !x.contains_key(k) {
                out.push(format!("{name} {k} only in the second"));
            }
        }
    }
    out.truncate(5);
    out.join("\n")
}

/// What a storm client sends: how many operations, how many in flight, how fast.
#[derive(Clone, Copy, Debug)]
pub struct StormPlan {
    pub ops: usize,
    pub window: usize,
    /// Least time between two sends (keeps a client under the server's per-client rate).
    pub pace: Duration,
    /// Only operations whose effect can be checked afterwards (creates with unique text, stroke
    /// adds with unique ids, updates), for the crash test.
    pub checkable: bool,
}

/// A client making random operations, recording every answer. It survives reconnections: the
/// operations without an answer stay pending and are re-sent with their ids.
pub struct StormClient {
    pub index: usize,
    pub client_id: String,
    pub board: Board,
    pub plan: StormPlan,
    pub mirror: Mirror,
    rng: rand_chacha::ChaCha8Rng,
    pub sent: usize,
    /// Every operation sent, by id (re-sent ones once).
    pub ops: BTreeMap<String, Value>,
    pub pending: BTreeMap<String, Value>,
    /// op id → revision of its `ack`.
    pub acked: HashMap<String, i64>,
    /// op id → reject code.
    pub rejected: HashMap<String, String>,
    /// Revisions in the order changes arrived (to check order and gaps).
    pub out_of_order: usize,
    /// Sum over acks of how many revisions the mirror was behind the ack.
    pub lag: i64,
}

impl StormClient {
    pub fn new(index: usize, board: Board, plan: StormPlan, seed: u64) -> StormClient {
        StormClient {
            index,
            client_id: format!("storm-{index}"),
            board,
            plan,
            mirror: Mirror::default(),
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ (index as u64 * 7919)),
            sent: 0,
            ops: BTreeMap::new(),
            pending: BTreeMap::new(),
            acked: HashMap::new(),
            rejected: HashMap::new(),
            out_of_order: 0,
            lag: 0,
        }
    }

    pub fn done(&self) -> bool {
        self.sent >= self.plan.ops && self.pending.is_empty()
    }

    fn pick<'a>(&mut self, v: &'a [String]) -> Option<&'a String> {
        if v.is_empty() {
            None
        } else {
            Some(&v[self.rng.gen_range(0..v.len())])
        }
    }

    /// A random operation on what this client currently sees.
    fn random_op(&mut self) -> Value {
        let n = self.sent;
        let i = self.index;
        let panels: Vec<String> = self.mirror.panels.keys().cloned().collect();
        let chars = self.board.characters.clone();
        let Some(panel) = self.pick(&panels).cloned() else {
            return json!({"kind": "panel.create", "dialogue": format!("c{i}-{n}")});
        };
        let character = self.pick(&chars).cloned().unwrap_or_default();
        let stroke = |rng: &mut rand_chacha::ChaCha8Rng| {
            let x = rng.gen_range(100.0..1100.0);
            let y = rng.gen_range(100.0..600.0);
            json!({"id": format!("c{i}-s{n}"), "points": [[x, y], [x + rng.gen_range(-80.0..80.0), y + 90.0]]})
        };
        if self.plan.checkable {
            // Creates with unique text, stroke adds with unique ids, updates of the seed panels.
            let seed = self.board.panels[i % self.board.panels.len()].clone();
            let fig_panel = self.board.panels[0].clone();
            return match self.rng.gen_range(0..3) {
                0 => json!({"kind": "panel.create", "dialogue": format!("c{i}-{n}")}),
                1 => {
                    json!({"kind": "figure.stroke_add", "panel_id": fig_panel, "character_id": chars[0], "stroke": stroke(&mut self.rng)})
                }
                _ => json!({"kind": "panel.update", "id": seed, "notes": format!("c{i}-{n}")}),
            };
        }
        match self.rng.gen_range(0..100) {
            0..=11 => {
                json!({"kind": "panel.create", "dialogue": format!("c{i}-{n}"), "after": panel})
            }
            12..=23 => {
                let to = self.pick(&panels).cloned();
                if self.rng.gen_bool(0.5) {
                    json!({"kind": "panel.move", "id": panel, "after": to})
                } else {
                    json!({"kind": "panel.move", "id": panel, "before": to})
                }
            }
            24..=41 => match self.rng.gen_range(0..3) {
                0 => json!({"kind": "panel.update", "id": panel, "dialogue": format!("u{i}-{n}")}),
                1 => {
                    json!({"kind": "panel.update", "id": panel, "notes": format!("n{i}-{n}"), "duration_frames": self.rng.gen_range(1..200)})
                }
                _ => json!({"kind": "panel.update", "id": panel, "action": format!("a{i}-{n}")}),
            },
            42..=45 => json!({"kind": "panel.delete", "id": panel}),
            46..=53 => {
                let statuses = self.board.statuses.clone();
                let s = self.pick(&statuses).cloned();
                json!({"kind": "panel.status", "panel_id": panel, "status_id": s})
            }
            54..=73 => {
                json!({"kind": "figure.stroke_add", "panel_id": panel, "character_id": character, "stroke": stroke(&mut self.rng)})
            }
            74..=83 => {
                // Mostly a stroke this client sees; sometimes one that has not arrived yet (a
                // tombstone that must win over the later add).
                let key = format!("{panel}/{character}");
                let ids = self.mirror.stroke_ids(&key);
                let id = match self.pick(&ids).cloned() {
                    Some(id) if self.rng.gen_bool(0.8) => id,
                    _ => format!(
                        "c{}-s{}",
                        self.rng.gen_range(0..20),
                        n + self.rng.gen_range(0..10)
                    ),
                };
                json!({"kind": "figure.stroke_remove", "panel_id": panel, "character_id": character, "stroke_id": id})
            }
            84..=91 => {
                let start = self.rng.gen_range(0..50);
                json!({"kind": "clip.create", "panel_id": panel, "character_id": character,
                       "start_frame": start, "end_frame": start + self.rng.gen_range(1..50)})
            }
            92..=96 => {
                let clips: Vec<(String, String)> = self
                    .mirror
                    .clips
                    .iter()
                    .map(|(k, c)| (k.clone(), str_of(&c["character_id"])))
                    .collect();
                if clips.is_empty() {
                    return json!({"kind": "panel.update", "id": panel, "dialogue": format!("d{i}-{n}")});
                }
                let (id, ch) = clips[self.rng.gen_range(0..clips.len())].clone();
                let start = self.rng.gen_range(0..50);
                json!({"kind": "clip.update", "id": id, "character_id": ch, "start_frame": start,
                       "end_frame": start + self.rng.gen_range(1..50), "speed": 1.5})
            }
            _ => {
                let clips: Vec<String> = self.mirror.clips.keys().cloned().collect();
                match self.pick(&clips).cloned() {
                    Some(id) => json!({"kind": "clip.delete", "id": id}),
                    None => json!({"kind": "panel.create"}),
                }
            }
        }
    }

    /// Reads `hello` and the catch-up (a snapshot, or the changes after the mirror's revision).
    pub async fn start(&mut self, ws: &mut Ws) -> Result<(), String> {
        let hello = next_json(ws, Duration::from_secs(20)).await?;
        if hello["type"] != "hello" {
            return Err(format!("expected hello, got {hello}"));
        }
        Ok(())
    }

    /// Re-sends every operation without an answer (after a reconnection).
    pub async fn resend(&mut self, ws: &mut Ws) -> Result<(), String> {
        for (id, op) in self.pending.clone() {
            send_op(ws, &id, &op).await?;
        }
        Ok(())
    }

    fn handle(&mut self, m: &Value) {
        match m["type"].as_str() {
            Some("ack") => {
                let id = str_of(&m["op_id"]);
                self.lag += (m["revision"].as_i64().unwrap_or(0) - self.mirror.revision).max(0);
                if self.pending.remove(&id).is_some() || !self.acked.contains_key(&id) {
                    self.acked.insert(id, m["revision"].as_i64().unwrap_or(-1));
                }
            }
            Some("reject") => {
                let id = str_of(&m["op_id"]);
                self.pending.remove(&id);
                self.rejected.insert(id, str_of(&m["code"]));
            }
            Some("change") => {
                let rev = m["revision"].as_i64().unwrap_or(0);
                if rev != self.mirror.revision + 1 && self.mirror.revision != 0 {
                    self.out_of_order += 1;
                }
                self.mirror.apply(m);
            }
            Some("snapshot") => self.mirror.apply(m),
            _ => {}
        }
    }

    /// Sends operations (at most `window` unanswered, at least `pace` apart) until all of the
    /// plan's have an answer, or until `stop_after` answers in total (for the crash test).
    pub async fn run(&mut self, ws: &mut Ws, stop_after: Option<usize>) -> Result<(), String> {
        let mut next_send = Instant::now();
        loop {
            if self.done() {
                return Ok(());
            }
            if let Some(limit) = stop_after {
                if self.acked.len() + self.rejected.len() >= limit {
                    return Ok(());
                }
            }
            let now = Instant::now();
            let may_send = self.sent < self.plan.ops && self.pending.len() < self.plan.window;
            if may_send && now >= next_send {
                let op = self.random_op();
                let id = format!("{}-{}", self.client_id, self.sent);
                self.sent += 1;
                self.ops.insert(id.clone(), op.clone());
                self.pending.insert(id.clone(), op.clone());
                send_op(ws, &id, &op).await?;
                next_send = now + self.plan.pace;
                continue;
            }
            let wait = if may_send {
                next_send.saturating_duration_since(now)
            } else {
                Duration::from_secs(20)
            };
            match tokio::time::timeout(wait, ws.next()).await {
                Err(_) if may_send => continue,
                Err(_) => return Err("no answer within 20 s".into()),
                Ok(None) => return Err("the socket closed".into()),
                Ok(Some(Err(e))) => return Err(e.to_string()),
                Ok(Some(Ok(Message::Text(t)))) => {
                    let m: Value = serde_json::from_str(&t).map_err(|e| e.to_string())?;
                    self.handle(&m);
                }
                Ok(Some(Ok(_))) => {}
            }
        }
    }

    /// Applies pushes until the mirror has reached `revision`.
    pub async fn drain_to(&mut self, ws: &mut Ws, revision: i64) -> Result<(), String> {
        while self.mirror.revision < revision {
            let m = next_json(ws, Duration::from_secs(20)).await?;
            self.handle(&m);
        }
        Ok(())
    }
}

/// A fresh load: a new connection's snapshot.
pub async fn fresh_load(base: &str, cookie: &str, storyboard: &str) -> Result<Mirror, String> {
    let mut ws = connect(base, cookie, storyboard, None, None).await?;
    let mut mirror = Mirror::default();
    loop {
        let m = next_json(&mut ws, Duration::from_secs(20)).await?;
        if m["type"] == "snapshot" {
            mirror.apply(&m);
            let _ = ws.close(None).await;
            return Ok(mirror);
        }
    }
}

/// A client configuration whose reads zero 16 KiB, not the default 128 KiB, before each read
/// (a measurable cost with many connections receiving many small messages).
pub fn small_reads() -> tokio_tungstenite::tungstenite::protocol::WebSocketConfig {
    tokio_tungstenite::tungstenite::protocol::WebSocketConfig::default().read_buffer_size(16 * 1024)
}
