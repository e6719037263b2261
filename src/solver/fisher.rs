//! The Cramér–Rao bound of a static vessel in closed form: the Fisher information
//! of one sensor's hits over a number of rotations as ten numbers, summed over the
//! sensors of a set and reduced to the position block by a Schur complement.
//!
//! It is the same bound as [`super::wls::crlb_for_geometry`] (a test checks it),
//! without building observations or a 7x7 normal matrix, so that a planner can
//! evaluate it for a million grid cells, and for many sensor subsets at one cell
//! by adding the per-sensor terms (information is additive over sensors).
//!
//! Model (method notes §1): hit `r` of sensor `i` is at
//! `t = t_N + P (u_i + r)`, `u_i` the sensor's bearing from the vessel as a share
//! of a turn in [0, 1). Unknowns: `x, y` (m), `t_N` (s) and, unless known, `P` (s).
//! The gradient of `t` is `(P / 2 pi rho^2) (-dy, dx)` in position, 1 in `t_N` and
//! `u_i + r` in `P`.

use std::f64::consts::TAU;

use nalgebra::{Matrix2, Vector2};

use super::geometry::{bearing, wrap_angle};

/// Squared distance (m^2) below which a vessel counts as on top of a sensor; it
/// keeps the information finite, as the least-squares gradient does.
const MIN_RANGE2_M2: f64 = 1e-6;

/// The Fisher information of some sensors' hits on `(x, y, t_N, P)`: the upper
/// triangle of a symmetric 4x4 matrix. Units: s^-2 times the parameters' units.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StaticInformation {
    pub xx: f64,
    pub xy: f64,
    pub yy: f64,
    pub xt: f64,
    pub yt: f64,
    pub xp: f64,
    pub yp: f64,
    pub tt: f64,
    pub tp: f64,
    pub pp: f64,
}

impl StaticInformation {
    /// The information of one sensor at `sensor_m` with 1-sigma timing `sigma_s`,
    /// seen `rotations` times from a static vessel at `position_m` by a beam of
    /// period `period_s`.
    #[must_use]
    pub fn of_sensor(
        sensor_m: Vector2<f64>,
        sigma_s: f64,
        position_m: Vector2<f64>,
        period_s: f64,
        rotations: u32,
    ) -> Self {
        let d = sensor_m - position_m;
        let rho2 = d.norm_squared().max(MIN_RANGE2_M2);
        let c = period_s / (TAU * rho2);
        let (gx, gy) = (-c * d.y, c * d.x);
        let r = f64::from(rotations);
        let w = r / (sigma_s * sigma_s);
        // Sums over the rotations of (u + k) and (u + k)^2, divided by their count.
        let u = wrap_angle(bearing(position_m, sensor_m)) / TAU;
        let mean_k = 0.5 * (r - 1.0);
        let mean_k2 = (r - 1.0) * (2.0 * r - 1.0) / 6.0;
        let m1 = u + mean_k;
        let m2 = u * u + 2.0 * u * mean_k + mean_k2;
        Self {
            xx: w * gx * gx,
            xy: w * gx * gy,
            yy: w * gy * gy,
            xt: w * gx,
            yt: w * gy,
            xp: w * gx * m1,
            yp: w * gy * m1,
            tt: w,
            tp: w * m1,
            pp: w * m2,
        }
    }

    /// Adds another set of sensors' information.
    pub fn add(&mut self, o: &Self) {
        self.xx += o.xx;
        self.xy += o.xy;
        self.yy += o.yy;
        self.xt += o.xt;
        self.yt += o.yt;
        self.xp += o.xp;
        self.yp += o.yp;
        self.tt += o.tt;
        self.tp += o.tp;
        self.pp += o.pp;
    }

    /// The position block of the information before the nuisance parameters are
    /// eliminated (an upper bound on the position information, Loewner order).
    #[must_use]
    pub fn position_block(&self) -> Matrix2<f64> {
        Matrix2::new(self.xx, self.xy, self.xy, self.yy)
    }

    /// The information on the position once `t_N` (and `P`, unless
    /// `period_known`) are eliminated: the Schur complement. `None` when the
    /// nuisance block is singular.
    #[must_use]
    pub fn position_information(&self, period_known: bool) -> Option<Matrix2<f64>> {
        let a = self.position_block();
        if period_known {
            if !(self.tt > 0.0) {
                return None;
            }
            let b = Vector2::new(self.xt, self.yt);
            return Some(a - b * b.transpose() / self.tt);
        }
        let det = self.tt * self.pp - self.tp * self.tp;
        if !(det > 1e-12 * self.tt * self.pp) {
            return None;
        }
        // D^-1 = [[pp, -tp], [-tp, tt]] / det; B = [[xt, xp], [yt, yp]].
        let (it, ip, itp) = (self.pp / det, self.tt / det, -self.tp / det);
        let q = |a1: f64, a2: f64, b1: f64, b2: f64| {
            a1 * b1 * it + (a1 * b2 + a2 * b1) * itp + a2 * b2 * ip
        };
        Some(Matrix2::new(
            self.xx - q(self.xt, self.xp, self.xt, self.xp),
            self.xy - q(self.xt, self.xp, self.yt, self.yp),
            self.xy - q(self.xt, self.xp, self.yt, self.yp),
            self.yy - q(self.yt, self.yp, self.yt, self.yp),
        ))
    }

    /// The Cramér–Rao bound on the position (m^2): the inverse of
    /// [`Self::position_information`]. `None` when the geometry is singular.
    #[must_use]
    pub fn position_crlb(&self, period_known: bool) -> Option<Matrix2<f64>> {
        let j = self.position_information(period_known)?;
        let det = j[(0, 0)] * j[(1, 1)] - j[(0, 1)] * j[(1, 0)];
        let scale = j[(0, 0)] * j[(1, 1)];
        if !(det > 1e-12 * scale) || !det.is_finite() {
            return None;
        }
        Some(Matrix2::new(j[(1, 1)], -j[(0, 1)], -j[(1, 0)], j[(0, 0)]) / det)
    }
}

/// The Cramér–Rao bound (m^2) of a static vessel at `position_m` seen by every
/// sensor over `rotations` rotations: [`super::wls::crlb_for_geometry`] in closed
/// form (the period estimated unless `period_known` or a single rotation).
#[must_use]
pub fn crlb_static(
    sensors_m: &[Vector2<f64>],
    sigma_s: &[f64],
    position_m: Vector2<f64>,
    period_s: f64,
    rotations: u32,
    period_known: bool,
) -> Option<Matrix2<f64>> {
    let mut info = StaticInformation::default();
    for (s, sigma) in sensors_m.iter().zip(sigma_s) {
        info.add(&StaticInformation::of_sensor(
            *s, *sigma, position_m, period_s, rotations,
        ));
    }
    info.position_crlb(period_known || rotations < 2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::wls::crlb_for_geometry;
    use proptest::prelude::*;

    fn sensors() -> Vec<Vector2<f64>> {
        vec![
            Vector2::new(-300.0, -700.0),
            Vector2::new(-320.0, 0.0),
            Vector2::new(-290.0, 720.0),
            Vector2::new(200.0, -650.0),
            Vector2::new(230.0, 10.0),
            Vector2::new(190.0, 700.0),
        ]
    }

    fn assert_close(a: &Matrix2<f64>, b: &Matrix2<f64>) {
        let scale = a.abs().max();
        assert!(
            (a - b).abs().max() <= 1e-6 * scale,
            "closed form {a} differs from the least-squares bound {b}"
        );
    }

    #[test]
    fn closed_form_equals_the_least_squares_bound_on_the_rhine_layout() {
        let s = sensors();
        let sig = vec![1e-4; s.len()];
        for p in [
            Vector2::new(0.0, 0.0),
            Vector2::new(-100.0, 400.0),
            Vector2::new(800.0, -1200.0),
        ] {
            for (rot, known) in [(1, true), (2, false), (2, true), (5, false)] {
                let a = crlb_static(&s, &sig, p, 2.4, rot, known).expect("closed form");
                let b = crlb_for_geometry(&s, &sig, p, 2.4, rot, known).expect("wls");
                assert_close(&a, &b);
            }
        }
    }

    #[test]
    fn two_sensors_give_no_bound() {
        let s = &sensors()[..2];
        assert!(crlb_static(s, &[1e-4; 2], Vector2::new(50.0, 0.0), 2.4, 2, true).is_none());
    }

    proptest! {
        #[test]
        fn closed_form_equals_the_least_squares_bound_anywhere(
            coords in proptest::collection::vec((-2000.0..2000.0f64, -2000.0..2000.0f64), 3..8),
            px in -3000.0..3000.0f64,
            py in -3000.0..3000.0f64,
            rotations in 1u32..4,
            known: bool,
        ) {
            let s: Vec<Vector2<f64>> = coords.iter().map(|(x, y)| Vector2::new(*x, *y)).collect();
            let sig: Vec<f64> = (0..s.len()).map(|i| 5e-5 * (1.0 + i as f64)).collect();
            let p = Vector2::new(px, py);
            let a = crlb_static(&s, &sig, p, 2.4, rotations, known);
            let b = crlb_for_geometry(&s, &sig, p, 2.4, rotations, known);
            // Well-conditioned geometries: both agree. Near-singular ones may be
            // declared singular by one test and not the other; skip those.
            if let (Some(a), Some(b)) = (a, b) {
                prop_assume!(crate::solver::drms(&b) < 1e4);
                assert_close(&a, &b);
            }
        }
    }
}
