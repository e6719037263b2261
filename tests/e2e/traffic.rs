//! Simulated Rhine traffic over UDP and TCP: accurate fixes and tracks on the
//! stream, and the same counts on the stream, the REST API and the metrics.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use futures_util::StreamExt;
use serde_json::Value;
use tokio_tungstenite::tungstenite::Message;

use crate::helpers::{metric, rhine, send_paced, spawn_app, wait_until, Traffic, Via};

/// Share of stream records whose error from the truth is within `k` of their own
/// reported DRMS.
fn share_within(traffic: &Traffic, records: &[&Value], k: f64) -> f64 {
    let ok = records
        .iter()
        .filter(|m| {
            let emitter = m["emitter"].as_str().expect("emitter");
            let t_ns = m["t_ns"].as_i64().expect("t_ns");
            let e = m["easting_m"].as_f64().expect("easting");
            let n = m["northing_m"].as_f64().expect("northing");
            let drms = m["drms_m"].as_f64().expect("drms");
            traffic.error_m(emitter, t_ns, e, n) <= k * drms
        })
        .count();
    ok as f64 / records.len().max(1) as f64
}

fn count_by_emitter<'a>(records: impl Iterator<Item = &'a Value>) -> BTreeMap<String, u64> {
    records.fold(BTreeMap::new(), |mut m, r| {
        *m.entry(r["emitter"].as_str().expect("emitter").to_owned())
            .or_default() += 1;
        m
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rhine_traffic_over_udp_and_tcp_gives_accurate_fixes_and_matching_counts() {
    let app = spawn_app().await;
    let traffic = rhine(120.0);
    let mut ws = app.ws("").await;
    let first = ws.next_json().await.expect("snapshot");
    assert_eq!(first["type"], "snapshot");
    assert_eq!(first["vessels"].as_array().map(Vec::len), Some(0));

    // Collect the stream while traffic is sent.
    let messages: Arc<Mutex<Vec<Value>>> = Arc::default();
    let sink = messages.clone();
    let collector = tokio::spawn(async move {
        while let Some(Ok(msg)) = ws.stream.next().await {
            if let Message::Text(t) = msg {
                let m: Value = serde_json::from_str(t.as_str()).expect("JSON");
                sink.lock().expect("lock").push(m);
            }
        }
    });

    // Two vessels over UDP, one over TCP: each emitter's hits keep their order.
    let sent = send_paced(&app, &traffic.hits, |h| {
        if h.emitter.as_str() == "E-211000002" {
            Via::Tcp
        } else {
            Via::Udp
        }
    })
    .await;
    let total = sent.udp + sent.tcp;
    assert_eq!(total, traffic.hits.len() as u64);
    assert!(sent.udp > 0 && sent.tcp > 0);
    let fixes_total = app.metrics.fixes.with_label_values(&["wls"]).get();
    assert!(
        fixes_total > total / 2,
        "{fixes_total} fixes from {total} hits"
    );

    // The stream accounts for every fix: delivered, or announced as missed.
    let accounted = |m: &Vec<Value>| -> u64 {
        m.iter()
            .map(|x| match x["type"].as_str() {
                Some("fix") => 1,
                Some("missed") => x["count"].as_u64().unwrap_or(0),
                _ => 0,
            })
            .sum()
    };
    wait_until("the stream to account for every fix", || async {
        accounted(&messages.lock().expect("lock")) >= fixes_total
    })
    .await;
    wait_until("the REST snapshot to show every fix", || async {
        let v = app.get_json("/api/v1/vessels").await;
        let n: u64 = v["vessels"]
            .as_array()
            .map(|a| a.iter().filter_map(|x| x["fixes"].as_u64()).sum())
            .unwrap_or(0);
        n == fixes_total
    })
    .await;
    let messages = messages.lock().expect("lock").clone();
    let fixes: Vec<&Value> = messages.iter().filter(|m| m["type"] == "fix").collect();
    let tracks: Vec<&Value> = messages.iter().filter(|m| m["type"] == "track").collect();
    let missed: u64 = messages
        .iter()
        .filter(|m| m["type"] == "missed")
        .filter_map(|m| m["count"].as_u64())
        .sum();
    assert!(fixes.len() as u64 <= fixes_total);

    // Accuracy against the simulated truth.
    let fix_share = share_within(&traffic, &fixes, 3.0);
    assert!(fix_share >= 0.9, "{fix_share:.3} of fixes within 3 drms");
    for f in &fixes {
        assert!(f["last_hit_t_ns"].as_i64().is_some(), "{f}");
        assert!(f["ellipse95"]["semi_major_m"].as_f64().is_some(), "{f}");
    }
    assert!(!tracks.is_empty());
    let track_share = share_within(&traffic, &tracks, 3.0);
    assert!(
        track_share >= 0.8,
        "{track_share:.3} of tracks within 3 drms"
    );
    let sog = tracks
        .iter()
        .filter(|t| t["emitter"] == "E-211000001")
        .filter_map(|t| t["sog_mps"].as_f64())
        .next_back()
        .expect("a track of the moving vessel");
    assert!((sog - 4.0).abs() < 0.5, "sog {sog} of a 4 m/s vessel");

    // REST: per-sensor hits and per-vessel fixes match what was sent and streamed.
    let sensors = app.get_json("/api/v1/sensors").await;
    let rest_per_sensor: BTreeMap<String, u64> = sensors["sensors"]
        .as_array()
        .expect("sensors")
        .iter()
        .map(|s| {
            (
                s["id"].as_str().expect("id").to_owned(),
                s["hits_total"].as_u64().expect("hits_total"),
            )
        })
        .filter(|(_, n)| *n > 0)
        .collect();
    assert_eq!(rest_per_sensor, sent.per_sensor);
    let vessels = app.get_json("/api/v1/vessels").await;
    let vessels = vessels["vessels"].as_array().expect("vessels").clone();
    assert_eq!(vessels.len(), 3);
    let rest_per_vessel: BTreeMap<String, u64> = vessels
        .iter()
        .map(|v| {
            (
                v["emitter"].as_str().expect("emitter").to_owned(),
                v["fixes"].as_u64().expect("fixes"),
            )
        })
        .collect();
    if missed == 0 {
        assert_eq!(count_by_emitter(fixes.iter().copied()), rest_per_vessel);
    }

    // Metrics: received = processed = sent per transport; nothing dropped.
    let text = app.metrics_text().await;
    let m = |series: &str| metric(&text, series);
    assert_eq!(
        m("beamfix_hits_received_total{transport=\"udp\"}"),
        sent.udp as f64
    );
    assert_eq!(
        m("beamfix_hits_received_total{transport=\"tcp\"}"),
        sent.tcp as f64
    );
    assert_eq!(
        m("beamfix_hits_processed_total{transport=\"udp\"}"),
        sent.udp as f64
    );
    assert_eq!(
        m("beamfix_hits_processed_total{transport=\"tcp\"}"),
        sent.tcp as f64
    );
    assert_eq!(
        m("beamfix_hits_rejected_total{reason=\"queue_full\",transport=\"udp\"}"),
        0.0
    );
    assert_eq!(m("beamfix_fixes_total{method=\"wls\"}"), fixes_total as f64);
    assert_eq!(
        m("beamfix_hit_to_publish_seconds_count"),
        fixes_total as f64
    );
    assert_eq!(m("beamfix_fix_drms_meters_count"), fixes_total as f64);
    wait_until("the gauges to be published", || async {
        let text = app.metrics_text().await;
        metric(&text, "beamfix_vessels_active") == 3.0
            && metric(&text, "beamfix_sensors_online") == 6.0
            && metric(&text, "beamfix_ws_clients") == 1.0
    })
    .await;

    app.stop().await;
    collector.await.expect("collector");
}

/// An engine far behind (the whole run written down one TCP connection at once,
/// a backlog of thousands of hits against shedding from 32) solves fewer
/// windows and loses no hit; the windows it solves still give accurate fixes.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_engine_that_falls_behind_sheds_solves_and_loses_no_hit() {
    use tokio::io::AsyncWriteExt;
    let app = crate::helpers::spawn_app_with(|c| {
        c.server.engine_shards = 1;
        // From 32 hits of the 65,536.
        c.server.shed_from_queue_share = 32.0 / 65_536.0;
    })
    .await;
    let traffic = rhine(600.0);
    let bytes: Vec<u8> = traffic
        .hits
        .iter()
        .flat_map(|h| crate::helpers::line(h, &app.config))
        .collect();
    let mut tcp = tokio::net::TcpStream::connect(app.addrs.tcp)
        .await
        .expect("connect");
    tcp.write_all(&bytes).await.expect("send");
    app.wait_processed(traffic.hits.len() as u64).await;
    let text = app.metrics_text().await;
    let m = |series: &str| metric(&text, series);
    let shed = m(r#"beamfix_hits_pending_total{reason="shed_under_load"}"#);
    let fixes = m(r#"beamfix_fixes_total{method="wls"}"#);
    let rejected: f64 = text
        .lines()
        .filter(|l| l.starts_with("beamfix_hits_rejected_total{"))
        .filter_map(|l| l.rsplit(' ').next()?.parse::<f64>().ok())
        .sum();
    assert_eq!(rejected, 0.0, "no hit lost or refused");
    assert!(shed > 50.0, "windows shed: {shed}");
    // At most three shed for each solved one (server.shed_max_one_in = 4).
    assert!(shed <= 3.0 * fixes + 30.0, "shed {shed}, fixes {fixes}");
    assert!(fixes > 300.0, "fixes {fixes}");
    // Caught up once the queue is empty.
    assert!(text.contains("\nbeamfix_engines_shedding 0\n"), "{text}");
    // The vessels' newest fixes are where the vessels were.
    for v in &traffic.scenario.vessels {
        let path = format!("/api/v1/vessels/{}", v.emitter.as_str());
        wait_until("the vessel in the REST view", || async {
            app.get(&path).await.0 == 200
        })
        .await;
        let fix = &app.get_json(&path).await["fix"];
        let error_m = traffic.error_m(
            v.emitter.as_str(),
            fix["t_ns"].as_i64().expect("t_ns"),
            fix["easting_m"].as_f64().expect("easting"),
            fix["northing_m"].as_f64().expect("northing"),
        );
        assert!(error_m < 5.0, "{}: {error_m} m", v.emitter.as_str());
    }
    app.stop().await;
}
