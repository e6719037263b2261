//! The dashboard in a real browser: `beamfix demo` runs on loopback ports,
//! headless Chromium, driven through chromedriver's WebDriver protocol, loads the
//! page, and the test checks that the demo's vessels, their 95 % ellipses and the
//! sensors are drawn (counted by the page and found as coloured pixels on its
//! canvas) and that they move as the stream delivers; it saves a screenshot.
//!
//! Without Chromium and chromedriver (`apt-get install chromium chromium-driver`)
//! the test says loudly that it skipped, unless `BEAMFIX_REQUIRE_BROWSER=1` (CI
//! sets it), which makes a missing browser a failure. `BEAMFIX_CHROMIUM` and
//! `BEAMFIX_CHROMEDRIVER` name other binaries; `BEAMFIX_SCREENSHOT` another
//! screenshot path.

use std::io::{BufRead, BufReader, Write};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use base64::Engine as _;
use serde_json::{json, Value};

/// Longest any single wait may take before the test fails.
const DEADLINE: Duration = Duration::from_secs(90);

/// Flags without which Chromium hangs or phones home on a closed network.
const CHROMIUM_FLAGS: &[&str] = &[
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--window-size=1400,860",
    "--hide-scrollbars",
];

/// A child process killed when the test ends, however it ends.
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A directory removed when the test ends, however it ends.
struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Ends a WebDriver session, and with it the browser, when the test ends
/// however it ends (a panic included): killing chromedriver alone would leave
/// Chromium running. Plain blocking HTTP, as `Drop` cannot await.
struct SessionGuard {
    port: u16,
    session: String,
}

impl Drop for SessionGuard {
    fn drop(&mut self) {
        use std::io::Read;
        let Ok(mut stream) = std::net::TcpStream::connect(("127.0.0.1", self.port)) else {
            return;
        };
        let _ = stream.set_read_timeout(Some(Duration::from_secs(10)));
        let request = format!(
            "DELETE /session/{} HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n",
            self.session, self.port
        );
        if stream.write_all(request.as_bytes()).is_ok() {
            let mut answer = Vec::new();
            let _ = stream.read_to_end(&mut answer);
        }
    }
}

fn find_binary(env: &str, candidates: &[&str]) -> Option<PathBuf> {
    if let Some(p) = std::env::var_os(env) {
        let p = PathBuf::from(p);
        return p.exists().then_some(p);
    }
    let path = std::env::var_os("PATH").unwrap_or_default();
    for name in candidates {
        let p = Path::new(name);
        if p.is_absolute() {
            if p.exists() {
                return Some(p.to_owned());
            }
            continue;
        }
        for dir in std::env::split_paths(&path) {
            let full = dir.join(name);
            if full.exists() {
                return Some(full);
            }
        }
    }
    None
}

/// A fairway for the overlay layer: the two banks of the stretch of river the
/// demo's sensors watch, as drawn for this test (not surveyed).
const FAIRWAY_GEOJSON: &str = r#"{"type":"FeatureCollection","features":[
 {"type":"Feature","properties":{"name":"west bank"},"geometry":{"type":"LineString",
  "coordinates":[[8.3829,49.2080],[8.3831,49.2150],[8.3829,49.2220],[8.3832,49.2300]]}},
 {"type":"Feature","properties":{"name":"east bank"},"geometry":{"type":"LineString",
  "coordinates":[[8.3884,49.2080],[8.3882,49.2150],[8.3885,49.2220],[8.3881,49.2300]]}}]}"#;

/// Starts `beamfix demo` on port 0 everywhere, with `overlay` as its dashboard
/// overlay (through the environment, as an operator would set it); returns it
/// and its HTTP address, read from its JSON log (which a thread keeps draining).
fn start_demo(overlay: &Path) -> (Killed, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_beamfix"))
        .args(["--log-json", "demo"])
        .args(["--udp", "127.0.0.1:0", "--tcp", "127.0.0.1:0"])
        .args(["--http", "127.0.0.1:0", "--metrics", "127.0.0.1:0"])
        .env("BEAMFIX_LOG", "info")
        .env("BEAMFIX_DASHBOARD__OVERLAY_GEOJSON_PATH", overlay)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start beamfix demo");
    let stderr = child.stderr.take().expect("stderr");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut tx = Some(tx);
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let v: Value = serde_json::from_str(&line).unwrap_or(Value::Null);
            if v["fields"]["message"] == "listening" {
                if let (Some(tx), Some(http)) = (tx.take(), v["fields"]["http"].as_str()) {
                    let _ = tx.send(http.to_owned());
                }
            }
        }
    });
    let demo = Killed(child);
    let http = rx
        .recv_timeout(DEADLINE)
        .expect("the demo logs its listening addresses");
    (demo, http)
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// A WebDriver session (W3C protocol, plain JSON over HTTP).
struct Browser {
    http: reqwest::Client,
    base: String,
    session: String,
}

impl Browser {
    async fn call(&self, method: reqwest::Method, path: &str, body: Option<Value>) -> Value {
        let url = format!("{}/session/{}{path}", self.base, self.session);
        call(&self.http, method, &url, body).await
    }

    async fn script(&self, script: &str) -> Value {
        let body = json!({"script": script, "args": []});
        self.call(reqwest::Method::POST, "/execute/sync", Some(body))
            .await
            .get_mut("value")
            .map(Value::take)
            .unwrap_or(Value::Null)
    }

    /// The page's own summary of what it has and what it drew.
    async fn summary(&self) -> Value {
        self.script("return window.beamfixDashboard ? window.beamfixDashboard.summary() : null")
            .await
    }

    /// Polls the page's summary until `check` holds, failing after [`DEADLINE`].
    async fn wait_for(&self, what: &str, check: impl Fn(&Value) -> bool) -> Value {
        let deadline = tokio::time::Instant::now() + DEADLINE;
        loop {
            let s = self.summary().await;
            if check(&s) {
                return s;
            }
            assert!(
                tokio::time::Instant::now() < deadline,
                "timed out waiting for {what}; the page reports {s}"
            );
            tokio::time::sleep(Duration::from_millis(250)).await;
        }
    }
}

async fn call(
    http: &reqwest::Client,
    method: reqwest::Method,
    url: &str,
    body: Option<Value>,
) -> Value {
    let mut request = http.request(method.clone(), url);
    if let Some(body) = body {
        request = request
            .header("content-type", "application/json")
            .body(body.to_string());
    }
    let response = request.send().await.expect("WebDriver request");
    let status = response.status();
    let text = response.text().await.expect("WebDriver answer");
    assert!(status.is_success(), "{method} {url}: {status}: {text}");
    serde_json::from_str(&text).expect("WebDriver JSON")
}

/// Counts canvas pixels near each of the page's vessel, ellipse and sensor
/// colours, so "drawn" means on screen, not only counted.
const PIXEL_COUNT_JS: &str = r#"
const c = document.getElementById("plan");
const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
const near = (i, r, g, b) => Math.abs(d[i] - r) + Math.abs(d[i + 1] - g) + Math.abs(d[i + 2] - b) < 40;
let vessel = 0, ellipse = 0, sensorOk = 0, coverage = 0, overlay = 0;
for (let i = 0; i < d.length; i += 4) {
  if (d[i] > 100 && d[i + 1] < 60 && d[i + 2] > 100) coverage++;
  else if (near(i, 0xff, 0xd2, 0x4a)) vessel++;
  else if (near(i, 0x4a, 0xa8, 0xff)) ellipse++;
  else if (near(i, 0x3e, 0xcf, 0x6e)) sensorOk++;
  else if (near(i, 0x4f, 0x6f, 0x8c)) overlay++;
}
return {vessel, ellipse, sensorOk, coverage, overlay, width: c.width, height: c.height};
"#;

/// Makes the page's `fetch` answer the coverage request with an 8x8 magenta
/// PNG spanning 200 m around the view's centre, turns labels off, and reloads
/// the layer.
const COVERAGE_STUB_JS: &str = r##"
const s = window.beamfixDashboard.summary();
const [e, n] = s.viewCentreUtmM;
const extent = [e - 100, n - 100, e + 100, n + 100].join(",");
const raster = document.createElement("canvas");
raster.width = 8; raster.height = 8;
const g = raster.getContext("2d");
g.fillStyle = "#ff00ff"; g.fillRect(0, 0, 8, 8);
const realFetch = window.fetch.bind(window);
window.fetch = async (url, options) => {
  if (String(url).includes("coverage.png")) {
    const blob = await new Promise((done) => raster.toBlob(done, "image/png"));
    return new Response(blob, {status: 200,
      headers: {"Content-Type": "image/png", "X-Beamfix-Extent-Utm-M": extent}});
  }
  return realFetch(url, options);
};
document.getElementById("show-coverage").checked = true;
// Labels' dark boxes would hide part of the square.
document.getElementById("show-labels").checked = false;
window.beamfixDashboard.reloadCoverage();
return extent;
"##;

fn number(v: &Value, pointer: &str) -> f64 {
    v.pointer(pointer).and_then(Value::as_f64).unwrap_or(-1.0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_draws_the_demos_vessels_ellipses_and_sensors_and_follows_them() {
    let required = std::env::var("BEAMFIX_REQUIRE_BROWSER").is_ok_and(|v| v == "1");
    let chromium = find_binary(
        "BEAMFIX_CHROMIUM",
        &[
            "/usr/bin/chromium",
            "chromium",
            "chromium-browser",
            "google-chrome",
        ],
    );
    let driver = find_binary(
        "BEAMFIX_CHROMEDRIVER",
        &["/usr/bin/chromedriver", "chromedriver"],
    );
    let (Some(chromium), Some(driver)) = (chromium, driver) else {
        assert!(
            !required,
            "BEAMFIX_REQUIRE_BROWSER=1 but chromium or chromedriver is missing \
             (apt-get install chromium chromium-driver)"
        );
        // Straight to the process's stderr: the test harness captures eprintln!
        // of passing tests, and this notice must be seen.
        let _ = writeln!(
            std::io::stderr(),
            "\n\n**********************************************************************\n\
             SKIPPED the dashboard browser test: chromium and chromedriver not found\n\
             (apt-get install chromium chromium-driver, or set BEAMFIX_CHROMIUM and\n\
             BEAMFIX_CHROMEDRIVER). CI sets BEAMFIX_REQUIRE_BROWSER=1 and runs it.\n\
             **********************************************************************\n"
        );
        return;
    };

    let scratch =
        Scratch(std::env::temp_dir().join(format!("beamfix-browser-test-{}", std::process::id())));
    std::fs::create_dir_all(&scratch.0).expect("a temporary directory");
    let overlay = scratch.0.join("fairway.geojson");
    std::fs::write(&overlay, FAIRWAY_GEOJSON).expect("write the overlay");
    let (_demo, http_addr) = start_demo(&overlay);
    let page = format!("http://{http_addr}/");
    let port = free_port();
    let _driver = Killed(
        Command::new(&driver)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start chromedriver"),
    );
    let http = reqwest::Client::new();
    let base = format!("http://127.0.0.1:{port}");
    let deadline = tokio::time::Instant::now() + DEADLINE;
    loop {
        let ready = match http.get(format!("{base}/status")).send().await {
            Ok(r) => r
                .text()
                .await
                .unwrap_or_default()
                .contains("\"ready\":true"),
            Err(_) => false,
        };
        if ready {
            break;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "chromedriver did not start"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }

    let profile = scratch.0.join("chromium");
    let mut args: Vec<String> = CHROMIUM_FLAGS.iter().map(|s| (*s).to_owned()).collect();
    args.push(format!("--user-data-dir={}", profile.display()));
    let capabilities = json!({"capabilities": {"alwaysMatch": {
        "browserName": "chrome",
        "goog:chromeOptions": {"binary": chromium, "args": args},
    }}});
    let created = call(
        &http,
        reqwest::Method::POST,
        &format!("{base}/session"),
        Some(capabilities),
    )
    .await;
    let session = created["value"]["sessionId"]
        .as_str()
        .expect("a session id")
        .to_owned();
    let _session = SessionGuard {
        port,
        session: session.clone(),
    };
    let browser = Browser {
        http: http.clone(),
        base: base.clone(),
        session,
    };
    browser
        .call(reqwest::Method::POST, "/url", Some(json!({"url": page})))
        .await;

    // The demo's three vessels, each with its ellipse, and its six sensors.
    let first = browser
        .wait_for(
            "the demo's vessels, ellipses and sensors on the page",
            |s| {
                s["connection"] == "live"
                    && number(s, "/drawn/vessels") >= 3.0
                    && number(s, "/drawn/ellipses") >= 3.0
                    && number(s, "/drawn/sensors") >= 6.0
                    && number(s, "/sensorsOnline") >= 1.0
                    && number(s, "/drawn/overlay") >= 2.0
            },
        )
        .await;
    let rest: Value = serde_json::from_str(
        &http
            .get(format!("http://{http_addr}/api/v1/vessels"))
            .send()
            .await
            .expect("GET vessels")
            .text()
            .await
            .expect("body"),
    )
    .expect("JSON");
    let listed: Vec<&str> = rest["vessels"]
        .as_array()
        .expect("vessels")
        .iter()
        .filter_map(|v| v["emitter"].as_str())
        .collect();
    for emitter in &listed {
        assert!(
            first["emitters"]
                .as_array()
                .is_some_and(|e| e.iter().any(|x| x == emitter)),
            "{emitter} is served by REST but not on the page: {first}"
        );
    }
    assert_eq!(first["zone"], "32U", "{first}");
    assert_eq!(first["overlay"], "shown", "{first}");
    // The daemon serves the live coverage map; the page loads it (a debug build
    // renders it in a few seconds) and the toggle knows.
    let settled = browser
        .wait_for("the coverage layer to load or fail", |s| {
            s["coverage"] != "checking"
        })
        .await;
    assert_eq!(settled["coverage"], "loaded", "{settled}");

    // They update: newer data, more messages, more frames, and a moving vessel
    // (the demo's E-211000001 and E-211000002 are under way) moved.
    browser
        .wait_for("the vessels to move on the page", |s| {
            let moved = ["E-211000001", "E-211000002"].iter().all(|e| {
                let before = &first["positions"][e];
                let now = &s["positions"][e];
                let d = (number(now, "/0") - number(before, "/0"))
                    .hypot(number(now, "/1") - number(before, "/1"));
                before.is_array() && now.is_array() && d > 5.0
            });
            number(s, "/latestTNs") > number(&first, "/latestTNs")
                && number(s, "/messages") > number(&first, "/messages")
                && number(s, "/frames") > number(&first, "/frames")
                && number(s, "/drawn/trackPoints") >= 5.0
                && moved
        })
        .await;

    // The demo's ellipses are centimetres across, under a pixel at network
    // scale: magnified (the page says so on the canvas), they must show.
    browser
        .script(
            "const s = document.getElementById('ellipse-scale'); s.value = '1000'; \
             s.dispatchEvent(new Event('change')); return true",
        )
        .await;
    let frames = number(&browser.summary().await, "/frames");
    browser
        .wait_for("a frame with magnified ellipses", |s| {
            number(s, "/frames") > frames + 1.0
        })
        .await;
    let pixels = browser.script(PIXEL_COUNT_JS).await;
    assert!(
        number(&pixels, "/vessel") > 20.0,
        "vessel markers on the canvas: {pixels}"
    );
    assert!(
        number(&pixels, "/ellipse") > 20.0,
        "ellipses on the canvas: {pixels}"
    );
    assert!(
        number(&pixels, "/overlay") > 200.0,
        "the overlay's banks on the canvas: {pixels}"
    );
    assert!(
        number(&pixels, "/sensorOk") > 20.0,
        "online sensors on the canvas: {pixels}"
    );

    let shot = browser
        .call(reqwest::Method::GET, "/screenshot", None)
        .await;
    let png = base64::engine::general_purpose::STANDARD
        .decode(shot["value"].as_str().expect("base64 PNG"))
        .expect("valid base64");
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "a PNG");
    let path = std::env::var_os("BEAMFIX_SCREENSHOT").map_or_else(
        || Path::new(env!("CARGO_TARGET_TMPDIR")).join("dashboard.png"),
        PathBuf::from,
    );
    std::fs::write(&path, &png).expect("write the screenshot");
    eprintln!(
        "dashboard screenshot: {} ({} bytes)",
        path.display(),
        png.len()
    );

    // The coverage layer against its contract: a raster whose pixels span the
    // extent in X-Beamfix-Extent-Utm-M. The page's fetch is given, in place of the
    // live map, a 200 m square of magenta around the view's centre.
    let frames = number(&browser.summary().await, "/frames");
    browser.script(COVERAGE_STUB_JS).await;
    let loaded = browser
        .wait_for("the stubbed coverage raster drawn", |s| {
            s["coverage"] == "loaded" && number(s, "/frames") > frames + 1.0
        })
        .await;
    let pixels = browser.script(PIXEL_COUNT_JS).await;
    let side_px = 200.0 * number(&loaded, "/viewScalePxPerM");
    let expected = side_px * side_px;
    let magenta = number(&pixels, "/coverage");
    assert!(
        magenta > 0.5 * expected && magenta < 1.5 * expected,
        "coverage pixels {magenta}, expected about {expected}: {pixels}"
    );

    // The drawing cost with many vessels, for docs/dashboard.md (printed, not
    // asserted: it depends on the machine).
    // A warm-up run first, so the figures below are of compiled code.
    browser
        .script("return window.beamfixDashboard.benchmark(500, 10, {'show-coverage': false})")
        .await;
    for layers in [
        "{'show-tracks': true, 'show-labels': true}",
        "{'show-tracks': false, 'show-labels': true}",
        "{'show-tracks': true, 'show-labels': false}",
        "{'show-tracks': false, 'show-labels': false}",
    ] {
        // The coverage stub above is left out of the figures.
        let layers = layers.replace('}', ", 'show-coverage': false}");
        let bench = browser
            .script(&format!(
                "return window.beamfixDashboard.benchmark(500, 20, {layers})"
            ))
            .await;
        eprintln!("dashboard benchmark: {bench}");
        assert_eq!(number(&bench, "/drawn/vessels"), 500.0, "{bench}");
    }

    // The browser ends before its profile is removed.
    drop(_session);
    drop(scratch);
}
