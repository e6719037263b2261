//! The REST API over a running daemon: listings, one vessel, its track, sensors,
//! GeoJSON, errors, health, and the OpenAPI document against the routes.

use std::collections::BTreeSet;

use serde_json::Value;

use crate::helpers::{
    line, rhine, send_paced, spawn_app, spawn_app_with, wait_until, TestApp, Via, DEADLINE,
};

async fn app_with_traffic() -> TestApp {
    let app = spawn_app().await;
    let traffic = rhine(40.0);
    send_paced(&app, &traffic.hits, |_| Via::Udp).await;
    let fixes_total = app.metrics.fixes.with_label_values(&["wls"]).get();
    wait_until("the snapshot to show every fix", || async {
        let v = app.get_json("/api/v1/vessels").await;
        let n: u64 = v["vessels"]
            .as_array()
            .map(|a| a.iter().filter_map(|x| x["fixes"].as_u64()).sum())
            .unwrap_or(0);
        n == fixes_total
    })
    .await;
    app
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_openapi_document_lists_exactly_the_served_routes() {
    let app = app_with_traffic().await;
    let doc = app.get_json("/api/v1/openapi.json").await;
    assert_eq!(doc["openapi"], "3.1.0");
    let documented: BTreeSet<(String, String)> = doc["paths"]
        .as_object()
        .expect("paths")
        .iter()
        .flat_map(|(path, ops)| {
            ops.as_object()
                .expect("operations")
                .keys()
                .map(move |m| (m.clone(), path.clone()))
        })
        .collect();
    let served: BTreeSet<(String, String)> = beamfix::publish::ROUTES
        .iter()
        .map(|(m, p)| ((*m).to_owned(), (*p).to_owned()))
        .collect();
    assert_eq!(documented, served);
    // Every listed route is really served (no 404 without a JSON error, no 405).
    for (method, path) in beamfix::publish::ROUTES {
        let path = path.replace("{emitter}", "E-211000001");
        let url = format!("http://{}{path}", app.addrs.http);
        let client = reqwest::Client::new();
        let response = match *method {
            "get" => client.get(&url).send().await,
            "post" => client.post(&url).body("").send().await,
            other => panic!("unexpected method {other}"),
        }
        .expect("request");
        let status = response.status().as_u16();
        assert!(status != 404 && status != 405, "{method} {path}: {status}");
    }
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn vessels_tracks_and_sensors_are_served_as_json_and_geojson() {
    let app = app_with_traffic().await;
    let (status, body) = app.get("/healthz").await;
    assert_eq!((status, body.as_str()), (200, "ok"));
    assert_eq!(app.get("/readyz").await.0, 200);

    let v = app.get_json("/api/v1/vessels/E-211000003").await;
    assert_eq!(v["emitter"], "E-211000003");
    assert_eq!(v["fix"]["type"], "fix");
    assert_eq!(v["track"]["type"], "track");
    assert!(
        v["track"]["sog_mps"].as_f64().is_some_and(|s| s < 0.5),
        "{v}"
    );

    let track = app.get_json("/api/v1/vessels/E-211000001/track").await;
    let points = track["points"].as_array().expect("points");
    assert!(points.len() > 5);
    let times: Vec<i64> = points.iter().filter_map(|p| p["t_ns"].as_i64()).collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1]), "oldest first");

    let line = app
        .get_json("/api/v1/vessels/E-211000001/track?format=geojson")
        .await;
    assert_eq!(line["geometry"]["type"], "LineString");
    assert_eq!(
        line["geometry"]["coordinates"].as_array().map(Vec::len),
        Some(points.len())
    );

    let fc = app.get_json("/api/v1/vessels.geojson").await;
    assert_eq!(fc["type"], "FeatureCollection");
    let kinds: Vec<&str> = fc["features"]
        .as_array()
        .expect("features")
        .iter()
        .filter_map(|f| f["geometry"]["type"].as_str())
        .collect();
    assert_eq!(kinds.iter().filter(|k| **k == "Point").count(), 3);
    assert_eq!(kinds.iter().filter(|k| **k == "Polygon").count(), 3);
    assert_eq!(
        app.get_json("/api/v1/vessels?format=geojson").await["type"],
        "FeatureCollection"
    );

    // The anchored barge is the only vessel in a small box around it.
    let boxed = app
        .get_json("/api/v1/vessels?bbox=8.3865,49.2175,8.3880,49.2185")
        .await;
    let emitters: Vec<&str> = boxed["vessels"]
        .as_array()
        .expect("vessels")
        .iter()
        .filter_map(|v| v["emitter"].as_str())
        .collect();
    assert_eq!(emitters, vec!["E-211000003"]);

    let sensors = app.get_json("/api/v1/sensors.geojson").await;
    assert_eq!(sensors["features"].as_array().map(Vec::len), Some(6));
    let listed = app.get_json("/api/v1/sensors").await;
    let s: &Value = &listed["sensors"][0];
    assert_eq!(s["id"], "R1");
    assert_eq!(s["online"], true);

    let (status, body) = app.get("/api/v1/vessels/E-nobody").await;
    assert_eq!(status, 404);
    let err: Value = serde_json::from_str(&body).expect("JSON error");
    assert_eq!(err["error"], "no such vessel");
    assert_eq!(app.get("/api/v1/vessels?format=kml").await.0, 400);
    assert_eq!(app.get("/api/v1/vessels?bbox=1,2,3").await.0, 400);
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_snapshot_keeps_up_while_hits_keep_the_engine_busy() {
    // One engine, which takes hits before snapshot steps; under hits that
    // never leave its queue empty it must still take a step now and then, or
    // the REST view would stand still until the load eased.
    let app = spawn_app_with(|c| {
        c.server.engine_shards = 1;
        c.server.snapshot_interval = std::time::Duration::from_millis(20);
    })
    .await;
    // Two minutes of the Rhine under 15 sets of emitter ids, posted at once:
    // seconds of solving for an unoptimised build, each emitter within its
    // burst allowance.
    let traffic = rhine(120.0);
    let mut body = String::new();
    let copies = 15;
    for hit in &traffic.hits {
        for copy in 0..copies {
            let mut h = hit.clone();
            h.emitter =
                beamfix::model::EmitterId::new(&format!("{}-c{copy}", hit.emitter.as_str()));
            body.push_str(std::str::from_utf8(&line(&h, &app.config)).expect("UTF-8"));
        }
    }
    let total = (traffic.hits.len() * copies) as u64;
    // Hits handled when the snapshot first showed a fixed vessel, read after
    // the snapshot, so that the count is not too low; polled while the post
    // is under way.
    let first_shown = async {
        let deadline = tokio::time::Instant::now() + DEADLINE;
        loop {
            let v = app.get_json("/api/v1/vessels").await;
            let processed = app.processed();
            let fixed = v["vessels"]
                .as_array()
                .is_some_and(|a| a.iter().any(|x| x["fixes"].as_u64().unwrap_or(0) > 0));
            if fixed {
                break processed;
            }
            assert!(
                processed < total,
                "every hit was handled before the snapshot showed one fix"
            );
            assert!(
                tokio::time::Instant::now() < deadline,
                "no fix in the snapshot after {processed} of {total} hits"
            );
            tokio::time::sleep(std::time::Duration::from_millis(5)).await;
        }
    };
    let ((status, _), processed) = tokio::join!(app.post("/api/v1/hits", body), first_shown);
    assert!(
        processed < total / 2,
        "the snapshot first showed a vessel after {processed} of {total} hits were handled"
    );
    assert_eq!(status, 200);
    app.wait_processed(total).await;
    app.stop().await;
}
