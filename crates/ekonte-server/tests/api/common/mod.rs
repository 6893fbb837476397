//! Black-box test harness: a real server on 127.0.0.1:0 against a fresh database, and an HTTP
//! client that acts as one signed-in person (session cookie + CSRF header) or one API token.

#![allow(dead_code)]

pub mod ws;

use ekonte_server::{AppState, ServeSettings};
use ekonte_store::Store;
use reqwest::{Method, StatusCode};
use serde_json::{json, Value};

pub struct TestApp {
    pub base: String,
    pub store: Store,
    /// The app's motion libraries (empty until a test stores the built-in one).
    pub libraries: ekonte_store::motion::LibraryCache,
    pub backend: &'static str,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    /// The database made for this app alone, removed with it (after the server stopped).
    owned_db: Option<ekonte_store::testing::TestDb>,
}

impl Drop for TestApp {
    fn drop(&mut self) {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
    }
}

/// Starts the real router on an ephemeral port against `url`.
pub async fn spawn_app(backend: &'static str, url: &str) -> TestApp {
    spawn_app_with(backend, url, ServeSettings::for_database(url)).await
}

/// Starts the real router with the given settings (e.g. an SMTP server for mail).
pub async fn spawn_app_with(backend: &'static str, url: &str, settings: ServeSettings) -> TestApp {
    let store = Store::connect(url)
        .await
        .unwrap_or_else(|e| panic!("{backend}: {e}"));
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let addr = listener.local_addr().expect("addr");
    let libraries = ekonte_store::motion::LibraryCache::default();
    let state = AppState::new(store.clone(), settings).with_libraries(libraries.clone());
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(async move {
        let _ = ekonte_server::serve(listener, state, async move {
            let _ = rx.await;
        })
        .await;
    });
    TestApp {
        base: format!("http://{addr}"),
        store,
        libraries,
        backend,
        shutdown: Some(tx),
        owned_db: None,
    }
}

/// One app per available backend (SQLite always; PostgreSQL when configured, always in CI).
pub async fn spawn_apps() -> Vec<TestApp> {
    let mut apps = Vec::new();
    for db in ekonte_store::testing::fresh_databases().await {
        let mut app = spawn_app(db.backend, &db.url).await;
        app.owned_db = Some(db);
        apps.push(app);
    }
    apps
}

/// How a client proves who it is.
#[derive(Clone, Debug)]
pub enum Auth {
    Anonymous,
    Session { cookie: String, csrf: String },
    Bearer(String),
}

#[derive(Clone)]
pub struct Client {
    pub base: String,
    pub auth: Auth,
    pub user_id: Option<String>,
    http: reqwest::Client,
}

pub struct Resp {
    pub status: StatusCode,
    pub body: Value,
}

impl Resp {
    pub fn field(&self, f: &str) -> String {
        self.body[f]
            .as_str()
            .unwrap_or_else(|| panic!("no string field {f} in {}", self.body))
            .to_string()
    }
}

impl Client {
    pub fn anonymous(app: &TestApp) -> Client {
        Client {
            base: app.base.clone(),
            auth: Auth::Anonymous,
            user_id: None,
            http: reqwest::Client::new(),
        }
    }

    pub fn with_auth(&self, auth: Auth) -> Client {
        Client {
            auth,
            user_id: self.user_id.clone(),
            ..self.clone()
        }
    }

    /// Registers an account and returns a client signed in as it.
    pub async fn register(app: &TestApp, email: &str, name: &str) -> Client {
        let anon = Client::anonymous(app);
        let r = anon
            .raw(
                Method::POST,
                "/api/v1/auth/register",
                Some(json!({"email": email, "name": name, "password": "password123"}).to_string()),
            )
            .await;
        assert_eq!(r.0, StatusCode::CREATED, "register {email}: {}", r.1);
        anon.session_from(r.2, r.1)
    }

    pub async fn login(app: &TestApp, email: &str, password: &str) -> Result<Client, Resp> {
        let anon = Client::anonymous(app);
        let r = anon
            .raw(
                Method::POST,
                "/api/v1/auth/login",
                Some(json!({"email": email, "password": password}).to_string()),
            )
            .await;
        if r.0 != StatusCode::OK {
            return Err(Resp {
                status: r.0,
                body: r.1,
            });
        }
        Ok(anon.session_from(r.2, r.1))
    }

    fn session_from(&self, headers: reqwest::header::HeaderMap, body: Value) -> Client {
        let cookie = headers
            .get_all(reqwest::header::SET_COOKIE)
            .iter()
            .filter_map(|v| v.to_str().ok())
            .find(|c| c.starts_with("ekonte_session="))
            .expect("session cookie")
            .to_string();
        assert!(
            cookie.contains("HttpOnly") && cookie.contains("SameSite=Lax"),
            "{cookie}"
        );
        let cookie = cookie.split(';').next().unwrap_or_default().to_string();
        let csrf = body["csrf_token"].as_str().expect("csrf_token").to_string();
        let user_id = body["user"]["id"].as_str().map(str::to_string);
        Client {
            auth: Auth::Session { cookie, csrf },
            user_id,
            ..self.clone()
        }
    }

    async fn raw(
        &self,
        method: Method,
        path: &str,
        body: Option<String>,
    ) -> (StatusCode, Value, reqwest::header::HeaderMap) {
        let mut req = self.http.request(method, format!("{}{}", self.base, path));
        match &self.auth {
            Auth::Anonymous => {}
            Auth::Session { cookie, csrf } => {
                req = req.header("cookie", cookie).header("x-csrf-token", csrf);
            }
            Auth::Bearer(t) => req = req.bearer_auth(t),
        }
        if let Some(b) = body {
            req = req.header("content-type", "application/json").body(b);
        }
        let resp = req
            .send()
            .await
            .unwrap_or_else(|e| panic!("request to {path} failed: {e}"));
        let status = resp.status();
        let headers = resp.headers().clone();
        let text = resp.text().await.unwrap_or_default();
        let body = if text.is_empty() {
            Value::Null
        } else {
            serde_json::from_str(&text).unwrap_or(Value::String(text))
        };
        (status, body, headers)
    }

    pub async fn send(&self, method: Method, path: &str, body: Option<Value>) -> Resp {
        let (status, body, _) = self.raw(method, path, body.map(|b| b.to_string())).await;
        Resp { status, body }
    }

    pub async fn send_text(&self, method: Method, path: &str, body: &str) -> Resp {
        let (status, body, _) = self.raw(method, path, Some(body.to_string())).await;
        Resp { status, body }
    }

    /// Uploads one file as the `file` part of a multipart form.
    pub async fn send_file(&self, path: &str, name: &str, content: String) -> Resp {
        let part = reqwest::multipart::Part::text(content).file_name(name.to_string());
        let form = reqwest::multipart::Form::new().part("file", part);
        let mut req = self
            .http
            .post(format!("{}{}", self.base, path))
            .multipart(form);
        match &self.auth {
            Auth::Anonymous => {}
            Auth::Session { cookie, csrf } => {
                req = req.header("cookie", cookie).header("x-csrf-token", csrf)
            }
            Auth::Bearer(t) => req = req.bearer_auth(t),
        }
        let resp = req
            .send()
            .await
            .unwrap_or_else(|e| panic!("upload to {path} failed: {e}"));
        let status = resp.status();
        let text = resp.text().await.unwrap_or_default();
        let body = if text.is_empty() {
            Value::Null
        } else {
            serde_json::from_str(&text).unwrap_or(Value::String(text))
        };
        Resp { status, body }
    }

    /// Waits (at most a minute) until a job has ended; returns it.
    pub async fn wait_job(&self, id: &str) -> Value {
        for _ in 0..1200 {
            let r = self.get(&format!("/api/v1/jobs/{id}")).await;
            if ["succeeded", "failed", "cancelled"]
                .contains(&r.body["state"].as_str().unwrap_or(""))
            {
                return r.body;
            }
            tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        }
        panic!("job {id} did not end within a minute");
    }

    pub async fn get(&self, path: &str) -> Resp {
        self.send(Method::GET, path, None).await
    }

    pub async fn post(&self, path: &str, body: Value) -> Resp {
        self.send(Method::POST, path, Some(body)).await
    }

    pub async fn patch(&self, path: &str, body: Value) -> Resp {
        self.send(Method::PATCH, path, Some(body)).await
    }

    pub async fn put(&self, path: &str, body: Value) -> Resp {
        self.send(Method::PUT, path, Some(body)).await
    }

    pub async fn delete(&self, path: &str) -> Resp {
        self.send(Method::DELETE, path, None).await
    }

    /// Adds a member to a project by e-mail, with a role (this client must own the project).
    pub async fn add_member(&self, project: &str, email: &str, role: &str) {
        let r = self
            .post(
                &format!("/api/v1/projects/{project}/members"),
                json!({"email": email, "role": role}),
            )
            .await;
        expect(&r, 201, email);
    }
}

/// Asserts a response's status, showing the body when it differs.
#[track_caller]
pub fn expect(r: &Resp, status: u16, what: &str) {
    assert_eq!(r.status.as_u16(), status, "{what}: {}", r.body);
}

impl Client {
    /// A registration expected to fail.
    pub async fn register_err(app: &TestApp, email: &str) -> Resp {
        Client::anonymous(app)
            .post(
                "/api/v1/auth/register",
                json!({"email": email, "name": "X", "password": "password123"}),
            )
            .await
    }
}

/// A project with a character, a storyboard and a panel; returns (project, character, storyboard, panel).
pub async fn board(ann: &Client) -> (String, String, String, String) {
    let pid = ann
        .post("/api/v1/projects", json!({"name": "P"}))
        .await
        .field("id");
    let (cid, sid) = hero_and_storyboard(ann, &pid).await;
    let panel = ann
        .post(&format!("/api/v1/storyboards/{sid}/panels"), json!({}))
        .await
        .field("id");
    (pid, cid, sid, panel)
}

/// A character "Hero" and a storyboard "S" in project `pid`; returns (character, storyboard).
pub async fn hero_and_storyboard(ann: &Client, pid: &str) -> (String, String) {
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
    (cid, sid)
}
