//! The REST API over a running daemon: listings, one vessel, its track, sensors,
//! GeoJSON, errors, health, and the OpenAPI document against the routes.

use std::collections::BTreeSet;

use serde_json::Value;

use crate::helpers::{rhine, send_paced, spawn_app, wait_until, TestApp, Via};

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
