//! The message board of a storyboard, the notification inbox, and mail.
//!
//! **Message bodies are plain text.** They are stored exactly as written — a `<script>` tag is
//! kept as those characters — and every client must render them as text (`textContent`, never
//! `innerHTML`); mail carries them as `text/plain`. A message may be anchored to a panel, a
//! character and a frame, and carry an annotation: strokes over the panel in the sketch JSON's
//! shape, checked with the same rules as a figure's strokes. `@name` mentions (a member's name
//! without spaces, their e-mail address or its part before the `@`) notify that member; unknown ones stay plain text.
//! A reply notifies the thread's author. Only a message's author may edit or delete it.
//!
//! Mail: a mention or a reply mails the person when their `mail_pref` is `each` (`daily` and
//! `never` get the notification only); editors and owners can also mail a message to chosen
//! members. Every mail is a row in the outbox; with an SMTP server configured (`--smtp`) a
//! `mail.send` job sends it, otherwise it stays queued, visible at `/projects/{id}/outbox`.

use super::{no_content, page_of};
use crate::auth::{Caller, Need};
use crate::error::{ApiError, ApiResult, ErrorBody};
use crate::extract::{ApiJson, ApiQuery};
use crate::AppState;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::Json;
use ekonte_pose::sketch::StrokeJson;
use ekonte_store::boards::Owned;
use ekonte_store::domain::{LongText, Role};
use ekonte_store::jobs::Job;
use ekonte_store::jobs::NewJob;
use ekonte_store::messages::{
    message_link, Message, NewMail, NewMessage, Notification, Notified, OutboxMail, MAIL_ATTEMPTS,
    REASON_MENTION, REASON_REPLY, REASON_SENT,
};
use ekonte_store::{Page, PageRequest};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

/// Checks an annotation with a figure's stroke rules; an empty or unreadable drawing is fine
/// (an annotation need not be a figure), a malformed one is a 422 naming the stroke.
fn check_annotation(strokes: &[StrokeJson]) -> ApiResult<serde_json::Value> {
    super::pose::check_strokes(strokes).map_err(|e| match e {
        ApiError::Invalid { field, message } => ApiError::Invalid {
            field: format!(
                "annotation{}",
                field.strip_prefix("strokes").unwrap_or(&field)
            ),
            message,
        },
        other => other,
    })?;
    serde_json::to_value(strokes).map_err(|e| ApiError::Internal(e.into()))
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MessageRequest {
    /// Plain text (up to 10 000 characters); rendered as text, never as HTML.
    #[schema(value_type = String)]
    body: LongText,
    panel_id: Option<String>,
    character_id: Option<String>,
    frame: Option<i64>,
    /// Reply to this message (its thread).
    parent_id: Option<String>,
    /// Strokes over the panel, as in the sketch JSON.
    #[schema(value_type = Option<Vec<Object>>)]
    annotation: Option<Vec<StrokeJson>>,
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MessageEdit {
    #[schema(value_type = Option<String>)]
    body: Option<LongText>,
    #[schema(value_type = Option<Vec<Object>>)]
    annotation: Option<Vec<StrokeJson>>,
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct MessageQuery {
    /// Only messages anchored to this panel.
    panel_id: Option<String>,
    /// Only this thread (its first message and replies).
    thread_id: Option<String>,
    limit: Option<i64>,
    cursor: Option<String>,
}

/// A message after it was written, with whom it notified and the mail it queued.
#[derive(Serialize, ToSchema)]
pub struct MessageWrite {
    #[serde(flatten)]
    message: Message,
    /// The members notified (mentioned, or the thread's author for a reply).
    notified: Vec<String>,
    /// Mail queued for the notified members whose preference is `each`.
    mail: Vec<OutboxMail>,
}

async fn storyboard_project(
    state: &AppState,
    caller: &Caller,
    id: &str,
    need: Need,
) -> ApiResult<(String, Role)> {
    let project = state.store.project_of(Owned::Storyboard(id)).await?;
    let role = caller
        .access(state, &project, need)
        .await
        .map_err(|e| e.hiding_as("storyboard"))?;
    Ok((project, role))
}

async fn message_access(
    state: &AppState,
    caller: &Caller,
    id: &str,
    need: Need,
) -> ApiResult<(Message, Role)> {
    let project = state.store.message_project(id).await?;
    let role = caller
        .access(state, &project, need)
        .await
        .map_err(|e| e.hiding_as("message"))?;
    Ok((state.store.message(id).await?, role))
}

fn require_author(caller: &Caller, m: &Message) -> ApiResult<()> {
    if m.author_id.as_deref() != Some(caller.user_id.as_str()) {
        return Err(ApiError::forbidden(
            "only the message's author may change or delete it",
        ));
    }
    Ok(())
}

/// Queues one mail about a message for one member, and starts its `mail.send` job when this
/// server has an SMTP server to send through.
async fn queue_mail_for(
    state: &AppState,
    m: &Message,
    sender_id: &str,
    recipient_id: &str,
    reason: &str,
) -> ApiResult<OutboxMail> {
    let recipient = state.store.user(recipient_id).await?;
    let author = m.author_name.clone().unwrap_or_else(|| "Someone".into());
    let title = state.store.storyboard(&m.storyboard_id).await?.title;
    let subject = match reason {
        REASON_MENTION => format!("{author} mentioned you on \u{201c}{title}\u{201d}"),
        REASON_REPLY => format!("{author} replied on \u{201c}{title}\u{201d}"),
        _ => format!("{author} sent you a message on \u{201c}{title}\u{201d}"),
    };
    let link = message_link(&state.settings.public_url, m);
    let why = match reason {
        REASON_MENTION => "you were mentioned",
        REASON_REPLY => "someone replied in a thread you started",
        _ => "a member of the project sent it to you",
    };
    let body_text = format!(
        "{author} wrote on \u{201c}{title}\u{201d}:\n\n{}\n\nOpen it: {link}\n\n-- \nYou get this mail because {why}. \
         Choose how ekonte mails you (each, daily or never) in your account settings.\n",
        m.body
    );
    let mail = state
        .store
        .queue_mail(&NewMail {
            project_id: m.project_id.clone(),
            message_id: Some(m.id.clone()),
            sender_id: Some(sender_id.to_string()),
            recipient_id: Some(recipient.id.clone()),
            to_email: recipient.email.clone(),
            reason: reason.to_string(),
            subject,
            body_text,
            link,
        })
        .await?;
    if state.settings.smtp.is_some() {
        state
            .enqueue(
                NewJob::new("mail.send", serde_json::json!({"outbox_id": mail.id}))
                    .in_project(&m.project_id)
                    .by(sender_id)
                    .attempts(MAIL_ATTEMPTS),
            )
            .await?;
    }
    Ok(mail)
}

/// The board's messages, oldest first.
#[utoipa::path(get, path = "/storyboards/{storyboard_id}/messages", tag = "messages", params(("storyboard_id" = String, Path), MessageQuery),
    responses((status = 200, body = Page<Message>), (status = 404, body = ErrorBody)))]
pub async fn list_messages(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<MessageQuery>,
) -> ApiResult<Json<Page<Message>>> {
    storyboard_project(&state, &caller, &id, Need::Read).await?;
    let (limit, after) = page_of(&PageRequest {
        limit: q.limit,
        cursor: q.cursor.clone(),
    })?;
    Ok(Json(
        state
            .store
            .list_messages(
                &id,
                q.panel_id.as_deref(),
                q.thread_id.as_deref(),
                limit,
                after.as_deref(),
            )
            .await?,
    ))
}

/// Write a message (or a reply) on the board. The body is plain text.
#[utoipa::path(post, path = "/storyboards/{storyboard_id}/messages", tag = "messages", params(("storyboard_id" = String, Path)), request_body = MessageRequest,
    responses((status = 201, body = MessageWrite), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody), (status = 413, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn create_message(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiJson(req): ApiJson<MessageRequest>,
) -> ApiResult<(StatusCode, Json<MessageWrite>)> {
    let (project, _) = storyboard_project(&state, &caller, &id, Need::Write).await?;
    let annotation = check_annotation(req.annotation.as_deref().unwrap_or(&[]))?;
    if req.body.as_str().trim().is_empty() && req.annotation.as_ref().is_none_or(Vec::is_empty) {
        return Err(ApiError::invalid(
            "body",
            "must not be empty (unless the message carries an annotation)",
        ));
    }
    if let Some(f) = req.frame {
        if f < 0 {
            return Err(ApiError::invalid("frame", "must be 0 or more"));
        }
    }
    let mentions = state
        .store
        .resolve_mentions(&project, req.body.as_str())
        .await?;
    let (message, notified) = state
        .store
        .create_message(
            &id,
            &caller.user_id,
            &NewMessage {
                panel_id: req.panel_id,
                character_id: req.character_id,
                frame: req.frame,
                parent_id: req.parent_id,
                body: req.body.to_string(),
                annotation,
                mentions,
            },
        )
        .await?;
    let mut mail = Vec::new();
    for Notified { user_id, reason } in &notified {
        if state.store.user(user_id).await?.mail_pref == "each" {
            mail.push(queue_mail_for(&state, &message, &caller.user_id, user_id, reason).await?);
        }
    }
    Ok((
        StatusCode::CREATED,
        Json(MessageWrite {
            message,
            notified: notified.into_iter().map(|n| n.user_id).collect(),
            mail,
        }),
    ))
}

#[utoipa::path(get, path = "/messages/{message_id}", tag = "messages", params(("message_id" = String, Path)),
    responses((status = 200, body = Message), (status = 404, body = ErrorBody)))]
pub async fn get_message(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<Json<Message>> {
    Ok(Json(
        message_access(&state, &caller, &id, Need::Read).await?.0,
    ))
}

/// Edit your message's text or annotation (its author only); members it newly mentions are notified.
#[utoipa::path(patch, path = "/messages/{message_id}", tag = "messages", params(("message_id" = String, Path)), request_body = MessageEdit,
    responses((status = 200, body = Message), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn edit_message(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiJson(req): ApiJson<MessageEdit>,
) -> ApiResult<Json<Message>> {
    let (m, _) = message_access(&state, &caller, &id, Need::Write).await?;
    require_author(&caller, &m)?;
    let annotation = req
        .annotation
        .as_deref()
        .map(check_annotation)
        .transpose()?;
    let mentions = match &req.body {
        Some(b) => Some(
            state
                .store
                .resolve_mentions(&m.project_id, b.as_str())
                .await?,
        ),
        None => None,
    };
    let (message, notified) = state
        .store
        .edit_message(
            &id,
            req.body.as_ref().map(LongText::as_str),
            annotation.as_ref(),
            mentions.as_deref(),
        )
        .await?;
    // Newly mentioned members are told (and mailed) as for a new message.
    for Notified { user_id, reason } in &notified {
        if state.store.user(user_id).await?.mail_pref == "each" {
            queue_mail_for(&state, &message, &caller.user_id, user_id, reason).await?;
        }
    }
    Ok(Json(message))
}

/// Delete your message (its author only). The thread keeps its place, emptied.
#[utoipa::path(delete, path = "/messages/{message_id}", tag = "messages", params(("message_id" = String, Path)),
    responses((status = 204), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn delete_message(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<StatusCode> {
    let (m, _) = message_access(&state, &caller, &id, Need::Write).await?;
    require_author(&caller, &m)?;
    state.store.delete_message(&id).await?;
    Ok(no_content())
}

/// Resolve the thread this message is in; returns the thread's first message.
#[utoipa::path(post, path = "/messages/{message_id}/resolve", tag = "messages", params(("message_id" = String, Path)),
    responses((status = 200, body = Message), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn resolve_thread(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<Json<Message>> {
    message_access(&state, &caller, &id, Need::Write).await?;
    Ok(Json(
        state
            .store
            .set_thread_resolved(&id, &caller.user_id, true)
            .await?,
    ))
}

/// Reopen the thread this message is in.
#[utoipa::path(post, path = "/messages/{message_id}/reopen", tag = "messages", params(("message_id" = String, Path)),
    responses((status = 200, body = Message), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn reopen_thread(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> ApiResult<Json<Message>> {
    message_access(&state, &caller, &id, Need::Write).await?;
    Ok(Json(
        state
            .store
            .set_thread_resolved(&id, &caller.user_id, false)
            .await?,
    ))
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MailRequest {
    /// Members to mail, each by user id or e-mail address.
    to: Vec<String>,
}

#[derive(Serialize, ToSchema)]
pub struct MailQueued {
    items: Vec<OutboxMail>,
}

/// Mail a message to chosen members of the project (editors and owners). Every recipient must be
/// a member; one unknown fails the whole request with a 422 naming it.
#[utoipa::path(post, path = "/messages/{message_id}/mail", tag = "messages", params(("message_id" = String, Path)), request_body = MailRequest,
    responses((status = 202, body = MailQueued), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn mail_message(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    ApiJson(req): ApiJson<MailRequest>,
) -> ApiResult<(StatusCode, Json<MailQueued>)> {
    let (m, _) = message_access(&state, &caller, &id, Need::Write).await?;
    if m.deleted_at.is_some() {
        return Err(ApiError::Unprocessable(
            "a deleted message cannot be mailed".into(),
        ));
    }
    if req.to.is_empty() || req.to.len() > 100 {
        return Err(ApiError::invalid("to", "name between 1 and 100 members"));
    }
    let members = state
        .store
        .list_members(&m.project_id, ekonte_store::page::MAX_LIMIT, None)
        .await?;
    let mut all = members.items;
    let mut next = members.next_cursor;
    while next.is_some() {
        let after = all.last().map(|x| x.user_id.clone());
        let page = state
            .store
            .list_members(
                &m.project_id,
                ekonte_store::page::MAX_LIMIT,
                after.as_deref(),
            )
            .await?;
        next = page.next_cursor;
        all.extend(page.items);
    }
    let mut recipients: Vec<String> = Vec::new();
    for (i, who) in req.to.iter().enumerate() {
        let found = all
            .iter()
            .find(|x| x.user_id == *who || x.email.eq_ignore_ascii_case(who.trim()))
            .ok_or_else(|| {
                ApiError::invalid(
                    format!("to[{i}]"),
                    format!("{who:?} is not a member of this project"),
                )
            })?;
        if !recipients.contains(&found.user_id) {
            recipients.push(found.user_id.clone());
        }
    }
    let mut items = Vec::new();
    for r in &recipients {
        items.push(queue_mail_for(&state, &m, &caller.user_id, r, REASON_SENT).await?);
    }
    Ok((StatusCode::ACCEPTED, Json(MailQueued { items })))
}

/// The project's outbox: every mail for owners, the mail you sent or caused for everyone else.
/// Without an SMTP server configured, mail waits here as `queued`.
#[utoipa::path(get, path = "/projects/{project_id}/outbox", tag = "messages", params(("project_id" = String, Path), PageRequest),
    responses((status = 200, body = Page<OutboxMail>), (status = 404, body = ErrorBody)))]
pub async fn list_outbox(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
    ApiQuery(q): ApiQuery<PageRequest>,
) -> ApiResult<Json<Page<OutboxMail>>> {
    let role = caller.access(&state, &project_id, Need::Read).await?;
    let (limit, after) = page_of(&q)?;
    let sender = (role != Role::Owner).then_some(caller.user_id.as_str());
    Ok(Json(
        state
            .store
            .list_outbox(&project_id, sender, limit, after.as_deref())
            .await?,
    ))
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct InboxQuery {
    /// Only unread notifications.
    unread: Option<bool>,
    limit: Option<i64>,
    cursor: Option<String>,
}

/// Your notifications (mentions, replies to your threads), newest first.
#[utoipa::path(get, path = "/notifications", tag = "messages", params(InboxQuery),
    responses((status = 200, body = Page<Notification>), (status = 401, body = ErrorBody), (status = 403, body = ErrorBody)))]
pub async fn list_notifications(
    State(state): State<AppState>,
    caller: Caller,
    ApiQuery(q): ApiQuery<InboxQuery>,
) -> ApiResult<Json<Page<Notification>>> {
    caller.require_session()?;
    let (limit, before) = page_of(&PageRequest {
        limit: q.limit,
        cursor: q.cursor.clone(),
    })?;
    Ok(Json(
        state
            .store
            .list_notifications(
                &caller.user_id,
                q.unread.unwrap_or(false),
                limit,
                before.as_deref(),
            )
            .await?,
    ))
}

#[derive(Serialize, ToSchema)]
pub struct UnreadCount {
    unread: i64,
}

#[utoipa::path(get, path = "/notifications/unread-count", tag = "messages",
    responses((status = 200, body = UnreadCount), (status = 401, body = ErrorBody), (status = 403, body = ErrorBody)))]
pub async fn unread_count(
    State(state): State<AppState>,
    caller: Caller,
) -> ApiResult<Json<UnreadCount>> {
    caller.require_session()?;
    Ok(Json(UnreadCount {
        unread: state.store.unread_count(&caller.user_id).await?,
    }))
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MarkRead {
    /// The notifications to mark read; all of yours when absent.
    ids: Option<Vec<String>>,
}

#[derive(Serialize, ToSchema)]
pub struct Marked {
    marked: u64,
    unread: i64,
}

#[utoipa::path(post, path = "/notifications/read", tag = "messages", request_body = MarkRead,
    responses((status = 200, body = Marked), (status = 401, body = ErrorBody), (status = 403, body = ErrorBody)))]
pub async fn mark_read(
    State(state): State<AppState>,
    caller: Caller,
    ApiJson(req): ApiJson<MarkRead>,
) -> ApiResult<Json<Marked>> {
    caller.require_session()?;
    if req.ids.as_ref().is_some_and(|v| v.len() > 500) {
        return Err(ApiError::invalid("ids", "at most 500 at a time"));
    }
    let marked = state
        .store
        .mark_read(&caller.user_id, req.ids.as_deref())
        .await?;
    Ok(Json(Marked {
        marked,
        unread: state.store.unread_count(&caller.user_id).await?,
    }))
}

/// Mail each member whose preference is `daily` one digest of their unread notifications in this
/// project since their last digest (owners; a `mail.digest` job). Run it once a day, e.g. from
/// cron: `curl -X POST -H "authorization: Bearer $TOKEN" $EKONTE/api/v1/projects/$P/mail/digest`.
#[utoipa::path(post, path = "/projects/{project_id}/mail/digest", tag = "messages", params(("project_id" = String, Path)),
    responses((status = 202, body = Job), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub async fn mail_digest(
    State(state): State<AppState>,
    caller: Caller,
    Path(project_id): Path<String>,
) -> ApiResult<(StatusCode, Json<Job>)> {
    caller.access(&state, &project_id, Need::Own).await?;
    let job = NewJob::new(
        "mail.digest",
        serde_json::json!({"public_url": state.settings.public_url}),
    )
    .in_project(&project_id)
    .by(&caller.user_id);
    Ok((StatusCode::ACCEPTED, Json(state.enqueue(job).await?)))
}
