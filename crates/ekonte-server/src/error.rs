//! The HTTP layer's one error type and its one response shape:
//! `{"error": {"code", "message", "details"}}`. Client errors say what was wrong; database and
//! internal errors are logged with their cause and shown only as "internal error".

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use ekonte_store::StoreError;
use serde::Serialize;
use serde_json::json;

#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// The body is not JSON at all, or a query string is malformed.
    #[error("{0}")]
    BadRequest(String),
    /// A field is missing, of the wrong type or out of range.
    #[error("{field}: {message}")]
    Invalid { field: String, message: String },
    /// The request is well-formed but breaks a rule of the data.
    #[error("{0}")]
    Unprocessable(String),
    #[error("sign in first (a session cookie or an `Authorization: Bearer` API token)")]
    Unauthorized,
    #[error("wrong e-mail address or password")]
    WrongCredentials,
    #[error("{0}")]
    Forbidden(String),
    #[error("{0} not found")]
    NotFound(String),
    #[error("{0}")]
    Conflict(String),
    #[error("this route is a websocket: connect with an Upgrade: websocket request")]
    UpgradeRequired,
    #[error("the request body is larger than the {0} bytes this endpoint accepts")]
    TooLarge(usize),
    #[error("{message}")]
    TooManyRequests {
        message: String,
        retry_after_secs: u64,
    },
    #[error("internal error")]
    Internal(#[source] anyhow::Error),
}

#[derive(Serialize, utoipa::ToSchema)]
pub struct ErrorBody {
    pub error: ErrorDetail,
}

#[derive(Serialize, utoipa::ToSchema)]
pub struct ErrorDetail {
    /// A stable machine-readable code such as `not_found` or `validation_failed`.
    pub code: String,
    pub message: String,
    #[schema(value_type = Object)]
    pub details: serde_json::Value,
}

impl ApiError {
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> ApiError {
        ApiError::Invalid {
            field: field.into(),
            message: message.into(),
        }
    }

    pub fn not_found(what: impl Into<String>) -> ApiError {
        ApiError::NotFound(what.into())
    }

    /// A "project not found" from an access check, reworded for the row that was asked for, so
    /// an inaccessible row reads exactly like a missing one.
    pub fn hiding_as(self, what: &str) -> ApiError {
        match self {
            ApiError::NotFound(_) => ApiError::NotFound(what.to_string()),
            other => other,
        }
    }

    pub fn forbidden(why: impl Into<String>) -> ApiError {
        ApiError::Forbidden(why.into())
    }

    fn status_and_code(&self) -> (StatusCode, &'static str) {
        match self {
            ApiError::BadRequest(_) => (StatusCode::BAD_REQUEST, "bad_request"),
            ApiError::Invalid { .. } => (StatusCode::UNPROCESSABLE_ENTITY, "validation_failed"),
            ApiError::Unprocessable(_) => (StatusCode::UNPROCESSABLE_ENTITY, "unprocessable"),
            ApiError::Unauthorized => (StatusCode::UNAUTHORIZED, "unauthorized"),
            ApiError::WrongCredentials => (StatusCode::UNAUTHORIZED, "wrong_credentials"),
            ApiError::Forbidden(_) => (StatusCode::FORBIDDEN, "forbidden"),
            ApiError::NotFound(_) => (StatusCode::NOT_FOUND, "not_found"),
            ApiError::Conflict(_) => (StatusCode::CONFLICT, "conflict"),
            ApiError::UpgradeRequired => (StatusCode::UPGRADE_REQUIRED, "upgrade_required"),
            ApiError::TooLarge(_) => (StatusCode::PAYLOAD_TOO_LARGE, "payload_too_large"),
            ApiError::TooManyRequests { .. } => {
                (StatusCode::TOO_MANY_REQUESTS, "too_many_requests")
            }
            ApiError::Internal(_) => (StatusCode::INTERNAL_SERVER_ERROR, "internal"),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let (status, code) = self.status_and_code();
        if let ApiError::Internal(cause) = &self {
            tracing::error!(error = ?cause, "request failed");
        }
        let details = match &self {
            ApiError::Invalid { field, message } => json!({ "field": field, "reason": message }),
            ApiError::TooManyRequests {
                retry_after_secs, ..
            } => {
                json!({ "retry_after_secs": retry_after_secs })
            }
            _ => json!({}),
        };
        let body = ErrorBody {
            error: ErrorDetail {
                code: code.into(),
                message: self.to_string(),
                details,
            },
        };
        let mut resp = (status, axum::Json(body)).into_response();
        if let ApiError::TooManyRequests {
            retry_after_secs, ..
        } = &self
        {
            if let Ok(v) = retry_after_secs.to_string().parse() {
                resp.headers_mut()
                    .insert(axum::http::header::RETRY_AFTER, v);
            }
        }
        resp
    }
}

impl From<StoreError> for ApiError {
    fn from(err: StoreError) -> Self {
        match err {
            StoreError::NotFound(what) => ApiError::NotFound(what.to_string()),
            StoreError::Conflict(m) => ApiError::Conflict(m),
            StoreError::Invalid(m) => ApiError::Unprocessable(m),
            StoreError::Strokes(e) => e.into(),
            other => ApiError::Internal(other.into()),
        }
    }
}

/// A sketch's error is a 422 on the request field it is about.
impl From<ekonte_pose::SketchError> for ApiError {
    fn from(err: ekonte_pose::SketchError) -> Self {
        ApiError::invalid(crate::handlers::pose::sketch_field(&err), err.to_string())
    }
}

pub type ApiResult<T> = Result<T, ApiError>;
