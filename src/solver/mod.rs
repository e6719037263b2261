//! Estimators that turn one window of beam hits into a position fix with its
//! covariance: the seed paper's circle method ([`paper`]), weighted nonlinear least
//! squares ([`wls`]) and the Cramér–Rao bound both are measured against.
//!
//! Pure and synchronous: no I/O, no clock, no allocation on the common path beyond
//! the returned [`Solution`]. Frame: local plane metres (x east, y north); times are
//! seconds relative to the window's reference instant, so `t_s = 0` is the instant
//! a fix refers to.

pub mod atan;
pub mod fisher;
pub mod geometry;
pub mod paper;
pub mod spd;
pub mod wls;

use std::f64::consts::TAU;
use std::ops::Range;

use nalgebra::{Matrix2, Vector2};

use crate::config::{Method, Rotation, SolverConfig};
use crate::model::{first_sighting, SensorIndex};

pub use geometry::{drms, ellipse95, Ellipse};

/// One hit as the solver sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub sensor: SensorIndex,
    /// Sensor position, local plane metres.
    pub pos_m: Vector2<f64>,
    /// Hit time relative to the window's reference instant, seconds.
    pub t_s: f64,
    /// 1-sigma timing error of this hit, seconds.
    pub sigma_s: f64,
}

/// A starting point for the iterative solver, usually the emitter's previous fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hint {
    pub position_m: Vector2<f64>,
    pub velocity_mps: Vector2<f64>,
    /// Rate of turn, rad/s clockwise (zero when the last fit modelled none).
    pub turn_rate_rad_s: f64,
    /// The beam period of the last fit (s): its estimate, or the period it held.
    /// It starts a fit that estimates the period, when it is within 3 % of the
    /// window's own estimate; that estimate, from the intervals between a
    /// sensor's hits, is off by milliseconds for a moving vessel, whose bearing
    /// from the sensor turns in between. `None`: the window's estimate starts.
    pub period_s: Option<f64>,
}

/// What the solver is given for one window.
#[derive(Debug, Clone, Copy)]
pub struct Window<'a> {
    /// The window's hits, sorted by time. A sensor appears at most once per rotation.
    pub obs: &'a [Observation],
    /// `obs[sweep_start..]` is the newest rotation: each sensor at most once.
    pub sweep_start: usize,
    /// Rotation period, seconds: the known value, or the grouping stage's estimate.
    pub period_s: f64,
    /// Whether `period_s` is known exactly (configured) rather than estimated.
    pub period_known: bool,
    pub hint: Option<Hint>,
    /// What is known of the emitter's antenna rate (relative to the hull), which
    /// turns the beam rate into the vessel's rate of turn.
    pub antenna_rate: Option<RatePrior>,
    /// Whether the caller wants this window's own evidence on the antenna rate
    /// ([`Solution::antenna_rate_sample`]); it costs a fit for moving vessels.
    pub want_antenna_sample: bool,
}

/// A Gaussian belief about an antenna's rotation rate relative to the hull, rad/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RatePrior {
    pub rate_rad_s: f64,
    pub sigma_rad_s: f64,
}

impl Window<'_> {
    /// The newest rotation's hits.
    #[must_use]
    pub fn sweep(&self) -> &[Observation] {
        &self.obs[self.sweep_start..]
    }
}

/// Which motion the estimate assumed over the window.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FitMotion {
    /// The vessel held still over the window.
    Static,
    /// The vessel moved at a constant velocity over the window.
    ConstantVelocity,
    /// The vessel turned at a constant rate over the window.
    ConstantTurn,
    /// One rotation taken as a snapshot (the paper's method).
    Snapshot,
}

impl FitMotion {
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Static => "static",
            Self::ConstantVelocity => "constant_velocity",
            Self::ConstantTurn => "constant_turn",
            Self::Snapshot => "snapshot",
        }
    }
}

/// A solved window.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    pub method: Method,
    pub motion: FitMotion,
    /// Position at the window's reference instant, local plane metres.
    pub position_m: Vector2<f64>,
    /// Position covariance, m^2 (1-sigma squared).
    pub covariance_m2: Matrix2<f64>,
    /// Velocity over ground (east, north) m/s with its covariance, when fitted.
    pub velocity: Option<(Vector2<f64>, Matrix2<f64>)>,
    /// Rotation period used or estimated, seconds, and its 1-sigma when estimated.
    pub period_s: f64,
    pub period_sigma_s: Option<f64>,
    /// Horizontal dilution: DRMS divided by the mean cross-range error of one bearing.
    pub hdop: f64,
    /// Rate of turn over ground, rad/s clockwise, when the fit modelled a turn.
    pub turn_rate_rad_s: Option<f64>,
    /// An estimate of the antenna rate relative to the hull (rad/s) with its
    /// variance, from this window alone (not from any prior): what the pipeline
    /// accumulates into the emitter's [`RatePrior`].
    pub antenna_rate_sample: Option<(f64, f64)>,
    /// Sum of squared normalised residuals and its degrees of freedom (least squares).
    pub chi2: Option<f64>,
    pub dof: u32,
    /// Indices of `Window::obs` the estimate drew on, before exclusions.
    pub used: Range<usize>,
    /// Indices of `Window::obs` excluded as inconsistent (integrity test).
    pub excluded: Vec<usize>,
    pub iterations: u32,
}

impl Solution {
    #[must_use]
    pub fn drms_m(&self) -> f64 {
        drms(&self.covariance_m2)
    }

    #[must_use]
    pub fn ellipse95(&self) -> Ellipse {
        ellipse95(&self.covariance_m2)
    }

    /// Whether observation `i` contributed to the estimate.
    #[must_use]
    pub fn uses(&self, i: usize) -> bool {
        self.used.contains(&i) && !self.excluded.contains(&i)
    }
}

/// Why a window gave no fix. Every variant is a normal outcome, reported to the user.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    #[error("too few sensors: need {needed}, got {got}")]
    TooFewSensors { needed: usize, got: usize },
    #[error("degenerate geometry (dilution {hdop:.3e}): collinear sensors or a danger circle")]
    DegenerateGeometry { hdop: f64 },
    #[error("error {drms_m:.1} m above the limit {limit_m:.1} m")]
    DrmsOverLimit { drms_m: f64, limit_m: f64 },
    #[error("no convergence after {iterations} iterations")]
    NoConvergence { iterations: u32 },
    #[error(
        "residuals inconsistent (chi2 {chi2:.1} > {threshold:.1}) after excluding {excluded} hits"
    )]
    IntegrityFailure {
        chi2: f64,
        threshold: f64,
        excluded: usize,
    },
}

impl SolveError {
    /// A short, fixed label (bounded cardinality) for metrics and no-fix records.
    #[must_use]
    pub fn reason(&self) -> &'static str {
        match self {
            Self::TooFewSensors { .. } => "too_few_sensors",
            Self::DegenerateGeometry { .. } => "degenerate_geometry",
            Self::DrmsOverLimit { .. } => "drms_over_limit",
            Self::NoConvergence { .. } => "no_convergence",
            Self::IntegrityFailure { .. } => "integrity_failure",
        }
    }
}

/// Solves a window with the configured method.
///
/// A counter-clockwise radar is handled by mirroring the plane (x -> -x): in the
/// mirror image the beam turns clockwise, so both estimators need one convention.
pub fn solve(
    window: &Window<'_>,
    method: Method,
    rotation: Rotation,
    cfg: &SolverConfig,
    scratch: &mut Vec<Observation>,
) -> Result<Solution, SolveError> {
    let run = |w: &Window<'_>| match method {
        Method::Wls => wls::solve(w, cfg),
        Method::Paper => paper::solve(w, cfg),
        Method::PaperPrinted => paper::solve_as_printed(w, cfg),
    };
    match rotation {
        Rotation::Clockwise => run(window),
        Rotation::Counterclockwise => {
            scratch.clear();
            scratch.extend(window.obs.iter().map(|o| Observation {
                pos_m: mirror(o.pos_m),
                ..*o
            }));
            let mirrored = Window {
                obs: scratch,
                hint: window.hint.map(|h| Hint {
                    position_m: mirror(h.position_m),
                    velocity_mps: mirror(h.velocity_mps),
                    turn_rate_rad_s: -h.turn_rate_rad_s,
                    period_s: h.period_s,
                }),
                ..*window
            };
            let mut s = run(&mirrored)?;
            s.position_m = mirror(s.position_m);
            s.covariance_m2 = mirror_cov(&s.covariance_m2);
            s.velocity = s.velocity.map(|(v, c)| (mirror(v), mirror_cov(&c)));
            Ok(s)
        }
    }
}

fn mirror(v: Vector2<f64>) -> Vector2<f64> {
    Vector2::new(-v.x, v.y)
}

fn mirror_cov(c: &Matrix2<f64>) -> Matrix2<f64> {
    Matrix2::new(c[(0, 0)], -c[(0, 1)], -c[(1, 0)], c[(1, 1)])
}

/// Number of distinct sensors among the observations.
#[must_use]
pub fn distinct_sensors(obs: &[Observation]) -> usize {
    let mut seen = 0_u64;
    let mut n = 0;
    for (i, o) in obs.iter().enumerate() {
        let fresh = first_sighting(&mut seen, o.sensor, || {
            obs[..i].iter().any(|p| p.sensor == o.sensor)
        });
        n += usize::from(fresh);
    }
    n
}

/// Relative distance from the hint beyond which an interval is not a period sample.
const PERIOD_SAMPLE_TOLERANCE: f64 = 0.03;

/// The rotation period implied by successive hits of the same sensor in a window:
/// the mean of `(t_b - t_a) / k` over every sensor's consecutive pairs, where `k`
/// is the whole number of rotations nearest `(t_b - t_a) / hint_s`, skipping
/// intervals more than 3 % from a whole number of rotations. Returns the hint when
/// no sensor was hit twice.
#[must_use]
pub fn period_from_window(obs: &[Observation], hint_s: f64) -> f64 {
    let mut sum = 0.0;
    let mut weight = 0.0;
    for (j, b) in obs.iter().enumerate() {
        if let Some(a) = obs[..j].iter().rev().find(|a| a.sensor == b.sensor) {
            let dt = b.t_s - a.t_s;
            let k = (dt / hint_s).round();
            // An interval far from a whole number of rotations involves a spurious
            // hit; it says nothing about the period.
            if k >= 1.0 && (dt / k - hint_s).abs() <= PERIOD_SAMPLE_TOLERANCE * hint_s {
                // Weight by k: the error of dt/k shrinks as 1/k.
                sum += dt;
                weight += k;
            }
        }
    }
    if weight > 0.0 {
        sum / weight
    } else {
        hint_s
    }
}

/// Mean cross-range error (metres) of one bearing from the observations to `v`:
/// the denominator of [`Solution::hdop`].
#[must_use]
pub fn bearing_error_scale_m(obs: &[Observation], v: Vector2<f64>, period_s: f64) -> f64 {
    bearing_error_scale_m_of(obs.iter(), v, period_s)
}

/// [`bearing_error_scale_m`] over any selection of observations (no copy).
pub(crate) fn bearing_error_scale_m_of<'a>(
    obs: impl Iterator<Item = &'a Observation>,
    v: Vector2<f64>,
    period_s: f64,
) -> f64 {
    let (mut sum, mut n) = (0.0, 0_usize);
    for o in obs {
        sum += (o.pos_m - v).norm() * TAU * o.sigma_s / period_s;
        n += 1;
    }
    if n == 0 {
        return f64::NAN;
    }
    sum / n as f64
}

/// Applies the configured limits to a finished estimate: a non-finite or
/// near-singular covariance is degenerate geometry, a large one is over the limit.
pub(crate) fn check_limits(drms_m: f64, hdop: f64, cfg: &SolverConfig) -> Result<(), SolveError> {
    if !hdop.is_finite() || !drms_m.is_finite() || hdop > cfg.max_hdop {
        return Err(SolveError::DegenerateGeometry {
            hdop: if hdop.is_finite() { hdop } else { f64::MAX },
        });
    }
    if drms_m > cfg.max_drms_m {
        return Err(SolveError::DrmsOverLimit {
            drms_m,
            limit_m: cfg.max_drms_m,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs_of(sensors: &[u16]) -> Vec<Observation> {
        sensors
            .iter()
            .map(|&s| Observation {
                sensor: SensorIndex(s),
                pos_m: Vector2::zeros(),
                t_s: 0.0,
                sigma_s: 1e-4,
            })
            .collect()
    }

    #[test]
    fn sensors_are_counted_once_however_often_and_whatever_their_index() {
        assert_eq!(distinct_sensors(&obs_of(&[])), 0);
        assert_eq!(distinct_sensors(&obs_of(&[3, 1, 3, 2, 1])), 3);
        assert_eq!(distinct_sensors(&obs_of(&[63, 0, 63])), 2);
        // Past the bit set's 64 sensors.
        assert_eq!(distinct_sensors(&obs_of(&[64, 500, 64, 63, 500, 65535])), 4);
    }
}
