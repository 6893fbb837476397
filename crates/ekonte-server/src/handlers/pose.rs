//! Pose estimation over REST: a sketch in, a 3D pose with ranked alternatives out (for pipelines),
//! and the estimation of a stored figure as a `pose.estimate` job; flipping one limb of a
//! figure's pose toward or away from the camera.

use crate::auth::{Caller, Need};
use crate::error::{ApiError, ApiResult, ErrorBody};
use crate::extract::{ApiJson, ApiQuery};
use crate::AppState;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::Json;
use ekonte_motion::Part;
use ekonte_pose::sketch::StrokeJson;
use ekonte_pose::{Sketch, SketchError, SketchJson};
use ekonte_store::boards::Owned;
use ekonte_store::jobs::{Job, NewJob};
use ekonte_store::models::Figure;
use ekonte_store::motion::BUILTIN;
use serde::Deserialize;
use utoipa::{IntoParams, ToSchema};

/// The request field a sketch error is about.
pub(crate) fn sketch_field(err: &SketchError) -> String {
    match err {
        SketchError::Json { .. } => "body".into(),
        SketchError::ImageSize { .. } => "width".into(),
        SketchError::FieldOfView(_) => "camera.fov_y_deg".into(),
        SketchError::Orientation(_) => "camera.orientation".into(),
        SketchError::EmptyStroke { stroke } => format!("strokes[{stroke}].points"),
        SketchError::ShortPoint { stroke, point }
        | SketchError::NonFinite { stroke, point }
        | SketchError::OutOfImage { stroke, point, .. } => {
            format!("strokes[{stroke}].points[{point}]")
        }
        SketchError::UnknownPart { stroke, .. } => format!("strokes[{stroke}].part"),
        _ => "strokes".into(),
    }
}

/// Checks a figure's strokes with the estimator's own rules ([`ekonte_store::boards::readability`]):
/// a 422 naming the stroke and point when one is malformed, else whether estimation is worth
/// starting.
pub fn check_strokes(strokes: &[StrokeJson]) -> ApiResult<bool> {
    Ok(ekonte_store::boards::readability(strokes.to_vec())?)
}

/// Starts the estimation of a figure from its current strokes.
pub async fn enqueue_estimate(
    state: &AppState,
    caller: &Caller,
    figure: &Figure,
) -> ApiResult<Job> {
    enqueue_reading(
        state,
        caller,
        figure,
        ekonte_store::boards::pose_estimate_job,
    )
    .await
}

/// Queues the `pose.estimate` job `job` makes of a figure on its panel.
async fn enqueue_reading(
    state: &AppState,
    caller: &Caller,
    figure: &Figure,
    job: fn(&Figure, &ekonte_store::models::Panel) -> ekonte_store::jobs::NewJob,
) -> ApiResult<Job> {
    let panel = state.store.panel(&figure.panel_id).await?;
    Ok(state
        .enqueue(job(figure, &panel).by(&caller.user_id))
        .await?)
}

/// After a panel's camera changed, its figures' poses were read through the old one: estimate
/// every readable figure on the panel again. A figure is read through the camera's field of view
/// and which way is up in its view (`Sketch::levelled`); nothing happens when both are the same
/// (the camera only moved, or turned about the world's vertical).
pub async fn reestimate_after_camera_change(
    state: &AppState,
    caller: &Caller,
    panel_id: &str,
    before: &ekonte_store::domain::Camera,
    now: &ekonte_store::domain::Camera,
) -> ApiResult<()> {
    if reads_alike(before, now) {
        return Ok(());
    }
    estimate_readable(state, caller, state.store.list_figures(panel_id).await?).await
}

/// Starts the estimation of each of `figures` that can be read, again, after its camera, build or
/// height changed: a reading someone picked stays picked
/// ([`ekonte_store::boards::pose_reestimate_job`]).
async fn estimate_readable(
    state: &AppState,
    caller: &Caller,
    figures: Vec<Figure>,
) -> ApiResult<()> {
    for figure in figures.iter().filter(|f| f.readable()) {
        enqueue_reading(
            state,
            caller,
            figure,
            ekonte_store::boards::pose_reestimate_job,
        )
        .await?;
    }
    Ok(())
}

/// After a character's proportions changed, its figures' poses were read on its old build
/// ([`ekonte_store::domain::Proportions::body_factors`]) or at its old height: estimate every
/// readable figure of it again, on every panel. Nothing happens when both are the same.
pub async fn reestimate_after_body_change(
    state: &AppState,
    caller: &Caller,
    character_id: &str,
    before: &ekonte_store::domain::Proportions,
    now: &ekonte_store::domain::Proportions,
) -> ApiResult<()> {
    if before.body_factors() == now.body_factors() && before.height_m == now.height_m {
        return Ok(());
    }
    let figures = state.store.list_character_figures(character_id).await?;
    estimate_readable(state, caller, figures).await
}

/// Read a character's build from its drawings on every panel of its project (at most the 32 most
/// recently changed): a `character.body` job, which stores the body found on the character
/// (`proportions.body`) and then estimates each of its figures again on it. A 422 when none of
/// its drawings can be read yet.
#[utoipa::path(post, path = "/characters/{character_id}/read-body", tag = "characters", params(("character_id" = String, Path)),
    responses((status = 202, body = Job), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn read_character_body(
    State(state): State<AppState>,
    caller: Caller,
    Path(character_id): Path<String>,
) -> ApiResult<(StatusCode, Json<Job>)> {
    caller
        .access_to(&state, Owned::Character(&character_id), Need::Write)
        .await?;
    let character = state.store.character(&character_id).await?;
    let readable = state
        .store
        .list_character_figures(&character_id)
        .await?
        .iter()
        .any(|f| f.readable());
    if !readable {
        return Err(ApiError::Invalid {
            field: "character_id".into(),
            message: format!(
                "no drawing of {} can be read yet: draw the character on a panel first",
                character.name
            ),
        });
    }
    let job = NewJob::new(
        "character.body",
        serde_json::json!({"character_id": character_id}),
    )
    .in_project(&character.project_id)
    .by(&caller.user_id);
    Ok((StatusCode::ACCEPTED, Json(state.enqueue(job).await?)))
}

/// Whether two cameras read a drawing alike: the same field of view, and the world's up the same
/// way in their views.
fn reads_alike(a: &ekonte_store::domain::Camera, b: &ekonte_store::domain::Camera) -> bool {
    let up = |c: &ekonte_store::domain::Camera| ekonte_pose::sketch::camera_up(c.orientation);
    (a.fov_y_deg - b.fov_y_deg).abs() < 1e-9 && (up(a) - up(b)).norm() < 1e-9
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct EstimateQuery {
    /// Use this project's motion library as the prior (default: the built-in library).
    project_id: Option<String>,
    /// Read the figure's body (its bones' lengths, its shoulders' and hips' widths) from the
    /// drawing as well as its pose, instead of reading it on the library's typical body: far
    /// closer for a figure drawn with other proportions, about 30 times slower (default: false).
    read_body: Option<bool>,
    /// Read the figure on this body: eight comma-separated factors on the typical body's
    /// measures, in the order `POST /pose/body` gives them (a character's body read from all its
    /// drawings; each within 0.5–2).
    body: Option<String>,
    /// The figure's height in metres (0.3–3), as a character's `height_m`: the readings are
    /// scaled about the camera's centre to it, so the same drawing reads as a child nearer the
    /// camera or an adult farther off (default: the body's own, 1.75 m on the built-in library).
    height_m: Option<f64>,
}

/// The library a pose request reads with: the project's (which the caller must be able to
/// read), or the built-in one.
async fn kit_for(
    state: &AppState,
    caller: &Caller,
    project: Option<&str>,
) -> ApiResult<std::sync::Arc<ekonte_store::motion::MotionKit>> {
    Ok(match project {
        Some(p) => {
            caller.access(state, p, Need::Read).await?;
            state.libraries.for_project(&state.store, p).await?
        }
        None => state.libraries.get(&state.store, BUILTIN).await?,
    })
}

/// The estimator a request reads with: the library's, reading the body drawn, or on a body given.
fn reader(
    estimator: &ekonte_pose::Estimator,
    read_body: bool,
    body: Option<ekonte_pose::estimate::BodyFactors>,
) -> ekonte_pose::Estimator {
    match body {
        Some(f) => estimator.on_factors(&f),
        None if read_body => estimator.reading_bodies(),
        None => estimator.clone(),
    }
}

/// A `body` query parameter's factors: a 422 naming it when they are not a body's.
fn body_param(body: Option<&str>) -> ApiResult<Option<ekonte_pose::estimate::BodyFactors>> {
    let Some(text) = body else {
        return Ok(None);
    };
    let invalid = |message: String| ApiError::Invalid {
        field: "body".into(),
        message,
    };
    let values: Vec<f64> = text
        .split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .map_err(|_| invalid(format!("`{}` is not a number", v.trim())))
        })
        .collect::<ApiResult<_>>()?;
    ekonte_pose::prior::body_factors(&values)
        .map(Some)
        .map_err(invalid)
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct BodyQuery {
    /// Use this project's motion library as the prior (default: the built-in library).
    project_id: Option<String>,
}

/// The most drawings `POST /pose/body` reads a body from: each is read 33 times.
pub const MAX_BODY_SKETCHES: usize = 32;

#[derive(Deserialize, ToSchema)]
pub struct BodyRequest {
    /// A character's drawings (sketch JSON each), at most 32.
    #[schema(value_type = Vec<Object>)]
    sketches: Vec<SketchJson>,
}

#[derive(serde::Serialize, ToSchema)]
pub struct BodyResponse {
    /// The typical body's measures, in order.
    measures: Vec<&'static str>,
    /// The factor on each measure: the body the drawings draw (1: the typical body's).
    factors: Vec<f64>,
}

/// Read one body from several drawings of a figure (a character's drawings on its panels): the
/// typical body's measures scaled to the body whose readings of all the drawings cost least.
/// Pass its factors as `body` to `POST /pose/estimate` to read each drawing on it.
#[utoipa::path(post, path = "/pose/body", tag = "pose", params(BodyQuery), request_body = BodyRequest,
    responses((status = 200, body = BodyResponse), (status = 401, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn read_body(
    State(state): State<AppState>,
    caller: Caller,
    ApiQuery(q): ApiQuery<BodyQuery>,
    ApiJson(req): ApiJson<BodyRequest>,
) -> ApiResult<Json<BodyResponse>> {
    let kit = kit_for(&state, &caller, q.project_id.as_deref()).await?;
    if req.sketches.is_empty() || req.sketches.len() > MAX_BODY_SKETCHES {
        return Err(ApiError::Invalid {
            field: "sketches".into(),
            message: format!(
                "{} drawings given; a body is read from 1 to {MAX_BODY_SKETCHES}",
                req.sketches.len()
            ),
        });
    }
    let sketches = req
        .sketches
        .into_iter()
        .enumerate()
        .map(|(i, raw)| {
            Sketch::validate(raw).map_err(|e| ApiError::Invalid {
                field: format!("sketches[{i}].{}", sketch_field(&e)),
                message: e.to_string(),
            })
        })
        .collect::<ApiResult<Vec<_>>>()?;
    let factors = tokio::task::spawn_blocking(move || {
        reader(&kit.estimator, true, None).read_body_of(&sketches)
    })
    .await
    .map_err(|e| ApiError::Internal(e.into()))??;
    Ok(Json(BodyResponse {
        measures: ekonte_pose::prior::BODY_SHAPE
            .iter()
            .map(|m| m.name())
            .collect(),
        factors: factors.to_vec(),
    }))
}

/// Estimate the 3D pose of a stick figure: the contract's sketch JSON in, its pose JSON out
/// (best reading, ranked alternatives, reprojection error, inferred parts, confidence).
#[utoipa::path(post, path = "/pose/estimate", tag = "pose", params(EstimateQuery), request_body(content = Object, description = "sketch JSON"),
    responses((status = 200, body = Object), (status = 401, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn estimate(
    State(state): State<AppState>,
    caller: Caller,
    ApiQuery(q): ApiQuery<EstimateQuery>,
    ApiJson(raw): ApiJson<SketchJson>,
) -> ApiResult<Json<serde_json::Value>> {
    let kit = kit_for(&state, &caller, q.project_id.as_deref()).await?;
    let sketch = Sketch::validate(raw)?;
    let read_body = q.read_body.unwrap_or(false);
    let body = body_param(q.body.as_deref())?;
    if read_body && body.is_some() {
        return Err(ApiError::Invalid {
            field: "body".into(),
            message: "give a body or ask for it to be read (`read_body`), not both".into(),
        });
    }
    let height = q
        .height_m
        .map(ekonte_pose::prior::height_m)
        .transpose()
        .map_err(|message| ApiError::Invalid {
            field: "height_m".into(),
            message,
        })?;
    let estimate = tokio::task::spawn_blocking(move || {
        reader(&kit.estimator, read_body, body).estimate_at(&sketch, height)
    })
    .await
    .map_err(|e| ApiError::Internal(e.into()))??;
    Ok(Json(
        serde_json::to_value(estimate).map_err(|e| ApiError::Internal(e.into()))?,
    ))
}

async fn figure_access(
    state: &AppState,
    caller: &Caller,
    panel: &str,
    need: Need,
) -> ApiResult<()> {
    caller.access_to(state, Owned::Panel(panel), need).await?;
    Ok(())
}

/// Estimate a stored figure again (a `pose.estimate` job).
#[utoipa::path(post, path = "/panels/{panel_id}/figures/{character_id}/estimate", tag = "figures", params(("panel_id" = String, Path), ("character_id" = String, Path)),
    responses((status = 202, body = Job), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn estimate_figure(
    State(state): State<AppState>,
    caller: Caller,
    Path((panel, character)): Path<(String, String)>,
) -> ApiResult<(StatusCode, Json<Job>)> {
    figure_access(&state, &caller, &panel, Need::Write).await?;
    let figure = state.store.figure(&panel, &character).await?;
    let strokes: Vec<StrokeJson> =
        serde_json::from_value(figure.strokes.clone()).map_err(|e| ApiError::Internal(e.into()))?;
    if !check_strokes(&strokes)? {
        return Err(ApiError::Unprocessable(
            "the figure's strokes are not yet a readable figure".into(),
        ));
    }
    Ok((
        StatusCode::ACCEPTED,
        Json(enqueue_estimate(&state, &caller, &figure).await?),
    ))
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FlipRequest {
    /// The limb to flip toward or away from the camera: an upper arm, forearm, thigh or shin
    /// (`forearm_l`, …); an upper limb carries its lower limb with it.
    part: String,
}

/// Flip one limb of the figure's pose toward or away from the camera (the one-click fix for the
/// depth a single drawing cannot tell).
#[utoipa::path(post, path = "/panels/{panel_id}/figures/{character_id}/flip", tag = "figures", params(("panel_id" = String, Path), ("character_id" = String, Path)), request_body = FlipRequest,
    responses((status = 200, body = Figure), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody), (status = 422, body = ErrorBody)))]
pub async fn flip_limb(
    State(state): State<AppState>,
    caller: Caller,
    Path((panel, character)): Path<(String, String)>,
    ApiJson(req): ApiJson<FlipRequest>,
) -> ApiResult<Json<Figure>> {
    figure_access(&state, &caller, &panel, Need::Write).await?;
    let part = Part::from_name(&req.part)
        .filter(|p| !matches!(p, Part::Torso | Part::Head))
        .ok_or_else(|| {
            ApiError::invalid(
                "part",
                "must be a limb: upper_arm_l/r, forearm_l/r, thigh_l/r or shin_l/r",
            )
        })?;
    let figure = state.store.figure(&panel, &character).await?;
    let mut pose = figure
        .pose
        .clone()
        .ok_or_else(|| ApiError::Unprocessable("the figure has no estimated pose yet".into()))?;
    let joints: ekonte_motion::JointPositions = serde_json::from_value(pose["joints"].clone())
        .map_err(|_| ApiError::Unprocessable("the figure's pose has no joints to flip".into()))?;
    let flipped = ekonte_pose::flip_limb(&joints, part);
    pose["joints"] = serde_json::to_value(flipped).map_err(|e| ApiError::Internal(e.into()))?;
    Ok(Json(
        state
            .store
            .replace_figure_pose(&panel, &character, &pose)
            .await?,
    ))
}
