//! The recorder's write cost: one million rows (half hits, half fix lines of
//! 543 bytes, as the daemon records at 20,000 hits/s) written through
//! `recording::Store::write` in batches of 10,000, into a fresh file in the
//! temporary directory; only the writes are timed. With `--with-replay-indexes`
//! the file first gets the `(run_id, shard, seq)` indexes that recordings kept
//! before the fifth session, so one build measures both. docs/recording.md
//! quotes it.
//!
//! `cargo run --release --example record_rate -- [--with-replay-indexes] [rows]`
//! (default 1,000,000, rounded up to an even number: a hit and its line).

use std::time::Instant;

use beamfix::config::Config;
use beamfix::model::{EmitterId, Hit, SensorIndex};
use beamfix::recording::{Entry, OutputKind, Store};

/// Entries a batch holds (the recorder commits up to 32,768).
const BATCH: usize = 10_000;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let with_indexes = args.iter().any(|a| a == "--with-replay-indexes");
    let rows: usize = args
        .iter()
        .find_map(|a| a.parse().ok())
        .unwrap_or(1_000_000);
    let config = Config::embedded_default()?;
    let path =
        std::env::temp_dir().join(format!("beamfix-record-rate-{}.sqlite", std::process::id()));
    let mut store = Store::create(&path, &config.source_toml, 2, 0)?;
    if with_indexes {
        rusqlite::Connection::open(&path)?.execute_batch(
            "CREATE INDEX hits_by_order ON hits (run_id, shard, seq);
             CREATE INDEX outputs_by_order ON outputs (run_id, shard, seq);
             CREATE INDEX expiries_by_order ON expiries (run_id, shard, seq);",
        )?;
    }
    let line = format!("{{\"type\":\"fix\",\"pad\":\"{}\"}}", "x".repeat(520));
    let mut writing = std::time::Duration::ZERO;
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
                solve_one_in: 1,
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
        let started = Instant::now();
        store.write(&batch, &config.network)?;
        writing += started.elapsed();
    }
    let elapsed_s = writing.as_secs_f64();
    let bytes = std::fs::metadata(&path).map_or(0, |m| m.len());
    drop(store);
    for suffix in ["", "-wal", "-shm"] {
        let mut p = path.clone().into_os_string();
        p.push(suffix);
        let _ = std::fs::remove_file(p);
    }
    println!(
        "record_rate{}: {written} rows written in {elapsed_s:.2} s = {:.0} rows/s ({:.2} us a row); file {bytes} bytes",
        if with_indexes { " --with-replay-indexes" } else { "" },
        written as f64 / elapsed_s,
        elapsed_s * 1e6 / written as f64
    );
    Ok(())
}
