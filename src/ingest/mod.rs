//! Hits in: UDP datagrams and TCP streams of NDJSON hit lines, decoded by
//! [`crate::wire`] and queued, bounded, for the pipeline task. UDP drops on a full
//! queue (counted, `queue_full`); TCP and HTTP wait (backpressure to the sender).

pub mod frame;
pub mod tcp;
pub mod udp;

use std::sync::Arc;

use tokio::sync::mpsc;
use tokio::time::Instant;

use crate::config::Config;
use crate::metrics::{Metrics, TransportCounters};
use crate::model::Hit;
use crate::wire::{Decoder, WireError};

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

/// The queue into the pipeline task.
pub type HitSender = mpsc::Sender<IngestHit>;

/// Decodes lines of one transport, counting what it receives and rejects.
#[derive(Debug)]
pub struct LineDecoder {
    config: Arc<Config>,
    decoder: Decoder,
    transport: Transport,
    counters: TransportCounters,
    metrics: Metrics,
}

impl LineDecoder {
    #[must_use]
    pub fn new(config: Arc<Config>, transport: Transport, metrics: &Metrics) -> Self {
        Self {
            config,
            decoder: Decoder::new(),
            transport,
            counters: metrics.transport(transport),
            metrics: metrics.clone(),
        }
    }

    /// Decodes one line received at `received_at`; a bad line is counted by its
    /// reason and returned as the error.
    pub fn decode(&mut self, line: &[u8], received_at: Instant) -> Result<IngestHit, WireError> {
        self.counters.received.inc();
        match self.decoder.decode_line(line, &self.config.network) {
            Ok(hit) => Ok(IngestHit {
                hit,
                transport: self.transport,
                received_at,
            }),
            Err(e) => {
                self.reject(e.reason());
                Err(e)
            }
        }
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
