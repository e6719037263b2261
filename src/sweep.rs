//! Grouping of hits per emitter into solver windows (pure; time is the hits' own).
//!
//! Each emitter keeps a short, time-sorted history of its hits and an online
//! estimate of its rotation period from successive hits of the same sensor. Every
//! hit that arrives as the emitter's newest completes a window: the hits of the
//! last `window_rotations` rotations before it, each sensor at most once per
//! rotation. A hit that arrives late (within the reorder window) is stored for
//! later windows but completes none, so no window is solved twice.

use std::collections::VecDeque;

use crate::admission::TokenBucket;
use crate::config::{GroupingConfig, RadarConfig};
use crate::deadline::Deadlines;
use crate::model::{first_sighting, EmitterId, FastMap, Hit, SensorIndex, NS_PER_S};

/// Share of a period by which rotation slots stop short of a whole rotation, so
/// that the same sensor's hit one rotation earlier falls in the older slot even
/// when the vessel's motion or timing noise shortens the interval.
const SLOT_GUARD: f64 = 0.05;
/// Successive-hit intervals kept per emitter for the median period estimate.
const PERIOD_SAMPLES: usize = 16;
/// Relative disagreement above which an interval is not a period sample.
const PERIOD_TOLERANCE: f64 = 0.03;
/// Consecutive disagreeing intervals after which the estimate is reset (the radar
/// changed speed or mode).
const PERIOD_RESET_AFTER: u32 = 12;
/// Hits kept per emitter at most, whatever their times: a real one holds about
/// sensors x (window rotations + 1), a few dozen.
const MAX_HISTORY_HITS: usize = 256;

/// Why a hit was not accepted. Each is counted by the caller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Rejection {
    #[error("hit arrived {late_ms} ms behind its emitter's newest, beyond the reorder window")]
    TooLate { late_ms: i64 },
    #[error("duplicate of a hit {apart_us} us away from the same sensor")]
    Duplicate { apart_us: i64 },
    /// The emitter has more hits than `limits.emitter_max_hits_per_s` allows (in
    /// its own time, after a burst): a flood, not a radar.
    #[error("emitter over its hit rate")]
    EmitterFlood,
}

impl Rejection {
    #[must_use]
    pub fn reason(&self) -> &'static str {
        match self {
            Self::TooLate { .. } => "too_late",
            Self::Duplicate { .. } => "duplicate",
            Self::EmitterFlood => "emitter_flood",
        }
    }
}

/// Why an accepted hit completed no window.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pending {
    /// The rotation period is not yet known for this emitter.
    PeriodUnknown,
    /// The newest rotation holds fewer than three sensors.
    TooFewSensors { got: usize },
    /// The hit was late; it is kept for later windows.
    Late,
    /// The hit completed a window that was not solved: its engine was behind
    /// and solved only one in so many of each emitter's windows
    /// ([`crate::pipeline::Pipeline::push_solving_one_in`]). The hit is kept
    /// for the emitter's next windows, the solved one among them.
    Shed,
}

impl Pending {
    /// A short, fixed label for counting.
    #[must_use]
    pub fn reason(&self) -> &'static str {
        match self {
            Self::PeriodUnknown => "period_unknown",
            Self::TooFewSensors { .. } => "too_few_sensors",
            Self::Late => "late",
            Self::Shed => "shed_under_load",
        }
    }
}

/// One hit as the grouping stage stores it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StoredHit {
    pub sensor: SensorIndex,
    pub t_ns: i64,
}

/// A completed window, borrowed from the grouper until the next call.
#[derive(Debug)]
pub struct WindowView<'a> {
    pub emitter: EmitterId,
    /// Hits sorted by time, each sensor at most once per rotation slot.
    pub hits: &'a [StoredHit],
    /// `hits[sweep_start..]` is the newest rotation.
    pub sweep_start: usize,
    pub period_s: f64,
    pub period_known: bool,
}

/// What a pushed hit led to.
#[derive(Debug)]
pub enum Grouped<'a> {
    Window(WindowView<'a>),
    Pending(Pending),
}

/// Online rotation-period estimate of one emitter: the median of recent
/// successive-hit intervals of the same sensor, divided by the number of rotations
/// between them.
#[derive(Debug, Clone)]
pub struct PeriodEstimator {
    /// The recent samples, a ring written at `next`; once it is full, the
    /// sample at `next` is the one the next push evicts.
    samples: [f64; PERIOD_SAMPLES],
    /// The same samples in ascending order (`f64::total_cmp`), kept as each one
    /// comes and goes, so that the median is a read rather than a sort per hit.
    sorted: [f64; PERIOD_SAMPLES],
    len: usize,
    next: usize,
    estimate_s: Option<f64>,
    disagreeing: u32,
}

impl Default for PeriodEstimator {
    fn default() -> Self {
        Self {
            samples: [0.0; PERIOD_SAMPLES],
            sorted: [0.0; PERIOD_SAMPLES],
            len: 0,
            next: 0,
            estimate_s: None,
            disagreeing: 0,
        }
    }
}

impl PeriodEstimator {
    #[must_use]
    pub fn estimate_s(&self) -> Option<f64> {
        self.estimate_s
    }

    fn push(&mut self, sample: f64) {
        if self.len == PERIOD_SAMPLES {
            // The ring is full: its oldest sample, about to be overwritten,
            // leaves the sorted copy (the same bits are there).
            let oldest = self.samples[self.next];
            let sorted = &mut self.sorted[..self.len];
            let at = sorted.partition_point(|s| s.total_cmp(&oldest).is_lt());
            sorted.copy_within(at + 1.., at);
            self.len -= 1;
        }
        let sorted = &mut self.sorted[..=self.len];
        let at = sorted[..self.len].partition_point(|s| s.total_cmp(&sample).is_le());
        sorted.copy_within(at..self.len, at + 1);
        sorted[at] = sample;
        self.len += 1;
        self.samples[self.next] = sample;
        self.next = (self.next + 1) % PERIOD_SAMPLES;
    }

    fn median(&self) -> f64 {
        self.sorted[self.len / 2]
    }

    /// The samples in the order they came: a full ring starts at `next`, its
    /// oldest; one not yet full holds them from the start.
    fn oldest_first(&self) -> impl Iterator<Item = f64> + '_ {
        let start = if self.len == PERIOD_SAMPLES {
            self.next
        } else {
            0
        };
        (0..self.len).map(move |i| self.samples[(start + i) % PERIOD_SAMPLES])
    }

    /// Feeds the interval between two successive hits of one sensor.
    pub fn observe(&mut self, interval_s: f64, min_s: f64, max_s: f64) {
        match self.estimate_s {
            None => {
                if !(min_s..=max_s).contains(&interval_s) {
                    return;
                }
                // Bootstrap: two intervals that agree, so one spurious hit cannot
                // set the period.
                let agrees = self.samples[..self.len]
                    .iter()
                    .any(|s| (s - interval_s).abs() <= PERIOD_TOLERANCE * interval_s);
                self.push(interval_s);
                if agrees {
                    self.estimate_s = Some(self.median_of_agreeing(interval_s));
                }
            }
            Some(p) => {
                let k = (interval_s / p).round();
                let sample = interval_s / k;
                if (1.0..=4.0).contains(&k) && (sample - p).abs() <= PERIOD_TOLERANCE * p {
                    self.disagreeing = 0;
                    self.push(sample);
                    self.estimate_s = Some(self.median());
                } else {
                    self.disagreeing += 1;
                    if self.disagreeing >= PERIOD_RESET_AFTER {
                        *self = Self::default();
                    }
                }
            }
        }
    }

    /// Keeps only the samples within the tolerance of `around`, oldest first,
    /// and returns their median.
    fn median_of_agreeing(&mut self, around: f64) -> f64 {
        let mut kept = [0.0; PERIOD_SAMPLES];
        let mut n = 0;
        for s in self.oldest_first() {
            if (s - around).abs() <= PERIOD_TOLERANCE * around {
                kept[n] = s;
                n += 1;
            }
        }
        self.samples = kept;
        self.sorted = kept;
        self.sorted[..n].sort_unstable_by(f64::total_cmp);
        self.len = n;
        self.next = n % PERIOD_SAMPLES;
        self.median()
    }
}

#[derive(Debug, Clone, Default)]
struct EmitterState {
    /// Time-sorted. Its newest hit only ever moves later, so the emitter's
    /// expiry instant does too (what [`Deadlines`] needs). The exception: an
    /// emitter whose first hit was rejected has none, and is queued at the
    /// expiry that hit would have given; it goes then, whatever came since.
    history: VecDeque<StoredHit>,
    /// The instant this emitter is queued at in `Grouper::deadlines`.
    queued_ns: i64,
    period: PeriodEstimator,
    /// Hit budget on the emitter's own clock (made at its first hit).
    budget: Option<TokenBucket>,
}

/// Bounds on what hostile traffic can make the grouper hold or do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmitterLimits {
    /// Emitters with state at most; a new one beyond evicts the stalest eighth.
    pub max_emitters: usize,
    /// Accepted hits per second of the emitter's own hit times, after `burst_hits`.
    /// Hit times cannot run ahead of the daemon's clock (`ahead_of_clock`), so
    /// this also bounds the windows solved per emitter per second of real time.
    pub max_hits_per_s: f64,
    pub burst_hits: f64,
}

impl EmitterLimits {
    /// From the `[limits]` table.
    #[must_use]
    pub fn of(limits: &crate::admission::LimitsConfig) -> Self {
        Self {
            max_emitters: limits.max_emitters,
            max_hits_per_s: limits.emitter_max_hits_per_s,
            burst_hits: limits.emitter_burst_hits,
        }
    }
}

/// Per-emitter grouping of hits into windows.
#[derive(Debug)]
pub struct Grouper {
    grouping: GroupingConfig,
    radar: RadarConfig,
    /// Boxed, so that a bucket is small: the map churns as emitters come and
    /// go, and its rehashes and one-time doubling move buckets, not states.
    emitters: FastMap<EmitterId, Box<EmitterState>>,
    deadlines: Deadlines<EmitterId>,
    /// Output buffer reused across windows.
    window: Vec<StoredHit>,
    limits: Option<EmitterLimits>,
    evicted: u64,
}

impl Grouper {
    #[must_use]
    pub fn new(grouping: GroupingConfig, radar: RadarConfig) -> Self {
        Self {
            grouping,
            radar,
            emitters: FastMap::default(),
            deadlines: Deadlines::default(),
            window: Vec::new(),
            limits: None,
            evicted: 0,
        }
    }

    /// The same grouper with a cap on emitters and a per-emitter hit budget.
    #[must_use]
    pub fn with_limits(mut self, limits: EmitterLimits) -> Self {
        self.limits = Some(limits);
        self
    }

    /// Emitters evicted so far to respect the cap.
    #[must_use]
    pub fn evicted(&self) -> u64 {
        self.evicted
    }

    /// Forgets the stalest eighth of the emitters (by newest hit), so that a
    /// stream of new ids costs amortised O(log n) per id.
    // Taken rarely: out of line, so that the common path's code stays small
    // (the instruction cache; docs/performance.md, eighteenth session).
    #[cold]
    fn evict_stalest(&mut self) {
        let mut newest: Vec<i64> = self
            .emitters
            .values()
            .map(|st| st.history.back().map_or(i64::MIN, |h| h.t_ns))
            .collect();
        let k = newest.len() / 8;
        let (_, cut, _) = newest.select_nth_unstable(k);
        let cut = *cut;
        let before = self.emitters.len();
        self.emitters
            .retain(|_, st| st.history.back().map_or(i64::MIN, |h| h.t_ns) > cut);
        self.evicted += (before - self.emitters.len()) as u64;
        self.deadlines.compact(&self.emitters, |st| st.queued_ns);
    }

    /// Number of emitters with state.
    #[must_use]
    pub fn emitters(&self) -> usize {
        self.emitters.len()
    }

    /// The current period estimate of an emitter, seconds.
    #[must_use]
    pub fn period_s(&self, emitter: &EmitterId) -> Option<f64> {
        self.radar
            .known_period_s
            .or_else(|| self.emitters.get(emitter)?.period.estimate_s())
    }

    /// Forgets emitters whose newest hit is older than `now_ns` minus the timeout.
    /// Returns how many were forgotten.
    /// Touches only the emitters that are due ([`Deadlines`]).
    pub fn expire(&mut self, now_ns: i64) -> usize {
        let timeout = self.grouping.emitter_timeout_ns;
        let mut forgotten = 0;
        self.deadlines.expire(
            &mut self.emitters,
            now_ns,
            usize::MAX,
            |st| &mut st.queued_ns,
            |_, st| st.history.back().map(|h| h.t_ns.saturating_add(timeout)),
            |_, _| forgotten += 1,
        );
        forgotten
    }

    /// Adds a hit; when it completes a window, returns the window.
    pub fn push(&mut self, hit: &Hit) -> Result<Grouped<'_>, Rejection> {
        if let Some(limits) = self.limits {
            if self.emitters.len() >= limits.max_emitters
                && !self.emitters.contains_key(&hit.emitter)
            {
                self.evict_stalest();
            }
        }
        // A new emitter is queued at the expiry this hit gives it. Should the
        // hit be rejected, the emitter has no hit and goes when that comes
        // rather than at the next pass, the same in a replay.
        let due_ns = hit.t_ns.saturating_add(self.grouping.emitter_timeout_ns);
        let st = self
            .deadlines
            .entry(&mut self.emitters, &hit.emitter, due_ns, |queued_ns| {
                Box::new(EmitterState {
                    queued_ns,
                    ..EmitterState::default()
                })
            });
        let newest = st.history.back().map(|h| h.t_ns);
        if let Some(newest) = newest {
            let late = newest - hit.t_ns;
            if late > self.grouping.reorder_window_ns {
                return Err(Rejection::TooLate {
                    late_ms: late / 1_000_000,
                });
            }
        }
        // Position of the new hit in the sorted history, searching from the back
        // because nearly every hit is the newest.
        let pos = st
            .history
            .iter()
            .rposition(|h| h.t_ns <= hit.t_ns)
            .map_or(0, |i| i + 1);
        let dup = self.grouping.duplicate_window_ns;
        let same_sensor_near = st
            .history
            .iter()
            .rev()
            .take_while(|h| h.t_ns >= hit.t_ns - dup)
            .chain(
                st.history
                    .range(pos..)
                    .take_while(|h| h.t_ns <= hit.t_ns + dup),
            )
            .find(|h| h.sensor == hit.sensor && (h.t_ns - hit.t_ns).abs() <= dup);
        if let Some(h) = same_sensor_near {
            return Err(Rejection::Duplicate {
                apart_us: (h.t_ns - hit.t_ns).abs() / 1000,
            });
        }
        if let Some(limits) = self.limits {
            let budget = st.budget.get_or_insert_with(|| {
                TokenBucket::new(limits.max_hits_per_s, limits.burst_hits, hit.t_ns)
            });
            if !budget.try_take(hit.t_ns) {
                return Err(Rejection::EmitterFlood);
            }
        }
        let previous_same_sensor = st
            .history
            .range(..pos)
            .rev()
            .find(|h| h.sensor == hit.sensor)
            .map(|h| h.t_ns);
        st.history.insert(
            pos,
            StoredHit {
                sensor: hit.sensor,
                t_ns: hit.t_ns,
            },
        );
        let is_newest = pos + 1 == st.history.len();
        if self.radar.known_period_s.is_none() {
            if let Some(prev) = previous_same_sensor {
                st.period.observe(
                    (hit.t_ns - prev) as f64 / NS_PER_S,
                    self.radar.period_min_s,
                    self.radar.period_max_s,
                );
            }
        }
        let period_s = self.radar.known_period_s.or(st.period.estimate_s());
        let w = f64::from(self.grouping.window_rotations);
        // Keep enough history for a full window of the longest plausible period.
        let keep_s = (w + 0.5) * period_s.unwrap_or(self.radar.period_max_s);
        let newest_ns = st.history.back().map_or(hit.t_ns, |h| h.t_ns);
        let horizon = newest_ns - (keep_s * NS_PER_S) as i64;
        while st.history.front().is_some_and(|h| h.t_ns < horizon)
            || st.history.len() > MAX_HISTORY_HITS
        {
            st.history.pop_front();
        }
        if !is_newest {
            return Ok(Grouped::Pending(Pending::Late));
        }
        let Some(period_s) = period_s else {
            return Ok(Grouped::Pending(Pending::PeriodUnknown));
        };
        let period_ns = period_s * NS_PER_S;
        self.window.clear();
        let mut sweep_start = 0;
        // Newest first, so the first hit of a sensor in a slot is its newest.
        // Each slot goes on from where the newer one stopped: the history is
        // time-sorted, so the hits before that are the newer slot's.
        let mut older = st.history.iter().rev().peekable();
        for slot in 0..self.grouping.window_rotations {
            let slot_start = newest_ns - ((f64::from(slot) + 1.0 - SLOT_GUARD) * period_ns) as i64;
            let before = self.window.len();
            let mut seen = 0_u64;
            while let Some(h) = older.next_if(|h| h.t_ns > slot_start) {
                let in_slot = &self.window[before..];
                if first_sighting(&mut seen, h.sensor, || {
                    in_slot.iter().any(|w| w.sensor == h.sensor)
                }) {
                    self.window.push(*h);
                }
            }
            if slot == 0 {
                sweep_start = self.window.len();
                let got = sweep_start;
                if got < 3 {
                    return Ok(Grouped::Pending(Pending::TooFewSensors { got }));
                }
            }
        }
        // Collected newest first; the solver wants time order.
        self.window.reverse();
        let sweep_start = self.window.len() - sweep_start;
        Ok(Grouped::Window(WindowView {
            emitter: hit.emitter.clone(),
            hits: &self.window,
            sweep_start,
            period_s,
            period_known: self.radar.known_period_s.is_some(),
        }))
    }
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use super::*;

    fn grouper(window_rotations: u32) -> Grouper {
        Grouper::new(
            GroupingConfig {
                window_rotations,
                reorder_window_ns: 500_000_000,
                duplicate_window_ns: 5_000_000,
                emitter_timeout_ns: 60_000_000_000,
            },
            RadarConfig {
                timing_sigma_s: 1e-4,
                rotation: crate::config::Rotation::Clockwise,
                known_period_s: None,
                period_min_s: 1.0,
                period_max_s: 4.0,
            },
        )
    }

    fn hit(sensor: u16, t_ns: i64) -> Hit {
        Hit {
            sensor: SensorIndex(sensor),
            emitter: EmitterId::new("E1"),
            t_ns,
            seq: None,
            rssi_dbm: None,
        }
    }

    /// Four sensors hit in turn every 2.4 s rotation, 0.3 s apart.
    fn stream(rotations: i64) -> Vec<Hit> {
        let p = 2_400_000_000;
        (0..rotations)
            .flat_map(|r| (0..4).map(move |s| hit(s, r * p + i64::from(s) * 300_000_000)))
            .collect()
    }

    #[test]
    fn period_is_learned_from_successive_hits_of_one_sensor() {
        let mut g = grouper(2);
        for h in stream(3) {
            let _ = g.push(&h);
        }
        let p = g.period_s(&EmitterId::new("E1")).expect("period");
        assert!((p - 2.4).abs() < 1e-9, "{p}");
    }

    #[test]
    fn every_newest_hit_after_warm_up_completes_a_window_of_two_rotations() {
        let mut g = grouper(2);
        let mut windows = 0;
        let hits = stream(5);
        for (i, h) in hits.iter().enumerate() {
            if let Ok(Grouped::Window(w)) = g.push(h) {
                windows += 1;
                assert_eq!(w.hits.len() - w.sweep_start, 4, "sweep at hit {i}");
                assert!(w.hits.windows(2).all(|p| p[0].t_ns <= p[1].t_ns));
                assert_eq!(w.hits.last().map(|h| h.t_ns), Some(h.t_ns));
                if i >= 12 {
                    assert_eq!(w.hits.len(), 8, "window at hit {i}");
                }
            }
        }
        // The period is known after the second rotation's second sensor.
        assert!(windows >= 13, "{windows}");
    }

    #[test]
    fn a_sensor_seen_twice_in_a_rotation_enters_its_slot_once_with_its_newest_hit() {
        // Indices from 64 on are beyond the bit set and take the search instead.
        let sensors = [0_u16, 64, 1, 100];
        let p = 2_400_000_000;
        let at = |r: i64, k: usize| r * p + 300_000_000 * k as i64;
        let mut hits: Vec<Hit> = (0..4)
            .flat_map(|r| {
                sensors
                    .iter()
                    .enumerate()
                    .map(move |(k, &s)| hit(s, at(r, k)))
            })
            .collect();
        // In the last rotation sensors 1 and 100 see the beam again 0.1 s
        // later (spurious, but no duplicates: those are within 5 ms).
        let last = 12;
        hits.insert(last + 3, hit(1, at(3, 2) + 100_000_000));
        hits.push(hit(100, at(3, 3) + 100_000_000));
        let mut g = grouper(2);
        let mut newest_window = None;
        for h in &hits {
            if let Ok(Grouped::Window(w)) = g.push(h) {
                newest_window = Some(w.hits[w.sweep_start..].to_vec());
            }
        }
        let slot = newest_window.expect("a window");
        let mut ids: Vec<u16> = slot.iter().map(|h| h.sensor.0).collect();
        ids.sort_unstable();
        assert_eq!(ids, [0, 1, 64, 100], "{slot:?}");
        for (sensor, t_ns) in [(1, at(3, 2) + 100_000_000), (100, at(3, 3) + 100_000_000)] {
            let stored = StoredHit {
                sensor: SensorIndex(sensor),
                t_ns,
            };
            assert!(slot.contains(&stored), "{sensor}: {slot:?}");
        }
    }

    #[test]
    fn a_late_hit_is_stored_but_completes_no_window() {
        let mut g = grouper(2);
        let hits = stream(4);
        // Hit 10 arrives after hit 11, 0.3 s late: within the reorder window.
        for h in &hits[..10] {
            let _ = g.push(h);
        }
        assert!(matches!(g.push(&hits[11]), Ok(Grouped::Window(_))));
        assert!(matches!(
            g.push(&hits[10]),
            Ok(Grouped::Pending(Pending::Late))
        ));
        // The late hit is in the next window.
        match g.push(&hits[12]) {
            Ok(Grouped::Window(w)) => assert!(w.hits.iter().any(|h| h.t_ns == hits[10].t_ns)),
            other => panic!("expected a window, got {other:?}"),
        }
    }

    #[test]
    fn a_hit_behind_the_reorder_window_is_rejected() {
        let mut g = grouper(2);
        for h in stream(2) {
            let _ = g.push(&h);
        }
        let err = g.push(&hit(0, 1_000_000_000)).err();
        assert!(matches!(err, Some(Rejection::TooLate { .. })), "{err:?}");
    }

    #[test]
    fn a_repeated_hit_is_rejected_as_duplicate() {
        let mut g = grouper(2);
        let _ = g.push(&hit(0, 1_000_000_000));
        let err = g.push(&hit(0, 1_000_000_100)).err();
        assert_eq!(err, Some(Rejection::Duplicate { apart_us: 0 }));
    }

    #[test]
    fn one_spurious_interval_does_not_set_the_period() {
        let mut est = PeriodEstimator::default();
        est.observe(1.7, 1.0, 4.0);
        assert_eq!(est.estimate_s(), None);
        est.observe(2.4, 1.0, 4.0);
        assert_eq!(est.estimate_s(), None);
        est.observe(2.401, 1.0, 4.0);
        let p = est.estimate_s().expect("two agreeing intervals");
        assert!((p - 2.4005).abs() < 1e-3, "{p}");
    }

    #[test]
    fn the_bootstrap_keeps_its_agreeing_samples_oldest_first_after_the_ring_wrapped() {
        let mut est = PeriodEstimator::default();
        // Intervals 4 % apart agree with none before them: they fill the ring
        // and wrap it, so the newest sit at its start.
        let disagreeing: Vec<f64> = (0..PERIOD_SAMPLES + 3)
            .map(|i| 1.1 * 1.04_f64.powi(i32::try_from(i).expect("small")))
            .collect();
        for &s in &disagreeing {
            est.observe(s, 1.0, 4.0);
        }
        assert_eq!(est.estimate_s(), None);
        // One that agrees with a sample from the middle of the ring, which is
        // older than the one it lands beside.
        let old = disagreeing[8];
        est.observe(old * 1.001, 1.0, 4.0);
        assert!(est.estimate_s().is_some());
        let kept: Vec<f64> = est.oldest_first().collect();
        assert_eq!(kept, vec![old, old * 1.001]);
        // So the ring evicts the older first once it is full again.
        for _ in 0..PERIOD_SAMPLES - 1 {
            est.observe(old * 1.002, 1.0, 4.0);
        }
        let kept: Vec<f64> = est.oldest_first().collect();
        assert_eq!(kept.len(), PERIOD_SAMPLES);
        assert_eq!(kept[0], old * 1.001, "{kept:?}");
    }

    #[test]
    fn the_period_is_the_median_of_the_last_samples_as_they_come_and_go() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut est = PeriodEstimator::default();
        let mut kept: Vec<f64> = Vec::new();
        for i in 0..500 {
            // Whole multiples of the period (missed hits), repeated values and
            // now and then a sample that disagrees.
            let base = if i % 37 == 0 { 2.9 } else { 2.0 };
            let sample = base + f64::from(rng.random_range(0_u8..8)) * 1e-4;
            let rotations = f64::from(rng.random_range(1_u8..=3));
            let before = est.estimate_s();
            est.observe(sample * rotations, 1.0, 4.0);
            let Some(p) = before else {
                kept = est.oldest_first().collect();
                continue;
            };
            let k = (sample * rotations / p).round();
            if (sample * rotations / k - p).abs() <= PERIOD_TOLERANCE * p {
                kept.push(sample * rotations / k);
                if kept.len() > PERIOD_SAMPLES {
                    kept.remove(0);
                }
            }
            let mut sorted = kept.clone();
            sorted.sort_unstable_by(f64::total_cmp);
            assert_eq!(
                est.estimate_s(),
                Some(sorted[sorted.len() / 2]),
                "sample {i}"
            );
        }
    }

    #[test]
    fn silent_emitters_expire() {
        let mut g = grouper(2);
        let _ = g.push(&hit(0, 0));
        assert_eq!(g.expire(59_000_000_000), 0);
        assert_eq!(g.expire(61_000_000_000), 1);
        assert_eq!(g.emitters(), 0);
    }

    #[test]
    fn each_pass_forgets_exactly_the_emitters_silent_for_the_timeout() {
        let mut g = grouper(2);
        let timeout_ns = 60_000_000_000;
        let s = 1_000_000_000;
        // Emitter k sends one hit a second until second 10 k, then stops; a
        // pass a second sees it through.
        let mut newest: HashMap<EmitterId, i64> = HashMap::new();
        for second in 0..200_i64 {
            for k in 0..8_i64 {
                if second <= 10 * k {
                    let emitter = EmitterId::new(&format!("E{k}"));
                    let t_ns = second * s + k;
                    let mut h = hit(u16::try_from(second % 4).unwrap_or(0), t_ns);
                    h.emitter = emitter.clone();
                    let _ = g.push(&h);
                    newest.insert(emitter, t_ns);
                }
            }
            let now_ns = second * s + s / 2;
            let before = newest.len();
            newest.retain(|_, t| now_ns - *t <= timeout_ns);
            assert_eq!(g.expire(now_ns), before - newest.len(), "at {second} s");
            assert_eq!(g.emitters(), newest.len(), "at {second} s");
        }
        assert_eq!(g.emitters(), 0);
    }

    #[test]
    fn a_flood_of_new_emitters_beyond_the_cap_leaves_the_expiry_queue_bounded() {
        let mut g = grouper(2).with_limits(EmitterLimits {
            max_emitters: 100,
            max_hits_per_s: 10.0,
            burst_hits: 10.0,
        });
        for i in 0..50_000_i64 {
            let mut h = hit(0, i * 1_000);
            h.emitter = EmitterId::new(&format!("F{i}"));
            let _ = g.push(&h);
        }
        assert!(g.emitters() <= 100);
        assert!(
            g.deadlines.len() <= 2 * 100 + 1024 + 1,
            "{}",
            g.deadlines.len()
        );
    }

    #[test]
    fn an_emitter_whose_first_hit_is_rejected_goes_a_timeout_later() {
        let mut g = grouper(2).with_limits(EmitterLimits {
            max_emitters: 10,
            max_hits_per_s: 1.0,
            burst_hits: 0.0,
        });
        let rejected = g.push(&hit(0, 0));
        assert!(rejected.is_err(), "{rejected:?}");
        assert_eq!(g.emitters(), 1);
        assert_eq!(g.expire(59_000_000_000), 0);
        assert_eq!(g.expire(61_000_000_000), 1);
        assert_eq!(g.emitters(), 0);
    }
}
