//! The live channel under load, against the Yjs reference server, in one run.
//!
//! For 10, 50 and 200 clients on one storyboard (one shared document) it measures, on ekonte over
//! SQLite, ekonte over PostgreSQL (when `EKONTE_TEST_POSTGRES_URL` names a server) and
//! `y-websocket@2.1.0`'s server (`web/tools/yjs-bench`, started with node on 127.0.0.1):
//!
//! - **ack latency**: from sending an update to its sender's acknowledgement. ekonte's `ack` comes
//!   after the operation is committed; y-websocket has no acknowledgement, so its figure is the time
//!   until the sender receives its own update back (the server broadcasts every applied update to
//!   every connection, the sender's too): applied in memory, never stored.
//! - **fan-out latency**: from sending an update to each other client receiving it (a `change`
//!   carrying the update's text, or the y-protocol update carrying it). ekonte pushes rows as they
//!   are now, so two updates of one row close together can arrive as one push; every update a push
//!   covers counts as delivered then.
//! - both at a fixed offered load: each client sends `min(10, 500 / clients)` updates per second
//!   for 5 s, evenly spread;
//! - **sustained rate**: every client sends `60000 / clients` updates as fast as the server takes
//!   them, with at most 4 unacknowledged each, then again with 16, then with 64 (a phase each;
//!   `EKONTE_BENCH_WINDOWS` sets the list); a phase's rate is all its updates over the time until
//!   every client has received every other client's last update, and the **highest sustained
//!   rate** is the best phase's. With 4 alone (sessions 4–9) the rate at 10 clients was what
//!   40 round trips allow, not what a server can take. `EKONTE_BENCH_SUSTAINED` sets the total
//!   (60000 lasts about 5 s at 10 clients: long enough that one of the machine's stalls does not
//!   halve a figure, as it could with the 15000 of sessions 4–8). A rejected update (none should
//!   be) is counted in the table's `rejected` column.
//!
//! - **CPU** during the fixed load: the server process's and the bench process's (the clients')
//!   CPU time as % of one core, and the whole machine's busy share (both cores; PostgreSQL's own
//!   processes show only here), from `/proc`: how much of a latency is the machine being full.
//!
//! The workload is the same on both: each client sets its own entry of the shared document to a
//! 64-byte text (`panel.update` of the client's own panel's `dialogue`; in Yjs `map.set("c<i>",
//! text)` on one `Y.Map`, updates pre-built by `web/tools/yjs-bench/gen.cjs`). The clients are
//! Rust websocket clients in this process (ekonte's protocol; for y-websocket the y-protocol sync
//! "update" message, binary); servers run as their own processes (`ekonte serve` built by this
//! bench, release, no job workers, the per-client rate limit raised). Everything shares the
//! machine's cores, clients included.
//!
//! After the table, a probe of the disk: how long a flush (`fsync`) takes here, since a durable
//! commit waits for one and its slowest flushes bound ekonte's p99 (y-websocket stores nothing);
//! and a probe of the machine: how late a thread that sleeps 1 ms wakes, with nothing else of the
//! bench running, since a stalled process delays every update in flight (for both servers).
//! `TMPDIR=/dev/shm` puts the SQLite databases (and the flush probe) in memory: not durable, a
//! diagnosis of how much of the tail is the disk's.
//!
//! ekonte commits durably, as a production server does: SQLite with `synchronous = FULL` (each
//! commit waits for the write-ahead log's flush to disk), PostgreSQL with its default
//! `synchronous_commit = on` (unlike the test suite's databases). Operations that arrive together
//! share one commit (group commit, `ekonte_store::Batch`).
//!
//! Run: `cargo bench -p ekonte --bench live` (set `EKONTE_TEST_POSTGRES_URL` for PostgreSQL;
//! `EKONTE_BENCH_CLIENTS=10,50` to choose the client counts).

#[path = "../tests/live_support/mod.rs"]
mod live_support;

use futures::{SinkExt, StreamExt};
use live_support::{connect, setup_board, start_serve, Proc, Session, Ws};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

const VALUE_BYTES: usize = 64;
const FIXED_SECS: f64 = 5.0;
const MAX_OFFERED: f64 = 500.0;
/// Updates all clients send together in the sustained phase, unless `EKONTE_BENCH_SUSTAINED`
/// says otherwise (a longer phase averages over more of the machine's stalls).
const SUSTAINED_TOTAL: usize = 60000;
/// How many unacknowledged updates each client may have in the sustained phase, one phase per
/// window, unless `EKONTE_BENCH_WINDOWS` says otherwise: the highest rate over them is the
/// highest sustained rate (with 4 alone a server is held to what 4 round trips allow).
const WINDOWS: [usize; 3] = [4, 16, 64];

fn windows() -> Vec<usize> {
    std::env::var("EKONTE_BENCH_WINDOWS")
        .ok()
        .map(|v| {
            v.split(',')
                .filter_map(|x| x.trim().parse().ok())
                .filter(|&w| w > 0)
                .collect::<Vec<usize>>()
        })
        .filter(|w| !w.is_empty())
        .unwrap_or_else(|| WINDOWS.to_vec())
}

fn sustained_total() -> usize {
    std::env::var("EKONTE_BENCH_SUSTAINED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(SUSTAINED_TOTAL)
}

#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Ekonte,
    Yjs,
}

/// Where the clients of one run connect.
#[derive(Clone)]
struct Target {
    kind: Kind,
    /// ekonte: the base URL; Yjs: the websocket URL of the document.
    url: String,
    cookie: String,
    storyboard: String,
    panels: Vec<String>,
    /// Yjs: each client's framed updates, in order.
    updates: Arc<Vec<Vec<Vec<u8>>>>,
    /// The server's process (for its CPU time).
    pid: u32,
}

/// Send times (µs since the run's start, +1; 0 = not sent), by client and sequence number.
struct Sent {
    at: Vec<Vec<AtomicU64>>,
    /// Connections the server closed (or that failed) so far: once one is lost, its updates
    /// will never all arrive, so every client ends the phase instead of waiting out the deadline.
    lost: AtomicUsize,
}

impl Sent {
    fn new(clients: usize, per_client: usize) -> Sent {
        Sent {
            at: (0..clients)
                .map(|_| (0..per_client).map(|_| AtomicU64::new(0)).collect())
                .collect(),
            lost: AtomicUsize::new(0),
        }
    }

    fn mark(&self, client: usize, seq: usize, now_us: u64) {
        self.at[client][seq].store(now_us + 1, Ordering::SeqCst);
    }

    fn get(&self, client: usize, seq: usize) -> Option<u64> {
        let v = self.at.get(client)?.get(seq)?.load(Ordering::SeqCst);
        (v > 0).then(|| v - 1)
    }
}

/// What one client measured in one phase.
#[derive(Default)]
struct Measured {
    ack_us: Vec<u64>,
    fanout_us: Vec<u64>,
    /// Other clients' last updates never received.
    missing: usize,
    /// When it had received every other client's last update (µs since start).
    complete_us: u64,
    /// Its own updates the server rejected (none should be).
    rejected: usize,
    /// Its connection was closed by the server, or failed.
    lost: bool,
}

/// How a client paces its sends in a phase.
#[derive(Clone, Copy)]
enum Pace {
    /// One update every so often (the fixed offered load).
    Every(Duration),
    /// As fast as the server takes them, with at most this many unacknowledged.
    Window(usize),
}

/// A `~<client>:<seq>~` marker in a message.
fn marker(bytes: &[u8]) -> Option<(usize, usize)> {
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'~' {
            let rest = &bytes[i + 1..];
            let colon = rest.iter().position(|&b| b == b':')?;
            let end = rest.iter().position(|&b| b == b'~')?;
            if colon < end {
                let a = std::str::from_utf8(&rest[..colon]).ok()?.parse().ok();
                let b = std::str::from_utf8(&rest[colon + 1..end])
                    .ok()?
                    .parse()
                    .ok();
                if let (Some(a), Some(b)) = (a, b) {
                    return Some((a, b));
                }
            }
        }
        i += 1;
    }
    None
}

fn ekonte_op(t: &Target, client: usize, seq: usize) -> String {
    let mark = format!("~{client}:{seq}~");
    let text = format!(
        "{mark}{}",
        "x".repeat(VALUE_BYTES.saturating_sub(mark.len()))
    );
    serde_json::json!({"type": "op", "op_id": format!("{seq}"), "op": {
        "kind": "panel.update", "id": t.panels[client % t.panels.len()], "dialogue": text}})
    .to_string()
}

/// A connected client: its socket and, per other client, the last sequence number received.
struct Conn {
    ws: Ws,
    seen: Vec<Option<usize>>,
}

async fn open(t: &Target, client: usize, clients: usize) -> Result<Conn, String> {
    let ws = match t.kind {
        Kind::Ekonte => {
            let mut ws = connect(
                &t.url,
                &t.cookie,
                &t.storyboard,
                None,
                Some(&format!("bench-{client}")),
            )
            .await?;
            loop {
                let m = live_support::next_json(&mut ws, Duration::from_secs(30)).await?;
                if m["type"] == "snapshot" {
                    break;
                }
            }
            ws
        }
        Kind::Yjs => {
            let (mut ws, _) = tokio_tungstenite::connect_async_with_config(
                t.url.as_str(),
                Some(live_support::small_reads()),
                true,
            )
            .await
            .map_err(|e| e.to_string())?;
            // The server's sync step 1 says the connection is set up.
            tokio::time::timeout(Duration::from_secs(30), ws.next())
                .await
                .map_err(|_| "no sync step from y-websocket".to_string())?;
            ws
        }
    };
    Ok(Conn {
        ws,
        seen: vec![None; clients],
    })
}

/// One phase for one client: sends `count` updates starting at `first` (as `pace` says, the
/// first at `start + offset`), and receives
/// until it has every other client's last update (`first + count - 1`) or `deadline`.
#[allow(clippy::too_many_arguments)]
async fn phase(
    t: Target,
    mut conn: Conn,
    client: usize,
    first: usize,
    count: usize,
    pace: Pace,
    offset: Duration,
    start: Instant,
    sent: Arc<Sent>,
    deadline: Duration,
) -> (Conn, Measured) {
    let mut m = Measured::default();
    let clients = conn.seen.len();
    let last = first + count - 1;
    let us = |at: Instant| at.duration_since(start).as_micros() as u64;
    let mut next = first;
    let mut acked = 0usize;
    let mut next_at = start + offset;
    let end = start + deadline;
    let others_done = |seen: &[Option<usize>]| {
        seen.iter()
            .enumerate()
            .all(|(j, s)| j == client || s.is_some_and(|s| s >= last))
    };
    loop {
        let now = Instant::now();
        if now >= end {
            break;
        }
        let sending = next <= last
            && match pace {
                Pace::Every(_) => now >= next_at,
                Pace::Window(w) => next - first - acked < w,
            };
        if sending {
            let msg = match t.kind {
                Kind::Ekonte => Message::Text(ekonte_op(&t, client, next).into()),
                Kind::Yjs => Message::Binary(t.updates[client][next].clone().into()),
            };
            sent.mark(client, next, us(Instant::now()));
            if conn.ws.send(msg).await.is_err() {
                m.lost = true;
                sent.lost.fetch_add(1, Ordering::SeqCst);
                break;
            }
            next += 1;
            if let Pace::Every(iv) = pace {
                next_at += iv;
            }
            continue;
        }
        if next > last && acked >= count && others_done(&conn.seen) {
            break;
        }
        let wait = match pace {
            Pace::Every(_) if next <= last => next_at.saturating_duration_since(now),
            _ => end.saturating_duration_since(now),
        };
        if sent.lost.load(Ordering::SeqCst) > 0 {
            break;
        }
        // Wake now and then to see whether another client's connection was lost.
        let wait = wait.min(Duration::from_millis(100));
        let msg = match tokio::time::timeout(wait, conn.ws.next()).await {
            Err(_) => continue,
            Ok(Some(Ok(msg))) => msg,
            Ok(_) => {
                m.lost = true;
                sent.lost.fetch_add(1, Ordering::SeqCst);
                break;
            }
        };
        let got = us(Instant::now());
        let bytes: &[u8] = match &msg {
            Message::Text(t) => t.as_bytes(),
            Message::Binary(b) => b,
            _ => continue,
        };
        if t.kind == Kind::Ekonte && bytes.ends_with(b"\"type\":\"ack\"}") {
            let v: serde_json::Value = serde_json::from_slice(bytes).unwrap_or_default();
            if let Some(seq) = v["op_id"].as_str().and_then(|s| s.parse::<usize>().ok()) {
                if let Some(at) = sent.get(client, seq) {
                    m.ack_us.push(got.saturating_sub(at));
                    acked += 1;
                }
            }
            continue;
        }
        if t.kind == Kind::Ekonte && bytes.ends_with(b"\"type\":\"reject\"}") {
            acked += 1;
            m.rejected += 1;
            continue;
        }
        let Some((j, seq)) = marker(bytes) else {
            continue;
        };
        if j == client {
            if t.kind == Kind::Yjs {
                if let Some(at) = sent.get(client, seq) {
                    m.ack_us.push(got.saturating_sub(at));
                    acked += 1;
                }
            }
            continue;
        }
        if j >= clients {
            continue;
        }
        // Every update of j up to seq is delivered by this message.
        let from = conn.seen[j].map_or(first, |s| (s + 1).max(first));
        for k in from..=seq {
            if let Some(at) = sent.get(j, k) {
                m.fanout_us.push(got.saturating_sub(at));
            }
        }
        if conn.seen[j].is_none_or(|s| seq > s) {
            conn.seen[j] = Some(seq);
        }
        if others_done(&conn.seen) && m.complete_us == 0 {
            m.complete_us = got;
        }
    }
    m.missing = conn
        .seen
        .iter()
        .enumerate()
        .filter(|(j, s)| *j != client && !s.is_some_and(|s| s >= last))
        .count();
    if m.complete_us == 0 && m.missing == 0 {
        m.complete_us = us(Instant::now());
    }
    (conn, m)
}

fn pct(v: &mut [u64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_unstable();
    let i = ((v.len() as f64 - 1.0) * p).round() as usize;
    v[i] as f64 / 1000.0
}

/// One sustained phase.
struct Sustained {
    window: usize,
    ops_per_sec: f64,
    /// Other clients' last updates missed at the deadline, summed over the clients.
    missed: usize,
    /// Connections the server closed (or that failed) during the phase.
    lost: usize,
}

impl Sustained {
    /// The phase's rate, if every connection lasted it.
    fn rate(&self) -> Option<f64> {
        (self.lost == 0).then_some(self.ops_per_sec)
    }

    fn cell(&self) -> String {
        match (self.lost, self.missed) {
            (0, 0) => format!("{:.0}", self.ops_per_sec),
            (0, m) => format!(
                "{:.0} (at most: {m} missed at the deadline)",
                self.ops_per_sec
            ),
            (l, _) => format!("none: {l} connections lost"),
        }
    }
}

struct Row {
    system: String,
    clients: usize,
    offered: f64,
    ack: (f64, f64),
    fanout: (f64, f64),
    missing: usize,
    /// Connections the server closed (or that failed) in the fixed phase.
    lost: usize,
    /// The sustained phase at each window run.
    sustained: Vec<Sustained>,
    /// Updates the server rejected, in all phases.
    rejected: usize,
    /// During the fixed load: the server's and the clients' CPU (% of one core) and the whole
    /// machine's busy share (%, both cores; PostgreSQL's own processes are in this one).
    cpu: Cpu,
}

#[derive(Clone, Copy, Default)]
struct Cpu {
    server: f64,
    clients: f64,
    machine: f64,
}

/// A process's CPU time so far, in clock ticks (`/proc/<pid>/stat`: utime + stime).
fn process_ticks(pid: &str) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name may hold spaces; the fields after it are fixed.
    let rest = &stat[stat.rfind(')')? + 1..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?)
}

/// The machine's (busy, total) clock ticks so far, from `/proc/stat`.
fn machine_ticks() -> Option<(u64, u64)> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let v: Vec<u64> = stat
        .lines()
        .next()?
        .split_whitespace()
        .skip(1)
        .filter_map(|x| x.parse().ok())
        .collect();
    let total: u64 = v.iter().take(8).sum();
    let idle = v.get(3)? + v.get(4)?;
    Some((total - idle, total))
}

/// CPU shares over a stretch of wall time, from readings at its start.
struct CpuClock {
    at: Instant,
    server: Option<u64>,
    clients: Option<u64>,
    machine: Option<(u64, u64)>,
}

impl CpuClock {
    fn start(pid: u32) -> CpuClock {
        CpuClock {
            at: Instant::now(),
            server: process_ticks(&pid.to_string()),
            clients: process_ticks("self"),
            machine: machine_ticks(),
        }
    }

    fn stop(&self, pid: u32) -> Cpu {
        // Linux reports these in USER_HZ, 100 per second.
        let secs = self.at.elapsed().as_secs_f64().max(1e-9);
        let share = |a: Option<u64>, b: Option<u64>| match (a, b) {
            (Some(a), Some(b)) => (b.saturating_sub(a)) as f64 / 100.0 / secs * 100.0,
            _ => f64::NAN,
        };
        let machine = match (self.machine, machine_ticks()) {
            (Some((b0, t0)), Some((b1, t1))) if t1 > t0 => {
                (b1 - b0) as f64 / (t1 - t0) as f64 * 100.0
            }
            _ => f64::NAN,
        };
        Cpu {
            server: share(self.server, process_ticks(&pid.to_string())),
            clients: share(self.clients, process_ticks("self")),
            machine,
        }
    }
}

/// One phase on every client's connection at once (`offset` gives each client's first send);
/// each client's connection back with its figures, in client order.
#[allow(clippy::too_many_arguments)]
async fn phase_all(
    t: &Target,
    conns: Vec<Conn>,
    first: usize,
    count: usize,
    pace: Pace,
    offset: impl Fn(usize) -> Duration,
    sent: &Arc<Sent>,
    deadline: Duration,
) -> Result<Vec<(Conn, Measured)>, String> {
    let start = Instant::now();
    let tasks: Vec<_> = conns
        .into_iter()
        .enumerate()
        .map(|(i, c)| {
            tokio::spawn(phase(
                t.clone(),
                c,
                i,
                first,
                count,
                pace,
                offset(i),
                start,
                sent.clone(),
                deadline,
            ))
        })
        .collect();
    let mut done = Vec::new();
    for task in tasks {
        done.push(task.await.map_err(|e| e.to_string())?);
    }
    Ok(done)
}

/// Runs both phases with `clients` clients on `t`.
async fn run(system: &str, t: Target, clients: usize) -> Result<Row, String> {
    let rate = (MAX_OFFERED / clients as f64).min(10.0);
    let fixed = (rate * FIXED_SECS).ceil() as usize;
    let burst = sustained_total().div_ceil(clients);
    let windows = windows();
    let sent = Arc::new(Sent::new(clients, fixed + windows.len() * burst));
    let mut conns = Vec::new();
    for i in 0..clients {
        conns.push(open(&t, i, clients).await?);
    }
    // Fixed offered load.
    let clock = CpuClock::start(t.pid);
    let interval = Duration::from_secs_f64(1.0 / rate);
    let done = phase_all(
        &t,
        conns,
        0,
        fixed,
        Pace::Every(interval),
        |i| interval.mul_f64(i as f64 / clients as f64),
        &sent,
        Duration::from_secs_f64(FIXED_SECS + 20.0),
    )
    .await?;
    let (mut acks, mut fan, mut missing, mut rejected, mut lost) =
        (Vec::new(), Vec::new(), 0, 0, 0);
    let mut conns = Vec::new();
    for (c, m) in done {
        acks.extend(m.ack_us);
        fan.extend(m.fanout_us);
        missing += m.missing;
        rejected += m.rejected;
        lost += usize::from(m.lost);
        conns.push(c);
    }
    let cpu = clock.stop(t.pid);
    // As fast as it goes, for as long as 250 updates a second would take (at least a minute),
    // once per window; not at all once a connection is lost.
    let deadline = Duration::from_secs((sustained_total() as u64 / 250).max(60));
    let mut sustained: Vec<Sustained> = Vec::new();
    for (k, &window) in windows.iter().enumerate().filter(|_| lost == 0) {
        let done = phase_all(
            &t,
            conns,
            fixed + k * burst,
            burst,
            Pace::Window(window),
            |_| Duration::ZERO,
            &sent,
            deadline,
        )
        .await?;
        let mut done_us = 0u64;
        let (mut missed, mut phase_lost) = (0, 0);
        conns = Vec::new();
        for (c, m) in done {
            // A client still short of another's last update at the deadline held the phase open
            // at least until then: the rate printed is then an upper bound, with how many
            // clients' last updates were missed beside it.
            let complete_us = match m.missing {
                0 => m.complete_us,
                _ => deadline.as_micros() as u64,
            };
            done_us = done_us.max(complete_us);
            missed += m.missing;
            rejected += m.rejected;
            phase_lost += usize::from(m.lost);
            conns.push(c);
        }
        let rate = (clients * burst) as f64 / (done_us.max(1) as f64 / 1e6);
        let best = sustained
            .iter()
            .filter_map(Sustained::rate)
            .fold(0.0, f64::max);
        sustained.push(Sustained {
            window,
            ops_per_sec: rate,
            missed,
            lost: phase_lost,
        });
        // Past the highest rate (or missing updates): more in flight only queues more.
        if missed > 0 || phase_lost > 0 || rate < best {
            break;
        }
    }
    for c in conns {
        let mut ws = c.ws;
        let _ = ws.close(None).await;
    }
    Ok(Row {
        system: system.to_string(),
        clients,
        offered: rate * clients as f64,
        ack: (pct(&mut acks, 0.5), pct(&mut acks, 0.99)),
        fanout: (pct(&mut fan, 0.5), pct(&mut fan, 0.99)),
        missing,
        lost,
        sustained,
        rejected,
        cpu,
    })
}

fn start_ekonte(db: &str) -> Result<(Proc, String), String> {
    start_serve(
        db,
        &["--workers", "0"],
        &[("EKONTE_LIVE_OPS_PER_SECOND", "100000")],
    )
}

async fn ekonte_target(db: &str, clients: usize) -> Result<(Proc, Target), String> {
    let (proc, base) = start_ekonte(db)?;
    let pid = proc.0.id();
    let owner = Session::register(&base, "bench@example.com").await;
    let board = setup_board(&base, &owner, clients).await;
    Ok((
        proc,
        Target {
            kind: Kind::Ekonte,
            url: base,
            cookie: owner.cookie,
            storyboard: board.storyboard,
            panels: board.panels,
            updates: Arc::new(Vec::new()),
            pid,
        },
    ))
}

fn yjs_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../web/tools/yjs-bench")
}

fn yjs_updates(clients: usize, per_client: usize) -> Result<Vec<Vec<Vec<u8>>>, String> {
    // gen.cjs needs yjs itself, so the packages come first.
    install_yjs()?;
    use base64::Engine;
    let out = Command::new("node")
        .arg("gen.cjs")
        .args([
            clients.to_string(),
            per_client.to_string(),
            VALUE_BYTES.to_string(),
        ])
        .current_dir(yjs_dir())
        .output()
        .map_err(|e| format!("node gen.cjs: {e}"))?;
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).to_string());
    }
    let mut updates = vec![Vec::new(); clients];
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let mut parts = line.split(' ');
        let (Some(c), Some(_seq), Some(b)) = (parts.next(), parts.next(), parts.next()) else {
            continue;
        };
        let c: usize = c.parse().map_err(|_| format!("bad line {line}"))?;
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(b)
            .map_err(|e| e.to_string())?;
        updates[c].push(bytes);
    }
    Ok(updates)
}

/// `npm ci` in `web/tools/yjs-bench` on first use (from its lock file).
fn install_yjs() -> Result<(), String> {
    let dir = yjs_dir();
    if !dir.join("node_modules/y-websocket").exists() {
        let ok = Command::new("npm")
            .args([
                "ci",
                "--omit=optional",
                "--no-audit",
                "--no-fund",
                "--loglevel=error",
            ])
            .current_dir(&dir)
            .status()
            .map_err(|e| format!("npm ci: {e}"))?;
        if !ok.success() {
            return Err("npm ci in web/tools/yjs-bench failed".into());
        }
    }
    Ok(())
}

fn start_yjs() -> Result<(Proc, u16), String> {
    install_yjs()?;
    let dir = yjs_dir();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_err(|e| e.to_string())?
        .port();
    let mut child = Command::new("node")
        .arg("node_modules/y-websocket/bin/server.cjs")
        .env("HOST", "127.0.0.1")
        .env("PORT", port.to_string())
        .current_dir(&dir)
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .map_err(|e| format!("node y-websocket: {e}"))?;
    let stdout = child.stdout.take().ok_or("no stdout")?;
    let mut line = String::new();
    BufReader::new(stdout)
        .read_line(&mut line)
        .map_err(|e| e.to_string())?;
    if !line.contains("running at") {
        return Err(format!("y-websocket said {line:?}"));
    }
    Ok((Proc(child), port))
}

/// How late this machine runs a thread that asks to wake in 1 ms, over `secs` seconds of
/// asking again and again with nothing else of the bench running: what the scheduler (and the
/// virtual machine under it) adds to any latency here, for ekonte and y-websocket alike. Returns
/// (p50, p99, p99.9, max) of the lateness in ms and the wakes over 20 ms late.
fn wake_probe(secs: f64) -> (f64, f64, f64, f64, usize) {
    let mut ms = Vec::new();
    let end = Instant::now() + Duration::from_secs_f64(secs);
    while Instant::now() < end {
        let t = Instant::now();
        std::thread::sleep(Duration::from_millis(1));
        ms.push((t.elapsed().as_secs_f64() * 1000.0 - 1.0).max(0.0));
    }
    tail_of(ms)
}

/// A probe's (p50, p99, p99.9, max) in ms and how many of its times were over 20 ms.
fn tail_of(mut ms: Vec<f64>) -> (f64, f64, f64, f64, usize) {
    if ms.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN, f64::NAN, 0);
    }
    let over = ms.iter().filter(|&&x| x > 20.0).count();
    ms.sort_by(f64::total_cmp);
    let at = |p: f64| ms[((ms.len() as f64 * p) as usize).min(ms.len() - 1)];
    (at(0.5), at(0.99), at(0.999), ms[ms.len() - 1], over)
}

/// How long a flush to disk takes on this machine: `fsync` after each 8 KiB append to a file in
/// the folder the SQLite databases are made in, every 2 ms for `secs` seconds (a durable commit
/// waits for one). Returns (p50, p99, p99.9, max) in ms and the flushes over 20 ms.
fn flush_probe(secs: f64) -> Result<(f64, f64, f64, f64, usize), String> {
    use std::io::Write;
    let path = std::env::temp_dir().join(format!("ekonte-flush-probe-{}", std::process::id()));
    let mut f = std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let block = vec![b'x'; 8192];
    let mut ms = Vec::new();
    let end = Instant::now() + Duration::from_secs_f64(secs);
    while Instant::now() < end {
        f.write_all(&block).map_err(|e| e.to_string())?;
        let t = Instant::now();
        f.sync_all().map_err(|e| e.to_string())?;
        ms.push(t.elapsed().as_secs_f64() * 1000.0);
        std::thread::sleep(Duration::from_millis(2));
    }
    drop(f);
    let _ = std::fs::remove_file(&path);
    Ok(tail_of(ms))
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let counts: Vec<usize> = std::env::var("EKONTE_BENCH_CLIENTS")
        .ok()
        .map(|v| v.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![10, 50, 200]);
    let mut rows = Vec::new();
    if std::env::var("EKONTE_TEST_POSTGRES_URL").map_or(true, |v| v.is_empty()) {
        eprintln!("note: EKONTE_TEST_POSTGRES_URL is not set; ekonte on SQLite only");
    }
    for &n in &counts {
        for db in ekonte_store::testing::durable_databases().await {
            let name = format!("ekonte {}", db.backend);
            eprintln!("{name}, {n} clients…");
            match ekonte_target(&db.url, n).await {
                Ok((server, t)) => {
                    match run(&name, t, n).await {
                        Ok(r) => rows.push(r),
                        Err(e) => eprintln!("{name} {n}: {e}"),
                    }
                    drop(server);
                }
                Err(e) => eprintln!("{name}: {e}"),
            }
            ekonte_store::testing::discard(&db.url);
        }
        eprintln!("y-websocket, {n} clients…");
        let rate = (MAX_OFFERED / n as f64).min(10.0);
        let per_client =
            (rate * FIXED_SECS).ceil() as usize + windows().len() * sustained_total().div_ceil(n);
        let yjs = yjs_updates(n, per_client).and_then(|u| Ok((u, start_yjs()?)));
        match yjs {
            Ok((updates, (server, port))) => {
                let t = Target {
                    kind: Kind::Yjs,
                    url: format!("ws://127.0.0.1:{port}/bench-{n}"),
                    cookie: String::new(),
                    storyboard: String::new(),
                    panels: Vec::new(),
                    updates: Arc::new(updates),
                    pid: server.0.id(),
                };
                match run("y-websocket 2.1.0", t, n).await {
                    Ok(r) => rows.push(r),
                    Err(e) => eprintln!("y-websocket {n}: {e}"),
                }
            }
            Err(e) => eprintln!("y-websocket: {e}"),
        }
    }
    let probe = flush_probe(10.0);
    let wake = wake_probe(10.0);
    let windows = windows();
    let list = |v: Vec<String>| v.join(" / ");
    println!(
        "| server | clients | offered ops/s | ack p50 ms | ack p99 ms | fan-out p50 ms | fan-out p99 ms | missed | rejected | sustained ops/s at {} unacked | highest sustained ops/s | server CPU % | clients CPU % | machine busy % |",
        list(windows.iter().map(|w| w.to_string()).collect())
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in &rows {
        let highest = r
            .sustained
            .iter()
            .filter(|s| s.rate().is_some())
            .max_by(|a, b| a.ops_per_sec.total_cmp(&b.ops_per_sec))
            .map_or("-".to_string(), |s| {
                format!("{} (at {})", s.cell(), s.window)
            });
        let missed = match r.lost {
            0 => r.missing.to_string(),
            l => format!("{} ({l} connections lost)", r.missing),
        };
        println!(
            "| {} | {} | {:.0} | {:.1} | {:.1} | {:.1} | {:.1} | {} | {} | {} | {} | {:.0} | {:.0} | {:.0} |",
            r.system,
            r.clients,
            r.offered,
            r.ack.0,
            r.ack.1,
            r.fanout.0,
            r.fanout.1,
            missed,
            r.rejected,
            // A window after the rate fell is not run: "-".
            list(
                (0..windows.len())
                    .map(|k| r.sustained.get(k).map_or("-".to_string(), Sustained::cell))
                    .collect()
            ),
            highest,
            r.cpu.server,
            r.cpu.clients,
            r.cpu.machine,
        );
    }
    match probe {
        Ok((p50, p99, p999, max, spikes)) => println!(
            "\nflush to disk (fsync after an 8 KiB append, every 2 ms for 10 s, in {}): p50 {p50:.2} ms, p99 {p99:.2} ms, p99.9 {p999:.1} ms, max {max:.1} ms; {spikes} over 20 ms",
            std::env::temp_dir().display()
        ),
        Err(e) => eprintln!("flush probe: {e}"),
    }
    let (p50, p99, p999, max, late) = wake;
    println!(
        "wake-up (a thread sleeping 1 ms, again and again for 10 s, nothing else running): late by p50 {p50:.2} ms, p99 {p99:.2} ms, p99.9 {p999:.1} ms, max {max:.1} ms; {late} over 20 ms late"
    );
}
