//! beamfix: GNSS-independent vessel positioning from the instants at which a
//! vessel's rotating radar beam passes shore sensors (MRDs).
//!
//! # Code map
//!
//! Read in this order; each module's first line says what it is for.
//!
//! - [`model`]: the shared vocabulary (sensor indices, emitter ids, hits).
//! - [`config`]: the TOML file -> a validated [`config::Config`] (sensor network
//!   in a local UTM-based plane frame, radar, grouping and solver settings).
//! - [`geo`]: WGS84 <-> UTM, through `proj4rs`.
//! - [`wire`]: NDJSON bytes -> [`model::Hit`]s (the plain line by its own
//!   scanner, everything else by serde_json; emitter ids interned while
//!   anything still holds them).
//! - [`auth`]: signed hit lines: the frame, HMAC-SHA256 tags, per-sensor replay
//!   windows, `[auth]` (pure).
//! - [`admission`]: token buckets, the capped source table, the rate-limited log
//!   decision, the stale-timestamp check, `[limits]` (pure, time passed in).
//! - [`api_access`]: API scopes (read, admin) by bearer token, CORS origins,
//!   `[api]` (pure).
//! - [`sweep`]: per-emitter grouping of hits into windows, online period estimate.
//! - [`deadline`]: expiry that touches only the entries due (a min-heap of
//!   expiry instants beside a map), used by the grouper, pipeline, tracker and
//!   engine.
//! - [`solver`]: the paper's method, weighted least squares, Cramér–Rao bound
//!   (with `solver::spd`, the fit's Cholesky over its active parameters).
//! - [`pipeline`]: grouping + solving as one state machine (hits in, fixes out).
//! - [`integrity`]: per-sensor health across fixes and vessels; a sensor whose
//!   hits the solver's chi-square test keeps excluding is left out (pure).
//! - [`sim`]: the forward model: scenario files, vessel tracks, hit streams, truth.
//! - [`records`]: the JSON records beamfix writes (fix, no-fix, truth): the only
//!   place the core's output serialisation lives (its field writers also write
//!   the stream's `track` message, `publish::dto`).
//! - [`evaluate`]: the accuracy benchmark (Monte Carlo against the bound).
//! - [`cli`]: the commands (`simulate`, `locate`, `bench`), the only file I/O.
//! - [`plan`]: network planning (pure): coverage maps of the Cramér–Rao bound,
//!   singular geometry, the expenditure model, the cheapest sensor set (exact
//!   branch and bound, or a heuristic with a proven LP bound), PNG pictures;
//!   `plan::cli` is its commands' file I/O.
//!
//! The daemon (`beamfix serve`, `demo`), a thin async shell around the core:
//!
//! - [`tracker`]: per-vessel constant-velocity Kalman filter over fixes (pure).
//! - [`sensor_status`]: per-sensor hit counts, rate, online/offline (pure).
//! - [`engine`]: pipeline + tracker + sensor status (pure); one per shard of the
//!   emitters, each owned by one engine thread.
//! - [`ingest`]: UDP and TCP sockets around [`wire`], bounded queue to the engine;
//!   `ingest::gate` runs every line through [`auth`] and [`admission`] before it
//!   is queued; `ingest::tls` is the optional TLS of TCP ingest.
//! - [`publish`]: REST, WebSocket stream, GeoJSON, OpenAPI; DTOs at the edge;
//!   `publish::access` is the token middleware and the CORS layer;
//!   `publish::dashboard` serves the operator page at `/` (assets embedded from
//!   `assets/dashboard/`) and the overlay that the pure `publish::overlay`
//!   projects to UTM; `[dashboard]` is `config::dashboard`.
//! - [`metrics`]: every metric name, one registry, served on its own port (the
//!   engines add their per-hit series locally and flush them per batch, in
//!   `app`).
//! - [`app`]: binds, owns channels, runs the tasks, graceful shutdown.
//! - [`sched`]: the optional real-time priorities of the engine threads and the
//!   runtime's workers (`server.realtime_priority`), and the runtime they make.
//! - [`feed`]: the simulator as a live sensor network (UDP/TCP sender).
//! - [`loadtest`]: the loopback ingest, latency and memory benchmarks.
//! - [`recording`]: every hit, fix and no-fix into SQLite off the engine threads
//!   (bounded queue, batched commits, retention); `replay` and `export`.
//! - [`soak`]: `beamfix bench soak`, the daemon as a process at a fixed rate for
//!   a bounded time: loss, latency, memory per interval.
//!
//! Invariant: only `ingest`, `publish`, `app`, `feed`, `loadtest`, `soak`,
//! `sched` and `cli` (to start a runtime) use tokio; `tracker`, `sensor_status`, `engine`,
//! `ingest::frame`, `publish::outbox` and `publish::subscription` are pure and take
//! time as an argument, as are `integrity`, `auth`, `admission` and `api_access`
//! (one test in `engine` checks them all).
//!
//! # Architecture invariants
//!
//! - The core (`model`, `config` once parsed, `wire`, `sweep`, `deadline`, `solver`,
//!   `pipeline`, `integrity`, `sim`, `evaluate`) does no I/O, reads no clock and does not depend
//!   on tokio: time is the hits' own, passed in.
//! - Degenerate geometry is a value ([`solver::SolveError`]), never NaN, infinity or
//!   a panic.
//! - Every rejected input has a reason with a fixed label, for counting.
//! - A hit line is authenticated (tag and sequence number) before its JSON is
//!   parsed; only lines whose tag is good move a sensor's replay window.
//! - Units are in names: `_m`, `_s`, `_ns`, `_deg`, `_mps`.

pub mod admission;
pub mod api_access;
pub mod app;
pub mod auth;
pub mod cli;
pub mod config;
pub mod deadline;
pub mod engine;
pub mod evaluate;
pub mod feed;
pub mod geo;
pub mod ingest;
pub mod integrity;
pub mod loadtest;
pub mod metrics;
pub mod model;
pub mod pipeline;
pub mod plan;
pub mod publish;
pub mod recording;
pub mod records;
pub mod sched;
pub mod sensor_status;
pub mod sim;
pub mod soak;
pub mod solver;
pub mod sweep;
pub mod tracker;
pub mod wire;
