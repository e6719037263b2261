//! The recording end to end: a daemon run replays to byte-identical fixes, and a
//! kill -9 of the real binary under load loses at most the last second.

use std::collections::HashSet;
use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use beamfix::app::wall_clock_ns;
use beamfix::config::Config;

use crate::helpers::{metric, rhine, send_paced, spawn_app_with, KillOnDrop, Via, DEADLINE};

fn temp_db(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("beamfix-e2e-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir.join("recording.sqlite")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recorded_daemon_run_replays_to_byte_identical_fixes() {
    let path = temp_db("replay");
    let db = path.clone();
    let app = spawn_app_with(move |c| {
        c.recording.enabled = true;
        c.recording.path = db;
    })
    .await;
    let traffic = rhine(180.0);
    // Half the sensors over UDP, half over TCP: an emitter's hits can arrive out
    // of order, so the engine's order (what replay follows) is not the hits'.
    let sent = send_paced(&app, &traffic.hits, |h| {
        if h.sensor.get() % 2 == 0 {
            Via::Udp
        } else {
            Via::Tcp
        }
    })
    .await;
    let text = app.metrics_text().await;
    let fixes = metric(&text, "beamfix_fixes_total{method=\"wls\"}");
    app.stop().await;

    let mut replayed = Vec::new();
    let s = beamfix::recording::replay(&path, &mut replayed).expect("replay");
    assert_eq!(s.mismatches, 0, "{:?}", s.examples);
    assert_eq!(s.gaps, 0);
    assert_eq!(s.hits, sent.udp + sent.tcp);
    assert!(fixes > 300.0, "{fixes} fixes");
    // Every published fix was recorded and reproduced (and every no-fix).
    let replayed = String::from_utf8(replayed).expect("UTF-8");
    let fix_lines = replayed
        .lines()
        .filter(|l| l.starts_with("{\"type\":\"fix\""))
        .count();
    assert_eq!(fix_lines as f64, fixes);
    assert_eq!(s.identical, s.outputs);
}

/// The daemon binary on loopback with recording on; returns it and its TCP
/// ingest address (read from its JSON log).
fn spawn_binary(db: &std::path::Path) -> (KillOnDrop, std::net::SocketAddr) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_beamfix"))
        .args(["--log-json", "serve"])
        .args(["--udp", "127.0.0.1:0", "--tcp", "127.0.0.1:0"])
        .args(["--http", "127.0.0.1:0", "--metrics", "127.0.0.1:0"])
        .env("BEAMFIX_RECORDING__ENABLED", "true")
        .env("BEAMFIX_RECORDING__PATH", db)
        .env("BEAMFIX_RECORDING__COMMIT_INTERVAL_MS", "250")
        // This test is about the recorder: plain lines, as in a demo.
        .env("BEAMFIX_AUTH__ALLOW_UNAUTHENTICATED", "true")
        .env("BEAMFIX_LOG", "info")
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn beamfix");
    let stderr = child.stderr.take().expect("stderr");
    let child = KillOnDrop(child);
    let mut lines = BufReader::new(stderr).lines();
    let deadline = Instant::now() + DEADLINE;
    let tcp = loop {
        assert!(Instant::now() < deadline, "no listening line");
        let line = lines.next().expect("a log line").expect("read log");
        let Ok(v) = serde_json::from_str::<serde_json::Value>(&line) else {
            continue;
        };
        if v["fields"]["message"] == "listening" {
            let addr = v["fields"]["tcp"].as_str().expect("tcp address");
            break addr.parse().expect("address");
        }
    };
    // Keep draining the log so the daemon never blocks on a full pipe.
    std::thread::spawn(move || for _ in lines {});
    (child, tcp)
}

/// What "loses at most 1 s" means here: hits are sent over TCP in real time,
/// each stamped with the instant it is sent; the daemon is killed with SIGKILL
/// right after the last write. Every hit sent more than 1 s before that last
/// write must be in the database. (The hits still in flight in the sockets, the
/// engine's queue, the recorder's queue and the open batch are what a kill may
/// lose.)
///
/// The load is a simulated fleet (`FLEET_HZ`, every hit solved) plus emitters
/// seen by two sensors only (`FILLER_HZ`, recorded but never solved): the debug
/// build this test runs solves a few hundred windows a second, and a backlog in
/// front of the solver would be measured instead of the recorder. The release
/// soak (docs/soak.md) kills the daemon at 20,000 solved hits/s.
#[test]
fn a_kill_9_under_load_loses_at_most_the_last_second() {
    const FLEET_HZ: f64 = 150.0;
    const FILLER_HZ: f64 = 3_000.0;
    const RATE_HZ: f64 = FLEET_HZ + FILLER_HZ;
    const FEED_S: f64 = 6.0;
    let db = temp_db("kill9");
    let (mut child, tcp) = spawn_binary(&db);
    let config = Config::embedded_default().expect("config");
    let net = &config.network;
    // Enough copies of the Rhine fleet for RATE_HZ in real time.
    let mut sc = beamfix::cli::fleet_scenario(1, FEED_S + 10.0).expect("scenario");
    let per_copy_hz = sc.run().hits.len() as f64 / (FEED_S + 10.0);
    let copies = (FLEET_HZ / per_copy_hz).ceil() as usize;
    sc = beamfix::cli::fleet_scenario(copies, FEED_S + 10.0).expect("scenario");
    let mut hits = sc.run().hits;
    // Skip the fleet's first seconds (vessels entering view), then restamp so the
    // hits play from now.
    let t0 = hits[0].t_ns + 5_000_000_000;
    hits.retain(|h| h.t_ns >= t0);
    let span_ns = (FEED_S + 1.0) * 1e9;
    let filler = (span_ns / 1e9 * FILLER_HZ) as i64;
    for k in 0..filler {
        hits.push(beamfix::model::Hit {
            sensor: beamfix::model::SensorIndex((k % 2) as u16),
            emitter: beamfix::model::EmitterId::new(&format!("F-{}", k % 500)),
            t_ns: t0 + (k as f64 * 1e9 / FILLER_HZ) as i64,
            seq: None,
            rssi_dbm: None,
        });
    }
    hits.sort_by_key(|h| h.t_ns);
    let start_ns = wall_clock_ns() + 100_000_000;
    beamfix::feed::shift_to(&mut hits, start_ns);

    let mut stream = std::net::TcpStream::connect(tcp).expect("connect");
    stream.set_nodelay(true).expect("nodelay");
    // (sensor, emitter, t_ns) and the wall time its write finished.
    let mut sent: Vec<((String, String, i64), i64)> = Vec::new();
    let mut next = 0;
    let end_ns = start_ns + (FEED_S * 1e9) as i64;
    let mut buf = Vec::new();
    loop {
        let now = wall_clock_ns();
        if now >= end_ns || next >= hits.len() {
            break;
        }
        buf.clear();
        let first = next;
        while next < hits.len() && hits[next].t_ns <= now {
            let rec = beamfix::records::HitRecord::new(&hits[next], net);
            serde_json::to_writer(&mut buf, &rec).expect("JSON");
            buf.push(b'\n');
            next += 1;
        }
        if !buf.is_empty() {
            stream.write_all(&buf).expect("write");
            let written = wall_clock_ns();
            for h in &hits[first..next] {
                let key = (net.id(h.sensor).to_owned(), h.emitter.to_string(), h.t_ns);
                sent.push((key, written));
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let last_write_ns = sent.last().map(|s| s.1).expect("hits sent");
    child.0.kill().expect("SIGKILL");
    child.0.wait().expect("reaped");
    let killed_after_ms = (wall_clock_ns() - last_write_ns) / 1_000_000;

    let conn = rusqlite::Connection::open(&db).expect("open the killed daemon's recording");
    let mut st = conn
        .prepare("SELECT sensor, emitter, t_ns FROM hits")
        .expect("query");
    let recorded: HashSet<(String, String, i64)> = st
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
        .expect("rows")
        .collect::<Result<_, _>>()
        .expect("rows");
    let first_lost = sent.iter().find(|(k, _)| !recorded.contains(k));
    let lost = sent.iter().filter(|(k, _)| !recorded.contains(k)).count();
    let lost_span_ms = first_lost.map_or(0, |(_, t)| (last_write_ns - t) / 1_000_000);
    eprintln!(
        "sent {} hits at {RATE_HZ} hits/s for {FEED_S} s; killed {killed_after_ms} ms after the \
         last write; {} recorded, {lost} lost, the oldest lost sent {lost_span_ms} ms before the \
         last write",
        sent.len(),
        recorded.len()
    );
    assert!(
        sent.len() as f64 > 0.8 * RATE_HZ * FEED_S,
        "{} sent",
        sent.len()
    );
    assert!(
        !recorded.is_empty(),
        "nothing was committed before the kill"
    );
    assert!(
        lost_span_ms <= 1_000,
        "a hit sent {lost_span_ms} ms before the kill was lost"
    );
}
