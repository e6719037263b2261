//! A branch-free `atan2`, four points at a time in vector lanes, for the
//! least-squares solver's inner loop (and, one lane used, the orientation of
//! every fix's ellipse), accurate to a few units in the last
//! place (under 1e-15 rad, where the solver needs 1e-12: a bearing error of
//! 1e-12 rad is a micrometre at a kilometre), at well under half the
//! instructions of libm's, which handles every input class.
//!
//! Method: the octant is folded away (|y| and |x| ordered so that the ratio is in
//! [0, 1]), the ratio is moved next to zero by the addition formula
//! `atan z = atan c + atan((z - c) / (1 + c z))` with `c` one of 0, tan(pi/8) and
//! 1, which leaves `|t| <= tan(pi/16) = 0.199`, and `atan t` is its Taylor series to
//! `t^19` (the first term left out is below 1e-16 there). One division in all.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, FRAC_PI_8, PI};

use wide::{f64x4, CmpEq, CmpGt, CmpLe, CmpLt};

/// tan(pi/16): below it the ratio needs no shift.
const TAN_PI_16: f64 = 0.198_912_367_379_658;
/// tan(3 pi/16): below it the shift is by pi/8, above it by pi/4.
const TAN_3PI_16: f64 = 0.668_178_637_919_298_9;
/// tan(pi/8) = sqrt(2) - 1, and its arctangent as it is rounded here.
const TAN_PI_8: f64 = 0.414_213_562_373_095_03;

/// `atan2(y, x)` in (-pi, pi]: the angle of the point `(x, y)` from the positive
/// x axis. Returns 0 at the origin (as libm does for `+0, +0`); NaN in, NaN out.
/// Lane 0 of [`atan2_lanes`], so that the one implementation is the one tested.
#[must_use]
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    atan2_lanes(f64x4::splat(y), f64x4::splat(x)).to_array()[0]
}

/// [`atan2`] of four points at once, one vector lane each: the octant's and the
/// shift's choices are selects, not branches, so that the solver's passes run
/// four hits side by side (docs/performance.md, seventeenth session). Each lane
/// is the same operations in the same order as one point alone.
#[must_use]
#[inline(always)]
pub fn atan2_lanes(y: f64x4, x: f64x4) -> f64x4 {
    let zero = f64x4::ZERO;
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay.cmp_gt(ax);
    let num = swap.blend(ax, ay);
    let den = swap.blend(ay, ax);
    // Shift the ratio num/den (in [0, 1]) next to zero.
    let low = num.cmp_le(f64x4::splat(TAN_PI_16) * den);
    let mid = num.cmp_le(f64x4::splat(TAN_3PI_16) * den);
    let c = low.blend(zero, mid.blend(f64x4::splat(TAN_PI_8), f64x4::ONE));
    let base = low.blend(
        zero,
        mid.blend(f64x4::splat(FRAC_PI_8), f64x4::splat(FRAC_PI_4)),
    );
    let t = (num - c * den) / (den + c * num);
    let mut a = base + atan_small(t);
    a = swap.blend(f64x4::splat(FRAC_PI_2) - a, a);
    a = x.cmp_lt(zero).blend(f64x4::splat(PI) - a, a);
    a = y.cmp_lt(zero).blend(-a, a);
    den.cmp_eq(zero).blend(zero, a)
}

/// `atan t` for `|t| <= tan(pi/16)`: the Taylor series to `t^19`.
#[inline(always)]
fn atan_small(t: f64x4) -> f64x4 {
    const C: [f64; 10] = [
        1.0,
        -1.0 / 3.0,
        1.0 / 5.0,
        -1.0 / 7.0,
        1.0 / 9.0,
        -1.0 / 11.0,
        1.0 / 13.0,
        -1.0 / 15.0,
        1.0 / 17.0,
        -1.0 / 19.0,
    ];
    let t2 = t * t;
    let mut p = f64x4::splat(C[9]);
    for c in C[..9].iter().rev() {
        p = p * t2 + f64x4::splat(*c);
    }
    t * p
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn matches_libm_to_a_few_ulp_in_every_octant_and_scale() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut worst = 0.0_f64;
        for _ in 0..200_000 {
            let scale = 10f64.powf(rng.random_range(-6.0..6.0));
            let (x, y) = (
                rng.random_range(-1.0..1.0) * scale,
                rng.random_range(-1.0..1.0) * scale,
            );
            worst = worst.max((atan2(y, x) - libm::atan2(y, x)).abs());
        }
        assert!(worst < 1e-15, "worst {worst:e}");
    }

    #[test]
    fn four_points_at_once_are_each_point_alone_to_the_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        for _ in 0..20_000 {
            let y: [f64; 4] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
            let x: [f64; 4] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
            let got = atan2_lanes(f64x4::new(y), f64x4::new(x)).to_array();
            for l in 0..4 {
                assert_eq!(
                    got[l].to_bits(),
                    atan2(y[l], x[l]).to_bits(),
                    "{} {}",
                    y[l],
                    x[l]
                );
            }
        }
        // Lanes of every kind side by side: the origin, NaN, an axis, a point.
        let got = atan2_lanes(
            f64x4::new([0.0, f64::NAN, 1.0, -0.5]),
            f64x4::new([0.0, 1.0, 0.0, -2.0]),
        );
        let got = got.to_array();
        assert_eq!(got[0], 0.0);
        assert!(got[1].is_nan());
        assert_eq!(got[2], atan2(1.0, 0.0));
        assert_eq!(got[3], atan2(-0.5, -2.0));
    }

    #[test]
    fn axes_diagonals_and_range_boundaries_are_exact_enough() {
        for (y, x) in [
            (0.0, 1.0),
            (1.0, 0.0),
            (0.0, -1.0),
            (-1.0, 0.0),
            (1.0, 1.0),
            (-1.0, -1.0),
            (1.0, -1.0),
            (TAN_PI_16, 1.0),
            (TAN_3PI_16, 1.0),
            (1.0, TAN_3PI_16),
            (-TAN_PI_8, -1.0),
            (1e-300, -1.0),
            (-1e-300, -1.0),
        ] {
            let (got, want) = (atan2(y, x), libm::atan2(y, x));
            assert!((got - want).abs() < 1e-15, "({y}, {x}): {got} vs {want}");
        }
        assert_eq!(atan2(0.0, 0.0), 0.0);
        assert!(atan2(f64::NAN, 1.0).is_nan());
    }
}
