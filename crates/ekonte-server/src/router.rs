//! Every route on one screen. Routes are declared through utoipa-axum, so the OpenAPI document at
//! `/api/v1/openapi.json` is generated from the same declarations the router serves.

use crate::error::ApiError;
use crate::extract::UPLOAD_LIMIT;
use crate::handlers::{
    accounts, boards, generate, jobs, messages, motion, pose, progress, projects,
};
use crate::AppState;
use axum::extract::{DefaultBodyLimit, State};
use axum::http::{HeaderName, Request};
use axum::response::IntoResponse;
use axum::routing::get;
use axum::{Json, Router};
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::trace::TraceLayer;
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

#[derive(OpenApi)]
#[openapi(
    info(title = "ekonte", description = "Storyboards whose stick figures come alive: the REST API."),
    tags(
        (name = "accounts"), (name = "projects"), (name = "characters"), (name = "statuses"),
        (name = "storyboards"), (name = "panels"), (name = "figures"), (name = "timeline"), (name = "jobs"), (name = "motion"), (name = "pose"), (name = "progress"), (name = "messages")
    )
)]
struct ApiDoc;

/// The API's routes, relative to `/api/v1`, with their OpenAPI description.
fn api() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(accounts::register))
        .routes(routes!(accounts::login))
        .routes(routes!(accounts::logout))
        .routes(routes!(accounts::change_password))
        .routes(routes!(accounts::me, accounts::update_me))
        .routes(routes!(accounts::list_tokens, accounts::create_token))
        .routes(routes!(accounts::revoke_token))
        .routes(routes!(projects::list_projects, projects::create_project))
        .routes(routes!(
            projects::get_project,
            projects::update_project,
            projects::delete_project
        ))
        .routes(routes!(projects::list_members, projects::add_member))
        .routes(routes!(projects::set_role, projects::remove_member))
        .routes(routes!(
            projects::list_characters,
            projects::create_character
        ))
        .routes(routes!(
            projects::get_character,
            projects::update_character,
            projects::delete_character
        ))
        .routes(routes!(projects::list_statuses, projects::create_status))
        .routes(routes!(projects::update_status, projects::delete_status))
        .routes(routes!(boards::list_storyboards, boards::create_storyboard))
        .routes(routes!(
            boards::get_storyboard,
            boards::rename_storyboard,
            boards::delete_storyboard
        ))
        .routes(routes!(boards::list_panels, boards::create_panel))
        .routes(routes!(
            boards::get_panel,
            boards::update_panel,
            boards::delete_panel
        ))
        .routes(routes!(boards::move_panel))
        .routes(routes!(boards::set_panel_status))
        .routes(routes!(boards::status_history))
        .routes(routes!(boards::list_figures))
        .routes(routes!(
            boards::get_figure,
            boards::put_figure,
            boards::delete_figure
        ))
        .routes(routes!(boards::choose_alternative))
        .routes(routes!(boards::list_clips, boards::create_clip))
        .routes(routes!(
            boards::get_clip,
            boards::update_clip,
            boards::delete_clip
        ))
        .routes(routes!(jobs::list_jobs, jobs::create_job))
        .routes(routes!(jobs::get_job))
        .routes(routes!(jobs::cancel_job))
        .routes(routes!(motion::list_clips, motion::upload_clips))
        .routes(routes!(motion::get_clip, motion::delete_clip))
        .routes(routes!(motion::export_clip))
        .routes(routes!(motion::list_segments))
        .routes(routes!(motion::get_segment))
        .routes(routes!(motion::list_variations, motion::create_variation))
        .routes(routes!(motion::get_variation, motion::delete_variation))
        .routes(routes!(motion::sample_variation))
        .routes(routes!(pose::estimate))
        .routes(routes!(pose::read_body))
        .routes(routes!(pose::read_character_body))
        .routes(routes!(pose::estimate_figure))
        .routes(routes!(pose::flip_limb))
        .routes(routes!(generate::generate_storyboard, generate::get_motion))
        .routes(routes!(generate::generate_panel))
        .routes(routes!(generate::motion_bvh))
        .routes(routes!(generate::motion_glb))
        .routes(routes!(crate::live::live))
        .routes(routes!(progress::panel_progress))
        .routes(routes!(progress::storyboard_progress))
        .routes(routes!(messages::list_messages, messages::create_message))
        .routes(routes!(
            messages::get_message,
            messages::edit_message,
            messages::delete_message
        ))
        .routes(routes!(messages::resolve_thread))
        .routes(routes!(messages::reopen_thread))
        .routes(routes!(messages::mail_message))
        .routes(routes!(messages::list_outbox))
        .routes(routes!(messages::list_notifications))
        .routes(routes!(messages::unread_count))
        .routes(routes!(messages::mark_read))
        .routes(routes!(messages::mail_digest))
}

/// The OpenAPI document, with paths as served (under `/api/v1`).
pub fn api_doc() -> utoipa::openapi::OpenApi {
    let (_, doc) = with_doc().split_for_parts();
    doc
}

fn with_doc() -> OpenApiRouter<AppState> {
    let mut doc = ApiDoc::openapi();
    doc.info.version = env!("CARGO_PKG_VERSION").to_string();
    OpenApiRouter::with_openapi(doc).nest("/api/v1", api())
}

async fn openapi_json(
    State(doc): State<std::sync::Arc<utoipa::openapi::OpenApi>>,
) -> impl IntoResponse {
    Json(doc.as_ref().clone())
}

async fn healthz(State(state): State<AppState>) -> impl IntoResponse {
    match state.store.ping().await {
        Ok(()) => (
            axum::http::StatusCode::OK,
            Json(serde_json::json!({"status": "ok"})),
        )
            .into_response(),
        Err(e) => {
            tracing::error!(error = %e, "health check: database unreachable");
            (
                axum::http::StatusCode::SERVICE_UNAVAILABLE,
                Json(serde_json::json!({"status": "database unreachable"})),
            )
                .into_response()
        }
    }
}

/// What `/` shows when the web client has not been built: where the API is.
async fn no_client() -> impl IntoResponse {
    (
        axum::http::StatusCode::OK,
        [(axum::http::header::CONTENT_TYPE, "text/html; charset=utf-8")],
        "<!doctype html><title>ekonte</title><h1>ekonte is running</h1>\
         <p>The web client is not built in this installation (no <code>web/dist</code>). \
         The REST API is under <code>/api/v1</code>; its OpenAPI document is at \
         <a href=\"/api/v1/openapi.json\">/api/v1/openapi.json</a>, and <a href=\"/healthz\">/healthz</a> \
         says whether the database answers.</p>",
    )
}

/// After a REST write, every open storyboard of this process looks at its log at once, so the
/// change reaches its clients as a websocket operation's does rather than at the next poll.
/// (Which storyboard a route touched is the store's business; a look finding nothing new is one
/// indexed read per open storyboard.)
async fn wake_after_write(
    State(state): State<AppState>,
    req: Request<axum::body::Body>,
    next: axum::middleware::Next,
) -> axum::response::Response {
    let writes = !req.method().is_safe();
    let res = next.run(req).await;
    if writes && res.status().is_success() {
        state.hub.wake_all();
    }
    res
}

async fn api_not_found() -> ApiError {
    ApiError::not_found("route")
}

/// The whole application: API, health check, OpenAPI document and the web client.
pub fn router(state: AppState) -> Router {
    let (api_router, doc) = with_doc().split_for_parts();
    let doc = std::sync::Arc::new(doc);
    let request_id = HeaderName::from_static("x-request-id");
    let web_dir = state.settings.web_dir.clone();
    let index = web_dir.join("index.html");
    let app = Router::new()
        .merge(api_router)
        .route("/api/v1/openapi.json", get(openapi_json).with_state(doc))
        .route("/api/v1/{*rest}", axum::routing::any(api_not_found))
        .route("/healthz", get(healthz));
    // The built web client, with its index page for every other path (client-side routes);
    // without a built client, a page that says where the API is.
    let app = if index.exists() {
        app.fallback_service(
            tower_http::services::ServeDir::new(web_dir)
                .fallback(tower_http::services::ServeFile::new(index)),
        )
    } else {
        app.fallback(no_client)
    };
    app
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            wake_after_write,
        ))
        .layer(DefaultBodyLimit::max(UPLOAD_LIMIT))
        .layer(
            TraceLayer::new_for_http().make_span_with(|req: &Request<_>| {
                let id = req.headers().get("x-request-id").and_then(|v| v.to_str().ok()).unwrap_or("-");
                tracing::info_span!("request", method = %req.method(), path = %req.uri().path(), request_id = %id)
            })
            .on_response(tower_http::trace::DefaultOnResponse::new().level(tracing::Level::INFO)),
        )
        .layer(PropagateRequestIdLayer::new(request_id.clone()))
        .layer(SetRequestIdLayer::new(request_id, MakeRequestUuid))
        .with_state(state)
}
