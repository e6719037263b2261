//! Hostile input end to end: forged, replayed and unsigned hits; a corpus of
//! well over a thousand malformed inputs over real UDP and TCP; and fault
//! injection (clock jumps, a flooding emitter, a flood of new emitters, a
//! flooding source), each counted by reason while a good sensor network's vessels
//! keep their fixes.

use std::collections::BTreeMap;

use beamfix::auth::SensorKey;
use beamfix::model::{EmitterId, Hit, SensorIndex};
use beamfix::records::HitRecord;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;
use tokio::io::AsyncWriteExt;
use tokio::net::{TcpStream, UdpSocket};

use crate::helpers::{
    line, next_seq, rhine, send_paced, spawn_app, spawn_app_with, test_key, wait_until, TestApp,
    Traffic, Via,
};

/// Every `hits_rejected_total` series, summed.
fn rejected_total(app: &TestApp) -> u64 {
    let text = app.metrics.render();
    text.lines()
        .filter(|l| l.starts_with("beamfix_hits_rejected_total{"))
        .filter_map(|l| l.rsplit(' ').next()?.parse::<u64>().ok())
        .sum()
}

/// Rejections by reason, all transports.
fn rejected_by_reason(app: &TestApp) -> BTreeMap<String, u64> {
    let mut out = BTreeMap::new();
    for l in app.metrics.render().lines() {
        let Some(rest) = l.strip_prefix("beamfix_hits_rejected_total{reason=\"") else {
            continue;
        };
        let Some((reason, tail)) = rest.split_once('"') else {
            continue;
        };
        let n: u64 = tail
            .rsplit(' ')
            .next()
            .and_then(|v| v.parse().ok())
            .unwrap_or(0);
        *out.entry(reason.to_owned()).or_default() += n;
    }
    out
}

/// A signed line with an arbitrary header and payload.
fn sign(key: &SensorKey, sensor: &str, seq: u64, payload: &[u8]) -> Vec<u8> {
    let mut v = Vec::new();
    key.sign_line(sensor, seq, payload, &mut v);
    v
}

fn key(k: usize) -> SensorKey {
    SensorKey::from_bytes(&test_key(k)).expect("key")
}

fn hit_json(sensor: &str, emitter: &str, t_ns: i64, seq: u64) -> Vec<u8> {
    format!(r#"{{"sensor":"{sensor}","emitter":"{emitter}","t_ns":{t_ns},"seq":{seq}}}"#)
        .into_bytes()
}

/// Asserts that every vessel of `traffic` has a fix close to the truth.
async fn every_vessel_is_fixed_near_the_truth(app: &TestApp, traffic: &Traffic) {
    // REST serves the engines' snapshot, refreshed every snapshot interval, so
    // the last hits handled may not be in it yet.
    wait_until("the snapshot to hold three fixed vessels", || async {
        let v = app.get_json("/api/v1/vessels").await;
        v["vessels"]
            .as_array()
            .is_some_and(|a| a.len() >= 3 && a.iter().all(|x| x["fix"].is_object()))
    })
    .await;
    let v = app.get_json("/api/v1/vessels").await;
    let vessels = v["vessels"].as_array().expect("vessels");
    let emitters: Vec<&str> = vessels
        .iter()
        .filter_map(|x| x["emitter"].as_str())
        .collect();
    assert_eq!(
        emitters,
        vec!["E-211000001", "E-211000002", "E-211000003"],
        "only the real vessels exist"
    );
    for x in vessels {
        let fix: &Value = &x["fix"];
        let err_m = traffic.error_m(
            fix["emitter"].as_str().expect("emitter"),
            fix["t_ns"].as_i64().expect("t_ns"),
            fix["easting_m"].as_f64().expect("easting"),
            fix["northing_m"].as_f64().expect("northing"),
        );
        let drms = fix["drms_m"].as_f64().expect("drms");
        assert!(err_m < 5.0 * drms.max(1.0), "{err_m} m off, drms {drms} m");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn forged_replayed_and_unauthenticated_hits_are_never_accepted_and_signed_ones_are() {
    let app = spawn_app().await;
    let traffic = rhine(60.0);
    let (first, rest) = traffic.hits.split_at(traffic.hits.len() / 2);
    // One vessel over TCP, the others over UDP (one transport per vessel, so its
    // hits stay in order).
    let sent = send_paced(&app, first, |h| {
        if h.emitter.as_str() == "E-211000002" {
            Via::Tcp
        } else {
            Via::Udp
        }
    })
    .await;
    assert_eq!(
        app.processed(),
        sent.udp + sent.tcp,
        "signed hits are accepted"
    );
    assert!(sent.tcp > 0 && sent.udp > 0);
    assert!(app.metrics.fixes.with_label_values(&["wls"]).get() > 0);
    assert_eq!(rejected_total(&app), 0, "{:?}", rejected_by_reason(&app));

    let net = &app.config.network;
    let now = first.last().expect("hits").t_ns;
    // Hits for a vessel that does not exist, from three sensors, so that any one
    // of them getting through would show as a vessel or a sensor count.
    let ghost = |k: u16, dt_ns: i64| Hit {
        sensor: SensorIndex(k),
        emitter: EmitterId::new("E-666000000"),
        t_ns: now + dt_ns,
        seq: None,
        rssi_dbm: None,
    };
    let mut bad: Vec<(Vec<u8>, &str)> = Vec::new();
    for i in 0..30_u16 {
        let h = ghost(i % 3, i64::from(i) * 800_000_000);
        let plain = serde_json::to_vec(&HitRecord::new(&h, net)).expect("JSON");
        bad.push((plain.clone(), "unauthenticated"));
        // Signed with another sensor's key.
        let seq = next_seq();
        let wrong = key(usize::from(i % 3) + 3);
        bad.push((sign(&wrong, net.id(h.sensor), seq, &plain), "forged"));
        // Signed correctly, then altered.
        let mut altered = sign(&key(usize::from(i % 3)), net.id(h.sensor), seq, &plain);
        let n = altered.len();
        altered[n - 2] = if altered[n - 2] == b'9' { b'8' } else { b'9' };
        bad.push((altered, "forged"));
    }
    // Replays of lines the daemon accepted: signed good lines, sent twice.
    let replayed: Vec<Vec<u8>> = rest[..40]
        .iter()
        .map(|h| line(h, &app.config).trim_ascii_end().to_vec())
        .collect();
    let udp = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    for l in &replayed {
        udp.send_to(l, app.addrs.udp).await.expect("send");
    }
    app.wait_processed(sent.udp + sent.tcp + 40).await;
    for l in &replayed {
        bad.push((l.clone(), "replayed"));
    }

    let mut tcp = TcpStream::connect(app.addrs.tcp).await.expect("connect");
    let mut http_body = Vec::new();
    let mut expected: BTreeMap<&str, u64> = BTreeMap::new();
    for (i, (l, reason)) in bad.iter().enumerate() {
        *expected.entry(reason).or_default() += 1;
        match i % 3 {
            0 => {
                udp.send_to(l, app.addrs.udp).await.expect("send");
            }
            1 => {
                tcp.write_all(l).await.expect("write");
                tcp.write_all(b"\n").await.expect("write");
            }
            _ => {
                http_body.extend_from_slice(l);
                http_body.push(b'\n');
            }
        }
    }
    let (status, reply) = app
        .post("/api/v1/hits", String::from_utf8(http_body).expect("utf8"))
        .await;
    assert_eq!(status, 400, "nothing in the upload is accepted: {reply}");
    assert_eq!(reply["accepted"], 0);
    let n_bad = bad.len() as u64;
    wait_until("every bad line to be counted", || async {
        rejected_total(&app) == n_bad
    })
    .await;
    let by_reason = rejected_by_reason(&app);
    for (reason, n) in &expected {
        assert_eq!(
            by_reason.get(*reason).copied(),
            Some(*n),
            "{reason}: {by_reason:?}"
        );
    }
    // Nothing bad reached the engine, and the good hits go on being accepted.
    assert_eq!(app.processed(), sent.udp + sent.tcp + 40);
    let more = send_paced(&app, &rest[40..], |_| Via::Udp).await;
    assert_eq!(app.processed(), sent.udp + sent.tcp + 40 + more.udp);
    assert_eq!(rejected_total(&app), n_bad);
    every_vessel_is_fixed_near_the_truth(&app, &traffic).await;
    app.stop().await;
}

/// Kinds of malformed input, each rejected exactly once wherever it is sent.
#[derive(Debug, Clone, Copy)]
enum Kind {
    RandomBytes,
    Unsigned,
    BadHeader,
    WrongKey,
    FlippedByte,
    UnknownSensor,
    MalformedJson,
    NanRssi,
    HugeNumber,
    NotUtf8Payload,
    BadEmitter,
    SensorMismatch,
    FarFuture,
    FarPast,
    Oversize,
    TooLate,
    Duplicate,
}

const KINDS: [Kind; 17] = [
    Kind::RandomBytes,
    Kind::Unsigned,
    Kind::BadHeader,
    Kind::WrongKey,
    Kind::FlippedByte,
    Kind::UnknownSensor,
    Kind::MalformedJson,
    Kind::NanRssi,
    Kind::HugeNumber,
    Kind::NotUtf8Payload,
    Kind::BadEmitter,
    Kind::SensorMismatch,
    Kind::FarFuture,
    Kind::FarPast,
    Kind::Oversize,
    Kind::TooLate,
    Kind::Duplicate,
];

/// One malformed input (a single line, no newline) of `kind`, from `rng`.
/// `good` is a hit the daemon has accepted (for duplicates and late hits);
/// `seq` the next free sequence number.
fn malformed(kind: Kind, rng: &mut ChaCha8Rng, app: &TestApp, good: &Hit, seq: u64) -> Vec<u8> {
    let net = &app.config.network;
    let k = usize::from(rng.random_range(0..6_u16));
    let sensor = net.ids[k].as_str();
    let t = good.t_ns + rng.random_range(0..1_000_000_i64);
    let emitter = format!("E-{:09}", rng.random_range(0..1_000_000_000_u64));
    let signed = |payload: &[u8]| sign(&key(k), sensor, seq, payload);
    match kind {
        Kind::RandomBytes => {
            let n = rng.random_range(1..300);
            let mut v: Vec<u8> = (0..n).map(|_| rng.random::<u8>()).collect();
            for b in &mut v {
                if *b == b'\n' {
                    *b = b'x';
                }
            }
            v[0] = b'#';
            v
        }
        Kind::Unsigned => hit_json(sensor, &emitter, t, seq),
        Kind::BadHeader => {
            let headers: [&[u8]; 5] = [
                b"B1 ",
                b"B1 0123 R1 1 {}",
                b"B1 zzzzzzzzzzzzzzzzzzzzzzzzzzzzzzzz R1 1 {}",
                b"B1 00000000000000000000000000000000 R1 -1 {}",
                b"B1 00000000000000000000000000000000 R1 99999999999999999999999 {}",
            ];
            headers[rng.random_range(0..headers.len())].to_vec()
        }
        Kind::WrongKey => sign(
            &key(6 + rng.random_range(0..10)),
            sensor,
            seq,
            &hit_json(sensor, &emitter, t, seq),
        ),
        Kind::FlippedByte => {
            let mut v = signed(&hit_json(sensor, &emitter, t, seq));
            // Anywhere after the version marker and before the end.
            let i = rng.random_range(3..v.len());
            v[i] = match v[i] {
                b'0'..=b'8' => v[i] + 1,
                b'9' => b'0',
                b'a'..=b'y' => v[i] + 1,
                _ => b'a',
            };
            v
        }
        Kind::UnknownSensor => sign(&key(k), "R99", seq, &hit_json("R99", &emitter, t, seq)),
        Kind::MalformedJson => {
            let bodies = [
                "{".to_owned(),
                format!(r#"{{"sensor":"{sensor}","emitter":"{emitter}"}}"#),
                format!(r#"{{"sensor":"{sensor}","emitter":"{emitter}","t_ns":"{t}"}}"#),
                format!(r#"{{"sensor":"{sensor}","emitter":"{emitter}","t_ns":{t}.5}}"#),
                format!(r#"{{"sensor":"{sensor}","emitter":"{emitter}","t_ns":{t},"x":1}}"#),
                "[1,2,3]".to_owned(),
                "null".to_owned(),
            ];
            signed(bodies[rng.random_range(0..bodies.len())].as_bytes())
        }
        Kind::NanRssi => signed(
            format!(r#"{{"sensor":"{sensor}","emitter":"{emitter}","t_ns":{t},"rssi_dbm":NaN}}"#)
                .as_bytes(),
        ),
        Kind::HugeNumber => signed(
            format!(r#"{{"sensor":"{sensor}","emitter":"{emitter}","t_ns":{t},"rssi_dbm":1e999}}"#)
                .as_bytes(),
        ),
        Kind::NotUtf8Payload => {
            let mut p = hit_json(sensor, &emitter, t, seq);
            p[3] = 0xff;
            signed(&p)
        }
        Kind::BadEmitter => {
            let bad = ["", "E\\u0007", &"E".repeat(65)];
            let e = bad[rng.random_range(0..bad.len())];
            signed(format!(r#"{{"sensor":"{sensor}","emitter":"{e}","t_ns":{t}}}"#).as_bytes())
        }
        Kind::SensorMismatch => {
            let other = net.ids[(k + 1) % 6].as_str();
            signed(&hit_json(other, &emitter, t, seq))
        }
        Kind::FarFuture => {
            let ahead_ns = rng.random_range(60..86_400_i64 * 365) * 1_000_000_000;
            signed(&hit_json(sensor, &emitter, good.t_ns + ahead_ns, seq))
        }
        Kind::FarPast => {
            let behind_ns = rng.random_range(7200..86_400_i64 * 365 * 30) * 1_000_000_000;
            signed(&hit_json(sensor, &emitter, good.t_ns - behind_ns, seq))
        }
        Kind::Oversize => {
            let n = rng.random_range(1025..20_000);
            let mut p = hit_json(sensor, &emitter, t, seq);
            p.extend(std::iter::repeat_n(b' ', n));
            p
        }
        Kind::TooLate => {
            // Seconds behind the newest hit of a real vessel.
            let late_ns = rng.random_range(5..20_i64) * 1_000_000_000;
            signed(&hit_json(
                sensor,
                good.emitter.as_str(),
                good.t_ns - late_ns,
                seq,
            ))
        }
        Kind::Duplicate => {
            let g = net.id(good.sensor);
            sign(
                &key(good.sensor.get()),
                g,
                seq,
                &hit_json(g, good.emitter.as_str(), good.t_ns, seq),
            )
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_corpus_of_malformed_inputs_leaves_the_daemon_up_and_every_rejection_is_counted() {
    const CORPUS: usize = 1700;
    let app = spawn_app().await;
    let traffic = rhine(90.0);
    let (first, rest) = traffic.hits.split_at(traffic.hits.len() / 2);
    let sent = send_paced(&app, first, |_| Via::Udp).await;
    assert_eq!(rejected_total(&app), 0);
    let good = first.last().expect("hits").clone();

    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let corpus: Vec<Vec<u8>> = (0..CORPUS)
        .map(|i| malformed(KINDS[i % KINDS.len()], &mut rng, &app, &good, next_seq()))
        .collect();
    let oversize_datagrams = 12;
    let udp = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let mut tcp = TcpStream::connect(app.addrs.tcp).await.expect("connect");
    let mut good_rest = rest.chunks(rest.len() / 8 + 1);
    for (i, item) in corpus.iter().enumerate() {
        if i % 2 == 0 {
            udp.send_to(item, app.addrs.udp).await.expect("send");
        } else {
            tcp.write_all(item).await.expect("write");
            tcp.write_all(b"\n").await.expect("write");
        }
        // Good traffic in between, from the good sensors, paced.
        if i % 200 == 199 {
            if let Some(chunk) = good_rest.next() {
                send_paced(&app, chunk, |_| Via::Udp).await;
            }
        }
    }
    for _ in 0..oversize_datagrams {
        udp.send_to(&vec![b'{'; 30_000], app.addrs.udp)
            .await
            .expect("send");
    }
    for chunk in good_rest {
        send_paced(&app, chunk, |_| Via::Udp).await;
    }
    let expected = (CORPUS + oversize_datagrams) as u64;
    wait_until("every malformed input to be counted", || async {
        rejected_total(&app) >= expected
    })
    .await;
    let by_reason = rejected_by_reason(&app);
    assert_eq!(rejected_total(&app), expected, "{by_reason:?}");
    for reason in [
        "unauthenticated",
        "bad_frame",
        "forged",
        "unknown_sensor",
        "malformed",
        "not_utf8",
        "bad_emitter",
        "auth_mismatch",
        "ahead_of_clock",
        "behind_clock",
        "too_long",
        "datagram_too_long",
        "too_late",
        "duplicate",
    ] {
        assert!(
            by_reason.get(reason).copied().unwrap_or(0) > 0,
            "{reason}: {by_reason:?}"
        );
    }
    // Up, ready, and serving the good vessels correctly.
    let (status, _) = app.get("/readyz").await;
    assert_eq!(status, 200);
    assert!(app.processed() >= sent.udp + rest.len() as u64);
    every_vessel_is_fixed_near_the_truth(&app, &traffic).await;
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sensor_clock_jump_is_rejected_and_its_vessels_recover() {
    let app = spawn_app().await;
    let traffic = rhine(80.0);
    let third = traffic.hits.len() / 3;
    let (before, rest) = traffic.hits.split_at(third);
    let (during, after) = rest.split_at(third);
    send_paced(&app, before, |_| Via::Udp).await;
    // Sensor R1's clock jumps an hour ahead, then two hours behind, then back.
    let r1 = SensorIndex(0);
    let jumped: Vec<Hit> = during
        .iter()
        .map(|h| {
            let mut h = h.clone();
            if h.sensor == r1 {
                h.t_ns += if h.t_ns % 2 == 0 {
                    3_600_000_000_000
                } else {
                    -7_200_000_000_000
                };
            }
            h
        })
        .collect();
    let n_jumped = jumped.iter().filter(|h| h.sensor == r1).count() as u64;
    let udp = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let ahead = || {
        app.metrics
            .hits_rejected
            .with_label_values(&["udp", "ahead_of_clock"])
            .get()
    };
    let behind = || {
        app.metrics
            .hits_rejected
            .with_label_values(&["udp", "behind_clock"])
            .get()
    };
    let base = app.processed();
    let mut sent = 0;
    for chunk in jumped.chunks(32) {
        let datagram: Vec<u8> = chunk.iter().flat_map(|h| line(h, &app.config)).collect();
        udp.send_to(&datagram, app.addrs.udp).await.expect("send");
        sent += chunk.len() as u64;
        // Paced: each chunk is handled (by the engine, or rejected at ingest as
        // stale) before the next, so nothing is lost in the kernel's buffer.
        wait_until("the chunk to be handled", || async {
            app.processed() - base + behind() == sent
        })
        .await;
    }
    wait_until("every jumped hit to be rejected", || async {
        ahead() + behind() == n_jumped
    })
    .await;
    assert!(ahead() > 0 && behind() > 0);
    send_paced(&app, after, |_| Via::Udp).await;
    every_vessel_is_fixed_near_the_truth(&app, &traffic).await;
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flooding_emitter_and_a_flood_of_new_emitters_are_bounded_and_counted() {
    let app = spawn_app_with(|c| {
        c.limits.max_emitters = 200;
        c.server.engine_shards = 1;
    })
    .await;
    let traffic = rhine(80.0);
    let (before, after) = traffic.hits.split_at(traffic.hits.len() / 2);
    send_paced(&app, before, |_| Via::Udp).await;
    let t0 = before.last().expect("hits").t_ns;
    // One emitter, a hit every 0.1 ms of its own time from every sensor: far
    // beyond the budget of any radar.
    let flood: Vec<Hit> = (0..3000_i64)
        .map(|i| Hit {
            sensor: SensorIndex(u16::try_from(i % 6).unwrap_or(0)),
            emitter: EmitterId::new("E-999999999"),
            t_ns: t0 - 1_000_000_000 + i * 1_000_000,
            seq: None,
            rssi_dbm: None,
        })
        .collect();
    send_paced(&app, &flood, |_| Via::Tcp).await;
    let flooded = app
        .metrics
        .hits_rejected
        .with_label_values(&["tcp", "emitter_flood"])
        .get();
    // At most the burst plus the rate over the flood's 3 s of emitter time pass.
    let limits = &app.config.limits;
    let passed = (limits.emitter_burst_hits + 3.0 * limits.emitter_max_hits_per_s) as u64 + 1;
    assert!(
        flooded >= 3000 - passed && flooded < 3000,
        "{flooded} of 3000 flood hits rejected"
    );
    // A thousand new emitter ids: the table stays at its cap, evicting the stalest.
    let many: Vec<Hit> = (0..1000_i64)
        .map(|i| Hit {
            sensor: SensorIndex(u16::try_from(i % 6).unwrap_or(0)),
            emitter: EmitterId::new(&format!("E-{:09}", 500_000_000 + i)),
            t_ns: t0 - 2_000_000_000 + i * 1_000_000,
            seq: None,
            rssi_dbm: None,
        })
        .collect();
    send_paced(&app, &many, |_| Via::Udp).await;
    wait_until("evictions to be counted", || async {
        app.metrics.emitters_evicted.get() >= 800
    })
    .await;
    // The real vessels, newest of all, keep their state and their fixes.
    send_paced(&app, after, |_| Via::Udp).await;
    every_vessel_is_fixed_near_the_truth(&app, &traffic).await;
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flooding_source_is_limited_before_decoding_and_others_are_served() {
    let app = spawn_app_with(|c| {
        c.limits.source_max_lines_per_s = 1.0;
        c.limits.source_burst_lines = 100.0;
    })
    .await;
    // The flood: 500 lines of garbage from one UDP socket; the first 100 are
    // looked at (and rejected as unsigned), the rest are not even decoded.
    let flood = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let mut datagram = Vec::new();
    for _ in 0..500 {
        datagram.extend_from_slice(b"{\"flood\":1}\n");
        if datagram.len() > 1000 {
            flood.send_to(&datagram, app.addrs.udp).await.expect("send");
            datagram.clear();
        }
    }
    flood.send_to(&datagram, app.addrs.udp).await.expect("send");
    let rejected = |reason: &str| {
        app.metrics
            .hits_rejected
            .with_label_values(&["udp", reason])
            .get()
    };
    wait_until("the flood to be counted", || async {
        rejected("source_rate") + rejected("unauthenticated") == 500
    })
    .await;
    assert_eq!(rejected("unauthenticated"), 100);
    // Another source (the TCP connection of the sensors) is served as usual.
    let traffic = rhine(60.0);
    let hits = &traffic.hits[..90];
    let sent = send_paced(&app, hits, |_| Via::Tcp).await;
    assert_eq!(sent.tcp, 90);
    assert_eq!(app.processed(), 90);
    app.stop().await;
}
