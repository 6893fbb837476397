//! The motion library a database holds, for the commands that read with one (`--db URL`): the
//! site-wide library (the built-in one, generated and stored on a database's first use as
//! `ekonte serve` does, plus the clips imported site-wide), or a project's (`--project ID`).

use anyhow::Context;
use clap::Args;
use ekonte_store::motion::{store_builtin, LibraryCache, MotionKit, BUILTIN};
use ekonte_store::Store;
use std::sync::Arc;

/// Where a command's motion library comes from when it is a database's.
#[derive(Args, Clone, Debug, Default)]
pub struct DbLibrary {
    /// Read with the motion library of this database (`sqlite://…` or `postgres://…`) instead of
    /// `--library`: the site-wide one, or the project's with `--project`.
    #[arg(long = "db", conflicts_with = "library")]
    pub database_url: Option<String>,
    /// With `--db`: the project whose library to read with (the site-wide library when it has no
    /// clips of its own, as a project's figures are read).
    #[arg(long, requires = "database_url")]
    pub project: Option<String>,
}

impl DbLibrary {
    /// The database's library, built as the server builds it; none without `--db`.
    pub fn kit(&self) -> anyhow::Result<Option<Arc<MotionKit>>> {
        let Some(url) = &self.database_url else {
            return Ok(None);
        };
        let runtime = tokio::runtime::Runtime::new().context("cannot start the async runtime")?;
        runtime.block_on(async {
            let store = Store::connect(url).await.with_context(|| {
                format!("cannot open the database {}", ekonte_store::redact(url))
            })?;
            let key = match &self.project {
                Some(project) if !store.project_exists(project).await? => {
                    anyhow::bail!("--project {project}: no such project in the database")
                }
                Some(project) => store.library_key(project).await?,
                None => BUILTIN.to_string(),
            };
            // Only the library read with is built: a project's own holds the built-in clips too.
            store_builtin(&store).await?;
            Ok(Some(LibraryCache::default().get(&store, &key).await?))
        })
    }
}
