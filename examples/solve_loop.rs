//! Solves one window many times, for counting instructions per fix with valgrind
//! (repeatable whatever else the machine does, unlike wall-clock time):
//!
//! ```sh
//! cargo build --release --example solve_loop
//! valgrind --tool=callgrind --collect-atstart=no \
//!     --toggle-collect='beamfix::solver::wls::solve' \
//!     target/release/examples/solve_loop static-warm wls
//! ```
//!
//! Divide the `Collected` count by the 20,000 iterations. Cases: `static-warm`,
//! `static-cold`, `moving-warm`; methods: `wls`, `paper` (toggle
//! `beamfix::solver::paper::solve` for the latter).

use std::hint::black_box;

use beamfix::config::{Config, Method};
use beamfix::model::EmitterId;
use beamfix::pipeline::{Fix, Output, Pipeline};
use beamfix::sim::track::Track;
use beamfix::sim::{Scenario, Simulation, Vessel};
use beamfix::solver::{paper, wls, Hint, Observation, RatePrior, Window};
use nalgebra::Vector2;

const ITERATIONS: usize = 20_000;

/// A steady-state window of a vessel on `track` and the fix the pipeline made.
fn steady_window(track: Track) -> (Config, Vec<Observation>, Fix) {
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
            emitter: EmitterId::new("E-LOOP"),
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

fn main() {
    let case = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "static-warm".into());
    let method = std::env::args().nth(2).unwrap_or_else(|| "wls".into());
    let moving = case.starts_with("moving");
    let track = if moving {
        let pts = [
            Vector2::new(-120.0, -600.0),
            Vector2::new(-120.0, 600.0),
            Vector2::new(120.0, 600.0),
            Vector2::new(120.0, -600.0),
        ];
        Track::through(&pts, 5.0, 3f64.to_radians(), true).expect("track")
    } else {
        Track::fixed(Vector2::new(60.0, -40.0), 0.4)
    };
    let (config, obs, fix) = steady_window(track);
    let warm = case.ends_with("warm");
    let window = Window {
        obs: &obs,
        sweep_start: obs.len() - config.network.len(),
        period_s: fix.solution.period_s * if warm { 1.0 } else { 1.0005 },
        period_known: false,
        hint: warm.then(|| Hint {
            position_m: fix.solution.position_m + Vector2::new(0.3, -0.2),
            velocity_mps: fix.solution.velocity.map_or(Vector2::zeros(), |(v, _)| v),
            turn_rate_rad_s: fix.solution.turn_rate_rad_s.unwrap_or(0.0),
        }),
        antenna_rate: moving.then_some(RatePrior {
            rate_rad_s: std::f64::consts::TAU / 2.4,
            sigma_rad_s: 1e-4,
        }),
        want_antenna_sample: false,
    };
    let cfg = &config.solver;
    for _ in 0..ITERATIONS {
        if method == "paper" {
            black_box(paper::solve(black_box(&window), cfg).ok());
        } else {
            black_box(wls::solve(black_box(&window), cfg).ok());
        }
    }
}
