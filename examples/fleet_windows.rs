//! Runs the synthetic fleet of the daemon benchmarks (`beamfix bench latency`,
//! 2,000 vessels, seed 1) through the core's pipeline on one thread and prints
//! how long the windows took: the tail of that distribution is what queues hits
//! behind it in an engine. Wall-clock per window (noisy on a shared machine);
//! for instruction counts run it under callgrind:
//!
//! ```sh
//! cargo build --release --example fleet_windows
//! target/release/examples/fleet_windows [wls|paper] [vessels] [data_s]
//! valgrind --tool=callgrind --collect-atstart=no \
//!     --toggle-collect='beamfix::pipeline::Pipeline::push' \
//!     target/release/examples/fleet_windows wls   # Collected / hits
//! ```

use std::time::Instant;

use beamfix::config::Method;
use beamfix::loadtest;
use beamfix::pipeline::{Output, Pipeline};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let method: Method = args
        .next()
        .map_or(Ok(Method::Wls), |m| m.parse())
        .map_err(anyhow::Error::msg)?;
    let vessels: usize = args.next().map_or(Ok(2000), |v| v.parse())?;
    // The latency benchmark's data span: 200,000 hits at 2.4 hits/s per vessel.
    let data_s: f64 = args.next().map_or(Ok(41.7), |v| v.parse())?;
    let scenario = loadtest::fleet(vessels, data_s, 1)?;
    let hits = scenario.run().hits;
    let mut pipeline = Pipeline::new(scenario.config.clone(), method);
    let mut window_us = Vec::with_capacity(hits.len());
    let (mut fixes, mut nofixes) = (0_usize, 0_usize);
    let started = Instant::now();
    for h in &hits {
        let t = Instant::now();
        let out = pipeline.push(h);
        let dt = t.elapsed().as_secs_f64() * 1e6;
        match out {
            Ok(Output::Fix(_)) => fixes += 1,
            Ok(Output::NoFix(_)) => nofixes += 1,
            _ => continue,
        }
        window_us.push(dt);
    }
    let total_s = started.elapsed().as_secs_f64();
    window_us.sort_by(f64::total_cmp);
    let q = |p: f64| loadtest::quantile(&window_us, p);
    let mean = window_us.iter().sum::<f64>() / window_us.len().max(1) as f64;
    println!(
        "{} hits, {fixes} fixes, {nofixes} no-fixes in {total_s:.2} s ({:.0} hits/s); \
         per window (us): mean {mean:.1}  p50 {:.1}  p90 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}",
        hits.len(),
        hits.len() as f64 / total_s,
        q(0.5),
        q(0.9),
        q(0.99),
        q(0.999),
        window_us.last().copied().unwrap_or(f64::NAN),
    );
    Ok(())
}
