//! Accounts: register, sign in and out, change password, profile; API tokens for pipelines.

use super::{no_content, page_of};
use crate::auth::{self, Caller, Credential, CSRF_COOKIE, SESSION_COOKIE, SESSION_DAYS};
use crate::error::{ApiError, ApiResult, ErrorBody};
use crate::extract::{ApiJson, ApiQuery};
use crate::AppState;
use axum::extract::{Path, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use ekonte_store::domain::{Email, Name, Password, TokenScope};
use ekonte_store::models::{ApiToken, User};
use ekonte_store::{hash_token, now_plus, Page, PageRequest};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RegisterRequest {
    #[schema(value_type = String, example = "ann@example.com")]
    email: Email,
    #[schema(value_type = String)]
    name: Name,
    #[schema(value_type = String, min_length = 8)]
    password: Password,
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LoginRequest {
    #[schema(value_type = String)]
    email: Email,
    #[schema(value_type = String)]
    password: String,
}

#[derive(Serialize, ToSchema)]
pub struct SignedIn {
    user: User,
    /// Send this back in the `X-CSRF-Token` header on every unsafe request made with the cookie.
    csrf_token: String,
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PasswordChange {
    current_password: String,
    #[schema(value_type = String, min_length = 8)]
    new_password: Password,
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ProfileUpdate {
    #[schema(value_type = Option<String>)]
    name: Option<Name>,
    /// `each`, `daily` or `never`.
    mail_pref: Option<MailPref>,
}

#[derive(Clone, Copy, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum MailPref {
    Each,
    Daily,
    Never,
}

impl MailPref {
    fn as_str(self) -> &'static str {
        match self {
            MailPref::Each => "each",
            MailPref::Daily => "daily",
            MailPref::Never => "never",
        }
    }
}

fn is_https(state: &AppState, headers: &HeaderMap) -> bool {
    state.settings.secure_cookies()
        || headers
            .get("x-forwarded-proto")
            .and_then(|v| v.to_str().ok())
            == Some("https")
}

fn cookie_headers(
    state: &AppState,
    headers: &HeaderMap,
    token: &str,
    csrf: &str,
    max_age: i64,
) -> [(header::HeaderName, HeaderValue); 2] {
    let secure = if is_https(state, headers) {
        "; Secure"
    } else {
        ""
    };
    let session = format!(
        "{SESSION_COOKIE}={token}; HttpOnly; SameSite=Lax; Path=/; Max-Age={max_age}{secure}"
    );
    // The CSRF cookie is readable by the page's script, which echoes it in a header.
    let csrf = format!("{CSRF_COOKIE}={csrf}; SameSite=Lax; Path=/; Max-Age={max_age}{secure}");
    [
        (
            header::SET_COOKIE,
            HeaderValue::from_str(&session).unwrap_or(HeaderValue::from_static("")),
        ),
        (
            header::SET_COOKIE,
            HeaderValue::from_str(&csrf).unwrap_or(HeaderValue::from_static("")),
        ),
    ]
}

async fn start_session(
    state: &AppState,
    headers: &HeaderMap,
    user: User,
    status: StatusCode,
) -> ApiResult<Response> {
    let token = auth::new_secret("eks_");
    let csrf = auth::new_secret("");
    state
        .store
        .create_session(
            &hash_token(&token),
            &user.id,
            &csrf,
            &now_plus(SESSION_DAYS * 86_400),
        )
        .await?;
    let cookies = cookie_headers(state, headers, &token, &csrf, SESSION_DAYS * 86_400);
    let mut resp = (
        status,
        Json(SignedIn {
            user,
            csrf_token: csrf,
        }),
    )
        .into_response();
    for (k, v) in cookies {
        resp.headers_mut().append(k, v);
    }
    Ok(resp)
}

/// Create an account and sign in.
#[utoipa::path(post, path = "/auth/register", tag = "accounts", request_body = RegisterRequest,
    responses((status = 201, body = SignedIn), (status = 409, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn register(
    State(state): State<AppState>,
    headers: HeaderMap,
    ApiJson(req): ApiJson<RegisterRequest>,
) -> ApiResult<Response> {
    let hash = auth::hash_password(req.password.expose().to_string()).await?;
    let user = state
        .store
        .create_user(&req.email, &req.name, &hash)
        .await?;
    start_session(&state, &headers, user, StatusCode::CREATED).await
}

/// Sign in with e-mail and password; sets the session and CSRF cookies.
#[utoipa::path(post, path = "/auth/login", tag = "accounts", request_body = LoginRequest,
    responses((status = 200, body = SignedIn), (status = 401, body = ErrorBody), (status = 429, body = ErrorBody)))]
pub async fn login(
    State(state): State<AppState>,
    headers: HeaderMap,
    ApiJson(req): ApiJson<LoginRequest>,
) -> ApiResult<Response> {
    let key = req.email.as_str().to_string();
    if let Some(secs) = state.login_throttle.wait(&key) {
        return Err(ApiError::TooManyRequests {
            message: format!("too many failed sign-ins for this account; try again in {secs} s"),
            retry_after_secs: secs,
        });
    }
    let found = state.store.user_credentials(&req.email).await?;
    let (user, hash) = match found {
        Some((u, h)) => (Some(u), Some(h)),
        None => (None, None),
    };
    let ok = auth::verify_password(req.password, hash).await?;
    match (ok, user) {
        (true, Some(user)) => {
            state.login_throttle.succeeded(&key);
            start_session(&state, &headers, user, StatusCode::OK).await
        }
        _ => {
            state.login_throttle.failed(&key);
            Err(ApiError::WrongCredentials)
        }
    }
}

/// Sign out: ends this session.
#[utoipa::path(post, path = "/auth/logout", tag = "accounts", responses((status = 204), (status = 401, body = ErrorBody)))]
pub async fn logout(
    State(state): State<AppState>,
    headers: HeaderMap,
    caller: Caller,
) -> ApiResult<Response> {
    if let Credential::Session { token_hash } = &caller.credential {
        state.store.delete_session(token_hash).await?;
    }
    let mut resp = no_content().into_response();
    for (k, v) in cookie_headers(&state, &headers, "", "", 0) {
        resp.headers_mut().append(k, v);
    }
    Ok(resp)
}

/// Change the password; other sessions of the account end.
#[utoipa::path(post, path = "/auth/password", tag = "accounts", request_body = PasswordChange,
    responses((status = 204), (status = 403, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn change_password(
    State(state): State<AppState>,
    caller: Caller,
    ApiJson(req): ApiJson<PasswordChange>,
) -> ApiResult<StatusCode> {
    caller.require_session()?;
    let current = state.store.password_hash(&caller.user_id).await?;
    if !auth::verify_password(req.current_password, Some(current)).await? {
        return Err(ApiError::invalid(
            "current_password",
            "is not the account's current password",
        ));
    }
    let hash = auth::hash_password(req.new_password.expose().to_string()).await?;
    let keep = match &caller.credential {
        Credential::Session { token_hash } => Some(token_hash.as_str()),
        Credential::Token { .. } => None,
    };
    state
        .store
        .set_password(&caller.user_id, &hash, keep)
        .await?;
    Ok(no_content())
}

/// The signed-in user.
#[utoipa::path(get, path = "/auth/me", tag = "accounts", responses((status = 200, body = User), (status = 401, body = ErrorBody)))]
pub async fn me(State(state): State<AppState>, caller: Caller) -> ApiResult<Json<User>> {
    Ok(Json(state.store.user(&caller.user_id).await?))
}

/// Change your name or mail preference.
#[utoipa::path(patch, path = "/auth/me", tag = "accounts", request_body = ProfileUpdate, responses((status = 200, body = User), (status = 401, body = ErrorBody)))]
pub async fn update_me(
    State(state): State<AppState>,
    caller: Caller,
    ApiJson(req): ApiJson<ProfileUpdate>,
) -> ApiResult<Json<User>> {
    caller.require_session()?;
    let user = state
        .store
        .update_user(
            &caller.user_id,
            req.name.as_ref(),
            req.mail_pref.map(MailPref::as_str),
        )
        .await?;
    Ok(Json(user))
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TokenRequest {
    #[schema(value_type = String)]
    name: Name,
    scope: TokenScope,
    /// The projects the token may reach (you must be a member of each).
    projects: Vec<String>,
}

#[derive(Serialize, ToSchema)]
pub struct NewToken {
    token: ApiToken,
    /// The secret, shown only now: send it as `Authorization: Bearer <secret>`.
    secret: String,
}

/// Your API tokens.
#[utoipa::path(get, path = "/tokens", tag = "accounts", params(PageRequest), responses((status = 200, body = Page<ApiToken>), (status = 401, body = ErrorBody)))]
pub async fn list_tokens(
    State(state): State<AppState>,
    caller: Caller,
    ApiQuery(q): ApiQuery<PageRequest>,
) -> ApiResult<Json<Page<ApiToken>>> {
    caller.require_session()?;
    let (limit, after) = page_of(&q)?;
    Ok(Json(
        state
            .store
            .list_tokens(&caller.user_id, limit, after.as_deref())
            .await?,
    ))
}

/// Create an API token for a pipeline; the secret is shown once.
#[utoipa::path(post, path = "/tokens", tag = "accounts", request_body = TokenRequest, responses((status = 201, body = NewToken), (status = 422, body = ErrorBody)))]
pub async fn create_token(
    State(state): State<AppState>,
    caller: Caller,
    ApiJson(req): ApiJson<TokenRequest>,
) -> ApiResult<(StatusCode, Json<NewToken>)> {
    caller.require_session()?;
    if req.projects.is_empty() {
        return Err(ApiError::invalid(
            "projects",
            "name at least one project the token may reach",
        ));
    }
    if req.projects.len() > 100 {
        return Err(ApiError::invalid(
            "projects",
            "at most 100 projects per token",
        ));
    }
    for (i, p) in req.projects.iter().enumerate() {
        if state.store.role(p, &caller.user_id).await?.is_none() {
            return Err(ApiError::invalid(
                format!("projects[{i}]"),
                "you are not a member of this project",
            ));
        }
    }
    let secret = auth::new_secret("ekt_");
    let token = state
        .store
        .create_token(
            &caller.user_id,
            &req.name,
            &hash_token(&secret),
            req.scope,
            &req.projects,
        )
        .await?;
    Ok((StatusCode::CREATED, Json(NewToken { token, secret })))
}

/// Revoke one of your API tokens.
#[utoipa::path(delete, path = "/tokens/{token_id}", tag = "accounts", params(("token_id" = String, Path)), responses((status = 204), (status = 404, body = ErrorBody)))]
pub async fn revoke_token(
    State(state): State<AppState>,
    caller: Caller,
    Path(token_id): Path<String>,
) -> ApiResult<StatusCode> {
    caller.require_session()?;
    state.store.revoke_token(&caller.user_id, &token_id).await?;
    Ok(no_content())
}
