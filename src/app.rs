//! The daemon: binds every socket ([`App::bind`], so tests bind port 0 and read
//! the addresses back), owns the channels, runs the tasks, and shuts down
//! gracefully ([`App::run`] until its cancellation token fires, then a drain
//! bounded by `server.shutdown_grace`).
//!
//! ```text
//! UDP ─┐  decode, try_send (drops counted)      bounded mpsc          ┌─ watch<Snapshot> ─ REST, new WS clients
//! TCP ─┼─────────────────────────────────────► engine task (Engine) ──┤
//! HTTP ┘  decode, send().await (backpressure)                         └─ broadcast<StreamEvent> ─ WS clients
//! ```

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::Context;
use prometheus::local::{LocalHistogram, LocalIntCounter};
use tokio::net::{TcpListener, UdpSocket};
use tokio::sync::{broadcast, mpsc, watch, Semaphore};
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

use crate::config::Config;
use crate::engine::{Engine, Snapshot, Step};
use crate::ingest::{self, HitSender, IngestHit, Transport};
use crate::metrics::Metrics;
use crate::model::FastMap;
use crate::publish::dto::Views;
use crate::publish::{self, AppState, EventKind, Snapshots, StreamEvent};

/// Hits the engine takes from its queue at a time.
const ENGINE_BATCH: usize = 512;
/// Vessels an engine writes into its next snapshot map in one step (a step runs
/// when no hit is queued, or after a batch once MIN_STEP_GAP has passed
/// since the last one).
const SNAPSHOT_STEP_VESSELS: usize = 32;
/// How often the gauges spanning every shard are set (from a merge of the
/// shards' sensor views).
const STATUS_EVERY: Duration = Duration::from_secs(1);
/// A snapshot or expiry step follows the last step by at least this long (the
/// expiry tick's own step aside). Under hits that never leave an engine's
/// queue empty that is one step per batch at most, so under saturation a
/// snapshot round of thousands of vessels spans several snapshot intervals,
/// and the REST view is that much older, rather than the hits waiting for it.
/// Idle, the steps are paced the same (tokio's timer rounds up to its
/// millisecond, so 500 to 1,000 steps a second): back to back, a snapshot
/// round of thousands of changed vessels held a core for milliseconds, and the
/// other engine and the socket tasks waited for the other core
/// (docs/performance.md, thirteenth session); a fleet expiring at once (33
/// steps of [`EXPIRE_STEP_VESSELS`] for the soak's 8,334 vessels) would do the
/// same.
const MIN_STEP_GAP: Duration = Duration::from_millis(1);
/// How often silent vessels and emitters are expired (public for
/// `tests/heap.rs`, which drives an engine at the daemon's cadence).
pub const EXPIRE_EVERY: Duration = Duration::from_secs(1);
/// Vessels an engine removes in one expiry step (1.4-2.4 us each in
/// `examples/expire_cost.rs`, before its tombstone is sent); more due are
/// removed in further steps, taken as snapshot steps are.
pub const EXPIRE_STEP_VESSELS: usize = 256;

/// The daemon's process clock: nanoseconds since it started, on tokio's clock
/// (so paused-time tests control it).
#[derive(Debug, Clone, Copy)]
pub struct Clock {
    start: Instant,
}

impl Clock {
    #[must_use]
    pub fn new() -> Self {
        Self {
            start: Instant::now(),
        }
    }

    #[must_use]
    pub fn now_ns(&self) -> i64 {
        self.ns_at(Instant::now())
    }

    /// Process time of an instant, ns (0 for instants before the start).
    #[must_use]
    pub fn ns_at(&self, t: Instant) -> i64 {
        i64::try_from(t.saturating_duration_since(self.start).as_nanos()).unwrap_or(i64::MAX)
    }
}

impl Default for Clock {
    fn default() -> Self {
        Self::new()
    }
}

/// UTC now, ns since the Unix epoch (the hits' time scale).
#[must_use]
pub fn wall_clock_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
}

/// Where the daemon listens.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Addrs {
    pub udp: SocketAddr,
    pub tcp: SocketAddr,
    pub http: SocketAddr,
    pub metrics: SocketAddr,
}

/// A bound, not yet running daemon.
#[derive(Debug)]
pub struct App {
    config: Arc<Config>,
    udp: UdpSocket,
    tcp: TcpListener,
    /// TLS for TCP ingest, when `[auth]` names a certificate and key.
    tcp_tls: Option<Arc<rustls::ServerConfig>>,
    http: TcpListener,
    metrics_listener: TcpListener,
    metrics: Metrics,
    events: broadcast::Sender<Arc<StreamEvent>>,
    addrs: Addrs,
    /// The recording, when `recording.enabled`: opened at bind so that a bad path
    /// fails at start.
    recording: Option<Recording>,
}

/// An opened recording: the engines' handle, the queue and the database.
#[derive(Debug)]
struct Recording {
    recorder: crate::recording::Recorder,
    queue: std::sync::mpsc::Receiver<crate::recording::Entry>,
    store: crate::recording::Store,
}

impl App {
    /// Binds every listener of `config.server`; port 0 picks a free port.
    pub async fn bind(config: Config) -> anyhow::Result<Self> {
        let server = &config.server;
        let udp = ingest::udp::bind(server.udp_addr, server.udp_recv_buffer_bytes)
            .with_context(|| format!("bind UDP {}", server.udp_addr))?;
        let tcp = TcpListener::bind(server.tcp_addr)
            .await
            .with_context(|| format!("bind TCP {}", server.tcp_addr))?;
        let tcp_tls = match &config.auth.tcp_tls {
            Some((cert, key)) => Some(ingest::tls::server_config(cert, key)?),
            None => None,
        };
        let http = TcpListener::bind(server.http_addr)
            .await
            .with_context(|| format!("bind HTTP {}", server.http_addr))?;
        let metrics_listener = TcpListener::bind(server.metrics_addr)
            .await
            .with_context(|| format!("bind metrics {}", server.metrics_addr))?;
        let addrs = Addrs {
            udp: udp.local_addr()?,
            tcp: tcp.local_addr()?,
            http: http.local_addr()?,
            metrics: metrics_listener.local_addr()?,
        };
        let (events, _) = broadcast::channel(server.ws_broadcast_capacity);
        let metrics = Metrics::new().context("metrics registry")?;
        let recording = if config.recording.enabled {
            let (recorder, queue, store) =
                crate::recording::open(&config, &metrics, wall_clock_ns()).with_context(|| {
                    format!("open recording {}", config.recording.path.display())
                })?;
            Some(Recording {
                recorder,
                queue,
                store,
            })
        } else {
            None
        };
        warn_about_access(&config);
        let policy = crate::sched::Policy::of_config(config.server.realtime_priority);
        if config.auth.tcp_tls.is_none() {
            tracing::info!("TCP ingest is plain text (no auth.tcp_tls_cert_path)");
        }
        tracing::info!(
            udp = %addrs.udp,
            tcp = %addrs.tcp,
            http = %addrs.http,
            metrics = %addrs.metrics,
            network = %config.network.name,
            sensors = config.network.len(),
            method = config.solver.method.as_str(),
            threads = %policy,
            "listening"
        );
        Ok(Self {
            config: Arc::new(config),
            udp,
            tcp,
            tcp_tls,
            http,
            metrics_listener,
            metrics,
            events,
            addrs,
            recording,
        })
    }

    #[must_use]
    pub fn addrs(&self) -> Addrs {
        self.addrs
    }

    /// The daemon's metrics (shared with the running daemon).
    #[must_use]
    pub fn metrics(&self) -> Metrics {
        self.metrics.clone()
    }

    /// A receiver of the stream's messages, as a WebSocket client gets them.
    #[must_use]
    pub fn subscribe(&self) -> broadcast::Receiver<Arc<StreamEvent>> {
        self.events.subscribe()
    }

    /// Runs until `shutdown` is cancelled, then stops taking input, lets the engine
    /// drain its queue and the servers close their connections, for at most
    /// `server.shutdown_grace`.
    pub async fn run(self, shutdown: CancellationToken) -> anyhow::Result<()> {
        let config = self.config;
        let metrics = self.metrics;
        let tasks = TaskTracker::new();
        let clock = Clock::new();
        let views = Views::new(config.clone());
        let (hit_tx, hit_rxs) = HitSender::channels(
            config.server.engine_shards,
            config.server.hit_queue_capacity,
        );

        let gate = Arc::new(ingest::Gate::new(config.clone()));
        tasks.spawn(ingest::udp::run(
            self.udp,
            gate.clone(),
            hit_tx.clone(),
            metrics.clone(),
            shutdown.clone(),
        ));
        tasks.spawn(ingest::tcp::run(
            self.tcp,
            gate.clone(),
            hit_tx.clone(),
            metrics.clone(),
            shutdown.clone(),
            tasks.clone(),
            self.tcp_tls.map(ingest::tls::acceptor),
        ));
        let recorder = self.recording.map(|r| {
            let (config, metrics) = (config.clone(), metrics.clone());
            tasks.spawn_blocking(move || {
                crate::recording::run(r.store, r.queue, config, metrics, wall_clock_ns);
            });
            r.recorder
        });
        let engine_policy = crate::sched::Policy::of_config(config.server.realtime_priority);
        let mut snapshot_rxs = Vec::with_capacity(hit_rxs.len());
        for (shard, hit_rx) in hit_rxs.into_iter().enumerate() {
            let (snapshot_tx, snapshot_rx) = watch::channel(Arc::new(Snapshot::default()));
            snapshot_rxs.push(snapshot_rx);
            let driver = EngineDriver::new(
                &config,
                shard,
                snapshot_tx,
                EngineOutlets {
                    views: views.clone(),
                    events: self.events.clone(),
                    metrics: metrics.clone(),
                    clock,
                    recorder: recorder.clone(),
                },
            );
            // Solving is CPU-bound: each engine gets a thread of its own rather
            // than a runtime worker, so it never delays the socket tasks and the
            // kernel schedules it fairly against them (or, with
            // `server.realtime_priority`, at their real-time priority: `sched`). The
            // thread is named `engine-N` for `top -H`; a tracked task waits for
            // it, so that shutdown waits for the engine to drain.
            let runtime = tokio::runtime::Handle::current();
            let (done_tx, done_rx) = tokio::sync::oneshot::channel::<()>();
            std::thread::Builder::new()
                .name(format!("engine-{shard}"))
                .spawn(move || {
                    crate::sched::enter_or_warn(engine_policy, "engine");
                    runtime.block_on(driver.run(hit_rx));
                    let _ = done_tx.send(());
                })
                .context("start an engine thread")?;
            tasks.spawn(async move {
                // An engine that panicked drops the sender: done all the same.
                let _ = done_rx.await;
            });
        }
        // The engines hold the only handles now: the recorder thread ends when they
        // have drained their queues and stopped.
        drop(recorder);
        let snapshots = Snapshots::new(snapshot_rxs);
        tasks.spawn(report_status(
            snapshots.clone(),
            hit_tx.clone(),
            self.events.clone(),
            metrics.clone(),
            STATUS_EVERY,
            shutdown.clone(),
        ));

        let state = AppState {
            views,
            metrics: metrics.clone(),
            snapshots,
            events: self.events,
            hits: hit_tx,
            shutdown: shutdown.clone(),
            ws_slots: Arc::new(Semaphore::new(config.server.ws_max_clients)),
            clock,
            gate,
        };
        let router = publish::app(state);
        let token = shutdown.clone();
        // Stream messages are small and must go out at once: no Nagle delay.
        let http = axum::serve::ListenerExt::tap_io(self.http, |tcp| {
            if let Err(e) = tcp.set_nodelay(true) {
                tracing::debug!(error = %e, "cannot set TCP_NODELAY");
            }
        });
        tasks.spawn(async move {
            let served = axum::serve(http, router)
                .with_graceful_shutdown(token.cancelled_owned())
                .await;
            if let Err(e) = served {
                tracing::error!(error = %e, "HTTP server failed");
            }
        });
        let token = shutdown.clone();
        let metrics_router = publish::metrics_app(metrics);
        tasks.spawn(async move {
            let served = axum::serve(self.metrics_listener, metrics_router)
                .with_graceful_shutdown(token.cancelled_owned())
                .await;
            if let Err(e) = served {
                tracing::error!(error = %e, "metrics server failed");
            }
        });
        tasks.close();

        shutdown.cancelled().await;
        tracing::info!(grace = ?config.server.shutdown_grace, "shutting down");
        if tokio::time::timeout(config.server.shutdown_grace, tasks.wait())
            .await
            .is_err()
        {
            tracing::warn!(
                unfinished = tasks.len(),
                "grace period over; abandoning unfinished tasks"
            );
        } else {
            tracing::info!("stopped");
        }
        Ok(())
    }
}

/// Says loudly, at start, what the configuration leaves open.
fn warn_about_access(config: &Config) {
    if config.auth.allow_unauthenticated {
        tracing::warn!(
            "AUTHENTICATION OFF: auth.allow_unauthenticated = true, so UNSIGNED HITS ARE \
             ACCEPTED from anyone who can reach the ingest ports. For demos only; never \
             in service."
        );
    }
    let keyless = config.auth.sensors_without_key(&config.network);
    if !keyless.is_empty() {
        tracing::warn!(
            sensors = ?keyless,
            "these sensors have no key in [auth.keys]: {}",
            if config.auth.allow_unauthenticated {
                "only their unsigned hits are accepted"
            } else {
                "every hit of theirs will be rejected"
            }
        );
    }
    if config.api.read_is_open() {
        tracing::warn!(
            "api.read_tokens is empty: reading the REST API and the stream needs no token"
        );
    }
    if config.api.admin_tokens.is_empty() {
        tracing::info!("api.admin_tokens is empty: POST /api/v1/hits is refused");
    }
}

/// Sets the gauges that span every shard (sensors online, queue depths) every
/// `interval`, until `shutdown`.
async fn report_status(
    snapshots: Snapshots,
    hits: HitSender,
    events: broadcast::Sender<Arc<StreamEvent>>,
    metrics: Metrics,
    interval: Duration,
    shutdown: CancellationToken,
) {
    let mut tick = tokio::time::interval(interval);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let depth = |queue: &str| metrics.queue_depth.with_label_values(&[queue]);
    let (hits_depth, ws_depth) = (depth("hits"), depth("ws_broadcast"));
    let mut exclusions_reported = 0_u64;
    loop {
        tokio::select! {
            () = shutdown.cancelled() => return,
            _ = tick.tick() => {}
        }
        // The sensors only: merging the shards' vessels too cost milliseconds
        // of a runtime worker every second for a fleet of thousands.
        let sensors = snapshots.sensors();
        let online = sensors.iter().filter(|s| s.online).count();
        let gauge = |n: usize| i64::try_from(n).unwrap_or(i64::MAX);
        metrics.sensors_online.set(gauge(online));
        exclusions_reported = report_integrity(&sensors, &metrics, exclusions_reported);
        hits_depth.set(gauge(hits.queued()));
        ws_depth.set(gauge(events.len()));
    }
}

/// Sets the integrity gauges from the merged sensor views and logs a sensor's
/// exclusion; returns the exclusions counted so far.
fn report_integrity(
    sensors: &[crate::sensor_status::SensorView],
    metrics: &Metrics,
    reported: u64,
) -> u64 {
    let excluded = sensors
        .iter()
        .filter(|s| s.health.reason().is_some())
        .count();
    metrics
        .sensors_excluded
        .set(i64::try_from(excluded).unwrap_or(i64::MAX));
    let total: u64 = sensors.iter().map(|s| s.health.exclusions).sum();
    if total > reported {
        metrics.sensor_exclusions.inc_by(total - reported);
        for s in sensors.iter().filter(|s| s.health.reason().is_some()) {
            tracing::warn!(
                sensor = s.sensor.get(),
                score = s.health.score,
                "integrity monitor excludes a sensor: its hits fail the solver's integrity test"
            );
        }
    }
    total.max(reported)
}

/// Resolves when the process gets SIGINT (Ctrl-C) or SIGTERM.
pub async fn shutdown_signal() {
    let interrupt = async {
        if let Err(e) = tokio::signal::ctrl_c().await {
            tracing::error!(error = %e, "cannot listen for Ctrl-C");
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(e) => {
                tracing::error!(error = %e, "cannot listen for SIGTERM");
                std::future::pending::<()>().await;
            }
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        () = interrupt => tracing::info!("SIGINT"),
        () = terminate => tracing::info!("SIGTERM"),
    }
}

/// One engine's share of the series it touches for every hit, summed in the
/// engine and added to the shared series after each batch ([`Self::flush`]):
/// two engines adding to the same atomics for every hit would pass their
/// cache lines back and forth between the cores. Labelled counters are
/// resolved once per label, so the hot path does not hash label sets; the
/// label caches hash with foldhash (`FastMap`), as the other maps of the
/// per-hit path do (SipHash showed in the engines' profile).
struct LocalSeries {
    solve_seconds: LocalHistogram,
    hit_to_publish_seconds: LocalHistogram,
    fix_drms_meters: LocalHistogram,
    /// `hits_processed_total` by transport, in `Transport::ALL`'s order.
    processed: [LocalIntCounter; 3],
    fixes: FastMap<&'static str, LocalIntCounter>,
    nofixes: FastMap<&'static str, LocalIntCounter>,
    pending: FastMap<&'static str, LocalIntCounter>,
    track_updates: FastMap<&'static str, LocalIntCounter>,
}

impl LocalSeries {
    fn new(metrics: &Metrics) -> Self {
        Self {
            solve_seconds: metrics.solve_seconds.local(),
            hit_to_publish_seconds: metrics.hit_to_publish_seconds.local(),
            fix_drms_meters: metrics.fix_drms_meters.local(),
            processed: Transport::ALL.map(|t| metrics.transport(t).processed.local()),
            fixes: FastMap::default(),
            nofixes: FastMap::default(),
            pending: FastMap::default(),
            track_updates: FastMap::default(),
        }
    }

    /// Adds what was summed since the last flush to the shared series.
    fn flush(&self) {
        self.solve_seconds.flush();
        self.hit_to_publish_seconds.flush();
        self.fix_drms_meters.flush();
        for c in &self.processed {
            c.flush();
        }
        for labelled in [
            &self.fixes,
            &self.nofixes,
            &self.pending,
            &self.track_updates,
        ] {
            for c in labelled.values() {
                c.flush();
            }
        }
    }
}

fn cached<'a>(
    cache: &'a mut FastMap<&'static str, LocalIntCounter>,
    vec: &prometheus::IntCounterVec,
    label: &'static str,
) -> &'a LocalIntCounter {
    cache
        .entry(label)
        .or_insert_with(|| vec.with_label_values(&[label]).local())
}

fn transport_index(transport: Transport) -> usize {
    Transport::ALL
        .iter()
        .position(|t| *t == transport)
        .unwrap_or(0)
}

/// The engine task: the only owner of the [`Engine`].
struct EngineDriver {
    engine: Engine,
    views: Views,
    events: broadcast::Sender<Arc<StreamEvent>>,
    snapshots: watch::Sender<Arc<Snapshot>>,
    local: LocalSeries,
    metrics: Metrics,
    clock: Clock,
    /// This shard's share of `vessels_active`, as last added to the gauge.
    active_reported: i64,
    /// This shard's emitter evictions, as last added to the counter.
    evicted_reported: u64,
    /// A snapshot round is under way (the tick came, the round is not done).
    snapshot_due: bool,
    /// An expiry step left vessels due for the next.
    expire_more: bool,
    /// When the last snapshot or expiry step ran.
    stepped_at: Instant,
    /// How far into each snapshot interval this engine's rounds begin.
    snapshot_phase: Duration,
    /// The recording's queue, when recording.
    recorder: Option<crate::recording::Recorder>,
    /// This engine's index among the shards, and its count of hits and expiries
    /// handed to the pipeline (the recording's order).
    shard: u16,
    seq: u64,
}

/// Where an engine's results go, the same for every engine.
struct EngineOutlets {
    views: Views,
    events: broadcast::Sender<Arc<StreamEvent>>,
    metrics: Metrics,
    clock: Clock,
    recorder: Option<crate::recording::Recorder>,
}

impl EngineDriver {
    /// The driver of engine `shard` of `config.server.engine_shards`, which
    /// publishes its snapshots to `snapshots`.
    fn new(
        config: &Arc<Config>,
        shard: usize,
        snapshots: watch::Sender<Arc<Snapshot>>,
        outlets: EngineOutlets,
    ) -> Self {
        let EngineOutlets {
            views,
            events,
            metrics,
            clock,
            recorder,
        } = outlets;
        Self {
            engine: Engine::new(config.clone()),
            views,
            events,
            snapshots,
            local: LocalSeries::new(&metrics),
            metrics,
            clock,
            active_reported: 0,
            evicted_reported: 0,
            // Every engine publishes a first snapshot at once, before its
            // ticks (which are spread over the interval) begin.
            snapshot_due: true,
            expire_more: false,
            stepped_at: Instant::now(),
            // The engines' snapshot rounds take turns rather than all
            // starting at the same tick.
            snapshot_phase: config
                .server
                .snapshot_interval
                .mul_f64(shard as f64 / config.server.engine_shards.max(1) as f64),
            recorder,
            shard: u16::try_from(shard).unwrap_or(u16::MAX),
            seq: 0,
        }
    }

    /// Runs until every sender of the queue is gone (the sources stopped), so the
    /// queue is drained on shutdown.
    async fn run(mut self, mut hits: mpsc::Receiver<IngestHit>) {
        let server = self.engine.config().server.clone();
        let mut batch = Vec::with_capacity(ENGINE_BATCH);
        let mut snapshot_tick = tokio::time::interval_at(
            tokio::time::Instant::now() + self.snapshot_phase,
            server.snapshot_interval,
        );
        snapshot_tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let mut expire_tick = tokio::time::interval(EXPIRE_EVERY);
        expire_tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        loop {
            let next_step_at = self.stepped_at + MIN_STEP_GAP;
            tokio::select! {
                // In this order: the timers (the snapshot tick only sets a flag;
                // the expiry tick takes one expiry step), then hits, then a
                // snapshot or expiry step. So a step runs when no hit is queued,
                // once MIN_STEP_GAP has passed since the last, and
                // otherwise only after a batch, once that gap has passed, or on
                // the expiry tick. (Taken in random turns, a
                // snapshot round's steps, milliseconds of them back to back, held
                // the hits that came meanwhile: the daemon's latency tail,
                // docs/performance.md, ninth session.)
                biased;
                _ = snapshot_tick.tick() => self.snapshot_due = true,
                _ = expire_tick.tick() => self.expire(),
                n = hits.recv_many(&mut batch, ENGINE_BATCH) => {
                    if n == 0 {
                        break;
                    }
                    let wall_ns = wall_clock_ns();
                    self.pace_to_backlog(hits.len(), hits.max_capacity());
                    for hit in batch.drain(..) {
                        let transport = hit.transport;
                        self.handle(hit, wall_ns);
                        // Counted once handled, so "processed" includes its outcome.
                        self.local.processed[transport_index(transport)].inc();
                    }
                    self.local.flush();
                    // Under load that never empties the queue, snapshots and
                    // expiry still move on, a step after a batch.
                    if self.stepped_at.elapsed() >= MIN_STEP_GAP {
                        if self.expire_more {
                            self.expire();
                        } else if self.snapshot_due {
                            self.snapshot_step();
                        }
                    }
                }
                // (Async blocks, so that a timer is made only when its branch
                // is enabled: select! builds every branch's future.)
                () = async move { tokio::time::sleep_until(next_step_at).await },
                    if self.expire_more => self.expire(),
                () = async move { tokio::time::sleep_until(next_step_at).await },
                    if self.snapshot_due => self.snapshot_step(),
            }
        }
        let last = self.engine.snapshot(self.clock.now_ns());
        self.publish(last);
        tracing::debug!("engine stopped: queue drained");
    }

    fn handle(&mut self, ingest: IngestHit, wall_ns: i64) {
        let now_ns = self.clock.ns_at(ingest.received_at);
        let started = Instant::now();
        let step = self.engine.push(&ingest.hit, now_ns, wall_ns);
        if self.recorder.is_some() {
            self.record(&ingest.hit, &step, wall_ns);
        }
        let listening = self.events.receiver_count() > 0;
        match step {
            Step::Rejected(r) => self.metrics.reject(ingest.transport, r.reason()),
            Step::AheadOfClock { .. } => {
                self.metrics
                    .reject(ingest.transport, crate::engine::REASON_AHEAD_OF_CLOCK);
            }
            Step::Pending(p) => {
                cached(&mut self.local.pending, &self.metrics.pending, p.reason()).inc();
            }
            Step::Fix { emitter, track } => {
                self.local
                    .solve_seconds
                    .observe(started.elapsed().as_secs_f64());
                cached(
                    &mut self.local.track_updates,
                    &self.metrics.track_updates,
                    track.as_str(),
                )
                .inc();
                let Some(fix) = self.engine.last_fix(&emitter) else {
                    return;
                };
                cached(
                    &mut self.local.fixes,
                    &self.metrics.fixes,
                    fix.solution.method.as_str(),
                )
                .inc();
                self.local.fix_drms_meters.observe(fix.solution.drms_m());
                if listening {
                    let live = self.engine.track(&emitter);
                    let track_at = live.and_then(|t| self.views.geodetic(t.estimate.position_m()));
                    let position = track_at.or(Some((fix.lat_deg, fix.lon_deg)));
                    // The fix goes out first; its track is written after.
                    let fix_json = self.views.fix_message(fix, ingest.hit.t_ns);
                    self.send(EventKind::Fix, &emitter, position, fix_json);
                    if let Some(t) = live.filter(|_| track.changed()) {
                        let text = self.views.track_message(
                            emitter.as_str(),
                            &t.estimate,
                            track_at,
                            t.updates,
                            track.as_str(),
                        );
                        self.send(EventKind::Track, &emitter, position, text);
                    }
                }
                self.local
                    .hit_to_publish_seconds
                    .observe(ingest.received_at.elapsed().as_secs_f64());
            }
            Step::NoFix { emitter } => {
                self.local
                    .solve_seconds
                    .observe(started.elapsed().as_secs_f64());
                let Some(nofix) = self.engine.last_nofix(&emitter) else {
                    return;
                };
                cached(
                    &mut self.local.nofixes,
                    &self.metrics.nofixes,
                    nofix.error.reason(),
                )
                .inc();
                if listening {
                    let position = self
                        .engine
                        .track(&emitter)
                        .and_then(|t| self.views.geodetic(t.estimate.position_m()));
                    let text = self.views.nofix_message(nofix);
                    self.send(EventKind::NoFix, &emitter, position, text);
                }
            }
        }
    }

    fn send(
        &self,
        kind: EventKind,
        emitter: &crate::model::EmitterId,
        position_deg: Option<(f64, f64)>,
        json: String,
    ) {
        let event = StreamEvent {
            kind,
            emitter: emitter.clone(),
            position_deg,
            json: json.into(),
        };
        // An error only means nobody listens right now.
        let _ = self.events.send(Arc::new(event));
    }

    fn snapshot_step(&mut self) {
        let started = Instant::now();
        self.stepped_at = started;
        if let Some(snapshot) = self
            .engine
            .snapshot_step(self.clock.now_ns(), SNAPSHOT_STEP_VESSELS)
        {
            self.snapshot_due = false;
            self.publish(snapshot);
        }
        self.metrics
            .snapshot_step_seconds
            .observe(started.elapsed().as_secs_f64());
    }

    fn publish(&mut self, snapshot: Snapshot) {
        let active = i64::try_from(self.engine.active_vessels()).unwrap_or(i64::MAX);
        self.metrics
            .vessels_active
            .add(active - self.active_reported);
        self.active_reported = active;
        let replaced = self.snapshots.send_replace(Arc::new(snapshot));
        // Freeing the replaced snapshot's map at once would stall the hits
        // behind it: the next round writes it instead, freeing its replaced
        // vessels a few a step.
        self.engine.recycle(replaced);
    }

    /// Far behind (`backlog` still queued after this batch, of `capacity`):
    /// solves fewer windows rather than drop hits on a full queue.
    fn pace_to_backlog(&mut self, backlog: usize, capacity: usize) {
        let server = &self.engine.config().server;
        let one_in = crate::engine::solve_one_in(
            backlog,
            capacity,
            server.shed_from_queue_share,
            server.shed_max_one_in,
        );
        let was_shedding = self.engine.solving_one_in() > 1;
        self.engine.set_solve_one_in(one_in);
        match (was_shedding, one_in > 1) {
            (false, true) => self.metrics.engines_shedding.inc(),
            (true, false) => self.metrics.engines_shedding.dec(),
            _ => {}
        }
    }

    /// Hands the recorder a hit the pipeline saw and the line it led to.
    fn record(&mut self, hit: &crate::model::Hit, step: &Step, wall_ns: i64) {
        use crate::recording::{fix_line, nofix_line, Entry, OutputKind};
        let Some(recorder) = &self.recorder else {
            return;
        };
        let rejected = match step {
            // Never reached the pipeline: not part of what replay re-runs.
            Step::AheadOfClock { .. } => return,
            Step::Rejected(r) => Some(r.reason()),
            _ => None,
        };
        let (shard, seq) = (self.shard, self.seq);
        self.seq += 1;
        recorder.record(Entry::Hit {
            shard,
            seq,
            wall_ns,
            hit: hit.clone(),
            rejected,
            solve_one_in: self.engine.solving_one_in(),
        });
        let net = &self.engine.config().network;
        let output = match step {
            Step::Fix { emitter, .. } => self
                .engine
                .last_fix(emitter)
                .map(|f| (OutputKind::Fix, f.emitter.clone(), f.t_ns, fix_line(f, net))),
            Step::NoFix { emitter } => self.engine.last_nofix(emitter).map(|n| {
                (
                    OutputKind::NoFix,
                    n.emitter.clone(),
                    n.t_ns,
                    nofix_line(n, net),
                )
            }),
            _ => None,
        };
        if let Some((kind, emitter, t_ns, line)) = output {
            recorder.record(Entry::Output {
                shard,
                seq,
                wall_ns,
                kind,
                emitter,
                t_ns,
                line,
            });
        }
    }

    fn expire(&mut self) {
        let wall_ns = wall_clock_ns();
        let started = Instant::now();
        self.stepped_at = started;
        let step = self
            .engine
            .expire_step(self.clock.now_ns(), wall_ns, EXPIRE_STEP_VESSELS);
        self.expire_more = step.more;
        let gone = step.gone;
        self.metrics
            .expire_seconds
            .observe(started.elapsed().as_secs_f64());
        if let (Some(recorder), Some(data_ns)) = (&self.recorder, self.engine.take_core_expiry()) {
            recorder.record(crate::recording::Entry::Expiry {
                shard: self.shard,
                seq: self.seq,
                wall_ns,
                data_ns,
            });
            self.seq += 1;
        }
        let evicted = self.engine.evicted_emitters();
        self.metrics
            .emitters_evicted
            .inc_by(evicted.saturating_sub(self.evicted_reported));
        self.evicted_reported = evicted;
        if !gone.is_empty() {
            // One line a step, however many expired (a fleet leaving at once
            // would otherwise log thousands of lines in a burst).
            tracing::info!(count = gone.len(), first = %gone[0], "tracks expired");
        }
        self.metrics.tracks_expired.inc_by(gone.len() as u64);
        for emitter in &gone {
            tracing::debug!(emitter = %emitter, "track expired");
            if self.events.receiver_count() > 0 {
                self.send(
                    EventKind::Expired,
                    emitter,
                    None,
                    Views::expired_message(emitter.as_str()),
                );
            }
        }
    }
}

/// `beamfix demo`: the daemon on `config`, fed `scenario` live (shifted to now,
/// looping with a new seed each round) over UDP for the first half of the sensors
/// and TCP for the rest, with each vessel's track logged every few seconds.
pub async fn demo(
    mut config: Config,
    mut scenario: crate::sim::Scenario,
    speed: f64,
) -> anyhow::Result<()> {
    // The demo signs its own feed: sensors without a configured key get a random
    // one, so the daemon checks every hit as it would in service.
    crate::auth::fill_missing_keys(&mut config.auth, &config.network, &mut rand::rng());
    let mut signer = crate::auth::Signer::new(
        &config.auth,
        &config.network,
        &scenario.config.network,
        u64::try_from(wall_clock_ns() / 1000).unwrap_or(0),
    );
    tracing::info!("demo: the simulated sensors sign their hits with per-sensor keys");
    let app = App::bind(config).await?;
    let addrs = app.addrs();
    tracing::info!(
        "demo: live positions at ws://{}/api/v1/stream and http://{}/api/v1/vessels \
         (metrics http://{}/metrics); Ctrl-C stops",
        addrs.http,
        addrs.http,
        addrs.metrics
    );
    tracing::info!("demo: the dashboard is at http://{}/", addrs.http);
    let shutdown = CancellationToken::new();
    let token = shutdown.clone();
    tokio::spawn(async move {
        shutdown_signal().await;
        token.cancel();
    });
    let logger = tokio::spawn(log_tracks(app.subscribe(), shutdown.clone()));
    let daemon = tokio::spawn(app.run(shutdown.clone()));
    let n_sensors = scenario.config.network.len();
    let route = move |hit: &crate::model::Hit| {
        if hit.sensor.get() < n_sensors / 2 {
            crate::feed::Target::Udp(addrs.udp)
        } else {
            crate::feed::Target::Tcp(addrs.tcp)
        }
    };
    while !shutdown.is_cancelled() {
        let mut out = scenario.run();
        crate::feed::shift_for_replay(&mut out.hits, wall_clock_ns(), speed);
        tracing::info!(
            hits = out.hits.len(),
            vessels = scenario.vessels.len(),
            duration_s = scenario.simulation.duration_s,
            speed,
            "demo: feeding the simulated Rhine scenario"
        );
        let report = crate::feed::send_signed(
            &out.hits,
            &scenario.config.network,
            Some(&mut signer),
            route,
            speed,
            &shutdown,
        )
        .await?;
        tracing::info!(?report, "demo: scenario round finished");
        scenario.simulation.seed = scenario.simulation.seed.wrapping_add(1);
    }
    daemon.await.context("daemon task")??;
    logger.abort();
    Ok(())
}

/// Logs each vessel's track at most every few seconds, from the stream.
async fn log_tracks(
    mut events: broadcast::Receiver<Arc<StreamEvent>>,
    shutdown: CancellationToken,
) {
    const EVERY: Duration = Duration::from_secs(5);
    let mut last_logged: HashMap<crate::model::EmitterId, Instant> = HashMap::new();
    loop {
        let event = tokio::select! {
            () = shutdown.cancelled() => return,
            e = events.recv() => e,
        };
        let event = match event {
            Ok(e) => e,
            Err(broadcast::error::RecvError::Lagged(n)) => {
                tracing::debug!(missed = n, "demo log fell behind");
                continue;
            }
            Err(broadcast::error::RecvError::Closed) => return,
        };
        if event.kind != EventKind::Track {
            continue;
        }
        let now = Instant::now();
        if last_logged
            .get(&event.emitter)
            .is_some_and(|t| now.duration_since(*t) < EVERY)
        {
            continue;
        }
        last_logged.insert(event.emitter.clone(), now);
        let Ok(v) = serde_json::from_str::<serde_json::Value>(event.json.as_str()) else {
            continue;
        };
        let num = |k: &str| {
            v.get(k)
                .and_then(serde_json::Value::as_f64)
                .unwrap_or(f64::NAN)
        };
        tracing::info!(
            emitter = %event.emitter,
            lat = format_args!("{:.6}", num("lat")),
            lon = format_args!("{:.6}", num("lon")),
            sog_mps = format_args!("{:.2}", num("sog_mps")),
            cog_deg = format_args!("{:.1}", num("cog_deg")),
            drms_m = format_args!("{:.2}", num("drms_m")),
            "vessel"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn driver(config: &Arc<Config>, shard: usize, metrics: &Metrics) -> EngineDriver {
        let (events, _) = broadcast::channel(16);
        let (snapshots, _) = watch::channel(Arc::new(Snapshot::default()));
        EngineDriver::new(
            config,
            shard,
            snapshots,
            EngineOutlets {
                views: Views::new(config.clone()),
                events,
                metrics: metrics.clone(),
                clock: Clock::new(),
                recorder: None,
            },
        )
    }

    #[test]
    fn the_shedding_gauge_counts_each_engine_behind_once_until_it_catches_up() {
        let config = Arc::new(Config::embedded_default().expect("config"));
        let server = &config.server;
        assert!(
            (server.shed_from_queue_share - 0.5).abs() < 1e-12,
            "the default share"
        );
        let metrics = Metrics::new().expect("metrics");
        let (mut a, mut b) = (driver(&config, 0, &metrics), driver(&config, 1, &metrics));
        let capacity = 1000;
        let shedding = || metrics.engines_shedding.get();

        // A backlog short of half the queue: every window solved.
        a.pace_to_backlog(500, capacity);
        assert_eq!((shedding(), a.engine.solving_one_in()), (0, 1));
        // Past half: the engine sheds, and counts once however deep it gets.
        a.pace_to_backlog(501, capacity);
        assert_eq!((shedding(), a.engine.solving_one_in()), (1, 2));
        a.pace_to_backlog(999, capacity);
        assert_eq!(shedding(), 1);
        assert_eq!(a.engine.solving_one_in(), server.shed_max_one_in);
        // A second engine behind counts too.
        b.pace_to_backlog(800, capacity);
        assert_eq!(shedding(), 2);
        // Caught up: it lets go, once.
        a.pace_to_backlog(0, capacity);
        assert_eq!((shedding(), a.engine.solving_one_in()), (1, 1));
        a.pace_to_backlog(100, capacity);
        assert_eq!(shedding(), 1);
        b.pace_to_backlog(500, capacity);
        assert_eq!((shedding(), b.engine.solving_one_in()), (0, 1));
    }
}
