//! Fresh databases for tests: a SQLite file always, and a new PostgreSQL database when
//! `EKONTE_TEST_POSTGRES_URL` names a server (an admin URL such as
//! `postgres://postgres:postgres@127.0.0.1:5432/postgres`). Under `CI=true` the PostgreSQL URL is
//! required, so both backends always run the same tests there.

use crate::Store;

/// A database made for one test; dropping it removes the database ([`discard`]).
pub struct TestDb {
    /// `sqlite` or `postgres`, for messages.
    pub backend: &'static str,
    pub url: String,
}

impl Drop for TestDb {
    fn drop(&mut self) {
        discard(&self.url);
    }
}

/// URLs of fresh, empty databases on every backend available to this test run.
pub async fn fresh_databases() -> Vec<TestDb> {
    databases(false).await
}

/// As [`fresh_databases`], but PostgreSQL's commits wait for their flush to disk as a production
/// server's do (the server's default `synchronous_commit = on`), for benchmarks of durable writes.
pub async fn durable_databases() -> Vec<TestDb> {
    databases(true).await
}

async fn databases(durable: bool) -> Vec<TestDb> {
    let mut dbs = vec![fresh_sqlite()];
    match std::env::var("EKONTE_TEST_POSTGRES_URL") {
        Ok(admin) if !admin.is_empty() => dbs.push(postgres(&admin, durable).await),
        _ => {
            if std::env::var("CI").as_deref() == Ok("true") {
                panic!(
                    "CI=true but EKONTE_TEST_POSTGRES_URL is not set: PostgreSQL tests cannot run"
                );
            }
            eprintln!("note: EKONTE_TEST_POSTGRES_URL is not set; testing on SQLite only");
        }
    }
    dbs
}

/// A fresh SQLite database file in the temporary folder.
pub fn fresh_sqlite() -> TestDb {
    let path =
        std::env::temp_dir().join(format!("ekonte-test-{}.db", uuid::Uuid::new_v4().simple()));
    TestDb {
        backend: "sqlite",
        url: format!("sqlite://{}", path.display()),
    }
}

/// A fresh PostgreSQL database on the server of `admin_url`.
pub async fn fresh_postgres(admin_url: &str) -> TestDb {
    postgres(admin_url, false).await
}

async fn postgres(admin_url: &str, durable: bool) -> TestDb {
    use sqlx::Connection;
    let name = format!("ekonte_test_{}", uuid::Uuid::new_v4().simple());
    let mut conn = sqlx::PgConnection::connect(admin_url)
        .await
        .unwrap_or_else(|e| {
            panic!(
                "cannot reach PostgreSQL at {}: {e}",
                crate::redact(admin_url)
            )
        });
    sqlx::query(&format!("CREATE DATABASE {name}"))
        .execute(&mut conn)
        .await
        .unwrap_or_else(|e| panic!("cannot create test database {name}: {e}"));
    // Test databases need not survive a power cut; without waiting for each commit's flush the
    // suite runs several times faster. (What an acknowledgement promises is exercised in the
    // SIGKILL tests, which do not depend on the flush, and measured durable by the benchmarks.)
    if !durable {
        sqlx::query(&format!(
            "ALTER DATABASE {name} SET synchronous_commit = off"
        ))
        .execute(&mut conn)
        .await
        .unwrap_or_else(|e| panic!("cannot configure test database {name}: {e}"));
    }
    let base = admin_url.rsplit_once('/').map_or(admin_url, |(b, _)| b);
    TestDb {
        backend: "postgres",
        url: format!("{base}/{name}"),
    }
}

/// Removes a test database made by [`fresh_databases`]: the SQLite file (with its WAL), or the
/// PostgreSQL database (its open connections closed). Blocking, for a test's teardown; a database
/// not named like a test's is left alone.
pub fn discard(url: &str) {
    if let Some(path) = url.strip_prefix("sqlite://") {
        if path.contains("ekonte-test-") {
            for suffix in ["", "-wal", "-shm"] {
                let _ = std::fs::remove_file(format!("{path}{suffix}"));
            }
        }
        return;
    }
    let (Ok(admin), Some((_, name))) = (
        std::env::var("EKONTE_TEST_POSTGRES_URL"),
        url.rsplit_once('/'),
    ) else {
        return;
    };
    let name = name.to_string();
    if !name.starts_with("ekonte_test_")
        || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
    {
        return;
    }
    // On a thread of its own: the caller may be inside a runtime (a Drop in an async test).
    let _ = std::thread::spawn(move || {
        use sqlx::Connection;
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .ok()?;
        rt.block_on(async {
            let mut conn = sqlx::PgConnection::connect(&admin).await.ok()?;
            sqlx::query(&format!("DROP DATABASE IF EXISTS {name} WITH (FORCE)"))
                .execute(&mut conn)
                .await
                .ok()
        })
    })
    .join();
}

/// A store on a test database, which is removed when this is dropped. Derefs to the [`Store`].
pub struct TestStore {
    store: Store,
    _db: TestDb,
}

impl std::ops::Deref for TestStore {
    type Target = Store;
    fn deref(&self) -> &Store {
        &self.store
    }
}

/// Connects a store to every fresh test database.
pub async fn fresh_stores() -> Vec<(&'static str, TestStore)> {
    let mut out = Vec::new();
    for db in fresh_databases().await {
        let store = Store::connect(&db.url)
            .await
            .unwrap_or_else(|e| panic!("{}: cannot open test database: {e}", db.backend));
        out.push((db.backend, TestStore { store, _db: db }));
    }
    out
}

/// A user (`a@example.com`) and a project of theirs at 24 fps, for tests that need somewhere to
/// write: the user's id and the project's.
pub async fn seed_project(store: &Store) -> (String, String) {
    use crate::domain::{Email, Fps, Name};
    let user = store
        .create_user(
            &Email::try_from("a@example.com".to_string()).expect("email"),
            &Name::try_from("A").expect("name"),
            "h",
        )
        .await
        .expect("create the test user");
    let project = store
        .create_project(
            &user.id,
            &Name::try_from("P").expect("name"),
            Fps::try_from(24).expect("fps"),
        )
        .await
        .expect("create the test project");
    (user.id, project.id)
}
