//! Bad lines, unknown sensors and a sensor with a wrong clock, over every
//! transport: counted by reason, and harmless to the daemon and to every vessel.

use tokio::io::AsyncWriteExt;
use tokio::net::{TcpStream, UdpSocket};

use crate::helpers::{
    line, metric, rhine, send_paced, send_paced_on, spawn_app_with, wait_until, Via,
};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_lines_and_unknown_sensors_are_counted_and_harm_no_vessel() {
    // Unsigned lines reach the JSON decoder here (the good ones are signed).
    let app = spawn_app_with(|c| c.auth.allow_unauthenticated = true).await;
    let traffic = rhine(80.0);
    let (before, after) = traffic.hits.split_at(traffic.hits.len() / 2);
    let (by_http, after) = after.split_at(20);
    let sent_before = send_paced(&app, before, |_| Via::Udp).await;
    let fixes_before = app.metrics.fixes.with_label_values(&["wls"]).get();
    assert!(fixes_before > 0);

    let long_line = format!(
        r#"{{"sensor":"R1","emitter":"E-211000001","t_ns":1,"pad":"{}"}}"#,
        "x".repeat(2000)
    );
    let unknown = r#"{"sensor":"R99","emitter":"E-211000001","t_ns":1}"#;
    let mut future = before[before.len() - 1].clone();
    future.t_ns += 3_600_000_000_000;
    let future_line = String::from_utf8(line(&future, &app.config)).expect("utf8");

    // UDP: one datagram of bad lines; one of invalid UTF-8; one hit an hour ahead.
    let udp = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let datagram = format!("not json\n{unknown}\n{long_line}\n{{\"sensor\":\"R1\"}}\n");
    udp.send_to(datagram.as_bytes(), app.addrs.udp)
        .await
        .expect("send");
    udp.send_to(&[0xff, 0xfe, b'{', b'\n'], app.addrs.udp)
        .await
        .expect("send");
    udp.send_to(future_line.as_bytes(), app.addrs.udp)
        .await
        .expect("send");

    // TCP: garbage, an unknown sensor and a 5000-byte line without a newline for
    // a long time, then good traffic on the same connection.
    let mut tcp = TcpStream::connect(app.addrs.tcp).await.expect("connect");
    tcp.write_all(format!("garbage\n{unknown}\n").as_bytes())
        .await
        .expect("write");
    tcp.write_all(&vec![b'{'; 5000]).await.expect("write");
    tcp.write_all(b"\n").await.expect("write");

    // HTTP: only bad lines is a 400 with counts; good lines are accepted.
    let (status, reply) = app.post("/api/v1/hits", format!("nope\n{unknown}\n")).await;
    assert_eq!(status, 400);
    assert_eq!(reply["accepted"], 0);
    assert_eq!(reply["rejected"], 2);
    assert_eq!(reply["rejected_by_reason"]["unknown_sensor"], 1);
    let body: String = by_http
        .iter()
        .map(|h| String::from_utf8(line(h, &app.config)).expect("utf8"))
        .collect();
    let (status, reply) = app.post("/api/v1/hits", body).await;
    assert_eq!(status, 200, "{reply}");
    assert_eq!(reply["accepted"], by_http.len());
    assert_eq!(reply["rejected"], 0);

    let rejected = |transport: &str, reason: &str| {
        app.metrics
            .hits_rejected
            .with_label_values(&[transport, reason])
            .get()
    };
    wait_until("every bad line to be counted", || async {
        rejected("udp", "malformed") == 2
            && rejected("udp", "unknown_sensor") == 1
            && rejected("udp", "too_long") == 1
            && rejected("udp", "not_utf8") == 1
            && rejected("udp", "ahead_of_clock") == 1
            && rejected("tcp", "malformed") == 1
            && rejected("tcp", "unknown_sensor") == 1
            && rejected("tcp", "too_long") == 1
            && rejected("http", "malformed") == 1
            && rejected("http", "unknown_sensor") == 1
    })
    .await;

    // The vessels go on: the rest of the traffic, partly over the TCP connection
    // that sent garbage, still gives fixes for every vessel.
    let sent_after = send_paced_on(
        &app,
        after,
        |h| {
            if h.emitter.as_str() == "E-211000002" {
                Via::Tcp
            } else {
                Via::Udp
            }
        },
        &mut tcp,
    )
    .await;
    let fixes_after = app.metrics.fixes.with_label_values(&["wls"]).get();
    assert!(
        fixes_after - fixes_before > (after.len() as u64) / 2,
        "{} fixes from {} hits after the bad input",
        fixes_after - fixes_before,
        after.len()
    );
    wait_until("every vessel to have fixes since the bad input", || async {
        let v = app.get_json("/api/v1/vessels").await;
        v["vessels"].as_array().is_some_and(|a| {
            a.len() == 3
                && a.iter().all(|x| {
                    x["track"]["updates"].as_u64().unwrap_or(0) > 0 && x["track"]["stale"] == false
                })
        })
    })
    .await;
    let (status, _) = app.get("/readyz").await;
    assert_eq!(status, 200);

    // Only decodable hits reach the sensors' counts: the good ones, and the one
    // from a sensor with a wrong clock (which shows as its newest hit time).
    let good = sent_before.udp + sent_after.udp + sent_after.tcp + by_http.len() as u64;
    wait_until("the sensors to count every decodable hit", || async {
        let sensors = app.get_json("/api/v1/sensors").await;
        let total: u64 = sensors["sensors"]
            .as_array()
            .expect("sensors")
            .iter()
            .filter_map(|s| s["hits_total"].as_u64())
            .sum();
        total == good + 1
    })
    .await;
    let text = app.metrics_text().await;
    assert_eq!(
        metric(
            &text,
            "beamfix_hits_rejected_total{reason=\"malformed\",transport=\"udp\"}"
        ),
        2.0
    );
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tcp_connections_beyond_the_limit_or_idle_too_long_are_closed() {
    use tokio::io::AsyncReadExt;
    let app = spawn_app_with(|c| {
        c.server.tcp_max_connections = 1;
        c.server.tcp_idle_timeout = std::time::Duration::from_secs(1);
    })
    .await;
    let mut first = TcpStream::connect(app.addrs.tcp).await.expect("connect");
    wait_until("the first connection to be served", || async {
        app.metrics.tcp_connections.get() == 1
    })
    .await;
    // The second is accepted and closed at once: it reads end-of-stream.
    let mut second = TcpStream::connect(app.addrs.tcp).await.expect("connect");
    let mut buf = [0_u8; 1];
    let n = tokio::time::timeout(crate::helpers::DEADLINE, second.read(&mut buf))
        .await
        .expect("closed within the deadline")
        .unwrap_or(0);
    assert_eq!(n, 0);
    assert_eq!(app.metrics.tcp_connections_rejected.get(), 1);
    // The first, silent past the idle timeout, is closed too.
    let n = tokio::time::timeout(crate::helpers::DEADLINE, first.read(&mut buf))
        .await
        .expect("closed within the deadline")
        .unwrap_or(0);
    assert_eq!(n, 0);
    wait_until("the idle connection to be counted closed", || async {
        app.metrics.tcp_connections.get() == 0
    })
    .await;
    app.stop().await;
}
