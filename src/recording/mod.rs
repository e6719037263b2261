//! The recording of what the daemon did, for incident investigation and exact
//! replay: every hit an engine handled (accepted or rejected by the pipeline),
//! every fix and no-fix line it produced, and the pipeline expiries between them,
//! in an embedded SQLite database ([`store`], docs/recording.md).
//!
//! The engine threads never write: they hand [`Entry`]s to a bounded queue
//! ([`Recorder::record`], never blocking; a full queue drops the entry and counts
//! it in `beamfix_recording_dropped_total`). One recorder thread ([`run`]) writes
//! them in batched transactions, committed at least every
//! `recording.commit_interval_ms`, and applies retention.
//!
//! [`replay`] runs a recording's hits through the same [`Pipeline`], shard by
//! shard in the engine's order, with the configuration the run recorded, and
//! compares each fix and no-fix line with the recorded one byte for byte.

pub mod command;
pub mod store;

use std::io::Write;
use std::path::Path;
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::config::{Config, RecordingConfig};
use crate::metrics::Metrics;
use crate::model::{EmitterId, Hit};
use crate::pipeline::{Output as PipelineOutput, Pipeline};
use crate::records::{FixRecord, NoFixRecord};

pub use store::{Pruned, Reader, Store, SCHEMA_VERSION};

/// Why recording, replay or export failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("SQLite: {0}")]
    Sqlite(#[from] rusqlite::Error),
    #[error("I/O: {0}")]
    Io(#[from] std::io::Error),
    #[error("{path}: no such recording")]
    Missing { path: String },
    #[error("not a beamfix recording (no schema_version)")]
    NotARecording,
    #[error("recording schema version {found}, this beamfix reads version {expected}")]
    SchemaVersion { found: i64, expected: i64 },
    #[error("the database would not switch to WAL mode (journal mode {mode})")]
    NoWal { mode: String },
    #[error("the recorded configuration of run {run_id} is invalid: {reason}")]
    Config { run_id: i64, reason: String },
    #[error("recorded hit of sensor {sensor:?}, which the recorded configuration lacks")]
    UnknownSensor { sensor: String },
}

/// Which line an output is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputKind {
    Fix,
    NoFix,
}

impl OutputKind {
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Fix => "fix",
            Self::NoFix => "nofix",
        }
    }
}

/// One thing to record. `seq` numbers an engine shard's hits and expiries in the
/// order it handled them; an output carries the `seq` of the hit that led to it.
/// `wall_ns` is the wall clock when the engine handled it (retention goes by it).
#[derive(Debug, Clone)]
pub enum Entry {
    Hit {
        shard: u16,
        seq: u64,
        wall_ns: i64,
        hit: Hit,
        /// The pipeline's rejection label, when it rejected the hit.
        rejected: Option<&'static str>,
        /// One in how many of each emitter's windows the engine was solving
        /// ([`crate::engine::Engine::solving_one_in`]); replay solves the same.
        solve_one_in: u32,
    },
    Output {
        shard: u16,
        seq: u64,
        wall_ns: i64,
        kind: OutputKind,
        emitter: EmitterId,
        t_ns: i64,
        /// The JSON line, without its newline.
        line: String,
    },
    /// The pipeline forgot emitters silent since `data_ns` minus the timeout.
    Expiry {
        shard: u16,
        seq: u64,
        wall_ns: i64,
        data_ns: i64,
    },
}

/// Label of [`Metrics::recording_dropped`] for a full queue.
pub const DROP_QUEUE_FULL: &str = "queue_full";
/// Label of [`Metrics::recording_dropped`] for rows a failed write lost.
pub const DROP_WRITE_ERROR: &str = "write_error";

/// The engines' side of the recorder: a bounded queue that never blocks.
#[derive(Debug, Clone)]
pub struct Recorder {
    tx: SyncSender<Entry>,
    dropped: prometheus::IntCounter,
}

impl Recorder {
    /// Queues `entry`; when the queue is full the entry is dropped and counted.
    pub fn record(&self, entry: Entry) {
        match self.tx.try_send(entry) {
            Ok(()) => {}
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => self.dropped.inc(),
        }
    }
}

/// Opens the recording of `config` and starts a run in it; returns the engines'
/// handle and the queue the recorder thread ([`run`]) drains.
pub fn open(
    config: &Config,
    metrics: &Metrics,
    wall_ns: i64,
) -> Result<(Recorder, Receiver<Entry>, Store), RecordingError> {
    let rec = &config.recording;
    let store = Store::create(
        &rec.path,
        &config.source_toml,
        config.server.engine_shards,
        wall_ns,
    )?;
    let (tx, rx) = std::sync::mpsc::sync_channel(rec.queue_capacity);
    let recorder = Recorder {
        tx,
        dropped: metrics
            .recording_dropped
            .with_label_values(&[DROP_QUEUE_FULL]),
    };
    Ok((recorder, rx, store))
}

/// Entries written in one transaction at most, so that a burst cannot hold
/// unbounded memory while it waits for its commit.
const MAX_BATCH: usize = 32_768;

/// Rows one retention pass deletes from each table, at most: a pass of this
/// size takes tens of milliseconds, so the recorder drains its queue between
/// passes; one pass per commit deletes faster than 20,000 hits/s arrive.
const PRUNE_ROWS_PER_PASS: i64 = 20_000;

/// The recorder thread: writes what the queue holds, committing at least every
/// `commit_interval`, applies retention every `prune_interval`, and returns once
/// every [`Recorder`] is gone and the queue is drained (the engines stopped).
pub fn run(
    mut store: Store,
    rx: Receiver<Entry>,
    config: Arc<Config>,
    metrics: Metrics,
    wall_clock_ns: fn() -> i64,
) {
    let rec: &RecordingConfig = &config.recording;
    let net = &config.network;
    let mut batch: Vec<Entry> = Vec::with_capacity(4096);
    let mut last_commit = Instant::now();
    let mut last_prune = Instant::now();
    let mut prune_pending = false;
    let rows = |kind: &str| metrics.recording_rows.with_label_values(&[kind]);
    let (hit_rows, fix_rows, nofix_rows, expiry_rows) =
        (rows("hit"), rows("fix"), rows("nofix"), rows("expiry"));
    let write_errors = metrics
        .recording_dropped
        .with_label_values(&[DROP_WRITE_ERROR]);
    tracing::info!(
        path = %rec.path.display(),
        run = store.run_id(),
        commit_interval = ?rec.commit_interval,
        "recording"
    );
    let flush = |store: &mut Store, batch: &mut Vec<Entry>| {
        if batch.is_empty() {
            return;
        }
        let started = Instant::now();
        match store.write(batch, net) {
            Ok(w) => {
                hit_rows.inc_by(w.hits);
                fix_rows.inc_by(w.fixes);
                nofix_rows.inc_by(w.nofixes);
                expiry_rows.inc_by(w.expiries);
            }
            Err(e) => {
                write_errors.inc_by(batch.len() as u64);
                tracing::error!(error = %e, rows = batch.len(), "recording: a batch was lost");
            }
        }
        metrics
            .recording_commit_seconds
            .observe(started.elapsed().as_secs_f64());
        batch.clear();
    };
    loop {
        let wait = rec
            .commit_interval
            .saturating_sub(last_commit.elapsed())
            .max(Duration::from_millis(1));
        let disconnected = match rx.recv_timeout(wait) {
            Ok(e) => {
                batch.push(e);
                while batch.len() < MAX_BATCH {
                    match rx.try_recv() {
                        Ok(e) => batch.push(e),
                        Err(_) => break,
                    }
                }
                false
            }
            Err(RecvTimeoutError::Timeout) => false,
            Err(RecvTimeoutError::Disconnected) => true,
        };
        let mut committed = false;
        if disconnected || batch.len() >= MAX_BATCH || last_commit.elapsed() >= rec.commit_interval
        {
            flush(&mut store, &mut batch);
            last_commit = Instant::now();
            committed = true;
        }
        if disconnected {
            break;
        }
        // Retention every prune interval, in bounded passes: while a pass leaves
        // work, the next runs after the next commit instead of a whole interval
        // later, so the queue is drained between passes.
        if (prune_pending && committed) || last_prune.elapsed() >= rec.prune_interval {
            last_prune = Instant::now();
            let max_age_ns = rec
                .max_age
                .map(|d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX));
            match store.prune(
                wall_clock_ns(),
                max_age_ns,
                rec.max_size_bytes,
                PRUNE_ROWS_PER_PASS,
            ) {
                Ok(p) => {
                    metrics.recording_pruned_rows.inc_by(p.rows);
                    prune_pending = p.more;
                }
                Err(e) => {
                    prune_pending = false;
                    tracing::error!(error = %e, "recording: retention failed");
                }
            }
        }
    }
    tracing::info!("recording closed");
}

/// A fix's line as the daemon records it and `locate` writes it (no newline).
#[must_use]
pub fn fix_line(fix: &crate::pipeline::Fix, net: &crate::config::Network) -> String {
    let mut out = Vec::with_capacity(512);
    FixRecord::new(fix, net).write_line(&mut out);
    out.pop();
    String::from_utf8(out).unwrap_or_default()
}

/// A no-fix's line as the daemon records it and `locate` writes it (no newline).
#[must_use]
pub fn nofix_line(nofix: &crate::pipeline::NoFix, net: &crate::config::Network) -> String {
    serde_json::to_string(&NoFixRecord::new(nofix, net)).unwrap_or_default()
}

/// What [`replay`] found.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct ReplaySummary {
    pub runs: u64,
    pub hits: u64,
    /// Lines replay produced.
    pub outputs: u64,
    /// Recorded lines replay produced identically.
    pub identical: u64,
    /// Lines that differ, or that only one side has.
    pub mismatches: u64,
    /// Gaps in a shard's sequence numbers: entries the recorder dropped (or
    /// retention deleted), after which replay cannot be expected to agree.
    pub gaps: u64,
    /// The first few mismatches, described.
    pub examples: Vec<String>,
}

const MISMATCH_EXAMPLES: usize = 5;

/// Re-runs every run of the recording at `path` through the pipeline and compares
/// the lines with the recorded ones; the replayed lines (with newlines) go to
/// `output` in the engine's order, run by run and shard by shard.
pub fn replay(path: &Path, output: &mut dyn Write) -> Result<ReplaySummary, RecordingError> {
    let reader = Reader::open(path)?;
    let mut summary = ReplaySummary::default();
    for run in reader.runs()? {
        summary.runs += 1;
        let config = Config::from_toml(&run.config_toml).map_err(|e| RecordingError::Config {
            run_id: run.run_id,
            reason: e.to_string(),
        })?;
        for shard in 0..run.engine_shards {
            let events = reader.events(run.run_id, shard, &config.network)?;
            let recorded = reader.outputs(run.run_id, shard)?;
            replay_shard(
                &config,
                &events,
                &recorded,
                output,
                &mut summary,
                run.run_id,
                shard,
            )?;
        }
    }
    output.flush()?;
    Ok(summary)
}

fn replay_shard(
    config: &Config,
    events: &[store::Event],
    recorded: &[store::Output],
    output: &mut dyn Write,
    summary: &mut ReplaySummary,
    run_id: i64,
    shard: usize,
) -> Result<(), RecordingError> {
    let mut pipeline = Pipeline::new(config.clone(), config.solver.method);
    let net = &config.network;
    let mut expected = recorded.iter().peekable();
    let mut next_seq = None::<u64>;
    let mismatch = |summary: &mut ReplaySummary, what: String| {
        summary.mismatches += 1;
        if summary.examples.len() < MISMATCH_EXAMPLES {
            summary
                .examples
                .push(format!("run {run_id} shard {shard}: {what}"));
        }
    };
    for event in events {
        let seq = match event {
            store::Event::Hit { seq, .. } | store::Event::Expiry { seq, .. } => *seq,
        };
        if next_seq.is_some_and(|n| seq != n) {
            summary.gaps += 1;
        }
        next_seq = Some(seq + 1);
        // Recorded lines whose hit was not recorded (dropped) come first.
        while let Some(r) = expected.next_if(|r| r.seq < seq) {
            mismatch(
                summary,
                format!("seq {}: recorded {} not replayed", r.seq, r.kind),
            );
        }
        let (hit, solve_one_in) = match event {
            store::Event::Expiry { data_ns, .. } => {
                pipeline.expire(*data_ns);
                continue;
            }
            store::Event::Hit {
                hit, solve_one_in, ..
            } => (hit, *solve_one_in),
        };
        summary.hits += 1;
        let line = match pipeline.push_solving_one_in(hit, solve_one_in) {
            Ok(PipelineOutput::Fix(fix)) => fix_line(&fix, net),
            Ok(PipelineOutput::NoFix(nofix)) => nofix_line(&nofix, net),
            Ok(PipelineOutput::Pending(_)) | Err(_) => {
                if let Some(r) = expected.next_if(|r| r.seq == seq) {
                    mismatch(
                        summary,
                        format!("seq {seq}: recorded {} not replayed", r.kind),
                    );
                }
                continue;
            }
        };
        summary.outputs += 1;
        output.write_all(line.as_bytes())?;
        output.write_all(b"\n")?;
        match expected.next_if(|r| r.seq == seq) {
            Some(r) if r.line == line => summary.identical += 1,
            Some(r) => mismatch(
                summary,
                format!("seq {seq}: recorded {} replayed {}", r.line, line),
            ),
            None => mismatch(
                summary,
                format!("seq {seq}: replayed {line}, none recorded"),
            ),
        }
    }
    for r in expected {
        mismatch(
            summary,
            format!("seq {}: recorded {} not replayed", r.seq, r.kind),
        );
    }
    Ok(())
}

/// What [`export`] writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportWhat {
    /// Hit lines (the hit format, for `locate` or `simulate --send`-style feeding).
    Hits,
    /// The recorded fix and no-fix lines.
    Fixes,
}

/// Writes the records with `from_ns <= t_ns < to_ns` as NDJSON, in time order;
/// returns how many.
pub fn export(
    path: &Path,
    what: ExportWhat,
    from_ns: i64,
    to_ns: i64,
    output: &mut dyn Write,
) -> Result<u64, RecordingError> {
    let reader = Reader::open(path)?;
    let n = match what {
        ExportWhat::Fixes => reader.outputs_between(from_ns, to_ns, |line| {
            output.write_all(line.as_bytes())?;
            output.write_all(b"\n")?;
            Ok(())
        })?,
        ExportWhat::Hits => reader.hits_between(from_ns, to_ns, |h| {
            let record = HitExport {
                sensor: &h.sensor,
                emitter: &h.emitter,
                t_ns: h.t_ns,
                seq: h.sensor_seq,
                rssi_dbm: h.rssi_dbm,
                rejected: h.rejected.as_deref(),
            };
            serde_json::to_writer(&mut *output, &record).map_err(std::io::Error::from)?;
            output.write_all(b"\n")?;
            Ok(())
        })?,
    };
    output.flush()?;
    Ok(n)
}

/// An exported hit: the hit line format, plus the pipeline's rejection label when
/// it rejected the hit (an optional field `locate` ignores).
#[derive(Debug, serde::Serialize)]
struct HitExport<'a> {
    sensor: &'a str,
    emitter: &'a str,
    t_ns: i64,
    #[serde(skip_serializing_if = "Option::is_none")]
    seq: Option<i64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    rssi_dbm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    rejected: Option<&'a str>,
}

/// Parses a time bound: integer nanoseconds since the Unix epoch, or an RFC 3339
/// UTC instant (`2023-10-03T10:15:00Z`, fractional seconds allowed).
pub fn parse_time_ns(text: &str) -> Result<i64, String> {
    if let Ok(ns) = text.parse::<i64>() {
        return Ok(ns);
    }
    let bad = || format!("{text:?}: expected ns since the epoch or YYYY-MM-DDTHH:MM:SS[.f]Z");
    let rest = text.strip_suffix('Z').ok_or_else(bad)?;
    let (date, time) = rest.split_once('T').ok_or_else(bad)?;
    let mut d = date.splitn(3, '-').map(str::parse::<i64>);
    let (Some(Ok(y)), Some(Ok(m)), Some(Ok(day))) = (d.next(), d.next(), d.next()) else {
        return Err(bad());
    };
    let (hms, frac) = time.split_once('.').unwrap_or((time, ""));
    let mut t = hms.splitn(3, ':').map(str::parse::<i64>);
    let (Some(Ok(hh)), Some(Ok(mm)), Some(Ok(ss))) = (t.next(), t.next(), t.next()) else {
        return Err(bad());
    };
    if !(1..=12).contains(&m) || !(1..=31).contains(&day) || hh > 23 || mm > 59 || ss > 60 {
        return Err(bad());
    }
    if frac.len() > 9 || !frac.bytes().all(|b| b.is_ascii_digit()) {
        return Err(bad());
    }
    let frac_ns = if frac.is_empty() {
        0
    } else {
        frac.parse::<i64>().map_err(|_| bad())? * 10_i64.pow(9 - frac.len() as u32)
    };
    // Days from the civil date (Howard Hinnant's algorithm).
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + day - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146_097 + doe - 719_468;
    Ok((((days * 24 + hh) * 60 + mm) * 60 + ss) * 1_000_000_000 + frac_ns)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::Scenario;

    fn temp_path(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("beamfix-rec-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        dir.join("rec.sqlite")
    }

    /// Records a simulated run the way the engine does (one shard), solving
    /// one in `solve_one_in(i)` windows at the `i`-th hit, returning the lines
    /// written.
    fn record_run(
        path: &Path,
        config: &Config,
        hits: &[Hit],
        solve_one_in: &dyn Fn(usize) -> u32,
    ) -> Vec<String> {
        let mut store = Store::create(path, &config.source_toml, 1, 0).expect("create");
        let mut pipeline = Pipeline::new(config.clone(), config.solver.method);
        let mut entries = Vec::new();
        let mut lines = Vec::new();
        for (i, h) in hits.iter().enumerate() {
            let seq = i as u64;
            let one_in = solve_one_in(i);
            let out = pipeline.push_solving_one_in(h, one_in);
            entries.push(Entry::Hit {
                shard: 0,
                seq,
                wall_ns: 0,
                hit: h.clone(),
                rejected: out.as_ref().err().map(|r| r.reason()),
                solve_one_in: one_in,
            });
            let (kind, line, t_ns, emitter) = match out {
                Ok(PipelineOutput::Fix(f)) => (
                    OutputKind::Fix,
                    fix_line(&f, &config.network),
                    f.t_ns,
                    f.emitter,
                ),
                Ok(PipelineOutput::NoFix(n)) => (
                    OutputKind::NoFix,
                    nofix_line(&n, &config.network),
                    n.t_ns,
                    n.emitter,
                ),
                _ => continue,
            };
            lines.push(line.clone());
            entries.push(Entry::Output {
                shard: 0,
                seq,
                wall_ns: 0,
                kind,
                emitter,
                t_ns,
                line,
            });
        }
        for chunk in entries.chunks(1000) {
            store.write(chunk, &config.network).expect("write");
        }
        lines
    }

    /// The demo scenario run for `duration_s` and recorded into a fresh file
    /// named after `name`: the file, the scenario, its hits and the lines
    /// recorded.
    fn recorded_demo(
        name: &str,
        duration_s: f64,
    ) -> (std::path::PathBuf, Scenario, Vec<Hit>, Vec<String>) {
        let path = temp_path(name);
        let mut sc = Scenario::from_toml(crate::config::EMBEDDED_DEFAULT).expect("scenario");
        sc.simulation.duration_s = duration_s;
        let hits = sc.run().hits;
        let lines = record_run(&path, &sc.config, &hits, &|_| 1);
        (path, sc, hits, lines)
    }

    #[test]
    fn a_recorded_run_replays_to_identical_lines() {
        let (path, _, _, lines) = recorded_demo("replay", 120.0);
        assert!(lines.len() > 300, "{}", lines.len());
        let mut out = Vec::new();
        let s = replay(&path, &mut out).expect("replay");
        assert_eq!(s.mismatches, 0, "{:?}", s.examples);
        assert_eq!(s.identical, lines.len() as u64);
        assert_eq!(
            String::from_utf8(out).expect("utf8"),
            lines.join("\n") + "\n"
        );
    }

    #[test]
    fn a_run_recorded_while_shedding_solves_replays_to_identical_lines() {
        let path = temp_path("shed");
        let mut sc = Scenario::from_toml(crate::config::EMBEDDED_DEFAULT).expect("scenario");
        sc.simulation.duration_s = 120.0;
        let hits = sc.run().hits;
        let every = record_run(&temp_path("shed-every"), &sc.config, &hits, &|_| 1);
        // Spells of every window, one in two and one in four, as a backlog
        // comes and goes.
        let lines = record_run(&path, &sc.config, &hits, &|i| [1, 2, 4][(i / 300) % 3]);
        assert!(
            lines.len() * 10 < every.len() * 8,
            "shed {} of {}",
            lines.len(),
            every.len()
        );
        let mut out = Vec::new();
        let s = replay(&path, &mut out).expect("replay");
        assert_eq!(s.mismatches, 0, "{:?}", s.examples);
        assert_eq!(s.identical, lines.len() as u64);
    }

    #[test]
    fn a_recording_from_before_shedding_replays_with_every_window_solved_and_is_brought_up_to_date()
    {
        let (path, sc, _, lines) = recorded_demo("v1", 60.0);
        // Made as the first schema made it: without the column, at version 1.
        let conn = rusqlite::Connection::open(&path).expect("open");
        conn.execute_batch(
            "ALTER TABLE hits DROP COLUMN solve_one_in;
             UPDATE schema_version SET version = 1;",
        )
        .expect("to version 1");
        drop(conn);
        let s = replay(&path, &mut std::io::sink()).expect("replay");
        assert_eq!((s.mismatches, s.identical), (0, lines.len() as u64));
        drop(Store::create(&path, &sc.config.source_toml, 1, 0).expect("reopen to write"));
        let conn = rusqlite::Connection::open(&path).expect("open");
        let version: i64 = conn
            .query_row("SELECT version FROM schema_version", [], |r| r.get(0))
            .expect("version");
        let one_in: i64 = conn
            .query_row("SELECT max(solve_one_in) FROM hits", [], |r| r.get(0))
            .expect("column");
        assert_eq!((version, one_in), (store::SCHEMA_VERSION, 1));
    }

    #[test]
    fn the_writer_drops_the_replay_indexes_of_an_older_recording_which_still_replays() {
        let (path, sc, _, lines) = recorded_demo("old-indexes", 20.0);
        let order_indexes = |conn: &rusqlite::Connection| -> i64 {
            conn.query_row(
                "SELECT count(*) FROM sqlite_master WHERE type = 'index' AND name IN \
                 ('hits_by_order', 'outputs_by_order', 'expiries_by_order')",
                [],
                |r| r.get(0),
            )
            .expect("count")
        };
        // The file as a build before the change left it.
        let conn = rusqlite::Connection::open(&path).expect("open");
        assert_eq!(order_indexes(&conn), 0, "a new recording has none");
        conn.execute_batch(
            "CREATE INDEX hits_by_order ON hits (run_id, shard, seq);
             CREATE INDEX outputs_by_order ON outputs (run_id, shard, seq);
             CREATE INDEX expiries_by_order ON expiries (run_id, shard, seq);",
        )
        .expect("old indexes");
        assert_eq!(order_indexes(&conn), 3);
        drop(conn);
        drop(Store::create(&path, &sc.config.source_toml, 1, 0).expect("reopen"));
        let conn = rusqlite::Connection::open(&path).expect("open");
        assert_eq!(order_indexes(&conn), 0, "the writer dropped them");
        drop(conn);
        let s = replay(&path, &mut Vec::new()).expect("replay");
        assert_eq!(s.mismatches, 0, "{:?}", s.examples);
        assert_eq!(s.identical, lines.len() as u64);
    }

    #[test]
    fn a_changed_recorded_line_is_reported_as_a_mismatch() {
        let (path, _, _, _) = recorded_demo("mismatch", 20.0);
        let conn = rusqlite::Connection::open(&path).expect("open");
        conn.execute(
            "UPDATE outputs SET line = replace(line, '\"hits\":', '\"hits\": ') WHERE id = 7",
            [],
        )
        .expect("tamper");
        drop(conn);
        let s = replay(&path, &mut Vec::new()).expect("replay");
        assert_eq!(s.mismatches, 1, "{:?}", s.examples);
    }

    #[test]
    fn export_writes_the_hits_of_a_time_range_in_the_hit_format() {
        let (path, sc, hits, _) = recorded_demo("export", 20.0);
        let from = hits[hits.len() / 3].t_ns;
        let to = hits[2 * hits.len() / 3].t_ns;
        let mut out = Vec::new();
        let n = export(&path, ExportWhat::Hits, from, to, &mut out).expect("export");
        let expected = hits
            .iter()
            .filter(|h| h.t_ns >= from && h.t_ns < to)
            .count();
        assert_eq!(n as usize, expected);
        let text = String::from_utf8(out).expect("utf8");
        let mut decoder = crate::wire::Decoder::new();
        for line in text.lines() {
            let h = decoder
                .decode_line(line.as_bytes(), &sc.config.network)
                .expect("a hit line");
            assert!(h.t_ns >= from && h.t_ns < to);
        }
        let mut fixes = Vec::new();
        let n = export(&path, ExportWhat::Fixes, from, to, &mut fixes).expect("export");
        assert!(n > 0);
    }

    #[test]
    fn size_retention_deletes_the_oldest_rows() {
        let (path, sc, hits, _) = recorded_demo("retention", 120.0);
        let mut store = Store::create(&path, &sc.config.source_toml, 1, 0).expect("open");
        let before = store.live_bytes().expect("size");
        let limit = before / 2;
        // Bounded passes, run until retention says it is done.
        let mut deleted = 0;
        let mut passes = 0;
        loop {
            let p = store.prune(0, None, Some(limit), 50).expect("prune");
            deleted += p.rows;
            passes += 1;
            if !p.more {
                break;
            }
            assert!(passes < 10_000, "retention never finishes");
        }
        assert!(deleted > 0);
        assert!(passes > 1, "a pass deletes at most 51 rows a table");
        assert!(store.live_bytes().expect("size") <= limit);
        // The freed pages went back: none is left on the free list (the file
        // itself shrinks at the next checkpoint).
        assert_eq!(store.free_pages().expect("pages"), 0, "free pages kept");
        let reader = Reader::open(&path).expect("read");
        let left = reader.hit_times().expect("hits");
        // The newest hit survives; the oldest went.
        assert_eq!(left.last().map(|h| h.2), hits.last().map(|h| h.t_ns));
        assert!(left.first().map(|h| h.2) > hits.first().map(|h| h.t_ns));
    }

    #[test]
    fn age_retention_deletes_rows_recorded_too_long_ago() {
        let path = temp_path("age");
        let config = Config::embedded_default().expect("config");
        let mut store = Store::create(&path, &config.source_toml, 1, 0).expect("create");
        let hit = |t_ns| Hit {
            sensor: crate::model::SensorIndex(0),
            emitter: EmitterId::new("E"),
            t_ns,
            seq: None,
            rssi_dbm: Some(-61.5),
        };
        let entries: Vec<Entry> = (0..10)
            .map(|k| Entry::Hit {
                shard: 0,
                seq: k,
                wall_ns: k as i64 * 1_000,
                hit: hit(k as i64),
                rejected: None,
                solve_one_in: 1,
            })
            .collect();
        store.write(&entries, &config.network).expect("write");
        // Two rows a pass: three passes (2 + 2 + 1), the last one done.
        let pass = |store: &mut Store| store.prune(10_000, Some(5_500), None, 1).expect("prune");
        assert_eq!(
            pass(&mut store),
            Pruned {
                rows: 2,
                more: true
            }
        );
        assert_eq!(
            pass(&mut store),
            Pruned {
                rows: 2,
                more: true
            }
        );
        assert_eq!(
            pass(&mut store),
            Pruned {
                rows: 1,
                more: false
            }
        );
        let left = Reader::open(&path)
            .expect("read")
            .hit_times()
            .expect("hits");
        assert_eq!(left.len(), 4 + 1);
    }

    #[test]
    fn a_database_of_another_schema_version_is_refused() {
        let path = temp_path("version");
        let config = Config::embedded_default().expect("config");
        drop(Store::create(&path, &config.source_toml, 1, 0).expect("create"));
        let conn = rusqlite::Connection::open(&path).expect("open");
        conn.execute("UPDATE schema_version SET version = 99", [])
            .expect("update");
        drop(conn);
        let err = Reader::open(&path).expect_err("refused");
        assert!(
            matches!(err, RecordingError::SchemaVersion { found: 99, .. }),
            "{err}"
        );
    }

    #[test]
    fn time_bounds_parse_as_nanoseconds_or_rfc3339() {
        assert_eq!(
            parse_time_ns("1696328100000000000"),
            Ok(1_696_328_100_000_000_000)
        );
        assert_eq!(
            parse_time_ns("2023-10-03T10:15:00Z"),
            Ok(1_696_328_100_000_000_000)
        );
        assert_eq!(parse_time_ns("1970-01-01T00:00:00.5Z"), Ok(500_000_000));
        assert!(parse_time_ns("yesterday").is_err());
        assert!(parse_time_ns("2023-13-03T10:15:00Z").is_err());
    }
}
