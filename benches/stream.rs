//! What the engine spends writing a `track` message for the stream, by the
//! hand-written writer (`Views::track_message`, given the position's latitude
//! and longitude the engine has already) against the generic path it replaced
//! (`serde_json::to_string` of `Views::track_record`, which converts the
//! position again): `cargo bench --bench stream`. Figures go to
//! docs/performance.md.

use std::hint::black_box;
use std::sync::Arc;

use beamfix::config::Config;
use beamfix::publish::dto::Views;
use beamfix::tracker::Estimate;
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Matrix4, Vector4};

fn bench(c: &mut Criterion) {
    let views = Views::new(Arc::new(Config::embedded_default().expect("config")));
    let estimate = Estimate {
        t_ns: 1_765_620_000_123_456_789,
        state: Vector4::new(123.456_789, -654.321_987, 2.345_678, -1.234_567),
        covariance: Matrix4::from_diagonal(&Vector4::new(0.04, 0.09, 0.01, 0.02)),
    };
    let ll = views.geodetic(estimate.position_m());
    let mut g = c.benchmark_group("track_message");
    g.bench_function("written", |b| {
        b.iter(|| {
            views.track_message(
                black_box("E-244690000"),
                black_box(&estimate),
                black_box(ll),
                41,
                "updated",
            )
        })
    });
    g.bench_function("serde_json", |b| {
        b.iter(|| {
            serde_json::to_string(&views.track_record(
                black_box("E-244690000"),
                black_box(&estimate),
                41,
                0,
                Some("updated"),
            ))
            .expect("serialises")
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
