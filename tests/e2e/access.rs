//! API access end to end: read tokens for REST and the stream (header or query),
//! the admin scope for uploads, open health checks, and CORS by origin.

use crate::helpers::{spawn_app_with, ADMIN_TOKEN};

const READ_TOKEN: &str = "e2e-read-token-0123456789";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reading_needs_a_read_token_and_uploading_the_admin_token() {
    let app = spawn_app_with(|c| {
        c.api.read_tokens = vec![READ_TOKEN.to_owned()];
        c.api.cors_allowed_origins = vec!["https://vts.example.org".to_owned()];
    })
    .await;
    let http = reqwest::Client::new();
    let url = |path: &str| format!("http://{}{path}", app.addrs.http);
    let status = |r: reqwest::Response| r.status().as_u16();

    let r = http.get(url("/api/v1/vessels")).send().await.expect("GET");
    assert_eq!(status(r), 401);
    let r = http
        .get(url("/api/v1/vessels"))
        .bearer_auth(READ_TOKEN)
        .send()
        .await
        .expect("GET");
    assert_eq!(status(r), 200);
    for open in ["/healthz", "/readyz", "/api/v1/openapi.json"] {
        let r = http.get(url(open)).send().await.expect("GET");
        assert_eq!(status(r), 200, "{open} is open");
    }
    let r = http
        .post(url("/api/v1/hits"))
        .bearer_auth(READ_TOKEN)
        .body("")
        .send()
        .await
        .expect("POST");
    assert_eq!(status(r), 403, "the read scope cannot upload");
    let r = http
        .post(url("/api/v1/hits"))
        .bearer_auth(ADMIN_TOKEN)
        .body("x\n")
        .send()
        .await
        .expect("POST");
    assert_eq!(status(r), 400, "the admin scope can (a bad line is a 400)");

    // The stream: refused without a token, served with one in the query.
    let ws = |query: &str| format!("ws://{}/api/v1/stream{query}", app.addrs.http);
    match tokio_tungstenite::connect_async(ws("")).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => assert_eq!(r.status(), 401),
        other => panic!("expected a 401, got {:?}", other.map(|_| ())),
    }
    let (stream, _) = tokio_tungstenite::connect_async(ws(&format!("?access_token={READ_TOKEN}")))
        .await
        .expect("connect with a token");
    let mut client = crate::helpers::WsClient { stream };
    assert_eq!(
        client.next_json().await.expect("snapshot")["type"],
        "snapshot"
    );

    // CORS: the configured origin is granted, another is not.
    let preflight = |origin: &'static str| {
        http.request(reqwest::Method::OPTIONS, url("/api/v1/vessels"))
            .header("origin", origin)
            .header("access-control-request-method", "GET")
            .send()
    };
    let granted = preflight("https://vts.example.org").await.expect("OPTIONS");
    assert_eq!(
        granted
            .headers()
            .get("access-control-allow-origin")
            .and_then(|v| v.to_str().ok()),
        Some("https://vts.example.org")
    );
    let other = preflight("https://elsewhere.example.com")
        .await
        .expect("OPTIONS");
    assert!(other.headers().get("access-control-allow-origin").is_none());
    app.stop().await;
}
