//! The publishing edge: REST (`rest`), the WebSocket stream (`ws`), the JSON and
//! GeoJSON views (`dto`), per-client subscription and coalescing logic
//! (`subscription`, `outbox`, both pure), the OpenAPI document, and the operator
//! dashboard (`dashboard`, with its overlay projected by the pure `overlay`).
//!
//! [`app`] builds the router from an [`AppState`], so handlers are tested without
//! a server; [`metrics_app`] is the separate metrics port.

pub mod access;
pub mod coverage;
pub mod dashboard;
pub mod dto;
pub mod error;
pub mod outbox;
pub mod overlay;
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
    ("get", "/"),
    ("get", "/dashboard/app.js"),
    ("get", "/dashboard/style.css"),
    ("get", "/api/v1/overlay.json"),
    ("get", "/api/v1/coverage.png"),
    ("get", "/api/v1/coverage.geojson"),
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

/// The latest snapshot of each engine shard.
#[derive(Debug, Clone)]
pub struct Snapshots {
    shards: Vec<watch::Receiver<Arc<Snapshot>>>,
}

impl Snapshots {
    #[must_use]
    pub fn new(shards: Vec<watch::Receiver<Arc<Snapshot>>>) -> Self {
        Self { shards }
    }

    /// The shards' latest snapshots as one.
    #[must_use]
    pub fn latest(&self) -> Arc<Snapshot> {
        crate::engine::merge(&self.parts())
    }

    /// The shards' latest sensor views as one, without merging their vessels
    /// (which costs milliseconds for a large fleet).
    #[must_use]
    pub fn sensors(&self) -> Vec<crate::sensor_status::SensorView> {
        let parts = self.parts();
        crate::engine::merge_sensors(parts.iter().map(|p| p.sensors.as_slice()))
    }

    /// Each shard's latest snapshot (the watch is borrowed only to clone it).
    fn parts(&self) -> Vec<Arc<Snapshot>> {
        self.shards.iter().map(|r| r.borrow().clone()).collect()
    }

    /// Whether every engine task still runs.
    #[must_use]
    pub fn engines_alive(&self) -> bool {
        self.shards.iter().all(|r| r.has_changed().is_ok())
    }
}

/// What every handler shares.
#[derive(Debug, Clone)]
pub struct AppState {
    pub views: Views,
    pub metrics: Metrics,
    /// The engines' latest snapshots.
    pub snapshots: Snapshots,
    /// The fan-out of stream messages.
    pub events: broadcast::Sender<Arc<StreamEvent>>,
    /// The queue into the engine, for `POST /api/v1/hits`.
    pub hits: HitSender,
    pub shutdown: CancellationToken,
    /// One permit per WebSocket client allowed.
    pub ws_slots: Arc<Semaphore>,
    pub clock: Clock,
    /// The checks every hit line passes (`POST /api/v1/hits` shares them with
    /// UDP and TCP).
    pub gate: Arc<crate::ingest::Gate>,
}

/// The HTTP API.
pub fn app(state: AppState) -> Router {
    let body_limit = state.views.config().server.http_max_body_bytes;
    let cors = access::cors(&state.views.config().api);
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
        .route("/", get(dashboard::index))
        .route("/dashboard/app.js", get(dashboard::app_js))
        .route("/dashboard/style.css", get(dashboard::style_css))
        .route("/api/v1/overlay.json", get(dashboard::overlay))
        .route("/api/v1/coverage.png", get(coverage::coverage_png))
        .route("/api/v1/coverage.geojson", get(coverage::coverage_geojson))
        .layer(DefaultBodyLimit::max(body_limit))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            access::require_scope,
        ))
        // Outside the token check, so a browser's preflight is answered.
        .layer(cors)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::engine::Engine;
    use crate::ingest::IngestHit;
    use crate::sim::Scenario;
    use axum::body::Body;
    use axum::http::{Request, StatusCode};
    use tokio::sync::mpsc;
    use tower::ServiceExt;

    /// A state whose snapshot holds a minute of Rhine traffic, and the receiving
    /// end of its hit queue.
    type Held = (mpsc::Receiver<IngestHit>, watch::Sender<Arc<Snapshot>>);

    const READ_TOKEN: &str = "reader-0123456789abcdef";
    const ADMIN_TOKEN: &str = "admin-0123456789abcdef";

    fn bearer(token: &str) -> String {
        format!("Bearer {token}")
    }

    fn state() -> (AppState, Held, Arc<Config>) {
        let mut scenario = Scenario::from_toml(crate::config::EMBEDDED_DEFAULT).expect("scenario");
        scenario.simulation.duration_s = 60.0;
        let mut config = scenario.config.clone();
        config.api = crate::api_access::ApiConfig::validate(&crate::api_access::RawApi {
            read_tokens: vec![READ_TOKEN.into()],
            admin_tokens: vec![ADMIN_TOKEN.into()],
            cors_allowed_origins: vec!["https://vts.example.org".into()],
        })
        .expect("api config");
        // These tests are about the API, not the signatures.
        config.auth.allow_unauthenticated = true;
        let config = Arc::new(config);
        let mut engine = Engine::new(config.clone());
        for h in scenario.run().hits {
            engine.push(&h, 0, i64::MAX);
        }
        let (snapshot_tx, snapshot) = watch::channel(Arc::new(engine.snapshot(0)));
        let (hits, mut rx) = HitSender::channels(1, 16);
        let rx = rx.remove(0);
        let state = AppState {
            views: Views::new(config.clone()),
            metrics: Metrics::new().expect("metrics"),
            snapshots: Snapshots::new(vec![snapshot]),
            events: broadcast::channel(4).0,
            hits,
            shutdown: CancellationToken::new(),
            ws_slots: Arc::new(Semaphore::new(1)),
            clock: Clock::new(),
            gate: Arc::new(crate::ingest::Gate::new(config.clone())),
        };
        (state, (rx, snapshot_tx), config)
    }

    async fn call(state: AppState, request: Request<Body>) -> (StatusCode, serde_json::Value) {
        let response = app(state).oneshot(request).await.expect("infallible");
        let status = response.status();
        let bytes = axum::body::to_bytes(response.into_body(), 1 << 20)
            .await
            .expect("body");
        (status, serde_json::from_slice(&bytes).unwrap_or_default())
    }

    #[tokio::test]
    async fn vessels_are_listed_from_the_snapshot_without_a_server() {
        let (state, _held, _) = state();
        let request = Request::get("/api/v1/vessels")
            .header("authorization", bearer(READ_TOKEN))
            .body(Body::empty())
            .expect("request");
        let (status, body) = call(state, request).await;
        assert_eq!(status, StatusCode::OK);
        let vessels = body["vessels"].as_array().expect("vessels");
        assert_eq!(vessels.len(), 3);
        assert!(vessels.iter().all(|v| v["track"]["type"] == "track"));
    }

    #[tokio::test]
    async fn an_upload_queues_good_lines_and_counts_bad_ones() {
        let (state, (mut rx, _snapshots), config) = state();
        let id = &config.network.ids[0];
        let t = crate::app::wall_clock_ns();
        let body = format!(
            "{{\"sensor\":\"{id}\",\"emitter\":\"E-1\",\"t_ns\":{t}}}\nbad\n{{\"sensor\":\"{id}\",\"emitter\":\"E-1\",\"t_ns\":{}}}\n",
            t + 1
        );
        let request = Request::post("/api/v1/hits")
            .header("authorization", bearer(ADMIN_TOKEN))
            .body(Body::from(body))
            .expect("request");
        let (status, reply) = call(state, request).await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(reply["accepted"], 2);
        assert_eq!(reply["rejected_by_reason"]["malformed"], 1);
        assert_eq!(rx.recv().await.map(|h| h.hit.t_ns), Some(t));
        assert_eq!(rx.recv().await.map(|h| h.hit.t_ns), Some(t + 1));
    }

    #[tokio::test]
    async fn reading_needs_a_token_and_uploading_needs_the_admin_scope() {
        let (state, (mut rx, _snapshots), config) = state();
        let get = |token: Option<&str>| {
            let mut r = Request::get("/api/v1/sensors");
            if let Some(t) = token {
                r = r.header("authorization", bearer(t));
            }
            r.body(Body::empty()).expect("request")
        };
        assert_eq!(
            call(state.clone(), get(None)).await.0,
            StatusCode::UNAUTHORIZED
        );
        assert_eq!(
            call(state.clone(), get(Some("wrong-token-0123456789")))
                .await
                .0,
            StatusCode::UNAUTHORIZED
        );
        assert_eq!(
            call(state.clone(), get(Some(READ_TOKEN))).await.0,
            StatusCode::OK
        );
        assert_eq!(
            call(state.clone(), get(Some(ADMIN_TOKEN))).await.0,
            StatusCode::OK
        );
        let id = &config.network.ids[0];
        let post = |token: &str| {
            Request::post("/api/v1/hits")
                .header("authorization", bearer(token))
                .body(Body::from(format!(
                    "{{\"sensor\":\"{id}\",\"emitter\":\"E-1\",\"t_ns\":1}}\n"
                )))
                .expect("request")
        };
        assert_eq!(
            call(state.clone(), post(READ_TOKEN)).await.0,
            StatusCode::FORBIDDEN
        );
        assert!(rx.try_recv().is_err(), "a refused upload queues nothing");
        let open = Request::get("/healthz")
            .body(Body::empty())
            .expect("request");
        let response = app(state.clone()).oneshot(open).await.expect("infallible");
        assert_eq!(response.status(), StatusCode::OK, "health needs no token");
        let denied = state
            .metrics
            .api_denied
            .with_label_values(&["unauthorized"])
            .get();
        assert_eq!(denied, 2);
        assert_eq!(
            state
                .metrics
                .api_denied
                .with_label_values(&["forbidden"])
                .get(),
            1
        );
    }

    #[tokio::test]
    async fn cors_grants_only_the_configured_origins() {
        let (state, _held, _) = state();
        let preflight = |origin: &str| {
            Request::options("/api/v1/vessels")
                .header("origin", origin)
                .header("access-control-request-method", "GET")
                .header("access-control-request-headers", "authorization")
                .body(Body::empty())
                .expect("request")
        };
        let allowed = app(state.clone())
            .oneshot(preflight("https://vts.example.org"))
            .await
            .expect("infallible");
        assert_eq!(
            allowed
                .headers()
                .get("access-control-allow-origin")
                .map(|v| v.as_bytes()),
            Some(b"https://vts.example.org".as_slice())
        );
        let other = app(state)
            .oneshot(preflight("https://evil.example.com"))
            .await
            .expect("infallible");
        assert!(other.headers().get("access-control-allow-origin").is_none());
    }

    #[tokio::test]
    async fn readiness_ends_with_shutdown() {
        let (state, _held, _) = state();
        let token = state.shutdown.clone();
        let ready = Request::get("/readyz")
            .body(Body::empty())
            .expect("request");
        let response = app(state.clone()).oneshot(ready).await.expect("infallible");
        assert_eq!(response.status(), StatusCode::OK);
        token.cancel();
        let ready = Request::get("/readyz")
            .body(Body::empty())
            .expect("request");
        let response = app(state).oneshot(ready).await.expect("infallible");
        assert_eq!(response.status(), StatusCode::SERVICE_UNAVAILABLE);
    }

    #[tokio::test]
    async fn the_plain_coverage_raster_covers_its_stated_extent_and_is_cached() {
        let (state, _held, config) = state();
        let get = |uri: &str| {
            Request::get(uri)
                .header("authorization", bearer(READ_TOKEN))
                .body(Body::empty())
                .expect("request")
        };
        let response = app(state.clone())
            .oneshot(get("/api/v1/coverage.png?plain=true"))
            .await
            .expect("infallible");
        assert_eq!(response.status(), StatusCode::OK);
        assert_eq!(
            response.headers()[axum::http::header::CONTENT_TYPE],
            "image/png"
        );
        let extent: Vec<f64> = response.headers()[coverage::EXTENT_HEADER]
            .to_str()
            .expect("ascii")
            .split(',')
            .map(|v| v.parse().expect("number"))
            .collect();
        let bytes = axum::body::to_bytes(response.into_body(), 1 << 24)
            .await
            .expect("body");
        let info = png::Decoder::new(std::io::Cursor::new(&bytes[..]))
            .read_info()
            .expect("png")
            .info()
            .clone();
        let net = &config.network;
        let grid = crate::plan::grid::Grid::around(
            &net.positions_m,
            config.plan.plan.margin_m,
            config.plan.plan.grid_cells as usize,
        )
        .expect("grid");
        assert_eq!(
            (info.width as usize, info.height as usize),
            (grid.nx, grid.ny)
        );
        // One pixel per cell: the extent is the grid's, pixel width = cell size.
        let cell_e = (extent[2] - extent[0]) / f64::from(info.width);
        let cell_n = (extent[3] - extent[1]) / f64::from(info.height);
        assert!((cell_e - grid.cell_m).abs() < 1e-3 && (cell_n - grid.cell_m).abs() < 1e-3);
        let lo = net.to_utm(grid.min_m);
        assert!((extent[0] - lo.x).abs() < 1e-3 && (extent[1] - lo.y).abs() < 1e-3);
        // The annotated map carries the same extent; the second plain request is
        // served from the cache.
        let annotated = app(state.clone())
            .oneshot(get("/api/v1/coverage.png"))
            .await
            .expect("infallible");
        assert_eq!(annotated.status(), StatusCode::OK);
        assert!(annotated.headers().contains_key(coverage::EXTENT_HEADER));
        let before = state.views.coverage().renders();
        let again = app(state.clone())
            .oneshot(get("/api/v1/coverage.png?plain=true"))
            .await
            .expect("infallible");
        assert_eq!(again.status(), StatusCode::OK);
        assert_eq!(state.views.coverage().renders(), before);
        let (status, geo) = call(state, get("/api/v1/coverage.geojson")).await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(geo["type"], "FeatureCollection");
        assert!(geo["features"]
            .as_array()
            .expect("features")
            .iter()
            .any(|f| f["properties"]["kind"] == "sensor"));
    }

    #[tokio::test]
    async fn coverage_without_three_sensors_online_is_unavailable() {
        let (mut state, (_rx, tx), _) = state();
        let mut snap = (*tx.borrow().clone()).clone();
        for s in snap.sensors.iter_mut().skip(2) {
            s.online = false;
        }
        let (_tx2, rx2) = watch::channel(Arc::new(snap));
        state.snapshots = Snapshots::new(vec![rx2]);
        let request = Request::get("/api/v1/coverage.png")
            .header("authorization", bearer(READ_TOKEN))
            .body(Body::empty())
            .expect("request");
        let (status, body) = call(state, request).await;
        assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE);
        assert!(body["error"]
            .as_str()
            .expect("error")
            .contains("three sensors"));
    }
}
