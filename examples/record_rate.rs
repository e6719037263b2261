//! The recorder's write cost: one million rows (half hits, half fix lines of
//! 550 bytes, as the daemon records at 20,000 hits/s) written through
//! `recording::Store::write` in batches of 10,000, into a fresh file in the
//! temporary directory, timed. docs/recording.md quotes it.
//!
//! `cargo run --release --example record_rate [rows]` (default 1,000,000).

use std::time::Instant;

use beamfix::config::Config;
use beamfix::model::{EmitterId, Hit, SensorIndex};
use beamfix::recording::{Entry, OutputKind, Store};

/// Entries a batch holds (the recorder commits up to 32,768).
const BATCH: usize = 10_000;

fn main() -> anyhow::Result<()> {
    let rows: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(1_000_000);
    let config = Config::embedded_default()?;
    let path =
        std::env::temp_dir().join(format!("beamfix-record-rate-{}.sqlite", std::process::id()));
    let mut store = Store::create(&path, &config.source_toml, 2, 0)?;
    let line = format!("{{\"type\":\"fix\",\"pad\":\"{}\"}}", "x".repeat(520));
    let started = Instant::now();
    let mut seq = 0_u64;
    let mut written = 0;
    while written < rows {
        let mut batch = Vec::with_capacity(BATCH);
        while batch.len() < BATCH && written + batch.len() < rows {
            let t_ns = 1_700_000_000_000_000_000 + i64::try_from(seq)? * 50_000;
            let emitter = EmitterId::new(&format!("E-{}", seq % 2000));
            let shard = u16::try_from(seq % 2)?;
            batch.push(Entry::Hit {
                shard,
                seq,
                wall_ns: t_ns,
                hit: Hit {
                    sensor: SensorIndex(u16::try_from(seq % 6)?),
                    emitter: emitter.clone(),
                    t_ns,
                    seq: None,
                    rssi_dbm: None,
                },
                rejected: None,
            });
            batch.push(Entry::Output {
                shard,
                seq,
                wall_ns: t_ns,
                kind: OutputKind::Fix,
                emitter,
                t_ns,
                line: line.clone(),
            });
            seq += 1;
        }
        written += batch.len();
        store.write(&batch, &config.network)?;
    }
    let elapsed = started.elapsed().as_secs_f64();
    let bytes = std::fs::metadata(&path).map_or(0, |m| m.len());
    drop(store);
    for suffix in ["", "-wal", "-shm"] {
        let mut p = path.clone().into_os_string();
        p.push(suffix);
        let _ = std::fs::remove_file(p);
    }
    println!(
        "record_rate: {written} rows in {elapsed:.2} s = {:.0} rows/s ({:.2} us a row); file {bytes} bytes",
        written as f64 / elapsed,
        elapsed * 1e6 / written as f64
    );
    Ok(())
}
