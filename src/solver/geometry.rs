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
    // Within a period either side, the result rem_euclid gives, without the
    // software fmod it calls (6.4 M of `locate --method paper`'s 467 M
    // instructions over 30,000 hits; docs/performance.md, twentieth session).
    let r = if x >= 0.0 && x < period {
        x
    } else if x < 0.0 && x > -period {
        x + period
    } else {
        x.rem_euclid(period)
    };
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
    let (l_major, l_minor, angle_rad) = eigen_sym2_angle(cov);
    // The major axis's bearing, clockwise from north, is a quarter turn less
    // its angle from east (taken as it is rather than through the axis's unit
    // vector: a sine, a cosine and an arctangent fewer per fix).
    let orientation = 90.0 - angle_rad.to_degrees();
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
    let (l1, l2, angle) = eigen_sym2_angle(m);
    (l1, l2, Vector2::new(angle.cos(), angle.sin()))
}

/// [`eigen_sym2`] with the larger eigenvalue's axis as its angle from the x
/// (east) axis, counterclockwise, radians in [-pi/2, pi/2].
#[must_use]
pub fn eigen_sym2_angle(m: &Matrix2<f64>) -> (f64, f64, f64) {
    let (a, b, d) = (m[(0, 0)], 0.5 * (m[(0, 1)] + m[(1, 0)]), m[(1, 1)]);
    let mean = 0.5 * (a + d);
    let half_diff = 0.5 * (a - d);
    let radius = half_diff.hypot(b);
    (
        mean + radius,
        mean - radius,
        0.5 * super::atan::atan2(2.0 * b, a - d),
    )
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
/// probability `alpha` at `dof` degrees of freedom. Exact to 1e-9 relative (the
/// survival function by the regularised incomplete gamma function, inverted by
/// bisection): costly, so callers tabulate it (see [`Chi2Table`]).
#[must_use]
pub fn chi2_upper_quantile(dof: u32, alpha: f64) -> f64 {
    let k = f64::from(dof.max(1));
    let (mut lo, mut hi) = (0.0, k + 20.0 * k.sqrt() + 100.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chi2_survival(k, mid) > alpha {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-10 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// `P(X > x)` for a chi-square variable with `k` degrees of freedom.
#[must_use]
pub fn chi2_survival(k: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    regularized_gamma_q(0.5 * k, 0.5 * x)
}

/// The regularised upper incomplete gamma function `Q(a, x)`, by its series for
/// `x < a + 1` and its continued fraction (modified Lentz) otherwise.
fn regularized_gamma_q(a: f64, x: f64) -> f64 {
    let log_prefix = a * x.ln() - x - ln_gamma(a);
    if x < a + 1.0 {
        let (mut term, mut sum, mut n) = (1.0 / a, 1.0 / a, a);
        for _ in 0..500 {
            n += 1.0;
            term *= x / n;
            sum += term;
            if term.abs() < sum.abs() * 1e-15 {
                break;
            }
        }
        1.0 - sum * log_prefix.exp()
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..500 {
            let an = -f64::from(i) * (f64::from(i) - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if (delta - 1.0).abs() < 1e-15 {
                break;
            }
        }
        log_prefix.exp() * h
    }
}

/// `ln Gamma(x)` for `x > 0` (Lanczos, g = 7, nine terms; 1e-15 relative).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection.
        return (PI / (PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as f64);
    }
    0.5 * TAU.ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Chi-square thresholds of one false-alarm probability, tabulated for the
/// degrees of freedom a window can have.
#[derive(Debug, Clone, PartialEq)]
pub struct Chi2Table {
    alpha: f64,
    by_dof: Vec<f64>,
}

impl Chi2Table {
    /// Degrees of freedom tabulated; beyond them the threshold is computed.
    pub const MAX_DOF: u32 = 128;

    #[must_use]
    pub fn new(alpha: f64) -> Self {
        Self {
            alpha,
            by_dof: (0..=Self::MAX_DOF)
                .map(|k| chi2_upper_quantile(k.max(1), alpha))
                .collect(),
        }
    }

    /// The value a chi-square variable with `dof` degrees of freedom exceeds with
    /// probability `alpha`.
    #[must_use]
    pub fn threshold(&self, dof: u32) -> f64 {
        self.by_dof
            .get(dof as usize)
            .copied()
            .unwrap_or_else(|| chi2_upper_quantile(dof, self.alpha))
    }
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

    /// `wrap_positive` as it was before its fast path: rem_euclid alone.
    fn wrap_positive_by_rem_euclid(x: f64, period: f64) -> f64 {
        let r = x.rem_euclid(period);
        if r >= period {
            0.0
        } else {
            r
        }
    }

    #[test]
    fn wrapping_within_a_period_either_side_gives_rem_euclids_bits() {
        let period: f64 = 2.000_021_544_851_271_5;
        let edges = [
            0.0,
            -0.0,
            1e-300,
            -1e-300,
            -1e-17,
            period,
            -period,
            period.next_down(),
            -period.next_down(),
            period.next_up(),
            -period.next_up(),
            3.5 * period,
            -7.25 * period,
            f64::NAN,
            f64::INFINITY,
        ];
        let spread = (0..20_000).map(|i| (f64::from(i) / 2_000.0 - 5.0) * period * 1.000_1);
        for x in edges.into_iter().chain(spread) {
            let (got, want) = (
                wrap_positive(x, period),
                wrap_positive_by_rem_euclid(x, period),
            );
            assert!(
                got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                "x {x:e}: {got:e} against {want:e}"
            );
        }
    }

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
    fn ellipse_orientation_is_the_bearing_of_the_major_axis_eigenvector() {
        // East-elongated, isotropic, and tilted both ways at several aspect
        // ratios: the orientation taken from the axis's angle is the bearing of
        // the unit eigenvector that `eigen_sym2` returns (modulo 180 degrees).
        let mut cases = vec![
            Matrix2::new(4.0, 0.0, 0.0, 1.0),
            Matrix2::new(1.0, 0.0, 0.0, 1.0),
        ];
        for k in 0..24 {
            let angle = f64::from(k) * PI / 24.0 - PI / 2.0;
            let (c, s) = (angle.cos(), angle.sin());
            let rot = Matrix2::new(c, -s, s, c);
            for major in [1.5, 10.0, 1e4] {
                cases.push(rot * Matrix2::new(major, 0.0, 0.0, 1.0) * rot.transpose());
            }
        }
        for cov in cases {
            let (_, _, axis) = eigen_sym2(&cov);
            let want = bearing(Vector2::zeros(), axis)
                .to_degrees()
                .rem_euclid(180.0);
            let got = ellipse95(&cov).orientation_deg;
            assert!((0.0..180.0).contains(&got), "{cov}: {got}");
            let diff = (got - want).rem_euclid(180.0);
            assert!(diff.min(180.0 - diff) < 1e-9, "{cov}: {got} against {want}");
        }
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
        // Table values (Abramowitz & Stegun 26.8): chi2 upper 0.1 % points.
        for (dof, q) in [(1, 10.828), (4, 18.467), (10, 29.588), (30, 59.703)] {
            let got = chi2_upper_quantile(dof, 1e-3);
            assert!((got - q).abs() < 1e-3, "dof {dof}: {got}");
        }
        assert_abs_diff_eq!(chi2_upper_quantile(2, 0.05), CHI2_2DOF_95, epsilon = 1e-8);
        let table = Chi2Table::new(1e-3);
        assert_abs_diff_eq!(table.threshold(4), chi2_upper_quantile(4, 1e-3));
        assert_abs_diff_eq!(table.threshold(200), chi2_upper_quantile(200, 1e-3));
        assert!((normal_upper_quantile(0.025) - 1.959_964).abs() < 1e-6);
    }
}
