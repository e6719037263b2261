//! The seed paper's method with the corrections of `shared/method-notes.md` §2:
//! circumambient circles from swept angles, the fix as the second intersection of
//! two circles sharing a sensor, per-pair ellipses and their covariance fusion.
//!
//! Deviations from the printed text, each re-derived (see docs/method.md):
//! - radius `r = d / (2|sin a|)` (the printed `cos(8 pi tau / P)` is a typo);
//! - signed centre `c = m + (d/2) cot(a) n_R` for a clockwise beam in (E, N); the
//!   printed rotation matrix picks the mirror circle;
//! - the pair ellipse has its narrow axis along the radial line (fix to centre), with
//!   1-sigma `delta_n = rho_i rho_j / d * 2 pi sigma_tau / P`, and the wide axis `r`
//!   along the tangent (the printed axes are swapped);
//! - `sigma_tau = sqrt(sigma_i^2 + sigma_j^2)` as an operational 1-sigma in place of
//!   the realised error against ground truth;
//! - the error figure is `DRMS = sqrt(sigma_xx + sigma_yy)`.
//!
//! For more than three sensors the paper gives no combination rule. Here: every
//! trio of consecutive hits in the newest rotation (cyclically, `n` trios for `n`
//! sensors) gives a fix with the fused covariance `(U_ij^-1 + U_jk^-1)^-1`; the trio
//! fixes are combined by their information-weighted mean, and the combined
//! covariance is the inverse of the summed information. Like the paper's own fusion,
//! this treats correlated pairs and trios as independent, so its ellipses are
//! optimistic; the accuracy benchmark reports by how much.

use std::f64::consts::TAU;

use nalgebra::{Matrix2, Vector2};
use smallvec::SmallVec;

use super::geometry::{is_proper_angle, swept_angle};
use super::{
    bearing_error_scale_m, check_limits, distinct_sensors, drms, period_from_window, FitMotion,
    Observation, Solution, SolveError, Window,
};
use crate::config::{Method, SolverConfig};

/// Squared Mahalanobis distance (chi-square, 2 dof, 0.999) beyond which a trio's
/// fix is inconsistent with the fused estimate.
const TRIO_CONSISTENCY_CHI2: f64 = 13.815_510_557_964_274;

/// Swept angles closer than this to 0 or pi (radians) give no usable circle.
const MIN_ANGLE_RAD: f64 = 1e-6;

/// A circle through two sensors on which a clockwise beam sweeps `alpha` between
/// them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    pub centre_m: Vector2<f64>,
    pub radius_m: f64,
}

/// The chord from `a` to `b` and its length, when the swept angle `alpha` can
/// make a circle on it (not near 0 or pi) and the sensors are distinct.
fn usable_chord(a: Vector2<f64>, b: Vector2<f64>, alpha: f64) -> Option<(Vector2<f64>, f64)> {
    let chord = b - a;
    let d = chord.norm();
    (is_proper_angle(alpha, MIN_ANGLE_RAD) && d > 0.0).then_some((chord, d))
}

/// Unit vectors along the radial line (centre to fix) and the tangent at `v`.
fn radial_and_tangent(circle: &Circle, v: Vector2<f64>) -> (Vector2<f64>, Vector2<f64>) {
    let radial = v - circle.centre_m;
    let n = radial / radial.norm();
    (n, Vector2::new(-n.y, n.x))
}

/// The circumambient circle of sensors `a` and `b` for the oriented swept angle
/// `alpha` in (0, 2 pi): the vessel lies on it, to the right of the chord a -> b
/// when `alpha < pi` and to the left otherwise.
#[must_use]
pub fn circle(a: Vector2<f64>, b: Vector2<f64>, alpha: f64) -> Option<Circle> {
    let (chord, d) = usable_chord(a, b, alpha)?;
    let right = Vector2::new(chord.y, -chord.x) / d;
    let (s, c) = alpha.sin_cos();
    let centre = 0.5 * (a + b) + (0.5 * d * c / s) * right;
    Some(Circle {
        centre_m: centre,
        radius_m: d / (2.0 * s.abs()),
    })
}

/// The second intersection of two circles that both pass through `shared`: the
/// reflection of `shared` across the line through the centres. `None` when the
/// circles (nearly) coincide or touch only at `shared`.
#[must_use]
pub fn second_intersection(c1: &Circle, c2: &Circle, shared: Vector2<f64>) -> Option<Vector2<f64>> {
    let axis = c2.centre_m - c1.centre_m;
    let len = axis.norm();
    let scale = c1.radius_m.max(c2.radius_m);
    if !(len > 1e-9 * scale) {
        return None;
    }
    let e = axis / len;
    let w = shared - c1.centre_m;
    let v = c1.centre_m + 2.0 * w.dot(&e) * e - w;
    // Tangent circles meet only at the shared sensor.
    if (v - shared).norm() <= 1e-9 * scale || !v.x.is_finite() || !v.y.is_finite() {
        return None;
    }
    Some(v)
}

/// The corrected per-pair covariance (m^2) at fix `v` for the circle through `a`
/// and `b`: 1-sigma `delta_n` along the radial line, the radius along the tangent.
#[must_use]
pub fn pair_covariance(
    a: Vector2<f64>,
    b: Vector2<f64>,
    circle: &Circle,
    v: Vector2<f64>,
    sigma_tau_s: f64,
    period_s: f64,
) -> Matrix2<f64> {
    let d = (b - a).norm();
    let delta_n = (a - v).norm() * (b - v).norm() / d * TAU * sigma_tau_s / period_s;
    let (n, t) = radial_and_tangent(circle, v);
    delta_n * delta_n * n * n.transpose() + circle.radius_m * circle.radius_m * t * t.transpose()
}

/// The paper's formulas exactly as printed: the centre by the printed rotation
/// matrix (right only for a counter-clockwise sweep in (E, N), so it picks the
/// mirror circle here).
#[must_use]
pub fn circle_as_printed(a: Vector2<f64>, b: Vector2<f64>, alpha: f64) -> Option<Circle> {
    let (chord, d) = usable_chord(a, b, alpha)?;
    let (s, c) = alpha.sin_cos();
    let r = d / (2.0 * s.abs());
    let rotated = Vector2::new(s * chord.x - c * chord.y, c * chord.x + s * chord.y);
    Some(Circle {
        centre_m: a + (r / d) * rotated,
        radius_m: r,
    })
}

/// The printed pair covariance: semi-minor `Delta r` across the radial line and
/// semi-major `r` along it (the axes the method notes show to be swapped), with
/// the printed `2 pi` prefactor of `dr/dtau` (half the true one).
#[must_use]
pub fn pair_covariance_as_printed(
    a: Vector2<f64>,
    b: Vector2<f64>,
    circle: &Circle,
    v: Vector2<f64>,
    sigma_tau_s: f64,
    period_s: f64,
) -> Matrix2<f64> {
    let d = (b - a).norm();
    let alpha = 2.0 * (0.5 * d / circle.radius_m).clamp(-1.0, 1.0).asin();
    let x = 2.0 * alpha; // the printed 4 pi tau / P
    let dr = (d / period_s) * TAU * x.sin().abs() / (2.0 - 2.0 * x.cos()).powf(1.5) * sigma_tau_s;
    let (n, t) = radial_and_tangent(circle, v);
    circle.radius_m * circle.radius_m * n * n.transpose() + dr * dr * t * t.transpose()
}

/// Which formulas a trio is solved with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Variant {
    Corrected,
    Printed,
}

impl Variant {
    /// The circle through the sensors of `a` and `b`, from their hits' swept angle.
    fn circle(self, a: &Observation, b: &Observation, period_s: f64) -> Option<Circle> {
        let alpha = swept_angle(b.t_s - a.t_s, period_s);
        match self {
            Self::Corrected => circle(a.pos_m, b.pos_m, alpha),
            Self::Printed => circle_as_printed(a.pos_m, b.pos_m, alpha),
        }
    }

    /// The pair of `a` and `b`: its circle and timing sigma.
    fn pair(self, a: &Observation, b: &Observation, period_s: f64) -> Option<Pair> {
        Some(Pair {
            circle: self.circle(a, b, period_s)?,
            sigma_tau_s: a.sigma_s.hypot(b.sigma_s),
        })
    }

    /// The covariance (m^2) the pair of `a` and `b` gives the trio's fix `v`.
    fn pair_covariance(
        self,
        [a, b]: [&Observation; 2],
        pair: &Pair,
        v: Vector2<f64>,
        period_s: f64,
    ) -> Matrix2<f64> {
        let (circle, sigma_tau_s) = (&pair.circle, pair.sigma_tau_s);
        match self {
            Self::Corrected => pair_covariance(a.pos_m, b.pos_m, circle, v, sigma_tau_s, period_s),
            Self::Printed => {
                pair_covariance_as_printed(a.pos_m, b.pos_m, circle, v, sigma_tau_s, period_s)
            }
        }
    }
}

/// What a trio needs of one of its two pairs of hits.
struct Pair {
    circle: Circle,
    /// `sqrt(sigma_i^2 + sigma_j^2)` (s).
    sigma_tau_s: f64,
}

/// Inline room for the pairs and trios of a rotation of up to this many
/// sensors (more spill to the heap).
const INLINE_SENSORS: usize = 8;

/// One trio's fix and fused covariance, or `None` for a degenerate trio.
#[must_use]
pub fn trio_fix(
    i: &Observation,
    j: &Observation,
    k: &Observation,
    period_s: f64,
) -> Option<(Vector2<f64>, Matrix2<f64>)> {
    let variant = Variant::Corrected;
    let ij = variant.pair(i, j, period_s)?;
    let jk = variant.pair(j, k, period_s)?;
    trio_fix_on([i, j, k], [&ij, &jk], period_s, variant)
}

/// The fix of trio `i, j, k` and its fused covariance, given its pairs `i, j`
/// and `j, k` (which a cycle of trios shares with its neighbours, so each is
/// made once).
fn trio_fix_on(
    [i, j, k]: [&Observation; 3],
    [ij, jk]: [&Pair; 2],
    period_s: f64,
    variant: Variant,
) -> Option<(Vector2<f64>, Matrix2<f64>)> {
    let v = second_intersection(&ij.circle, &jk.circle, j.pos_m)?;
    let u_ij = variant.pair_covariance([i, j], ij, v, period_s);
    let u_jk = variant.pair_covariance([j, k], jk, v, period_s);
    // Product of Gaussians: (U_ij^-1 + U_jk^-1)^-1, as the corrected fusion rule.
    let info = u_ij.try_inverse()? + u_jk.try_inverse()?;
    Some((v, info))
}

/// Squared Mahalanobis distance of trio `a`'s fix from the fusion of the other
/// trios, under the sum of both covariances.
fn leave_one_out_distance2(fixes: &[(Vector2<f64>, Matrix2<f64>)], a: usize) -> f64 {
    let mut info = Matrix2::zeros();
    let mut weighted = Vector2::zeros();
    for (b, (v, i)) in fixes.iter().enumerate() {
        if b != a {
            info += i;
            weighted += i * v;
        }
    }
    let (v, own_info) = fixes[a];
    let (Some(rest_cov), Some(own_cov)) = (info.try_inverse(), own_info.try_inverse()) else {
        return 0.0;
    };
    let d = v - rest_cov * weighted;
    (rest_cov + own_cov)
        .try_inverse()
        .map_or(0.0, |m| (d.transpose() * m * d)[(0, 0)])
}

/// The paper's method over the newest rotation of the window.
pub fn solve(window: &Window<'_>, cfg: &SolverConfig) -> Result<Solution, SolveError> {
    solve_with(window, cfg, Variant::Corrected)
}

/// The paper's method with its formulas as printed (for comparison only).
pub fn solve_as_printed(window: &Window<'_>, cfg: &SolverConfig) -> Result<Solution, SolveError> {
    solve_with(window, cfg, Variant::Printed)
}

fn solve_with(
    window: &Window<'_>,
    cfg: &SolverConfig,
    variant: Variant,
) -> Result<Solution, SolveError> {
    let sweep = window.sweep();
    let got = distinct_sensors(sweep);
    if got < 3 || sweep.len() < 3 {
        return Err(SolveError::TooFewSensors { needed: 3, got });
    }
    let period_s = if window.period_known {
        window.period_s
    } else {
        period_from_window(window.obs, window.period_s)
    };
    let n = sweep.len();
    // Trio `a` is hits `a, a+1, a+2` (cyclically) and uses pairs `a` and
    // `a+1`: each pair's circle is made once for its two trios.
    let (trios, pairs) = if n == 3 { (1, 2) } else { (n, n) };
    let pairs: SmallVec<[Option<Pair>; INLINE_SENSORS]> = (0..pairs)
        .map(|a| variant.pair(&sweep[a], &sweep[(a + 1) % n], period_s))
        .collect();
    let mut fixes: SmallVec<[(Vector2<f64>, Matrix2<f64>); INLINE_SENSORS]> =
        SmallVec::with_capacity(trios);
    for a in 0..trios {
        let (Some(ij), Some(jk)) = (&pairs[a], &pairs[(a + 1) % pairs.len()]) else {
            continue;
        };
        let hits = [&sweep[a], &sweep[(a + 1) % n], &sweep[(a + 2) % n]];
        if let Some((v, info)) = trio_fix_on(hits, [ij, jk], period_s, variant) {
            if info.iter().all(|x| x.is_finite()) {
                fixes.push((v, info));
            }
        }
    }
    let fuse = |fixes: &[(Vector2<f64>, Matrix2<f64>)]| -> Option<(Vector2<f64>, Matrix2<f64>)> {
        let info_sum: Matrix2<f64> = fixes.iter().map(|(_, i)| i).sum();
        let weighted: Vector2<f64> = fixes.iter().map(|(v, i)| i * v).sum();
        let cov = info_sum.try_inverse()?;
        Some((cov * weighted, cov))
    };
    // A trio whose fix is inconsistent with the fusion of the others (an
    // ill-conditioned circle pair, or the vessel's motion within the rotation)
    // would drag the mean along its narrow axis: drop the most inconsistent trio
    // while any is, down to two.
    while fixes.len() > 2 {
        let worst = fixes
            .iter()
            .enumerate()
            .map(|(a, _)| (a, leave_one_out_distance2(&fixes, a)))
            .max_by(|x, y| x.1.total_cmp(&y.1));
        match worst {
            Some((a, d2)) if d2 > TRIO_CONSISTENCY_CHI2 => {
                fixes.swap_remove(a);
            }
            _ => break,
        }
    }
    let (position, cov) = fuse(&fixes).ok_or(SolveError::DegenerateGeometry { hdop: f64::MAX })?;
    let d = drms(&cov);
    let hdop = d / bearing_error_scale_m(sweep, position, period_s);
    check_limits(d, hdop, cfg)?;
    Ok(Solution {
        method: match variant {
            Variant::Corrected => Method::Paper,
            Variant::Printed => Method::PaperPrinted,
        },
        motion: FitMotion::Snapshot,
        position_m: position,
        covariance_m2: cov,
        velocity: None,
        period_s,
        period_sigma_s: None,
        turn_rate_rad_s: None,
        antenna_rate_sample: None,
        hdop,
        chi2: None,
        dof: 0,
        used: window.sweep_start..window.obs.len(),
        excluded: Vec::new(),
        iterations: 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn the_printed_centre_is_the_mirror_of_the_corrected_one_across_the_chord() {
        let (a, b) = (Vector2::new(0.0, 0.0), Vector2::new(300.0, 400.0));
        for alpha in [0.3, 1.0, 1.4, 2.0, 2.9] {
            let c = circle(a, b, alpha).expect("circle");
            let p = circle_as_printed(a, b, alpha).expect("circle");
            assert_abs_diff_eq!(c.radius_m, p.radius_m, epsilon = 1e-9);
            // Reflect the corrected centre across the line a-b.
            let u = (b - a).normalize();
            let w = c.centre_m - a;
            let mirrored = a + 2.0 * w.dot(&u) * u - w;
            assert_abs_diff_eq!((mirrored - p.centre_m).norm(), 0.0, epsilon = 1e-9);
        }
    }

    #[test]
    fn a_vessel_right_of_the_chord_sees_it_under_an_angle_below_pi() {
        // Sensors south and north of the origin; vessel to the east.
        let (a, b) = (Vector2::new(0.0, -100.0), Vector2::new(0.0, 100.0));
        let v = Vector2::new(100.0, 0.0);
        let alpha = super::super::geometry::subtended_angle(v, a, b);
        assert!(alpha < std::f64::consts::PI);
        let c = circle(a, b, alpha).expect("circle");
        assert_abs_diff_eq!((v - c.centre_m).norm(), c.radius_m, epsilon = 1e-9);
    }
}
