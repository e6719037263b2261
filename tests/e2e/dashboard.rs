//! The operator dashboard's routes: the page and its assets from the binary, the
//! reference overlay (none, projected, or unreadable), and the UTM positions of
//! sensors the page draws.

use crate::helpers::{spawn_app, spawn_app_with, wait_until};

async fn fetch(url: &str) -> (u16, String, String) {
    let r = reqwest::get(url).await.expect("GET");
    let status = r.status().as_u16();
    let content_type = r
        .headers()
        .get("content-type")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_owned();
    (status, content_type, r.text().await.expect("body"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_page_and_its_assets_are_served_from_the_binary() {
    let app = spawn_app().await;
    let base = format!("http://{}", app.addrs.http);
    let (status, kind, page) = fetch(&format!("{base}/")).await;
    assert_eq!((status, kind.as_str()), (200, "text/html; charset=utf-8"));
    assert!(page.contains("<canvas id=\"plan\""), "{page}");
    // Relative references only: nothing from another host, and the page works
    // under a proxy prefix.
    assert!(page.contains("src=\"dashboard/app.js\""));
    assert!(page.contains("href=\"dashboard/style.css\""));
    assert!(!page.contains("http://") && !page.contains("https://"));
    let (status, kind, script) = fetch(&format!("{base}/dashboard/app.js")).await;
    assert_eq!(
        (status, kind.as_str()),
        (200, "text/javascript; charset=utf-8")
    );
    assert!(script.contains("api/v1/stream") && script.contains("api/v1/sensors"));
    assert!(!script.contains("http://") && !script.contains("https://"));
    let (status, kind, _) = fetch(&format!("{base}/dashboard/style.css")).await;
    assert_eq!((status, kind.as_str()), (200, "text/css; charset=utf-8"));
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_an_overlay_configured_the_overlay_is_empty() {
    let app = spawn_app().await;
    let overlay = app.get_json("/api/v1/overlay.json").await;
    assert_eq!(overlay["type"], "FeatureCollection");
    assert_eq!(overlay["utm_zone"], "32U");
    assert_eq!(overlay["features"].as_array().map(Vec::len), Some(0));
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_configured_overlay_is_served_in_utm_metres_and_a_broken_one_is_a_503() {
    let dir = std::env::temp_dir().join(format!("beamfix-overlay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let good = dir.join("fairway.geojson");
    std::fs::write(
        &good,
        r#"{"type":"FeatureCollection","features":[{"type":"Feature","properties":{"name":"fairway"},
            "geometry":{"type":"LineString","coordinates":[[8.3850,49.2100],[8.3855,49.2300]]}}]}"#,
    )
    .expect("write overlay");
    let path = good.clone();
    let app = spawn_app_with(move |c| c.dashboard.overlay_geojson_path = Some(path)).await;
    let overlay = app.get_json("/api/v1/overlay.json").await;
    let (e, n) = app
        .config
        .network
        .frame
        .to_plane(49.2100, 8.3850)
        .expect("plane");
    let first = &overlay["features"][0]["geometry"]["coordinates"][0];
    assert!(
        (first[0].as_f64().unwrap_or(0.0) - e).abs() < 0.01,
        "{overlay}"
    );
    assert!(
        (first[1].as_f64().unwrap_or(0.0) - n).abs() < 0.01,
        "{overlay}"
    );
    assert_eq!(overlay["features"][0]["properties"]["name"], "fairway");
    // A file broken while the daemon runs: 503, and the daemon goes on.
    std::fs::write(&good, "{\"type\":\"FeatureCollection\"").expect("break overlay");
    let (status, body) = app.get("/api/v1/overlay.json").await;
    assert_eq!(status, 503, "{body}");
    assert!(body.contains("overlay unreadable"), "{body}");
    assert!(
        !body.contains("fairway.geojson"),
        "no paths to clients: {body}"
    );
    assert_eq!(app.get("/healthz").await.0, 200);
    app.stop().await;
    let _ = std::fs::remove_dir_all(dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sensors_carry_the_utm_positions_the_page_draws() {
    let app = spawn_app().await;
    // The list comes from the engine's first snapshot.
    wait_until("the sensors listed", || async {
        app.get_json("/api/v1/sensors").await["sensors"]
            .as_array()
            .is_some_and(|s| !s.is_empty())
    })
    .await;
    let body = app.get_json("/api/v1/sensors").await;
    let sensors = body["sensors"].as_array().expect("sensors");
    assert_eq!(sensors.len(), app.config.network.len());
    for s in sensors {
        let lat = s["lat"].as_f64().expect("lat");
        let lon = s["lon"].as_f64().expect("lon");
        let (e, n) = app.config.network.frame.to_plane(lat, lon).expect("plane");
        assert_eq!(s["utm_zone"], "32U");
        assert!(
            (s["easting_m"].as_f64().expect("e") - e).abs() < 1e-3,
            "{s}"
        );
        assert!(
            (s["northing_m"].as_f64().expect("n") - n).abs() < 1e-3,
            "{s}"
        );
    }
    app.stop().await;
}
