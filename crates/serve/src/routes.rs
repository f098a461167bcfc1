//! The routes: each handler reads its form, makes one library call on a worker and
//! answers JSON (or a PNG); the token and metrics layers wrap them.

use crate::Shared;
use crate::errors::{ApiError, Refusal};
use crate::form::Form;
use crate::requests::*;
use axum::extract::{DefaultBodyLimit, MatchedPath, Multipart, Path, Query, Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use base64::Engine;
use serde_json::{Value, json};
use std::sync::Arc;
use std::time::Instant;

/// The state every handler reads.
type App = Arc<Shared>;

/// An estimate's output files: (name, bytes).
type Files = Vec<(String, Vec<u8>)>;

/// Every route, with the body limit, the token check on `/v1` and the metrics.
pub(crate) fn router(shared: App) -> Router {
    let v1 = Router::new()
        .route("/v1/estimate", post(estimate))
        .route("/v1/weight-change", post(weight_change))
        .route("/v1/reshape", post(reshape))
        .route("/v1/results/{id}", get(result).delete(delete_result))
        .route("/v1/results/{id}/{file}", get(result_file))
        .layer(middleware::from_fn_with_state(shared.clone(), require_token));
    Router::new()
        .merge(v1)
        .merge(crate::page::routes())
        .route("/healthz", get(healthz))
        .route("/metrics", get(metrics))
        .layer(DefaultBodyLimit::max(shared.options.max_upload_bytes))
        .layer(middleware::from_fn_with_state(shared.clone(), record))
        .with_state(shared)
}

/// Refuses a `/v1` call without the bearer token, where one is set.
async fn require_token(State(s): State<App>, request: Request, next: Next) -> Response {
    if let Some(token) = &s.options.token {
        let given = request
            .headers()
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
            .unwrap_or("");
        if !same_secret(given.as_bytes(), token.as_bytes()) {
            return ApiError::new(
                Refusal::Unauthorized,
                "this service needs its bearer token (Authorization: Bearer …)",
            )
            .into_response();
        }
    }
    next.run(request).await
}

/// Whether `a` equals `b`, in time that does not depend on where they differ.
fn same_secret(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |d, (x, y)| d | (x ^ y)) == 0
}

/// Counts every answer in the metrics and logs its route pattern, status and latency
/// (never a path with an id, a picture or a number of the body).
async fn record(State(s): State<App>, request: Request, next: Next) -> Response {
    let started = Instant::now();
    let method = request.method().clone();
    let route = request.extensions().get::<MatchedPath>().map_or("unmatched", |m| m.as_str()).to_string();
    let response = next.run(request).await;
    let seconds = started.elapsed().as_secs_f64();
    let refusal = response.extensions().get::<Refusal>().copied();
    s.metrics.record(&route, response.status().as_u16(), seconds, refusal);
    eprintln!("{method} {route} {} {seconds:.3} s", response.status().as_u16());
    response
}

async fn healthz(State(s): State<App>) -> Json<Value> {
    Json(json!({
        "status": "ok",
        "workers": s.options.workers,
        "queue": s.options.queue,
        "running": s.admission.running(),
        "waiting": s.admission.waiting(),
        "results_kept": s.store.len(),
    }))
}

async fn metrics(State(s): State<App>) -> impl IntoResponse {
    let text = s.metrics.render(s.admission.waiting(), s.admission.running());
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], text)
}

impl Shared {
    /// Runs `work` on a worker; a refusal for a full queue says when to try again
    /// (the mean answer time of `route` times the queue's turns ahead, at least 1 s).
    async fn on_worker<T: Send + 'static>(
        &self,
        route: &str,
        work: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, ApiError> {
        self.admission.run(self.options.request_timeout, work).await.map_err(|mut e| {
            if e.refusal == Refusal::Busy {
                let mean = self.metrics.mean_latency_s(route).unwrap_or(2.0);
                let turns = 1 + self.admission.waiting() / self.options.workers.max(1);
                e.retry_after_s = Some((mean * turns as f64).ceil().max(1.0) as u64);
            }
            e
        })
    }
}

#[derive(Debug, serde::Deserialize)]
struct InlineQuery {
    #[serde(default)]
    inline: bool,
}

async fn estimate(
    State(s): State<App>,
    Query(query): Query<InlineQuery>,
    multipart: Multipart,
) -> Result<Json<Value>, ApiError> {
    let form = Form::read(multipart, &ESTIMATE_FIELDS, Some("view_")).await?;
    let (inputs, options) = estimate_request(&form, s.options.max_pixels)?;
    drop(form);
    let worker = s.clone();
    let (result, files) = s
        .on_worker("/v1/estimate", move || -> Result<(Value, Files), ApiError> {
            let estimate = worker.estimator.estimate(&inputs, &options).map_err(ApiError::of_estimate)?;
            let result = estimate.result_json().map_err(ApiError::unusable)?;
            let files = estimate.files().map_err(ApiError::unusable)?;
            Ok((result, files))
        })
        .await??;
    if query.inline {
        let engine = base64::engine::general_purpose::STANDARD;
        let inline: serde_json::Map<String, Value> =
            files.iter().map(|(n, b)| (n.clone(), Value::String(engine.encode(b)))).collect();
        return Ok(Json(json!({ "id": null, "result": result, "files": inline })));
    }
    let names: Vec<String> = files.iter().map(|(n, _)| n.clone()).collect();
    let id = s.store.insert(result.clone(), files);
    Ok(Json(json!({
        "id": id,
        "result": result,
        "files": names,
        "expires_in_s": s.store.ttl().as_secs(),
    })))
}

async fn result(State(s): State<App>, Path(id): Path<String>) -> Result<Json<Value>, ApiError> {
    s.store.with(&id, |r| Json(r.result.clone())).ok_or_else(not_found)
}

async fn delete_result(State(s): State<App>, Path(id): Path<String>) -> Result<StatusCode, ApiError> {
    if s.store.remove(&id) { Ok(StatusCode::NO_CONTENT) } else { Err(not_found()) }
}

fn not_found() -> ApiError {
    ApiError::new(Refusal::NotFound, "no live result under that id (results expire; it may have been deleted)")
}

/// The content type of an output file, by its extension.
fn content_type(name: &str) -> &'static str {
    match name.rsplit('.').next() {
        Some("png") => "image/png",
        Some("json") => "application/json",
        Some("html") => "text/html; charset=utf-8",
        Some("glb") => "model/gltf-binary",
        Some("obj") => "model/obj",
        _ => "application/octet-stream",
    }
}

async fn result_file(State(s): State<App>, Path((id, file)): Path<(String, String)>) -> Result<Response, ApiError> {
    let bytes = s
        .store
        .with(&id, |r| r.files.iter().find(|(n, _)| *n == file).map(|(_, b)| b.clone()))
        .ok_or_else(not_found)?
        .ok_or_else(|| ApiError::new(Refusal::NotFound, format!("the result has no file '{file}'")))?;
    let mut response = bytes.into_response();
    response.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type(&file)));
    // Results are private: no cache may keep them.
    response.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    Ok(response)
}

/// `result.json` of the form's `field` (a file), or of the live result `field_id`.
fn summary_of(s: &Shared, form: &Form, field: &str) -> Result<bodyshape_measure::result::EstimateSummary, ApiError> {
    let id_field = format!("{field}_id");
    let text = match (form.text(field)?, form.text(&id_field)?) {
        (Some(_), Some(_)) => return Err(ApiError::bad(format!("give {field} or {id_field}, not both"))),
        (Some(t), None) => t.to_string(),
        (None, Some(id)) => s.store.with(id, |r| r.result.to_string()).ok_or_else(not_found)?,
        (None, None) => return Err(ApiError::bad(format!("no {field}: give its result.json, or {id_field}"))),
    };
    bodyshape_measure::result::parse_result(&text).map_err(|e| ApiError::bad(format!("{field}: {e}")))
}

async fn weight_change(State(s): State<App>, multipart: Multipart) -> Result<Json<Value>, ApiError> {
    let fields = ["before", "after", "before_id", "after_id", "density", "force"];
    let form = Form::read(multipart, &fields, None).await?;
    let (before, after) = (summary_of(&s, &form, "before")?, summary_of(&s, &form, "after")?);
    let density = form.number("density")?;
    if let Some(d) = density
        && d <= 0.0
    {
        return Err(ApiError::bad(format!("density {d}: must be a positive number (kg per litre)")));
    }
    let change = bodyshape_estimate::weight_change::weight_change(&before, &after, density, form.flag("force")?)
        .map_err(ApiError::unusable)?;
    let mut doc = change.to_json();
    doc["warnings"] = json!(change.warnings);
    Ok(Json(doc))
}

async fn reshape(State(s): State<App>, multipart: Multipart) -> Result<Response, ApiError> {
    let form = Form::read(multipart, &RESHAPE_FIELDS, None).await?;
    let request = reshape_request(&form, s.options.max_pixels)?;
    drop(form);
    let worker = s.clone();
    let png = s
        .on_worker("/v1/reshape", move || -> Result<Vec<u8>, ApiError> {
            let ReshapeRequest { photo, mask, view, change, options } = request;
            let models = worker.estimator.models();
            let done = bodyshape_reshape::reshape_photo(models, &view, &photo, mask.as_ref(), change, &options)
                .map_err(ApiError::unusable)?;
            let (w, h) = (done.camera.width, done.camera.height);
            bodyshape_estimate::pictures::png(&done.reshaped.photo, w, h, image::ExtendedColorType::Rgb8)
                .map_err(ApiError::unusable)
        })
        .await??;
    Ok(([(header::CONTENT_TYPE, "image/png")], png).into_response())
}
