//! Route handlers, one module per resource. Each checks the caller's access before touching data.

pub mod accounts;
pub mod boards;
pub mod generate;
pub mod jobs;
pub mod messages;
pub mod motion;
pub mod pose;
pub mod progress;
pub mod projects;

use crate::error::ApiError;
use ekonte_store::PageRequest;

/// The checked limit and decoded cursor of a list request.
pub(crate) fn page_of(q: &PageRequest) -> Result<(i64, Option<String>), ApiError> {
    let limit = q.limit().map_err(|m| ApiError::invalid("limit", m))?;
    let after = q.after().map_err(|m| ApiError::invalid("cursor", m))?;
    Ok((limit, after))
}

/// The JSON `204 No Content` answer.
pub(crate) fn no_content() -> axum::http::StatusCode {
    axum::http::StatusCode::NO_CONTENT
}
