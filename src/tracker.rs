//! Per-vessel motion filter (pure, synchronous, clock-free): a constant-velocity
//! Kalman filter over fixes, giving a smoothed position and velocity with their
//! covariance, speed and course over ground, staleness and expiry.
//!
//! Frame: the network's local plane, metres (x east, y north), the frame of
//! [`crate::solver::Solution::position_m`]. Two clocks, kept apart on purpose:
//! *data time* (`t_ns`, the fixes' own instants) drives the motion model, and
//! *process time* (`now_ns`, whatever monotonic clock the caller passes) drives
//! staleness and expiry, so a replayed or time-shifted stream filters correctly
//! while a silent vessel still goes stale on the wall clock.
//!
//! Model: state `[x, y, vx, vy]`, white-noise acceleration of spectral density
//! `accel_sigma_mps2^2` (Bar-Shalom, Li & Kirubarajan, *Estimation with
//! Applications to Tracking and Navigation*, 2001, section 6.3.2). The measurement
//! is the fix's position with its covariance, plus its fitted velocity with that
//! covariance when the solver reports one. Each update is gated by the squared
//! Mahalanobis distance of the innovation; a run of gated-out fixes restarts the
//! track from the newest (the vessel did something the model did not expect).

use std::collections::VecDeque;
use std::sync::Arc;

use nalgebra::{Matrix2, Matrix4, SMatrix, SVector, Vector2, Vector4};

use crate::config::TrackingConfig;
use crate::deadline::Deadlines;
use crate::model::{EmitterId, FastMap, NS_PER_S};
use crate::pipeline::Fix;
use crate::solver::geometry::{bearing, drms, ellipse95, Ellipse};

/// One fix as the filter sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Data time of the fix, ns since the Unix epoch.
    pub t_ns: i64,
    /// Local plane metres.
    pub position_m: Vector2<f64>,
    /// Position covariance, m^2.
    pub covariance_m2: Matrix2<f64>,
    /// Fitted velocity (m/s, east/north) and its covariance, (m/s)^2.
    pub velocity: Option<(Vector2<f64>, Matrix2<f64>)>,
}

impl Measurement {
    #[must_use]
    pub fn from_fix(fix: &Fix) -> Self {
        Self {
            t_ns: fix.t_ns,
            position_m: fix.solution.position_m,
            covariance_m2: fix.solution.covariance_m2,
            velocity: fix.solution.velocity,
        }
    }
}

/// The filter's estimate at one data instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub t_ns: i64,
    /// `[x_m, y_m, vx_mps, vy_mps]`.
    pub state: Vector4<f64>,
    pub covariance: Matrix4<f64>,
}

impl Estimate {
    #[must_use]
    pub fn position_m(&self) -> Vector2<f64> {
        Vector2::new(self.state[0], self.state[1])
    }

    #[must_use]
    pub fn velocity_mps(&self) -> Vector2<f64> {
        Vector2::new(self.state[2], self.state[3])
    }

    /// Position covariance, m^2.
    #[must_use]
    pub fn position_cov_m2(&self) -> Matrix2<f64> {
        self.covariance.fixed_view::<2, 2>(0, 0).into_owned()
    }

    /// Velocity covariance, (m/s)^2.
    #[must_use]
    pub fn velocity_cov_m2ps2(&self) -> Matrix2<f64> {
        self.covariance.fixed_view::<2, 2>(2, 2).into_owned()
    }

    #[must_use]
    pub fn drms_m(&self) -> f64 {
        drms(&self.position_cov_m2())
    }

    #[must_use]
    pub fn ellipse95(&self) -> Ellipse {
        ellipse95(&self.position_cov_m2())
    }

    /// Speed over ground, m/s.
    #[must_use]
    pub fn sog_mps(&self) -> f64 {
        self.velocity_mps().norm()
    }

    /// Course over ground, degrees clockwise from grid north in [0, 360).
    #[must_use]
    pub fn cog_deg(&self) -> f64 {
        bearing(Vector2::zeros(), self.velocity_mps())
            .to_degrees()
            .rem_euclid(360.0)
    }

    /// 1-sigma of the speed over ground, m/s (linearised along the velocity).
    #[must_use]
    pub fn sog_sigma_mps(&self) -> f64 {
        let v = self.velocity_mps();
        let cov = self.velocity_cov_m2ps2();
        let speed = v.norm();
        if speed < 1e-9 {
            return (0.5 * cov.trace()).max(0.0).sqrt();
        }
        let u = v / speed;
        (u.transpose() * cov * u)[(0, 0)].max(0.0).sqrt()
    }

    /// 1-sigma of the course over ground, degrees, or `None` when the speed is
    /// not significantly above zero (the course is then undefined, not uncertain).
    #[must_use]
    pub fn cog_sigma_deg(&self) -> Option<f64> {
        let v = self.velocity_mps();
        let speed = v.norm();
        if speed < 2.0 * self.sog_sigma_mps() || speed < 1e-9 {
            return None;
        }
        let across = Vector2::new(-v.y, v.x) / speed;
        let sigma_across = (across.transpose() * self.velocity_cov_m2ps2() * across)[(0, 0)]
            .max(0.0)
            .sqrt();
        Some((sigma_across / speed).to_degrees())
    }
}

/// What a fix did to its vessel's track.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpdateKind {
    /// The first fix of a vessel (or the first after expiry).
    Started,
    Updated,
    /// The fix failed the gate and was not used.
    Gated,
    /// Too many fixes in a row failed the gate; the track restarted from this one.
    Restarted,
    /// The fix is older than the track's estimate; it was not used.
    OutOfOrder,
}

impl UpdateKind {
    /// A short, fixed label for counting.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Started => "started",
            Self::Updated => "updated",
            Self::Gated => "gated",
            Self::Restarted => "restarted",
            Self::OutOfOrder => "out_of_order",
        }
    }

    /// Whether the track's estimate changed.
    #[must_use]
    pub fn changed(self) -> bool {
        matches!(self, Self::Started | Self::Updated | Self::Restarted)
    }
}

/// One point of a vessel's recent history.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HistoryPoint {
    pub t_ns: i64,
    pub position_m: Vector2<f64>,
    pub drms_m: f64,
    pub sog_mps: f64,
    pub cog_deg: f64,
}

/// Points per sealed chunk of a [`History`].
const HISTORY_CHUNK: usize = 32;

/// A vessel's recent history, at most `capacity` points, oldest first.
///
/// Stored in sealed, shared chunks plus one open chunk, so that a copy (taken for
/// every snapshot of a changed vessel) costs a few reference counts and at most
/// one chunk of points, not the whole history.
#[derive(Debug, Clone, Default)]
pub struct History {
    sealed: VecDeque<Arc<[HistoryPoint]>>,
    /// Points of the oldest sealed chunk already dropped.
    skip: usize,
    open: Vec<HistoryPoint>,
    capacity: usize,
}

impl History {
    #[must_use]
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity,
            ..Self::default()
        }
    }

    #[must_use]
    pub fn len(&self) -> usize {
        self.sealed.iter().map(|c| c.len()).sum::<usize>() - self.skip + self.open.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn push(&mut self, point: HistoryPoint) {
        if self.capacity == 0 {
            return;
        }
        self.open.push(point);
        if self.open.len() == HISTORY_CHUNK {
            let chunk: Arc<[HistoryPoint]> = std::mem::take(&mut self.open).into();
            self.sealed.push_back(chunk);
        }
        while self.len() > self.capacity {
            match self.sealed.front() {
                Some(first) => {
                    self.skip += 1;
                    if self.skip == first.len() {
                        self.sealed.pop_front();
                        self.skip = 0;
                    }
                }
                None => {
                    self.open.remove(0);
                }
            }
        }
    }

    /// The points, oldest first.
    pub fn iter(&self) -> impl DoubleEndedIterator<Item = &HistoryPoint> + '_ {
        let mut skip = self.skip;
        self.sealed
            .iter()
            .flat_map(move |c| {
                let s = std::mem::take(&mut skip);
                c[s..].iter()
            })
            .chain(self.open.iter())
    }

    #[must_use]
    pub fn last(&self) -> Option<&HistoryPoint> {
        self.open.last().or_else(|| self.sealed.back()?.last())
    }
}

/// One vessel's track.
#[derive(Debug, Clone)]
pub struct VesselTrack {
    pub estimate: Estimate,
    /// Process time of the last fix that changed the estimate.
    pub updated_at_ns: i64,
    /// Fixes used since the track (re)started.
    pub updates: u64,
    /// Consecutive gated-out fixes.
    pub gate_failures: u32,
    pub history: History,
}

impl VesselTrack {
    /// Process time since the last update, ns.
    #[must_use]
    pub fn age_ns(&self, now_ns: i64) -> i64 {
        now_ns.saturating_sub(self.updated_at_ns).max(0)
    }
}

/// A track and the instant it is queued at in `Tracker::deadlines`.
#[derive(Debug)]
struct Slot {
    track: VesselTrack,
    queued_ns: i64,
}

/// Every vessel's track.
#[derive(Debug)]
pub struct Tracker {
    config: TrackingConfig,
    /// Boxed, as the grouper's states are (`sweep::Grouper`).
    tracks: FastMap<EmitterId, Box<Slot>>,
    /// Expiry instants. `updated_at_ns` (process time) moves later but for the
    /// receive instants of hits from two ingest tasks out of order: such a
    /// track goes at most that much late.
    deadlines: Deadlines<EmitterId>,
}

impl Tracker {
    #[must_use]
    pub fn new(config: TrackingConfig) -> Self {
        Self {
            config,
            tracks: FastMap::default(),
            deadlines: Deadlines::default(),
        }
    }

    #[must_use]
    pub fn config(&self) -> &TrackingConfig {
        &self.config
    }

    #[must_use]
    pub fn len(&self) -> usize {
        self.tracks.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.tracks.is_empty()
    }

    #[must_use]
    pub fn get(&self, emitter: &EmitterId) -> Option<&VesselTrack> {
        self.tracks.get(emitter).map(|s| &s.track)
    }

    pub fn iter(&self) -> impl Iterator<Item = (&EmitterId, &VesselTrack)> {
        self.tracks.iter().map(|(e, s)| (e, &s.track))
    }

    /// Whether a track has gone without an update for longer than `stale_after`.
    #[must_use]
    pub fn is_stale(&self, track: &VesselTrack, now_ns: i64) -> bool {
        track.age_ns(now_ns) > self.config.stale_after_ns
    }

    /// Feeds one fix of `emitter`, received at process time `now_ns`.
    pub fn update(&mut self, emitter: &EmitterId, m: &Measurement, now_ns: i64) -> UpdateKind {
        let config = &self.config;
        let mut started = false;
        let due_ns = now_ns.saturating_add(config.expire_after_ns);
        let slot = self
            .deadlines
            .entry(&mut self.tracks, emitter, due_ns, |queued_ns| {
                started = true;
                Box::new(Slot {
                    track: start(config, m, now_ns),
                    queued_ns,
                })
            });
        if started {
            return UpdateKind::Started;
        }
        let track = &mut slot.track;
        let dt_s = (m.t_ns - track.estimate.t_ns) as f64 / NS_PER_S;
        if dt_s < 0.0 {
            return UpdateKind::OutOfOrder;
        }
        if m.t_ns - track.estimate.t_ns > config.expire_after_ns {
            // So long without a fix that the old state says nothing.
            *track = start(config, m, now_ns);
            return UpdateKind::Restarted;
        }
        let predicted = predict(&track.estimate, m.t_ns, config.accel_sigma_mps2);
        let corrected = match m.velocity {
            Some((v, v_cov)) => {
                let z = SVector::<f64, 4>::new(m.position_m.x, m.position_m.y, v.x, v.y);
                let mut r = SMatrix::<f64, 4, 4>::zeros();
                r.fixed_view_mut::<2, 2>(0, 0).copy_from(&m.covariance_m2);
                r.fixed_view_mut::<2, 2>(2, 2).copy_from(&v_cov);
                correct::<4>(&predicted, &z, &r, config.gate_chi2_with_velocity)
            }
            None => {
                let z = SVector::<f64, 2>::new(m.position_m.x, m.position_m.y);
                correct::<2>(&predicted, &z, &m.covariance_m2, config.gate_chi2_position)
            }
        };
        match corrected {
            Some(estimate) => {
                track.estimate = estimate;
                track.updated_at_ns = now_ns;
                track.updates += 1;
                track.gate_failures = 0;
                push_history(track);
                UpdateKind::Updated
            }
            None => {
                track.gate_failures += 1;
                if track.gate_failures >= config.reset_after_gate_failures {
                    let history = std::mem::take(&mut track.history);
                    *track = start(config, m, now_ns);
                    track.history = history;
                    push_history(track);
                    UpdateKind::Restarted
                } else {
                    UpdateKind::Gated
                }
            }
        }
    }

    /// Removes tracks without an update for longer than `expire_after`; returns
    /// their emitters (for tombstones).
    pub fn expire(&mut self, now_ns: i64) -> Vec<EmitterId> {
        self.expire_some(now_ns, usize::MAX)
    }

    /// [`Tracker::expire`], removing at most `max_removed` tracks; then
    /// [`Tracker::expiry_due`] says whether more may be due.
    pub fn expire_some(&mut self, now_ns: i64, max_removed: usize) -> Vec<EmitterId> {
        let limit = self.config.expire_after_ns;
        let mut gone = Vec::new();
        self.deadlines.expire(
            &mut self.tracks,
            now_ns,
            max_removed,
            |s| &mut s.queued_ns,
            |_, s| Some(s.track.updated_at_ns.saturating_add(limit)),
            |emitter, _| gone.push(emitter),
        );
        gone
    }

    /// Whether a track may be due to expire at `now_ns`.
    #[must_use]
    pub fn expiry_due(&self, now_ns: i64) -> bool {
        self.deadlines.any_due(now_ns)
    }
}

fn start(config: &TrackingConfig, m: &Measurement, now_ns: i64) -> VesselTrack {
    let mut covariance = Matrix4::zeros();
    covariance
        .fixed_view_mut::<2, 2>(0, 0)
        .copy_from(&m.covariance_m2);
    let (velocity, v_cov) = m.velocity.unwrap_or_else(|| {
        let s2 = config.initial_speed_sigma_mps.powi(2);
        (Vector2::zeros(), Matrix2::identity() * s2)
    });
    covariance.fixed_view_mut::<2, 2>(2, 2).copy_from(&v_cov);
    let mut track = VesselTrack {
        estimate: Estimate {
            t_ns: m.t_ns,
            state: Vector4::new(m.position_m.x, m.position_m.y, velocity.x, velocity.y),
            covariance,
        },
        updated_at_ns: now_ns,
        updates: 1,
        gate_failures: 0,
        history: History::new(config.history_points),
    };
    push_history(&mut track);
    track
}

fn push_history(track: &mut VesselTrack) {
    let e = &track.estimate;
    track.history.push(HistoryPoint {
        t_ns: e.t_ns,
        position_m: e.position_m(),
        drms_m: e.drms_m(),
        sog_mps: e.sog_mps(),
        cog_deg: e.cog_deg(),
    });
}

/// The estimate moved forward to data time `t_ns` under the constant-velocity
/// model (the estimate itself when `t_ns` is not later).
#[must_use]
pub fn predict(e: &Estimate, t_ns: i64, accel_sigma_mps2: f64) -> Estimate {
    let dt = ((t_ns - e.t_ns) as f64 / NS_PER_S).max(0.0);
    let mut f = Matrix4::identity();
    f[(0, 2)] = dt;
    f[(1, 3)] = dt;
    let q = accel_sigma_mps2.powi(2);
    let (a, b, c) = (q * dt.powi(3) / 3.0, q * dt.powi(2) / 2.0, q * dt);
    let process = Matrix4::new(
        a, 0.0, b, 0.0, //
        0.0, a, 0.0, b, //
        b, 0.0, c, 0.0, //
        0.0, b, 0.0, c,
    );
    Estimate {
        t_ns: t_ns.max(e.t_ns),
        state: f * e.state,
        covariance: f * e.covariance * f.transpose() + process,
    }
}

/// The Kalman correction of `predicted` by a measurement of the first `D`
/// state components, or `None` when the innovation's squared Mahalanobis
/// distance exceeds `gate_chi2` (or its covariance is singular).
fn correct<const D: usize>(
    predicted: &Estimate,
    z: &SVector<f64, D>,
    r: &SMatrix<f64, D, D>,
    gate_chi2: f64,
) -> Option<Estimate> {
    let mut h = SMatrix::<f64, D, 4>::zeros();
    for i in 0..D {
        h[(i, i)] = 1.0;
    }
    let p = &predicted.covariance;
    let innovation = z - h * predicted.state;
    let s = h * p * h.transpose() + r;
    let s_inv = s.try_inverse()?;
    let d2 = (innovation.transpose() * s_inv * innovation)[(0, 0)];
    if !d2.is_finite() || d2 > gate_chi2 {
        return None;
    }
    let k = p * h.transpose() * s_inv;
    let i_kh = Matrix4::identity() - k * h;
    // Joseph form: stays symmetric positive semi-definite under rounding.
    let covariance = i_kh * p * i_kh.transpose() + k * r * k.transpose();
    let covariance = 0.5 * (covariance + covariance.transpose());
    Some(Estimate {
        t_ns: predicted.t_ns,
        state: predicted.state + k * innovation,
        covariance,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{RawTracking, TrackingConfig};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    const S: i64 = 1_000_000_000;

    fn config() -> TrackingConfig {
        TrackingConfig::validate(&RawTracking::default()).expect("defaults are valid")
    }

    fn fix(t_s: f64, p: Vector2<f64>, sigma_m: f64) -> Measurement {
        Measurement {
            t_ns: (t_s * 1e9) as i64,
            position_m: p,
            covariance_m2: Matrix2::identity() * sigma_m * sigma_m,
            velocity: None,
        }
    }

    #[test]
    fn a_straight_run_converges_to_the_true_speed_and_course() {
        let mut tracker = Tracker::new(config());
        let e = EmitterId::new("E-1");
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let noise = Normal::new(0.0, 1.0).expect("valid");
        // North-east at 4 m/s: course 45 degrees.
        let v = Vector2::new(4.0, 4.0) / 2f64.sqrt();
        for k in 0..200 {
            let t = f64::from(k) * 2.4;
            let truth = v * t;
            let meas = truth + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng));
            tracker.update(&e, &fix(t, meas, 1.0), k64(k) * S);
        }
        let est = tracker.get(&e).expect("track").estimate;
        // Within three of its own sigmas, and those sigmas are small.
        let sog_sigma = est.sog_sigma_mps();
        assert!(sog_sigma < 0.5, "sog sigma {sog_sigma}");
        assert!(
            (est.sog_mps() - 4.0).abs() < 3.0 * sog_sigma,
            "sog {}",
            est.sog_mps()
        );
        let cog_sigma = est.cog_sigma_deg().expect("moving");
        assert!(
            (est.cog_deg() - 45.0).abs() < 3.0 * cog_sigma,
            "cog {}",
            est.cog_deg()
        );
        let truth = v * (199.0 * 2.4);
        let err = (est.position_m() - truth).norm();
        assert!(err < 3.0 * est.drms_m(), "smoothed position is {err} m off");
        // Smoothing: better than one raw fix.
        assert!(est.drms_m() < 1.0 * 2f64.sqrt());
        assert!(est.cog_sigma_deg().is_some());
    }

    fn k64(k: i32) -> i64 {
        i64::from(k)
    }

    #[test]
    fn a_fix_with_velocity_starts_the_track_with_that_velocity() {
        let mut tracker = Tracker::new(config());
        let e = EmitterId::new("E-2");
        let mut m = fix(0.0, Vector2::new(10.0, 20.0), 0.5);
        m.velocity = Some((Vector2::new(0.0, -3.0), Matrix2::identity() * 0.01));
        assert_eq!(tracker.update(&e, &m, 0), UpdateKind::Started);
        let est = tracker.get(&e).expect("track").estimate;
        assert!((est.cog_deg() - 180.0).abs() < 1e-9);
        assert!((est.sog_mps() - 3.0).abs() < 1e-9);
    }

    #[test]
    fn an_outlier_is_gated_and_a_sustained_jump_restarts_the_track() {
        let mut tracker = Tracker::new(config());
        let e = EmitterId::new("E-3");
        for k in 0..10 {
            let t = f64::from(k) * 2.0;
            tracker.update(&e, &fix(t, Vector2::zeros(), 0.5), k64(k) * S);
        }
        let far = Vector2::new(500.0, 0.0);
        assert_eq!(
            tracker.update(&e, &fix(20.0, far, 0.5), 10 * S),
            UpdateKind::Gated
        );
        assert!(tracker.get(&e).expect("track").estimate.position_m().norm() < 1.0);
        assert_eq!(
            tracker.update(&e, &fix(22.0, far, 0.5), 11 * S),
            UpdateKind::Gated
        );
        assert_eq!(
            tracker.update(&e, &fix(24.0, far, 0.5), 12 * S),
            UpdateKind::Restarted
        );
        let est = tracker.get(&e).expect("track").estimate;
        assert!((est.position_m() - far).norm() < 1e-9);
    }

    #[test]
    fn an_older_fix_is_not_used() {
        let mut tracker = Tracker::new(config());
        let e = EmitterId::new("E-4");
        tracker.update(&e, &fix(10.0, Vector2::zeros(), 1.0), 0);
        assert_eq!(
            tracker.update(&e, &fix(9.0, Vector2::zeros(), 1.0), S),
            UpdateKind::OutOfOrder
        );
    }

    #[test]
    fn a_silent_track_goes_stale_then_expires_on_process_time() {
        let cfg = config();
        let stale = cfg.stale_after_ns;
        let expire = cfg.expire_after_ns;
        let mut tracker = Tracker::new(cfg);
        let e = EmitterId::new("E-5");
        tracker.update(&e, &fix(0.0, Vector2::zeros(), 1.0), 0);
        let track = tracker.get(&e).expect("track");
        assert!(!tracker.is_stale(track, stale));
        assert!(tracker.is_stale(track, stale + 1));
        assert!(tracker.expire(expire).is_empty());
        assert_eq!(tracker.expire(expire + 1), vec![e.clone()]);
        assert!(tracker.get(&e).is_none());
    }

    #[test]
    fn history_is_bounded() {
        let raw = RawTracking {
            history_points: 5,
            ..RawTracking::default()
        };
        let mut tracker = Tracker::new(TrackingConfig::validate(&raw).expect("valid"));
        let e = EmitterId::new("E-6");
        for k in 0..20 {
            tracker.update(&e, &fix(f64::from(k), Vector2::zeros(), 1.0), 0);
        }
        let track = tracker.get(&e).expect("track");
        assert_eq!(track.history.len(), 5);
        assert_eq!(track.history.last().map(|p| p.t_ns), Some(19 * S));
    }

    #[test]
    fn a_long_history_keeps_exactly_its_newest_points_in_order() {
        let point = |k: i64| HistoryPoint {
            t_ns: k,
            position_m: Vector2::zeros(),
            drms_m: 0.0,
            sog_mps: 0.0,
            cog_deg: 0.0,
        };
        for capacity in [1, 31, 32, 33, 100] {
            let mut h = History::new(capacity);
            for k in 0..250 {
                h.push(point(k));
                let expected: Vec<i64> = ((k + 1 - capacity as i64).max(0)..=k).collect();
                let got: Vec<i64> = h.iter().map(|p| p.t_ns).collect();
                assert_eq!(got, expected, "capacity {capacity} after {k}");
                assert_eq!(h.len(), expected.len());
            }
        }
        let mut none = History::new(0);
        none.push(point(1));
        assert!(none.is_empty());
    }

    #[test]
    fn a_copied_history_shares_its_sealed_chunks() {
        let mut h = History::new(256);
        for k in 0..100 {
            h.push(HistoryPoint {
                t_ns: k,
                position_m: Vector2::zeros(),
                drms_m: 0.0,
                sog_mps: 0.0,
                cog_deg: 0.0,
            });
        }
        let copy = h.clone();
        assert!(Arc::ptr_eq(&h.sealed[0], &copy.sealed[0]));
        assert_eq!(copy.iter().count(), 100);
    }

    #[test]
    fn prediction_grows_the_position_uncertainty() {
        let e = Estimate {
            t_ns: 0,
            state: Vector4::new(0.0, 0.0, 1.0, 0.0),
            covariance: Matrix4::identity(),
        };
        let p = predict(&e, 10 * S, 0.2);
        assert!((p.position_m() - Vector2::new(10.0, 0.0)).norm() < 1e-12);
        assert!(p.drms_m() > e.drms_m());
    }
}
