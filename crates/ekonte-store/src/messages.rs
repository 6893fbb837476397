//! The message board of a storyboard, each person's notification inbox, and the mail outbox.
//!
//! A message sits on a storyboard and may be anchored to a panel, a character and a frame, with a
//! drawn annotation (strokes in the panel's drawing space, as in the sketch JSON). A reply names
//! its thread's first message, so a thread is one root and a flat list of replies. Bodies are
//! plain text: they are stored exactly as written (a `<script>` tag stays text) and every client
//! must render them as text. Deleting keeps the row, emptied, so threads stay whole. Every change
//! to a board (a new message or reply, an edit, a deletion, a thread resolved or reopened) is
//! logged in the storyboard's operation log in its transaction, so live clients receive it.
//!
//! Notifications are written in the same transaction as the message that causes them (a mention,
//! or a reply in a thread someone started). Mail goes through `mail_outbox`: a row is queued, a
//! `mail.send` job sends it and marks it sent; its `smtp_message_id` is derived from the row's id,
//! so a resend after a crash carries the same Message-ID.

use crate::models::{from_json, to_json};
use crate::{new_id, now, Page, Result, Store, StoreError};
use serde::Serialize;
use sqlx::any::AnyRow;
use sqlx::Row;
use utoipa::ToSchema;

/// A message as the API shows it.
#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct Message {
    pub id: String,
    pub project_id: String,
    pub storyboard_id: String,
    pub panel_id: Option<String>,
    pub character_id: Option<String>,
    pub frame: Option<i64>,
    /// The thread's first message; none for a thread's first message itself.
    pub parent_id: Option<String>,
    pub author_id: Option<String>,
    pub author_name: Option<String>,
    /// Plain text, stored as written: render it as text, never as HTML.
    pub body: String,
    /// Strokes over the panel, as in the sketch JSON (`[{"points": [[x, y], …]}, …]`).
    #[schema(value_type = Vec<Object>)]
    pub annotation: serde_json::Value,
    /// The ids of the members `@mentioned` in the body.
    pub mentions: Vec<String>,
    pub resolved_at: Option<String>,
    pub resolved_by: Option<String>,
    pub edited_at: Option<String>,
    pub deleted_at: Option<String>,
    pub created_at: String,
}

/// A message to write. Anchors and parent are checked against the storyboard.
#[derive(Clone, Debug, Default)]
pub struct NewMessage {
    pub panel_id: Option<String>,
    pub character_id: Option<String>,
    pub frame: Option<i64>,
    pub parent_id: Option<String>,
    pub body: String,
    pub annotation: serde_json::Value,
    pub mentions: Vec<String>,
}

/// Why someone was notified.
pub const REASON_MENTION: &str = "mention";
pub const REASON_REPLY: &str = "reply";
/// An outbox row sent on purpose by a member to chosen people.
pub const REASON_SENT: &str = "sent";

/// Someone to tell about a new message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Notified {
    pub user_id: String,
    pub reason: &'static str,
}

#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct Notification {
    pub id: String,
    pub project_id: String,
    pub message_id: String,
    /// `mention` or `reply`.
    pub reason: String,
    pub read_at: Option<String>,
    pub created_at: String,
    /// The message that caused it.
    pub message: Message,
}

/// A mail in the outbox and what became of it.
#[derive(Clone, Debug, Serialize, ToSchema)]
pub struct OutboxMail {
    pub id: String,
    pub project_id: String,
    pub message_id: Option<String>,
    pub sender_id: Option<String>,
    pub recipient_id: Option<String>,
    pub to_email: String,
    /// `mention`, `reply` or `sent`.
    pub reason: String,
    pub subject: String,
    pub body_text: String,
    /// The link to the panel (or storyboard) the mail is about.
    pub link: String,
    /// `queued` (waiting for a worker, or for an SMTP server to be configured), `sent` or `failed`.
    pub state: String,
    pub attempts: i64,
    pub last_error: Option<String>,
    /// The Message-ID header the mail carries (derived from the row's id).
    pub smtp_message_id: String,
    pub created_at: String,
    pub sent_at: Option<String>,
}

/// A mail to queue.
#[derive(Clone, Debug)]
pub struct NewMail {
    pub project_id: String,
    pub message_id: Option<String>,
    pub sender_id: Option<String>,
    pub recipient_id: Option<String>,
    pub to_email: String,
    pub reason: String,
    pub subject: String,
    pub body_text: String,
    pub link: String,
}

const MESSAGE_COLUMNS: &str = "m.id, m.project_id, m.storyboard_id, m.panel_id, m.character_id, m.frame, m.parent_id, \
    m.author_id, u.name AS author_name, m.body, m.annotation, m.mentions, m.resolved_at, m.resolved_by, m.edited_at, \
    m.deleted_at, m.created_at";
const MESSAGE_FROM: &str = "messages m LEFT JOIN users u ON u.id = m.author_id";
const OUTBOX_COLUMNS: &str =
    "id, project_id, message_id, sender_id, recipient_id, to_email, reason, subject, body_text, \
    link, state, attempts, last_error, smtp_message_id, created_at, sent_at";

fn message_from_row(row: &AnyRow) -> Result<Message> {
    let annotation: String = row.try_get("annotation")?;
    let mentions: String = row.try_get("mentions")?;
    Ok(Message {
        id: row.try_get("id")?,
        project_id: row.try_get("project_id")?,
        storyboard_id: row.try_get("storyboard_id")?,
        panel_id: row.try_get("panel_id")?,
        character_id: row.try_get("character_id")?,
        frame: row.try_get("frame")?,
        parent_id: row.try_get("parent_id")?,
        author_id: row.try_get("author_id")?,
        author_name: row.try_get("author_name")?,
        body: row.try_get("body")?,
        annotation: from_json(&annotation)?,
        mentions: from_json(&mentions)?,
        resolved_at: row.try_get("resolved_at")?,
        resolved_by: row.try_get("resolved_by")?,
        edited_at: row.try_get("edited_at")?,
        deleted_at: row.try_get("deleted_at")?,
        created_at: row.try_get("created_at")?,
    })
}

fn outbox_from_row(row: &AnyRow) -> Result<OutboxMail> {
    Ok(OutboxMail {
        id: row.try_get("id")?,
        project_id: row.try_get("project_id")?,
        message_id: row.try_get("message_id")?,
        sender_id: row.try_get("sender_id")?,
        recipient_id: row.try_get("recipient_id")?,
        to_email: row.try_get("to_email")?,
        reason: row.try_get("reason")?,
        subject: row.try_get("subject")?,
        body_text: row.try_get("body_text")?,
        link: row.try_get("link")?,
        state: row.try_get("state")?,
        attempts: row.try_get("attempts")?,
        last_error: row.try_get("last_error")?,
        smtp_message_id: row.try_get("smtp_message_id")?,
        created_at: row.try_get("created_at")?,
        sent_at: row.try_get("sent_at")?,
    })
}

/// How often a `mail.send` job tries before the mail is marked failed: with the worker's
/// doubling backoff (capped at five minutes) this rides out an SMTP server that is down for
/// well over an hour.
pub const MAIL_ATTEMPTS: i64 = 25;

/// An outbox row that gathers a `daily` member's unread notifications.
pub const REASON_DIGEST: &str = "digest";

/// The link a mail gives to a message: its panel on the storyboard (or the storyboard), under
/// the server's public address.
pub fn message_link(public_url: &str, m: &Message) -> String {
    let base = public_url.trim_end_matches('/');
    match &m.panel_id {
        Some(p) => format!(
            "{base}/storyboards/{}/panels/{p}?message={}",
            m.storyboard_id, m.id
        ),
        None => format!("{base}/storyboards/{}?message={}", m.storyboard_id, m.id),
    }
}

/// The Message-ID of an outbox row: the same on every attempt, so a duplicate is recognisable.
pub fn smtp_message_id(outbox_id: &str) -> String {
    format!("<{outbox_id}@outbox.ekonte>")
}

/// The `@name` mentions in a text: each `@` at the start or after a non-word character, followed
/// by an e-mail address or a name of letters, digits, `.`, `_` and `-`. Returned lower-cased,
/// without the `@`, in order of appearance, each once. A trailing `.` is taken as punctuation.
pub fn mention_tokens(text: &str) -> Vec<String> {
    let chars: Vec<char> = text.chars().collect();
    let mut out: Vec<String> = Vec::new();
    for i in 0..chars.len() {
        if chars[i] != '@' || (i > 0 && (chars[i - 1].is_alphanumeric() || chars[i - 1] == '_')) {
            continue;
        }
        let mut j = i + 1;
        while j < chars.len()
            && (chars[j].is_alphanumeric() || matches!(chars[j], '.' | '_' | '-' | '@' | '+'))
        {
            j += 1;
        }
        let token: String = chars[i + 1..j].iter().collect();
        let token = token.trim_end_matches(['.', '-']).to_lowercase();
        if !token.is_empty() && !out.contains(&token) {
            out.push(token);
        }
    }
    out
}

impl Store {
    /// The project members a body's `@mentions` name: a mention matches a member's e-mail address,
    /// its part before the `@`, or their name with spaces removed, case-insensitively. Unknown mentions match nobody (and
    /// stay plain text in the body).
    pub async fn resolve_mentions(&self, project_id: &str, body: &str) -> Result<Vec<String>> {
        let tokens = mention_tokens(body);
        if tokens.is_empty() {
            return Ok(Vec::new());
        }
        let members: Vec<(String, String, String)> = sqlx::query_as(
            "SELECT u.id, u.email, u.name FROM memberships m JOIN users u ON u.id = m.user_id WHERE m.project_id = $1",
        )
        .bind(project_id)
        .fetch_all(&mut *self.conn().await?)
        .await?;
        let mut ids = Vec::new();
        for t in &tokens {
            let found = members.iter().find(|(_, email, name)| {
                let email = email.to_lowercase();
                email == *t
                    || email.split('@').next() == Some(t.as_str())
                    || name
                        .chars()
                        .filter(|c| !c.is_whitespace())
                        .collect::<String>()
                        .to_lowercase()
                        == *t
            });
            if let Some((id, _, _)) = found {
                if !ids.contains(id) {
                    ids.push(id.clone());
                }
            }
        }
        Ok(ids)
    }

    /// Writes a message on a storyboard's board and the notifications it causes (mentioned
    /// members; the thread's author, for a reply), all in one transaction. Returns the message and
    /// who was notified (never the author).
    pub async fn create_message(
        &self,
        storyboard_id: &str,
        author_id: &str,
        new: &NewMessage,
    ) -> Result<(Message, Vec<Notified>)> {
        let sb = self.storyboard(storyboard_id).await?;
        if let Some(panel) = &new.panel_id {
            let p = self.panel(panel).await;
            if p.ok().map(|p| p.storyboard_id).as_deref() != Some(storyboard_id) {
                return Err(StoreError::Invalid(format!(
                    "panel {panel} is not in this storyboard"
                )));
            }
        }
        if let Some(c) = &new.character_id {
            let project = self.project_of(crate::boards::Owned::Character(c)).await;
            if project.ok().as_deref() != Some(sb.project_id.as_str()) {
                return Err(StoreError::Invalid(format!(
                    "character {c} is not in this project"
                )));
            }
        }
        // A reply to a reply joins the same thread: parent_id is always the thread's root.
        let root = match &new.parent_id {
            None => None,
            Some(pid) => {
                let parent = self.message(pid).await.map_err(|_| {
                    StoreError::Invalid(format!("message {pid} is not on this board"))
                })?;
                if parent.storyboard_id != storyboard_id {
                    return Err(StoreError::Invalid(format!(
                        "message {pid} is not on this board"
                    )));
                }
                Some(match parent.parent_id {
                    Some(r) => self.message(&r).await?,
                    None => parent,
                })
            }
        };
        let id = new_id();
        let at = now();
        let mut notified: Vec<Notified> = new
            .mentions
            .iter()
            .filter(|u| *u != author_id)
            .map(|u| Notified {
                user_id: u.clone(),
                reason: REASON_MENTION,
            })
            .collect();
        if let Some(r) = &root {
            if let Some(owner) = &r.author_id {
                if owner != author_id && !notified.iter().any(|n| &n.user_id == owner) {
                    notified.push(Notified {
                        user_id: owner.clone(),
                        reason: REASON_REPLY,
                    });
                }
            }
        }
        let mut tx = self.begin_write().await?;
        sqlx::query(
            "INSERT INTO messages (id, project_id, storyboard_id, panel_id, character_id, frame, parent_id, author_id, body, annotation, mentions, created_at) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12)",
        )
        .bind(&id)
        .bind(&sb.project_id)
        .bind(storyboard_id)
        .bind(&new.panel_id)
        .bind(&new.character_id)
        .bind(new.frame)
        .bind(root.as_ref().map(|r| r.id.clone()))
        .bind(author_id)
        .bind(&new.body)
        .bind(to_json(&new.annotation))
        .bind(to_json(&new.mentions))
        .bind(&at)
        .execute(&mut *tx)
        .await?;
        for n in &notified {
            sqlx::query(
                "INSERT INTO notifications (id, user_id, project_id, message_id, reason, created_at) VALUES ($1, $2, $3, $4, $5, $6)",
            )
            .bind(new_id())
            .bind(&n.user_id)
            .bind(&sb.project_id)
            .bind(&id)
            .bind(n.reason)
            .bind(&at)
            .execute(&mut *tx)
            .await?;
        }
        self.bump(&mut tx, storyboard_id, crate::oplog::Event::message(&id))
            .await?;
        tx.commit().await?;
        Ok((self.message(&id).await?, notified))
    }

    pub async fn message(&self, id: &str) -> Result<Message> {
        let row = sqlx::query(&format!(
            "SELECT {MESSAGE_COLUMNS} FROM {MESSAGE_FROM} WHERE m.id = $1"
        ))
        .bind(id)
        .fetch_optional(&mut *self.conn().await?)
        .await?
        .ok_or(StoreError::NotFound("message"))?;
        message_from_row(&row)
    }

    /// The project a message belongs to, or not-found.
    pub async fn message_project(&self, id: &str) -> Result<String> {
        let p: Option<String> = sqlx::query_scalar("SELECT project_id FROM messages WHERE id = $1")
            .bind(id)
            .fetch_optional(&mut *self.conn().await?)
            .await?;
        p.ok_or(StoreError::NotFound("message"))
    }

    /// A board's messages, oldest first; optionally only one panel's, or only one thread (its
    /// root and replies).
    pub async fn list_messages(
        &self,
        storyboard_id: &str,
        panel_id: Option<&str>,
        thread_id: Option<&str>,
        limit: i64,
        after: Option<&str>,
    ) -> Result<Page<Message>> {
        self.keyset_page_filtered(
            &format!(
                "SELECT {MESSAGE_COLUMNS} FROM {MESSAGE_FROM} WHERE m.storyboard_id = $1 AND m.id > $2 \
                 AND ($3 = '' OR m.panel_id = $3) AND ($4 = '' OR m.id = $4 OR m.parent_id = $4) ORDER BY m.id LIMIT $5"
            ),
            storyboard_id,
            after,
            &[panel_id, thread_id],
            limit,
            message_from_row,
            |m| m.id.clone(),
        )
        .await
    }

    /// Changes a message's text and annotation (the author's edit). Mentions are re-read from the
    /// new text; members mentioned now but not before are notified (in the same transaction) and
    /// returned, so they can be mailed.
    pub async fn edit_message(
        &self,
        id: &str,
        body: Option<&str>,
        annotation: Option<&serde_json::Value>,
        mentions: Option<&[String]>,
    ) -> Result<(Message, Vec<Notified>)> {
        let m = self.message(id).await?;
        if m.deleted_at.is_some() {
            return Err(StoreError::Invalid(
                "a deleted message cannot be edited".into(),
            ));
        }
        let mentions = mentions.map_or(m.mentions.clone(), <[String]>::to_vec);
        let newly: Vec<Notified> = mentions
            .iter()
            .filter(|u| !m.mentions.contains(u) && m.author_id.as_ref() != Some(*u))
            .map(|u| Notified {
                user_id: u.clone(),
                reason: REASON_MENTION,
            })
            .collect();
        let at = now();
        let mut tx = self.begin_write().await?;
        sqlx::query(
            "UPDATE messages SET body = $1, annotation = $2, mentions = $3, edited_at = $4 WHERE id = $5",
        )
        .bind(body.unwrap_or(&m.body))
        .bind(to_json(annotation.unwrap_or(&m.annotation)))
        .bind(to_json(&mentions))
        .bind(&at)
        .bind(id)
        .execute(&mut *tx)
        .await?;
        let mut notified = Vec::new();
        for n in newly {
            let done = sqlx::query(
                "INSERT INTO notifications (id, user_id, project_id, message_id, reason, created_at) VALUES ($1, $2, $3, $4, $5, $6) \
                 ON CONFLICT (user_id, message_id, reason) DO NOTHING",
            )
            .bind(new_id())
            .bind(&n.user_id)
            .bind(&m.project_id)
            .bind(id)
            .bind(n.reason)
            .bind(&at)
            .execute(&mut *tx)
            .await?;
            if done.rows_affected() == 1 {
                notified.push(n);
            }
        }
        self.bump(&mut tx, &m.storyboard_id, crate::oplog::Event::message(id))
            .await?;
        tx.commit().await?;
        Ok((self.message(id).await?, notified))
    }

    /// Deletes a message: its text, annotation and mentions go, the row stays so its thread
    /// stays whole; its notifications go too.
    pub async fn delete_message(&self, id: &str) -> Result<()> {
        let mut tx = self.begin_write().await?;
        let done = sqlx::query(
            "UPDATE messages SET body = '', annotation = '[]', mentions = '[]', deleted_at = $1 WHERE id = $2 AND deleted_at IS NULL",
        )
        .bind(now())
        .bind(id)
        .execute(&mut *tx)
        .await?;
        if done.rows_affected() == 0 {
            return Err(StoreError::NotFound("message"));
        }
        sqlx::query("DELETE FROM notifications WHERE message_id = $1")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        let sb: String = sqlx::query_scalar("SELECT storyboard_id FROM messages WHERE id = $1")
            .bind(id)
            .fetch_one(&mut *tx)
            .await?;
        self.bump(&mut tx, &sb, crate::oplog::Event::message(id))
            .await?;
        tx.commit().await?;
        Ok(())
    }

    /// Resolves (or reopens) the thread a message belongs to; returns the thread's root.
    pub async fn set_thread_resolved(
        &self,
        id: &str,
        user_id: &str,
        resolved: bool,
    ) -> Result<Message> {
        let m = self.message(id).await?;
        let root = m.parent_id.unwrap_or(m.id);
        let (at, by) = if resolved {
            (Some(now()), Some(user_id.to_string()))
        } else {
            (None, None)
        };
        let mut tx = self.begin_write().await?;
        sqlx::query("UPDATE messages SET resolved_at = $1, resolved_by = $2 WHERE id = $3")
            .bind(at)
            .bind(by)
            .bind(&root)
            .execute(&mut *tx)
            .await?;
        self.bump(
            &mut tx,
            &m.storyboard_id,
            crate::oplog::Event::message(&root),
        )
        .await?;
        tx.commit().await?;
        self.message(&root).await
    }

    // --- notifications ---

    /// A person's notifications, newest first, optionally only the unread ones.
    pub async fn list_notifications(
        &self,
        user_id: &str,
        unread_only: bool,
        limit: i64,
        before: Option<&str>,
    ) -> Result<Page<Notification>> {
        let rows = sqlx::query(
            "SELECT id, project_id, message_id, reason, read_at, created_at FROM notifications \
             WHERE user_id = $1 AND ($2 = '' OR id < $2) AND ($3 = 0 OR read_at IS NULL) ORDER BY id DESC LIMIT $4",
        )
        .bind(user_id)
        .bind(before.unwrap_or(""))
        .bind(unread_only as i64)
        .bind(limit + 1)
        .fetch_all(&mut *self.conn().await?)
        .await?;
        let mut items = Vec::new();
        for row in &rows {
            let message_id: String = row.try_get("message_id")?;
            items.push(Notification {
                id: row.try_get("id")?,
                project_id: row.try_get("project_id")?,
                reason: row.try_get("reason")?,
                read_at: row.try_get("read_at")?,
                created_at: row.try_get("created_at")?,
                message: self.message(&message_id).await?,
                message_id,
            });
        }
        Ok(Page::from_rows(items, limit, |n| n.id.clone()))
    }

    /// The projects with at least one member whose mail preference is `daily`.
    pub async fn projects_with_daily_members(&self) -> Result<Vec<String>> {
        Ok(sqlx::query_scalar(
            "SELECT DISTINCT m.project_id FROM memberships m JOIN users u ON u.id = m.user_id \
             WHERE u.mail_pref = 'daily' ORDER BY m.project_id",
        )
        .fetch_all(&mut *self.conn().await?)
        .await?)
    }

    /// How many of a person's notifications are unread.
    pub async fn unread_count(&self, user_id: &str) -> Result<i64> {
        Ok(sqlx::query_scalar(
            "SELECT COUNT(*) FROM notifications WHERE user_id = $1 AND read_at IS NULL",
        )
        .bind(user_id)
        .fetch_one(&mut *self.conn().await?)
        .await?)
    }

    /// Marks some (or, with none given, all) of a person's notifications read; returns how many
    /// changed. Ids that are not the person's are ignored.
    pub async fn mark_read(&self, user_id: &str, ids: Option<&[String]>) -> Result<u64> {
        let at = now();
        match ids {
            None => Ok(sqlx::query(
                "UPDATE notifications SET read_at = $1 WHERE user_id = $2 AND read_at IS NULL",
            )
            .bind(&at)
            .bind(user_id)
            .execute(&mut *self.conn().await?)
            .await?
            .rows_affected()),
            Some(ids) => {
                let mut n = 0;
                let mut tx = self.begin_write().await?;
                for id in ids {
                    n += sqlx::query(
                        "UPDATE notifications SET read_at = $1 WHERE user_id = $2 AND id = $3 AND read_at IS NULL",
                    )
                    .bind(&at)
                    .bind(user_id)
                    .bind(id)
                    .execute(&mut *tx)
                    .await?
                    .rows_affected();
                }
                tx.commit().await?;
                Ok(n)
            }
        }
    }

    // --- mail outbox ---

    pub async fn queue_mail(&self, mail: &NewMail) -> Result<OutboxMail> {
        let id = new_id();
        sqlx::query(
            "INSERT INTO mail_outbox (id, project_id, message_id, sender_id, recipient_id, to_email, reason, subject, body_text, link, state, attempts, smtp_message_id, created_at) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, 'queued', 0, $11, $12)",
        )
        .bind(&id)
        .bind(&mail.project_id)
        .bind(&mail.message_id)
        .bind(&mail.sender_id)
        .bind(&mail.recipient_id)
        .bind(&mail.to_email)
        .bind(&mail.reason)
        .bind(&mail.subject)
        .bind(&mail.body_text)
        .bind(&mail.link)
        .bind(smtp_message_id(&id))
        .bind(now())
        .execute(&mut *self.conn().await?)
        .await?;
        self.outbox_mail(&id).await
    }

    pub async fn outbox_mail(&self, id: &str) -> Result<OutboxMail> {
        let row = sqlx::query(&format!(
            "SELECT {OUTBOX_COLUMNS} FROM mail_outbox WHERE id = $1"
        ))
        .bind(id)
        .fetch_optional(&mut *self.conn().await?)
        .await?
        .ok_or(StoreError::NotFound("mail"))?;
        outbox_from_row(&row)
    }

    /// A project's outbox, oldest first; only what `sender_id` sent or caused when given.
    pub async fn list_outbox(
        &self,
        project_id: &str,
        sender_id: Option<&str>,
        limit: i64,
        after: Option<&str>,
    ) -> Result<Page<OutboxMail>> {
        let rows = sqlx::query(&format!(
            "SELECT {OUTBOX_COLUMNS} FROM mail_outbox WHERE project_id = $1 AND id > $2 AND ($3 = '' OR sender_id = $3) ORDER BY id LIMIT $4"
        ))
        .bind(project_id)
        .bind(after.unwrap_or(""))
        .bind(sender_id.unwrap_or(""))
        .bind(limit + 1)
        .fetch_all(&mut *self.conn().await?)
        .await?;
        let items = rows
            .iter()
            .map(outbox_from_row)
            .collect::<Result<Vec<_>>>()?;
        Ok(Page::from_rows(items, limit, |m| m.id.clone()))
    }

    /// Queues one digest mail for each member of the project whose `mail_pref` is `daily` and
    /// who has unread notifications there newer than their last digest; returns the new rows.
    /// Each member's digest is read and written in one transaction that first locks their
    /// membership row, so two digest runs at once do not both mail the same notifications, and a
    /// run repeated after a crash finds nothing new.
    pub async fn queue_digests(
        &self,
        project_id: &str,
        public_url: &str,
    ) -> Result<Vec<OutboxMail>> {
        let members: Vec<(String, String)> = sqlx::query_as(
            "SELECT u.id, u.email FROM memberships m JOIN users u ON u.id = m.user_id \
             WHERE m.project_id = $1 AND u.mail_pref = 'daily' ORDER BY u.id",
        )
        .bind(project_id)
        .fetch_all(&mut *self.conn().await?)
        .await?;
        let project_name: String = sqlx::query_scalar("SELECT name FROM projects WHERE id = $1")
            .bind(project_id)
            .fetch_optional(&mut *self.conn().await?)
            .await?
            .ok_or(StoreError::NotFound("project"))?;
        let mut out = Vec::new();
        for (user_id, email) in members {
            let mut tx = self.begin_write().await?;
            sqlx::query(
                "UPDATE memberships SET role = role WHERE project_id = $1 AND user_id = $2",
            )
            .bind(project_id)
            .bind(&user_id)
            .execute(&mut *tx)
            .await?;
            let last: Option<String> = sqlx::query_scalar(
                "SELECT MAX(created_at) FROM mail_outbox WHERE project_id = $1 AND recipient_id = $2 AND reason = 'digest'",
            )
            .bind(project_id)
            .bind(&user_id)
            .fetch_one(&mut *tx)
            .await?;
            let pending: Vec<(String, String)> = sqlx::query_as(
                "SELECT message_id, reason FROM notifications WHERE project_id = $1 AND user_id = $2 \
                 AND read_at IS NULL AND created_at > $3 ORDER BY id LIMIT 200",
            )
            .bind(project_id)
            .bind(&user_id)
            .bind(last.unwrap_or_default())
            .fetch_all(&mut *tx)
            .await?;
            if pending.is_empty() {
                tx.commit().await?;
                continue;
            }
            let mut body = format!(
                "What happened on \u{201c}{project_name}\u{201d} since your last digest:\n\n"
            );
            for (message_id, reason) in &pending {
                let row = sqlx::query(&format!(
                    "SELECT {MESSAGE_COLUMNS} FROM {MESSAGE_FROM} WHERE m.id = $1"
                ))
                .bind(message_id)
                .fetch_one(&mut *tx)
                .await?;
                let m = message_from_row(&row)?;
                let who = m.author_name.clone().unwrap_or_else(|| "Someone".into());
                let what = if reason == REASON_MENTION {
                    "mentioned you"
                } else {
                    "replied in your thread"
                };
                body.push_str(&format!(
                    "* {who} {what}:\n{}\n{}\n\n",
                    m.body,
                    message_link(public_url, &m)
                ));
            }
            body.push_str("-- \nYou get this digest because your mail preference is daily.\n");
            let id = new_id();
            sqlx::query(
                "INSERT INTO mail_outbox (id, project_id, message_id, sender_id, recipient_id, to_email, reason, subject, body_text, link, state, attempts, smtp_message_id, created_at) \
                 VALUES ($1, $2, NULL, NULL, $3, $4, 'digest', $5, $6, $7, 'queued', 0, $8, $9)",
            )
            .bind(&id)
            .bind(project_id)
            .bind(&user_id)
            .bind(&email)
            .bind(format!(
                "Your ekonte digest: {} on \u{201c}{project_name}\u{201d}",
                pending.len()
            ))
            .bind(&body)
            .bind(public_url.trim_end_matches('/'))
            .bind(smtp_message_id(&id))
            .bind(now())
            .execute(&mut *tx)
            .await?;
            tx.commit().await?;
            out.push(self.outbox_mail(&id).await?);
        }
        Ok(out)
    }

    /// Counts an attempt to send a queued mail (before it is made) and returns the row; none
    /// when it is no longer queued (already sent, or given up).
    pub async fn begin_mail_attempt(&self, id: &str) -> Result<Option<OutboxMail>> {
        let done = sqlx::query(
            "UPDATE mail_outbox SET attempts = attempts + 1 WHERE id = $1 AND state = 'queued'",
        )
        .bind(id)
        .execute(&mut *self.conn().await?)
        .await?;
        if done.rows_affected() == 0 {
            self.outbox_mail(id).await?;
            return Ok(None);
        }
        Ok(Some(self.outbox_mail(id).await?))
    }

    /// Records that the SMTP server accepted a mail. Only a queued row changes, so of two
    /// workers racing on one row only one records it.
    pub async fn mark_mail_sent(&self, id: &str) -> Result<bool> {
        let done = sqlx::query(
            "UPDATE mail_outbox SET state = 'sent', sent_at = $1, last_error = NULL WHERE id = $2 AND state = 'queued'",
        )
        .bind(now())
        .bind(id)
        .execute(&mut *self.conn().await?)
        .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Records why an attempt failed; `give_up` marks the mail failed for good.
    pub async fn note_mail_error(&self, id: &str, error: &str, give_up: bool) -> Result<()> {
        sqlx::query(
            "UPDATE mail_outbox SET last_error = $1, state = CASE WHEN $2 = 1 THEN 'failed' ELSE state END WHERE id = $3 AND state = 'queued'",
        )
        .bind(error)
        .bind(give_up as i64)
        .bind(id)
        .execute(&mut *self.conn().await?)
        .await?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mentions_are_found_and_punctuation_dropped() {
        assert_eq!(
            mention_tokens("hi @Ann, see @bob@example.com. and @ann again; mail a@b.c"),
            vec!["ann", "bob@example.com"]
        );
        assert_eq!(mention_tokens("no mentions @ here"), Vec::<String>::new());
        assert_eq!(mention_tokens("@Ann-Marie."), vec!["ann-marie"]);
    }

    #[test]
    fn message_ids_are_stable() {
        assert_eq!(smtp_message_id("abc"), smtp_message_id("abc"));
        assert_ne!(smtp_message_id("abc"), smtp_message_id("abd"));
    }
}
