//! Per-sensor health (pure, clock-free): hits counted, when the last one
//! arrived, a smoothed hit rate, and online/offline after a silence.
//!
//! Time is process time in ns (`now_ns`, the caller's monotonic clock): a sensor is
//! online when the daemon has *received* from it recently, whatever its own clock
//! says. The sensor's own newest hit time is kept beside it so that a sensor whose
//! clock runs off can be seen.

use crate::model::SensorIndex;

/// Time constant of the exponentially weighted hit rate, ns.
pub const RATE_TIME_CONSTANT_NS: i64 = 10_000_000_000;

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct SensorState {
    hits_total: u64,
    last_received_ns: Option<i64>,
    last_hit_t_ns: Option<i64>,
    /// Rate estimate at `rate_at_ns`, hits per second.
    rate_hz: f64,
    rate_at_ns: i64,
}

/// What a sensor looks like at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorView {
    pub sensor: SensorIndex,
    pub hits_total: u64,
    /// Process time since the last hit, ns; `None` before the first.
    pub last_received_age_ns: Option<i64>,
    /// The sensor's own timestamp of its newest hit, ns since the epoch.
    pub last_hit_t_ns: Option<i64>,
    /// Exponentially weighted hit rate, hits per second.
    pub rate_hz: f64,
    pub online: bool,
    /// What the integrity monitor makes of the sensor's hits (set by the engine,
    /// which owns the monitor; healthy here).
    pub health: crate::integrity::SensorHealth,
}

/// The status of every sensor of a network.
#[derive(Debug, Clone)]
pub struct SensorStatus {
    offline_after_ns: i64,
    sensors: Vec<SensorState>,
}

impl SensorStatus {
    /// Status for `n_sensors` sensors, each offline after `offline_after_ns` of
    /// silence.
    #[must_use]
    pub fn new(n_sensors: usize, offline_after_ns: i64) -> Self {
        Self {
            offline_after_ns,
            sensors: vec![SensorState::default(); n_sensors],
        }
    }

    /// Records one hit of `sensor`, received at `now_ns`, stamped `hit_t_ns`.
    pub fn record(&mut self, sensor: SensorIndex, now_ns: i64, hit_t_ns: i64) {
        let Some(s) = self.sensors.get_mut(sensor.get()) else {
            return;
        };
        s.hits_total += 1;
        s.last_received_ns = Some(now_ns);
        s.last_hit_t_ns = Some(s.last_hit_t_ns.map_or(hit_t_ns, |t| t.max(hit_t_ns)));
        let tau_s = RATE_TIME_CONSTANT_NS as f64 / 1e9;
        s.rate_hz = decayed(s.rate_hz, s.rate_at_ns, now_ns) + 1.0 / tau_s;
        s.rate_at_ns = now_ns.max(s.rate_at_ns);
    }

    /// Every sensor's view at `now_ns`, in network order.
    pub fn views(&self, now_ns: i64) -> impl Iterator<Item = SensorView> + '_ {
        self.sensors.iter().enumerate().map(move |(i, s)| {
            let age = s.last_received_ns.map(|t| now_ns.saturating_sub(t).max(0));
            SensorView {
                sensor: SensorIndex(u16::try_from(i).unwrap_or(u16::MAX)),
                hits_total: s.hits_total,
                last_received_age_ns: age,
                last_hit_t_ns: s.last_hit_t_ns,
                rate_hz: decayed(s.rate_hz, s.rate_at_ns, now_ns),
                online: age.is_some_and(|a| a <= self.offline_after_ns),
                health: crate::integrity::SensorHealth::default(),
            }
        })
    }

    /// Sensors online at `now_ns`.
    #[must_use]
    pub fn online(&self, now_ns: i64) -> usize {
        self.views(now_ns).filter(|v| v.online).count()
    }
}

fn decayed(rate_hz: f64, at_ns: i64, now_ns: i64) -> f64 {
    let dt = now_ns.saturating_sub(at_ns).max(0) as f64;
    rate_hz * (-dt / RATE_TIME_CONSTANT_NS as f64).exp()
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: i64 = 1_000_000_000;

    #[test]
    fn a_steady_sensor_reports_its_rate_and_is_online() {
        let mut status = SensorStatus::new(2, 30 * S);
        let r1 = SensorIndex(1);
        // 2.5 hits per second for two minutes.
        for k in 0..300 {
            status.record(r1, k * 400_000_000, 1_000 + k);
        }
        let now = 299 * 400_000_000;
        let view = status.views(now).nth(1).expect("sensor 1");
        assert_eq!(view.hits_total, 300);
        assert!((view.rate_hz - 2.5).abs() < 0.15, "rate {}", view.rate_hz);
        assert!(view.online);
        assert_eq!(view.last_hit_t_ns, Some(1_299));
        assert_eq!(status.online(now), 1);
    }

    #[test]
    fn a_silent_sensor_goes_offline_and_its_rate_decays() {
        let mut status = SensorStatus::new(1, 30 * S);
        for k in 0..100 {
            status.record(SensorIndex(0), k * S / 2, 0);
        }
        let last = 99 * S / 2;
        assert_eq!(status.online(last + 30 * S), 1);
        let later = status.views(last + 31 * S).next().expect("sensor 0");
        assert!(!later.online);
        assert!(later.rate_hz < 0.2, "rate {}", later.rate_hz);
    }

    #[test]
    fn a_sensor_never_heard_is_offline() {
        let status = SensorStatus::new(3, S);
        assert_eq!(status.online(0), 0);
        assert!(status.views(0).all(|v| v.last_received_age_ns.is_none()));
    }
}
