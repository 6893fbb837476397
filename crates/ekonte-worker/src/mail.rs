//! Sending one outbox mail over SMTP with lettre.
//!
//! The server is named by a URL, as lettre reads it: `smtp://host:port` (plain, as a local mail
//! catcher speaks), `smtp://host:587?tls=required` (STARTTLS; `tls=opportunistic` upgrades when
//! offered), `smtps://host:465` (TLS from the start), with a login as `smtp://user:pass@host`.
//! A mail is `multipart/mixed`: the text, and the panel as `panel.png` when there is one. Its
//! Message-ID is the outbox row's, so a resend of the same row is recognisable as one.

use ekonte_store::messages::OutboxMail;
use lettre::message::header::ContentType;
use lettre::message::{Attachment, MultiPart, SinglePart};
use lettre::{AsyncSmtpTransport, AsyncTransport, Message, Tokio1Executor};
use std::time::Duration;

/// Where and as whom to send.
#[derive(Clone, Debug)]
pub struct MailConfig {
    /// `smtp://…` or `smtps://…` (see the module comment).
    pub smtp_url: String,
    /// The From address, e.g. `ekonte <ekonte@example.com>`.
    pub from: String,
    /// How long to wait for the SMTP server before trying again later.
    pub timeout: Duration,
}

/// Why a mail was not sent.
#[derive(Debug, thiserror::Error)]
pub enum SendError {
    /// The server is unreachable or said "try later" (4xx): worth retrying.
    #[error("{0}")]
    Transient(String),
    /// The server refused it for good (5xx), or the mail cannot be built: retrying will not help.
    #[error("{0}")]
    Permanent(String),
}

/// Builds the mail of an outbox row, with the panel picture if given.
pub fn build(
    config: &MailConfig,
    mail: &OutboxMail,
    png: Option<Vec<u8>>,
) -> Result<Message, SendError> {
    let from = config
        .from
        .parse()
        .map_err(|e| SendError::Permanent(format!("the From address {:?}: {e}", config.from)))?;
    let to = mail
        .to_email
        .parse()
        .map_err(|e| SendError::Permanent(format!("the address {:?}: {e}", mail.to_email)))?;
    let text = SinglePart::builder()
        .header(ContentType::TEXT_PLAIN)
        .body(mail.body_text.clone());
    let body = match png {
        Some(bytes) => {
            let png_type = ContentType::parse("image/png")
                .map_err(|e| SendError::Permanent(format!("content type: {e}")))?;
            MultiPart::mixed()
                .singlepart(text)
                .singlepart(Attachment::new("panel.png".to_string()).body(bytes, png_type))
        }
        None => MultiPart::mixed().singlepart(text),
    };
    Message::builder()
        .from(from)
        .to(to)
        .subject(mail.subject.clone())
        .message_id(Some(mail.smtp_message_id.clone()))
        .multipart(body)
        .map_err(|e| SendError::Permanent(format!("cannot build the mail: {e}")))
}

/// Sends one mail; returns when the SMTP server has accepted it.
pub async fn send(config: &MailConfig, message: Message) -> Result<(), SendError> {
    let transport = AsyncSmtpTransport::<Tokio1Executor>::from_url(&config.smtp_url)
        .map_err(|e| {
            SendError::Permanent(format!(
                "the SMTP URL {}: {e}",
                ekonte_store::redact(&config.smtp_url)
            ))
        })?
        .timeout(Some(config.timeout))
        .build();
    match transport.send(message).await {
        Ok(_) => Ok(()),
        Err(e) if e.is_permanent() => Err(SendError::Permanent(format!(
            "the SMTP server refused the mail: {e}"
        ))),
        Err(e) => Err(SendError::Transient(format!(
            "the SMTP server could not take the mail now: {e}"
        ))),
    }
}
