//! Users, browser sessions and API tokens. Secrets never reach this layer in the clear: passwords
//! arrive hashed (argon2, in the server) and tokens are looked up by their SHA-256.

use crate::domain::{Email, Name, TokenScope};
use crate::error::on_unique;
use crate::models::{from_json, to_json, ApiToken, Session, User};
use crate::{new_id, now, Page, Result, Store, StoreError};
use sqlx::Row;

const USER_COLUMNS: &str = "id, email, name, mail_pref, created_at";

/// What a bearer token resolves to.
#[derive(Clone, Debug)]
pub struct TokenGrant {
    pub token_id: String,
    pub user_id: String,
    pub scope: TokenScope,
    pub projects: Vec<String>,
}

impl Store {
    pub async fn create_user(
        &self,
        email: &Email,
        name: &Name,
        password_hash: &str,
    ) -> Result<User> {
        let user = User {
            id: new_id(),
            email: email.as_str().to_string(),
            name: name.to_string(),
            mail_pref: "each".into(),
            created_at: now(),
        };
        sqlx::query(
            "INSERT INTO users (id, email, name, password_hash, mail_pref, created_at) \
             VALUES ($1, $2, $3, $4, $5, $6)",
        )
        .bind(&user.id)
        .bind(&user.email)
        .bind(&user.name)
        .bind(password_hash)
        .bind(&user.mail_pref)
        .bind(&user.created_at)
        .execute(&mut *self.conn().await?)
        .await
        .map_err(on_unique(
            "an account with this e-mail address already exists",
        ))?;
        Ok(user)
    }

    pub async fn user(&self, id: &str) -> Result<User> {
        sqlx::query_as::<_, User>(&format!("SELECT {USER_COLUMNS} FROM users WHERE id = $1"))
            .bind(id)
            .fetch_optional(&mut *self.conn().await?)
            .await?
            .ok_or(StoreError::NotFound("user"))
    }

    pub async fn user_by_email(&self, email: &Email) -> Result<Option<User>> {
        Ok(sqlx::query_as::<_, User>(&format!(
            "SELECT {USER_COLUMNS} FROM users WHERE email = $1"
        ))
        .bind(email.as_str())
        .fetch_optional(&mut *self.conn().await?)
        .await?)
    }

    /// The user and their password hash, for login.
    pub async fn user_credentials(&self, email: &Email) -> Result<Option<(User, String)>> {
        let row = sqlx::query(&format!(
            "SELECT {USER_COLUMNS}, password_hash FROM users WHERE email = $1"
        ))
        .bind(email.as_str())
        .fetch_optional(&mut *self.conn().await?)
        .await?;
        match row {
            None => Ok(None),
            Some(row) => {
                let hash: String = row.try_get("password_hash")?;
                let user = <User as sqlx::FromRow<_>>::from_row(&row)?;
                Ok(Some((user, hash)))
            }
        }
    }

    pub async fn password_hash(&self, user_id: &str) -> Result<String> {
        sqlx::query_scalar::<_, String>("SELECT password_hash FROM users WHERE id = $1")
            .bind(user_id)
            .fetch_optional(&mut *self.conn().await?)
            .await?
            .ok_or(StoreError::NotFound("user"))
    }

    /// Sets a new password hash and ends every other session of the user.
    pub async fn set_password(
        &self,
        user_id: &str,
        hash: &str,
        keep_session: Option<&str>,
    ) -> Result<()> {
        let mut tx = self.begin_write().await?;
        sqlx::query("UPDATE users SET password_hash = $1 WHERE id = $2")
            .bind(hash)
            .bind(user_id)
            .execute(&mut *tx)
            .await?;
        sqlx::query("DELETE FROM sessions WHERE user_id = $1 AND token_hash <> $2")
            .bind(user_id)
            .bind(keep_session.unwrap_or(""))
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(())
    }

    pub async fn update_user(
        &self,
        user_id: &str,
        name: Option<&Name>,
        mail_pref: Option<&str>,
    ) -> Result<User> {
        if let Some(name) = name {
            sqlx::query("UPDATE users SET name = $1 WHERE id = $2")
                .bind(name.as_str())
                .bind(user_id)
                .execute(&mut *self.conn().await?)
                .await?;
        }
        if let Some(pref) = mail_pref {
            sqlx::query("UPDATE users SET mail_pref = $1 WHERE id = $2")
                .bind(pref)
                .bind(user_id)
                .execute(&mut *self.conn().await?)
                .await?;
        }
        self.user(user_id).await
    }

    // --- sessions ---

    pub async fn create_session(
        &self,
        token_hash: &str,
        user_id: &str,
        csrf: &str,
        expires_at: &str,
    ) -> Result<()> {
        sqlx::query(
            "INSERT INTO sessions (token_hash, user_id, csrf_token, created_at, expires_at) \
             VALUES ($1, $2, $3, $4, $5)",
        )
        .bind(token_hash)
        .bind(user_id)
        .bind(csrf)
        .bind(now())
        .bind(expires_at)
        .execute(&mut *self.conn().await?)
        .await?;
        Ok(())
    }

    /// The live session with this token hash, if any.
    pub async fn session(&self, token_hash: &str) -> Result<Option<Session>> {
        let row = sqlx::query(
            "SELECT user_id, csrf_token, expires_at FROM sessions WHERE token_hash = $1 AND expires_at > $2",
        )
        .bind(token_hash)
        .bind(now())
        .fetch_optional(&mut *self.conn().await?)
        .await?;
        row.map(|r| {
            Ok(Session {
                user_id: r.try_get("user_id")?,
                csrf_token: r.try_get("csrf_token")?,
                expires_at: r.try_get("expires_at")?,
            })
        })
        .transpose()
    }

    pub async fn delete_session(&self, token_hash: &str) -> Result<()> {
        sqlx::query("DELETE FROM sessions WHERE token_hash = $1")
            .bind(token_hash)
            .execute(&mut *self.conn().await?)
            .await?;
        Ok(())
    }

    // --- API tokens ---

    pub async fn create_token(
        &self,
        user_id: &str,
        name: &Name,
        token_hash: &str,
        scope: TokenScope,
        projects: &[String],
    ) -> Result<ApiToken> {
        let token = ApiToken {
            id: new_id(),
            user_id: user_id.to_string(),
            name: name.to_string(),
            scope,
            projects: projects.to_vec(),
            created_at: now(),
            last_used_at: None,
            revoked_at: None,
        };
        sqlx::query(
            "INSERT INTO api_tokens (id, user_id, name, token_hash, scope, projects, created_at) \
             VALUES ($1, $2, $3, $4, $5, $6, $7)",
        )
        .bind(&token.id)
        .bind(user_id)
        .bind(&token.name)
        .bind(token_hash)
        .bind(scope.as_str())
        .bind(to_json(&token.projects))
        .bind(&token.created_at)
        .execute(&mut *self.conn().await?)
        .await?;
        Ok(token)
    }

    fn token_from_row(row: &sqlx::any::AnyRow) -> Result<ApiToken> {
        let scope: String = row.try_get("scope")?;
        let projects: String = row.try_get("projects")?;
        Ok(ApiToken {
            id: row.try_get("id")?,
            user_id: row.try_get("user_id")?,
            name: row.try_get("name")?,
            scope: TokenScope::parse(&scope)
                .ok_or_else(|| StoreError::Corrupt(format!("token scope {scope}")))?,
            projects: from_json(&projects)?,
            created_at: row.try_get("created_at")?,
            last_used_at: row.try_get("last_used_at")?,
            revoked_at: row.try_get("revoked_at")?,
        })
    }

    pub async fn list_tokens(
        &self,
        user_id: &str,
        limit: i64,
        after: Option<&str>,
    ) -> Result<Page<ApiToken>> {
        self.keyset_page(
            "SELECT id, user_id, name, scope, projects, created_at, last_used_at, revoked_at \
             FROM api_tokens WHERE user_id = $1 AND id > $2 ORDER BY id LIMIT $3",
            user_id,
            after,
            limit,
            Self::token_from_row,
            |t| t.id.clone(),
        )
        .await
    }

    /// Revokes one of the user's tokens; another user's token is not found.
    pub async fn revoke_token(&self, user_id: &str, token_id: &str) -> Result<()> {
        let done = sqlx::query(
            "UPDATE api_tokens SET revoked_at = $1 WHERE id = $2 AND user_id = $3 AND revoked_at IS NULL",
        )
        .bind(now())
        .bind(token_id)
        .bind(user_id)
        .execute(&mut *self.conn().await?)
        .await?;
        if done.rows_affected() == 0 {
            return Err(StoreError::NotFound("token"));
        }
        Ok(())
    }

    /// Resolves a bearer token by its hash; revoked tokens resolve to nothing.
    pub async fn token_grant(&self, token_hash: &str) -> Result<Option<TokenGrant>> {
        let row = sqlx::query(
            "SELECT id, user_id, name, scope, projects, created_at, last_used_at, revoked_at \
             FROM api_tokens WHERE token_hash = $1 AND revoked_at IS NULL",
        )
        .bind(token_hash)
        .fetch_optional(&mut *self.conn().await?)
        .await?;
        let Some(row) = row else { return Ok(None) };
        let token = Self::token_from_row(&row)?;
        // Recording use is best-effort bookkeeping; a failure here must not refuse the request.
        let _ = sqlx::query("UPDATE api_tokens SET last_used_at = $1 WHERE id = $2")
            .bind(now())
            .bind(&token.id)
            .execute(&mut *self.conn().await?)
            .await;
        Ok(Some(TokenGrant {
            token_id: token.id,
            user_id: token.user_id,
            scope: token.scope,
            projects: token.projects,
        }))
    }
}
