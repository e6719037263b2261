//! The stream's subscriptions, and its behaviour with a client that stops
//! reading: dropped after the stall bound, while the engine and other clients go
//! on unaffected.

use std::sync::{Arc, Mutex};

use serde_json::Value;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::Message;

use crate::helpers::{rhine, send_paced, spawn_app, spawn_app_with, wait_until, Via, WsClient};
use futures_util::StreamExt;

/// Reads messages until `until` holds for one (returning all read).
async fn read_until(ws: &mut WsClient, until: impl Fn(&Value) -> bool) -> Vec<Value> {
    let mut seen = Vec::new();
    while let Some(m) = ws.next_json().await {
        let stop = until(&m);
        seen.push(m);
        if stop {
            break;
        }
    }
    seen
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_gets_only_the_emitters_and_area_it_subscribed_to() {
    let app = spawn_app().await;
    let mut by_emitter = app.ws("?emitters=E-211000001").await;
    // A box around the anchored barge only.
    let mut by_box = app.ws("?bbox=8.3865,49.2175,8.3880,49.2185").await;
    assert_eq!(
        by_emitter.next_json().await.expect("snapshot")["type"],
        "snapshot"
    );
    assert_eq!(
        by_box.next_json().await.expect("snapshot")["type"],
        "snapshot"
    );
    let traffic = rhine(40.0);
    send_paced(&app, &traffic.hits, |_| Via::Udp).await;
    let fixes_of =
        |e: &str| app.metrics.fixes.with_label_values(&["wls"]).get() > 0 && !e.is_empty();
    assert!(fixes_of("any"));

    // Read until a message of a later part of the traffic has arrived.
    let last_t = traffic.hits.last().map_or(0, |h| h.t_ns) - 10_000_000_000;
    let later = |m: &Value| m["t_ns"].as_i64().is_some_and(|t| t > last_t);
    let got = read_until(&mut by_emitter, later).await;
    assert!(got.iter().any(|m| m["type"] == "fix"));
    assert!(got.iter().any(|m| m["type"] == "track"));
    assert!(got
        .iter()
        .filter(|m| m["type"] == "fix" || m["type"] == "track")
        .all(|m| m["emitter"] == "E-211000001"));
    let got = read_until(&mut by_box, later).await;
    assert!(got
        .iter()
        .filter(|m| m["type"] == "fix" || m["type"] == "track")
        .all(|m| m["emitter"] == "E-211000003"));

    // A subscribe message switches the filter and answers with a fresh snapshot
    // (of the REST view: wait until that has every vessel).
    wait_until("three vessels in the REST view", || async {
        let v = app.get_json("/api/v1/vessels").await;
        v["vessels"].as_array().map(Vec::len) == Some(3)
    })
    .await;
    by_emitter
        .send_text(r#"{"type":"subscribe","emitters":["E-211000002"]}"#)
        .await;
    let got = read_until(&mut by_emitter, |m| m["type"] == "snapshot").await;
    let snapshot = got.last().expect("snapshot");
    let vessels = snapshot["vessels"].as_array().expect("vessels");
    assert_eq!(vessels.len(), 1);
    assert_eq!(vessels[0]["emitter"], "E-211000002");
    // A malformed one is answered with an error, and the stream goes on.
    by_emitter
        .send_text(r#"{"type":"subscribe","bbox":[1]}"#)
        .await;
    let got = read_until(&mut by_emitter, |m| m["type"] == "error").await;
    assert_eq!(got.last().map(|m| m["type"].clone()), Some("error".into()));
    app.stop().await;
}

/// A WebSocket client whose kernel receive buffer is tiny, so that when it does
/// not read the daemon's socket writes block quickly.
async fn tiny_buffer_client(addr: std::net::SocketAddr) -> WsClient {
    let socket = tokio::net::TcpSocket::new_v4().expect("socket");
    socket.set_recv_buffer_size(4096).expect("SO_RCVBUF");
    let stream = socket.connect(addr).await.expect("connect");
    let url = format!("ws://{addr}/api/v1/stream");
    let (stream, _) =
        tokio_tungstenite::client_async(url, tokio_tungstenite::MaybeTlsStream::Plain(stream))
            .await
            .expect("handshake");
    WsClient { stream }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_stops_reading_is_dropped_and_stalls_nobody() {
    let app = spawn_app_with(|c| {
        c.server.ws_max_stall = std::time::Duration::from_millis(300);
        c.server.ws_send_queue_messages = 1;
        // The fast paper method makes the large volume this test needs cheap.
        c.solver.method = beamfix::config::Method::Paper;
        // Two hours of traffic, ending now: its first hits are two hours old.
        c.limits.max_clock_behind_ns = 3 * 3_600_000_000_000;
    })
    .await;
    let mut slow = tiny_buffer_client(app.addrs.http).await;
    let mut fast = app.ws("").await;
    assert_eq!(
        fast.next_json().await.expect("snapshot")["type"],
        "snapshot"
    );
    let fast_messages: Arc<Mutex<Vec<Value>>> = Arc::default();
    let sink = fast_messages.clone();
    let reader = tokio::spawn(async move {
        while let Some(Ok(msg)) = fast.stream.next().await {
            if let Message::Text(t) = msg {
                let m: Value = serde_json::from_str(t.as_str()).expect("JSON");
                sink.lock().expect("lock").push(m);
            }
        }
    });

    // Far more stream traffic than the slow client's socket buffers can hold.
    let traffic = rhine(7200.0);
    let sent = send_paced(&app, &traffic.hits, |_| Via::Udp).await;
    assert_eq!(
        sent.udp,
        traffic.hits.len() as u64,
        "the engine took every hit"
    );
    let too_slow = || {
        app.metrics
            .ws_disconnects
            .with_label_values(&["too_slow"])
            .get()
    };
    wait_until("the slow client to be dropped", || async {
        too_slow() == 1
    })
    .await;

    // The fast client got every fix, or was told what it missed.
    let fixes_total = app.metrics.fixes.with_label_values(&["paper"]).get();
    wait_until("the fast client to account for every fix", || async {
        let m = fast_messages.lock().expect("lock");
        let n: u64 = m
            .iter()
            .map(|x| match x["type"].as_str() {
                Some("fix") => 1,
                Some("missed") => x["count"].as_u64().unwrap_or(0),
                _ => 0,
            })
            .sum();
        n >= fixes_total
    })
    .await;

    // The slow client, reading at last, finds what its buffers held, then the end
    // of a dropped connection (a close frame could not reach it past them).
    let mut buffered = 0;
    loop {
        let next = tokio::time::timeout(crate::helpers::DEADLINE, slow.stream.next())
            .await
            .expect("the dropped connection ends");
        match next {
            Some(Ok(Message::Text(_))) => buffered += 1,
            Some(Ok(Message::Close(frame))) => {
                assert_eq!(frame.map(|f| f.code), Some(CloseCode::Policy));
                break;
            }
            Some(Ok(_)) => {}
            None | Some(Err(_)) => break,
        }
    }
    assert!(buffered > 0, "it had been sent messages before it stalled");
    app.stop().await;
    reader.await.expect("reader");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_falls_behind_the_fan_out_is_told_and_resynchronised() {
    // A fan-out of one message: every burst of fixes laps the client's task.
    let app = spawn_app_with(|c| c.server.ws_broadcast_capacity = 1).await;
    let mut ws = app.ws("").await;
    assert_eq!(ws.next_json().await.expect("snapshot")["type"], "snapshot");
    let traffic = rhine(120.0);
    send_paced(&app, &traffic.hits, |_| Via::Udp).await;
    let lagged = app
        .metrics
        .ws_dropped_messages
        .with_label_values(&["lagged"])
        .get();
    assert!(lagged > 0, "the client lagged");
    // The client hears how much it lost, then gets a fresh snapshot.
    let got = read_until(&mut ws, |m| {
        m["type"] == "missed" && m["reason"] == "lagged"
    })
    .await;
    let marker = got.last().expect("a marker");
    assert!(marker["count"].as_u64().is_some_and(|n| n > 0));
    // The snapshot is the REST view (as of its last refresh), so early in the
    // traffic it may still be empty; it must come next all the same.
    let next = ws.next_json().await.expect("a message after the marker");
    let next = if next["type"] == "missed" {
        ws.next_json().await.expect("a message after the markers")
    } else {
        next
    };
    assert_eq!(next["type"], "snapshot", "{next}");
    assert!(next["vessels"].is_array());
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clients_beyond_the_limit_are_refused_with_503() {
    let app = spawn_app_with(|c| c.server.ws_max_clients = 1).await;
    let mut first = app.ws("").await;
    assert_eq!(
        first.next_json().await.expect("snapshot")["type"],
        "snapshot"
    );
    let url = format!("ws://{}/api/v1/stream", app.addrs.http);
    match tokio_tungstenite::connect_async(url).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(response)) => {
            assert_eq!(response.status().as_u16(), 503);
        }
        other => panic!("expected a 503 refusal, got {other:?}"),
    }
    let refused = app
        .metrics
        .ws_disconnects
        .with_label_values(&["refused"])
        .get();
    assert_eq!(refused, 1);
    app.stop().await;
}
