//! Batches on SQLite commit without waiting for the disk, then flush the write-ahead log
//! themselves, so the next batch writes while this one's flush runs.
//!
//! With `synchronous = FULL` (every other connection of the store) a commit flushes the
//! write-ahead log (`fsync`) while it still holds SQLite's one write lock, so the next writer waits
//! for the disk too. The batch connections run `synchronous = NORMAL`: a commit writes its frames
//! to the log and lets the lock go; then [`Unflushed::flush`] flushes the log file. Flushing the
//! log after the commit is what `FULL` adds to `NORMAL` in WAL mode (SQLite's documentation of
//! `PRAGMA synchronous`), so a batch is exactly as durable once its flush returns, and nothing in
//! it is acknowledged before that. A process killed between the commit and the flush loses
//! nothing either: the frames are in the operating system's cache.
//!
//! Flushes are shared: a commit is numbered when it returns, a flush covers every commit numbered
//! before it started, and a commit already covered by another's flush does not flush again (the
//! group commit of the disk writes, as PostgreSQL's WAL writer does for concurrent commits).
//!
//! A job's claim commits on these connections too, and is neither numbered nor flushed: nothing
//! is answered as durable from it, and the next flushed commit carries it to disk
//! (`Store::conn_unflushed`).
//!
//! What this changes for readers: between a batch's commit and its flush, other connections can
//! read its rows (a REST read, for a fraction of a millisecond). Reads whose result is passed on
//! as durable — the operation log read by the live tail and by a client's catch-up
//! ([`crate::Store::ops_after`]), and the revision of an operation sent again
//! ([`crate::Store::op_revision`]) — first wait for every commit so far to be flushed
//! ([`Unflushed::flush_all`]).

use crate::{Result, StoreError};
use sqlx::AnyPool;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

/// The batch connections of a SQLite file, and how far their commits are flushed.
#[derive(Debug)]
pub(crate) struct Unflushed {
    /// The connections batches run on (`synchronous = NORMAL`).
    pub(crate) pool: AnyPool,
    /// The database's write-ahead log file.
    wal: PathBuf,
    /// Commits made on `pool` so far (each commit's number).
    pub(crate) committed: AtomicU64,
    /// The highest commit number known flushed.
    pub(crate) flushed: AtomicU64,
    /// Held by the flush running now.
    flushing: tokio::sync::Mutex<()>,
}

impl Unflushed {
    pub(crate) fn new(pool: AnyPool, database: PathBuf) -> Unflushed {
        let mut wal = database.into_os_string();
        wal.push("-wal");
        Unflushed {
            pool,
            wal: wal.into(),
            committed: AtomicU64::new(0),
            flushed: AtomicU64::new(0),
            flushing: tokio::sync::Mutex::new(()),
        }
    }

    /// Numbers a commit that has just returned (its frames are in the log, maybe not on disk).
    pub(crate) fn committed(&self) -> u64 {
        self.committed.fetch_add(1, Ordering::SeqCst) + 1
    }

    /// Returns once commit `seq` is on disk, flushing the log unless a flush since covered it.
    pub(crate) async fn flush(&self, seq: u64) -> Result<()> {
        if self.flushed.load(Ordering::SeqCst) >= seq {
            return Ok(());
        }
        let _one = self.flushing.lock().await;
        if self.flushed.load(Ordering::SeqCst) >= seq {
            return Ok(());
        }
        // Every commit numbered by now is in the log file before this flush starts.
        let upto = self.committed.load(Ordering::SeqCst);
        // Opened by name each time, not kept open: a log SQLite had deleted and made again would
        // leave a kept descriptor flushing the old file (an open costs microseconds).
        let wal = self.wal.clone();
        tokio::task::spawn_blocking(move || {
            std::fs::File::open(&wal)
                .and_then(|f| f.sync_data())
                .map_err(|e| {
                    std::io::Error::new(
                        e.kind(),
                        format!("could not flush the write-ahead log {}: {e}", wal.display()),
                    )
                })
        })
        .await
        .map_err(std::io::Error::other)
        .and_then(|synced| synced)
        .map_err(|e| StoreError::Database(sqlx::Error::Io(e)))?;
        self.flushed.fetch_max(upto, Ordering::SeqCst);
        Ok(())
    }

    /// Returns once every commit made so far is on disk.
    pub(crate) async fn flush_all(&self) -> Result<()> {
        self.flush(self.committed.load(Ordering::SeqCst)).await
    }
}
