//! Graceful shutdown: queued hits are processed, stream clients are told, and the
//! daemon stops within its grace period.

use futures_util::StreamExt;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::Message;

use crate::helpers::{line, rhine, spawn_app, DEADLINE};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_processes_accepted_hits_closes_streams_and_stops() {
    let app = spawn_app().await;
    let mut ws = app.ws("").await;
    assert_eq!(ws.next_json().await.expect("snapshot")["type"], "snapshot");
    let traffic = rhine(30.0);
    let body: String = traffic
        .hits
        .iter()
        .map(|h| String::from_utf8(line(h, &app.config)).expect("utf8"))
        .collect();
    let (status, reply) = app.post("/api/v1/hits", body).await;
    assert_eq!(status, 200);
    let accepted = reply["accepted"].as_u64().expect("accepted");
    assert_eq!(accepted, traffic.hits.len() as u64);

    let metrics = app.metrics.clone();
    app.shutdown.cancel();
    // The stream says goodbye.
    let close = loop {
        match tokio::time::timeout(DEADLINE, ws.stream.next()).await {
            Ok(Some(Ok(Message::Close(frame)))) => break frame,
            Ok(Some(Ok(_))) => continue,
            other => panic!("expected a close frame, got {other:?}"),
        }
    };
    assert_eq!(close.map(|f| f.code), Some(CloseCode::Away));
    app.stop().await;
    // Every hit the HTTP upload accepted went through the engine.
    assert_eq!(
        metrics.hits_processed.with_label_values(&["http"]).get(),
        accepted
    );
}
