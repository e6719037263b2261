//! The operator dashboard: one page at `/`, its script and style sheet, all
//! compiled into the binary (no CDN, no map tiles, nothing fetched from outside),
//! and the reference overlay from `[dashboard] overlay_geojson_path`, projected to
//! UTM metres (`GET /api/v1/overlay.json`). The page itself draws the plan view
//! from `/api/v1/stream` and `/api/v1/sensors`.

use axum::extract::State;
use axum::http::header;
use axum::response::{IntoResponse, Response};
use axum::Json;

use super::error::ApiError;
use super::overlay::{self, OverlayError, MAX_OVERLAY_BYTES};
use super::AppState;

/// The page.
pub const INDEX_HTML: &str = include_str!("../../assets/dashboard/index.html");
/// Its script: plain JavaScript drawing on a canvas.
pub const APP_JS: &str = include_str!("../../assets/dashboard/app.js");
/// Its style sheet.
pub const STYLE_CSS: &str = include_str!("../../assets/dashboard/style.css");

/// An embedded asset. `no-cache` makes a browser revalidate, so an upgraded
/// daemon's page is never mixed with an old script.
fn asset(content_type: &'static str, body: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, content_type),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        body,
    )
        .into_response()
}

pub async fn index() -> Response {
    asset("text/html; charset=utf-8", INDEX_HTML)
}

pub async fn app_js() -> Response {
    asset("text/javascript; charset=utf-8", APP_JS)
}

pub async fn style_css() -> Response {
    asset("text/css; charset=utf-8", STYLE_CSS)
}

/// The configured overlay in the network's UTM metres; an empty collection when
/// none is configured. An unreadable or invalid file is a 503 (the reason goes
/// to the log, not to the client).
pub async fn overlay(State(state): State<AppState>) -> Response {
    let zone = state.views.utm_zone().to_owned();
    let Some(path) = state.views.config().dashboard.overlay_geojson_path.clone() else {
        return Json(overlay::empty(&zone)).into_response();
    };
    let frame = state.views.config().network.frame.clone();
    let shown = path.display().to_string();
    let result = tokio::task::spawn_blocking(move || -> Result<_, OverlayError> {
        let bytes = std::fs::metadata(&path)?.len();
        if bytes > MAX_OVERLAY_BYTES {
            return Err(OverlayError::TooLarge {
                bytes,
                limit: MAX_OVERLAY_BYTES,
            });
        }
        let text = std::fs::read_to_string(&path)?;
        overlay::project(&text, &frame, &zone)
    })
    .await;
    match result {
        Ok(Ok(value)) => Json(value).into_response(),
        Ok(Err(e)) => {
            tracing::warn!(path = %shown, error = %e, "dashboard overlay not served");
            ApiError::Unavailable("overlay unreadable (see the daemon's log)").into_response()
        }
        Err(e) => {
            tracing::warn!(error = %e, "dashboard overlay task failed");
            ApiError::Unavailable("overlay unreadable (see the daemon's log)").into_response()
        }
    }
}
