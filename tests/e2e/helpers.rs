//! The test daemon (`spawn_app`: every port 0, loopback only), its clients, and
//! simulated Rhine traffic with its truth.

use std::future::Future;
use std::net::SocketAddr;
use std::time::Duration;

use beamfix::app::{wall_clock_ns, Addrs, App};
use beamfix::config::Config;
use beamfix::metrics::Metrics;
use beamfix::model::Hit;
use beamfix::records::HitRecord;
use beamfix::sim::Scenario;
use futures_util::{SinkExt, StreamExt};
use serde_json::Value;
use tokio::io::AsyncWriteExt;
use tokio::net::{TcpStream, UdpSocket};
use tokio::task::JoinHandle;
use tokio_tungstenite::tungstenite::Message;
use tokio_util::sync::CancellationToken;

/// Longest any single wait in these tests may take before it fails.
pub const DEADLINE: Duration = Duration::from_secs(20);

/// The admin token of every test daemon (`POST /api/v1/hits`).
pub const ADMIN_TOKEN: &str = "test-admin-token-0123456789";

/// The key of sensor `k` in every test daemon.
pub fn test_key(k: usize) -> [u8; 32] {
    [u8::try_from(k + 1).unwrap_or(u8::MAX); 32]
}

/// Sequence numbers for signed test lines: one counter for every sensor and
/// test, so each sensor's numbers only grow.
static NEXT_SEQ: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

/// The next sequence number for a signed test line.
pub fn next_seq() -> u64 {
    NEXT_SEQ.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

/// A child process killed (SIGKILL) when dropped, so a failing test leaves none
/// behind.
pub struct KillOnDrop(pub std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

pub struct TestApp {
    pub addrs: Addrs,
    pub metrics: Metrics,
    pub config: Config,
    pub shutdown: CancellationToken,
    pub handle: JoinHandle<anyhow::Result<()>>,
    http: reqwest::Client,
}

/// A daemon on the embedded Rhine config, every listener on 127.0.0.1:0.
pub async fn spawn_app() -> TestApp {
    spawn_app_with(|_| {}).await
}

/// As [`spawn_app`], with the config adjusted first.
pub async fn spawn_app_with(adjust: impl FnOnce(&mut Config)) -> TestApp {
    let mut config = Config::embedded_default().expect("embedded config");
    let any = SocketAddr::from(([127, 0, 0, 1], 0));
    config.server.udp_addr = any;
    config.server.tcp_addr = any;
    config.server.http_addr = any;
    config.server.metrics_addr = any;
    // Every sensor has a key and signs its hits (see `line`), as in service.
    config.auth.keys = (0..config.network.len())
        .map(|k| beamfix::auth::SensorKey::from_bytes(&test_key(k)).ok())
        .collect();
    config.api.admin_tokens = vec![ADMIN_TOKEN.to_owned()];
    adjust(&mut config);
    let app = App::bind(config.clone()).await.expect("bind");
    let addrs = app.addrs();
    let metrics = app.metrics();
    let shutdown = CancellationToken::new();
    let handle = tokio::spawn(app.run(shutdown.clone()));
    TestApp {
        addrs,
        metrics,
        config,
        shutdown,
        handle,
        http: reqwest::Client::new(),
    }
}

/// Polls `check` until it holds, failing the test after [`DEADLINE`].
pub async fn wait_until<F, Fut>(what: &str, mut check: F)
where
    F: FnMut() -> Fut,
    Fut: Future<Output = bool>,
{
    let deadline = tokio::time::Instant::now() + DEADLINE;
    while !check().await {
        assert!(
            tokio::time::Instant::now() < deadline,
            "timed out waiting for {what}"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

impl TestApp {
    pub async fn get(&self, path: &str) -> (u16, String) {
        let url = format!("http://{}{path}", self.addrs.http);
        let r = self.http.get(&url).send().await.expect("GET");
        let status = r.status().as_u16();
        (status, r.text().await.expect("body"))
    }

    pub async fn get_json(&self, path: &str) -> Value {
        let (status, body) = self.get(path).await;
        assert_eq!(status, 200, "GET {path}: {body}");
        serde_json::from_str(&body).expect("JSON")
    }

    pub async fn post(&self, path: &str, body: String) -> (u16, Value) {
        let url = format!("http://{}{path}", self.addrs.http);
        let r = self
            .http
            .post(&url)
            .header("content-type", "application/x-ndjson")
            .bearer_auth(ADMIN_TOKEN)
            .body(body)
            .send()
            .await
            .expect("POST");
        let status = r.status().as_u16();
        let text = r.text().await.expect("body");
        (status, serde_json::from_str(&text).unwrap_or(Value::Null))
    }

    /// The metrics port's exposition.
    pub async fn metrics_text(&self) -> String {
        let url = format!("http://{}/metrics", self.addrs.metrics);
        let r = self.http.get(&url).send().await.expect("GET /metrics");
        assert_eq!(r.status().as_u16(), 200);
        r.text().await.expect("body")
    }

    /// Hits the engine has taken from its queue, all transports.
    pub fn processed(&self) -> u64 {
        ["udp", "tcp", "http"]
            .iter()
            .map(|t| self.metrics.hits_processed.with_label_values(&[t]).get())
            .sum()
    }

    pub async fn wait_processed(&self, n: u64) {
        wait_until(&format!("{n} hits processed"), || async {
            self.processed() >= n
        })
        .await;
    }

    pub async fn ws(&self, query: &str) -> WsClient {
        let url = format!("ws://{}/api/v1/stream{query}", self.addrs.http);
        let (stream, _) = tokio_tungstenite::connect_async(url)
            .await
            .expect("connect");
        WsClient { stream }
    }

    /// Cancels the daemon and waits for it to stop.
    pub async fn stop(self) {
        self.shutdown.cancel();
        tokio::time::timeout(DEADLINE, self.handle)
            .await
            .expect("daemon stops within the deadline")
            .expect("daemon task")
            .expect("daemon run");
    }
}

/// A value of one series from a Prometheus exposition: `series` is the name with
/// its labels as rendered (sorted), for example `beamfix_fixes_total{method="wls"}`.
pub fn metric(text: &str, series: &str) -> f64 {
    text.lines()
        .find_map(|l| {
            let rest = l.strip_prefix(series)?;
            rest.strip_prefix(' ')?.trim().parse::<f64>().ok()
        })
        .unwrap_or(0.0)
}

pub type WsStream =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<TcpStream>>;

pub struct WsClient {
    pub stream: WsStream,
}

impl WsClient {
    /// The next JSON text message, or `None` when the stream ends.
    pub async fn next_json(&mut self) -> Option<Value> {
        loop {
            let msg = tokio::time::timeout(DEADLINE, self.stream.next())
                .await
                .expect("a message within the deadline")?;
            match msg.ok()? {
                Message::Text(t) => return Some(serde_json::from_str(t.as_str()).expect("JSON")),
                Message::Close(_) => return None,
                _ => {}
            }
        }
    }

    pub async fn send_text(&mut self, text: &str) {
        self.stream
            .send(Message::Text(text.into()))
            .await
            .expect("send");
    }
}

/// Simulated traffic, shifted to end now (so no hit is from the future), with what
/// is needed to look up the truth.
pub struct Traffic {
    pub scenario: Scenario,
    pub hits: Vec<Hit>,
    /// The scenario's start, shifted like the hits.
    pub start_ns: i64,
}

pub fn rhine(duration_s: f64) -> Traffic {
    let mut scenario = Scenario::from_toml(beamfix::config::EMBEDDED_DEFAULT).expect("scenario");
    scenario.simulation.duration_s = duration_s;
    let mut hits = scenario.run().hits;
    let first = hits.first().map_or(0, |h| h.t_ns);
    let last = hits.last().map_or(0, |h| h.t_ns);
    beamfix::feed::shift_to(&mut hits, wall_clock_ns() - (last - first));
    let shift = hits.first().map_or(0, |h| h.t_ns) - first;
    Traffic {
        start_ns: scenario.simulation.start_ns + shift,
        scenario,
        hits,
    }
}

impl Traffic {
    /// Error of a reported position (UTM metres) from the truth at `t_ns`.
    pub fn error_m(&self, emitter: &str, t_ns: i64, easting_m: f64, northing_m: f64) -> f64 {
        let vessel = self
            .scenario
            .vessels
            .iter()
            .find(|v| v.emitter.as_str() == emitter)
            .expect("a simulated vessel");
        let truth = vessel.state_at(self.start_ns, t_ns).position_m;
        let utm = self.scenario.config.network.to_utm(truth);
        (utm.x - easting_m).hypot(utm.y - northing_m)
    }
}

/// The line of a hit with its newline: signed with its sensor's key and the next
/// sequence number when the config has one, plain otherwise.
pub fn line(hit: &Hit, config: &Config) -> Vec<u8> {
    let Some(key) = config.auth.key(hit.sensor) else {
        let mut v = serde_json::to_vec(&HitRecord::new(hit, &config.network)).expect("JSON");
        v.push(b'\n');
        return v;
    };
    let seq = next_seq();
    let mut record = HitRecord::new(hit, &config.network);
    record.seq = Some(seq);
    let payload = serde_json::to_vec(&record).expect("JSON");
    let mut v = Vec::new();
    key.sign_line(config.network.id(hit.sensor), seq, &payload, &mut v);
    v.push(b'\n');
    v
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Via {
    Udp,
    Tcp,
}

/// What [`send_paced`] sent.
#[derive(Debug, Default)]
pub struct Sent {
    pub udp: u64,
    pub tcp: u64,
    pub per_sensor: std::collections::BTreeMap<String, u64>,
}

/// Sends hits in chunks, each over the transport `via` picks, waiting after each
/// chunk until the engine has taken everything sent: as fast as is safe, since
/// nothing can pile up in the kernel's UDP buffer.
pub async fn send_paced(app: &TestApp, hits: &[Hit], via: impl Fn(&Hit) -> Via) -> Sent {
    let mut tcp = TcpStream::connect(app.addrs.tcp).await.expect("connect");
    send_paced_on(app, hits, via, &mut tcp).await
}

/// As [`send_paced`], on a given TCP connection.
pub async fn send_paced_on(
    app: &TestApp,
    hits: &[Hit],
    via: impl Fn(&Hit) -> Via,
    tcp: &mut TcpStream,
) -> Sent {
    const CHUNK: usize = 64;
    let udp = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let base = app.processed();
    let mut sent = Sent::default();
    for chunk in hits.chunks(CHUNK) {
        let mut datagram = Vec::new();
        let mut stream = Vec::new();
        for hit in chunk {
            let l = line(hit, &app.config);
            *sent
                .per_sensor
                .entry(app.config.network.id(hit.sensor).to_owned())
                .or_default() += 1;
            match via(hit) {
                Via::Udp => {
                    if datagram.len() + l.len() > beamfix::feed::MAX_DATAGRAM_BYTES {
                        udp.send_to(&datagram, app.addrs.udp).await.expect("send");
                        datagram.clear();
                    }
                    datagram.extend_from_slice(&l);
                    sent.udp += 1;
                }
                Via::Tcp => {
                    stream.extend_from_slice(&l);
                    sent.tcp += 1;
                }
            }
        }
        if !datagram.is_empty() {
            udp.send_to(&datagram, app.addrs.udp).await.expect("send");
        }
        tcp.write_all(&stream).await.expect("write");
        app.wait_processed(base + sent.udp + sent.tcp).await;
    }
    sent
}
