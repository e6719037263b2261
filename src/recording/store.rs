//! The recording database (SQLite, WAL): its schema, the batched writes, the
//! retention, and the ordered reads replay and export make. Synchronous; the
//! recorder thread owns the writing connection. The schema is documented in
//! docs/recording.md; [`SCHEMA_VERSION`] is kept in its `schema_version` table.

use std::path::Path;

use rusqlite::{params, Connection, OpenFlags, OptionalExtension};

use crate::config::Network;
use crate::model::{EmitterId, Hit};

use super::{Entry, OutputKind, RecordingError};

/// Version of the schema below. A version-1 database (without
/// `hits.solve_one_in`) is read as if every window was solved, and the writer
/// brings it to this version; a database of any other version is refused.
pub const SCHEMA_VERSION: i64 = 2;
/// The version before `hits.solve_one_in`.
const SCHEMA_VERSION_BEFORE_SHEDDING: i64 = 1;
/// Free pages one retention pass gives back to the file, at most (32 MiB of
/// 4 KiB pages; a pass of `prune`'s deletes frees a few thousand).
const VACUUM_PAGES_PER_PASS: i64 = 8192;

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS schema_version (
    version INTEGER NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    run_id INTEGER PRIMARY KEY,
    started_wall_ns INTEGER NOT NULL,
    beamfix_version TEXT NOT NULL,
    engine_shards INTEGER NOT NULL,
    config_toml TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS hits (
    id INTEGER PRIMARY KEY,
    run_id INTEGER NOT NULL,
    shard INTEGER NOT NULL,
    seq INTEGER NOT NULL,
    recorded_wall_ns INTEGER NOT NULL,
    sensor TEXT NOT NULL,
    emitter TEXT NOT NULL,
    t_ns INTEGER NOT NULL,
    sensor_seq INTEGER,
    rssi_dbm REAL,
    rejected TEXT,
    solve_one_in INTEGER NOT NULL DEFAULT 1
);
CREATE INDEX IF NOT EXISTS hits_by_time ON hits (t_ns);
CREATE TABLE IF NOT EXISTS outputs (
    id INTEGER PRIMARY KEY,
    run_id INTEGER NOT NULL,
    shard INTEGER NOT NULL,
    seq INTEGER NOT NULL,
    recorded_wall_ns INTEGER NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ('fix', 'nofix')),
    emitter TEXT NOT NULL,
    t_ns INTEGER NOT NULL,
    line TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS outputs_by_time ON outputs (t_ns);
CREATE TABLE IF NOT EXISTS expiries (
    id INTEGER PRIMARY KEY,
    run_id INTEGER NOT NULL,
    shard INTEGER NOT NULL,
    seq INTEGER NOT NULL,
    recorded_wall_ns INTEGER NOT NULL,
    data_ns INTEGER NOT NULL
);
";

/// Indexes that recordings made before the fifth session's change carry and
/// that are no longer kept: `(run_id, shard, seq)` on each table, for replay.
/// With them a recorded row cost about 40 % more to write (docs/recording.md);
/// without them replay scans each table once per shard of each run and sorts
/// the shard's rows, which costs it little beside running the pipeline over
/// them. The writer drops them from an older file it opens.
const DROPPED_INDEXES: &str = "
DROP INDEX IF EXISTS hits_by_order;
DROP INDEX IF EXISTS outputs_by_order;
DROP INDEX IF EXISTS expiries_by_order;
";

/// Rows written by one batch, by kind.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Written {
    pub hits: u64,
    pub fixes: u64,
    pub nofixes: u64,
    pub expiries: u64,
}

/// The writing side: one connection, one run.
#[derive(Debug)]
pub struct Store {
    conn: Connection,
    run_id: i64,
}

/// The database's schema version, if it is one this build reads.
fn check_version(conn: &Connection) -> Result<i64, RecordingError> {
    let found: Option<i64> = conn
        .query_row("SELECT version FROM schema_version LIMIT 1", [], |r| {
            r.get(0)
        })
        .optional()?;
    match found {
        Some(v @ (SCHEMA_VERSION_BEFORE_SHEDDING | SCHEMA_VERSION)) => Ok(v),
        Some(v) => Err(RecordingError::SchemaVersion {
            found: v,
            expected: SCHEMA_VERSION,
        }),
        None => Err(RecordingError::NotARecording),
    }
}

impl Store {
    /// Opens (creating if needed) the database at `path` and starts a new run
    /// with the effective config `config_toml`.
    pub fn create(
        path: &Path,
        config_toml: &str,
        engine_shards: usize,
        started_wall_ns: i64,
    ) -> Result<Self, RecordingError> {
        let mut conn = Connection::open(path)?;
        // Incremental auto-vacuum lets size retention give pages back to the file
        // system; it only takes effect before the first table is created.
        conn.execute_batch("PRAGMA auto_vacuum = INCREMENTAL;")?;
        let mode: String = conn.query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0))?;
        if !mode.eq_ignore_ascii_case("wal") {
            return Err(RecordingError::NoWal { mode });
        }
        // With WAL, NORMAL loses no committed transaction when the process dies
        // (only a power failure can cost the last ones).
        conn.execute_batch("PRAGMA synchronous = NORMAL;")?;
        conn.execute_batch(SCHEMA)?;
        conn.execute_batch(DROPPED_INDEXES)?;
        let versions: i64 =
            conn.query_row("SELECT count(*) FROM schema_version", [], |r| r.get(0))?;
        if versions == 0 {
            conn.execute(
                "INSERT INTO schema_version (version) VALUES (?1)",
                [SCHEMA_VERSION],
            )?;
        }
        if check_version(&conn)? == SCHEMA_VERSION_BEFORE_SHEDDING {
            // Its hits were all recorded with every window solved. The column
            // and the version in one transaction, so that a writer stopped
            // between the two leaves a version-1 file, not a half-migrated one.
            let tx = conn.transaction()?;
            tx.execute_batch(
                "ALTER TABLE hits ADD COLUMN solve_one_in INTEGER NOT NULL DEFAULT 1;",
            )?;
            tx.execute("UPDATE schema_version SET version = ?1", [SCHEMA_VERSION])?;
            tx.commit()?;
        }
        conn.execute(
            "INSERT INTO runs (started_wall_ns, beamfix_version, engine_shards, config_toml)
             VALUES (?1, ?2, ?3, ?4)",
            params![
                started_wall_ns,
                env!("CARGO_PKG_VERSION"),
                i64::try_from(engine_shards).unwrap_or(i64::MAX),
                config_toml
            ],
        )?;
        let run_id = conn.last_insert_rowid();
        Ok(Self { conn, run_id })
    }

    #[must_use]
    pub fn run_id(&self) -> i64 {
        self.run_id
    }

    /// Writes `entries` in one transaction and commits it.
    pub fn write(&mut self, entries: &[Entry], net: &Network) -> Result<Written, RecordingError> {
        let run = self.run_id;
        let tx = self.conn.transaction()?;
        let mut written = Written::default();
        {
            let mut hit = tx.prepare_cached(
                "INSERT INTO hits (run_id, shard, seq, recorded_wall_ns, sensor, emitter, t_ns,
                                   sensor_seq, rssi_dbm, rejected, solve_one_in)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)",
            )?;
            let mut output = tx.prepare_cached(
                "INSERT INTO outputs (run_id, shard, seq, recorded_wall_ns, kind, emitter, t_ns, line)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
            )?;
            let mut expiry = tx.prepare_cached(
                "INSERT INTO expiries (run_id, shard, seq, recorded_wall_ns, data_ns)
                 VALUES (?1, ?2, ?3, ?4, ?5)",
            )?;
            for e in entries {
                match e {
                    Entry::Hit {
                        shard,
                        seq,
                        wall_ns,
                        hit: h,
                        rejected,
                        solve_one_in,
                    } => {
                        hit.execute(params![
                            run,
                            shard,
                            as_i64(*seq),
                            wall_ns,
                            net.id(h.sensor),
                            h.emitter.as_str(),
                            h.t_ns,
                            h.seq.map(as_i64),
                            h.rssi_dbm.map(f64::from),
                            rejected,
                            solve_one_in
                        ])?;
                        written.hits += 1;
                    }
                    Entry::Output {
                        shard,
                        seq,
                        wall_ns,
                        kind,
                        emitter,
                        t_ns,
                        line,
                    } => {
                        output.execute(params![
                            run,
                            shard,
                            as_i64(*seq),
                            wall_ns,
                            kind.as_str(),
                            emitter.as_str(),
                            t_ns,
                            line
                        ])?;
                        match kind {
                            OutputKind::Fix => written.fixes += 1,
                            OutputKind::NoFix => written.nofixes += 1,
                        }
                    }
                    Entry::Expiry {
                        shard,
                        seq,
                        wall_ns,
                        data_ns,
                    } => {
                        expiry.execute(params![run, shard, as_i64(*seq), wall_ns, data_ns])?;
                        written.expiries += 1;
                    }
                }
            }
        }
        tx.commit()?;
        Ok(written)
    }

    /// Pages on the free list: freed by deletes, not yet given back to the file.
    pub fn free_pages(&self) -> Result<i64, RecordingError> {
        Ok(self.conn.query_row(
            "SELECT freelist_count FROM pragma_freelist_count()",
            [],
            |r| r.get(0),
        )?)
    }

    /// Bytes of live data (pages in use; the WAL not counted).
    pub fn live_bytes(&self) -> Result<u64, RecordingError> {
        let (pages, free, size): (i64, i64, i64) = self.conn.query_row(
            "SELECT (SELECT page_count FROM pragma_page_count()),
                    (SELECT freelist_count FROM pragma_freelist_count()),
                    (SELECT page_size FROM pragma_page_size())",
            [],
            |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
        )?;
        Ok(u64::try_from((pages - free).max(0) * size).unwrap_or(0))
    }

    /// Applies one bounded pass of retention: deletes rows recorded before
    /// `now_wall_ns - max_age_ns` and, while the live data exceeds
    /// `max_size_bytes`, the oldest rows, at most `max_rows` (plus one) from each
    /// table. Retention runs on the recorder thread between batches, so a pass
    /// must stay short or the recorder's queue fills meanwhile: the caller runs
    /// passes until [`Pruned::more`] is false.
    pub fn prune(
        &mut self,
        now_wall_ns: i64,
        max_age_ns: Option<i64>,
        max_size_bytes: Option<u64>,
        max_rows: i64,
    ) -> Result<Pruned, RecordingError> {
        const TABLES: [&str; 3] = ["hits", "outputs", "expiries"];
        let mut pruned = Pruned::default();
        if let Some(age) = max_age_ns {
            let cut = now_wall_ns.saturating_sub(age);
            for table in TABLES {
                // The id range keeps the pass to the primary key (rows are
                // appended in the order they are recorded).
                pruned.rows += self.conn.execute(
                    &format!(
                        "DELETE FROM {table} WHERE recorded_wall_ns < ?1 \
                         AND id <= (SELECT min(id) FROM {table}) + ?2"
                    ),
                    rusqlite::params![cut, max_rows],
                )? as u64;
                let oldest: Option<i64> = self
                    .conn
                    .query_row(
                        &format!("SELECT recorded_wall_ns FROM {table} ORDER BY id LIMIT 1"),
                        [],
                        |r| r.get(0),
                    )
                    .optional()?;
                pruned.more |= oldest.is_some_and(|w| w < cut);
            }
        }
        if let Some(limit) = max_size_bytes {
            if self.live_bytes()? > limit {
                let mut removed = 0_u64;
                for table in TABLES {
                    removed += self.conn.execute(
                        &format!(
                            "DELETE FROM {table} WHERE id <= (SELECT min(id) FROM {table}) + ?1"
                        ),
                        [max_rows],
                    )? as u64;
                }
                pruned.rows += removed;
            }
        }
        // Gives freed pages back to the file, a bounded number a pass (a file
        // that an older build left full of free pages is shrunk over several
        // passes, not in one stall). Each step of the pragma frees one page and
        // returns a row, so it is stepped to the end (`execute_batch` steps once:
        // the file used to keep every page it ever had).
        let free_before = self.free_pages()?;
        if free_before > 0 {
            let mut vacuum = self.conn.prepare_cached(&format!(
                "PRAGMA incremental_vacuum({VACUUM_PAGES_PER_PASS})"
            ))?;
            let mut freed = vacuum.query([])?;
            while freed.next()?.is_some() {}
            // More to give back, and giving back works (a file made without
            // auto-vacuum keeps its free pages whatever is done here).
            let free_after = self.free_pages()?;
            pruned.more |= free_after > 0 && free_after < free_before;
        }
        if let Some(limit) = max_size_bytes {
            pruned.more |= pruned.rows > 0 && self.live_bytes()? > limit;
        }
        Ok(pruned)
    }
}

/// What one retention pass did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Pruned {
    /// Rows deleted.
    pub rows: u64,
    /// Whether retention is not done yet (run another pass soon).
    pub more: bool,
}

fn as_i64(v: u64) -> i64 {
    i64::try_from(v).unwrap_or(i64::MAX)
}

/// One recorded run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Run {
    pub run_id: i64,
    pub started_wall_ns: i64,
    pub engine_shards: usize,
    pub config_toml: String,
}

/// What the engine of one shard did, in its order.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// `solve_one_in`: the engine solved one in so many of the emitter's
    /// windows when it handled the hit ([`crate::pipeline::Pipeline::push_solving_one_in`]).
    Hit {
        seq: u64,
        hit: Hit,
        solve_one_in: u32,
    },
    Expiry {
        seq: u64,
        data_ns: i64,
    },
}

/// A recorded fix or no-fix line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Output {
    pub seq: u64,
    pub kind: String,
    pub t_ns: i64,
    pub line: String,
}

/// A recorded hit as exported.
#[derive(Debug, Clone, PartialEq)]
pub struct HitRow {
    pub sensor: String,
    pub emitter: String,
    pub t_ns: i64,
    pub sensor_seq: Option<i64>,
    pub rssi_dbm: Option<f64>,
    pub rejected: Option<String>,
}

/// The reading side, for replay and export (read-only).
#[derive(Debug)]
pub struct Reader {
    conn: Connection,
    /// Its schema version (one [`check_version`] accepts).
    version: i64,
}

impl Reader {
    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        if !path.exists() {
            return Err(RecordingError::Missing {
                path: path.display().to_string(),
            });
        }
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )?;
        let tables: i64 = conn.query_row(
            "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = 'schema_version'",
            [],
            |r| r.get(0),
        )?;
        if tables == 0 {
            return Err(RecordingError::NotARecording);
        }
        let version = check_version(&conn)?;
        Ok(Self { conn, version })
    }

    pub fn runs(&self) -> Result<Vec<Run>, RecordingError> {
        let mut st = self.conn.prepare(
            "SELECT run_id, started_wall_ns, engine_shards, config_toml FROM runs ORDER BY run_id",
        )?;
        let rows = st.query_map([], |r| {
            Ok(Run {
                run_id: r.get(0)?,
                started_wall_ns: r.get(1)?,
                engine_shards: usize::try_from(r.get::<_, i64>(2)?).unwrap_or(0),
                config_toml: r.get(3)?,
            })
        })?;
        Ok(rows.collect::<Result<_, _>>()?)
    }

    /// The hits and expiries of one shard of a run, in the engine's order.
    pub fn events(
        &self,
        run_id: i64,
        shard: usize,
        net: &Network,
    ) -> Result<Vec<Event>, RecordingError> {
        let shard = i64::try_from(shard).unwrap_or(i64::MAX);
        let mut events = Vec::new();
        let mut st = self
            .conn
            .prepare(if self.version == SCHEMA_VERSION_BEFORE_SHEDDING {
                "SELECT seq, sensor, emitter, t_ns, sensor_seq, rssi_dbm, 1 FROM hits
             WHERE run_id = ?1 AND shard = ?2 ORDER BY seq"
            } else {
                "SELECT seq, sensor, emitter, t_ns, sensor_seq, rssi_dbm, solve_one_in FROM hits
             WHERE run_id = ?1 AND shard = ?2 ORDER BY seq"
            })?;
        let mut rows = st.query(params![run_id, shard])?;
        while let Some(r) = rows.next()? {
            let sensor: String = r.get(1)?;
            let Some(index) = net.index_of(&sensor) else {
                return Err(RecordingError::UnknownSensor { sensor });
            };
            let emitter: String = r.get(2)?;
            events.push(Event::Hit {
                seq: u64::try_from(r.get::<_, i64>(0)?).unwrap_or(0),
                hit: Hit {
                    sensor: index,
                    emitter: EmitterId::new(&emitter),
                    t_ns: r.get(3)?,
                    seq: r
                        .get::<_, Option<i64>>(4)?
                        .map(|s| u64::try_from(s).unwrap_or(0)),
                    // Recorded from an f32, so this is exact.
                    rssi_dbm: r.get::<_, Option<f64>>(5)?.map(|v| v as f32),
                },
                solve_one_in: u32::try_from(r.get::<_, i64>(6)?).unwrap_or(1).max(1),
            });
        }
        let mut st = self.conn.prepare(
            "SELECT seq, data_ns FROM expiries WHERE run_id = ?1 AND shard = ?2 ORDER BY seq",
        )?;
        let mut rows = st.query(params![run_id, shard])?;
        while let Some(r) = rows.next()? {
            events.push(Event::Expiry {
                seq: u64::try_from(r.get::<_, i64>(0)?).unwrap_or(0),
                data_ns: r.get(1)?,
            });
        }
        events.sort_by_key(|e| match e {
            Event::Hit { seq, .. } | Event::Expiry { seq, .. } => *seq,
        });
        Ok(events)
    }

    /// The fix and no-fix lines of one shard of a run, in the engine's order.
    pub fn outputs(&self, run_id: i64, shard: usize) -> Result<Vec<Output>, RecordingError> {
        let shard = i64::try_from(shard).unwrap_or(i64::MAX);
        let mut st = self.conn.prepare(
            "SELECT seq, kind, t_ns, line FROM outputs WHERE run_id = ?1 AND shard = ?2 ORDER BY seq",
        )?;
        let rows = st.query_map(params![run_id, shard], |r| {
            Ok(Output {
                seq: u64::try_from(r.get::<_, i64>(0)?).unwrap_or(0),
                kind: r.get(1)?,
                t_ns: r.get(2)?,
                line: r.get(3)?,
            })
        })?;
        Ok(rows.collect::<Result<_, _>>()?)
    }

    /// Hits with `from_ns <= t_ns < to_ns`, in time order, each handed to `each`.
    pub fn hits_between(
        &self,
        from_ns: i64,
        to_ns: i64,
        mut each: impl FnMut(HitRow) -> Result<(), RecordingError>,
    ) -> Result<u64, RecordingError> {
        let mut st = self.conn.prepare(
            "SELECT sensor, emitter, t_ns, sensor_seq, rssi_dbm, rejected FROM hits
             WHERE t_ns >= ?1 AND t_ns < ?2 ORDER BY t_ns, id",
        )?;
        let mut rows = st.query(params![from_ns, to_ns])?;
        let mut n = 0;
        while let Some(r) = rows.next()? {
            each(HitRow {
                sensor: r.get(0)?,
                emitter: r.get(1)?,
                t_ns: r.get(2)?,
                sensor_seq: r.get(3)?,
                rssi_dbm: r.get(4)?,
                rejected: r.get(5)?,
            })?;
            n += 1;
        }
        Ok(n)
    }

    /// Fix and no-fix lines with `from_ns <= t_ns < to_ns`, in time order.
    pub fn outputs_between(
        &self,
        from_ns: i64,
        to_ns: i64,
        mut each: impl FnMut(&str) -> Result<(), RecordingError>,
    ) -> Result<u64, RecordingError> {
        let mut st = self
            .conn
            .prepare("SELECT line FROM outputs WHERE t_ns >= ?1 AND t_ns < ?2 ORDER BY t_ns, id")?;
        let mut rows = st.query(params![from_ns, to_ns])?;
        let mut n = 0;
        while let Some(r) = rows.next()? {
            let line: String = r.get(0)?;
            each(&line)?;
            n += 1;
        }
        Ok(n)
    }

    /// The recorded hit times of every run, in the order recorded (tests and
    /// tools).
    pub fn hit_times(&self) -> Result<Vec<(String, String, i64)>, RecordingError> {
        let mut st = self
            .conn
            .prepare("SELECT sensor, emitter, t_ns FROM hits ORDER BY id")?;
        let rows = st.query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?;
        Ok(rows.collect::<Result<_, _>>()?)
    }
}
