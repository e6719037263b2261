//! Time to solve one window of six sensors (two rotations, twelve hits), per
//! method: `cargo bench --bench solve`. Windows come from the simulator through
//! the pipeline, as in operation; figures go to docs/performance.md.

use std::hint::black_box;

use beamfix::evaluate;
use beamfix::sim::track::Track;
use beamfix::solver::{paper, wls, Hint, RatePrior, Window};
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector2;

fn bench(c: &mut Criterion) {
    let (config, obs, fix) = evaluate::steady_window(Track::fixed(Vector2::new(60.0, -40.0), 0.4));
    let cfg = &config.solver;
    let sweep_start = obs.len() - config.network.len();
    let cold = Window {
        obs: &obs,
        sweep_start,
        period_s: fix.solution.period_s * 1.0005,
        period_known: false,
        hint: None,
        antenna_rate: None,
        want_antenna_sample: false,
    };
    let warm = Window {
        hint: Some(Hint {
            position_m: fix.solution.position_m + Vector2::new(0.3, -0.2),
            velocity_mps: Vector2::zeros(),
            turn_rate_rad_s: 0.0,
            period_s: Some(fix.solution.period_s),
        }),
        ..cold
    };
    let mut g = c.benchmark_group("solve_6_sensors_static");
    g.bench_function("wls_cold", |b| b.iter(|| wls::solve(black_box(&cold), cfg)));
    g.bench_function("wls_warm", |b| b.iter(|| wls::solve(black_box(&warm), cfg)));
    g.bench_function("paper", |b| b.iter(|| paper::solve(black_box(&cold), cfg)));
    g.finish();

    let pts = [
        Vector2::new(-120.0, -600.0),
        Vector2::new(-120.0, 600.0),
        Vector2::new(120.0, 600.0),
        Vector2::new(120.0, -600.0),
    ];
    let track = Track::through(&pts, 5.0, 3f64.to_radians(), true).expect("track");
    let (config, obs, fix) = evaluate::steady_window(track);
    let cfg = &config.solver;
    let velocity = fix.solution.velocity.map_or(Vector2::zeros(), |(v, _)| v);
    let moving = Window {
        obs: &obs,
        sweep_start: obs.len() - config.network.len(),
        period_s: fix.solution.period_s,
        period_known: false,
        hint: Some(Hint {
            position_m: fix.solution.position_m + Vector2::new(0.3, -0.2),
            velocity_mps: velocity,
            turn_rate_rad_s: 0.0,
            period_s: Some(fix.solution.period_s),
        }),
        antenna_rate: Some(RatePrior {
            rate_rad_s: std::f64::consts::TAU / 2.4,
            sigma_rad_s: 1e-4,
        }),
        want_antenna_sample: false,
    };
    let mut g = c.benchmark_group("solve_6_sensors_moving");
    g.bench_function("wls_warm", |b| {
        b.iter(|| wls::solve(black_box(&moving), cfg))
    });
    g.bench_function("paper", |b| {
        b.iter(|| paper::solve(black_box(&moving), cfg))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
