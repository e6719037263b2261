//! Time to solve one window of six sensors (two rotations, twelve hits), per
//! method: `cargo bench --bench solve`. Windows come from the simulator through
//! the pipeline, as in operation; figures go to docs/performance.md.

use std::hint::black_box;

use beamfix::config::{Config, Method};
use beamfix::model::EmitterId;
use beamfix::pipeline::{Output, Pipeline};
use beamfix::sim::track::Track;
use beamfix::sim::{Scenario, Simulation, Vessel};
use beamfix::solver::{paper, wls, Hint, Observation, RatePrior, Window};
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector2;

/// A steady-state window of a vessel on `track` and the fix the pipeline made
/// from it.
fn steady_window(track: Track) -> (Config, Vec<Observation>, beamfix::pipeline::Fix) {
    let config = Config::embedded_default().expect("embedded config");
    let n = config.network.len();
    let sc = Scenario {
        simulation: Simulation {
            start_ns: 1_700_000_000_000_000_000,
            duration_s: 120.0,
            seed: 11,
            timing_sigma_s: vec![1e-4; n],
            propagation_delay: true,
            missed_detection_prob: 0.0,
            spurious_rate_hz: 0.0,
            clock_offsets_s: vec![0.0; n],
        },
        config: config.clone(),
        vessels: vec![Vessel {
            emitter: EmitterId::new("E-BENCH"),
            name: String::new(),
            period_s: 2.4,
            period_jitter_s: 0.0,
            track,
            start_offset_s: 0.0,
            waypoints_m: Vec::new(),
            looped: false,
        }],
    };
    let mut pipeline = Pipeline::new(config.clone(), Method::Wls);
    let mut last = None;
    for h in sc.run().hits {
        if let Ok(Output::Fix(f)) = pipeline.push(&h) {
            if pipeline.last_window().len() == 2 * n {
                last = Some((pipeline.last_window().to_vec(), f));
            }
        }
    }
    let (obs, fix) = last.expect("a full window");
    (config, obs, fix)
}

fn bench(c: &mut Criterion) {
    let (config, obs, fix) = steady_window(Track::fixed(Vector2::new(60.0, -40.0), 0.4));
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
    let (config, obs, fix) = steady_window(track);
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
