//! HTTP for ekonte: REST under `/api/v1`, auth, the OpenAPI document, and the web client.

pub mod auth;
pub mod error;
pub mod extract;
mod handlers;
pub mod live;
pub mod router;
pub mod settings;

use ekonte_store::jobs::{Job, NewJob};
use ekonte_store::motion::LibraryCache;
use ekonte_store::Store;
use std::sync::Arc;

pub use router::{api_doc, router};
pub use settings::ServeSettings;

/// What every handler shares.
#[derive(Clone)]
pub struct AppState {
    pub store: Store,
    pub settings: Arc<ServeSettings>,
    pub login_throttle: Arc<auth::LoginThrottle>,
    /// Wakes this process's job workers after an enqueue, so they need not wait for a poll.
    pub job_waker: Arc<tokio::sync::Notify>,
    /// Built motion libraries, shared with this process's workers.
    pub libraries: LibraryCache,
    /// This process's open live storyboards.
    pub hub: Arc<live::Hub>,
}

impl AppState {
    pub fn new(store: Store, settings: ServeSettings) -> Self {
        AppState {
            store,
            settings: Arc::new(settings),
            login_throttle: Default::default(),
            job_waker: Default::default(),
            libraries: Default::default(),
            hub: Default::default(),
        }
    }

    pub fn with_libraries(mut self, libraries: LibraryCache) -> Self {
        self.libraries = libraries;
        self
    }

    pub fn with_job_waker(mut self, waker: Arc<tokio::sync::Notify>) -> Self {
        self.job_waker = waker;
        self
    }

    /// Enqueues a job and wakes the local workers.
    pub async fn enqueue(&self, job: NewJob) -> Result<Job, ekonte_store::StoreError> {
        let job = self.store.enqueue(job).await?;
        self.job_waker.notify_one();
        Ok(job)
    }
}

/// Serves until `shutdown` completes, on an already bound listener.
pub async fn serve(
    listener: tokio::net::TcpListener,
    state: AppState,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    use axum::serve::ListenerExt;
    let app = router(state);
    // No Nagle delay: small websocket messages (acks, pushes) go out at once.
    let listener = listener.tap_io(|tcp| {
        if let Err(e) = tcp.set_nodelay(true) {
            tracing::debug!(error = %e, "could not set TCP_NODELAY");
        }
    });
    axum::serve(
        listener,
        app.into_make_service_with_connect_info::<std::net::SocketAddr>(),
    )
    .with_graceful_shutdown(shutdown)
    .await
}
