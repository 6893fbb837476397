//! Cursor pagination: every list returns at most `limit` items and an opaque cursor for the next page.

use serde::{Deserialize, Serialize};

pub const DEFAULT_LIMIT: i64 = 50;
pub const MAX_LIMIT: i64 = 200;

/// `?limit=&cursor=` on every list.
#[derive(Clone, Debug, Default, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct PageRequest {
    /// Items per page, 1–200 (default 50).
    pub limit: Option<i64>,
    /// The `next_cursor` of the previous page.
    pub cursor: Option<String>,
}

impl PageRequest {
    /// The limit, checked.
    pub fn limit(&self) -> Result<i64, String> {
        match self.limit {
            None => Ok(DEFAULT_LIMIT),
            Some(n) if (1..=MAX_LIMIT).contains(&n) => Ok(n),
            Some(n) => Err(format!("limit must be between 1 and {MAX_LIMIT} (got {n})")),
        }
    }

    /// The decoded cursor (the sort key of the last item seen), checked.
    pub fn after(&self) -> Result<Option<String>, String> {
        match &self.cursor {
            None => Ok(None),
            Some(c) => decode_cursor(c)
                .map(Some)
                .ok_or_else(|| "cursor is not one this server gave out".to_string()),
        }
    }
}

/// One page of a list.
#[derive(Clone, Debug, Serialize, utoipa::ToSchema)]
pub struct Page<T> {
    pub items: Vec<T>,
    /// Pass as `cursor` to get the next page; absent on the last page.
    pub next_cursor: Option<String>,
}

impl<T> Page<T> {
    /// Builds a page from up to `limit + 1` rows fetched in order; `key` gives an item's sort key.
    pub fn from_rows(mut rows: Vec<T>, limit: i64, key: impl Fn(&T) -> String) -> Page<T> {
        let more = rows.len() as i64 > limit;
        rows.truncate(limit as usize);
        let next_cursor = if more {
            rows.last().map(|r| encode_cursor(&key(r)))
        } else {
            None
        };
        Page {
            items: rows,
            next_cursor,
        }
    }

    pub fn map<U>(self, f: impl FnMut(T) -> U) -> Page<U> {
        Page {
            items: self.items.into_iter().map(f).collect(),
            next_cursor: self.next_cursor,
        }
    }
}

fn encode_cursor(key: &str) -> String {
    hex::encode(key.as_bytes())
}

fn decode_cursor(cursor: &str) -> Option<String> {
    if cursor.len() > 512 {
        return None;
    }
    hex::decode(cursor)
        .ok()
        .and_then(|b| String::from_utf8(b).ok())
}

impl crate::Store {
    /// One page of a list kept in key order: `sql` selects the rows whose parent is `$1` and whose
    /// sort key is after `$2` (`''` for the first page), in key order, `LIMIT $3`; `from_row` reads
    /// one row and `key` gives an item's sort key for the next page's cursor.
    pub(crate) async fn keyset_page<T>(
        &self,
        sql: &str,
        parent: &str,
        after: Option<&str>,
        limit: i64,
        from_row: impl Fn(&sqlx::any::AnyRow) -> crate::Result<T>,
        key: impl Fn(&T) -> String,
    ) -> crate::Result<Page<T>> {
        self.keyset_page_filtered(sql, parent, after, &[], limit, from_row, key)
            .await
    }

    /// [`Store::keyset_page`] with optional filters: each of `filters` is bound after the cursor
    /// (`$3`, `$4`, …, `''` when not given, for the `sql` to read as "any") and the limit last.
    #[allow(clippy::too_many_arguments)]
    pub(crate) async fn keyset_page_filtered<T>(
        &self,
        sql: &str,
        parent: &str,
        after: Option<&str>,
        filters: &[Option<&str>],
        limit: i64,
        from_row: impl Fn(&sqlx::any::AnyRow) -> crate::Result<T>,
        key: impl Fn(&T) -> String,
    ) -> crate::Result<Page<T>> {
        let mut query = sqlx::query(sql).bind(parent).bind(after.unwrap_or(""));
        for f in filters {
            query = query.bind(f.unwrap_or(""));
        }
        let rows = query
            .bind(limit + 1)
            .fetch_all(&mut *self.conn().await?)
            .await?;
        let items = rows
            .iter()
            .map(from_row)
            .collect::<crate::Result<Vec<_>>>()?;
        Ok(Page::from_rows(items, limit, key))
    }
}
