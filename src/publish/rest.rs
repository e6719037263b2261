//! REST handlers: vessels, one vessel, its recent track, sensors (JSON or
//! GeoJSON), health and readiness, the OpenAPI document, and NDJSON hit upload.
//! They read the engine's latest snapshot and never wait on the engine.

use std::collections::BTreeMap;

use axum::body::Bytes;
use axum::extract::{Path, Query, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Deserialize;
use serde_json::json;
use tokio::time::Instant;

use super::error::ApiError;
use super::subscription::Filter;
use super::{AppState, OPENAPI_JSON};
use crate::ingest::{LineDecoder, Transport};
use crate::metrics::reason;
use crate::model::EmitterId;
use crate::wire;

/// Query parameters of the listing endpoints.
#[derive(Debug, Default, Deserialize)]
pub struct ListQuery {
    /// `json` (default) or `geojson`.
    pub format: Option<String>,
    /// Comma-separated emitter ids.
    pub emitters: Option<String>,
    /// `min_lon,min_lat,max_lon,max_lat`, degrees.
    pub bbox: Option<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Json,
    GeoJson,
}

fn format_of(q: &ListQuery, default: Format) -> Result<Format, ApiError> {
    match q.format.as_deref() {
        None => Ok(default),
        Some("json") => Ok(Format::Json),
        Some("geojson") => Ok(Format::GeoJson),
        Some(other) => Err(ApiError::BadRequest(format!(
            "unknown format {other:?} (expected json or geojson)"
        ))),
    }
}

fn geojson(value: serde_json::Value) -> Response {
    (
        [(header::CONTENT_TYPE, "application/geo+json")],
        Json(value),
    )
        .into_response()
}

pub async fn healthz() -> &'static str {
    "ok"
}

/// Ready while the engine runs and the daemon is not shutting down.
pub async fn readyz(State(state): State<AppState>) -> Response {
    let engine_alive = state.snapshots.engines_alive();
    if engine_alive && !state.shutdown.is_cancelled() {
        "ready".into_response()
    } else {
        (StatusCode::SERVICE_UNAVAILABLE, "not ready").into_response()
    }
}

pub async fn openapi() -> Response {
    ([(header::CONTENT_TYPE, "application/json")], OPENAPI_JSON).into_response()
}

pub async fn vessels(State(state): State<AppState>, Query(q): Query<ListQuery>) -> Response {
    list_vessels(&state, &q, Format::Json).unwrap_or_else(IntoResponse::into_response)
}

pub async fn vessels_geojson(
    State(state): State<AppState>,
    Query(q): Query<ListQuery>,
) -> Response {
    list_vessels(&state, &q, Format::GeoJson).unwrap_or_else(IntoResponse::into_response)
}

fn list_vessels(state: &AppState, q: &ListQuery, default: Format) -> Result<Response, ApiError> {
    let format = format_of(q, default)?;
    let filter = Filter::from_query(q.emitters.as_deref(), q.bbox.as_deref())
        .map_err(|e| ApiError::BadRequest(e.to_string()))?;
    let snap = state.snapshots.latest();
    let now_ns = state.clock.now_ns();
    let views = &state.views;
    let selected =
        snap.vessels_by_emitter(|v| filter.matches(v.emitter.as_str(), views.vessel_position(v)));
    Ok(match format {
        Format::GeoJson => geojson(views.vessels_geojson(&selected, now_ns)),
        Format::Json => {
            let records: Vec<_> = selected
                .iter()
                .map(|v| views.vessel_record(v, now_ns))
                .collect();
            Json(json!({"vessels": records})).into_response()
        }
    })
}

pub async fn vessel(
    State(state): State<AppState>,
    Path(emitter): Path<String>,
    Query(q): Query<ListQuery>,
) -> Result<Response, ApiError> {
    let format = format_of(&q, Format::Json)?;
    let snap = state.snapshots.latest();
    let v = snap
        .vessels
        .get(&EmitterId::new(&emitter))
        .ok_or(ApiError::NotFound { what: "vessel" })?;
    let now_ns = state.clock.now_ns();
    Ok(match format {
        Format::GeoJson => geojson(state.views.vessels_geojson(&[v.as_ref()], now_ns)),
        Format::Json => Json(state.views.vessel_record(v, now_ns)).into_response(),
    })
}

pub async fn vessel_track(
    State(state): State<AppState>,
    Path(emitter): Path<String>,
    Query(q): Query<ListQuery>,
) -> Result<Response, ApiError> {
    let format = format_of(&q, Format::Json)?;
    let snap = state.snapshots.latest();
    let v = snap
        .vessels
        .get(&EmitterId::new(&emitter))
        .ok_or(ApiError::NotFound { what: "vessel" })?;
    let track = v
        .track
        .as_ref()
        .ok_or(ApiError::NotFound { what: "track" })?;
    Ok(match format {
        Format::GeoJson => geojson(state.views.track_geojson(&emitter, track)),
        Format::Json => Json(json!({
            "emitter": emitter,
            "points": state.views.track_points(track),
        }))
        .into_response(),
    })
}

pub async fn sensors(State(state): State<AppState>, Query(q): Query<ListQuery>) -> Response {
    list_sensors(&state, &q, Format::Json).unwrap_or_else(IntoResponse::into_response)
}

pub async fn sensors_geojson(
    State(state): State<AppState>,
    Query(q): Query<ListQuery>,
) -> Response {
    list_sensors(&state, &q, Format::GeoJson).unwrap_or_else(IntoResponse::into_response)
}

fn list_sensors(state: &AppState, q: &ListQuery, default: Format) -> Result<Response, ApiError> {
    let format = format_of(q, default)?;
    let snap = state.snapshots.latest();
    Ok(match format {
        Format::GeoJson => geojson(state.views.sensors_geojson(&snap.sensors)),
        Format::Json => {
            Json(json!({"sensors": state.views.sensor_records(&snap.sensors)})).into_response()
        }
    })
}

/// `POST /api/v1/hits`: an NDJSON body of hit lines. Decoded hits wait for room in
/// the engine's queue; the reply counts accepted and rejected lines by reason.
pub async fn post_hits(State(state): State<AppState>, body: Bytes) -> Result<Response, ApiError> {
    state.metrics.http_hit_requests.inc();
    if state.shutdown.is_cancelled() {
        return Err(ApiError::Unavailable("shutting down"));
    }
    let received_at = Instant::now();
    let mut decoder = LineDecoder::new(&state.gate, Transport::Http, &state.metrics);
    let mut accepted = 0_u64;
    let mut rejected: BTreeMap<&'static str, u64> = BTreeMap::new();
    for line in wire::lines(&body) {
        match decoder.decode(line, received_at) {
            Ok(hit) => {
                if state.hits.send(hit).await.is_err() {
                    decoder.reject(reason::SHUTDOWN);
                    *rejected.entry(reason::SHUTDOWN).or_default() += 1;
                    continue;
                }
                accepted += 1;
            }
            Err(e) => *rejected.entry(e.reason()).or_default() += 1,
        }
    }
    let total_rejected: u64 = rejected.values().sum();
    let status = if accepted == 0 && total_rejected > 0 {
        StatusCode::BAD_REQUEST
    } else {
        StatusCode::OK
    };
    Ok((
        status,
        Json(json!({
            "accepted": accepted,
            "rejected": total_rejected,
            "rejected_by_reason": rejected,
        })),
    )
        .into_response())
}
