//! The message board, notifications, progress and mail, black-box: a real server on each backend,
//! and for mail a real SMTP server (mailin-embedded) in this test process with a real worker pool
//! sending through lettre.

use crate::common::{expect, spawn_app_with, spawn_apps, Client, TestApp};
use ekonte_server::ServeSettings;
use ekonte_worker::mail::MailConfig;
use ekonte_worker::{Pool, WorkerConfig};
use serde_json::{json, Value};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// A small stick figure in the panel's drawing space (1280 × 720).
fn figure_strokes() -> Value {
    json!([
        {"points": [[640, 200], [640, 420]]},
        {"points": [[640, 260], [560, 340]]},
        {"points": [[640, 260], [720, 340]]},
        {"points": [[640, 420], [590, 560]]},
        {"points": [[640, 420], [690, 560]]}
    ])
}

/// A project owned by Ann with Bob (editor), Cat (editor) and Dan (viewer); a storyboard with
/// two panels, a character and a figure drawn on the first panel.
struct Scene {
    ann: Client,
    bob: Client,
    cat: Client,
    dan: Client,
    project: String,
    storyboard: String,
    panel: String,
    panel2: String,
}

async fn scene(app: &TestApp) -> Scene {
    let ann = Client::register(app, "ann@example.com", "Ann").await;
    let bob = Client::register(app, "bob@example.com", "Bob").await;
    let cat = Client::register(app, "cat@example.com", "Cat Stevens").await;
    let dan = Client::register(app, "dan@example.com", "Dan").await;
    Client::register(app, "eve@example.com", "Eve").await;
    let project = ann
        .post("/api/v1/projects", json!({"name": "Film"}))
        .await
        .field("id");
    for (email, role) in [
        ("bob@example.com", "editor"),
        ("cat@example.com", "editor"),
        ("dan@example.com", "viewer"),
    ] {
        ann.add_member(&project, email, role).await;
    }
    let storyboard = ann
        .post(
            &format!("/api/v1/projects/{project}/storyboards"),
            json!({"title": "Chase"}),
        )
        .await
        .field("id");
    let panel = ann
        .post(
            &format!("/api/v1/storyboards/{storyboard}/panels"),
            json!({}),
        )
        .await
        .field("id");
    let panel2 = ann
        .post(
            &format!("/api/v1/storyboards/{storyboard}/panels"),
            json!({}),
        )
        .await
        .field("id");
    let character = ann
        .post(
            &format!("/api/v1/projects/{project}/characters"),
            json!({"name": "Hero", "color": "#0044ff"}),
        )
        .await
        .field("id");
    // Through the store, so no estimation job is started.
    app.store
        .put_figure(&panel, &character, &figure_strokes())
        .await
        .unwrap();
    Scene {
        ann,
        bob,
        cat,
        dan,
        project,
        storyboard,
        panel,
        panel2,
    }
}

#[tokio::test]
async fn progress_is_derived_and_counted_per_status() {
    for app in spawn_apps().await {
        let b = app.backend;
        let s = scene(&app).await;
        let p = s
            .ann
            .get(&format!("/api/v1/panels/{}/progress", s.panel))
            .await;
        expect(&p, 200, b);
        assert_eq!(p.body["drawing"], true, "{b}: {}", p.body);
        assert_eq!(p.body["pose"], false, "{b}: {}", p.body);
        assert_eq!(p.body["motion"], false, "{b}: {}", p.body);
        assert_eq!(p.body["model"], true, "{b}: {}", p.body);
        assert!(
            p.body["status"]["color"].as_str().is_some(),
            "{b}: {}",
            p.body
        );
        let empty = s
            .ann
            .get(&format!("/api/v1/panels/{}/progress", s.panel2))
            .await;
        assert_eq!(empty.body["drawing"], false, "{b}");
        assert_eq!(empty.body["model"], false, "{b}");

        // Move the second panel to another status; the summary counts both.
        let statuses = s
            .ann
            .get(&format!("/api/v1/projects/{}/statuses", s.project))
            .await;
        let list = statuses.body["items"]
            .as_array()
            .cloned()
            .unwrap_or_else(|| statuses.body.as_array().cloned().unwrap_or_default());
        let other = list
            .iter()
            .find(|x| x["is_default"] == false)
            .expect("a second status")["id"]
            .as_str()
            .unwrap()
            .to_string();
        let moved = s
            .ann
            .put(
                &format!("/api/v1/panels/{}/status", s.panel2),
                json!({"status_id": other}),
            )
            .await;
        expect(&moved, 200, b);
        let sum = s
            .dan
            .get(&format!("/api/v1/storyboards/{}/progress", s.storyboard))
            .await;
        expect(&sum, 200, b);
        assert_eq!(sum.body["panels"], 2, "{b}: {}", sum.body);
        assert_eq!(sum.body["drawing"], 1);
        assert_eq!(sum.body["model"], 1);
        assert_eq!(sum.body["pose"], 0);
        let counts = sum.body["statuses"].as_array().unwrap();
        assert_eq!(counts.len(), list.len(), "every status is listed");
        let total: i64 = counts.iter().map(|c| c["count"].as_i64().unwrap()).sum();
        assert_eq!(total, 2);
        let of_other = counts.iter().find(|c| c["status_id"] == other).unwrap();
        assert_eq!(of_other["count"], 1);
        assert!(of_other["color"].as_str().unwrap().starts_with('#'));

        // A stored pose and a generated storyboard motion show up.
        let fig = app.store.list_figures(&s.panel).await.unwrap().remove(0);
        let rest = ekonte_motion::Skeleton::standard().rest_positions();
        let alt = json!({"joints": rest, "score": 1.0});
        app.store
            .set_figure_pose(&s.panel, &fig.character_id, &alt, &json!([alt]))
            .await
            .unwrap();
        let motion = ekonte_motion::timeline::StoryboardMotion {
            fps: 24.0,
            frames: 1,
            characters: vec![],
        };
        app.store
            .put_generated_motion(&s.storyboard, None, "job", 1, &motion)
            .await
            .unwrap();
        let p = s
            .ann
            .get(&format!("/api/v1/panels/{}/progress", s.panel))
            .await;
        assert_eq!(p.body["pose"], true, "{b}: {}", p.body);
        assert_eq!(p.body["motion"], true, "{b}: {}", p.body);
    }
}

#[tokio::test]
async fn board_threads_mentions_and_inbox() {
    for app in spawn_apps().await {
        let b = app.backend;
        let s = scene(&app).await;
        let board = format!("/api/v1/storyboards/{}/messages", s.storyboard);
        let script = "Fix the arm @bob, and @nobody <script>alert(1)</script>";
        let m = s
            .ann
            .post(
                &board,
                json!({"body": script, "panel_id": s.panel, "frame": 12,
                       "annotation": [{"points": [[100, 100], [300, 200]]}]}),
            )
            .await;
        expect(&m, 201, b);
        // Stored as text, exactly; the unknown mention stays text and notifies nobody.
        assert_eq!(m.body["body"], script);
        let bob_id = s.bob.user_id.clone().unwrap();
        assert_eq!(m.body["mentions"], json!([bob_id]));
        assert_eq!(m.body["notified"], json!([bob_id]));
        assert_eq!(m.body["frame"], 12);
        let root = m.field("id");
        // No SMTP server: Bob's mail waits in the outbox, visible to its sender and the owners.
        assert_eq!(m.body["mail"][0]["state"], "queued", "{b}: {}", m.body);
        let out = s
            .ann
            .get(&format!("/api/v1/projects/{}/outbox", s.project))
            .await;
        expect(&out, 200, b);
        assert_eq!(out.body["items"].as_array().unwrap().len(), 1);
        assert_eq!(out.body["items"][0]["to_email"], "bob@example.com");
        let theirs = s
            .dan
            .get(&format!("/api/v1/projects/{}/outbox", s.project))
            .await;
        assert_eq!(
            theirs.body["items"],
            json!([]),
            "{b}: a viewer sees none of it"
        );

        let unread = s.bob.get("/api/v1/notifications/unread-count").await;
        assert_eq!(unread.body["unread"], 1, "{b}: {}", unread.body);
        let inbox = s.bob.get("/api/v1/notifications?unread=true").await;
        assert_eq!(inbox.body["items"][0]["reason"], "mention");
        assert_eq!(inbox.body["items"][0]["message"]["body"], script);
        assert_eq!(
            s.cat.get("/api/v1/notifications/unread-count").await.body["unread"],
            0
        );

        // Bob replies: Ann, who started the thread, is told.
        let r = s
            .bob
            .post(&board, json!({"body": "On it", "parent_id": root}))
            .await;
        expect(&r, 201, b);
        assert_eq!(r.body["parent_id"], root.as_str());
        assert_eq!(r.body["notified"], json!([s.ann.user_id.clone().unwrap()]));
        // A reply to the reply joins the same thread.
        let rr = s
            .cat
            .post(
                &board,
                json!({"body": "Me too", "parent_id": r.field("id")}),
            )
            .await;
        assert_eq!(rr.body["parent_id"], root.as_str());
        let thread = s.dan.get(&format!("{board}?thread_id={root}")).await;
        assert_eq!(thread.body["items"].as_array().unwrap().len(), 3);
        let on_panel = s.dan.get(&format!("{board}?panel_id={}", s.panel2)).await;
        assert_eq!(on_panel.body["items"], json!([]));
        let inbox = s.ann.get("/api/v1/notifications").await;
        let reasons: Vec<&str> = inbox.body["items"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n["reason"].as_str().unwrap())
            .collect();
        assert_eq!(reasons, vec!["reply", "reply"], "{b}");

        // Only the author edits or deletes.
        let path = format!("/api/v1/messages/{root}");
        expect(
            &s.bob.patch(&path, json!({"body": "mine now"})).await,
            403,
            b,
        );
        expect(&s.bob.delete(&path).await, 403, b);
        let e = s
            .ann
            .patch(&path, json!({"body": "Fix the left arm @Bob"}))
            .await;
        expect(&e, 200, b);
        assert!(e.body["edited_at"].is_string());
        // An edit that mentions someone new tells them, and only them.
        let e = s
            .ann
            .patch(&path, json!({"body": "Fix the left arm @Bob, @CatStevens"}))
            .await;
        expect(&e, 200, b);
        assert_eq!(e.body["mentions"].as_array().unwrap().len(), 2);
        assert_eq!(
            s.cat.get("/api/v1/notifications/unread-count").await.body["unread"],
            1,
            "{b}"
        );
        assert_eq!(
            s.bob.get("/api/v1/notifications/unread-count").await.body["unread"],
            1,
            "{b}"
        );

        // Resolve and reopen (from a reply: the thread's root changes).
        let res = s
            .bob
            .post(
                &format!("/api/v1/messages/{}/resolve", r.field("id")),
                json!({}),
            )
            .await;
        expect(&res, 200, b);
        assert_eq!(res.body["id"], root.as_str());
        assert!(res.body["resolved_at"].is_string());
        let reo = s.ann.post(&format!("{path}/reopen"), json!({})).await;
        assert!(reo.body["resolved_at"].is_null());

        // Mark read.
        let mr = s.bob.post("/api/v1/notifications/read", json!({})).await;
        expect(&mr, 200, b);
        assert_eq!(mr.body["marked"], 1);
        assert_eq!(mr.body["unread"], 0);

        // Bad input.
        let huge = "x".repeat(5 * 1024 * 1024);
        expect(&s.ann.post(&board, json!({"body": huge})).await, 413, b);
        let long = "x".repeat(10_001);
        let r = s.ann.post(&board, json!({"body": long})).await;
        expect(&r, 422, b);
        assert_eq!(r.body["error"]["details"]["field"], "body");
        let r = s
            .ann
            .post(
                &board,
                json!({"body": "x", "annotation": [{"points": [[1]]}]}),
            )
            .await;
        expect(&r, 422, b);
        assert_eq!(
            r.body["error"]["details"]["field"], "annotation[0].points[0]",
            "{b}: {}",
            r.body
        );
        expect(&s.ann.post(&board, json!({"body": "  "})).await, 422, b);
        expect(&s.dan.post(&board, json!({"body": "viewer"})).await, 403, b);
        let other_sb = s
            .ann
            .post(
                &format!("/api/v1/projects/{}/storyboards", s.project),
                json!({"title": "Other"}),
            )
            .await
            .field("id");
        let r = s
            .ann
            .post(
                &format!("/api/v1/storyboards/{other_sb}/messages"),
                json!({"body": "wrong panel", "panel_id": s.panel}),
            )
            .await;
        expect(&r, 422, b);
        let r = s
            .ann
            .post(&format!("{path}/mail"), json!({"to": ["eve@example.com"]}))
            .await;
        expect(&r, 422, b);
        assert_eq!(r.body["error"]["details"]["field"], "to[0]");
        let r = s
            .ann
            .post(&format!("{path}/mail"), json!({"to": ["nobody-at-all"]}))
            .await;
        expect(&r, 422, b);

        // Deleting keeps the thread, empties the message.
        expect(&s.ann.delete(&path).await, 204, b);
        let gone = s.bob.get(&path).await;
        expect(&gone, 200, b);
        assert_eq!(gone.body["body"], "");
        assert!(gone.body["deleted_at"].is_string());
        expect(&s.ann.delete(&path).await, 404, b);
        assert_eq!(
            s.dan.get(&format!("{board}?thread_id={root}")).await.body["items"]
                .as_array()
                .unwrap()
                .len(),
            3
        );
    }
}

// --- mail ---

/// One mail as the SMTP server received it.
#[derive(Clone, Debug)]
struct Received {
    to: Vec<String>,
    raw: Vec<u8>,
}

/// An SMTP handler that keeps every mail it accepts.
#[derive(Clone, Default)]
struct Catcher {
    got: Arc<Mutex<Vec<Received>>>,
    to: Vec<String>,
    buf: Vec<u8>,
}

impl mailin_embedded::Handler for Catcher {
    fn data_start(
        &mut self,
        _domain: &str,
        _from: &str,
        _is8bit: bool,
        to: &[String],
    ) -> mailin_embedded::Response {
        self.to = to.to_vec();
        self.buf.clear();
        mailin_embedded::response::OK
    }

    fn data(&mut self, buf: &[u8]) -> std::io::Result<()> {
        self.buf.extend_from_slice(buf);
        Ok(())
    }

    fn data_end(&mut self) -> mailin_embedded::Response {
        let mail = Received {
            to: std::mem::take(&mut self.to),
            raw: std::mem::take(&mut self.buf),
        };
        self.got.lock().unwrap().push(mail);
        mailin_embedded::response::OK
    }
}

/// Starts a real SMTP server on an ephemeral port; returns its address and its mailbag.
fn smtp_server() -> (SocketAddr, Arc<Mutex<Vec<Received>>>) {
    let catcher = Catcher::default();
    let got = catcher.got.clone();
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind smtp");
    let addr = listener.local_addr().unwrap();
    let mut server = mailin_embedded::Server::new(catcher);
    server
        .with_name("localhost")
        .with_ssl(mailin_embedded::SslConfig::None)
        .expect("no tls")
        .with_tcp_listener(listener);
    std::thread::spawn(move || {
        if let Err(e) = server.serve() {
            eprintln!("the test SMTP server stopped: {e}");
        }
    });
    (addr, got)
}

/// A TCP relay to the SMTP server that can be taken down (its port then refuses connections,
/// as a stopped server's does) and brought back on the same port.
struct Relay {
    addr: SocketAddr,
    to: SocketAddr,
    task: Option<tokio::task::JoinHandle<()>>,
}

impl Relay {
    async fn start(to: SocketAddr) -> Relay {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let mut r = Relay {
            addr,
            to,
            task: None,
        };
        r.task = Some(Self::serve(listener, to));
        r
    }

    fn serve(listener: tokio::net::TcpListener, to: SocketAddr) -> tokio::task::JoinHandle<()> {
        tokio::spawn(async move {
            while let Ok((mut inbound, _)) = listener.accept().await {
                tokio::spawn(async move {
                    if let Ok(mut out) = tokio::net::TcpStream::connect(to).await {
                        let _ = tokio::io::copy_bidirectional(&mut inbound, &mut out).await;
                    }
                });
            }
        })
    }

    async fn stop(&mut self) {
        if let Some(t) = self.task.take() {
            t.abort();
            let _ = t.await;
        }
    }

    async fn resume(&mut self) {
        let listener = tokio::net::TcpListener::bind(self.addr)
            .await
            .expect("rebind relay");
        self.task = Some(Self::serve(listener, self.to));
    }
}

fn worker_config() -> WorkerConfig {
    WorkerConfig {
        concurrency: 2,
        lease: Duration::from_secs(10),
        poll: Duration::from_millis(20),
        backoff_base: Duration::from_millis(100),
    }
}

/// An app whose server and worker pool send mail through `smtp`.
async fn mail_app(backend: &'static str, url: &str, smtp: SocketAddr) -> (TestApp, Pool) {
    let smtp_url = format!("smtp://{smtp}");
    let mut settings = ServeSettings::for_database(url);
    settings.smtp = Some(smtp_url.clone());
    settings.public_url = "http://ekonte.test".into();
    let app = spawn_app_with(backend, url, settings).await;
    let mail = MailConfig {
        smtp_url,
        from: "ekonte <ekonte@example.com>".into(),
        timeout: Duration::from_secs(5),
    };
    let pool = Pool::start(
        app.store.clone(),
        ekonte_worker::kinds::registry_with_mail(Default::default(), Some(mail)),
        worker_config(),
    );
    (app, pool)
}

/// Waits (bounded) until every outbox row of the project is sent; returns the rows.
async fn wait_all_sent(
    app: &TestApp,
    project: &str,
    n: usize,
) -> Vec<ekonte_store::messages::OutboxMail> {
    for _ in 0..600 {
        let rows = app
            .store
            .list_outbox(project, None, 200, None)
            .await
            .unwrap()
            .items;
        if rows.len() == n && rows.iter().all(|r| r.state == "sent") {
            return rows;
        }
        assert!(
            rows.iter().all(|r| r.state != "failed"),
            "{}: a mail failed: {rows:?}",
            app.backend
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!(
        "{}: mail not sent in time: {:?}",
        app.backend,
        app.store
            .list_outbox(project, None, 200, None)
            .await
            .unwrap()
            .items
    );
}

/// The parts of a received mail a test looks at.
struct Parsed {
    subject: String,
    message_id: String,
    text: String,
    png: Option<Vec<u8>>,
}

fn parse(raw: &[u8]) -> Parsed {
    use mailparse::MailHeaderMap;
    let mail = mailparse::parse_mail(raw).expect("a parsable mail");
    let subject = mail.headers.get_first_value("Subject").unwrap_or_default();
    let message_id = mail
        .headers
        .get_first_value("Message-ID")
        .unwrap_or_default();
    let mut text = String::new();
    let mut png = None;
    for part in mail.parts() {
        match part.ctype.mimetype.as_str() {
            "text/plain" => text = part.get_body().expect("text body"),
            "image/png" => png = Some(part.get_body_raw().expect("png body")),
            _ => {}
        }
    }
    Parsed {
        subject,
        message_id,
        text,
        png,
    }
}

/// Decodes a PNG; returns its size and how many pixels are not white.
fn png_ink(bytes: &[u8]) -> (u32, u32, usize, bool) {
    let dec = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = dec.read_info().expect("png header");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("png frame");
    let px: Vec<&[u8]> = buf[..info.buffer_size()].chunks(3).collect();
    let ink = px
        .iter()
        .filter(|p| p[0] < 250 || p[1] < 250 || p[2] < 250)
        .count();
    // The annotation's red and the character's blue are both there.
    let red = px.iter().any(|p| p[0] > 200 && p[1] < 60 && p[2] < 60);
    let blue = px.iter().any(|p| p == &[0u8, 0x44, 0xff].as_slice());
    (info.width, info.height, ink, red && blue)
}

#[tokio::test]
async fn mail_arrives_with_the_panel_and_mentions_mail_only_the_mentioned() {
    let (smtp, got) = smtp_server();
    for db in ekonte_store::testing::fresh_databases().await {
        got.lock().unwrap().clear();
        let (app, pool) = mail_app(db.backend, &db.url, smtp).await;
        let b = app.backend;
        let s = scene(&app).await;
        // Dan wants no mail; he is mentioned too, and gets only the notification.
        expect(
            &s.dan
                .patch("/api/v1/auth/me", json!({"mail_pref": "never"}))
                .await,
            200,
            b,
        );
        let board = format!("/api/v1/storyboards/{}/messages", s.storyboard);
        let m = s
            .ann
            .post(
                &board,
                json!({"body": "@Bob the arm <b>needs</b> work, @dan see too",
                       "panel_id": s.panel,
                       "annotation": [{"points": [[200, 150], [500, 300], [800, 150]]}]}),
            )
            .await;
        expect(&m, 201, b);
        assert_eq!(
            m.body["notified"].as_array().unwrap().len(),
            2,
            "{b}: {}",
            m.body
        );
        let rows = wait_all_sent(&app, &s.project, 1).await;
        let mails = got.lock().unwrap().clone();
        assert_eq!(mails.len(), 1, "{b}: only Bob is mailed");
        assert_eq!(mails[0].to, vec!["bob@example.com".to_string()]);
        let p = parse(&mails[0].raw);
        assert_eq!(
            p.subject, "Ann mentioned you on \u{201c}Chase\u{201d}",
            "{b}"
        );
        assert!(
            p.text.contains("@Bob the arm <b>needs</b> work"),
            "{b}: {}",
            p.text
        );
        assert!(p.text.contains("Ann wrote"), "{b}: {}", p.text);
        let link = format!(
            "http://ekonte.test/storyboards/{}/panels/{}",
            s.storyboard, s.panel
        );
        assert!(p.text.contains(&link), "{b}: {}", p.text);
        assert_eq!(p.message_id, rows[0].smtp_message_id);
        let (w, h, ink, colours) = png_ink(&p.png.expect("a PNG attachment"));
        assert_eq!((w, h), (640, 360));
        assert!(
            ink > 500,
            "{b}: the picture is not blank ({ink} inked pixels)"
        );
        assert!(colours, "{b}: the figure and the annotation are both drawn");
        assert_eq!(
            s.dan.get("/api/v1/notifications/unread-count").await.body["unread"],
            1
        );

        // Ann mails the message to two chosen members (one by e-mail address).
        let r = s
            .ann
            .post(
                &format!("/api/v1/messages/{}/mail", m.field("id")),
                json!({"to": [s.cat.user_id.clone().unwrap(), "DAN@example.com"]}),
            )
            .await;
        expect(&r, 202, b);
        wait_all_sent(&app, &s.project, 3).await;
        let mails = got.lock().unwrap().clone();
        assert_eq!(mails.len(), 3, "{b}");
        let mut to: Vec<String> = mails[1..].iter().flat_map(|m| m.to.clone()).collect();
        to.sort();
        assert_eq!(to, vec!["cat@example.com", "dan@example.com"]);
        for m in &mails[1..] {
            let p = parse(&m.raw);
            assert_eq!(p.subject, "Ann sent you a message on \u{201c}Chase\u{201d}");
            assert!(p.png.is_some());
        }

        // Cat wants a daily digest: a mention queues no mail, the digest run gathers it.
        let me = s
            .cat
            .patch("/api/v1/auth/me", json!({"mail_pref": "daily"}))
            .await;
        expect(&me, 200, b);
        let m2 = s
            .bob
            .post(&board, json!({"body": "@cat please check the timing"}))
            .await;
        expect(&m2, 201, b);
        assert_eq!(m2.body["mail"], json!([]), "{b}: {}", m2.body);
        let digest = format!("/api/v1/projects/{}/mail/digest", s.project);
        expect(&s.bob.post(&digest, json!({})).await, 403, b);
        let d = s.ann.post(&digest, json!({})).await;
        expect(&d, 202, b);
        let dj = s.ann.wait_job(&d.field("id")).await;
        assert_eq!(dj["state"], "succeeded", "{b}: {dj}");
        assert_eq!(
            dj["result"]["digests"].as_array().map(Vec::len),
            Some(1),
            "{b}: {dj}"
        );
        wait_all_sent(&app, &s.project, 4).await;
        let mails = got.lock().unwrap().clone();
        assert_eq!(mails.len(), 4, "{b}");
        assert_eq!(mails[3].to, vec!["cat@example.com".to_string()]);
        let p = parse(&mails[3].raw);
        assert_eq!(
            p.subject, "Your ekonte digest: 1 on \u{201c}Film\u{201d}",
            "{b}"
        );
        assert!(p.text.contains("Bob mentioned you"), "{b}: {}", p.text);
        assert!(
            p.text.contains("@cat please check the timing"),
            "{b}: {}",
            p.text
        );
        // A second run finds nothing new to send.
        let again = s.ann.post(&digest, json!({})).await;
        expect(&again, 202, b);
        let job = s.ann.wait_job(&again.field("id")).await;
        assert_eq!(job["state"], "succeeded", "{b}: {job}");
        assert_eq!(job["result"]["digests"], json!([]), "{b}: {job}");
        assert_eq!(got.lock().unwrap().len(), 4);

        // The daily schedule queues the same job for every project with a daily member, and it
        // sends nothing a digest already carried.
        let daily = app
            .store
            .projects_with_daily_members()
            .await
            .expect("daily members");
        assert_eq!(daily, vec![s.project.clone()], "{b}");
        let queued = ekonte_worker::digest::queue_daily_digests(&app.store, "http://127.0.0.1")
            .await
            .expect("digests queued");
        assert_eq!(queued, 1, "{b}");
        let jobs = s
            .ann
            .get(&format!("/api/v1/projects/{}/jobs?limit=200", s.project))
            .await;
        let by_hand = [d.field("id"), again.field("id")];
        let scheduled: Vec<String> = jobs.body["items"]
            .as_array()
            .map(|items| {
                items
                    .iter()
                    .filter(|j| j["kind"] == "mail.digest")
                    .map(|j| j["id"].as_str().unwrap_or_default().to_string())
                    .filter(|id| !by_hand.contains(id))
                    .collect()
            })
            .unwrap_or_default();
        assert_eq!(scheduled.len(), 1, "{b}: {}", jobs.body);
        let scheduled = &scheduled[0];
        let job = s.ann.wait_job(scheduled).await;
        assert_eq!(job["state"], "succeeded", "{b}: {job}");
        assert_eq!(got.lock().unwrap().len(), 4, "{b}");
        pool.shutdown(Duration::from_secs(2)).await;
    }
}

#[tokio::test]
async fn every_queued_mail_arrives_once_after_an_smtp_outage() {
    let (smtp, got) = smtp_server();
    for db in ekonte_store::testing::fresh_databases().await {
        got.lock().unwrap().clear();
        let mut relay = Relay::start(smtp).await;
        let (app, pool) = mail_app(db.backend, &db.url, relay.addr).await;
        let b = app.backend;
        let s = scene(&app).await;
        let board = format!("/api/v1/storyboards/{}/messages", s.storyboard);
        let first = s.ann.post(&board, json!({"body": "hello @bob"})).await;
        expect(&first, 201, b);
        wait_all_sent(&app, &s.project, 1).await;

        relay.stop().await;
        let m = s
            .bob
            .post(
                &board,
                json!({"body": "while it is down", "panel_id": s.panel}),
            )
            .await;
        expect(&m, 201, b);
        let path = format!("/api/v1/messages/{}/mail", m.field("id"));
        let r = s
            .bob
            .post(
                &path,
                json!({"to": ["ann@example.com", "cat@example.com", "dan@example.com"]}),
            )
            .await;
        expect(&r, 202, b);
        let reply = s
            .cat
            .post(
                &board,
                json!({"body": "reply", "parent_id": first.field("id")}),
            )
            .await;
        expect(&reply, 201, b);
        // Every queued mail has been tried and failed at least twice, and is still queued.
        let mut tried = false;
        for _ in 0..400 {
            let rows = app
                .store
                .list_outbox(&s.project, None, 200, None)
                .await
                .unwrap()
                .items;
            let waiting: Vec<_> = rows.iter().filter(|r| r.state != "sent").collect();
            if waiting.len() == 4
                && waiting
                    .iter()
                    .all(|r| r.attempts >= 2 && r.last_error.is_some() && r.state == "queued")
            {
                tried = true;
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        assert!(
            tried,
            "{b}: the mail was not retried while the server was down"
        );
        assert_eq!(
            got.lock().unwrap().len(),
            1,
            "{b}: nothing got through the outage"
        );

        relay.resume().await;
        let rows = wait_all_sent(&app, &s.project, 5).await;
        // Give a duplicate every chance to show up before counting.
        tokio::time::sleep(Duration::from_millis(500)).await;
        let mails = got.lock().unwrap().clone();
        assert_eq!(mails.len(), 5, "{b}: each mail arrives exactly once");
        let mut ids: Vec<String> = mails.iter().map(|m| parse(&m.raw).message_id).collect();
        ids.sort();
        let mut expected: Vec<String> = rows.iter().map(|r| r.smtp_message_id.clone()).collect();
        expected.sort();
        assert_eq!(ids, expected, "{b}");
        relay.stop().await;
        pool.shutdown(Duration::from_secs(2)).await;
    }
}
