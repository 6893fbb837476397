//! Projects, their members and roles, characters and the per-project status list.

use crate::domain::{Color, Fps, Name, Proportions, Role};
use crate::error::on_unique;
use crate::models::{from_json, to_json, Character, Member, Project, Status};
use crate::{new_id, now, Page, Result, Store, StoreError};
use sqlx::any::AnyRow;
use sqlx::Row;

/// The statuses every new project starts with (name, colour, flag), in order; the first is the default.
pub const DEFAULT_STATUSES: [(&str, &str, StatusFlag); 5] = [
    ("Todo", "#f5f5f5", StatusFlag::Default),
    ("WIP", "#3273dc", StatusFlag::Wip),
    ("Waiting for approval", "#ab26ff", StatusFlag::Feedback),
    ("Retake", "#ff3860", StatusFlag::Retake),
    ("Done", "#22d160", StatusFlag::Done),
];

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StatusFlag {
    Default,
    Wip,
    Feedback,
    Retake,
    Done,
}

/// The flags of a status as written by a client.
#[derive(Clone, Copy, Debug, Default, serde::Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StatusFlags {
    #[serde(default)]
    pub is_default: bool,
    #[serde(default)]
    pub is_wip: bool,
    #[serde(default)]
    pub is_feedback: bool,
    #[serde(default)]
    pub is_retake: bool,
    #[serde(default)]
    pub is_done: bool,
}

/// Changes to a status; absent fields stay as they are.
#[derive(Clone, Debug, Default)]
pub struct StatusPatch {
    pub name: Option<Name>,
    pub color: Option<Color>,
    pub flags: Option<StatusFlags>,
    pub sort_order: Option<i64>,
}

const PROJECT_COLUMNS: &str = "p.id, p.name, p.fps, m.role, p.created_at, p.updated_at";

fn project_from_row(row: &AnyRow) -> Result<Project> {
    let role: String = row.try_get("role")?;
    Ok(Project {
        id: row.try_get("id")?,
        name: row.try_get("name")?,
        fps: row.try_get("fps")?,
        role: Role::parse(&role).ok_or_else(|| StoreError::Corrupt(format!("role {role}")))?,
        created_at: row.try_get("created_at")?,
        updated_at: row.try_get("updated_at")?,
    })
}

fn member_from_row(row: &AnyRow) -> Result<Member> {
    let role: String = row.try_get("role")?;
    Ok(Member {
        user_id: row.try_get("user_id")?,
        email: row.try_get("email")?,
        name: row.try_get("name")?,
        role: Role::parse(&role).ok_or_else(|| StoreError::Corrupt(format!("role {role}")))?,
        created_at: row.try_get("created_at")?,
    })
}

fn character_from_row(row: &AnyRow) -> Result<Character> {
    let proportions: String = row.try_get("proportions")?;
    Ok(Character {
        id: row.try_get("id")?,
        project_id: row.try_get("project_id")?,
        name: row.try_get("name")?,
        color: row.try_get("color")?,
        proportions: from_json(&proportions)?,
        created_at: row.try_get("created_at")?,
        updated_at: row.try_get("updated_at")?,
    })
}

fn status_from_row(row: &AnyRow) -> Result<Status> {
    let flag = |name: &str| -> Result<bool> { Ok(row.try_get::<i64, _>(name)? != 0) };
    Ok(Status {
        id: row.try_get("id")?,
        project_id: row.try_get("project_id")?,
        name: row.try_get("name")?,
        color: row.try_get("color")?,
        is_default: flag("is_default")?,
        is_wip: flag("is_wip")?,
        is_feedback: flag("is_feedback")?,
        is_retake: flag("is_retake")?,
        is_done: flag("is_done")?,
        sort_order: row.try_get("sort_order")?,
    })
}

const CHARACTER_COLUMNS: &str = "id, project_id, name, color, proportions, created_at, updated_at";
const STATUS_COLUMNS: &str =
    "id, project_id, name, color, is_default, is_wip, is_feedback, is_retake, is_done, sort_order";

impl Store {
    /// Creates a project owned by `owner`, with the default statuses.
    pub async fn create_project(&self, owner: &str, name: &Name, fps: Fps) -> Result<Project> {
        let id = new_id();
        let at = now();
        let mut tx = self.begin_write().await?;
        sqlx::query("INSERT INTO projects (id, name, fps, created_at, updated_at) VALUES ($1, $2, $3, $4, $4)")
            .bind(&id)
            .bind(name.as_str())
            .bind(fps.get())
            .bind(&at)
            .execute(&mut *tx)
            .await?;
        sqlx::query("INSERT INTO memberships (project_id, user_id, role, created_at) VALUES ($1, $2, 'owner', $3)")
            .bind(&id)
            .bind(owner)
            .bind(&at)
            .execute(&mut *tx)
            .await?;
        for (i, (sname, color, flag)) in DEFAULT_STATUSES.iter().enumerate() {
            sqlx::query(&format!(
                "INSERT INTO statuses ({STATUS_COLUMNS}) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10)"
            ))
            .bind(new_id())
            .bind(&id)
            .bind(*sname)
            .bind(*color)
            .bind((*flag == StatusFlag::Default) as i64)
            .bind((*flag == StatusFlag::Wip) as i64)
            .bind((*flag == StatusFlag::Feedback) as i64)
            .bind((*flag == StatusFlag::Retake) as i64)
            .bind((*flag == StatusFlag::Done) as i64)
            .bind(i as i64)
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        Ok(Project {
            id,
            name: name.to_string(),
            fps: fps.get(),
            role: Role::Owner,
            created_at: at.clone(),
            updated_at: at,
        })
    }

    /// Whether a project exists (for the command line, which acts as the server's operator).
    pub async fn project_exists(&self, project_id: &str) -> Result<bool> {
        let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM projects WHERE id = $1")
            .bind(project_id)
            .fetch_one(&mut *self.conn().await?)
            .await?;
        Ok(n > 0)
    }

    /// A project's frame rate (for jobs, which act for the project rather than a member).
    pub async fn project_fps(&self, project_id: &str) -> Result<i64> {
        sqlx::query_scalar("SELECT fps FROM projects WHERE id = $1")
            .bind(project_id)
            .fetch_optional(&mut *self.conn().await?)
            .await?
            .ok_or(StoreError::NotFound("project"))
    }

    /// The user's role in a project, or none when they are not a member (or it does not exist).
    pub async fn role(&self, project_id: &str, user_id: &str) -> Result<Option<Role>> {
        let role: Option<String> = sqlx::query_scalar(
            "SELECT role FROM memberships WHERE project_id = $1 AND user_id = $2",
        )
        .bind(project_id)
        .bind(user_id)
        .fetch_optional(&mut *self.conn().await?)
        .await?;
        Ok(role.as_deref().and_then(Role::parse))
    }

    /// A project as seen by one of its members.
    pub async fn project(&self, project_id: &str, user_id: &str) -> Result<Project> {
        let row = sqlx::query(&format!(
            "SELECT {PROJECT_COLUMNS} FROM projects p JOIN memberships m ON m.project_id = p.id \
             WHERE p.id = $1 AND m.user_id = $2"
        ))
        .bind(project_id)
        .bind(user_id)
        .fetch_optional(&mut *self.conn().await?)
        .await?
        .ok_or(StoreError::NotFound("project"))?;
        project_from_row(&row)
    }

    /// The projects a user belongs to, optionally only those in `only` (an API token's projects).
    pub async fn list_projects(
        &self,
        user_id: &str,
        only: Option<&[String]>,
        limit: i64,
        after: Option<&str>,
    ) -> Result<Page<Project>> {
        let rows = sqlx::query(&format!(
            "SELECT {PROJECT_COLUMNS} FROM projects p JOIN memberships m ON m.project_id = p.id \
             WHERE m.user_id = $1 AND p.id > $2 ORDER BY p.id LIMIT $3"
        ))
        .bind(user_id)
        .bind(after.unwrap_or(""))
        // Filtering a token's projects happens after the fetch, so fetch enough to fill a page.
        .bind(if only.is_some() { 10_000 } else { limit + 1 })
        .fetch_all(&mut *self.conn().await?)
        .await?;
        let mut projects = rows
            .iter()
            .map(project_from_row)
            .collect::<Result<Vec<_>>>()?;
        if let Some(only) = only {
            projects.retain(|p| only.contains(&p.id));
        }
        Ok(Page::from_rows(projects, limit, |p| p.id.clone()))
    }

    pub async fn update_project(
        &self,
        project_id: &str,
        name: Option<&Name>,
        fps: Option<Fps>,
    ) -> Result<()> {
        let at = now();
        if let Some(name) = name {
            sqlx::query("UPDATE projects SET name = $1, updated_at = $2 WHERE id = $3")
                .bind(name.as_str())
                .bind(&at)
                .bind(project_id)
                .execute(&mut *self.conn().await?)
                .await?;
        }
        if let Some(fps) = fps {
            sqlx::query("UPDATE projects SET fps = $1, updated_at = $2 WHERE id = $3")
                .bind(fps.get())
                .bind(&at)
                .bind(project_id)
                .execute(&mut *self.conn().await?)
                .await?;
        }
        Ok(())
    }

    pub async fn delete_project(&self, project_id: &str) -> Result<()> {
        let mut tx = self.begin_write().await?;
        sqlx::query("DELETE FROM projects WHERE id = $1")
            .bind(project_id)
            .execute(&mut *tx)
            .await?;
        self.announce_members(&mut tx, project_id).await?;
        tx.commit().await?;
        Ok(())
    }

    // --- members ---

    pub async fn list_members(
        &self,
        project_id: &str,
        limit: i64,
        after: Option<&str>,
    ) -> Result<Page<Member>> {
        self.keyset_page(
            "SELECT m.user_id, u.email, u.name, m.role, m.created_at FROM memberships m \
             JOIN users u ON u.id = m.user_id WHERE m.project_id = $1 AND m.user_id > $2 \
             ORDER BY m.user_id LIMIT $3",
            project_id,
            after,
            limit,
            member_from_row,
            |m| m.user_id.clone(),
        )
        .await
    }

    pub async fn member(&self, project_id: &str, user_id: &str) -> Result<Member> {
        let row = sqlx::query(
            "SELECT m.user_id, u.email, u.name, m.role, m.created_at FROM memberships m \
             JOIN users u ON u.id = m.user_id WHERE m.project_id = $1 AND m.user_id = $2",
        )
        .bind(project_id)
        .bind(user_id)
        .fetch_optional(&mut *self.conn().await?)
        .await?
        .ok_or(StoreError::NotFound("member"))?;
        member_from_row(&row)
    }

    pub async fn add_member(&self, project_id: &str, user_id: &str, role: Role) -> Result<Member> {
        sqlx::query("INSERT INTO memberships (project_id, user_id, role, created_at) VALUES ($1, $2, $3, $4)")
            .bind(project_id)
            .bind(user_id)
            .bind(role.as_str())
            .bind(now())
            .execute(&mut *self.conn().await?)
            .await
            .map_err(on_unique("that person is already a member of this project"))?;
        self.member(project_id, user_id).await
    }

    /// Changes a member's role; a project always keeps at least one owner.
    pub async fn set_role(&self, project_id: &str, user_id: &str, role: Role) -> Result<Member> {
        let mut tx = self.begin_write().await?;
        let current: Option<String> = sqlx::query_scalar(
            "SELECT role FROM memberships WHERE project_id = $1 AND user_id = $2",
        )
        .bind(project_id)
        .bind(user_id)
        .fetch_optional(&mut *tx)
        .await?;
        let current = current.ok_or(StoreError::NotFound("member"))?;
        if current == "owner" && role != Role::Owner {
            Self::ensure_another_owner(&mut tx, project_id, user_id).await?;
        }
        sqlx::query("UPDATE memberships SET role = $1 WHERE project_id = $2 AND user_id = $3")
            .bind(role.as_str())
            .bind(project_id)
            .bind(user_id)
            .execute(&mut *tx)
            .await?;
        self.announce_members(&mut tx, project_id).await?;
        tx.commit().await?;
        self.member(project_id, user_id).await
    }

    /// Removes a member (or lets one leave); the last owner cannot go.
    pub async fn remove_member(&self, project_id: &str, user_id: &str) -> Result<()> {
        let mut tx = self.begin_write().await?;
        let current: Option<String> = sqlx::query_scalar(
            "SELECT role FROM memberships WHERE project_id = $1 AND user_id = $2",
        )
        .bind(project_id)
        .bind(user_id)
        .fetch_optional(&mut *tx)
        .await?;
        let current = current.ok_or(StoreError::NotFound("member"))?;
        if current == "owner" {
            Self::ensure_another_owner(&mut tx, project_id, user_id).await?;
        }
        sqlx::query("DELETE FROM memberships WHERE project_id = $1 AND user_id = $2")
            .bind(project_id)
            .bind(user_id)
            .execute(&mut *tx)
            .await?;
        self.announce_members(&mut tx, project_id).await?;
        tx.commit().await?;
        Ok(())
    }

    async fn ensure_another_owner(
        tx: &mut crate::WriteTx,
        project_id: &str,
        user_id: &str,
    ) -> Result<()> {
        let others: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM memberships WHERE project_id = $1 AND role = 'owner' AND user_id <> $2",
        )
        .bind(project_id)
        .bind(user_id)
        .fetch_one(&mut **tx)
        .await?;
        if others == 0 {
            return Err(StoreError::Invalid(
                "a project must keep at least one owner: make someone else owner first".into(),
            ));
        }
        Ok(())
    }

    // --- characters ---

    pub async fn create_character(
        &self,
        project_id: &str,
        name: &Name,
        color: &Color,
        proportions: &Proportions,
    ) -> Result<Character> {
        let id = new_id();
        let at = now();
        let mut tx = self.begin_write().await?;
        sqlx::query(&format!(
            "INSERT INTO characters ({CHARACTER_COLUMNS}) VALUES ($1, $2, $3, $4, $5, $6, $6)"
        ))
        .bind(&id)
        .bind(project_id)
        .bind(name.as_str())
        .bind(color.as_str())
        .bind(to_json(proportions))
        .bind(&at)
        .execute(&mut *tx)
        .await?;
        self.bump_project(&mut tx, project_id, crate::oplog::Event::character(&id))
            .await?;
        tx.commit().await?;
        self.character(&id).await
    }

    pub async fn character(&self, id: &str) -> Result<Character> {
        let row = sqlx::query(&format!(
            "SELECT {CHARACTER_COLUMNS} FROM characters WHERE id = $1"
        ))
        .bind(id)
        .fetch_optional(&mut *self.conn().await?)
        .await?
        .ok_or(StoreError::NotFound("character"))?;
        character_from_row(&row)
    }

    pub async fn list_characters(
        &self,
        project_id: &str,
        limit: i64,
        after: Option<&str>,
    ) -> Result<Page<Character>> {
        self.keyset_page(
            &format!(
            "SELECT {CHARACTER_COLUMNS} FROM characters WHERE project_id = $1 AND id > $2 ORDER BY id LIMIT $3"
        ),
            project_id,
            after,
            limit,
            character_from_row,
            |c| c.id.clone(),
        )
        .await
    }

    pub async fn update_character(
        &self,
        id: &str,
        name: Option<&Name>,
        color: Option<&Color>,
        proportions: Option<&Proportions>,
    ) -> Result<Character> {
        let mut tx = self.begin_write().await?;
        // Only the given properties change, in one statement (per-property last writer wins),
        // which also returns the row.
        let row = sqlx::query(&format!(
            "UPDATE characters SET name = COALESCE($1, name), color = COALESCE($2, color), \
             proportions = COALESCE($3, proportions), updated_at = $4 WHERE id = $5 \
             RETURNING {CHARACTER_COLUMNS}"
        ))
        .bind(name.map(|n| n.to_string()))
        .bind(color.map(|c| c.as_str().to_string()))
        .bind(proportions.map(to_json))
        .bind(now())
        .bind(id)
        .fetch_optional(&mut *tx)
        .await?
        .ok_or(StoreError::NotFound("character"))?;
        let c = character_from_row(&row)?;
        self.bump_project(&mut tx, &c.project_id, crate::oplog::Event::character(id))
            .await?;
        tx.commit().await?;
        Ok(c)
    }

    /// Deletes a character (with its figures and clips); deleting one already gone is no error.
    pub async fn delete_character(&self, id: &str) -> Result<()> {
        let mut tx = self.begin_write().await?;
        let project: Option<String> =
            sqlx::query_scalar("DELETE FROM characters WHERE id = $1 RETURNING project_id")
                .bind(id)
                .fetch_optional(&mut *tx)
                .await?;
        if let Some(project) = project {
            self.bump_project(
                &mut tx,
                &project,
                crate::oplog::Event::character(id).deleted(),
            )
            .await?;
        }
        tx.commit().await?;
        Ok(())
    }

    /// Every character of a project, by id (all at once: a project has tens, not thousands).
    pub async fn all_characters(&self, project_id: &str) -> Result<Vec<Character>> {
        let rows = sqlx::query(&format!(
            "SELECT {CHARACTER_COLUMNS} FROM characters WHERE project_id = $1 ORDER BY id"
        ))
        .bind(project_id)
        .fetch_all(&mut *self.conn().await?)
        .await?;
        rows.iter().map(character_from_row).collect()
    }

    // --- statuses ---

    pub async fn list_statuses(&self, project_id: &str) -> Result<Vec<Status>> {
        let rows = sqlx::query(&format!(
            "SELECT {STATUS_COLUMNS} FROM statuses WHERE project_id = $1 ORDER BY sort_order, id"
        ))
        .bind(project_id)
        .fetch_all(&mut *self.conn().await?)
        .await?;
        rows.iter().map(status_from_row).collect()
    }

    pub async fn status(&self, id: &str) -> Result<Status> {
        let row = sqlx::query(&format!(
            "SELECT {STATUS_COLUMNS} FROM statuses WHERE id = $1"
        ))
        .bind(id)
        .fetch_optional(&mut *self.conn().await?)
        .await?
        .ok_or(StoreError::NotFound("status"))?;
        status_from_row(&row)
    }

    pub async fn create_status(
        &self,
        project_id: &str,
        name: &Name,
        color: &Color,
        flags: StatusFlags,
        sort_order: Option<i64>,
    ) -> Result<Status> {
        let id = new_id();
        let mut tx = self.begin_write().await?;
        let order =
            match sort_order {
                Some(o) => o,
                None => sqlx::query_scalar::<_, i64>(
                    "SELECT COALESCE(MAX(sort_order), -1) + 1 FROM statuses WHERE project_id = $1",
                )
                .bind(project_id)
                .fetch_one(&mut *tx)
                .await?,
            };
        if flags.is_default {
            sqlx::query("UPDATE statuses SET is_default = 0 WHERE project_id = $1")
                .bind(project_id)
                .execute(&mut *tx)
                .await?;
        }
        sqlx::query(&format!("INSERT INTO statuses ({STATUS_COLUMNS}) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10)"))
            .bind(&id)
            .bind(project_id)
            .bind(name.as_str())
            .bind(color.as_str())
            .bind(flags.is_default as i64)
            .bind(flags.is_wip as i64)
            .bind(flags.is_feedback as i64)
            .bind(flags.is_retake as i64)
            .bind(flags.is_done as i64)
            .bind(order)
            .execute(&mut *tx)
            .await
            .map_err(on_unique("this project already has a status with that name"))?;
        tx.commit().await?;
        self.status(&id).await
    }

    pub async fn update_status(&self, id: &str, patch: StatusPatch) -> Result<Status> {
        let mut s = self.status(id).await?;
        let mut tx = self.begin_write().await?;
        if let Some(n) = patch.name {
            s.name = n.to_string();
        }
        if let Some(c) = patch.color {
            s.color = c.as_str().to_string();
        }
        if let Some(f) = patch.flags {
            if f.is_default && !s.is_default {
                sqlx::query("UPDATE statuses SET is_default = 0 WHERE project_id = $1")
                    .bind(&s.project_id)
                    .execute(&mut *tx)
                    .await?;
            }
            s.is_default = f.is_default;
            s.is_wip = f.is_wip;
            s.is_feedback = f.is_feedback;
            s.is_retake = f.is_retake;
            s.is_done = f.is_done;
        }
        if let Some(o) = patch.sort_order {
            s.sort_order = o;
        }
        sqlx::query(
            "UPDATE statuses SET name = $1, color = $2, is_default = $3, is_wip = $4, is_feedback = $5, \
             is_retake = $6, is_done = $7, sort_order = $8 WHERE id = $9",
        )
        .bind(&s.name)
        .bind(&s.color)
        .bind(s.is_default as i64)
        .bind(s.is_wip as i64)
        .bind(s.is_feedback as i64)
        .bind(s.is_retake as i64)
        .bind(s.is_done as i64)
        .bind(s.sort_order)
        .bind(id)
        .execute(&mut *tx)
        .await
        .map_err(on_unique("this project already has a status with that name"))?;
        tx.commit().await?;
        self.status(id).await
    }

    /// Deletes a status; panels in it move to the project's default status.
    pub async fn delete_status(&self, id: &str) -> Result<()> {
        let s = self.status(id).await?;
        let count: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM statuses WHERE project_id = $1")
            .bind(&s.project_id)
            .fetch_one(&mut *self.conn().await?)
            .await?;
        if count <= 1 {
            return Err(StoreError::Invalid(
                "a project must keep at least one status".into(),
            ));
        }
        let mut tx = self.begin_write().await?;
        sqlx::query("DELETE FROM statuses WHERE id = $1")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        let fallback: Option<String> = sqlx::query_scalar(
            "SELECT id FROM statuses WHERE project_id = $1 ORDER BY is_default DESC, sort_order LIMIT 1",
        )
        .bind(&s.project_id)
        .fetch_optional(&mut *tx)
        .await?;
        sqlx::query("UPDATE panels SET status_id = $1 WHERE project_id = $2 AND status_id IS NULL")
            .bind(fallback)
            .bind(&s.project_id)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(())
    }

    /// The project's default status (where new panels start).
    pub async fn default_status(&self, project_id: &str) -> Result<Option<String>> {
        Ok(sqlx::query_scalar(
            "SELECT id FROM statuses WHERE project_id = $1 ORDER BY is_default DESC, sort_order LIMIT 1",
        )
        .bind(project_id)
        .fetch_optional(&mut *self.conn().await?)
        .await?)
    }
}
