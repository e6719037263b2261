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

use beamfix::evaluate;
use beamfix::sim::track::Track;
use beamfix::solver::{paper, wls, Hint, RatePrior, Window};
use nalgebra::Vector2;

const ITERATIONS: usize = 20_000;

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
    let (config, obs, fix) = evaluate::steady_window(track);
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
            period_s: Some(fix.solution.period_s),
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
