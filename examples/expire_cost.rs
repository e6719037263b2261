//! What an engine's periodic work costs, which handles no hit meanwhile:
//! `cargo run --release --example expire_cost [vessels] [engines]` (defaults
//! 4000 and 4).
//!
//! Each engine is fed 8 s of the synthetic Rhine fleet of `bench latency`.
//! First, three snapshot rounds are taken as the daemon takes them (32 vessels
//! a step, the replaced snapshot handed back), with every vessel changed
//! between rounds. Then come the expiry passes:
//! - ten passes a second apart with nothing due (the common case, once a
//!   second in the daemon);
//! - a pass with every emitter due in the grouping stage;
//! - a pass with every track due (a fleet that fell silent at once).
//!
//! Figures go to docs/performance.md.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use beamfix::engine::{Engine, Snapshot};

const S: i64 = 1_000_000_000;

fn arg(n: usize, default: usize) -> Result<usize> {
    std::env::args()
        .nth(n)
        .map_or(Ok(default), |s| s.parse().context("a count"))
}

fn main() -> Result<()> {
    let vessels = arg(1, 4000)?;
    let engines_n = arg(2, 4)?;
    let scenario = beamfix::loadtest::fleet(vessels, 8.0, 1)?;
    let hits = scenario.run().hits;
    let last_ns = hits.last().context("no hits")?.t_ns;
    let config = Arc::new(scenario.config);
    let mut engines: Vec<Engine> = (0..engines_n)
        .map(|_| {
            let mut engine = Engine::new(Arc::clone(&config));
            for h in &hits {
                engine.push(h, h.t_ns, h.t_ns);
            }
            engine
        })
        .collect();
    // Snapshot rounds as the daemon takes them: 32 vessels a step, the latest
    // snapshot held (the watch channel), the replaced one handed back.
    {
        let mut engine = Engine::new(Arc::clone(&config));
        let thirds = [
            hits.len() - vessels * 6,
            hits.len() - vessels * 3,
            hits.len(),
        ];
        let mut held = Arc::new(Snapshot::default());
        let mut from = 0;
        for (round, to) in thirds.into_iter().enumerate() {
            for h in &hits[from..to] {
                engine.push(h, h.t_ns, h.t_ns);
            }
            from = to;
            let started = Instant::now();
            let mut times = Vec::new();
            let next = loop {
                let t = Instant::now();
                let s = engine.snapshot_step(0, 32);
                times.push(t.elapsed());
                if let Some(s) = s {
                    break s;
                }
            };
            let took = started.elapsed();
            times.sort_unstable();
            let steps = times.len();
            let longest = times.last().copied().unwrap_or(Duration::ZERO);
            let p99 = times[steps * 99 / 100];
            let t = Instant::now();
            let replaced = std::mem::replace(&mut held, Arc::new(next));
            engine.recycle(replaced);
            println!(
                "snapshot round {}: {:.2} ms in {steps} steps, p99 step {:.3} ms, longest {:.3} ms, handing back the replaced one {:.3} ms, {} vessels, {} copies so far",
                round + 1,
                took.as_secs_f64() * 1e3,
                p99.as_secs_f64() * 1e3,
                longest.as_secs_f64() * 1e3,
                t.elapsed().as_secs_f64() * 1e3,
                held.vessels.len(),
                engine.snapshot_copies()
            );
        }
    }
    let tracks = engines.first().map_or(0, Engine::active_vessels);
    println!(
        "{engines_n} engines, each {} hits of {vessels} vessels, {tracks} tracks",
        hits.len()
    );

    let started = Instant::now();
    for engine in &mut engines {
        for k in 1..=10 {
            engine.expire(last_ns + k * S, last_ns);
        }
    }
    let idle = started.elapsed();
    println!(
        "nothing due: {:.2} us a pass ({} passes)",
        idle.as_secs_f64() * 1e6 / (10 * engines_n) as f64,
        10 * engines_n
    );

    // The grouping stage expires on data time: one hit of a new emitter moves
    // it 200 s on (the tracks' expiry runs on process time, kept still here).
    let mut late = hits[0].clone();
    late.emitter = beamfix::model::EmitterId::new("E-LATE");
    late.t_ns = last_ns + 200 * S;
    let started = Instant::now();
    let mut tracks_gone = 0;
    for engine in &mut engines {
        engine.push(&late, last_ns, late.t_ns);
        tracks_gone += engine.expire(last_ns, late.t_ns).len();
    }
    let grouping = started.elapsed();
    println!(
        "every emitter due in the grouping stage: {:.2} ms a pass, {:.2} us an emitter ({tracks_gone} tracks gone)",
        grouping.as_secs_f64() * 1e3 / engines_n as f64,
        grouping.as_secs_f64() * 1e6 / (vessels * engines_n) as f64
    );

    let started = Instant::now();
    let mut gone = 0;
    for engine in &mut engines {
        gone += engine.expire(last_ns + 200 * S, last_ns + 200 * S).len();
    }
    let all = started.elapsed();
    println!(
        "every track due: {:.2} ms a pass, {:.2} us a vessel ({gone} gone)",
        all.as_secs_f64() * 1e3 / engines_n as f64,
        all.as_secs_f64() * 1e6 / gone.max(1) as f64
    );
    Ok(())
}
