//! The checks every hit line passes before it is queued, shared by every
//! transport: authentication and replay (`crate::auth`), the per-sensor rate, the
//! stale-timestamp check (`crate::admission`), and the rate-limited log of what
//! was rejected. One [`Gate`] per daemon, so a line replayed over TCP after UDP,
//! or a sensor spreading a flood over transports, is caught.

use std::sync::{Mutex, PoisonError};

use std::sync::Arc;

use tokio::time::Instant;

use crate::admission::{BehindClock, LogLimiter, TokenBucket};
use crate::auth::{AuthError, Authenticator};
use crate::config::Config;
use crate::wire::WireError;

use super::Transport;

/// Why a line was not queued, with a fixed label per kind for counting.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejected {
    #[error(transparent)]
    Wire(#[from] WireError),
    #[error(transparent)]
    Auth(#[from] AuthError),
    #[error(transparent)]
    Stale(#[from] BehindClock),
    /// The sensor sent more than `limits.sensor_max_hits_per_s` (after its burst).
    #[error("sensor over its rate limit")]
    SensorRate,
    /// The UDP source address or TCP connection sent more than
    /// `limits.source_max_lines_per_s` (after its burst).
    #[error("source over its rate limit")]
    SourceRate,
    /// A UDP datagram over `limits.max_datagram_bytes`, dropped whole.
    #[error("datagram of {len} bytes exceeds the {max}-byte limit")]
    DatagramTooLong { len: usize, max: usize },
}

impl Rejected {
    /// A short, fixed label for metrics.
    #[must_use]
    pub fn reason(&self) -> &'static str {
        match self {
            Self::Wire(e) => e.reason(),
            Self::Auth(e) => e.reason(),
            Self::Stale(_) => BehindClock::REASON,
            Self::SensorRate => "sensor_rate",
            Self::SourceRate => "source_rate",
            Self::DatagramTooLong { .. } => "datagram_too_long",
        }
    }
}

/// The shared state of the checks.
#[derive(Debug)]
pub struct Gate {
    config: Arc<Config>,
    auth: Authenticator,
    /// One rate bucket per sensor, on the process clock.
    sensor_rates: Vec<Mutex<TokenBucket>>,
    /// One log limiter per transport.
    logs: [Mutex<LogLimiter>; 3],
    /// The limiter of TCP connection-level warnings (limit reached, TLS).
    connection_log: Mutex<LogLimiter>,
    epoch: Instant,
}

/// Rejection log lines allowed at once before the rate applies.
const LOG_BURST: f64 = 10.0;

impl Gate {
    #[must_use]
    pub fn new(config: Arc<Config>) -> Self {
        let limits = &config.limits;
        let n = config.network.len();
        let log = || {
            Mutex::new(LogLimiter::new(
                config.limits.reject_log_per_s,
                LOG_BURST,
                0,
            ))
        };
        Self {
            auth: Authenticator::new(config.auth.clone(), n),
            sensor_rates: (0..n)
                .map(|_| {
                    Mutex::new(TokenBucket::new(
                        limits.sensor_max_hits_per_s,
                        limits.sensor_burst_hits,
                        0,
                    ))
                })
                .collect(),
            logs: [log(), log(), log()],
            connection_log: log(),
            epoch: Instant::now(),
            config,
        }
    }

    #[must_use]
    pub fn config(&self) -> &Arc<Config> {
        &self.config
    }

    #[must_use]
    pub fn auth(&self) -> &Authenticator {
        &self.auth
    }

    /// Process time of an instant, ns since the gate was made.
    #[must_use]
    pub fn now_ns(&self, at: Instant) -> i64 {
        i64::try_from(at.saturating_duration_since(self.epoch).as_nanos()).unwrap_or(i64::MAX)
    }

    /// Takes one hit from a sensor's rate budget.
    pub fn admit_sensor(&self, sensor: crate::model::SensorIndex, now_ns: i64) -> bool {
        self.sensor_rates.get(sensor.get()).is_none_or(|b| {
            b.lock()
                .unwrap_or_else(PoisonError::into_inner)
                .try_take(now_ns)
        })
    }

    /// Whether a TCP connection-level warning (connection limit reached, TLS
    /// handshake failed) may be logged now, at most `limits.reject_log_per_s`
    /// a second: `Some(suppressed since the last one)`, or `None`.
    pub fn allow_connection_log(&self, now_ns: i64) -> Option<u64> {
        self.connection_log
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .allow(now_ns)
    }

    /// Logs a rejection, at most `limits.reject_log_per_s` lines a second per
    /// transport; each line says how many were suppressed before it.
    pub fn log_rejection(&self, transport: Transport, error: &Rejected, now_ns: i64) {
        let k = match transport {
            Transport::Udp => 0,
            Transport::Tcp => 1,
            Transport::Http => 2,
        };
        let allowed = self.logs[k]
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .allow(now_ns);
        if let Some(suppressed) = allowed {
            tracing::warn!(
                transport = transport.as_str(),
                reason = error.reason(),
                suppressed,
                "hit rejected: {error}"
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: i64 = 1_000_000_000;

    #[test]
    fn connection_warnings_are_rate_limited_and_count_what_they_suppressed() {
        let gate = Gate::new(Arc::new(Config::embedded_default().expect("config")));
        let allowed = (0..25)
            .filter(|_| gate.allow_connection_log(0).is_some())
            .count();
        assert_eq!(allowed, LOG_BURST as usize);
        // One line a second by default: the next one says 15 were suppressed.
        assert_eq!(gate.allow_connection_log(2 * S), Some(15));
    }
}
