//! `ekonte serve` and `ekonte worker`: open the database (applying migrations), then serve (with a
//! job pool inside) or only run jobs, until SIGTERM or SIGINT.

use anyhow::Context;
use ekonte_server::{AppState, ServeSettings};
use ekonte_store::motion::LibraryCache;
use ekonte_store::Store;
use ekonte_worker::{Pool, WorkerSettings};
use std::time::Duration;

/// How long running jobs get to finish on shutdown before their leases are left to lapse.
const SHUTDOWN_GRACE: Duration = Duration::from_secs(10);

#[derive(clap::Args)]
pub struct ServeArgs {
    #[command(flatten)]
    pub server: ServeSettings,
    #[command(flatten)]
    pub jobs: WorkerSettings,
}

#[derive(clap::Args)]
pub struct WorkerArgs {
    /// Database URL (the same one the servers use).
    #[arg(
        long = "db",
        env = "EKONTE_DATABASE_URL",
        default_value = "sqlite://ekonte.db"
    )]
    pub database_url: String,
    /// SMTP server for mail (as for `serve`); without it mail jobs leave mail in the outbox.
    #[arg(long, env = "EKONTE_SMTP_URL")]
    pub smtp: Option<String>,
    #[command(flatten)]
    pub jobs: WorkerSettings,
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Runtime::new().context("cannot start the async runtime")
}

async fn open(url: &str) -> anyhow::Result<Store> {
    Store::connect(url)
        .await
        .with_context(|| format!("cannot open the database {}", ekonte_store::redact(url)))
}

pub fn serve(args: ServeArgs) -> anyhow::Result<()> {
    runtime()?.block_on(async move {
        let settings = args.server;
        let store = open(&settings.database_url).await?;
        let listener = tokio::net::TcpListener::bind(settings.bind)
            .await
            .with_context(|| format!("cannot listen on {}", settings.bind))?;
        let addr = listener.local_addr()?;
        // The built-in library is generated and stored on the first start, then loaded.
        let libraries = LibraryCache::default();
        let builtin = libraries.ensure_builtin(&store).await.context("cannot prepare the built-in motion library")?;
        tracing::info!(clips = builtin.library.clips.len(), segments = builtin.library.segments.len(), "built-in motion library ready");
        let pool = args
            .jobs
            .config()
            .map(|c| Pool::start(store.clone(), ekonte_worker::kinds::registry_with_mail(libraries.clone(), args.jobs.mail(settings.smtp.as_deref())), c));
        let digests = match (&pool, args.jobs.digest_hour.0) {
            (Some(_), Some(hour)) => Some(ekonte_worker::digest::spawn_schedule(store.clone(), settings.public_url.clone(), hour)),
            _ => None,
        };
        tracing::info!(%addr, db = %ekonte_store::redact(&settings.database_url), workers = ?args.jobs.workers, "ekonte is serving");
        // Said on stdout too, so scripts and tests that start the binary can find the port.
        println!("listening on http://{addr}");
        let mut state = AppState::new(store.clone(), settings).with_libraries(libraries);
        if let Some(p) = &pool {
            state = state.with_job_waker(p.waker());
        }
        ekonte_server::serve(listener, state, shutdown_signal()).await?;
        if let Some(d) = digests {
            d.abort();
        }
        if let Some(p) = pool {
            p.shutdown(SHUTDOWN_GRACE).await;
        }
        store.close().await;
        tracing::info!("stopped");
        Ok(())
    })
}

pub fn worker(args: WorkerArgs) -> anyhow::Result<()> {
    runtime()?.block_on(async move {
        let store = open(&args.database_url).await?;
        let mut config = args.jobs.config().context("--workers 0 leaves nothing to run")?;
        config.concurrency = config.concurrency.max(1);
        let pool = Pool::start(store.clone(), ekonte_worker::kinds::registry_with_mail(LibraryCache::default(), args.jobs.mail(args.smtp.as_deref())), config);
        tracing::info!(worker = %pool.worker_id, db = %ekonte_store::redact(&args.database_url), "worker running");
        println!("worker {} running", pool.worker_id);
        shutdown_signal().await;
        pool.shutdown(SHUTDOWN_GRACE).await;
        store.close().await;
        Ok(())
    })
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
    tracing::info!("shutting down: finishing work in flight");
}
