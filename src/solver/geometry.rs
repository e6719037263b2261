//! Plane geometry and statistics shared by the estimators: bearings, angle
//! wrapping, confidence ellipses and chi-square quantiles.
//!
//! Frame: x = easting, y = northing, metres. Bearings are clockwise from grid
//! north, radians: `bearing(from, to) = atan2(to.x - from.x, to.y - from.y)`.

use std::f64::consts::{PI, TAU};

use nalgebra::{Matrix2, Vector2};

/// Chi-square quantile for 2 degrees of freedom at 95 %: `-2 ln(0.05)`.
pub const CHI2_2DOF_95: f64 = 5.991_464_547_107_979;

/// Semi-axis scale of the 95 % ellipse: `sqrt(CHI2_2DOF_95)` = 2.4477.
pub const ELLIPSE95_SCALE: f64 = 2.447_746_830_680_816;

/// Bearing of `to` seen from `from`, clockwise from grid north, in (-pi, pi].
#[must_use]
pub fn bearing(from: Vector2<f64>, to: Vector2<f64>) -> f64 {
    (to.x - from.x).atan2(to.y - from.y)
}

/// `x` wrapped into [0, period).
#[must_use]
pub fn wrap_positive(x: f64, period: f64) -> f64 {
    let r = x.rem_euclid(period);
    // rem_euclid can return `period` itself for tiny negative inputs.
    if r >= period {
        0.0
    } else {
        r
    }
}

/// `x` wrapped into [-period/2, period/2).
#[must_use]
pub fn wrap_centered(x: f64, period: f64) -> f64 {
    wrap_positive(x + 0.5 * period, period) - 0.5 * period
}

/// An angle in radians wrapped into [0, 2 pi).
#[must_use]
pub fn wrap_angle(a: f64) -> f64 {
    wrap_positive(a, TAU)
}

/// A confidence ellipse in the plane frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipse {
    pub semi_major_m: f64,
    pub semi_minor_m: f64,
    /// Bearing of the semi-major axis, clockwise from grid north, degrees in [0, 180).
    pub orientation_deg: f64,
}

/// The 95 % confidence ellipse of a 2-D position covariance (m^2), by the closed-form
/// eigen-decomposition of the symmetric 2x2 matrix.
#[must_use]
pub fn ellipse95(cov: &Matrix2<f64>) -> Ellipse {
    let (l_major, l_minor, major_axis) = eigen_sym2(cov);
    let orientation = bearing(Vector2::zeros(), major_axis).to_degrees();
    Ellipse {
        semi_major_m: ELLIPSE95_SCALE * l_major.max(0.0).sqrt(),
        semi_minor_m: ELLIPSE95_SCALE * l_minor.max(0.0).sqrt(),
        orientation_deg: orientation.rem_euclid(180.0) % 180.0,
    }
}

/// Eigenvalues (larger first) and the unit eigenvector of the larger one, for a
/// symmetric 2x2 matrix.
#[must_use]
pub fn eigen_sym2(m: &Matrix2<f64>) -> (f64, f64, Vector2<f64>) {
    let (a, b, d) = (m[(0, 0)], 0.5 * (m[(0, 1)] + m[(1, 0)]), m[(1, 1)]);
    let mean = 0.5 * (a + d);
    let half_diff = 0.5 * (a - d);
    let radius = half_diff.hypot(b);
    let (l1, l2) = (mean + radius, mean - radius);
    // Angle of the major axis from the x (east) axis.
    let angle = 0.5 * (2.0 * b).atan2(a - d);
    (l1, l2, Vector2::new(angle.cos(), angle.sin()))
}

/// Distance root mean square of a position covariance: `sqrt(trace)`, metres.
#[must_use]
pub fn drms(cov: &Matrix2<f64>) -> f64 {
    (cov[(0, 0)] + cov[(1, 1)]).max(0.0).sqrt()
}

/// Squared Mahalanobis distance of `d` under `cov`, or `None` if `cov` is singular.
#[must_use]
pub fn mahalanobis2(d: Vector2<f64>, cov: &Matrix2<f64>) -> Option<f64> {
    let inv = cov.try_inverse()?;
    Some((d.transpose() * inv * d)[(0, 0)])
}

/// Upper quantile of the chi-square distribution: the value exceeded with
/// probability `alpha` at `dof` degrees of freedom (Wilson–Hilferty, accurate to
/// about 1 % for dof >= 1 at the small alphas used by the integrity test).
#[must_use]
pub fn chi2_upper_quantile(dof: u32, alpha: f64) -> f64 {
    let k = f64::from(dof.max(1));
    let z = normal_upper_quantile(alpha);
    let c = 2.0 / (9.0 * k);
    k * (1.0 - c + z * c.sqrt()).powi(3)
}

/// Upper quantile of the standard normal distribution (Acklam's rational
/// approximation, relative error below 1.2e-9).
#[must_use]
pub fn normal_upper_quantile(alpha: f64) -> f64 {
    -normal_quantile(alpha)
}

fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let p = p.clamp(1e-300, 1.0 - 1e-16);
    let p_low = 0.02425;
    if p < p_low {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - p_low {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    }
}

/// Turns the oriented swept angle into (0, 2 pi) for a clockwise radar, from the
/// time difference between two hits and the period.
#[must_use]
pub fn swept_angle(tau_s: f64, period_s: f64) -> f64 {
    TAU * wrap_positive(tau_s, period_s) / period_s
}

/// Angle the chord from `a` to `b` subtends at `v`, as a clockwise beam sweeps it:
/// the oriented angle from bearing(v, a) to bearing(v, b), in [0, 2 pi).
#[must_use]
pub fn subtended_angle(v: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    wrap_angle(bearing(v, b) - bearing(v, a))
}

/// Whether `x` lies in (0, pi) with a margin: a swept angle usable for a circle.
#[must_use]
pub fn is_proper_angle(x: f64, margin: f64) -> bool {
    x > margin && (x - PI).abs() > margin && x < TAU - margin
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn bearing_is_clockwise_from_north() {
        let o = Vector2::zeros();
        assert_abs_diff_eq!(bearing(o, Vector2::new(0.0, 1.0)), 0.0);
        assert_abs_diff_eq!(bearing(o, Vector2::new(1.0, 0.0)), PI / 2.0);
        assert_abs_diff_eq!(bearing(o, Vector2::new(-1.0, 0.0)), -PI / 2.0);
    }

    #[test]
    fn ellipse_of_north_elongated_covariance_points_north() {
        let e = ellipse95(&Matrix2::new(1.0, 0.0, 0.0, 4.0));
        assert_abs_diff_eq!(e.orientation_deg, 0.0, epsilon = 1e-9);
        assert_abs_diff_eq!(e.semi_major_m, 2.0 * ELLIPSE95_SCALE, epsilon = 1e-12);
        assert_abs_diff_eq!(e.semi_minor_m, ELLIPSE95_SCALE, epsilon = 1e-12);
    }

    #[test]
    fn ellipse_of_northeast_elongated_covariance_points_at_45_degrees() {
        // Variance along (1,1)/sqrt2 is 3, across it 1.
        let e = ellipse95(&Matrix2::new(2.0, 1.0, 1.0, 2.0));
        assert_abs_diff_eq!(e.orientation_deg, 45.0, epsilon = 1e-9);
        let e = ellipse95(&Matrix2::new(2.0, -1.0, -1.0, 2.0));
        assert_abs_diff_eq!(e.orientation_deg, 135.0, epsilon = 1e-9);
    }

    #[test]
    fn wrap_centered_stays_in_half_open_interval() {
        for x in [-7.5, -2.5, -0.1, 0.0, 2.4, 2.5, 9.99] {
            let w = wrap_centered(x, 5.0);
            assert!((-2.5..2.5).contains(&w), "{x} -> {w}");
            assert_abs_diff_eq!(((x - w) / 5.0).round() * 5.0, x - w, epsilon = 1e-12);
        }
    }

    #[test]
    fn chi2_quantiles_match_tables() {
        // Table values: chi2_{0.999}(1) = 10.828, (4) = 18.467, (10) = 29.588.
        assert!((chi2_upper_quantile(4, 1e-3) - 18.467).abs() < 0.2);
        assert!((chi2_upper_quantile(10, 1e-3) - 29.588).abs() < 0.2);
        assert!((chi2_upper_quantile(2, 0.05) - 5.991).abs() < 0.1);
        assert!((normal_upper_quantile(0.025) - 1.959_964).abs() < 1e-6);
    }
}
