//! Hits in: UDP datagrams and TCP streams of NDJSON hit lines, decoded by
//! [`crate::wire`] and queued, bounded, for the pipeline task. UDP drops on a full
//! queue (counted, `queue_full`); TCP and HTTP wait (backpressure to the sender).

pub mod frame;
pub mod gate;
pub mod tcp;
pub mod tls;
pub mod udp;

use std::sync::Arc;

use tokio::sync::mpsc;

use tokio::time::Instant;

use crate::auth::{AuthError, Verified};
use crate::metrics::{Metrics, TransportCounters};
use crate::model::Hit;
use crate::wire::{Decoder, WireError};
pub use gate::{Gate, Rejected};

/// How a hit reached the daemon.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Transport {
    Udp,
    Tcp,
    Http,
}

impl Transport {
    pub const ALL: [Transport; 3] = [Self::Udp, Self::Tcp, Self::Http];

    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Udp => "udp",
            Self::Tcp => "tcp",
            Self::Http => "http",
        }
    }
}

/// A decoded hit on its way to the pipeline task.
#[derive(Debug, Clone)]
pub struct IngestHit {
    pub hit: Hit,
    pub transport: Transport,
    /// When the daemon read the bytes that held it (process clock).
    pub received_at: Instant,
}

/// The queues into the engine tasks: each hit goes to the shard of its emitter.
#[derive(Debug, Clone)]
pub struct HitSender {
    shards: Vec<mpsc::Sender<IngestHit>>,
}

/// Why a hit was not queued.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QueueError {
    Full,
    Closed,
}

impl HitSender {
    /// One bounded queue per shard, `capacity` hits in all; returns the sender and
    /// each shard's receiver.
    #[must_use]
    pub fn channels(shards: usize, capacity: usize) -> (Self, Vec<mpsc::Receiver<IngestHit>>) {
        let per_shard = (capacity / shards.max(1)).max(1);
        let (tx, rx): (Vec<_>, Vec<_>) =
            (0..shards.max(1)).map(|_| mpsc::channel(per_shard)).unzip();
        (Self { shards: tx }, rx)
    }

    /// The shard of an emitter: FNV-1a of its id, so the same emitter always goes
    /// to the same engine.
    #[must_use]
    pub fn shard_of(&self, emitter: &crate::model::EmitterId) -> usize {
        shard_of(emitter.as_str(), self.shards.len())
    }

    /// Queues without waiting (UDP).
    pub fn try_send(&self, hit: IngestHit) -> Result<(), QueueError> {
        let k = self.shard_of(&hit.hit.emitter);
        self.shards[k].try_send(hit).map_err(|e| match e {
            mpsc::error::TrySendError::Full(_) => QueueError::Full,
            mpsc::error::TrySendError::Closed(_) => QueueError::Closed,
        })
    }

    /// Queues, waiting for room (TCP, HTTP): backpressure.
    pub async fn send(&self, hit: IngestHit) -> Result<(), QueueError> {
        let k = self.shard_of(&hit.hit.emitter);
        self.shards[k]
            .send(hit)
            .await
            .map_err(|_| QueueError::Closed)
    }

    /// Hits waiting, all shards.
    #[must_use]
    pub fn queued(&self) -> usize {
        self.shards
            .iter()
            .map(|s| s.max_capacity() - s.capacity())
            .sum()
    }
}

/// The shard (of `n`) an emitter id belongs to.
#[must_use]
pub fn shard_of(emitter: &str, n: usize) -> usize {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in emitter.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    (h % n.max(1) as u64) as usize
}

/// Decodes lines of one transport, counting what it receives and rejects.
#[derive(Debug)]
pub struct LineDecoder {
    gate: Arc<Gate>,
    decoder: Decoder,
    transport: Transport,
    counters: TransportCounters,
    metrics: Metrics,
}

impl LineDecoder {
    #[must_use]
    pub fn new(gate: &Arc<Gate>, transport: Transport, metrics: &Metrics) -> Self {
        Self {
            gate: gate.clone(),
            decoder: Decoder::new(),
            transport,
            counters: metrics.transport(transport),
            metrics: metrics.clone(),
        }
    }

    /// Checks and decodes one line received at `received_at`; a bad line is
    /// counted by its reason, logged (rate-limited) and returned as the error.
    pub fn decode(&mut self, line: &[u8], received_at: Instant) -> Result<IngestHit, Rejected> {
        self.counters.received.inc();
        let now_ns = self.gate.now_ns(received_at);
        match self.screen(line, now_ns, crate::app::wall_clock_ns()) {
            Ok(hit) => Ok(IngestHit {
                hit,
                transport: self.transport,
                received_at,
            }),
            Err(e) => {
                self.reject(e.reason());
                self.gate.log_rejection(self.transport, &e, now_ns);
                Err(e)
            }
        }
    }

    /// The checks, cheapest first: length, signature and replay (before any
    /// JSON), the hit itself, its agreement with the signed header, its age, and
    /// its sensor's rate.
    fn screen(&mut self, line: &[u8], now_ns: i64, wall_ns: i64) -> Result<Hit, Rejected> {
        if line.len() > crate::wire::MAX_LINE_BYTES {
            return Err(WireError::TooLong {
                len: line.len(),
                max: crate::wire::MAX_LINE_BYTES,
            }
            .into());
        }
        let config = self.gate.config();
        let verified = self.gate.auth().verify(line, &config.network)?;
        let (payload, signed) = match verified {
            Verified::Signed {
                sensor,
                seq,
                payload,
            } => (payload, Some((sensor, seq))),
            Verified::Unsigned(payload) => (payload, None),
        };
        let mut hit = self.decoder.decode_line(payload, &config.network)?;
        // `auth.allow_unauthenticated` admits plain lines from sensors without a
        // key only: a keyed sensor's hits must carry its signature even then, so
        // the demo switch cannot be used to speak for a real sensor.
        if signed.is_none() && config.auth.key(hit.sensor).is_some() {
            return Err(AuthError::Unauthenticated.into());
        }
        if let Some((sensor, seq)) = signed {
            if hit.sensor != sensor || hit.seq.is_some_and(|s| s != seq) {
                return Err(AuthError::Mismatch.into());
            }
            hit.seq = Some(seq);
        }
        crate::admission::check_not_stale(hit.t_ns, wall_ns, config.limits.max_clock_behind_ns)?;
        if !self.gate.admit_sensor(hit.sensor, now_ns) {
            return Err(Rejected::SensorRate);
        }
        Ok(hit)
    }

    /// Counts (and logs) a line rejected before it was looked at: a source over
    /// its rate, a datagram too long.
    pub fn reject_unread(&mut self, error: &Rejected, received_at: Instant) {
        self.counters.received.inc();
        self.reject(error.reason());
        self.gate
            .log_rejection(self.transport, error, self.gate.now_ns(received_at));
    }

    /// The shared checks.
    #[must_use]
    pub fn gate(&self) -> &Arc<Gate> {
        &self.gate
    }

    /// Counts a line rejected before decoding (framing) or after (queue).
    pub fn reject(&self, reason: &str) {
        if reason == crate::metrics::reason::QUEUE_FULL {
            self.counters.queue_full.inc();
        } else {
            self.metrics.reject(self.transport, reason);
        }
    }

    /// Counts a line the framer gave up on as too long.
    pub fn too_long(&mut self, len: usize) {
        self.counters.received.inc();
        let e = WireError::TooLong {
            len,
            max: crate::wire::MAX_LINE_BYTES,
        };
        self.reject(e.reason());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::auth::SensorKey;
    use crate::config::Config;

    #[test]
    fn with_unauthenticated_sensors_allowed_a_keyed_sensor_still_must_sign() {
        let mut config = Config::embedded_default().expect("config");
        config.auth.allow_unauthenticated = true;
        config.auth.keys = vec![None; config.network.len()];
        let key_hex = "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f";
        config.auth.keys[0] = Some(SensorKey::from_hex(key_hex).expect("key"));
        let (keyed, plain) = (config.network.ids[0].clone(), config.network.ids[1].clone());
        let gate = Arc::new(Gate::new(Arc::new(config)));
        let metrics = Metrics::new().expect("metrics");
        let mut decoder = LineDecoder::new(&gate, Transport::Udp, &metrics);
        let t_ns = crate::app::wall_clock_ns();
        let line =
            |sensor: &str| format!(r#"{{"sensor":"{sensor}","emitter":"E-1","t_ns":{t_ns}}}"#);
        let now = Instant::now();
        assert!(decoder.decode(line(&plain).as_bytes(), now).is_ok());
        let refused = decoder
            .decode(line(&keyed).as_bytes(), now)
            .expect_err("unsigned");
        assert_eq!(refused.reason(), "unauthenticated");
        let mut signed = Vec::new();
        SensorKey::from_hex(key_hex).expect("key").sign_line(
            &keyed,
            1,
            line(&keyed).as_bytes(),
            &mut signed,
        );
        assert!(decoder.decode(&signed, now).is_ok());
    }

    #[test]
    fn an_emitter_always_maps_to_one_shard_and_shards_share_the_load() {
        let mut counts = [0_usize; 4];
        for i in 0..4000 {
            let id = format!("E-{i:09}");
            let k = shard_of(&id, 4);
            assert_eq!(k, shard_of(&id, 4));
            counts[k] += 1;
        }
        assert!(counts.iter().all(|&c| c > 800), "{counts:?}");
        assert_eq!(shard_of("anything", 1), 0);
    }
}
