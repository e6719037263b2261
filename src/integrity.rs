//! Per-sensor integrity monitoring across fixes and vessels (pure, clock-free):
//! a sensor whose hits the solver's chi-square test keeps excluding is biased
//! (a clock offset, a spoofed feed) and is left out of every window until it looks
//! healthy again.
//!
//! The evidence is the solver's own verdict on each hit, taken once, in the window
//! the hit completed: *bad* when that window's chi-square test excluded it, *good*
//! when the fix used it. (Judging every window a hit sits in would count one stray
//! hit a dozen times, since consecutive windows share most hits.) A sensor's score
//! is an exponentially weighted share of bad hits ([`EWMA_ALPHA`]), pooled over
//! every vessel; it is excluded when the score reaches [`EXCLUDE_AT`] and
//! re-admitted, with hysteresis, when it falls to [`READMIT_AT`]. While a sensor is
//! excluded its hits are left out of the published fixes, and each window one of
//! its hits completes is solved a second time with them, for evidence only, so
//! that a sensor that became healthy is seen to be.
//!
//! From a clean score, about seven bad hits in a row exclude a sensor: with three
//! vessels in view that is two or three rotations for a sensor the solver excludes
//! in most windows, while stray hits (one bad sample each) never add up to it.
//!
//! Time is data time (the fixes' `t_ns`), only reported, never decided on: the
//! same hits in the same order give the same decisions, which replay relies on.

use crate::model::SensorIndex;

/// Weight of the newest judged hit in a sensor's score.
pub const EWMA_ALPHA: f64 = 0.1;
/// Score (share of bad windows) at which a sensor is excluded.
pub const EXCLUDE_AT: f64 = 0.5;
/// Score at which an excluded sensor is re-admitted.
pub const READMIT_AT: f64 = 0.1;
/// Hits of a sensor that must have been judged before it can be excluded.
pub const MIN_WINDOWS: u64 = 10;

/// Fixed label of the only exclusion reason so far (bounded cardinality).
pub const REASON_BIASED: &str = "residuals_inconsistent";

/// Whether a sensor's hits are used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HealthState {
    #[default]
    Healthy,
    Excluded,
}

impl HealthState {
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Healthy => "healthy",
            Self::Excluded => "excluded",
        }
    }
}

/// A sensor's integrity, as reported.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorHealth {
    pub state: HealthState,
    /// Exponentially weighted share of the windows whose integrity test excluded
    /// this sensor's hits, 0..1.
    pub score: f64,
    /// Hits of this sensor judged (in published windows and in probes).
    pub windows: u64,
    /// Times the sensor has been excluded.
    pub exclusions: u64,
    /// Data time (ns since the epoch) of the last change of state.
    pub changed_at_ns: Option<i64>,
}

impl SensorHealth {
    /// Why the sensor is excluded, a fixed label; `None` when healthy.
    #[must_use]
    pub fn reason(&self) -> Option<&'static str> {
        (self.state == HealthState::Excluded).then_some(REASON_BIASED)
    }

    /// The less healthy of two views of one sensor (engine shards each judge the
    /// sensor on their own vessels).
    #[must_use]
    pub fn worse(self, other: Self) -> Self {
        let (a, b) = if other.state == HealthState::Excluded && self.state != other.state {
            (other, self)
        } else {
            (self, other)
        };
        Self {
            state: a.state,
            score: a.score.max(b.score),
            windows: a.windows + b.windows,
            exclusions: a.exclusions + b.exclusions,
            changed_at_ns: a.changed_at_ns.max(b.changed_at_ns),
        }
    }
}

/// A change of a sensor's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transition {
    Excluded,
    Readmitted,
}

#[derive(Debug, Clone, Copy, Default)]
struct Entry {
    health: SensorHealth,
}

/// The integrity state of every sensor of a network.
#[derive(Debug, Clone)]
pub struct IntegrityMonitor {
    sensors: Vec<Entry>,
    excluded: usize,
    /// At most this many sensors are excluded at once, so the rest still fix.
    max_excluded: usize,
}

impl IntegrityMonitor {
    /// A monitor for `n_sensors` sensors. At most a third of them, and never so
    /// many that fewer than three remain, are excluded at once.
    #[must_use]
    pub fn new(n_sensors: usize) -> Self {
        Self {
            sensors: vec![Entry::default(); n_sensors],
            excluded: 0,
            max_excluded: (n_sensors / 3).min(n_sensors.saturating_sub(3)),
        }
    }

    /// Whether any sensor is excluded (the common answer, `false`, is one compare).
    #[must_use]
    pub fn any_excluded(&self) -> bool {
        self.excluded > 0
    }

    #[must_use]
    pub fn is_excluded(&self, sensor: SensorIndex) -> bool {
        self.sensors
            .get(sensor.get())
            .is_some_and(|e| e.health.state == HealthState::Excluded)
    }

    /// A sensor's health (healthy for an unknown index).
    #[must_use]
    pub fn health(&self, sensor: SensorIndex) -> SensorHealth {
        self.sensors
            .get(sensor.get())
            .map_or_else(SensorHealth::default, |e| e.health)
    }

    /// Every sensor's health, in network order.
    pub fn healths(&self) -> impl Iterator<Item = SensorHealth> + '_ {
        self.sensors.iter().map(|e| e.health)
    }

    /// The verdict on one hit of `sensor` (`bad`: the integrity test excluded it),
    /// at data time `t_ns`; returns the change of state it caused.
    pub fn observe(&mut self, sensor: SensorIndex, bad: bool, t_ns: i64) -> Option<Transition> {
        let room = self.excluded < self.max_excluded;
        let e = self.sensors.get_mut(sensor.get())?;
        let h = &mut e.health;
        h.windows += 1;
        h.score += EWMA_ALPHA * (f64::from(u8::from(bad)) - h.score);
        match h.state {
            HealthState::Healthy if room && h.windows >= MIN_WINDOWS && h.score >= EXCLUDE_AT => {
                h.state = HealthState::Excluded;
                h.exclusions += 1;
                h.changed_at_ns = Some(t_ns);
                self.excluded += 1;
                Some(Transition::Excluded)
            }
            HealthState::Excluded if h.score <= READMIT_AT => {
                h.state = HealthState::Healthy;
                h.changed_at_ns = Some(t_ns);
                self.excluded -= 1;
                Some(Transition::Readmitted)
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sensor_excluded_in_most_windows_is_excluded_then_readmitted_with_hysteresis() {
        let mut m = IntegrityMonitor::new(6);
        let s = SensorIndex(2);
        let mut excluded_after = None;
        for k in 1..=40 {
            // Four bad windows in five.
            if m.observe(s, k % 5 != 0, k) == Some(Transition::Excluded) {
                excluded_after = Some(k);
            }
        }
        let k = excluded_after.expect("excluded");
        assert!((MIN_WINDOWS as i64..=15).contains(&k), "after {k} hits");
        assert!(m.is_excluded(s) && m.any_excluded());
        // A few good windows are not enough: the score must fall to READMIT_AT.
        for k in 0..5 {
            assert_eq!(m.observe(s, false, 100 + k), None);
        }
        assert!(m.is_excluded(s));
        let mut readmitted = false;
        for k in 0..100 {
            readmitted |= m.observe(s, false, 200 + k) == Some(Transition::Readmitted);
        }
        assert!(readmitted && !m.is_excluded(s));
        assert_eq!(m.health(s).exclusions, 1);
    }

    #[test]
    fn occasional_bad_windows_never_exclude_a_sensor() {
        let mut m = IntegrityMonitor::new(6);
        for k in 0..10_000 {
            // One bad hit in five, in runs of two.
            assert_eq!(m.observe(SensorIndex(0), k % 10 < 2, k), None, "{k}");
        }
    }

    #[test]
    fn no_more_than_a_third_of_the_sensors_are_excluded_at_once() {
        let mut m = IntegrityMonitor::new(6);
        for k in 0..100 {
            for s in 0..6 {
                m.observe(SensorIndex(s), true, k);
            }
        }
        assert_eq!(m.healths().filter(|h| h.reason().is_some()).count(), 2);
    }
}
