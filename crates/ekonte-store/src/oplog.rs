//! The storyboard operation log. Every change to a storyboard's content raises its revision and
//! records, in the same transaction, an [`Event`] naming what changed (and who asked, when the
//! change came from a live client). The log is the one source of pushes: servers tail it and send
//! each change — the changed row as it now is — to every client on the storyboard, whichever
//! process and whichever route (websocket or REST) made it. A reconnecting client asks for the
//! events after the last revision it saw.

use crate::{now, Result, Store, StoreError};
use serde::{Deserialize, Serialize};
use sqlx::Row;

/// What changed at one revision. Clients fetch or receive the row's current state, so applying
/// events in revision order converges whatever happened in between.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Event {
    /// `storyboard`, `panel`, `figure` or `clip`.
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
        tx: &mut sqlx::Transaction<'_, sqlx::Any>,
        storyboard_id: &str,
        event: Event,
    ) -> Result<i64> {
        let at = now();
        let rev: Option<i64> = sqlx::query_scalar(
            "UPDATE storyboards SET revision = revision + 1, updated_at = $1 WHERE id = $2 RETURNING revision",
        )
        .bind(&at)
        .bind(storyboard_id)
        .fetch_optional(&mut **tx)
        .await?;
        let rev = rev.ok_or(StoreError::NotFound("storyboard"))?;
        let origin = self.origin.as_deref();
        sqlx::query(
            "INSERT INTO storyboard_ops (storyboard_id, revision, client_id, op_id, user_id, event, created_at) \
             VALUES ($1, $2, $3, $4, $5, $6, $7)",
        )
        .bind(storyboard_id)
        .bind(rev)
        .bind(origin.map(|o| o.client_id.as_str()))
        .bind(origin.map(|o| o.op_id.as_str()))
        .bind(origin.map(|o| o.user_id.as_str()))
        .bind(crate::models::to_json(&event))
        .bind(&at)
        .execute(&mut **tx)
        .await
        .map_err(crate::error::on_unique("this operation was already applied"))?;
        Ok(rev)
    }

    /// The logged changes after `revision`, oldest first, at most `limit`.
    pub async fn ops_after(
        &self,
        storyboard_id: &str,
        revision: i64,
        limit: i64,
    ) -> Result<Vec<LoggedOp>> {
        let rows = sqlx::query(
            "SELECT revision, client_id, op_id, user_id, event, created_at FROM storyboard_ops \
             WHERE storyboard_id = $1 AND revision > $2 ORDER BY revision LIMIT $3",
        )
        .bind(storyboard_id)
        .bind(revision)
        .bind(limit)
        .fetch_all(self.pool())
        .await?;
        rows.iter()
            .map(|r| {
                let event: String = r.try_get("event")?;
                Ok(LoggedOp {
                    revision: r.try_get("revision")?,
                    event: crate::models::from_json(&event)?,
                    client_id: r.try_get("client_id")?,
                    op_id: r.try_get("op_id")?,
                    user_id: r.try_get("user_id")?,
                    created_at: r.try_get("created_at")?,
                })
            })
            .collect()
    }

    /// The revision at which a client's operation was applied, if it was.
    pub async fn op_revision(
        &self,
        storyboard_id: &str,
        client_id: &str,
        op_id: &str,
    ) -> Result<Option<i64>> {
        Ok(sqlx::query_scalar(
            "SELECT revision FROM storyboard_ops WHERE storyboard_id = $1 AND client_id = $2 AND op_id = $3",
        )
        .bind(storyboard_id)
        .bind(client_id)
        .bind(op_id)
        .fetch_optional(self.pool())
        .await?)
    }

    /// The first revision still in the log (older ones may be pruned), or none when empty.
    pub async fn oldest_logged(&self, storyboard_id: &str) -> Result<Option<i64>> {
        Ok(
            sqlx::query_scalar("SELECT MIN(revision) FROM storyboard_ops WHERE storyboard_id = $1")
                .bind(storyboard_id)
                .fetch_one(self.pool())
                .await?,
        )
    }
}
