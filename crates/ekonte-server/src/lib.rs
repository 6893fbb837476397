//! HTTP for ekonte: REST under `/api/v1`, auth, the OpenAPI document, and the web client.

pub mod auth;
pub mod error;
pub mod extract;
mod handlers;
pub mod router;
pub mod settings;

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
}

impl AppState {
    pub fn new(store: Store, settings: ServeSettings) -> Self {
        AppState {
            store,
            settings: Arc::new(settings),
            login_throttle: Default::default(),
        }
    }
}

/// Serves until `shutdown` completes, on an already bound listener.
pub async fn serve(
    listener: tokio::net::TcpListener,
    state: AppState,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let app = router(state);
    axum::serve(
        listener,
        app.into_make_service_with_connect_info::<std::net::SocketAddr>(),
    )
    .with_graceful_shutdown(shutdown)
    .await
}
