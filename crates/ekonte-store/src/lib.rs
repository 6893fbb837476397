//! Persistence for ekonte: one storage API over SQLite (the embedded default) and PostgreSQL.
//!
//! Both backends are reached through sqlx's `Any` driver with the same SQL: ids are UUID v7 text,
//! timestamps RFC 3339 UTC text, flags 0/1 integers and JSON documents text, so every query runs
//! unchanged on both, and the few that cannot (job claiming) branch on [`Backend`]. Each backend has
//! its own migrations (`migrations/sqlite`, `migrations/postgres`), applied at connect.

pub mod accounts;
pub mod batch;
pub mod boards;
pub mod domain;
mod error;
mod flush;
pub mod fractional;
pub mod jobs;
pub mod messages;
pub mod models;
pub mod motion;
pub mod oplog;
pub mod page;
pub mod progress;
pub mod projects;
pub mod testing;

pub use batch::{Batch, Committed, Flush, WriteTx};
pub use error::{Result, StoreError};
pub use page::{Page, PageRequest};

use sqlx::any::AnyPoolOptions;
use sqlx::AnyPool;
use std::str::FromStr;
use std::time::Duration;

static SQLITE_MIGRATIONS: sqlx::migrate::Migrator = sqlx::migrate!("../../migrations/sqlite");
static POSTGRES_MIGRATIONS: sqlx::migrate::Migrator = sqlx::migrate!("../../migrations/postgres");

/// Which database a [`Store`] talks to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    Sqlite,
    Postgres,
}

/// The storage API. Cheap to clone: it holds a connection pool.
#[derive(Clone, Debug)]
pub struct Store {
    pool: AnyPool,
    backend: Backend,
    /// Who the changes made through this handle come from (a live client), for the operation log.
    origin: Option<std::sync::Arc<oplog::Origin>>,
    /// The batch this handle's calls join, if any ([`Store::batch`]).
    pinned: Option<std::sync::Arc<batch::Pinned>>,
    /// SQLite on a file: the connections batches commit on without waiting for the disk, and
    /// their flushes (see `flush`).
    unflushed: Option<std::sync::Arc<flush::Unflushed>>,
}

impl Store {
    /// Connects to `url` (`sqlite://PATH`, `sqlite::memory:`, `postgres://…`), creating a SQLite
    /// file when it does not exist yet, and applies the migrations.
    pub async fn connect(url: &str) -> Result<Store> {
        sqlx::any::install_default_drivers();
        let backend = if url.starts_with("sqlite:") {
            Backend::Sqlite
        } else if url.starts_with("postgres://") || url.starts_with("postgresql://") {
            Backend::Postgres
        } else {
            return Err(StoreError::Invalid(format!(
                "database URL must start with sqlite: or postgres:// (got {})",
                redact(url)
            )));
        };
        let (pool, unflushed) = match backend {
            Backend::Sqlite => {
                // Create the file on first start; the Any driver would refuse a missing one.
                let opts =
                    sqlx::sqlite::SqliteConnectOptions::from_str(url)?.create_if_missing(true);
                let file = opts.get_filename().to_path_buf();
                drop(sqlx::SqlitePool::connect_with(opts).await?);
                let pool = sqlite_pool(url, 8, Synchronous::Full).await?;
                // Batches get their own connections on a file (an in-memory database is not
                // durable anyway, and a second pool would open another one).
                if !std::fs::metadata(&file).is_ok_and(|m| m.is_file()) {
                    (pool, None)
                } else {
                    let batches = sqlite_pool(url, 2, Synchronous::Normal).await?;
                    let unflushed = flush::Unflushed::new(batches, file);
                    (pool, Some(std::sync::Arc::new(unflushed)))
                }
            }
            Backend::Postgres => (
                AnyPoolOptions::new()
                    .max_connections(16)
                    .acquire_timeout(Duration::from_secs(30))
                    .connect(url)
                    .await?,
                None,
            ),
        };
        match backend {
            Backend::Sqlite => {
                SQLITE_MIGRATIONS.run(&pool).await?;
                tokio::spawn(checkpoint_wal(pool.clone()));
            }
            Backend::Postgres => POSTGRES_MIGRATIONS.run(&pool).await?,
        }
        Ok(Store {
            pool,
            backend,
            origin: None,
            pinned: None,
            unflushed,
        })
    }

    pub fn backend(&self) -> Backend {
        self.backend
    }

    /// The pool, for the crate's own modules.
    pub(crate) fn pool(&self) -> &AnyPool {
        &self.pool
    }

    /// Checks that the database answers (for `/healthz`).
    pub async fn ping(&self) -> Result<()> {
        sqlx::query("SELECT 1").execute(&self.pool).await?;
        Ok(())
    }

    pub async fn close(&self) {
        if let Some(u) = &self.unflushed {
            u.pool.close().await;
        }
        self.pool.close().await;
    }

    /// Returns once every batch committed so far is on disk (see `flush`): for reads whose
    /// result is passed on as durable.
    pub(crate) async fn flushed(&self) -> Result<()> {
        match &self.unflushed {
            Some(u) => u.flush_all().await,
            None => Ok(()),
        }
    }
}

/// How a SQLite connection's commits wait for the disk.
#[derive(Clone, Copy)]
enum Synchronous {
    /// Each commit flushes the write-ahead log: an acknowledged change survives a power cut.
    Full,
    /// Commits do not wait for the disk; the batch connections flush the log themselves after
    /// committing (see `flush`), before anything in the batch is acknowledged.
    Normal,
}

/// A pool of SQLite connections to `url`.
async fn sqlite_pool(url: &str, connections: u32, sync: Synchronous) -> Result<AnyPool> {
    let synchronous = match sync {
        Synchronous::Full => "PRAGMA synchronous = FULL",
        Synchronous::Normal => "PRAGMA synchronous = NORMAL",
    };
    Ok(AnyPoolOptions::new()
        .max_connections(connections)
        .acquire_timeout(Duration::from_secs(30))
        // A file on this machine does not go stale; checking each connection on every acquire
        // would cost a hand-off to its thread per query.
        .test_before_acquire(false)
        .after_connect(move |conn, _| {
            Box::pin(async move {
                // WAL lets readers run beside the one writer; busy_timeout makes writers queue
                // rather than fail; foreign keys enforce cascades.
                sqlx::query("PRAGMA journal_mode = WAL")
                    .execute(&mut *conn)
                    .await?;
                sqlx::query("PRAGMA busy_timeout = 10000")
                    .execute(&mut *conn)
                    .await?;
                sqlx::query("PRAGMA foreign_keys = ON")
                    .execute(&mut *conn)
                    .await?;
                sqlx::query(synchronous).execute(&mut *conn).await?;
                // Checkpoints run in the background (`checkpoint_wal`), not inside a commit,
                // where they would stall that writer and every one queued behind it.
                sqlx::query("PRAGMA wal_autocheckpoint = 0")
                    .execute(&mut *conn)
                    .await?;
                Ok(())
            })
        })
        .connect(url)
        .await?)
}

/// Copies SQLite's write-ahead log into the database every 200 ms (a passive checkpoint: it never
/// blocks writers), until the pool closes.
async fn checkpoint_wal(pool: AnyPool) {
    loop {
        tokio::time::sleep(Duration::from_millis(200)).await;
        if pool.is_closed() {
            return;
        }
        if let Err(e) = sqlx::query("PRAGMA wal_checkpoint(PASSIVE)")
            .execute(&pool)
            .await
        {
            tracing::debug!(error = %e, "WAL checkpoint failed");
        }
    }
}

/// A URL with its password replaced, for messages and logs.
pub fn redact(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(s), Some(at)) if at > s => {
            let creds = &url[s + 3..at];
            match creds.split_once(':') {
                Some((user, _)) => format!("{}{}:***{}", &url[..s + 3], user, &url[at..]),
                None => url.to_string(),
            }
        }
        _ => url.to_string(),
    }
}

/// A new time-ordered id.
pub fn new_id() -> String {
    uuid::Uuid::now_v7().to_string()
}

/// The current time as stored: RFC 3339 UTC with milliseconds, which sorts as text.
pub fn now() -> String {
    chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Millis, true)
}

/// A time `secs` from now, in the stored format.
pub fn now_plus(secs: i64) -> String {
    (chrono::Utc::now() + chrono::Duration::seconds(secs))
        .to_rfc3339_opts(chrono::SecondsFormat::Millis, true)
}

/// SHA-256 of a secret, hex: how session and API tokens are kept at rest.
pub fn hash_token(token: &str) -> String {
    use sha2::Digest;
    hex::encode(sha2::Sha256::digest(token.as_bytes()))
}

#[cfg(test)]
mod tests {
    #[test]
    fn redacts_passwords() {
        assert_eq!(
            super::redact("postgres://ann:secret@127.0.0.1:5432/db"),
            "postgres://ann:***@127.0.0.1:5432/db"
        );
        assert_eq!(super::redact("sqlite://ekonte.db"), "sqlite://ekonte.db");
    }
}
