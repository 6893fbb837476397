//! The storyboard operation log. Every change to a storyboard's content raises its revision and
//! records, in the same transaction, an [`Event`] naming what changed (and who asked, when the
//! change came from a live client). The log is the one source of pushes: servers tail it and send
//! each change — the changed row as it now is — to every client on the storyboard, whichever
//! process and whichever route (websocket or REST) made it. A reconnecting client asks for the
//! events after the last revision it saw.
//!
//! On PostgreSQL each logged change also sends `NOTIFY ekonte_ops, '<storyboard id> <revision>'`
//! inside its transaction, so it is delivered exactly when the change commits; every server process
//! listens ([`OpListener`]) and reads the log at once instead of waiting for its next poll. The log
//! stays the source of truth: a missed notification only delays a push until the poll.

use crate::{now, Result, Store, StoreError};
use serde::{Deserialize, Serialize};
use sqlx::Row;

/// What changed at one revision. Clients fetch or receive the row's current state, so applying
/// events in revision order converges whatever happened in between.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Event {
    /// `storyboard`, `panel`, `figure`, `clip`, `message` or `character`.
    pub entity: String,
    /// The row's id (for a figure, the panel id and character id below identify it).
    pub id: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub panel_id: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub character_id: Option<String>,
    #[serde(default)]
    pub deleted: bool,
}

impl Event {
    pub fn storyboard() -> Event {
        Event {
            entity: "storyboard".into(),
            id: String::new(),
            panel_id: None,
            character_id: None,
            deleted: false,
        }
    }

    pub fn panel(id: &str) -> Event {
        Event {
            entity: "panel".into(),
            id: id.into(),
            panel_id: None,
            character_id: None,
            deleted: false,
        }
    }

    pub fn figure(panel_id: &str, character_id: &str) -> Event {
        Event {
            entity: "figure".into(),
            id: format!("{panel_id}/{character_id}"),
            panel_id: Some(panel_id.into()),
            character_id: Some(character_id.into()),
            deleted: false,
        }
    }

    pub fn clip(id: &str, panel_id: &str) -> Event {
        Event {
            entity: "clip".into(),
            id: id.into(),
            panel_id: Some(panel_id.into()),
            character_id: None,
            deleted: false,
        }
    }

    /// A message on the storyboard's board (new, edited, deleted or its thread resolved).
    pub fn message(id: &str) -> Event {
        Event {
            entity: "message".into(),
            id: id.into(),
            panel_id: None,
            character_id: None,
            deleted: false,
        }
    }

    /// A character of the storyboard's project (logged in every storyboard of the project, since
    /// each one draws it).
    pub fn character(id: &str) -> Event {
        Event {
            entity: "character".into(),
            id: id.into(),
            panel_id: None,
            character_id: Some(id.into()),
            deleted: false,
        }
    }

    pub fn deleted(mut self) -> Event {
        self.deleted = true;
        self
    }
}

/// Who made a change, when it came from a live client: its connection's id, the operation's id
/// and the user.
#[derive(Clone, Debug, Default)]
pub struct Origin {
    pub client_id: String,
    pub op_id: String,
    pub user_id: String,
    /// The revision of the last change logged through this origin (0 before any): once the
    /// call that made it returned, it is committed.
    pub revision: std::sync::Arc<std::sync::atomic::AtomicI64>,
}

impl Origin {
    pub fn new(client_id: &str, op_id: &str, user_id: &str) -> Origin {
        Origin {
            client_id: client_id.into(),
            op_id: op_id.into(),
            user_id: user_id.into(),
            revision: Default::default(),
        }
    }

    /// The revision of the last change logged through this origin, if any.
    pub fn revision(&self) -> Option<i64> {
        Some(self.revision.load(std::sync::atomic::Ordering::SeqCst)).filter(|r| *r > 0)
    }
}

/// The PostgreSQL notification channel of committed changes.
pub const NOTIFY_CHANNEL: &str = "ekonte_ops";

/// Committed changes of every process, as they commit (PostgreSQL `LISTEN`).
pub struct OpListener {
    listener: sqlx::postgres::PgListener,
}

/// What a notification on [`NOTIFY_CHANNEL`] announces (payload `<storyboard> <revision>` or
/// `members <project>`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Notice {
    /// A change logged at this revision of this storyboard.
    Change {
        storyboard_id: String,
        revision: i64,
    },
    /// A member of this project lost a right (role lowered, removed, the project deleted):
    /// open connections check theirs again.
    Members { project_id: String },
    /// The listener lost its connection and is listening again: notices sent meanwhile are
    /// lost, so whatever they could have announced must be looked at again.
    Resumed,
}

impl OpListener {
    /// The next committed notice. After a lost connection it reconnects and answers
    /// [`Notice::Resumed`] (notifications sent meanwhile are lost).
    pub async fn recv(&mut self) -> Result<Notice> {
        loop {
            let Some(n) = self.listener.try_recv().await? else {
                return Ok(Notice::Resumed);
            };
            match n.payload().split_once(' ') {
                Some(("members", project)) => {
                    return Ok(Notice::Members {
                        project_id: project.to_string(),
                    })
                }
                Some((sb, rev)) => {
                    if let Ok(revision) = rev.parse() {
                        return Ok(Notice::Change {
                            storyboard_id: sb.to_string(),
                            revision,
                        });
                    }
                }
                None => {}
            }
        }
    }
}

impl Store {
    /// On PostgreSQL, announces at `tx`'s commit that a project's members changed (see
    /// [`Notice::Members`]); nothing on SQLite, where one process serves.
    pub(crate) async fn announce_members(
        &self,
        tx: &mut crate::WriteTx,
        project_id: &str,
    ) -> Result<()> {
        if self.backend() == crate::Backend::Postgres {
            sqlx::query("SELECT pg_notify($1, 'members ' || $2)")
                .bind(NOTIFY_CHANNEL)
                .bind(project_id)
                .execute(&mut **tx)
                .await?;
        }
        Ok(())
    }
}

/// One logged change.
#[derive(Clone, Debug, Serialize, utoipa::ToSchema)]
pub struct LoggedOp {
    pub revision: i64,
    pub event: Event,
    pub client_id: Option<String>,
    pub op_id: Option<String>,
    pub user_id: Option<String>,
    pub created_at: String,
}

impl Store {
    /// The same store, recording `origin` with every change it logs.
    pub fn with_origin(&self, origin: Origin) -> Store {
        let mut s = self.clone();
        s.origin = Some(std::sync::Arc::new(origin));
        s
    }

    /// Raises a storyboard's revision and logs `event` at it; returns the new revision.
    pub(crate) async fn bump(
        &self,
        tx: &mut crate::WriteTx,
        storyboard_id: &str,
        event: Event,
    ) -> Result<i64> {
        let at = now();
        let origin = self.origin.as_deref();
        if let Some(pinned) = &self.pinned {
            return self
                .bump_in_batch(pinned, tx, storyboard_id, event, at)
                .await;
        }
        if self.backend() == crate::Backend::Postgres {
            // One round trip: the storyboard's row stays locked from here to the commit, so every
            // other change to the storyboard waits this long.
            let rev: Option<i64> = sqlx::query_scalar(
                "WITH raised AS (UPDATE storyboards SET revision = revision + 1, updated_at = $1 WHERE id = $2 RETURNING revision), \
                 logged AS (INSERT INTO storyboard_ops (storyboard_id, revision, client_id, op_id, user_id, event, created_at) \
                   SELECT $2, revision, $3, $4, $5, $6, $1 FROM raised RETURNING revision) \
                 SELECT revision FROM logged, LATERAL (SELECT pg_notify($7, $2 || ' ' || logged.revision)) AS sent",
            )
            .bind(&at)
            .bind(storyboard_id)
            .bind(origin.map(|o| o.client_id.as_str()))
            .bind(origin.map(|o| o.op_id.as_str()))
            .bind(origin.map(|o| o.user_id.as_str()))
            .bind(crate::models::to_json(&event))
            .bind(NOTIFY_CHANNEL)
            .fetch_optional(&mut **tx)
            .await
            .map_err(crate::error::on_unique("this operation was already applied"))?;
            let rev = rev.ok_or(StoreError::NotFound("storyboard"))?;
            if let Some(o) = origin {
                o.revision.store(rev, std::sync::atomic::Ordering::SeqCst);
            }
            return Ok(rev);
        }
        // One statement: the log row goes in at the next revision, and a trigger
        // (migrations/sqlite/0011) raises the storyboard to it.
        let rev: Option<i64> = sqlx::query_scalar(
            "INSERT INTO storyboard_ops (storyboard_id, revision, client_id, op_id, user_id, event, created_at) \
             SELECT id, revision + 1, $2, $3, $4, $5, $6 FROM storyboards WHERE id = $1 RETURNING revision",
        )
        .bind(storyboard_id)
        .bind(origin.map(|o| o.client_id.as_str()))
        .bind(origin.map(|o| o.op_id.as_str()))
        .bind(origin.map(|o| o.user_id.as_str()))
        .bind(crate::models::to_json(&event))
        .bind(&at)
        .fetch_optional(&mut **tx)
        .await
        .map_err(crate::error::on_unique("this operation was already applied"))?;
        let rev = rev.ok_or(StoreError::NotFound("storyboard"))?;
        if let Some(o) = origin {
            o.revision.store(rev, std::sync::atomic::Ordering::SeqCst);
        }
        Ok(rev)
    }

    /// [`Store::bump`] inside a batch: the revision is the storyboard's next one, the log row
    /// is written at the batch's commit (see [`crate::Batch`]).
    async fn bump_in_batch(
        &self,
        pinned: &crate::batch::Pinned,
        tx: &mut crate::WriteTx,
        storyboard_id: &str,
        event: Event,
        at: String,
    ) -> Result<i64> {
        let reached = pinned.log().reached(storyboard_id);
        let current = match reached {
            Some(r) => r,
            None => {
                // The first change of this storyboard in the batch: on PostgreSQL its row stays
                // locked from here to the commit, as a raise of its revision would hold it.
                let sql = match self.backend() {
                    crate::Backend::Postgres => {
                        "SELECT revision FROM storyboards WHERE id = $1 FOR UPDATE"
                    }
                    crate::Backend::Sqlite => "SELECT revision FROM storyboards WHERE id = $1",
                };
                let rev: Option<i64> = sqlx::query_scalar(sql)
                    .bind(storyboard_id)
                    .fetch_optional(&mut **tx)
                    .await?;
                rev.ok_or(StoreError::NotFound("storyboard"))?
            }
        };
        let rev = current + 1;
        let origin = self.origin.as_deref();
        let mut log = pinned.log();
        log.rows.push(crate::batch::LogRow {
            storyboard_id: storyboard_id.to_string(),
            revision: rev,
            client_id: origin.map(|o| o.client_id.clone()),
            op_id: origin.map(|o| o.op_id.clone()),
            user_id: origin.map(|o| o.user_id.clone()),
            event: crate::models::to_json(&event),
            created_at: at,
        });
        if let Some(o) = origin {
            o.revision.store(rev, std::sync::atomic::Ordering::SeqCst);
        }
        Ok(rev)
    }

    /// Logs `event` in every storyboard of a project (in id order, so two such transactions never
    /// wait on each other's locks); for changes every storyboard shows, such as a character's.
    pub(crate) async fn bump_project(
        &self,
        tx: &mut crate::WriteTx,
        project_id: &str,
        event: Event,
    ) -> Result<()> {
        let boards: Vec<String> =
            sqlx::query_scalar("SELECT id FROM storyboards WHERE project_id = $1 ORDER BY id")
                .bind(project_id)
                .fetch_all(&mut **tx)
                .await?;
        for sb in boards {
            self.bump(tx, &sb, event.clone()).await?;
        }
        Ok(())
    }

    /// The logged changes after `revision`, oldest first, at most `limit`: only changes on disk
    /// (every batch committed so far is flushed first, see `flush`), since they are pushed on
    /// to clients as durable.
    pub async fn ops_after(
        &self,
        storyboard_id: &str,
        revision: i64,
        limit: i64,
    ) -> Result<Vec<LoggedOp>> {
        self.flushed().await?;
        let rows = sqlx::query(
            "SELECT revision, client_id, op_id, user_id, event, created_at FROM storyboard_ops \
             WHERE storyboard_id = $1 AND revision > $2 ORDER BY revision LIMIT $3",
        )
        .bind(storyboard_id)
        .bind(revision)
        .bind(limit)
        .fetch_all(&mut *self.conn().await?)
        .await?;
        rows.iter().map(logged_from_row).collect()
    }

    /// The revision at which a client's operation was applied by `user_id`, if it was (and is on
    /// disk: it is acknowledged with it).
    pub async fn op_revision(
        &self,
        storyboard_id: &str,
        client_id: &str,
        op_id: &str,
        user_id: &str,
    ) -> Result<Option<i64>> {
        // Inside a batch, its own changes are logged at its commit: look among them first.
        if let Some(p) = &self.pinned {
            let log = p.log();
            let mine = log.rows.iter().rev().find(|r| {
                r.storyboard_id == storyboard_id
                    && r.client_id.as_deref() == Some(client_id)
                    && r.op_id.as_deref() == Some(op_id)
                    && r.user_id.as_deref() == Some(user_id)
            });
            if let Some(r) = mine {
                return Ok(Some(r.revision));
            }
        }
        self.flushed().await?;
        Ok(sqlx::query_scalar(
            "SELECT revision FROM storyboard_ops WHERE storyboard_id = $1 AND client_id = $2 AND op_id = $3 AND user_id = $4",
        )
        .bind(storyboard_id)
        .bind(client_id)
        .bind(op_id)
        .bind(user_id)
        .fetch_optional(&mut *self.conn().await?)
        .await?)
    }

    /// A listener for the changes committed by every process on this database: PostgreSQL's
    /// `LISTEN ekonte_ops`. None on SQLite (one process; the log is polled).
    pub async fn op_listener(&self) -> Result<Option<OpListener>> {
        if self.backend() != crate::Backend::Postgres {
            return Ok(None);
        }
        let url = self.pool().connect_options().database_url.clone();
        let mut listener = sqlx::postgres::PgListener::connect(url.as_str()).await?;
        listener.listen(NOTIFY_CHANNEL).await?;
        Ok(Some(OpListener { listener }))
    }

    /// The first revision still in the log (older ones may be pruned), or none when empty.
    pub async fn oldest_logged(&self, storyboard_id: &str) -> Result<Option<i64>> {
        Ok(
            sqlx::query_scalar("SELECT MIN(revision) FROM storyboard_ops WHERE storyboard_id = $1")
                .bind(storyboard_id)
                .fetch_one(&mut *self.conn().await?)
                .await?,
        )
    }
}

fn logged_from_row(r: &sqlx::any::AnyRow) -> Result<LoggedOp> {
    let event: String = r.try_get("event")?;
    Ok(LoggedOp {
        revision: r.try_get("revision")?,
        event: crate::models::from_json(&event)?,
        client_id: r.try_get("client_id")?,
        op_id: r.try_get("op_id")?,
        user_id: r.try_get("user_id")?,
        created_at: r.try_get("created_at")?,
    })
}

#[cfg(test)]
mod tests {
    use crate::domain::Title;
    use crate::testing::fresh_stores;

    /// On PostgreSQL a committed change is announced with its storyboard and revision; a rolled
    /// back one is not; a change of members is announced with its project. SQLite has no
    /// listener.
    #[tokio::test]
    async fn committed_changes_are_announced() {
        for (b, store) in fresh_stores().await {
            let (_, project) = crate::testing::seed_project(&store).await;
            let one = store
                .create_storyboard(&project, &Title::try_from("S").unwrap())
                .await
                .unwrap();
            let two = store
                .create_storyboard(&project, &Title::try_from("S2").unwrap())
                .await
                .unwrap();
            let mut listener = store.op_listener().await.expect("listen");
            if b == "sqlite" {
                assert!(listener.is_none());
                continue;
            }
            let Some(listener) = listener.as_mut() else {
                panic!("{b}: a listener")
            };
            async fn next(listener: &mut super::OpListener) -> super::Notice {
                tokio::time::timeout(std::time::Duration::from_secs(10), listener.recv())
                    .await
                    .expect("a notification")
                    .expect("received")
            }
            // A change rolled back (on the second storyboard) announces nothing.
            {
                let mut tx = store.begin_write().await.unwrap();
                store
                    .bump(&mut tx, &two.id, super::Event::storyboard())
                    .await
                    .unwrap();
                tx.rollback().await.unwrap();
            }
            let renamed = store
                .rename_storyboard(&one.id, &Title::try_from("T").unwrap())
                .await
                .unwrap();
            let got = next(listener).await;
            assert_eq!(
                got,
                super::Notice::Change {
                    storyboard_id: one.id.clone(),
                    revision: renamed.revision
                },
                "{b}"
            );
            // Deleting the project takes its members' rights: announced as such.
            store.delete_project(&project).await.unwrap();
            let got = next(listener).await;
            assert_eq!(
                got,
                super::Notice::Members {
                    project_id: project.clone()
                },
                "{b}"
            );
        }
    }
}
