//! Every metric the daemon exports, declared in one place with its help text and
//! labels, on one registry per daemon (not the global default, so each test gets a
//! fresh one), rendered in the Prometheus text format on its own port.
//!
//! Labels have bounded cardinality: transports, fixed reason labels from the core,
//! methods, queue names. Never an emitter or a sensor id.

use std::sync::OnceLock;

use prometheus::{
    exponential_buckets, Histogram, HistogramOpts, IntCounter, IntCounterVec, IntGauge,
    IntGaugeVec, Opts, Registry, TextEncoder,
};

use crate::ingest::Transport;

/// The daemon's metrics. Cloning shares the underlying series.
#[derive(Debug, Clone)]
pub struct Metrics {
    registry: Registry,
    /// Hit lines received, by transport (before decoding).
    pub hits_received: IntCounterVec,
    /// Hit lines rejected, by transport and reason (wire, queue or pipeline).
    pub hits_rejected: IntCounterVec,
    /// Hits the engine tasks have handled (whatever the outcome), by transport.
    pub hits_processed: IntCounterVec,
    pub udp_datagrams: IntCounter,
    /// Accepted hits that completed no window, by why.
    pub pending: IntCounterVec,
    pub fixes: IntCounterVec,
    pub nofixes: IntCounterVec,
    /// What each fix did to its vessel's track.
    pub track_updates: IntCounterVec,
    pub tracks_expired: IntCounter,
    pub solve_seconds: Histogram,
    /// An engine's expiry step (once a second, and again while vessels are left
    /// due: when no hit is queued, or after a batch under load), during which it
    /// handles no hit.
    pub expire_seconds: Histogram,
    /// Time of an engine's snapshot step (up to `SNAPSHOT_STEP_VESSELS` changed
    /// vessels into the next snapshot), during which it handles no hit.
    pub snapshot_step_seconds: Histogram,
    pub hit_to_publish_seconds: Histogram,
    pub fix_drms_meters: Histogram,
    pub vessels_active: IntGauge,
    pub sensors_online: IntGauge,
    pub ws_clients: IntGauge,
    pub ws_messages_sent: IntCounter,
    /// Messages a WebSocket client did not get, by why.
    pub ws_dropped_messages: IntCounterVec,
    pub ws_disconnects: IntCounterVec,
    /// Items waiting in a queue, by queue (`hits`, `ws_broadcast`).
    pub queue_depth: IntGaugeVec,
    pub tcp_connections: IntGauge,
    pub tcp_connections_rejected: IntCounter,
    pub http_hit_requests: IntCounter,
    /// Sensors the integrity monitor currently leaves out (any engine shard).
    pub sensors_excluded: IntGauge,
    /// Engines now solving fewer windows because they fell behind
    /// ([`crate::engine::solve_one_in`]).
    pub engines_shedding: IntGauge,
    /// Times a sensor was excluded by the integrity monitor.
    pub sensor_exclusions: IntCounter,
    /// Rows the recorder committed, by kind (`hit`, `fix`, `nofix`, `expiry`).
    pub recording_rows: IntCounterVec,
    /// Entries the recorder lost, by reason (`queue_full`, `write_error`).
    pub recording_dropped: IntCounterVec,
    pub recording_commit_seconds: Histogram,
    /// Rows deleted by retention (age or size).
    pub recording_pruned_rows: IntCounter,
    /// UDP source addresses dropped from the rate table to respect its cap.
    pub sources_evicted: IntCounter,
    /// Emitters whose grouping state was evicted to respect `limits.max_emitters`.
    pub emitters_evicted: IntCounter,
    /// HTTP requests refused by the API's access control, by reason.
    pub api_denied: IntCounterVec,
    pub tcp_tls_handshake_failures: IntCounter,
    /// Bytes the process holds from its allocator, set at each rendering; only
    /// when the binary counts its allocations ([`set_heap_reader`]).
    heap_live_bytes: Option<IntGauge>,
}

/// How to read the process's live heap, when the binary counts its
/// allocations (the `heap-stats` feature of `main.rs`).
static HEAP_READER: OnceLock<fn() -> i64> = OnceLock::new();

/// Makes every [`Metrics`] created after it export `beamfix_heap_live_bytes`,
/// read by `read` when the metrics are rendered. The first reader set stays.
pub fn set_heap_reader(read: fn() -> i64) {
    let _ = HEAP_READER.set(read);
}

/// Label values of [`Metrics::hits_rejected`] for rejections outside the core.
pub mod reason {
    /// The hit queue was full (UDP only; TCP and HTTP wait instead).
    pub const QUEUE_FULL: &str = "queue_full";
    /// The daemon was shutting down.
    pub const SHUTDOWN: &str = "shutdown";
}

impl Metrics {
    /// Declares and registers every series.
    pub fn new() -> Result<Self, prometheus::Error> {
        let registry = Registry::new_custom(Some("beamfix".into()), None)?;
        macro_rules! reg {
            ($metric:expr) => {{
                let m = $metric;
                registry.register(Box::new(m.clone()))?;
                m
            }};
        }
        let counter_vec = |name: &str, help: &str, labels: &[&str]| {
            IntCounterVec::new(Opts::new(name, help), labels)
        };
        let histogram = |name: &str, help: &str, buckets: Vec<f64>| {
            Histogram::with_opts(HistogramOpts::new(name, help).buckets(buckets))
        };
        let m = Self {
            hits_received: reg!(counter_vec(
                "hits_received_total",
                "Hit lines received, by transport, before decoding.",
                &["transport"]
            )?),
            hits_rejected: reg!(counter_vec(
                "hits_rejected_total",
                "Hit lines rejected, by transport and reason.",
                &["transport", "reason"]
            )?),
            hits_processed: reg!(counter_vec(
                "hits_processed_total",
                "Decoded hits the engine has handled, whatever the outcome, by transport.",
                &["transport"]
            )?),
            udp_datagrams: reg!(IntCounter::new(
                "udp_datagrams_received_total",
                "UDP datagrams received."
            )?),
            pending: reg!(counter_vec(
                "hits_pending_total",
                "Accepted hits that completed no window, by reason.",
                &["reason"]
            )?),
            fixes: reg!(counter_vec(
                "fixes_total",
                "Fixes published, by method.",
                &["method"]
            )?),
            nofixes: reg!(counter_vec(
                "nofix_total",
                "Windows that gave no fix, by reason.",
                &["reason"]
            )?),
            track_updates: reg!(counter_vec(
                "track_updates_total",
                "What each fix did to its vessel's track.",
                &["kind"]
            )?),
            tracks_expired: reg!(IntCounter::new(
                "tracks_expired_total",
                "Tracks removed after going silent."
            )?),
            solve_seconds: reg!(histogram(
                "solve_seconds",
                "Time the pipeline took per hit that completed a window (grouping and solving).",
                exponential_buckets(1e-6, 2.0, 18)?
            )?),
            expire_seconds: reg!(histogram(
                "expire_seconds",
                "Time an engine's expiry step took (once a second per engine, and again while a fleet is left due; no hit is handled meanwhile).",
                exponential_buckets(1e-5, 2.0, 16)?
            )?),
            snapshot_step_seconds: reg!(histogram(
                "snapshot_step_seconds",
                "Time an engine's snapshot step took (a few dozen changed vessels written into the next REST and stream snapshot; no hit is handled meanwhile).",
                exponential_buckets(1e-5, 2.0, 16)?
            )?),
            hit_to_publish_seconds: reg!(histogram(
                "hit_to_publish_seconds",
                "From receiving the hit that completed a window to publishing its fix.",
                exponential_buckets(1e-5, 2.0, 16)?
            )?),
            fix_drms_meters: reg!(histogram(
                "fix_drms_meters",
                "Reported error (DRMS) of published fixes.",
                exponential_buckets(0.05, 2.0, 14)?
            )?),
            vessels_active: reg!(IntGauge::new(
                "vessels_active",
                "Vessels with a live track."
            )?),
            sensors_online: reg!(IntGauge::new(
                "sensors_online",
                "Sensors heard within the offline timeout."
            )?),
            ws_clients: reg!(IntGauge::new("ws_clients", "Connected WebSocket clients.")?),
            ws_messages_sent: reg!(IntCounter::new(
                "ws_messages_sent_total",
                "Messages handed to WebSocket clients' sockets."
            )?),
            ws_dropped_messages: reg!(counter_vec(
                "ws_dropped_messages_total",
                "Messages WebSocket clients did not get, by reason.",
                &["reason"]
            )?),
            ws_disconnects: reg!(counter_vec(
                "ws_disconnects_total",
                "WebSocket disconnections, by reason.",
                &["reason"]
            )?),
            queue_depth: reg!(IntGaugeVec::new(
                Opts::new("queue_depth", "Items waiting in a queue, by queue."),
                &["queue"]
            )?),
            tcp_connections: reg!(IntGauge::new(
                "tcp_connections",
                "Open TCP ingest connections."
            )?),
            tcp_connections_rejected: reg!(IntCounter::new(
                "tcp_connections_rejected_total",
                "TCP ingest connections refused at the connection limit."
            )?),
            http_hit_requests: reg!(IntCounter::new(
                "http_hit_requests_total",
                "POST /api/v1/hits requests."
            )?),
            engines_shedding: reg!(IntGauge::new(
                "engines_shedding",
                "Engines solving only some windows, being far behind (server.shed_from_queue_share)."
            )?),
            sensors_excluded: reg!(IntGauge::new(
                "sensors_excluded",
                "Sensors the integrity monitor currently excludes from every fix."
            )?),
            sensor_exclusions: reg!(IntCounter::new(
                "sensor_exclusions_total",
                "Times the integrity monitor excluded a sensor."
            )?),
            recording_rows: reg!(counter_vec(
                "recording_rows_total",
                "Rows the recorder committed to its database, by kind.",
                &["kind"]
            )?),
            recording_dropped: reg!(counter_vec(
                "recording_dropped_total",
                "Entries the recorder lost, by reason (queue_full, write_error).",
                &["reason"]
            )?),
            recording_commit_seconds: reg!(histogram(
                "recording_commit_seconds",
                "Time one batched recording transaction took to write and commit.",
                exponential_buckets(1e-4, 2.0, 16)?
            )?),
            recording_pruned_rows: reg!(IntCounter::new(
                "recording_pruned_rows_total",
                "Recorded rows deleted by retention (age or size)."
            )?),
            sources_evicted: reg!(IntCounter::new(
                "ingest_sources_evicted_total",
                "UDP source addresses dropped from the rate-limit table at its cap."
            )?),
            emitters_evicted: reg!(IntCounter::new(
                "emitters_evicted_total",
                "Emitters whose grouping state was evicted at limits.max_emitters."
            )?),
            api_denied: reg!(counter_vec(
                "api_requests_denied_total",
                "HTTP API requests refused by access control, by reason.",
                &["reason"]
            )?),
            tcp_tls_handshake_failures: reg!(IntCounter::new(
                "tcp_tls_handshake_failures_total",
                "TCP ingest connections closed for a failed or slow TLS handshake."
            )?),
            heap_live_bytes: match HEAP_READER.get() {
                Some(_) => Some(reg!(IntGauge::new(
                    "heap_live_bytes",
                    "Bytes allocated and not yet freed by the whole process (a binary \
                     built with the heap-stats feature only)."
                )?)),
                None => None,
            },
            registry,
        };
        Ok(m)
    }

    /// The Prometheus text exposition of every series.
    #[must_use]
    pub fn render(&self) -> String {
        if let (Some(gauge), Some(read)) = (&self.heap_live_bytes, HEAP_READER.get()) {
            gauge.set(read());
        }
        TextEncoder::new()
            .encode_to_string(&self.registry.gather())
            .unwrap_or_else(|e| format!("# encoding failed: {e}\n"))
    }

    /// Pre-resolved per-transport counters, for the hot paths.
    #[must_use]
    pub fn transport(&self, transport: Transport) -> TransportCounters {
        let t = transport.as_str();
        TransportCounters {
            received: self.hits_received.with_label_values(&[t]),
            processed: self.hits_processed.with_label_values(&[t]),
            queue_full: self
                .hits_rejected
                .with_label_values(&[t, reason::QUEUE_FULL]),
        }
    }

    /// Counts one rejected line.
    pub fn reject(&self, transport: Transport, reason: &str) {
        self.hits_rejected
            .with_label_values(&[transport.as_str(), reason])
            .inc();
    }
}

/// Counters of one transport, resolved once.
#[derive(Debug, Clone)]
pub struct TransportCounters {
    pub received: IntCounter,
    pub processed: IntCounter,
    pub queue_full: IntCounter,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_series_renders_with_the_beamfix_prefix() {
        let m = Metrics::new().expect("metrics");
        m.transport(Transport::Udp).received.inc();
        m.reject(Transport::Tcp, "malformed");
        m.solve_seconds.observe(1e-5);
        m.expire_seconds.observe(3e-3);
        m.snapshot_step_seconds.observe(2e-4);
        m.queue_depth.with_label_values(&["hits"]).set(3);
        let text = m.render();
        assert!(text.contains("beamfix_hits_received_total{transport=\"udp\"} 1"));
        assert!(
            text.contains("beamfix_hits_rejected_total{reason=\"malformed\",transport=\"tcp\"} 1")
        );
        assert!(text.contains("beamfix_solve_seconds_bucket"));
        assert!(text.contains("beamfix_expire_seconds_count 1"));
        assert!(text.contains("beamfix_snapshot_step_seconds_count 1"));
        assert!(text.contains("beamfix_queue_depth{queue=\"hits\"} 3"));
    }

    #[test]
    fn the_live_heap_is_exported_once_a_reader_is_set_and_read_at_each_rendering() {
        // The reader is process-wide: any `Metrics` created after this in the
        // test binary exports the gauge too, which no other test minds.
        fn twelve_mib() -> i64 {
            12 << 20
        }
        set_heap_reader(twelve_mib);
        let text = Metrics::new().expect("metrics").render();
        assert!(text.contains("beamfix_heap_live_bytes 12582912"), "{text}");
    }

    #[test]
    fn two_daemons_have_separate_registries() {
        let a = Metrics::new().expect("a");
        let b = Metrics::new().expect("b");
        a.udp_datagrams.inc();
        assert_eq!(b.udp_datagrams.get(), 0);
    }
}
