//! What a daemon engine adds to `locate`'s core on the same hits: the synthetic
//! fleet of the daemon benchmarks (seed 1) pushed through a
//! [`Pipeline`](beamfix::pipeline::Pipeline) (grouping and solving, as `locate`
//! runs it, without decoding or writing) and then through an
//! [`Engine`](beamfix::engine::Engine) (the same pipeline plus tracking, sensor
//! status and the snapshots' bookkeeping), in turn, one thread, `rounds` times.
//! It prints both rates and their ratio for each round; on a VM whose speed
//! moves within minutes, the ratio within a round is the figure.
//!
//! `cargo run --release --example engine_vs_pipeline [vessels] [data_s] [rounds]`
//! (defaults 2000, 41.7 and 3). Figures: docs/performance.md, thirteenth session.

use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use beamfix::config::{Config, Method};
use beamfix::engine::Engine;
use beamfix::loadtest;
use beamfix::pipeline::{Output, Pipeline};

fn arg<T: std::str::FromStr>(n: usize, default: T) -> Result<T> {
    std::env::args()
        .nth(n)
        .map_or(Ok(default), |s| s.parse().ok().context("a number"))
}

fn main() -> Result<()> {
    let vessels: usize = arg(1, 2000)?;
    let data_s: f64 = arg(2, 41.7)?;
    let rounds: usize = arg(3, 3)?;
    let scenario = loadtest::fleet(vessels, data_s, 1)?;
    let hits = scenario.run().hits;
    let mut config = scenario.config.clone();
    config.solver.method = Method::Wls;
    let config = Arc::new(config);
    for round in 1..=rounds {
        let mut pipeline = Pipeline::new(Config::clone(&config), Method::Wls);
        let started = Instant::now();
        let mut fixes = 0_u64;
        for h in &hits {
            if let Ok(Output::Fix(_)) = pipeline.push(h) {
                fixes += 1;
            }
        }
        let pipeline_s = started.elapsed().as_secs_f64();
        let mut engine = Engine::new(Arc::clone(&config));
        let started = Instant::now();
        // Process time advances a nanosecond a hit: no track goes stale.
        for (n, h) in (0_i64..).zip(&hits) {
            engine.push(h, n, i64::MAX);
        }
        let engine_s = started.elapsed().as_secs_f64();
        let n = hits.len() as f64;
        println!(
            "round {round}: {} hits, {fixes} fixes; pipeline {:.0} hits/s, engine {:.0} hits/s; \
             engine / pipeline time {:.2}",
            hits.len(),
            n / pipeline_s,
            n / engine_s,
            engine_s / pipeline_s
        );
    }
    Ok(())
}
