//! Runs the synthetic fleet of the daemon benchmarks (`beamfix bench ingest` and
//! `latency`, 2,000 vessels, seed 1) through one daemon engine (grouping,
//! solving, tracking, sensor status) on one thread, and prints the hits, fixes
//! and no-fixes and the wall-clock time. What one engine thread costs per hit,
//! without the sockets, the queue or the JSON; for instruction counts, which a
//! noisy machine does not change, run it under callgrind, built at the baseline
//! CPU level (valgrind 3.19 stops the x86-64-v3 build in the tracker with
//! SIGILL: docs/build.md, "Valgrind"):
//!
//! ```sh
//! CARGO_TARGET_DIR=/tmp/tbase RUSTFLAGS="-C target-cpu=x86-64" \
//!     cargo build --release --example fleet_engine
//! valgrind --tool=callgrind --collect-atstart=no \
//!     --toggle-collect='*Engine*push*' \
//!     /tmp/tbase/release/examples/fleet_engine [vessels] [data_s]   # Collected / hits
//! ```

use std::sync::Arc;
use std::time::Instant;

use beamfix::config::Method;
use beamfix::engine::{Engine, Step};
use beamfix::loadtest;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let vessels: usize = args.next().map_or(Ok(2000), |v| v.parse())?;
    // The latency benchmark's data span: 200,000 hits at 2.4 hits/s per vessel.
    let data_s: f64 = args.next().map_or(Ok(41.7), |v| v.parse())?;
    let scenario = loadtest::fleet(vessels, data_s, 1)?;
    let hits = scenario.run().hits;
    let mut config = scenario.config.clone();
    config.solver.method = Method::Wls;
    let mut engine = Engine::new(Arc::new(config));
    let (mut fixes, mut nofixes) = (0_u64, 0_u64);
    let started = Instant::now();
    for (n, h) in (0_i64..).zip(&hits) {
        // Process time advances a nanosecond a hit: no track goes stale.
        match engine.push(h, n, i64::MAX) {
            Step::Fix { .. } => fixes += 1,
            Step::NoFix { .. } => nofixes += 1,
            _ => {}
        }
    }
    let elapsed_s = started.elapsed().as_secs_f64();
    println!(
        "{} hits from {vessels} vessels -> {fixes} fixes, {nofixes} no-fixes in {elapsed_s:.3} s: \
         {:.0} hits/s on one engine",
        hits.len(),
        hits.len() as f64 / elapsed_s
    );
    Ok(())
}
