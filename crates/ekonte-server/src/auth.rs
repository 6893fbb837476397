//! Who is asking: a browser session (cookie, with a CSRF token on unsafe methods) or a pipeline's
//! bearer API token; and what they may touch in a project.
//!
//! Secrets are kept hashed: passwords with argon2 (off the async threads), session and API tokens
//! with SHA-256 (they are long random values, so a fast hash is enough).

use crate::error::ApiError;
use crate::AppState;
use axum::extract::FromRequestParts;
use axum::http::request::Parts;
use axum::http::{header, Method};
use ekonte_store::domain::{Role, TokenScope};
use ekonte_store::hash_token;
use rand::RngCore;
use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

pub const SESSION_COOKIE: &str = "ekonte_session";
pub const CSRF_COOKIE: &str = "ekonte_csrf";
pub const CSRF_HEADER: &str = "x-csrf-token";
pub const SESSION_DAYS: i64 = 30;

/// A fresh random secret, URL-safe, with a prefix that says what it is.
pub fn new_secret(prefix: &str) -> String {
    use base64::Engine;
    let mut bytes = [0u8; 32];
    rand::thread_rng().fill_bytes(&mut bytes);
    format!(
        "{prefix}{}",
        base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(bytes)
    )
}

pub async fn hash_password(password: String) -> Result<String, ApiError> {
    tokio::task::spawn_blocking(move || {
        hash_blocking(password.as_bytes())
            .map_err(|e| ApiError::Internal(anyhow::anyhow!("hashing failed: {e}")))
    })
    .await
    .map_err(|e| ApiError::Internal(e.into()))?
}

fn hash_blocking(password: &[u8]) -> Result<String, argon2::password_hash::Error> {
    use argon2::password_hash::{rand_core::OsRng, PasswordHasher, SaltString};
    let salt = SaltString::generate(&mut OsRng);
    argon2::Argon2::default()
        .hash_password(password, &salt)
        .map(|h| h.to_string())
}

/// An argon2 hash of a random password nobody knows, made once.
fn dummy_hash() -> &'static str {
    static DUMMY: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    DUMMY.get_or_init(|| hash_blocking(new_secret("").as_bytes()).unwrap_or_default())
}

/// Checks a password against a stored hash; `None` checks against a dummy hash so that unknown
/// accounts take as long as known ones.
pub async fn verify_password(password: String, hash: Option<String>) -> Result<bool, ApiError> {
    tokio::task::spawn_blocking(move || {
        use argon2::password_hash::{PasswordHash, PasswordVerifier};
        let known = hash.is_some();
        let stored = hash.unwrap_or_else(|| dummy_hash().to_string());
        let ok = PasswordHash::new(&stored)
            .map(|h| {
                argon2::Argon2::default()
                    .verify_password(password.as_bytes(), &h)
                    .is_ok()
            })
            .unwrap_or(false);
        ok && known
    })
    .await
    .map_err(|e| ApiError::Internal(e.into()))
}

/// How the caller proved who they are.
#[derive(Clone, Debug)]
pub enum Credential {
    Session {
        token_hash: String,
    },
    Token {
        token_id: String,
        scope: TokenScope,
        projects: Vec<String>,
    },
}

/// The signed-in caller of a request.
#[derive(Clone, Debug)]
pub struct Caller {
    pub user_id: String,
    pub credential: Credential,
}

/// What a route needs of the caller in a project.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Need {
    Read,
    Write,
    Own,
}

impl Caller {
    /// The caller's role in `project_id` if it satisfies `need`. A project the caller cannot see
    /// (not a member, or outside the token's projects) is "not found", whether or not it exists.
    pub async fn access(
        &self,
        state: &AppState,
        project_id: &str,
        need: Need,
    ) -> Result<Role, ApiError> {
        if let Credential::Token {
            projects, scope, ..
        } = &self.credential
        {
            if !projects.iter().any(|p| p == project_id) {
                return Err(ApiError::not_found("project"));
            }
            if need != Need::Read && *scope == TokenScope::Read {
                return Err(ApiError::forbidden("this API token is read-only"));
            }
        }
        let role = state
            .store
            .role(project_id, &self.user_id)
            .await?
            .ok_or_else(|| ApiError::not_found("project"))?;
        let enough = match need {
            Need::Read => true,
            Need::Write => role >= Role::Editor,
            Need::Own => role == Role::Owner,
        };
        if !enough {
            return Err(ApiError::forbidden(match need {
                Need::Own => "only the project's owners may do this",
                _ => "viewers can read this project but not change it",
            }));
        }
        Ok(role)
    }

    /// The project of a row the caller may touch as `need` asks; a row they cannot see reads
    /// exactly like a missing one ("panel not found").
    pub async fn access_to(
        &self,
        state: &AppState,
        row: ekonte_store::boards::Owned<'_>,
        need: Need,
    ) -> Result<String, ApiError> {
        let project = state.store.project_of(row).await?;
        self.access(state, &project, need)
            .await
            .map_err(|e| e.hiding_as(row.what()))?;
        Ok(project)
    }

    /// Refuses API tokens for account-level actions (tokens act in their projects only).
    pub fn require_session(&self) -> Result<(), ApiError> {
        match self.credential {
            Credential::Session { .. } => Ok(()),
            Credential::Token { .. } => Err(ApiError::forbidden(
                "API tokens cannot do this; sign in with a password",
            )),
        }
    }
}

pub fn cookie_value(parts: &Parts, name: &str) -> Option<String> {
    parts
        .headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .find_map(|s| {
            s.split(';').find_map(|kv| {
                let (k, v) = kv.trim().split_once('=')?;
                (k == name).then(|| v.to_string())
            })
        })
}

/// The caller if there is one; handlers that need no sign-in use `Option<Caller>`.
pub async fn caller_of(parts: &Parts, state: &AppState) -> Result<Option<Caller>, ApiError> {
    if let Some(auth) = parts.headers.get(header::AUTHORIZATION) {
        let auth = auth.to_str().map_err(|_| ApiError::Unauthorized)?;
        let token = auth
            .strip_prefix("Bearer ")
            .ok_or(ApiError::Unauthorized)?
            .trim();
        let grant = state
            .store
            .token_grant(&hash_token(token))
            .await?
            .ok_or(ApiError::Unauthorized)?;
        return Ok(Some(Caller {
            user_id: grant.user_id,
            credential: Credential::Token {
                token_id: grant.token_id,
                scope: grant.scope,
                projects: grant.projects,
            },
        }));
    }
    let Some(token) = cookie_value(parts, SESSION_COOKIE) else {
        return Ok(None);
    };
    let token_hash = hash_token(&token);
    let Some(session) = state.store.session(&token_hash).await? else {
        return Ok(None);
    };
    let unsafe_method = !matches!(parts.method, Method::GET | Method::HEAD | Method::OPTIONS);
    if unsafe_method {
        let sent = parts.headers.get(CSRF_HEADER).and_then(|v| v.to_str().ok());
        if sent != Some(session.csrf_token.as_str()) {
            return Err(ApiError::forbidden(
                "missing or wrong X-CSRF-Token header (send the value of the ekonte_csrf cookie)",
            ));
        }
    }
    Ok(Some(Caller {
        user_id: session.user_id,
        credential: Credential::Session { token_hash },
    }))
}

impl FromRequestParts<AppState> for Caller {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut Parts,
        state: &AppState,
    ) -> Result<Self, Self::Rejection> {
        caller_of(parts, state).await?.ok_or(ApiError::Unauthorized)
    }
}

/// Slows down repeated failed logins per account: after a few failures each further attempt
/// must wait, twice as long each time, up to five minutes.
#[derive(Default)]
pub struct LoginThrottle {
    failures: Mutex<HashMap<String, (u32, Instant)>>,
}

const FREE_ATTEMPTS: u32 = 5;
const MAX_WAIT: Duration = Duration::from_secs(300);
const FORGET_AFTER: Duration = Duration::from_secs(3600);

impl LoginThrottle {
    /// Seconds to wait before `key` may try again, if it must.
    pub fn wait(&self, key: &str) -> Option<u64> {
        let map = self.failures.lock().unwrap_or_else(|e| e.into_inner());
        let (n, last) = map.get(key)?;
        if *n < FREE_ATTEMPTS {
            return None;
        }
        let wait = Duration::from_secs(1u64 << (n - FREE_ATTEMPTS).min(9)).min(MAX_WAIT);
        let elapsed = last.elapsed();
        (elapsed < wait).then(|| (wait - elapsed).as_secs().max(1))
    }

    pub fn failed(&self, key: &str) {
        let mut map = self.failures.lock().unwrap_or_else(|e| e.into_inner());
        map.retain(|_, (_, t)| t.elapsed() < FORGET_AFTER);
        let e = map.entry(key.to_string()).or_insert((0, Instant::now()));
        e.0 += 1;
        e.1 = Instant::now();
    }

    pub fn succeeded(&self, key: &str) {
        self.failures
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(key);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn throttle_starts_after_free_attempts() {
        let t = LoginThrottle::default();
        for _ in 0..FREE_ATTEMPTS {
            assert_eq!(t.wait("a"), None);
            t.failed("a");
        }
        assert!(t.wait("a").is_some());
        assert_eq!(t.wait("b"), None);
        t.succeeded("a");
        assert_eq!(t.wait("a"), None);
    }

    #[tokio::test]
    async fn passwords_hash_and_verify() {
        let h = hash_password("correct horse".into()).await.unwrap();
        assert!(h.starts_with("$argon2id$"));
        assert!(verify_password("correct horse".into(), Some(h.clone()))
            .await
            .unwrap());
        assert!(!verify_password("wrong".into(), Some(h)).await.unwrap());
        assert!(!verify_password("anything".into(), None).await.unwrap());
    }
}
