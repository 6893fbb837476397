//! The storage layer's errors: what the caller can act on (not found, conflict, invalid) kept apart
//! from what it cannot (the database failed), whose text is never shown to a client.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum StoreError {
    /// The row does not exist (or is not visible to the caller).
    #[error("{0} not found")]
    NotFound(&'static str),
    /// The write would break a uniqueness rule; the message says which.
    #[error("{0}")]
    Conflict(String),
    /// The write is well-formed but not allowed by the data's rules (e.g. removing the last owner).
    #[error("{0}")]
    Invalid(String),
    /// A figure's strokes are malformed (a point that is not two finite numbers inside the image,
    /// an unknown part): the sketch's own error, which names the stroke and point.
    #[error("{0}")]
    Strokes(ekonte_pose::SketchError),
    #[error("database error: {0}")]
    Database(#[from] sqlx::Error),
    #[error("migration failed: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    /// A call could not run inside its batch (see [`crate::Batch`]); outside one it would have.
    #[error("batched write: {0}")]
    Batch(&'static str),
    #[error("stored JSON is corrupt: {0}")]
    Corrupt(String),
}

impl StoreError {
    /// Whether the database aborted the transaction only to break a deadlock or a serialisation
    /// conflict (PostgreSQL 40P01, 40001): running it again can succeed.
    pub fn lost_a_race(&self) -> bool {
        match self {
            StoreError::Database(sqlx::Error::Database(db)) => {
                matches!(db.code().as_deref(), Some("40P01") | Some("40001"))
            }
            _ => false,
        }
    }
}

pub type Result<T, E = StoreError> = std::result::Result<T, E>;

/// Turns a unique-constraint violation into a conflict with a message the client can use.
pub(crate) fn on_unique(message: impl Into<String>) -> impl FnOnce(sqlx::Error) -> StoreError {
    let message = message.into();
    move |err| match &err {
        sqlx::Error::Database(db) if db.is_unique_violation() => StoreError::Conflict(message),
        _ => StoreError::Database(err),
    }
}
