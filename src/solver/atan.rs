//! A branch-light `atan2` for the least-squares solver's inner loop (and the
//! orientation of every fix's ellipse), accurate to a few units in the last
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

/// tan(pi/16): below it the ratio needs no shift.
const TAN_PI_16: f64 = 0.198_912_367_379_658;
/// tan(3 pi/16): below it the shift is by pi/8, above it by pi/4.
const TAN_3PI_16: f64 = 0.668_178_637_919_298_9;
/// tan(pi/8) = sqrt(2) - 1, and its arctangent as it is rounded here.
const TAN_PI_8: f64 = 0.414_213_562_373_095_03;

/// `atan2(y, x)` in (-pi, pi]: the angle of the point `(x, y)` from the positive
/// x axis. Returns 0 at the origin (as libm does for `+0, +0`); NaN in, NaN out.
#[must_use]
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let (num, den) = if swap { (ax, ay) } else { (ay, ax) };
    if den == 0.0 {
        return 0.0;
    }
    // Shift the ratio num/den (in [0, 1]) next to zero.
    let (c, base) = if num <= TAN_PI_16 * den {
        (0.0, 0.0)
    } else if num <= TAN_3PI_16 * den {
        (TAN_PI_8, FRAC_PI_8)
    } else {
        (1.0, FRAC_PI_4)
    };
    let t = (num - c * den) / (den + c * num);
    let mut a = base + atan_small(t);
    if swap {
        a = FRAC_PI_2 - a;
    }
    if x < 0.0 {
        a = PI - a;
    }
    if y < 0.0 {
        -a
    } else {
        a
    }
}

/// `atan t` for `|t| <= tan(pi/16)`: the Taylor series to `t^19`.
#[inline]
fn atan_small(t: f64) -> f64 {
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
    let mut p = C[9];
    for c in C[..9].iter().rev() {
        p = p * t2 + c;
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
