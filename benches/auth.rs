//! What authentication costs per hit line, beside what decoding it costs anyway:
//! `cargo bench --bench auth`. A typical line (the feed's, about 100 bytes of
//! JSON, 150 signed); figures go to docs/performance.md.

use std::hint::black_box;

use beamfix::auth::{self, AuthConfig, Authenticator, RawAuth, ReplayWindow, SensorKey};
use beamfix::config::Config;
use beamfix::wire::Decoder;
use criterion::{criterion_group, criterion_main, Criterion};

const KEY_HEX: &str = "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f";

fn bench(c: &mut Criterion) {
    let config = Config::embedded_default().expect("config");
    let net = &config.network;
    let key = SensorKey::from_hex(KEY_HEX).expect("key");
    let payload = br#"{"sensor":"R1","emitter":"E-211000001","t_ns":1765620000123456789,"seq":1765620000123456}"#;
    let mut line = Vec::new();
    key.sign_line("R1", 1_765_620_000_123_456, payload, &mut line);
    let frame = auth::parse_frame(&line).expect("frame");

    let mut decoder = Decoder::new();
    c.bench_function("decode_plain_line", |b| {
        b.iter(|| {
            decoder
                .decode_line(black_box(payload), net)
                .expect("decodes")
        })
    });
    c.bench_function("parse_frame", |b| {
        b.iter(|| auth::parse_frame(black_box(&line)).expect("frame"))
    });
    c.bench_function("hmac_verify", |b| {
        b.iter(|| assert!(key.verify(black_box(frame.signed), black_box(&frame.tag))))
    });
    let mut window = ReplayWindow::default();
    let mut seq = 0_u64;
    c.bench_function("replay_window_accept", |b| {
        b.iter(|| {
            seq += 1;
            window.accept(black_box(seq)).expect("new")
        })
    });
    // The whole check as the daemon runs it (frame, key lookup, HMAC, replay
    // window under its lock), on lines numbered in order.
    let mut raw = RawAuth::default();
    raw.keys.insert("R1".into(), KEY_HEX.into());
    let authenticator =
        Authenticator::new(AuthConfig::validate(&raw, net).expect("auth"), net.len());
    let lines: Vec<Vec<u8>> = (1..=200_000_u64)
        .map(|s| {
            let mut l = Vec::new();
            key.sign_line("R1", s, payload, &mut l);
            l
        })
        .collect();
    let mut next = lines.iter().cycle();
    let mut passes = 0_u64;
    c.bench_function("authenticator_verify", |b| {
        b.iter(|| {
            let l = next.next().expect("cycle");
            // After the first pass through the lines they are replays, which
            // cost the same up to the window check.
            if authenticator.verify(black_box(l), net).is_ok() {
                passes += 1;
            }
        })
    });
    black_box(passes);
    c.bench_function("sign_line", |b| {
        let mut out = Vec::with_capacity(256);
        b.iter(|| {
            out.clear();
            key.sign_line("R1", black_box(7), black_box(payload), &mut out);
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
