//! Access control of the HTTP API: a middleware that checks each request's
//! bearer token against the scope its route needs (`crate::api_access`), and the
//! CORS layer built from `api.cors_allowed_origins`.
//!
//! Browsers cannot set headers on a WebSocket handshake, so the stream (and only
//! it) also takes the token as `?access_token=...`.

use axum::extract::{Request, State};
use axum::http::{header, HeaderValue, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::Json;
use tower_http::cors::{AllowOrigin, CorsLayer};

use super::AppState;
use crate::api_access::{bearer, scope_of, ApiConfig, Denied};

/// The path that also accepts its token in the query.
const STREAM_PATH: &str = "/api/v1/stream";

fn query_token(query: Option<&str>) -> Option<&str> {
    query?
        .split('&')
        .find_map(|kv| kv.strip_prefix("access_token="))
        .filter(|t| !t.is_empty())
}

/// Refuses a request whose token does not grant its route's scope: 401 without
/// a known token, 403 with a token of the read scope on an admin route.
pub async fn require_scope(
    State(state): State<AppState>,
    request: Request,
    next: Next,
) -> Response {
    let api = &state.views.config().api;
    let path = request.uri().path();
    let needed = scope_of(request.method().as_str(), path);
    let from_header = request
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(bearer);
    let token = from_header.or_else(|| {
        (path == STREAM_PATH)
            .then(|| query_token(request.uri().query()))
            .flatten()
    });
    match api.check(needed, token) {
        Ok(()) => next.run(request).await,
        Err(denied) => {
            state
                .metrics
                .api_denied
                .with_label_values(&[denied.reason()])
                .inc();
            let status = match denied {
                Denied::Unauthorized => StatusCode::UNAUTHORIZED,
                Denied::Forbidden => StatusCode::FORBIDDEN,
            };
            (
                status,
                [(header::WWW_AUTHENTICATE, "Bearer")],
                Json(serde_json::json!({"error": denied.to_string()})),
            )
                .into_response()
        }
    }
}

/// The CORS layer: only the configured origins, only the API's methods and the
/// headers it reads. With no origins configured, browsers on other origins get
/// no CORS grant (same-origin only).
pub fn cors(api: &ApiConfig) -> CorsLayer {
    let origins: Vec<HeaderValue> = api
        .cors_allowed_origins
        .iter()
        .filter_map(|o| HeaderValue::from_str(o).ok())
        .collect();
    CorsLayer::new()
        .allow_origin(AllowOrigin::list(origins))
        .allow_methods([Method::GET, Method::POST])
        .allow_headers([header::AUTHORIZATION, header::CONTENT_TYPE])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stream_token_is_read_from_the_query() {
        assert_eq!(
            query_token(Some("emitters=E-1&access_token=abc")),
            Some("abc")
        );
        assert_eq!(query_token(Some("access_token=")), None);
        assert_eq!(query_token(None), None);
    }
}
