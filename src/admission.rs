//! Admission limits for hostile input (pure; time passed in): token buckets for
//! per-sensor and per-source rates, a capped table of sources, a rate-limited log
//! decision, and the check that a hit is not from the far past. The `[limits]`
//! config table lives here too.
//!
//! None of this reads a clock: callers pass process time (`now_ns`) for rates and
//! the wall clock (`wall_ns`) for timestamp checks.

use std::collections::HashMap;
use std::hash::Hash;

use serde::Deserialize;

/// A token bucket: `rate_per_s` tokens a second up to `burst`; each admitted item
/// takes one. Time that runs backwards refills nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TokenBucket {
    tokens: f64,
    last_ns: i64,
    rate_per_s: f64,
    burst: f64,
}

impl TokenBucket {
    /// A full bucket at `now_ns`.
    #[must_use]
    pub fn new(rate_per_s: f64, burst: f64, now_ns: i64) -> Self {
        Self {
            tokens: burst,
            last_ns: now_ns,
            rate_per_s,
            burst,
        }
    }

    fn refill(&mut self, now_ns: i64) {
        if now_ns > self.last_ns {
            let dt_s = (now_ns - self.last_ns) as f64 * 1e-9;
            self.tokens = (self.tokens + dt_s * self.rate_per_s).min(self.burst);
            self.last_ns = now_ns;
        }
    }

    /// Takes a token if there is one.
    pub fn try_take(&mut self, now_ns: i64) -> bool {
        self.refill(now_ns);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }

    /// When the bucket was last refilled (its owner's last activity).
    #[must_use]
    pub fn last_ns(&self) -> i64 {
        self.last_ns
    }
}

/// One token bucket per source (an address, a sensor), at most `max_sources` of
/// them: a new source beyond the cap first evicts the sources idle for longest
/// (half of the table), so memory stays bounded whatever addresses arrive.
#[derive(Debug, Clone)]
pub struct SourceLimiter<K> {
    buckets: HashMap<K, TokenBucket>,
    rate_per_s: f64,
    burst: f64,
    max_sources: usize,
    evicted: u64,
}

impl<K: Hash + Eq + Clone> SourceLimiter<K> {
    #[must_use]
    pub fn new(rate_per_s: f64, burst: f64, max_sources: usize) -> Self {
        Self {
            buckets: HashMap::new(),
            rate_per_s,
            burst,
            max_sources: max_sources.max(1),
            evicted: 0,
        }
    }

    /// Whether `source` may send one more item at `now_ns`.
    pub fn admit(&mut self, source: &K, now_ns: i64) -> bool {
        if let Some(b) = self.buckets.get_mut(source) {
            return b.try_take(now_ns);
        }
        if self.buckets.len() >= self.max_sources {
            self.evict_idlest();
        }
        let mut bucket = TokenBucket::new(self.rate_per_s, self.burst, now_ns);
        let admitted = bucket.try_take(now_ns);
        self.buckets.insert(source.clone(), bucket);
        admitted
    }

    fn evict_idlest(&mut self) {
        let mut times: Vec<i64> = self.buckets.values().map(TokenBucket::last_ns).collect();
        let half = times.len() / 2;
        let (_, cut, _) = times.select_nth_unstable(half);
        let cut = *cut;
        let before = self.buckets.len();
        self.buckets.retain(|_, b| b.last_ns() > cut);
        self.evicted += (before - self.buckets.len()) as u64;
    }

    /// Sources tracked now.
    #[must_use]
    pub fn len(&self) -> usize {
        self.buckets.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.buckets.is_empty()
    }

    /// Sources evicted so far to respect the cap.
    #[must_use]
    pub fn evicted(&self) -> u64 {
        self.evicted
    }
}

/// Decides which of a stream of events gets a log line: at most `per_s` a second
/// after a burst of `burst`, each allowed line saying how many were suppressed
/// since the last one.
#[derive(Debug, Clone)]
pub struct LogLimiter {
    bucket: TokenBucket,
    suppressed: u64,
}

impl LogLimiter {
    #[must_use]
    pub fn new(per_s: f64, burst: f64, now_ns: i64) -> Self {
        Self {
            bucket: TokenBucket::new(per_s, burst, now_ns),
            suppressed: 0,
        }
    }

    /// `Some(suppressed since the last logged event)` when this event may be
    /// logged, `None` when it is to be suppressed.
    pub fn allow(&mut self, now_ns: i64) -> Option<u64> {
        if self.bucket.try_take(now_ns) {
            Some(std::mem::take(&mut self.suppressed))
        } else {
            self.suppressed += 1;
            None
        }
    }
}

/// A hit stamped further behind the wall clock than the limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("hit is stamped {behind_s} s behind the daemon's clock")]
pub struct BehindClock {
    pub behind_s: i64,
}

impl BehindClock {
    pub const REASON: &'static str = "behind_clock";
}

/// Checks that a hit stamped `t_ns` is at most `max_behind_ns` older than the
/// wall clock `wall_ns` (the future side is the engine's `ahead_of_clock`).
pub fn check_not_stale(t_ns: i64, wall_ns: i64, max_behind_ns: i64) -> Result<(), BehindClock> {
    let behind_ns = wall_ns.saturating_sub(t_ns);
    if behind_ns > max_behind_ns {
        Err(BehindClock {
            behind_s: behind_ns / 1_000_000_000,
        })
    } else {
        Ok(())
    }
}

/// `[limits]` as written. Rates are per second of the daemon's clock, except the
/// per-emitter rate, which is per second of the emitter's own hit times.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawLimits {
    /// Hits a second one sensor may send (after its burst), all transports.
    pub sensor_max_hits_per_s: f64,
    pub sensor_burst_hits: f64,
    /// Lines a second one UDP source address or one TCP connection may send,
    /// checked before any decoding or HMAC.
    pub source_max_lines_per_s: f64,
    pub source_burst_lines: f64,
    /// UDP source addresses tracked at most.
    pub max_sources: usize,
    /// Largest UDP datagram accepted, bytes; larger ones are dropped whole.
    pub max_datagram_bytes: usize,
    /// How far a hit may be stamped behind the daemon's wall clock, s.
    pub max_clock_behind_s: f64,
    /// Emitters with grouping state, at most, per engine shard; a new one beyond
    /// evicts the stalest.
    pub max_emitters: usize,
    /// Hits a second of its own time one emitter may have accepted (after its
    /// burst); a real one has one per sensor per rotation.
    pub emitter_max_hits_per_s: f64,
    pub emitter_burst_hits: f64,
    /// Rejection log lines a second, per transport (after a burst of ten).
    pub reject_log_per_s: f64,
}

impl Default for RawLimits {
    fn default() -> Self {
        Self {
            sensor_max_hits_per_s: 20_000.0,
            sensor_burst_hits: 40_000.0,
            source_max_lines_per_s: 50_000.0,
            source_burst_lines: 100_000.0,
            max_sources: 4096,
            max_datagram_bytes: 16_384,
            max_clock_behind_s: 3600.0,
            max_emitters: 50_000,
            emitter_max_hits_per_s: 100.0,
            emitter_burst_hits: 600.0,
            reject_log_per_s: 1.0,
        }
    }
}

/// `[limits]`, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct LimitsConfig {
    pub sensor_max_hits_per_s: f64,
    pub sensor_burst_hits: f64,
    pub source_max_lines_per_s: f64,
    pub source_burst_lines: f64,
    pub max_sources: usize,
    pub max_datagram_bytes: usize,
    pub max_clock_behind_ns: i64,
    pub max_emitters: usize,
    pub emitter_max_hits_per_s: f64,
    pub emitter_burst_hits: f64,
    pub reject_log_per_s: f64,
}

/// A `[limits]` value out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("limits.{key} must be {requirement}, got {value}")]
pub struct LimitsError {
    pub key: &'static str,
    pub requirement: &'static str,
    pub value: f64,
}

impl LimitsConfig {
    pub fn validate(raw: &RawLimits) -> Result<Self, LimitsError> {
        for (key, value) in [
            ("sensor_max_hits_per_s", raw.sensor_max_hits_per_s),
            ("source_max_lines_per_s", raw.source_max_lines_per_s),
            ("max_clock_behind_s", raw.max_clock_behind_s),
            ("emitter_max_hits_per_s", raw.emitter_max_hits_per_s),
            ("reject_log_per_s", raw.reject_log_per_s),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(LimitsError {
                    key,
                    requirement: "a positive finite number",
                    value,
                });
            }
        }
        for (key, value) in [
            ("sensor_burst_hits", raw.sensor_burst_hits),
            ("source_burst_lines", raw.source_burst_lines),
            ("emitter_burst_hits", raw.emitter_burst_hits),
        ] {
            if !(value.is_finite() && value >= 1.0) {
                return Err(LimitsError {
                    key,
                    requirement: "a finite number of at least 1",
                    value,
                });
            }
        }
        for (key, value) in [
            ("max_sources", raw.max_sources),
            ("max_emitters", raw.max_emitters),
            ("max_datagram_bytes", raw.max_datagram_bytes),
        ] {
            if value == 0 {
                return Err(LimitsError {
                    key,
                    requirement: "at least 1",
                    value: 0.0,
                });
            }
        }
        Ok(Self {
            sensor_max_hits_per_s: raw.sensor_max_hits_per_s,
            sensor_burst_hits: raw.sensor_burst_hits,
            source_max_lines_per_s: raw.source_max_lines_per_s,
            source_burst_lines: raw.source_burst_lines,
            max_sources: raw.max_sources,
            max_datagram_bytes: raw.max_datagram_bytes,
            max_clock_behind_ns: (raw.max_clock_behind_s * 1e9) as i64,
            max_emitters: raw.max_emitters,
            emitter_max_hits_per_s: raw.emitter_max_hits_per_s,
            emitter_burst_hits: raw.emitter_burst_hits,
            reject_log_per_s: raw.reject_log_per_s,
        })
    }
}

impl Default for LimitsConfig {
    fn default() -> Self {
        // The defaults are valid by construction (a test checks it).
        Self::validate(&RawLimits::default()).unwrap_or_else(|e| unreachable!("{e}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: i64 = 1_000_000_000;

    #[test]
    fn a_bucket_admits_its_burst_then_its_rate() {
        let mut b = TokenBucket::new(10.0, 5.0, 0);
        assert_eq!((0..8).filter(|_| b.try_take(0)).count(), 5);
        assert!(!b.try_take(S / 20), "half a token after 50 ms");
        assert!(b.try_take(S / 10));
        // A second later: ten more, not more than the burst.
        assert_eq!((0..20).filter(|_| b.try_take(2 * S)).count(), 5);
    }

    #[test]
    fn time_running_backwards_refills_nothing() {
        let mut b = TokenBucket::new(1000.0, 1.0, 10 * S);
        assert!(b.try_take(10 * S));
        assert!(!b.try_take(0));
        assert!(!b.try_take(10 * S));
    }

    #[test]
    fn the_source_table_stays_under_its_cap_and_keeps_the_busy_sources() {
        let mut l: SourceLimiter<u32> = SourceLimiter::new(1.0, 2.0, 100);
        for t in 0..10_000_u32 {
            l.admit(&t, i64::from(t));
            assert!(l.len() <= 100);
        }
        assert!(l.evicted() >= 9_900);
        // A source that floods is limited whatever else arrives.
        let mut l: SourceLimiter<u32> = SourceLimiter::new(1.0, 2.0, 100);
        let admitted = (0..1000).filter(|_| l.admit(&7, 0)).count();
        assert_eq!(admitted, 2);
    }

    #[test]
    fn the_log_limiter_reports_what_it_suppressed() {
        let mut l = LogLimiter::new(1.0, 2.0, 0);
        assert_eq!(l.allow(0), Some(0));
        assert_eq!(l.allow(0), Some(0));
        assert_eq!(l.allow(0), None);
        assert_eq!(l.allow(S / 2), None);
        assert_eq!(l.allow(S), Some(2));
    }

    #[test]
    fn a_hit_from_the_far_past_is_stale_and_a_recent_one_is_not() {
        let wall = 1_700_000_000 * S;
        assert_eq!(check_not_stale(wall - 10 * S, wall, 60 * S), Ok(()));
        assert_eq!(check_not_stale(wall + 10 * S, wall, 60 * S), Ok(()));
        assert_eq!(
            check_not_stale(wall - 7200 * S, wall, 3600 * S),
            Err(BehindClock { behind_s: 7200 })
        );
        assert!(check_not_stale(i64::MIN, wall, 3600 * S).is_err());
    }

    #[test]
    fn default_limits_are_valid_and_bad_ones_are_named() {
        let d = LimitsConfig::default();
        assert_eq!(d.max_clock_behind_ns, 3600 * S);
        let raw = RawLimits {
            sensor_max_hits_per_s: f64::NAN,
            ..RawLimits::default()
        };
        assert_eq!(
            LimitsConfig::validate(&raw).map_err(|e| e.key),
            Err("sensor_max_hits_per_s")
        );
    }
}
