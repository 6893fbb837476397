//! Group commit: several writes in one database transaction.
//!
//! A [`Batch`] holds one pooled connection inside a write transaction. The store it hands out
//! ([`Batch::store`]) runs every call on that connection: reads see the batch's own earlier writes,
//! and a write's own transaction ([`WriteTx`]) joins the batch's instead of starting one. Nothing
//! is durable until [`Batch::commit`], which commits every write at once: one commit (and, with
//! `synchronous = FULL` or `synchronous_commit = on`, one flush to disk) for all of them, where
//! one transaction per write pays it each time. This is the classic group commit of database
//! logs (Gray & Reuter, *Transaction Processing*, §9.4.7; PostgreSQL's `commit_delay`).
//!
//! A write inside a batch takes no savepoint of its own (on SQLite each statement is a hand-off
//! to the connection's thread, so a savepoint per write would cost as much as the commit it saves).
//! So a batch is all or nothing: a write that fails, or that drops its transaction uncommitted,
//! *poisons* the batch, and [`Batch::commit`] then rolls everything back and says so; the caller
//! applies the writes again one by one. A read made while the batch's connection is already in
//! use (a read inside a write's transaction, which outside a batch would take a second pooled
//! connection) fails the same way rather than wait for itself.
//!
//! A batch also logs its changes at once. Each change's revision is given as it is made (the
//! storyboard's revision is read once per batch, and on PostgreSQL its row locked, as the first
//! change's own raise would), and its log row is kept in memory; [`Batch::commit`] writes them
//! all in one multi-row statement before it commits, and raises each storyboard to its last
//! revision. So a change in a batch costs its own statements and no log statement: the log's
//! rows are the same, in the same order, as one statement per change would have written. Inside
//! the batch, [`Store::storyboard`] reports the revision the batch has reached; the log's rows
//! are not visible in it until the commit (nothing inside a batch reads them).
//!
//! On a SQLite file a batch's transaction is begun and ended by statements of its own, not by
//! sqlx's transaction manager, to save hand-offs to the connection's thread (each costs a wake-up
//! of another thread; the commit is what the storyboard's next batch waits for):
//! [`Store::batch_on`] begins with `BEGIN IMMEDIATE` and reads the storyboard's revision in the
//! same statement list (the manager takes two hand-offs for the begin alone, and the revision
//! read a third), and the commit goes with the log's rows (one hand-off where there were two). So
//! a batch of panel updates makes three hand-offs: the begin, the panels' update and the commit.
//! sqlx does not know of such a transaction, so a batch dropped before it ends (a cancelled
//! task) closes its connection instead of returning it to the pool: closing rolls it back.

use crate::{Backend, Result, Store, StoreError};
use sqlx::pool::PoolConnection;
use sqlx::{Any, AnyConnection, TransactionManager};
use std::ops::{Deref, DerefMut};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use tokio::sync::{Mutex, OwnedMutexGuard};

type Tm = <Any as sqlx::Database>::TransactionManager;

/// The connection a batch's calls share, and whether one of them failed.
#[derive(Debug)]
pub(crate) struct Pinned {
    conn: Arc<Mutex<BatchConn>>,
    /// A write failed or was abandoned: the batch must roll back.
    poisoned: AtomicBool,
    /// The batch ended; a store handle kept past it must not write outside it.
    closed: AtomicBool,
    /// The log rows of the batch's changes, written at its commit.
    pub(crate) log: std::sync::Mutex<Deferred>,
}

/// A batch's connection, and whether it holds a raw transaction not ended yet. Dropped inside a
/// transaction (a batch cancelled, or a handle on its connection kept past the batch), it ends
/// it before the pool reuses the connection: sqlx's own is rolled back, and a raw one, which
/// sqlx does not know of, by closing the connection instead of returning it.
#[derive(Debug)]
pub struct BatchConn {
    conn: PoolConnection<Any>,
    /// Whether its transactions are begun and ended by this module's own statements rather than
    /// sqlx's transaction manager (a batch connection of a SQLite file, see [`Store::batch_on`]).
    raw: bool,
    /// A raw transaction not ended yet.
    open: bool,
}

impl BatchConn {
    /// Rolls the batch's transaction back.
    async fn rollback(&mut self) -> Result<()> {
        if !self.raw {
            return Ok(Tm::rollback(&mut self.conn).await?);
        }
        sqlx::query("ROLLBACK").execute(&mut *self.conn).await?;
        self.open = false;
        Ok(())
    }

    /// Makes sure a transaction still open ends before the pool reuses the connection (a batch
    /// abandoned): sqlx's own is rolled back, a raw one by closing the connection once dropped.
    fn abandon(&mut self) {
        if self.open {
            self.conn.close_on_drop();
        } else if Tm::get_transaction_depth(&self.conn) > 0 {
            Tm::start_rollback(&mut self.conn);
        }
    }
}

impl Drop for BatchConn {
    fn drop(&mut self) {
        self.abandon();
    }
}

impl Deref for BatchConn {
    type Target = PoolConnection<Any>;
    fn deref(&self) -> &PoolConnection<Any> {
        &self.conn
    }
}

impl DerefMut for BatchConn {
    fn deref_mut(&mut self) -> &mut PoolConnection<Any> {
        &mut self.conn
    }
}

/// Changes a batch has made but not logged yet (see the module's documentation).
#[derive(Debug, Default)]
pub(crate) struct Deferred {
    /// In revision order per storyboard: a storyboard's last row holds the revision it reached.
    pub(crate) rows: Vec<LogRow>,
    /// Storyboards' revisions as read with the batch's begin ([`Store::batch_on`]).
    pub(crate) read: Vec<(String, i64)>,
}

/// One row of `storyboard_ops`, as `bump` would have inserted it.
#[derive(Debug)]
pub(crate) struct LogRow {
    pub(crate) storyboard_id: String,
    pub(crate) revision: i64,
    pub(crate) client_id: Option<String>,
    pub(crate) op_id: Option<String>,
    pub(crate) user_id: Option<String>,
    pub(crate) event: String,
    pub(crate) created_at: String,
}

impl Deferred {
    /// The storyboard's last change in the batch, if it has one.
    pub(crate) fn last(&self, storyboard_id: &str) -> Option<&LogRow> {
        self.rows
            .iter()
            .rev()
            .find(|r| r.storyboard_id == storyboard_id)
    }

    /// The revision the storyboard has reached in the batch, when its log rows or the batch's
    /// begin tell it.
    pub(crate) fn reached(&self, storyboard_id: &str) -> Option<i64> {
        self.last(storyboard_id).map(|r| r.revision).or_else(|| {
            self.read
                .iter()
                .find(|(id, _)| id == storyboard_id)
                .map(|(_, r)| *r)
        })
    }
}

impl Pinned {
    pub(crate) fn log(&self) -> std::sync::MutexGuard<'_, Deferred> {
        self.log.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn poison(&self) {
        self.poisoned.store(true, Ordering::SeqCst);
    }

    fn take(self: &Arc<Self>) -> Result<OwnedMutexGuard<BatchConn>> {
        if self.closed.load(Ordering::SeqCst) {
            return Err(StoreError::Batch("the batch has ended"));
        }
        match self.conn.clone().try_lock_owned() {
            Ok(g) => Ok(g),
            Err(_) => {
                self.poison();
                Err(StoreError::Batch(
                    "a read inside a write's transaction cannot share a batch's connection",
                ))
            }
        }
    }
}

/// A write's transaction: its own, or its share of a [`Batch`]. Derefs to the connection, so
/// queries run on `&mut *tx` (or `&mut **tx` through a `&mut WriteTx`) either way.
pub enum WriteTx {
    Own(sqlx::Transaction<'static, Any>),
    Shared {
        conn: OwnedMutexGuard<BatchConn>,
        unfinished: Unfinished,
    },
}

/// Poisons its batch when dropped before its write committed.
pub struct Unfinished {
    batch: Arc<Pinned>,
    done: bool,
}

impl Drop for Unfinished {
    fn drop(&mut self) {
        if !self.done {
            self.batch.poison();
        }
    }
}

impl WriteTx {
    /// Commits its own transaction; in a batch, marks this write as complete (the batch commits).
    pub async fn commit(self) -> std::result::Result<(), sqlx::Error> {
        match self {
            WriteTx::Own(tx) => tx.commit().await,
            WriteTx::Shared { mut unfinished, .. } => {
                unfinished.done = true;
                Ok(())
            }
        }
    }

    /// Rolls its own transaction back; in a batch, rolls the whole batch back (poisons it).
    pub async fn rollback(self) -> std::result::Result<(), sqlx::Error> {
        match self {
            WriteTx::Own(tx) => tx.rollback().await,
            WriteTx::Shared { .. } => Ok(()),
        }
    }
}

impl Deref for WriteTx {
    type Target = AnyConnection;
    fn deref(&self) -> &AnyConnection {
        match self {
            WriteTx::Own(tx) => tx,
            WriteTx::Shared { conn, .. } => conn,
        }
    }
}

impl DerefMut for WriteTx {
    fn deref_mut(&mut self) -> &mut AnyConnection {
        match self {
            WriteTx::Own(tx) => &mut *tx,
            WriteTx::Shared { conn, .. } => &mut *conn,
        }
    }
}

/// A connection for one read: from the pool, or the batch's.
pub(crate) enum Conn {
    Pooled(PoolConnection<Any>),
    Shared(OwnedMutexGuard<BatchConn>),
}

impl Deref for Conn {
    type Target = AnyConnection;
    fn deref(&self) -> &AnyConnection {
        match self {
            Conn::Pooled(c) => c,
            Conn::Shared(c) => c,
        }
    }
}

impl DerefMut for Conn {
    fn deref_mut(&mut self) -> &mut AnyConnection {
        match self {
            Conn::Pooled(c) => &mut *c,
            Conn::Shared(c) => &mut *c,
        }
    }
}

impl Store {
    /// A connection for a read: the batch's when this handle belongs to one.
    pub(crate) async fn conn(&self) -> Result<Conn> {
        match &self.pinned {
            Some(p) => Ok(Conn::Shared(p.take()?)),
            None => Ok(Conn::Pooled(self.pool().acquire().await?)),
        }
    }

    /// A connection for a single-statement write that need not be on disk when it returns (a
    /// job's claim: lost in a crash of the machine, the job is only claimed again). On a SQLite
    /// file it is a batch connection (`synchronous = NORMAL`), whose commit does not wait for
    /// the flush; the next flushed commit carries it to disk, since every later commit is after
    /// it in the write-ahead log. Elsewhere it is [`Store::conn`].
    pub(crate) async fn conn_unflushed(&self) -> Result<Conn> {
        match (&self.pinned, &self.unflushed) {
            (None, Some(u)) => Ok(Conn::Pooled(u.pool.acquire().await?)),
            _ => self.conn().await,
        }
    }

    /// A write's transaction: the batch's when this handle belongs to one, else its own.
    pub(crate) async fn begin_write(&self) -> Result<WriteTx> {
        if let Some(p) = &self.pinned {
            return Ok(WriteTx::Shared {
                conn: p.take()?,
                unfinished: Unfinished {
                    batch: p.clone(),
                    done: false,
                },
            });
        }
        Ok(WriteTx::Own(match self.backend() {
            Backend::Sqlite => self.pool().begin_with("BEGIN IMMEDIATE").await?,
            Backend::Postgres => self.pool().begin().await?,
        }))
    }

    /// Starts a batch: a write transaction that every call through [`Batch::store`] joins.
    pub async fn batch(&self) -> Result<Batch> {
        self.begin_batch(None).await
    }

    /// [`Store::batch`] for changes to one storyboard (a live batch): on a SQLite file its
    /// revision is read in the same hand-off to the connection's thread as the begin, where the
    /// batch's first change would read it with a statement of its own.
    pub async fn batch_on(&self, storyboard_id: &str) -> Result<Batch> {
        self.begin_batch(Some(storyboard_id)).await
    }

    async fn begin_batch(&self, storyboard_id: Option<&str>) -> Result<Batch> {
        if self.pinned.is_some() {
            return Err(StoreError::Batch("batches do not nest"));
        }
        // On a SQLite file, a connection that commits without waiting for the disk (`flush`),
        // whose transactions are begun and ended by statements of ours: sqlx's transaction
        // manager would take a hand-off of its own for each, and two for a `BEGIN IMMEDIATE`.
        let (pool, raw) = match &self.unflushed {
            Some(u) => (&u.pool, true),
            None => (self.pool(), false),
        };
        let pinned = Arc::new(Pinned {
            conn: Arc::new(Mutex::new(BatchConn {
                conn: pool.acquire().await?,
                raw,
                // From before the begin: a begin that fails halfway closes the connection.
                open: raw,
            })),
            poisoned: AtomicBool::new(false),
            closed: AtomicBool::new(false),
            log: std::sync::Mutex::new(Deferred::default()),
        });
        {
            let mut conn = pinned.conn.lock().await;
            match (raw, storyboard_id) {
                (true, Some(id)) => {
                    // The write lock is taken first, so the revision stays as read.
                    let read: Vec<i64> = sqlx::query_scalar(
                        "BEGIN IMMEDIATE; SELECT revision FROM storyboards WHERE id = $1",
                    )
                    .bind(id)
                    .fetch_all(&mut ***conn)
                    .await?;
                    if let Some(&revision) = read.first() {
                        pinned.log().read.push((id.to_string(), revision));
                    }
                }
                (true, None) => {
                    sqlx::query("BEGIN IMMEDIATE").execute(&mut ***conn).await?;
                }
                (false, _) => {
                    let begin = match self.backend() {
                        Backend::Sqlite => Some("BEGIN IMMEDIATE".into()),
                        Backend::Postgres => None,
                    };
                    Tm::begin(&mut conn, begin).await?;
                }
            }
        }
        let mut store = self.clone();
        store.pinned = Some(pinned.clone());
        Ok(Batch { store, pinned })
    }
}

/// Writes gathered into one transaction (see the module's documentation).
pub struct Batch {
    store: Store,
    pinned: Arc<Pinned>,
}

/// A committed batch's flush to disk, still to wait for ([`Batch::commit_written`]).
#[must_use = "a batch is not durable until its flush returns"]
pub struct Flush(Option<(Arc<crate::flush::Unflushed>, u64)>);

impl Flush {
    /// Returns once the batch is on disk.
    pub async fn flushed(self) -> Result<()> {
        match self.0 {
            Some((u, seq)) => u.flush(seq).await,
            None => Ok(()),
        }
    }
}

/// How a batch ended.
#[derive(Debug, PartialEq, Eq)]
pub enum Committed {
    /// Every write in it is durable.
    All,
    /// A write failed or was abandoned: nothing in the batch was kept.
    RolledBack,
}

impl Batch {
    /// The store whose calls join this batch (clone it freely, e.g. `with_origin`; every clone
    /// stops working once the batch ends).
    pub fn store(&self) -> &Store {
        &self.store
    }

    /// Whether a write in the batch failed (it will roll back).
    pub fn poisoned(&self) -> bool {
        self.pinned.poisoned.load(Ordering::SeqCst)
    }

    /// Commits every write in the batch, or rolls them all back if one failed; returns once the
    /// commit is on disk.
    pub async fn commit(self) -> Result<Committed> {
        let (committed, flush) = self.commit_written().await?;
        flush.flushed().await?;
        Ok(committed)
    }

    /// [`Batch::commit`] without waiting for the disk: returns once the commit is written, with
    /// its flush still to wait for ([`Flush::flushed`]); nothing in the batch is durable, nor
    /// may be acknowledged, before that returns. The connection is let go first, so on SQLite the
    /// next batch writes while this one's flush runs (see `flush`); on PostgreSQL the commit
    /// itself waits for the disk and the flush has nothing left to do.
    pub async fn commit_written(self) -> Result<(Committed, Flush)> {
        let committed = self.finish().await?;
        let flush = match (&committed, &self.store.unflushed) {
            (Committed::All, Some(u)) => Flush(Some((u.clone(), u.committed()))),
            _ => Flush(None),
        };
        // The connection goes back to the pool here (the caller dropped the batch's stores).
        drop(self);
        Ok((committed, flush))
    }

    async fn finish(&self) -> Result<Committed> {
        self.pinned.closed.store(true, Ordering::SeqCst);
        let mut conn = self.pinned.conn.lock().await;
        if self.pinned.poisoned.load(Ordering::SeqCst) {
            conn.rollback().await?;
            return Ok(Committed::RolledBack);
        }
        let deferred = std::mem::take(&mut *self.pinned.log());
        let backend = self.store.backend();
        let logged = if conn.raw {
            // The log's rows and the commit in one hand-off.
            write_sqlite_log(&mut conn, &deferred.rows, true).await
        } else {
            write_log(&mut conn, backend, &deferred).await
        };
        if let Err(e) = logged {
            // On a raw transaction a failed COMMIT is ended by the connection's closing.
            let _ = conn.rollback().await;
            return match e {
                // An operation logged before (re-sent): the caller applies them one by one,
                // and that one then finds its earlier revision.
                sqlx::Error::Database(db) if db.is_unique_violation() => Ok(Committed::RolledBack),
                e => Err(e.into()),
            };
        }
        if conn.raw {
            conn.open = false;
            return Ok(Committed::All);
        }
        match Tm::commit(&mut conn).await {
            Ok(()) => Ok(Committed::All),
            Err(e) => {
                // A failed COMMIT may leave the transaction open (PostgreSQL after an error
                // keeps it aborted): end it, so the connection goes back to the pool clean.
                if Tm::get_transaction_depth(&conn) > 0 {
                    let _ = Tm::rollback(&mut conn).await;
                }
                Err(e.into())
            }
        }
    }

    /// Rolls every write in the batch back.
    pub async fn rollback(self) -> Result<()> {
        self.pinned.closed.store(true, Ordering::SeqCst);
        self.pinned.conn.lock().await.rollback().await
    }
}

/// Writes a batch's log rows on SQLite, in revision order, so the log's trigger (migration 0011)
/// leaves each storyboard at its last revision; with `commit`, the commit of a raw transaction
/// goes in the same statement list (one hand-off to the connection's thread for both; SQLite
/// runs the `COMMIT` only when the inserts succeeded). Each statement takes up to
/// [`LOG_ROWS_PER_STATEMENT`] rows as plain parameters, which cost SQLite less than decoding the
/// rows from one JSON array.
async fn write_sqlite_log(
    conn: &mut AnyConnection,
    rows: &[LogRow],
    commit: bool,
) -> std::result::Result<(), sqlx::Error> {
    if rows.is_empty() {
        if commit {
            sqlx::query("COMMIT").execute(&mut *conn).await?;
        }
        return Ok(());
    }
    let chunks: Vec<&[LogRow]> = rows.chunks(LOG_ROWS_PER_STATEMENT).collect();
    for (i, chunk) in chunks.iter().enumerate() {
        let mut sql = String::from(
            "INSERT INTO storyboard_ops (storyboard_id, revision, client_id, op_id, user_id, event, created_at) VALUES ",
        );
        for k in 0..chunk.len() {
            if k > 0 {
                sql.push(',');
            }
            let p = 7 * k;
            sql.push_str(&format!(
                "(${}, ${}, ${}, ${}, ${}, ${}, ${})",
                p + 1,
                p + 2,
                p + 3,
                p + 4,
                p + 5,
                p + 6,
                p + 7
            ));
        }
        if commit && i + 1 == chunks.len() {
            sql.push_str("; COMMIT");
        }
        let mut q = sqlx::query(&sql);
        for r in *chunk {
            q = q
                .bind(&r.storyboard_id)
                .bind(r.revision)
                .bind(&r.client_id)
                .bind(&r.op_id)
                .bind(&r.user_id)
                .bind(&r.event)
                .bind(&r.created_at);
        }
        q.execute(&mut *conn).await?;
    }
    Ok(())
}

/// Log rows one SQLite statement inserts (7 parameters each). The statement's text depends on
/// their number, so a connection prepares at most this many texts.
const LOG_ROWS_PER_STATEMENT: usize = 64;

/// Writes a batch's log rows and raises each storyboard it changed to its last revision (on
/// SQLite the log's trigger does that, migration 0011); on PostgreSQL also tells the other
/// processes (`NOTIFY`, delivered at the commit), in the same statement.
async fn write_log(
    conn: &mut AnyConnection,
    backend: Backend,
    deferred: &Deferred,
) -> std::result::Result<(), sqlx::Error> {
    if backend == Backend::Sqlite {
        return write_sqlite_log(conn, &deferred.rows, false).await;
    }
    if deferred.rows.is_empty() {
        return Ok(());
    }
    // The rows go in as one JSON array, so the statement is the same text whatever their number
    // (prepared once per connection) and takes one parameter, not seven per row. A data-modifying
    // `WITH` runs whether or not the query reads it.
    let rows: Vec<serde_json::Value> = deferred
        .rows
        .iter()
        .map(|r| {
            serde_json::json!({
                "s": r.storyboard_id, "r": r.revision, "c": r.client_id, "o": r.op_id,
                "u": r.user_id, "e": r.event, "t": r.created_at,
            })
        })
        .collect();
    sqlx::query(
        "WITH x AS (SELECT * FROM jsonb_to_recordset($1::jsonb) \
           AS x(s TEXT, r BIGINT, c TEXT, o TEXT, u TEXT, e TEXT, t TEXT)), \
         logged AS (INSERT INTO storyboard_ops (storyboard_id, revision, client_id, op_id, user_id, event, created_at) \
           SELECT s, r, c, o, u, e, t FROM x), \
         reached AS (SELECT DISTINCT ON (s) s, r, t FROM x ORDER BY s, r DESC), \
         raised AS (UPDATE storyboards SET revision = reached.r, updated_at = reached.t FROM reached \
           WHERE storyboards.id = reached.s RETURNING storyboards.id, storyboards.revision) \
         SELECT pg_notify($2, id || ' ' || revision) FROM raised",
    )
    .bind(serde_json::Value::Array(rows).to_string())
    .bind(crate::oplog::NOTIFY_CHANNEL)
    .execute(&mut *conn)
    .await?;
    Ok(())
}

impl Drop for Batch {
    fn drop(&mut self) {
        self.pinned.closed.store(true, Ordering::SeqCst);
        // Not committed (a cancelled task): end it now, though store handles may keep the
        // connection a while (a handle holding it ends it when it lets go, `BatchConn`).
        if let Ok(mut conn) = self.pinned.conn.try_lock() {
            conn.abandon();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{Committed, LOG_ROWS_PER_STATEMENT};
    use crate::boards::{PanelFields, Placement};
    use crate::domain::{LongText, Title};
    use crate::testing::fresh_stores;
    use crate::Store;

    async fn storyboard(store: &Store) -> String {
        let (_, project) = crate::testing::seed_project(store).await;
        store
            .create_storyboard(&project, &Title::try_from("S").unwrap())
            .await
            .unwrap()
            .id
    }

    /// Adds a panel at the end of the storyboard, through `store` (a batch's or not).
    async fn add_panel(store: &Store, sb: &str) {
        store
            .create_panel(sb, &Placement::default(), &PanelFields::default())
            .await
            .unwrap();
    }

    /// The revisions logged after `at`.
    async fn logged_after(store: &Store, sb: &str, at: i64) -> Vec<i64> {
        let ops = store.ops_after(sb, at, 100).await.unwrap();
        ops.iter().map(|o| o.revision).collect()
    }

    fn dialogue(text: &str) -> PanelFields {
        PanelFields {
            dialogue: Some(LongText::try_from(text).unwrap()),
            ..Default::default()
        }
    }

    /// A batch's writes see each other, are invisible outside it until it commits, and take one
    /// revision each, in order.
    #[tokio::test]
    async fn a_batch_commits_its_writes_together() {
        for (b, store) in fresh_stores().await {
            let sb = storyboard(&store).await;
            let before = store.storyboard(&sb).await.unwrap().revision;
            let batch = store.batch().await.unwrap();
            let inside = batch.store();
            let p = inside
                .create_panel(&sb, &Placement::default(), &PanelFields::default())
                .await
                .unwrap();
            // The batch reads its own write; the rest of the store does not see it yet.
            let updated = inside
                .update_panel(&p.id, &dialogue("hello"))
                .await
                .unwrap();
            assert_eq!(updated.dialogue, "hello", "{b}");
            assert!(
                store.panel(&p.id).await.is_err(),
                "{b}: visible before commit"
            );
            assert_eq!(batch.commit().await.unwrap(), Committed::All, "{b}");
            assert_eq!(store.panel(&p.id).await.unwrap().dialogue, "hello", "{b}");
            assert_eq!(
                logged_after(&store, &sb, before).await,
                vec![before + 1, before + 2],
                "{b}"
            );
        }
    }

    /// On a SQLite file a batch commits on a connection that does not wait for the disk
    /// (`synchronous = NORMAL`, where every other connection runs `FULL`) and flushes the log
    /// itself: `commit_written` leaves the flush to wait for, one flush covers every commit before
    /// it, and the log's reads (passed on as durable) wait for the flushes first. On PostgreSQL
    /// the commit itself waited, so there is nothing left to flush.
    #[tokio::test]
    async fn a_batch_is_flushed_before_it_counts_as_durable() {
        for (b, store) in fresh_stores().await {
            let sb = storyboard(&store).await;
            let before = store.storyboard(&sb).await.unwrap().revision;
            let marks = |s: &Store| {
                s.unflushed.as_ref().map(|u| {
                    (
                        u.committed.load(std::sync::atomic::Ordering::SeqCst),
                        u.flushed.load(std::sync::atomic::Ordering::SeqCst),
                    )
                })
            };
            let mut written = Vec::new();
            for text in ["one", "two"] {
                let batch = store.batch().await.unwrap();
                if b == "sqlite" {
                    let mode: i64 = sqlx::query_scalar("PRAGMA synchronous")
                        .fetch_one(&mut *batch.store().conn().await.unwrap())
                        .await
                        .unwrap();
                    assert_eq!(mode, 1, "the batch connection runs NORMAL");
                }
                add_panel(batch.store(), &sb).await;
                let (committed, flush) = batch.commit_written().await.unwrap();
                assert_eq!(committed, Committed::All, "{b}: {text}");
                written.push(flush);
            }
            match marks(&store) {
                Some((committed, flushed)) => {
                    assert_eq!((committed, flushed), (2, 0), "{b}: written, not flushed");
                    let mode: i64 = sqlx::query_scalar("PRAGMA synchronous")
                        .fetch_one(store.pool())
                        .await
                        .unwrap();
                    assert_eq!(mode, 2, "the other connections run FULL");
                    // The second commit's flush covers the first's.
                    written.pop().unwrap().flushed().await.unwrap();
                    assert_eq!(marks(&store), Some((2, 2)), "{b}");
                    written.pop().unwrap().flushed().await.unwrap();
                    assert_eq!(marks(&store), Some((2, 2)), "{b}: no second flush");
                    // A commit not yet flushed is flushed before the log is read.
                    let batch = store.batch().await.unwrap();
                    add_panel(batch.store(), &sb).await;
                    let (_, unwaited) = batch.commit_written().await.unwrap();
                    assert_eq!(marks(&store), Some((3, 2)), "{b}");
                    let ops = store.ops_after(&sb, before, 10).await.unwrap();
                    assert_eq!(ops.len(), 3, "{b}");
                    assert_eq!(marks(&store), Some((3, 3)), "{b}: read after its flush");
                    unwaited.flushed().await.unwrap();
                }
                None => {
                    assert_eq!(b, "postgres", "a SQLite file has batch connections");
                    for flush in written {
                        flush.flushed().await.unwrap();
                    }
                    assert_eq!(store.ops_after(&sb, before, 10).await.unwrap().len(), 2);
                }
            }
        }
    }

    /// A batch on one storyboard starts from its revision: on a SQLite file read with the begin,
    /// in the same statement list; on PostgreSQL by the first change (which locks its row).
    #[tokio::test]
    async fn a_batch_on_a_storyboard_starts_from_its_revision() {
        for (b, store) in fresh_stores().await {
            let sb = storyboard(&store).await;
            for _ in 0..2 {
                add_panel(&store, &sb).await;
            }
            let at = store.storyboard(&sb).await.unwrap().revision;
            let batch = store.batch_on(&sb).await.unwrap();
            let read = batch.pinned.log().read.clone();
            match b {
                "sqlite" => assert_eq!(read, vec![(sb.clone(), at)], "read with the begin"),
                _ => assert!(read.is_empty(), "{b}: read by the first change"),
            }
            for _ in 0..2 {
                add_panel(batch.store(), &sb).await;
            }
            assert_eq!(batch.commit().await.unwrap(), Committed::All, "{b}");
            assert_eq!(
                logged_after(&store, &sb, at).await,
                vec![at + 1, at + 2],
                "{b}"
            );
            assert_eq!(store.storyboard(&sb).await.unwrap().revision, at + 2, "{b}");
            // A storyboard that does not exist: nothing is read, and a change to it fails.
            let batch = store.batch_on("no-such-storyboard").await.unwrap();
            assert!(batch.pinned.log().read.is_empty(), "{b}");
            let missing = batch
                .store()
                .create_panel(
                    "no-such-storyboard",
                    &Placement::default(),
                    &PanelFields::default(),
                )
                .await;
            assert!(missing.is_err(), "{b}");
            batch.rollback().await.unwrap();
        }
    }

    /// A batch dropped before its commit (a cancelled task), also while a handle on its
    /// connection outlives it, keeps nothing and leaves no open transaction behind on its
    /// connection: on a SQLite file one the pool did not know of would hold the database's write
    /// lock, and every later write would time out; on PostgreSQL the next user of the connection
    /// would write inside it (a savepoint of a transaction never committed).
    #[tokio::test]
    async fn an_abandoned_batch_leaves_no_transaction_behind() {
        for (b, store) in fresh_stores().await {
            let sb = storyboard(&store).await;
            let at = store.storyboard(&sb).await.unwrap().revision;
            // More batches than the batch connections, so a connection is used again.
            for _ in 0..3 {
                let batch = store.batch_on(&sb).await.unwrap();
                add_panel(batch.store(), &sb).await;
                drop(batch);
            }
            // A handle on the batch's connection kept past the batch's end.
            let batch = store.batch_on(&sb).await.unwrap();
            add_panel(batch.store(), &sb).await;
            let kept = batch.store().conn().await.unwrap();
            drop(batch);
            drop(kept);
            assert_eq!(store.storyboard(&sb).await.unwrap().revision, at, "{b}");
            // A write outside a batch, then batches again, all commit.
            add_panel(&store, &sb).await;
            for _ in 0..3 {
                let batch = store.batch_on(&sb).await.unwrap();
                add_panel(batch.store(), &sb).await;
                assert_eq!(batch.commit().await.unwrap(), Committed::All, "{b}");
            }
            let all: Vec<i64> = (at + 1..=at + 4).collect();
            assert_eq!(logged_after(&store, &sb, at).await, all, "{b}");
            let panels = store.list_panels(&sb, 100, None).await.unwrap();
            assert_eq!(
                panels.items.len(),
                4,
                "{b}: the abandoned panels are not there"
            );
        }
    }

    /// One failing write rolls the whole batch back, and the store is usable after it.
    #[tokio::test]
    async fn a_failing_write_rolls_the_batch_back() {
        for (b, store) in fresh_stores().await {
            let sb = storyboard(&store).await;
            let before = store.storyboard(&sb).await.unwrap().revision;
            let batch = store.batch().await.unwrap();
            let p = batch
                .store()
                .create_panel(&sb, &Placement::default(), &PanelFields::default())
                .await
                .unwrap();
            assert!(!batch.poisoned(), "{b}");
            let missing = batch
                .store()
                .update_panel("no-such-panel", &dialogue("x"))
                .await;
            assert!(missing.is_err(), "{b}");
            // A read after the failure still runs on the batch's connection.
            assert!(batch.store().panel(&p.id).await.is_ok(), "{b}");
            // The failing write ended its share of the transaction uncommitted.
            assert!(batch.poisoned(), "{b}");
            assert_eq!(batch.commit().await.unwrap(), Committed::RolledBack, "{b}");
            assert!(store.panel(&p.id).await.is_err(), "{b}: rolled back");
            assert_eq!(store.storyboard(&sb).await.unwrap().revision, before, "{b}");
            // The connection went back to the pool clean: writes work as before.
            let q = store
                .create_panel(&sb, &Placement::default(), &PanelFields::default())
                .await
                .unwrap();
            assert_eq!(q.storyboard_id, sb, "{b}");
        }
    }

    /// Several panels updated in one call: each changes only the properties given, its
    /// operations are logged at their own revisions, panel after panel in the order given; a
    /// deleted panel is left out and logs nothing; a panel given twice is refused.
    #[tokio::test]
    async fn several_panels_update_in_one_call() {
        use crate::boards::PanelUpdate;
        use crate::oplog::Origin;
        for (b, store) in fresh_stores().await {
            let sb = storyboard(&store).await;
            let mut ids = Vec::new();
            for _ in 0..3 {
                let p = store
                    .create_panel(&sb, &Placement::default(), &dialogue("before"))
                    .await
                    .unwrap();
                ids.push(p.id);
            }
            store.delete_panel(&ids[2]).await.unwrap();
            let before = store.storyboard(&sb).await.unwrap().revision;
            let notes = PanelFields {
                notes: Some(LongText::try_from("n").unwrap()),
                ..Default::default()
            };
            let origins = |ops: &[&str]| ops.iter().map(|o| Origin::new("c", o, "u")).collect();
            let updates = vec![
                PanelUpdate {
                    id: &ids[1],
                    fields: notes.clone(),
                    origins: origins(&["x"]),
                },
                PanelUpdate {
                    id: &ids[2],
                    fields: notes.clone(),
                    origins: origins(&["gone"]),
                },
                PanelUpdate {
                    id: &ids[0],
                    fields: dialogue("a").then(notes.clone()),
                    origins: origins(&["y", "z"]),
                },
            ];
            let batch = store.batch().await.unwrap();
            let got = batch.store().update_panels_for(updates).await.unwrap();
            assert_eq!(batch.commit().await.unwrap(), Committed::All, "{b}");
            let answer: Vec<(&str, Vec<i64>)> = got
                .iter()
                .map(|(p, r)| (p.id.as_str(), r.clone()))
                .collect();
            assert_eq!(
                answer,
                vec![
                    (ids[1].as_str(), vec![before + 1]),
                    (ids[0].as_str(), vec![before + 2, before + 3])
                ],
                "{b}"
            );
            let first = store.panel(&ids[0]).await.unwrap();
            assert_eq!(
                (first.dialogue.as_str(), first.notes.as_str()),
                ("a", "n"),
                "{b}"
            );
            let second = store.panel(&ids[1]).await.unwrap();
            assert_eq!(
                (second.dialogue.as_str(), second.notes.as_str()),
                ("before", "n"),
                "{b}"
            );
            assert_eq!(
                (got[1].0.notes.as_str(), &got[1].0.updated_at),
                ("n", &first.updated_at),
                "{b}: the answer is the stored row"
            );
            let logged: Vec<Option<String>> = store
                .ops_after(&sb, before, 10)
                .await
                .unwrap()
                .into_iter()
                .map(|o| o.op_id)
                .collect();
            assert_eq!(logged, ["x", "y", "z"].map(|o| Some(o.to_string())), "{b}");
            assert_eq!(
                store.storyboard(&sb).await.unwrap().revision,
                before + 3,
                "{b}"
            );

            let twice = vec![
                PanelUpdate {
                    id: &ids[0],
                    fields: notes.clone(),
                    origins: Vec::new(),
                },
                PanelUpdate {
                    id: &ids[0],
                    fields: notes.clone(),
                    origins: Vec::new(),
                },
            ];
            let refused = store.update_panels_for(twice).await;
            assert!(matches!(refused, Err(crate::StoreError::Invalid(_))), "{b}");
            assert_eq!(
                store.storyboard(&sb).await.unwrap().revision,
                before + 3,
                "{b}"
            );
        }
    }

    /// A batch logs its changes at its commit: each with its own revision and origin, in order,
    /// over two storyboards; inside it the storyboard reports the revision reached; outside,
    /// nothing shows until the commit, and the next write after it takes the next revision. A
    /// change logged before (a re-sent operation) makes the commit keep nothing.
    #[tokio::test]
    async fn a_batch_logs_its_changes_at_its_commit() {
        use crate::oplog::Origin;
        for (b, store) in fresh_stores().await {
            let sb = storyboard(&store).await;
            let project = store.storyboard(&sb).await.unwrap().project_id;
            let other = store
                .create_storyboard(&project, &Title::try_from("T").unwrap())
                .await
                .unwrap()
                .id;
            let p = store
                .create_panel(&sb, &Placement::default(), &PanelFields::default())
                .await
                .unwrap();
            let (before, other_before) = (
                store.storyboard(&sb).await.unwrap().revision,
                store.storyboard(&other).await.unwrap().revision,
            );
            let batch = store.batch().await.unwrap();
            let by = |op: &str| batch.store().with_origin(Origin::new("c1", op, "u1"));
            by("a").update_panel(&p.id, &dialogue("one")).await.unwrap();
            let renamed = by("b")
                .rename_storyboard(&other, &Title::try_from("T2").unwrap())
                .await
                .unwrap();
            assert_eq!(renamed.revision, other_before + 1, "{b}: reached inside");
            by("c").update_panel(&p.id, &dialogue("two")).await.unwrap();
            // The batch's own changes are found by their origin before they are written.
            let found = batch
                .store()
                .op_revision(&sb, "c1", "c", "u1")
                .await
                .unwrap();
            assert_eq!(found, Some(before + 2), "{b}");
            assert_eq!(
                batch.store().storyboard(&sb).await.unwrap().revision,
                before + 2,
                "{b}"
            );
            assert!(
                store.ops_after(&sb, before, 10).await.unwrap().is_empty(),
                "{b}"
            );
            assert_eq!(store.storyboard(&sb).await.unwrap().revision, before, "{b}");
            assert_eq!(batch.commit().await.unwrap(), Committed::All, "{b}");
            let ops = store.ops_after(&sb, before, 10).await.unwrap();
            let got: Vec<(i64, Option<&str>)> = ops
                .iter()
                .map(|o| (o.revision, o.op_id.as_deref()))
                .collect();
            assert_eq!(
                got,
                vec![(before + 1, Some("a")), (before + 2, Some("c"))],
                "{b}"
            );
            assert!(
                ops.iter().all(|o| o.client_id.as_deref() == Some("c1")
                    && o.user_id.as_deref() == Some("u1")
                    && o.event.entity == "panel"),
                "{b}"
            );
            let other_ops = store.ops_after(&other, other_before, 10).await.unwrap();
            assert_eq!(other_ops.len(), 1, "{b}");
            assert_eq!(other_ops[0].op_id.as_deref(), Some("b"), "{b}");
            assert_eq!(
                store.storyboard(&sb).await.unwrap().revision,
                before + 2,
                "{b}"
            );
            assert_eq!(
                store.storyboard(&other).await.unwrap().revision,
                other_before + 1,
                "{b}"
            );
            store.update_panel(&p.id, &dialogue("three")).await.unwrap();
            assert_eq!(
                store.storyboard(&sb).await.unwrap().revision,
                before + 3,
                "{b}"
            );

            // Operation "a" again: the log's key refuses it, and the batch keeps nothing.
            let batch = store.batch().await.unwrap();
            let by = |op: &str| batch.store().with_origin(Origin::new("c1", op, "u1"));
            by("d")
                .update_panel(&p.id, &dialogue("four"))
                .await
                .unwrap();
            by("a")
                .update_panel(&p.id, &dialogue("five"))
                .await
                .unwrap();
            assert_eq!(batch.commit().await.unwrap(), Committed::RolledBack, "{b}");
            assert_eq!(store.panel(&p.id).await.unwrap().dialogue, "three", "{b}");
            assert_eq!(
                store.storyboard(&sb).await.unwrap().revision,
                before + 3,
                "{b}"
            );
            assert_eq!(
                store.ops_after(&sb, before + 3, 10).await.unwrap().len(),
                0,
                "{b}"
            );
        }
    }

    /// A batch of more operations than one log statement holds (on SQLite the rows go in chunks)
    /// logs every one, in order, each with its own revision.
    #[tokio::test]
    async fn a_batch_of_many_operations_logs_them_all_in_order() {
        use crate::oplog::Origin;
        let n = 2 * LOG_ROWS_PER_STATEMENT + 22;
        for (b, store) in fresh_stores().await {
            let sb = storyboard(&store).await;
            let p = store
                .create_panel(&sb, &Placement::default(), &PanelFields::default())
                .await
                .unwrap();
            let before = store.storyboard(&sb).await.unwrap().revision;
            let batch = store.batch().await.unwrap();
            for i in 0..n {
                batch
                    .store()
                    .with_origin(Origin::new("c1", &format!("op{i}"), "u1"))
                    .update_panel(&p.id, &dialogue(&format!("line {i}")))
                    .await
                    .unwrap();
            }
            assert_eq!(batch.commit().await.unwrap(), Committed::All, "{b}");
            let ops = store.ops_after(&sb, before, 1000).await.unwrap();
            let got: Vec<(i64, String)> = ops
                .iter()
                .map(|o| (o.revision, o.op_id.clone().unwrap_or_default()))
                .collect();
            let want: Vec<(i64, String)> = (0..n)
                .map(|i| (before + 1 + i as i64, format!("op{i}")))
                .collect();
            assert_eq!(got, want, "{b}");
            assert_eq!(
                store.storyboard(&sb).await.unwrap().revision,
                before + n as i64,
                "{b}"
            );
            let last = format!("line {}", n - 1);
            assert_eq!(store.panel(&p.id).await.unwrap().dialogue, last, "{b}");
        }
    }

    /// A handle kept past its batch's end refuses to run, instead of writing outside it; a
    /// dropped batch is rolled back.
    #[tokio::test]
    async fn a_batch_ends_for_every_handle() {
        for (b, store) in fresh_stores().await {
            let sb = storyboard(&store).await;
            let batch = store.batch().await.unwrap();
            let kept = batch.store().clone();
            assert!(kept.batch().await.is_err(), "{b}: batches do not nest");
            batch.rollback().await.unwrap();
            assert!(
                matches!(kept.storyboard(&sb).await, Err(crate::StoreError::Batch(_))),
                "{b}"
            );
            let dropped = store.batch().await.unwrap();
            let p = dropped
                .store()
                .create_panel(&sb, &Placement::default(), &PanelFields::default())
                .await
                .unwrap();
            drop(dropped);
            assert!(
                store.panel(&p.id).await.is_err(),
                "{b}: a dropped batch keeps nothing"
            );
        }
    }
}
