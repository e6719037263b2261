//! The publishing edge: REST (`rest`), the WebSocket stream (`ws`), the JSON and
//! GeoJSON views (`dto`), per-client subscription and coalescing logic
//! (`subscription`, `outbox`, both pure), and the OpenAPI document.
//!
//! [`app`] builds the router from an [`AppState`], so handlers are tested without
//! a server; [`metrics_app`] is the separate metrics port.

pub mod dto;
pub mod error;
pub mod outbox;
pub mod rest;
pub mod subscription;
pub mod ws;

use std::sync::Arc;

use axum::extract::ws::Utf8Bytes;
use axum::extract::DefaultBodyLimit;
use axum::routing::{get, post};
use axum::Router;
use tokio::sync::{broadcast, watch, Semaphore};
use tokio_util::sync::CancellationToken;

use crate::app::Clock;
use crate::engine::Snapshot;
use crate::ingest::HitSender;
use crate::metrics::Metrics;
use crate::model::EmitterId;
use dto::Views;

/// The OpenAPI 3.1 document of the HTTP API, maintained by hand beside the routes
/// (a test checks that both list the same operations).
pub const OPENAPI_JSON: &str = include_str!("openapi.json");

/// Every operation [`app`] serves, as (method, path).
pub const ROUTES: &[(&str, &str)] = &[
    ("get", "/healthz"),
    ("get", "/readyz"),
    ("get", "/api/v1/openapi.json"),
    ("get", "/api/v1/vessels"),
    ("get", "/api/v1/vessels.geojson"),
    ("get", "/api/v1/vessels/{emitter}"),
    ("get", "/api/v1/vessels/{emitter}/track"),
    ("get", "/api/v1/sensors"),
    ("get", "/api/v1/sensors.geojson"),
    ("post", "/api/v1/hits"),
    ("get", "/api/v1/stream"),
];

/// What a stream message is about; with the emitter, the key under which a slow
/// client's messages coalesce.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EventKind {
    Fix,
    Track,
    NoFix,
    Expired,
    Snapshot,
}

/// One message for the stream, serialised once and shared by every client.
#[derive(Debug, Clone)]
pub struct StreamEvent {
    pub kind: EventKind,
    pub emitter: EmitterId,
    /// The vessel's best known (lat, lon), degrees, for bounding-box filters.
    pub position_deg: Option<(f64, f64)>,
    pub json: Utf8Bytes,
}

/// What every handler shares.
#[derive(Debug, Clone)]
pub struct AppState {
    pub views: Views,
    pub metrics: Metrics,
    /// The engine's latest snapshot.
    pub snapshot: watch::Receiver<Arc<Snapshot>>,
    /// The fan-out of stream messages.
    pub events: broadcast::Sender<Arc<StreamEvent>>,
    /// The queue into the engine, for `POST /api/v1/hits`.
    pub hits: HitSender,
    pub shutdown: CancellationToken,
    /// One permit per WebSocket client allowed.
    pub ws_slots: Arc<Semaphore>,
    pub clock: Clock,
}

/// The HTTP API.
pub fn app(state: AppState) -> Router {
    let body_limit = state.views.config().server.http_max_body_bytes;
    Router::new()
        .route("/healthz", get(rest::healthz))
        .route("/readyz", get(rest::readyz))
        .route("/api/v1/openapi.json", get(rest::openapi))
        .route("/api/v1/vessels", get(rest::vessels))
        .route("/api/v1/vessels.geojson", get(rest::vessels_geojson))
        .route("/api/v1/vessels/{emitter}", get(rest::vessel))
        .route("/api/v1/vessels/{emitter}/track", get(rest::vessel_track))
        .route("/api/v1/sensors", get(rest::sensors))
        .route("/api/v1/sensors.geojson", get(rest::sensors_geojson))
        .route("/api/v1/hits", post(rest::post_hits))
        .route("/api/v1/stream", get(ws::stream))
        .layer(DefaultBodyLimit::max(body_limit))
        .with_state(state)
}

/// The metrics port: `GET /metrics` in the Prometheus text format.
pub fn metrics_app(metrics: Metrics) -> Router {
    Router::new().route(
        "/metrics",
        get(move || {
            let metrics = metrics.clone();
            async move {
                (
                    [(
                        axum::http::header::CONTENT_TYPE,
                        "text/plain; version=0.0.4; charset=utf-8",
                    )],
                    metrics.render(),
                )
            }
        }),
    )
}
