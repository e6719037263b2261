//! Weighted nonlinear least squares over every hit of a window, and the
//! Cramér–Rao bound of the same model.
//!
//! Hit-time model (method notes §1, §3): hit `i` of sensor `s_i` is
//! `t_i = t_N + P (beta_i(p(t_i)) / 2 pi + k_i) + noise`, with `beta_i` the bearing
//! of the sensor from the vessel (clockwise from north), `t_N` an instant the beam
//! points north, `P` the effective rotation period (antenna plus the vessel's turn
//! rate) and `k_i` the rotation number, chosen per hit so that the residual is
//! wrapped into one period. The vessel is static (`p(t) = p`) or moves at a
//! constant velocity (`p(t) = p + v t`, `t` relative to the reference instant).
//!
//! Unknowns: `x, y` (m), optionally `vx, vy` (m/s), `t_N` (s) and, unless known,
//! `P` (s). Levenberg–Marquardt on the Gauss–Newton normal equations; covariance
//! `(J^T W J)^-1`; integrity by a chi-square test on the residuals with exclusion
//! of the hit of largest studentised residual.

use std::f64::consts::TAU;

use nalgebra::{Matrix2, SMatrix, SVector, Vector2};
use wide::f64x4;

use super::geometry::bearing;
use super::spd::ActiveCholesky;
use super::{
    bearing_error_scale_m, check_limits, distinct_sensors, drms, paper, period_from_window,
    FitMotion, Hint, Observation, RatePrior, Solution, SolveError, Window,
};
use crate::config::{Method, MotionModel, SolverConfig};
use crate::sim::SPEED_OF_LIGHT_MPS;

/// Parameter count of the most general model.
const NP: usize = 7;
/// The parameters (indexed by `IX` to `IR`), and a matrix over them.
type ParamVec = SVector<f64, NP>;
type ParamMat = SMatrix<f64, NP, NP>;

const IX: usize = 0;
const IY: usize = 1;
const IVX: usize = 2;
const IVY: usize = 3;
const ITN: usize = 4;
const IP: usize = 5;
const IR: usize = 6;

/// Iteration cap of one fit; a warm start converges in two or three.
const MAX_ITERATIONS: u32 = 15;
/// A rate of turn (rad/s, 11.5 deg/s) past which a turn fit with the antenna-rate
/// prior is abandoned for the straight line. Large ships turn at under 1 deg/s
/// and most craft at a few; a small fast boat can turn faster, and is then
/// fitted as moving straight over each window.
const MAX_TURN_RATE_RAD_S: f64 = 0.2;
/// Restarts tried after a failed first fit.
const MAX_RESTARTS: usize = 3;
/// A step shorter than this (metres) ends the iteration.
const POSITION_TOLERANCE_M: f64 = 1e-8;
/// A proposed step that would lower the cost (a chi-square) by less than this is
/// taken without another pass and ends the iteration: it moves the estimate by
/// at most three hundredths of its standard deviation (the decrease is the
/// step's squared length in standard deviations), and what remains after it is
/// of the order of its square. (At 1e-4, half the fits paid a pass for a step of
/// a hundredth of a sigma. At 0.1, which took 3 % fewer instructions, a
/// noiseless window came out 2.4 um off: the noiseless round trip must hold to
/// 1 um, `tests/solver.rs`.)
const COST_TOLERANCE: f64 = 1e-3;
/// Relative distance from the window's period estimate within which the previous
/// fix's period starts the fit.
const HINT_PERIOD_TOLERANCE: f64 = 0.03;
/// A previous fix moving faster than this (m/s) starts the next window's fit with
/// a velocity.
const HINT_MOVING_MPS: f64 = 0.2;
/// Residuals at the start beyond this share of a period (and beyond
/// `GROSS_OUTLIER_SIGMAS`) mark a hit as a gross outlier.
const GROSS_OUTLIER_SHARE: f64 = 0.05;
const GROSS_OUTLIER_SIGMAS: f64 = 50.0;
/// The screen blames the start, not the hits, when more than one hit in this
/// many looks gross.
const GROSS_OUTLIERS_AT_MOST_ONE_IN: usize = 6;
/// Degrees of freedom a window must keep after any exclusion for its fix to stand.
const MIN_DOF_AFTER_EXCLUSION: u32 = 3;
/// A starting point whose cost is at most this per hit (residuals of ten sigma,
/// where one spurious hit costs a million) has no gross outliers to screen; a
/// hint that meets it, with or without its gross outliers, needs no other
/// candidates.
const GOOD_START_CHI2_PER_HIT: f64 = 100.0;
/// Turn-rate significance test: chi-square(1) upper quantile at 1 %.
const TURN_SIGNIFICANCE_CHI2: f64 = 6.634_896_601_021_214;
/// Velocity-significance test: chi-square(2) upper quantile at 1 %.
const VELOCITY_SIGNIFICANCE_CHI2: f64 = 9.210_340_371_976_18;

/// Which parameters a fit estimates; the rest are held at their start values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Model {
    pub motion: FitMotion,
    pub period_known: bool,
    /// Ties the rate of turn to the beam rate: `r = 2 pi / P - antenna rate`, as a
    /// pseudo-observation. Used only by [`FitMotion::ConstantTurn`].
    pub rate_prior: Option<RatePrior>,
}

impl Model {
    fn active(self) -> [bool; NP] {
        let moving = matches!(
            self.motion,
            FitMotion::ConstantVelocity | FitMotion::ConstantTurn
        );
        let turn = self.motion == FitMotion::ConstantTurn;
        // A turning vessel's beam period is not the antenna's: a known period
        // enters a turn fit through the rate prior, and the beam period is free.
        [
            true,
            true,
            moving,
            moving,
            true,
            !self.period_known || turn,
            turn,
        ]
    }

    /// Number of estimated parameters.
    #[must_use]
    pub fn unknowns(self) -> usize {
        self.active().iter().filter(|a| **a).count()
    }

    /// Pseudo-observations the model adds to the hits (the rate prior).
    fn pseudo_observations(self) -> usize {
        usize::from(self.motion == FitMotion::ConstantTurn && self.rate_prior.is_some())
    }

    fn with_motion(self, motion: FitMotion) -> Self {
        Self { motion, ..self }
    }
}

/// The result of one converged fit.
#[derive(Debug, Clone)]
struct Fit {
    theta: ParamVec,
    /// Inverse of the normal matrix (inactive parameters have zero variance).
    cov: ParamMat,
    chi2: f64,
    iterations: u32,
    /// Rao's score statistic for the parameters of the `score_for` model.
    score: Option<f64>,
}

/// 1 / (2 pi).
const INV_TAU: f64 = 1.0 / TAU;
/// Seconds a radar pulse takes per metre.
const INV_SPEED_OF_LIGHT_S_PER_M: f64 = 1.0 / SPEED_OF_LIGHT_MPS;

/// Residual (seconds) and gradient of the predicted hit time for one
/// observation: lane 0 of [`Quad::at`] (the slow paths, one hit at a time).
#[inline]
fn residual_and_gradient(o: &Observation, theta: &ParamVec) -> (f64, [f64; NP]) {
    let q = Quad::at(&[o; LANES], theta);
    (q.r[0], std::array::from_fn(|a| q.g[a][0]))
}

/// Four hits' residuals (seconds), weights (1/s^2) and gradients of the
/// predicted hit time, one vector lane each.
///
/// The passes over a window's hits were bound by the latency of one hit's
/// chain (the arctangent's division and series, the square root, the wrap)
/// and by the arctangent's octant branches, which a window's bearings make
/// unpredictable; four hits side by side fill the vector units instead (docs/
/// performance.md, seventeenth session). Each lane is the same operations in
/// the same order as one hit alone, so the results are the same to the bit.
struct Quad {
    r: Lanes,
    w: Lanes,
    g: [Lanes; NP],
}

impl Quad {
    /// The model at `theta` for the four hits `obs`.
    ///
    /// The vessel is at `q(t) = p + v t + r J v t^2 / 2` (`J` turns a vector a
    /// quarter turn clockwise, `r` is the rate of turn, clockwise positive); the
    /// hit is logged one propagation delay after the beam points at the sensor.
    ///
    /// Always inlined: compiled as a call, its results went back through memory
    /// and its terms of `theta` were recomputed for every hit (docs/
    /// performance.md, fifteenth session). A single copy out of line misses
    /// the instruction cache 10 % less often but takes 2.6 % more
    /// instructions, which loses (eighteenth session).
    #[inline(always)]
    fn at(obs: &[&Observation; LANES], theta: &ParamVec) -> Self {
        let lane = |f: fn(&Observation) -> f64| f64x4::new(std::array::from_fn(|l| f(obs[l])));
        let s = f64x4::splat;
        let t = lane(|o| o.t_s);
        let (sx, sy) = (lane(|o| o.pos_m.x), lane(|o| o.pos_m.y));
        let sigma = lane(|o| o.sigma_s);
        let (p, tn, r) = (s(theta[IP]), s(theta[ITN]), s(theta[IR]));
        let (vx, vy) = (s(theta[IVX]), s(theta[IVY]));
        let half_t2 = s(0.5) * t * t;
        let qx = s(theta[IX]) + vx * t + r * vy * half_t2;
        let qy = s(theta[IY]) + vy * t - r * vx * half_t2;
        let dx = sx - qx;
        let dy = sy - qy;
        // A vessel on top of a sensor sees no bearing; keep the gradient finite.
        let rho2 = (dx * dx + dy * dy).max(s(1e-6));
        // A quarter of the solver's time went to libm's atan2; this one is as
        // accurate to 1e-15 rad at less than half the cost. Divisions by constants
        // are multiplications by their reciprocals: three divisions are left (the
        // arctangent's, the period's reciprocal and the gradient's), of five.
        let u = super::atan::atan2_lanes(dx, dy) * s(INV_TAU);
        let delay = rho2.sqrt() * s(INV_SPEED_OF_LIGHT_S_PER_M);
        let pred0 = tn + p * u + delay;
        let k = round_lanes((t - pred0) * s(1.0 / theta[IP]));
        let resid = t - (pred0 + k * p);
        let c = p * s(INV_TAU) / rho2;
        let (gx, gy) = (-c * dy, c * dx);
        let g = [
            gx,
            gy,
            gx * t - gy * r * half_t2,
            gx * r * half_t2 + gy * t,
            f64x4::ONE,
            u + k,
            (gx * vy - gy * vx) * half_t2,
        ];
        Self {
            r: resid.to_array(),
            w: (f64x4::ONE / (sigma * sigma)).to_array(),
            g: g.map(f64x4::to_array),
        }
    }

    /// Calls `f` with the quads of `obs` less `excluded`, in order, and how many
    /// of each quad's lanes are hits (the last quad's others repeat its last hit).
    #[inline(always)]
    fn each(
        obs: &[Observation],
        excluded: &[usize],
        theta: &ParamVec,
        mut f: impl FnMut(&Self, usize),
    ) {
        let mut kept = obs
            .iter()
            .enumerate()
            .filter(|(i, _)| excluded.is_empty() || !excluded.contains(i))
            .map(|(_, o)| o);
        while let Some(first) = kept.next() {
            let mut lanes = [first; LANES];
            let mut filled = 1;
            while filled < LANES {
                let Some(o) = kept.next() else { break };
                lanes[filled] = o;
                filled += 1;
            }
            for l in filled..LANES {
                lanes[l] = lanes[filled - 1];
            }
            f(&Self::at(&lanes, theta), filled);
            if filled < LANES {
                break;
            }
        }
    }
}

/// Rounds to the nearest integer, ties to even. With SSE4.1 (in the x86-64-v3
/// build, `.cargo/config.toml`) `f64::round_ties_even` is one `roundsd`, and on
/// aarch64 one `frintn`; on baseline x86-64 it is a library call in the
/// innermost loop, and [`round_portable`] stands in for it.
#[inline]
fn round_fast(x: f64) -> f64 {
    if cfg!(any(target_feature = "sse4.1", target_arch = "aarch64")) {
        x.round_ties_even()
    } else {
        round_portable(x)
    }
}

/// [`f64::round_ties_even`] without a library call, by the add-and-subtract
/// trick: below 2^52 in magnitude, adding 2^52 of the same sign leaves no
/// fractional bits, so the addition rounds (ties to even) and the subtraction
/// is exact. From 2^52 on, every double is a whole number. The one difference:
/// a result of zero is always +0.
#[inline]
fn round_portable(x: f64) -> f64 {
    const TWO_52: f64 = 4_503_599_627_370_496.0;
    if x.abs() < TWO_52 {
        let shift = TWO_52.copysign(x);
        (x + shift) - shift
    } else {
        x
    }
}

/// [`round_fast`] lane by lane: with AVX (the x86-64-v3 build) one `vroundpd`.
#[inline(always)]
fn round_lanes(x: f64x4) -> f64x4 {
    if cfg!(any(target_feature = "sse4.1", target_arch = "aarch64")) {
        x.round()
    } else {
        f64x4::new(x.to_array().map(round_portable))
    }
}

/// `x` less the whole number of periods nearest it: in [-period/2, period/2]
/// (`geometry::wrap_centered` without the library call of its `rem_euclid`).
#[inline]
fn wrap_near_zero(x: f64, period: f64) -> f64 {
    x - period * round_fast(x / period)
}

/// The normal equations at one point: the cost (a chi-square), the normal
/// matrix and the right-hand side, zero on the parameters not accumulated.
#[derive(Debug, Clone, Copy)]
struct Normal {
    cost: f64,
    matrix: ParamMat,
    rhs: ParamVec,
}

impl Normal {
    fn zeros() -> Self {
        Self {
            cost: 0.0,
            matrix: ParamMat::zeros(),
            rhs: ParamVec::zeros(),
        }
    }
}

/// The normal equations at `theta`, over the non-excluded hits.
fn evaluate(obs: &[Observation], excluded: &[usize], theta: &ParamVec, model: Model) -> Normal {
    let mut normal = Normal::zeros();
    evaluate_with(obs, excluded, theta, model, model.active(), &mut normal);
    normal
}

/// [`evaluate`] with the normal equations accumulated for the parameters of
/// `active`, which may be a superset of the model's (for a score test), written
/// to `out` (the fit's iteration keeps two and swaps which is current, rather
/// than copying a matrix a step).
fn evaluate_with(
    obs: &[Observation],
    excluded: &[usize],
    theta: &ParamVec,
    model: Model,
    active: [bool; NP],
    out: &mut Normal,
) {
    let mut acc = Accumulator::new(active);
    Quad::each(obs, excluded, theta, |q, filled| acc.add_quad(q, filled));
    acc.finish(theta, model, out);
}

/// Hits summed into the normal equations together, one vector lane each.
const LANES: usize = 4;
/// One value per lane.
type Lanes = [f64; LANES];

/// Normal equations being summed hit by hit.
///
/// Hits are gathered in blocks of [`LANES`] and each block is summed lane by
/// lane: the same products as one hit at a time, in independent lanes that the
/// compiler turns into vector operations (a hit at a time, each of the 28 sums
/// of the upper triangle waited on its own last addition). The lanes are added
/// together in [`Accumulator::finish`]. This took 2.6 % off `locate`'s
/// instructions (docs/performance.md, fifteenth session).
struct Accumulator {
    active: [bool; NP],
    mask: [f64; NP],
    /// The block being gathered: residual, weight and masked gradient per lane.
    block_r: Lanes,
    block_w: Lanes,
    block_g: [Lanes; NP],
    /// Lanes of the block filled so far.
    pending: usize,
    cost: Lanes,
    /// The upper triangle (the rest stays zero).
    upper: [[Lanes; NP]; NP],
    rhs: [Lanes; NP],
}

impl Accumulator {
    fn new(active: [bool; NP]) -> Self {
        Self {
            active,
            mask: std::array::from_fn(|a| if active[a] { 1.0 } else { 0.0 }),
            block_r: [0.0; LANES],
            block_w: [0.0; LANES],
            block_g: [[0.0; LANES]; NP],
            pending: 0,
            cost: [0.0; LANES],
            upper: [[[0.0; LANES]; NP]; NP],
            rhs: [[0.0; LANES]; NP],
        }
    }

    /// Adds one hit's residual `r`, gradient `g` and weight `w`; inactive
    /// parameters get a zero gradient.
    #[inline]
    fn add(&mut self, r: f64, g: &[f64; NP], w: f64) {
        let l = self.pending;
        self.block_r[l] = r;
        self.block_w[l] = w;
        for ((lanes, g), mask) in self.block_g.iter_mut().zip(g).zip(&self.mask) {
            lanes[l] = g * mask;
        }
        self.pending += 1;
        if self.pending == LANES {
            self.sum_block();
        }
    }

    /// Adds the first `filled` hits of `q`: a whole quad into an empty block
    /// as it is, otherwise hit by hit.
    #[inline(always)]
    fn add_quad(&mut self, q: &Quad, filled: usize) {
        if filled == LANES && self.pending == 0 {
            self.block_r = q.r;
            self.block_w = q.w;
            for ((lanes, g), mask) in self.block_g.iter_mut().zip(&q.g).zip(&self.mask) {
                *lanes = g.map(|g| g * mask);
            }
            self.sum_block();
        } else {
            for l in 0..filled {
                self.add(q.r[l], &std::array::from_fn(|a| q.g[a][l]), q.w[l]);
            }
        }
    }

    /// Sums the gathered block into the lanes and empties it. Without a rate of
    /// turn (the last parameter) its row and column stay zero and are not summed.
    fn sum_block(&mut self) {
        if self.active[IR] {
            self.sum_block_first::<NP>();
        } else {
            const { assert!(IR == NP - 1) };
            self.sum_block_first::<{ NP - 1 }>();
        }
        self.pending = 0;
    }

    /// [`Accumulator::sum_block`] over the first `N` parameters. Plain arrays
    /// with constant bounds: the compiler unrolls this, drops the bounds checks
    /// and turns each lane loop into one vector operation.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // the index form is the one that unrolls
    fn sum_block_first<const N: usize>(&mut self) {
        let (r, w, g) = (&self.block_r, &self.block_w, &self.block_g);
        for l in 0..LANES {
            self.cost[l] += w[l] * r[l] * r[l];
        }
        for a in 0..N {
            let wa: Lanes = std::array::from_fn(|l| w[l] * g[a][l]);
            for l in 0..LANES {
                self.rhs[a][l] += wa[l] * r[l];
            }
            for b in a..N {
                for l in 0..LANES {
                    self.upper[a][b][l] += wa[l] * g[b][l];
                }
            }
        }
    }

    /// Sums a part-filled block, its empty lanes zero (they add exact zeros).
    fn sum_rest(&mut self) {
        if self.pending == 0 {
            return;
        }
        for l in self.pending..LANES {
            self.block_r[l] = 0.0;
            self.block_w[l] = 0.0;
            for a in 0..NP {
                self.block_g[a][l] = 0.0;
            }
        }
        self.sum_block();
    }

    /// Adds the rate prior's pseudo-observation and writes the normal
    /// equations to `out`, zero on the inactive parameters (the factor,
    /// `spd::ActiveCholesky`, reads only the active ones).
    fn finish(&mut self, theta: &ParamVec, model: Model, out: &mut Normal) {
        self.sum_rest();
        let active = self.active;
        if active[IR] {
            self.sum_lanes::<NP>(out);
        } else {
            self.sum_lanes::<{ NP - 1 }>(out);
        }
        let mut cost = out.cost;
        let n = &mut out.matrix;
        let rhs = &mut out.rhs;
        if let (true, Some(prior)) = (active[IR], model.rate_prior) {
            // Beam rate = antenna rate + rate of turn.
            let p = theta[IP];
            let h = theta[IR] - (TAU / p - prior.rate_rad_s);
            let w = 1.0 / (prior.sigma_rad_s * prior.sigma_rad_s);
            let gp = if active[IP] { TAU / (p * p) } else { 0.0 };
            cost += w * h * h;
            rhs[IR] -= w * h;
            rhs[IP] -= w * gp * h;
            n[(IR, IR)] += w;
            n[(IP, IR)] += w * gp;
            n[(IP, IP)] += w * gp * gp;
        }
        for a in 0..NP {
            if active[a] {
                for b in 0..a {
                    n[(a, b)] = n[(b, a)];
                }
            }
        }
        out.cost = cost;
    }

    /// Writes the sums of the lanes to `out`: the cost, and the right-hand side
    /// and upper triangle over the first `N` parameters (zero elsewhere).
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // the index form is the one that unrolls
    fn sum_lanes<const N: usize>(&self, out: &mut Normal) {
        const { assert!(LANES == 4) };
        let lanes_sum = |v: &Lanes| (v[0] + v[1]) + (v[2] + v[3]);
        out.cost = lanes_sum(&self.cost);
        out.matrix = ParamMat::zeros();
        out.rhs = ParamVec::zeros();
        for a in 0..N {
            out.rhs[a] = lanes_sum(&self.rhs[a]);
            for b in a..N {
                out.matrix[(a, b)] = lanes_sum(&self.upper[a][b]);
            }
        }
    }
}

/// One hit of a [`PhasedPass`].
#[derive(Debug, Clone, Copy)]
struct PassHit {
    /// Residual at `t_N = 0`.
    r0: f64,
    /// Weight, 1/s^2.
    w: f64,
    g: [f64; NP],
}

/// One pass over the hits at a candidate start with the beam phase left free:
/// per hit the residual at `t_N = 0`, the gradient and the weight. From it come
/// the best phase, the start's cost and the first normal equations of the fit,
/// which would otherwise each cost a pass.
struct PhasedPass {
    hits: Vec<PassHit>,
    /// The start with its best `t_N`.
    theta: ParamVec,
    cost: f64,
}

impl PhasedPass {
    /// The pass at `theta`, in `buffer`'s storage when given one.
    fn new(obs: &[Observation], theta: &ParamVec, buffer: Option<Self>) -> Self {
        let mut hits = buffer.map_or_else(|| Vec::with_capacity(obs.len()), |b| b.hits);
        hits.clear();
        let mut th = *theta;
        th[ITN] = 0.0;
        let p = th[IP];
        Quad::each(obs, &[], &th, |q, filled| {
            hits.extend((0..filled).map(|l| PassHit {
                r0: q.r[l],
                w: q.w[l],
                g: std::array::from_fn(|a| q.g[a][l]),
            }));
        });
        let (tn, cost) = best_phase(hits.iter().map(|h| (h.r0, h.w)), p);
        th[ITN] = tn;
        Self {
            hits,
            theta: th,
            cost,
        }
    }

    /// The normal equations at `self.theta` for `model`, accumulated for
    /// `active`: a phase shift changes each residual by it (re-wrapped) and the
    /// period's gradient by the whole rotations the wrap moved.
    fn normal(&self, model: Model, active: [bool; NP], out: &mut Normal) {
        let (tn, p) = (self.theta[ITN], self.theta[IP]);
        let mut acc = Accumulator::new(active);
        for h in &self.hits {
            let e = h.r0 - tn;
            let dk = round_fast(e / p);
            let mut g = h.g;
            g[IP] += dk;
            acc.add(e - dk * p, &g, h.w);
        }
        acc.finish(&self.theta, model, out);
    }
}

/// The beam-north instant that best fits the rest of `theta` (the mean of the
/// residuals at `t_N = 0`, taken modulo the period, centred on zero) and the cost
/// there, from one pass over the hits.
fn phase_and_cost(obs: &[Observation], theta: &ParamVec) -> (f64, f64) {
    let mut th = *theta;
    th[ITN] = 0.0;
    let mut hits: Vec<(f64, f64)> = Vec::with_capacity(obs.len());
    Quad::each(obs, &[], &th, |q, filled| {
        hits.extend((0..filled).map(|l| (q.r[l], q.w[l])));
    });
    best_phase(hits.iter().copied(), th[IP])
}

/// The beam-north instant (centred on zero) that best fits residuals taken at
/// `t_N = 0`, given with their weights, and the weighted cost there. Residuals
/// wrap at the period, so their mean is taken as offsets from the first one.
fn best_phase(hits: impl Iterator<Item = (f64, f64)> + Clone, p: f64) -> (f64, f64) {
    let Some((reference, _)) = hits.clone().next() else {
        return (0.0, 0.0);
    };
    let (mut sum, mut n) = (0.0, 0_usize);
    for (r, _) in hits.clone() {
        sum += wrap_near_zero(r - reference, p);
        n += 1;
    }
    let tn = wrap_near_zero(reference + sum / n as f64, p);
    let cost = hits
        .map(|(r, w)| {
            let e = wrap_near_zero(r - tn, p);
            w * e * e
        })
        .sum();
    (tn, cost)
}

/// The beam-north instant that best fits the rest of `theta`.
fn phase_for(obs: &[Observation], theta: &ParamVec) -> f64 {
    phase_and_cost(obs, theta).0
}

/// Levenberg–Marquardt from `theta`. When `score_for` names a richer model, the
/// fit also returns Rao's score statistic for its extra parameters at the
/// solution, from the same passes over the hits.
fn fit(
    obs: &[Observation],
    excluded: &[usize],
    mut theta: ParamVec,
    model: Model,
    score_for: Option<Model>,
    start: Option<&PhasedPass>,
) -> Result<Fit, SolveError> {
    let active = model.active();
    theta = without_inactive_motion(theta, model);
    let accumulate = score_for.map_or(active, |m| m.active());
    // The normal equations at `theta` (the superset's, `accumulate`) are
    // `normals[at]`; a step's are written to the other.
    let mut normals = [Normal::zeros(); 2];
    let mut at = 0;
    match start {
        Some(pass) if excluded.is_empty() && pass.theta == theta => {
            pass.normal(model, accumulate, &mut normals[at]);
        }
        _ => evaluate_with(obs, excluded, &theta, model, accumulate, &mut normals[at]),
    }
    let mut cost = normals[at].cost;
    let mut lambda = 0.0_f64;
    let mut iterations = 0;
    let mut converged = false;
    // The step's factor, of the model's own rows of the superset's normal
    // matrix (the step is zero on the others), refactored in every iteration.
    let mut chol = ActiveCholesky::default();
    // Whether `chol` is the undamped normal matrix's, when the iteration ends on it.
    let mut factored_normal = false;
    // When the iteration ends on a step taken without another pass, the
    // normal equations are those from before it: the step's predicted decrease.
    let mut untaken_decrease = 0.0;
    while iterations < MAX_ITERATIONS {
        iterations += 1;
        if !chol.factor(&normals[at].matrix, &active, lambda) {
            if lambda == 0.0 {
                lambda = 1e-9;
                continue;
            }
            return Err(SolveError::DegenerateGeometry { hdop: f64::MAX });
        }
        // The right-hand side of the model's own parameters (the superset's
        // others, accumulated for the score, take no part in the step).
        let rhs = ParamVec::from_fn(|i, _| if active[i] { normals[at].rhs[i] } else { 0.0 });
        let delta = chol.solve(&rhs);
        let mut candidate = theta + delta;
        candidate[ITN] = wrap_near_zero(candidate[ITN], candidate[IP]);
        if active[IR] && model.rate_prior.is_some() && candidate[IR].abs() > MAX_TURN_RATE_RAD_S {
            // Off into turns no vessel makes: over a short window the rate of
            // turn is weakly held, and such fits crawl along a curved valley
            // to the iteration cap. The caller falls back to a straight line.
            // (Not a fit without the antenna-rate prior: its rate of turn is
            // the window's own sample of the antenna rate, which a cut would
            // bias, and it is kept only when significant.)
            return Err(SolveError::NoConvergence { iterations });
        }
        // The step's length against POSITION_TOLERANCE_M, squared (libm's
        // `hypot` guards against overflows a step of metres cannot have).
        let short_step = delta[IX] * delta[IX] + delta[IY] * delta[IY]
            < POSITION_TOLERANCE_M * POSITION_TOLERANCE_M;
        // Gauss–Newton's predicted decrease of the cost (chi-square units).
        let predicted_decrease = delta.dot(&rhs);
        if lambda == 0.0 && predicted_decrease.abs() < COST_TOLERANCE {
            // The step moves the fit by under COST_TOLERANCE: take it without
            // another pass (the normal matrix is the same to that order).
            theta = candidate;
            cost = (cost - predicted_decrease).max(0.0);
            untaken_decrease = predicted_decrease;
            converged = true;
            // Undamped: the factor gives the covariance.
            factored_normal = true;
            break;
        }
        let next = 1 - at;
        evaluate_with(
            obs,
            excluded,
            &candidate,
            model,
            accumulate,
            &mut normals[next],
        );
        let c2 = normals[next].cost;
        if c2.is_finite() && c2 <= cost * (1.0 + 1e-12) + 1e-300 {
            theta = candidate;
            cost = c2;
            at = next;
            lambda = if lambda > 1e-6 { lambda * 0.1 } else { 0.0 };
            if short_step {
                converged = true;
                break;
            }
        } else {
            if short_step {
                // No downhill step left: we are at the minimum to rounding.
                converged = true;
                break;
            }
            lambda = if lambda == 0.0 { 1e-4 } else { lambda * 10.0 };
            if lambda > 1e12 {
                break;
            }
        }
    }
    if !converged {
        return Err(SolveError::NoConvergence { iterations });
    }
    // Inactive parameters come out with zero variance.
    let Normal {
        matrix: sup_normal,
        rhs: sup_rhs,
        ..
    } = &normals[at];
    if !factored_normal && !chol.factor(sup_normal, &active, 0.0) {
        return Err(SolveError::DegenerateGeometry { hdop: f64::MAX });
    }
    let cov = chol.inverse();
    let score = score_for.map(|_| {
        // The quadratic form of the superset's gradient is the model's own
        // parameters' part plus the extra parameters' pull once the model's are
        // fitted (the partitioned inverse). At the model's optimum the first is
        // ~0; when the last step was taken without a pass, the normal equations
        // are from before it, and the first is that step's predicted decrease.
        ActiveCholesky::new(sup_normal, &accumulate).map_or(f64::INFINITY, |c| {
            (sup_rhs.dot(&c.solve(sup_rhs)) - untaken_decrease).max(0.0)
        })
    });
    Ok(Fit {
        theta,
        cov,
        chi2: cost,
        iterations,
        score,
    })
}

/// `theta` with the motion the model does not estimate set to none: a fit holds
/// inactive parameters at their start values, so a static fit must not start
/// with a velocity.
fn without_inactive_motion(mut theta: ParamVec, model: Model) -> ParamVec {
    let active = model.active();
    for i in [IVX, IVY, IR] {
        if !active[i] {
            theta[i] = 0.0;
        }
    }
    theta
}

/// The start `theta` for `model`: one that holds the period holds `period_s`,
/// whatever period the start carries (a start from the hint carries the last
/// fit's beam period, which a turn changes). Every fit's start passes through
/// here ([`fit_with_integrity`]).
fn start_for(mut theta: ParamVec, model: Model, period_s: f64) -> ParamVec {
    if !model.active()[IP] {
        theta[IP] = period_s;
    }
    theta
}

fn start_theta(position: Vector2<f64>, velocity: Vector2<f64>, period_s: f64) -> ParamVec {
    ParamVec::from([
        position.x, position.y, velocity.x, velocity.y, 0.0, period_s, 0.0,
    ])
}

/// The starting point: the hint (at the last fit's period, where the model
/// estimates one) when its phase-matched residual cost over all hits is a few
/// sigma a hit, or is but for gross outliers that the screen then removes;
/// otherwise the cheapest of the hint and the closed-form fixes of up to two
/// trios of the newest rotation, the second tried only when the first is not a
/// few sigma either.
fn initial(window: &Window<'_>, period_s: f64, model: Model) -> Option<Start> {
    let obs = window.obs;
    let good_start = good_start_cost(obs);
    let mut best: Option<Start> = None;
    // The pass of a candidate that lost, reused for the next one.
    let mut spare: Option<PhasedPass> = None;
    let mut consider = |best: &mut Option<Start>,
                        pos: Vector2<f64>,
                        vel: Vector2<f64>,
                        rot: f64,
                        period_s: f64,
                        from_hint: bool| {
        let mut theta = start_theta(pos, vel, period_s);
        theta[IR] = rot;
        let start = Start::at(
            obs,
            without_inactive_motion(theta, model),
            from_hint,
            spare.take(),
        );
        if start.cost.is_finite() && best.as_ref().is_none_or(|b| start.cost < b.cost) {
            if let Some(old) = best.replace(start) {
                spare = old.pass;
            }
        } else {
            spare = start.pass;
        }
    };
    if let Some(Hint {
        position_m,
        velocity_mps,
        turn_rate_rad_s,
        period_s: hint_period_s,
    }) = window.hint
    {
        // The last fit's period, where this model estimates one and the
        // window's estimate has not moved away from it (a radar that changed
        // its speed).
        let start_period_s = hint_period_s
            .filter(|p| {
                model.active()[IP] && (p - period_s).abs() <= HINT_PERIOD_TOLERANCE * period_s
            })
            .unwrap_or(period_s);
        consider(
            &mut best,
            position_m,
            velocity_mps,
            turn_rate_rad_s,
            start_period_s,
            true,
        );
        // A hint whose residuals are a few sigma is start enough, and so is one
        // whose residuals are a few sigma but for gross outliers that the screen
        // will remove (a spurious hit): the trios see the same hits.
        if best
            .as_mut()
            .is_some_and(|b| b.cost <= good_start || b.rephase_without_gross_outliers(obs, model))
        {
            return best;
        }
    }
    let sweep = window.sweep();
    let n = sweep.len();
    if n >= 3 {
        // Trios spread evenly through the rotation see the vessel from the widest
        // angles; a second is tried when the first's residuals are not a few
        // sigma, more only when both fail.
        let third = n / 3;
        let mut tried = 0;
        for start in 0..n {
            let (i, j, k) = (start, (start + third) % n, (start + 2 * third) % n);
            if let Some((v, _)) = paper::trio_fix(&sweep[i], &sweep[j], &sweep[k], period_s) {
                consider(&mut best, v, Vector2::zeros(), 0.0, period_s, false);
                tried += 1;
                if tried == 2 || best.as_ref().is_some_and(|b| b.cost <= good_start) {
                    break;
                }
            }
        }
    }
    best
}

/// A starting point: the parameters with their best beam phase, the cost there
/// and the pass it came from. (A hint rephased without its gross outliers keeps
/// the cost of the whole window, at the pass's phase, so that the fit screens;
/// `fit` then does not reuse the pass, whose phase differs.)
struct Start {
    theta: ParamVec,
    cost: f64,
    pass: Option<PhasedPass>,
    /// Whether it is the previous fix's (rather than a closed-form trio's).
    from_hint: bool,
}

impl Start {
    /// The start at `theta`, in `buffer`'s storage when given one.
    fn at(
        obs: &[Observation],
        theta: ParamVec,
        from_hint: bool,
        buffer: Option<PhasedPass>,
    ) -> Self {
        let pass = PhasedPass::new(obs, &theta, buffer);
        Self {
            theta: pass.theta,
            cost: pass.cost,
            pass: Some(pass),
            from_hint,
        }
    }

    /// Whether the residuals, but for those the gross-outlier screen removes
    /// (and would accept removing), are a few sigma once the beam phase is
    /// fitted to the rest; if so the start takes that phase. The screen at the
    /// new phase must find the same hits gross, so that it removes exactly
    /// those. Its cost stays the whole window's, so the fit screens.
    fn rephase_without_gross_outliers(&mut self, obs: &[Observation], model: Model) -> bool {
        let Some(pass) = &self.pass else {
            return false;
        };
        let p = self.theta[IP];
        let gross_at = |tn: f64| -> Vec<usize> {
            pass.hits
                .iter()
                .zip(obs)
                .enumerate()
                .filter(|(_, (h, o))| {
                    wrap_near_zero(h.r0 - tn, p).abs() > gross_outlier_gate_s(p, o.sigma_s)
                })
                .map(|(i, _)| i)
                .collect()
        };
        let gross = gross_at(self.theta[ITN]);
        if gross.is_empty() || !screen_may_exclude(obs, &gross, gross.len(), model) {
            return false;
        }
        let left = obs.len() - gross.len();
        let rest = pass
            .hits
            .iter()
            .enumerate()
            .filter(|(i, _)| !gross.contains(i))
            .map(|(_, h)| (h.r0, h.w));
        let (tn_rest, cost_rest) = best_phase(rest, p);
        if cost_rest > GOOD_START_CHI2_PER_HIT * left as f64 || gross_at(tn_rest) != gross {
            return false;
        }
        self.theta[ITN] = tn_rest;
        true
    }
}

/// Restarts for windows whose first fit failed (the slow path, taken rarely): the
/// closed-form fixes of every trio of the newest rotation, best start cost first,
/// at most `MAX_RESTARTS` of them. A trio without a bad hit starts close to the
/// answer and has the lowest cost.
// Taken rarely: out of line, so that the common path's code stays small
// (the instruction cache; docs/performance.md, eighteenth session).
#[cold]
fn restart_candidates(window: &Window<'_>, period_s: f64) -> Vec<ParamVec> {
    let sweep = window.sweep();
    let n = sweep.len();
    let mut scored = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            for k in j + 1..n {
                if let Some((v, _)) = paper::trio_fix(&sweep[i], &sweep[j], &sweep[k], period_s) {
                    let mut theta = start_theta(v, Vector2::zeros(), period_s);
                    let (tn, cost) = phase_and_cost(window.obs, &theta);
                    theta[ITN] = tn;
                    if cost.is_finite() {
                        scored.push((cost, theta));
                    }
                }
            }
        }
    }
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
    scored
        .into_iter()
        .take(MAX_RESTARTS)
        .map(|(_, t)| t)
        .collect()
}

/// Studentised squared residual of every used hit; the largest is the suspect.
fn worst_hit(obs: &[Observation], excluded: &[usize], fit: &Fit, model: Model) -> Option<usize> {
    let active = model.active();
    let mut worst: Option<(f64, usize)> = None;
    for (i, o) in obs.iter().enumerate() {
        if excluded.contains(&i) {
            continue;
        }
        let (r, mut g) = residual_and_gradient(o, &fit.theta);
        for (a, on) in active.iter().enumerate() {
            if !on {
                g[a] = 0.0;
            }
        }
        let g = ParamVec::from(g);
        let w = 1.0 / (o.sigma_s * o.sigma_s);
        let leverage = (w * (g.transpose() * fit.cov * g)[(0, 0)]).clamp(0.0, 0.999_999);
        let score = w * r * r / (1.0 - leverage);
        if worst.is_none_or(|(s, _)| score > s) {
            worst = Some((score, i));
        }
    }
    worst.map(|(_, i)| i)
}

fn kept_sensors(obs: &[Observation], excluded: &[usize]) -> usize {
    let mut n = 0;
    for (i, o) in obs.iter().enumerate() {
        if excluded.contains(&i) {
            continue;
        }
        let seen = obs[..i]
            .iter()
            .enumerate()
            .any(|(j, p)| p.sensor == o.sensor && !excluded.contains(&j));
        if !seen {
            n += 1;
        }
    }
    n
}

/// Excludes hits whose residual at the starting point is a sizeable fraction of a
/// rotation: a spurious detection, or a hit from another radar. A start a few
/// metres off gives residuals of milliseconds; these are tens of milliseconds and
/// more, and would drag Gauss–Newton out of its basin before the chi-square test
/// could see them. When more than a sixth of the hits look gross, or too few
/// would be left to check the rest, the start is to blame, not the hits: the
/// screen then fails and the caller tries another start.
// Taken only for windows whose start is not clean (one in twelve of the
// benchmark's): out of line, so that the common path's code stays small (the
// instruction cache; docs/performance.md, eighteenth session).
#[cold]
fn screen_gross_outliers(
    obs: &[Observation],
    theta0: &ParamVec,
    model: Model,
    excluded: &mut Vec<usize>,
) -> Result<(), SolveError> {
    let before = excluded.len();
    for (i, o) in obs.iter().enumerate() {
        let (r, _) = residual_and_gradient(o, theta0);
        if r.abs() > gross_outlier_gate_s(theta0[IP], o.sigma_s) && !excluded.contains(&i) {
            excluded.push(i);
        }
    }
    let gross = excluded.len() - before;
    if gross == 0 {
        return Ok(());
    }
    if !screen_may_exclude(obs, excluded, gross, model) {
        excluded.truncate(before);
        return Err(SolveError::NoConvergence { iterations: 0 });
    }
    Ok(())
}

/// The residual (s) past which a hit is a gross outlier, for the period
/// `period_s` and the hit's timing sigma `sigma_s`.
fn gross_outlier_gate_s(period_s: f64, sigma_s: f64) -> f64 {
    (GROSS_OUTLIER_SHARE * period_s).max(GROSS_OUTLIER_SIGMAS * sigma_s)
}

/// Whether the screen may leave out `excluded`, of which `gross` are its own:
/// not when more than one hit in [`GROSS_OUTLIERS_AT_MOST_ONE_IN`] looks gross,
/// or too few would be left to check the rest (then the start is to blame, not
/// the hits).
fn screen_may_exclude(obs: &[Observation], excluded: &[usize], gross: usize, model: Model) -> bool {
    let left = obs.len() - excluded.len();
    GROSS_OUTLIERS_AT_MOST_ONE_IN * gross <= obs.len()
        && left > model.unknowns()
        && kept_sensors(obs, excluded) >= 3
}

/// Fits `model` from `theta0`, then tests the residuals and excludes the worst hit
/// until they are consistent. `screen` first removes gross outliers at `theta0`;
/// a start that is a converged fit, or whose residuals are all small, has none. Exclusion is per sensor: every excluded hit must come
/// from the same sensor (a sensor with a clock fault or a spoofed feed spoils each
/// of its hits), at most `max_exclusions` of them. Residuals that need hits of two
/// sensors removed mean the model does not fit the window (the vessel changed its
/// rate of turn, say), and the window is reported, not patched.
fn fit_with_integrity(
    window: &Window<'_>,
    theta0: ParamVec,
    model: Model,
    cfg: &SolverConfig,
    excluded: &mut Vec<usize>,
    screen: bool,
    start: Option<&PhasedPass>,
) -> Result<Fit, Failed> {
    let obs = window.obs;
    // A model that holds the period holds the window's (then known) one, from
    // whatever start: a start from the hint may carry the last turn fit's beam
    // period, as the straight-line fallback of a failed turn fit does.
    let theta0 = start_for(theta0, model, window.period_s);
    if screen {
        screen_gross_outliers(obs, &theta0, model, excluded).map_err(Failed::before_fit)?;
    }
    // A static fit carries the score test for a velocity at no extra pass.
    let score_for =
        (model.motion == FitMotion::Static).then(|| model.with_motion(FitMotion::ConstantVelocity));
    let screened = !excluded.is_empty();
    let first = fit(obs, excluded, theta0, model, score_for, start).map_err(Failed::before_fit)?;
    let converged_at_m = position_of(&first.theta);
    exclude_until_consistent(obs, first, model, score_for, cfg, excluded).map_err(|error| Failed {
        error,
        converged_at_m: Some(converged_at_m),
        screened,
    })
}

/// The integrity loop of [`fit_with_integrity`] from its first fit `current`.
fn exclude_until_consistent(
    obs: &[Observation],
    mut current: Fit,
    model: Model,
    score_for: Option<Model>,
    cfg: &SolverConfig,
    excluded: &mut Vec<usize>,
) -> Result<Fit, SolveError> {
    let screened = excluded.len();
    loop {
        let m = obs.len() - excluded.len() + model.pseudo_observations();
        let n = model.unknowns();
        if m <= n {
            return Ok(current); // exactly determined: nothing to test
        }
        let dof = u32::try_from(m - n).unwrap_or(u32::MAX);
        let threshold = cfg.integrity_thresholds.threshold(dof);
        let failure = || SolveError::IntegrityFailure {
            chi2: current.chi2,
            threshold,
            excluded: excluded.len(),
        };
        if current.chi2 <= threshold {
            // What was excluded must leave enough redundancy to trust the rest.
            if !excluded.is_empty() && dof < MIN_DOF_AFTER_EXCLUSION {
                return Err(failure());
            }
            return Ok(current);
        }
        let failure = SolveError::IntegrityFailure {
            chi2: current.chi2,
            threshold,
            excluded: excluded.len(),
        };
        let raim = &excluded[screened..];
        if raim.len() >= cfg.max_exclusions as usize || m - 1 <= n {
            return Err(failure);
        }
        let Some(i) = worst_hit(obs, excluded, &current, model) else {
            return Err(failure);
        };
        if raim
            .first()
            .is_some_and(|&j| obs[j].sensor != obs[i].sensor)
        {
            return Err(failure);
        }
        excluded.push(i);
        if kept_sensors(obs, excluded) < 3 {
            excluded.pop();
            return Err(failure);
        }
        current = fit(obs, excluded, current.theta, model, score_for, None)?;
    }
}

/// How many sensors of the window were hit more than once.
fn repeated_sensors(obs: &[Observation]) -> usize {
    obs.len() - distinct_sensors(obs)
}

/// The motion model the first fit uses: the configured one when the window can
/// show motion (two sensors seen twice, a spare hit beyond the unknowns), and in
/// `auto` mode a static fit only when the vessel held still at its previous fix (a
/// rate of turn is never fitted first: at zero velocity it has no effect).
fn choose_first_model(window: &Window<'_>, cfg: &SolverConfig) -> Model {
    let base = Model {
        motion: FitMotion::Static,
        period_known: window.period_known,
        rate_prior: window.antenna_rate,
    };
    let cv = base.with_motion(FitMotion::ConstantVelocity);
    if !motion_observable(window.obs, cv) {
        return base;
    }
    let hint_moving = window
        .hint
        .is_some_and(|h| h.velocity_mps.norm() > HINT_MOVING_MPS);
    let ct = base.with_motion(FitMotion::ConstantTurn);
    if matches!(cfg.motion, MotionModel::Auto | MotionModel::ConstantTurn)
        && hint_moving
        && window.antenna_rate.is_some()
        && obs_exceed(window.obs, ct)
    {
        // With the antenna rate known the turn is pinned by the beam rate and
        // costs little precision: fit it at once, not through the
        // constant-velocity model.
        return ct;
    }
    match cfg.motion {
        MotionModel::Static => base,
        MotionModel::ConstantVelocity | MotionModel::ConstantTurn => cv,
        // With no previous fix, motion is the safer guess: a static fit of a
        // moving vessel can pass its residual test on a short window.
        MotionModel::Auto if hint_moving || window.hint.is_none() => cv,
        MotionModel::Auto => base,
    }
}

fn motion_observable(obs: &[Observation], model: Model) -> bool {
    repeated_sensors(obs) >= 2 && obs_exceed(obs, model)
}

fn obs_exceed(obs: &[Observation], model: Model) -> bool {
    obs.len() > model.unknowns()
}

/// Rao's score statistic for a velocity at a static solution: chi-square with two
/// degrees of freedom when the vessel holds still. The fit computes it on its way
/// (otherwise it costs one pass), where the equivalent Wald test would cost a
/// whole fit.
fn velocity_score(obs: &[Observation], excluded: &[usize], fit: &Fit, cv: Model) -> f64 {
    fit.score.unwrap_or_else(|| {
        let Normal { matrix, rhs, .. } = evaluate(obs, excluded, &fit.theta, cv);
        ActiveCholesky::new(&matrix, &cv.active())
            .map_or(f64::INFINITY, |c| rhs.dot(&c.solve(&rhs)))
    })
}

/// The static fit of a window from its constant-velocity fit `moving`, without
/// a refit, when that velocity is not significant: the static estimate is the
/// straight-line one conditioned on a zero velocity, `theta_a - S_av S_vv^-1 v`,
/// with covariance `S_aa - S_av S_vv^-1 S_va` and cost `chi2 + v' S_vv^-1 v` (`S`
/// the straight-line covariance, `v` its velocity). That is exact for a linear
/// model; here the step is about three sigma at most (the velocity failed its
/// significance test, chi-square(2) at 1 %) and the hit model is nearly linear
/// over it, so it differs from the refit by a small fraction of a sigma
/// (tested). `None` when the refit should decide instead: hits were excluded,
/// or the static residuals fail the integrity test.
fn held_still(moving: &Attempt, still: Model, hits: usize, cfg: &SolverConfig) -> Option<Attempt> {
    if !moving.excluded.is_empty() {
        return None;
    }
    let fit = &moving.fit;
    let s_vv = fit.cov.fixed_view::<2, 2>(IVX, IVX).into_owned();
    let s_vv_inv = s_vv.try_inverse()?;
    let v = Vector2::new(fit.theta[IVX], fit.theta[IVY]);
    let pull = s_vv_inv * v;
    // Cross-covariance of every parameter with the velocity, and the gain.
    let s_av = fit.cov.fixed_view::<NP, 2>(0, IVX).into_owned();
    let gain = s_av * s_vv_inv;
    let mut theta = without_inactive_motion(fit.theta - s_av * pull, still);
    let mut cov = fit.cov - gain * s_av.transpose();
    theta[ITN] = wrap_near_zero(theta[ITN], theta[IP]);
    for i in [IVX, IVY] {
        for j in 0..NP {
            cov[(i, j)] = 0.0;
            cov[(j, i)] = 0.0;
        }
    }
    let chi2 = fit.chi2 + v.dot(&pull);
    let dof = (hits + still.pseudo_observations()).checked_sub(still.unknowns())?;
    let threshold = cfg
        .integrity_thresholds
        .threshold(u32::try_from(dof).unwrap_or(u32::MAX));
    (dof > 0 && chi2 <= threshold && theta.iter().all(|x| x.is_finite())).then(|| Attempt {
        fit: Fit {
            theta,
            cov,
            chi2,
            // The straight-line fit's: the static one took none of its own.
            iterations: fit.iterations,
            score: None,
        },
        model: still,
        excluded: Vec::new(),
    })
}

/// Whether `count` (1 or 2) parameters from `first` differ from zero by more than
/// `threshold` in the chi-square sense.
fn significant(fit: &Fit, first: usize, count: usize, threshold: f64) -> bool {
    if count == 1 {
        let var = fit.cov[(first, first)];
        return !(var > 0.0) || fit.theta[first].powi(2) / var > threshold;
    }
    let v = Vector2::new(fit.theta[first], fit.theta[first + 1]);
    let c = fit.cov.fixed_view::<2, 2>(first, first).into_owned();
    c.try_inverse()
        .is_none_or(|inv| (v.transpose() * inv * v)[(0, 0)] > threshold)
}

/// Why an [`Attempt`] failed, where its first fit had converged when the
/// integrity test then rejected it, and whether the gross-outlier screen at the
/// start had removed hits (then the outcome depends on the start).
#[derive(Debug, Clone)]
struct Failed {
    error: SolveError,
    converged_at_m: Option<Vector2<f64>>,
    screened: bool,
}

impl Failed {
    fn before_fit(error: SolveError) -> Self {
        Self {
            error,
            converged_at_m: None,
            screened: false,
        }
    }

    /// Whether the residuals were consistent after the exclusion and only too
    /// few hits were left to trust them: another start cannot add hits.
    fn short_of_redundancy(&self) -> bool {
        matches!(self.error, SolveError::IntegrityFailure { chi2, threshold, .. } if chi2 <= threshold)
    }
}

/// A failed fit that converged closer than this (metres) to the previous fix's
/// prediction is in the vessel's basin: restarts from the trios cannot mend it.
const SAME_BASIN_M: f64 = 5.0;
/// Two minima closer than this (metres) are the same one.
const SAME_MINIMUM_M: f64 = 1e-3;

/// The start cost (a chi-square) at or under which a start is clean: residuals
/// of a few sigma, [`GOOD_START_CHI2_PER_HIT`] a hit.
fn good_start_cost(obs: &[Observation]) -> f64 {
    GOOD_START_CHI2_PER_HIT * obs.len() as f64
}

fn position_of(theta: &ParamVec) -> Vector2<f64> {
    Vector2::new(theta[IX], theta[IY])
}

/// A fit together with the model it used and the hits it left out.
#[derive(Debug, Clone)]
struct Attempt {
    fit: Fit,
    model: Model,
    excluded: Vec<usize>,
}

impl Attempt {
    /// Fits `model` from `theta`, keeping `excluded` as the starting exclusions.
    fn run(
        window: &Window<'_>,
        theta: ParamVec,
        model: Model,
        cfg: &SolverConfig,
        excluded: Vec<usize>,
        screen: bool,
    ) -> Result<Self, Failed> {
        Self::run_from(window, theta, model, cfg, excluded, screen, None)
    }

    /// [`Attempt::run`] reusing the start's pass over the hits.
    fn run_from(
        window: &Window<'_>,
        theta: ParamVec,
        model: Model,
        cfg: &SolverConfig,
        mut excluded: Vec<usize>,
        screen: bool,
        start: Option<&PhasedPass>,
    ) -> Result<Self, Failed> {
        let fit = fit_with_integrity(window, theta, model, cfg, &mut excluded, screen, start)?;
        Ok(Self {
            fit,
            model,
            excluded,
        })
    }

    /// The same window refitted with another model from this fit's solution.
    fn refit(
        &self,
        window: &Window<'_>,
        theta: ParamVec,
        model: Model,
        cfg: &SolverConfig,
    ) -> Option<Self> {
        Self::run(window, theta, model, cfg, self.excluded.clone(), false).ok()
    }
}

/// Solves a window by weighted least squares.
pub fn solve(window: &Window<'_>, cfg: &SolverConfig) -> Result<Solution, SolveError> {
    let obs = window.obs;
    let got = distinct_sensors(obs);
    if got < 3 {
        return Err(SolveError::TooFewSensors { needed: 3, got });
    }
    // An unknown period needs a sensor seen twice; otherwise hold the estimate.
    let period_known = window.period_known || repeated_sensors(obs) == 0;
    let window = Window {
        period_known,
        ..*window
    };
    let period_s = if window.period_known {
        window.period_s
    } else {
        period_from_window(obs, window.period_s)
    };
    let model = choose_first_model(&window, cfg);
    if obs.len() < model.unknowns() {
        return Err(SolveError::TooFewSensors { needed: 3, got });
    }
    let start = initial(&window, period_s, model)
        .ok_or(SolveError::DegenerateGeometry { hdop: f64::MAX })?;
    let theta0 = start.theta;
    let clean_start = start.cost <= good_start_cost(obs);
    let first = first_fit(&window, cfg, model, &start, clean_start, period_s)
        .map_err(|e| explain_failure(&window, &theta0, period_s, cfg, e))?;
    let (best, sample) = refine_motion(&window, cfg, first);
    finish(&window, best.fit, best.model, best.excluded, sample, cfg)
}

/// The first fit that stands, trying in turn: the chosen model from the start;
/// for a failed quick turn fit, the straight-line model; from a trio start that
/// was not clean, the best trio restarts (unless the failure shows that no start
/// can help); for a failed straight-line fit with the antenna rate known, the
/// turn model; and in `auto` mode, motion when a static fit fails or its score
/// test finds a velocity.
fn first_fit(
    window: &Window<'_>,
    cfg: &SolverConfig,
    mut model: Model,
    start: &Start,
    clean_start: bool,
    period_s: f64,
) -> Result<Attempt, SolveError> {
    let obs = window.obs;
    let theta0 = start.theta;
    let screen = !clean_start;
    let first_motion = model.motion;
    let mut result = Attempt::run_from(
        window,
        theta0,
        model,
        cfg,
        Vec::new(),
        screen,
        start.pass.as_ref(),
    );
    if result.is_err() && model.motion == FitMotion::ConstantTurn {
        model = model.with_motion(FitMotion::ConstantVelocity);
        result = Attempt::run(window, theta0, model, cfg, Vec::new(), screen);
    }
    // Whether another start might do better. Not when the fit converged next
    // to the previous fix's prediction (the vessel's basin), nor when only
    // too few hits were left after a consistent exclusion (no start adds hits);
    // unless the screen at this start removed hits, which another start may keep.
    let start_to_blame = |f: &Failed| {
        let near_hint = f
            .converged_at_m
            .zip(window.hint)
            .is_some_and(|(m, h)| (m - h.position_m).norm() < SAME_BASIN_M);
        f.screened || (!near_hint && !f.short_of_redundancy())
    };
    if result.as_ref().err().is_some_and(start_to_blame) && !clean_start && !start.from_hint {
        // A trio start may have been in the wrong basin. (From a clean start the
        // failure is the data's, and restarts cannot mend it; nor from the
        // previous fix, whose basin is the vessel's: its start is not clean
        // because of the window's hits, a manoeuvre or a spurious one, and the
        // trios of the same hits are no better; on the daemon's benchmark fleet 5
        // of 21,000 such restarts gave a fix.) The start itself is not tried
        // again: `model` has already run from it (directly, or as the fallback
        // of a turn fit). A restart that screened no hits and converged to a
        // minimum already found and rejected ends the restarts: two starts
        // agreeing on the minimum put the blame on the window's hits.
        let tried = Some(theta0);
        let mut rejected: Vec<Vector2<f64>> = result
            .as_ref()
            .err()
            .filter(|f| !f.screened)
            .and_then(|f| f.converged_at_m)
            .into_iter()
            .collect();
        for theta in restart_candidates(window, period_s)
            .into_iter()
            .filter(|t| Some(*t) != tried)
        {
            match Attempt::run(window, theta, model, cfg, Vec::new(), true) {
                Ok(a) => {
                    result = Ok(a);
                    break;
                }
                Err(f) => {
                    let Some(at_m) = f.converged_at_m.filter(|_| !f.screened) else {
                        continue;
                    };
                    if rejected.iter().any(|m| (m - at_m).norm() < SAME_MINIMUM_M) {
                        break;
                    }
                    rejected.push(at_m);
                }
            }
        }
    }
    if result.is_err()
        && model.motion == FitMotion::ConstantVelocity
        && model.rate_prior.is_some()
        && first_motion != FitMotion::ConstantTurn
    {
        // A vessel that changes heading fast enough defeats the straight-line
        // model; with the antenna rate known, the turn model can still fit.
        // (Not when the first attempt was that very fit.)
        let ct = model.with_motion(FitMotion::ConstantTurn);
        if let Ok(a) = Attempt::run(window, theta0, ct, cfg, Vec::new(), screen) {
            result = Ok(a);
        }
    }
    if cfg.motion == MotionModel::Auto && model.motion == FitMotion::Static {
        let cv = model.with_motion(FitMotion::ConstantVelocity);
        let moving = motion_observable(obs, cv)
            && result.as_ref().map_or(true, |a| {
                velocity_score(obs, &a.excluded, &a.fit, cv) > VELOCITY_SIGNIFICANCE_CHI2
            });
        if moving {
            let (start, screen) = result
                .as_ref()
                .map_or((theta0, screen), |a| (a.fit.theta, false));
            if let Ok(a) = Attempt::run(window, start, cv, cfg, Vec::new(), screen) {
                result = Ok(a);
            }
        }
    }
    result.map_err(|f| f.error)
}

/// After the first fit: a moving vessel gets a rate of turn (pinned by the
/// antenna-rate prior when there is one, kept only if significant when not); a
/// velocity the data do not need is dropped. Also collects this window's own
/// evidence on the antenna rate when the pipeline asks for it.
fn refine_motion(
    window: &Window<'_>,
    cfg: &SolverConfig,
    first: Attempt,
) -> (Attempt, Option<(f64, f64)>) {
    let obs = window.obs;
    let mut best = first;
    let mut sample = None;
    let free_of_prior = |m: Model| Model {
        rate_prior: None,
        ..m
    };
    match best.model.motion {
        FitMotion::ConstantVelocity => {
            let moving = significant(&best.fit, IVX, 2, VELOCITY_SIGNIFICANCE_CHI2);
            let turn = best.model.with_motion(FitMotion::ConstantTurn);
            let turn_wanted = match cfg.motion {
                MotionModel::ConstantTurn => true,
                MotionModel::Auto => moving,
                _ => false,
            };
            if turn_wanted && obs.len() > turn.unknowns() {
                // What this window alone says of the turn, when the pipeline asks
                // or nothing else pins the turn.
                let free = (window.want_antenna_sample || turn.rate_prior.is_none())
                    .then(|| best.refit(window, best.fit.theta, free_of_prior(turn), cfg))
                    .flatten();
                if window.want_antenna_sample {
                    sample = free
                        .as_ref()
                        .and_then(|a| antenna_rate_sample(&a.fit, obs.len() - a.excluded.len()));
                }
                if turn.rate_prior.is_some() {
                    let start = free.as_ref().map_or(best.fit.theta, |a| a.fit.theta);
                    if let Some(a) = best.refit(window, start, turn, cfg) {
                        best = a;
                    }
                } else if let Some(a) = free {
                    if cfg.motion == MotionModel::ConstantTurn
                        || significant(&a.fit, IR, 1, TURN_SIGNIFICANCE_CHI2)
                    {
                        best = a;
                    }
                }
            } else if cfg.motion == MotionModel::Auto && !moving {
                // A velocity the data do not need only adds variance: hold still.
                let still = best.model.with_motion(FitMotion::Static);
                // (`fit` starts the static model with the velocity set to none.)
                if let Some(a) = held_still(&best, still, obs.len(), cfg)
                    .or_else(|| best.refit(window, best.fit.theta, still, cfg))
                {
                    best = a;
                }
            }
        }
        FitMotion::ConstantTurn if window.want_antenna_sample => {
            sample = best.model.rate_prior.map_or_else(
                || antenna_rate_sample(&best.fit, obs.len() - best.excluded.len()),
                |prior| {
                    antenna_rate_sample_without_prior(
                        &best.fit,
                        prior,
                        obs.len() - best.excluded.len(),
                    )
                },
            );
        }
        FitMotion::Static | FitMotion::ConstantTurn | FitMotion::Snapshot => {}
    }
    if best.model.motion == FitMotion::Static
        && window.want_antenna_sample
        && cfg.motion == MotionModel::Auto
        && motion_observable(obs, best.model.with_motion(FitMotion::ConstantVelocity))
    {
        // A vessel shown to hold still does not turn: its beam rate is the
        // antenna's. (A static fit of a window too short to show motion says
        // nothing of the sort.)
        sample = antenna_rate_sample(&best.fit, obs.len() - best.excluded.len());
    }
    (best, sample)
}

/// Why no start converged: near a singular geometry (collinear sensors, a danger
/// circle) the information at the starting point is nearly singular, and that is
/// the answer to give; otherwise the fit's own error stands.
// Taken rarely: out of line, so that the common path's code stays small
// (the instruction cache; docs/performance.md, eighteenth session).
#[cold]
fn explain_failure(
    window: &Window<'_>,
    theta0: &ParamVec,
    period_s: f64,
    cfg: &SolverConfig,
    error: SolveError,
) -> SolveError {
    let position = position_of(theta0);
    let model = Model {
        motion: FitMotion::Static,
        period_known: window.period_known,
        rate_prior: None,
    };
    let hdop = crlb(window.obs, position, Vector2::zeros(), period_s, model)
        .map_or(f64::MAX, |c| {
            drms(&c) / bearing_error_scale_m(window.obs, position, period_s)
        });
    if !(hdop <= cfg.max_hdop) {
        SolveError::DegenerateGeometry {
            hdop: if hdop.is_finite() { hdop } else { f64::MAX },
        }
    } else {
        error
    }
}

/// The antenna rate (rad/s) implied by a fit without a rate prior, and its
/// variance: `2 pi / P - r`. Successive windows share most of their hits, so the
/// variance is scaled up by the hits in the window: the samples of one window's
/// worth of fixes then carry the information of one window, not of each.
fn antenna_rate_sample(fit: &Fit, hits: usize) -> Option<(f64, f64)> {
    let p = fit.theta[IP];
    let dp = -TAU / (p * p);
    let var = dp * dp * fit.cov[(IP, IP)] + fit.cov[(IR, IR)] + 2.0 * dp * fit.cov[(IP, IR)];
    (fit.cov[(IP, IP)] > 0.0 && var > 0.0).then(|| (TAU / p - fit.theta[IR], var * hits as f64))
}

/// [`antenna_rate_sample`] of the fit the window would give without the rate
/// prior, from the fit with it, with no second fit: the prior is the
/// pseudo-observation `h = r - (2 pi / P - a) = 0` of weight `w`, so the data
/// alone give `2 pi / P - r` the variance `V = q / (1 - w q)` (`q` the variance
/// of `h` under the prior fit; Sherman–Morrison) and, one Gauss–Newton step from
/// the prior fit's optimum, the value `a - h (1 + w V)`. The refit it replaces
/// iterates that step to convergence; the difference is of second order in a
/// correction that is itself small against the sample's spread.
fn antenna_rate_sample_without_prior(
    fit: &Fit,
    prior: RatePrior,
    hits: usize,
) -> Option<(f64, f64)> {
    let p = fit.theta[IP];
    let gp = TAU / (p * p);
    let q = gp * gp * fit.cov[(IP, IP)] + fit.cov[(IR, IR)] + 2.0 * gp * fit.cov[(IP, IR)];
    let w = 1.0 / (prior.sigma_rad_s * prior.sigma_rad_s);
    let data_share = 1.0 - w * q;
    // A window that says (next to) nothing of the turn gives no sample.
    if !(q > 0.0 && data_share > 1e-9) {
        return None;
    }
    let var = q / data_share;
    let h = fit.theta[IR] - (TAU / p - prior.rate_rad_s);
    let rate = prior.rate_rad_s - h * (1.0 + w * var);
    rate.is_finite().then_some((rate, var * hits as f64))
}

fn finish(
    window: &Window<'_>,
    fit: Fit,
    model: Model,
    excluded: Vec<usize>,
    antenna_rate_sample: Option<(f64, f64)>,
    cfg: &SolverConfig,
) -> Result<Solution, SolveError> {
    let position = position_of(&fit.theta);
    let cov = fit.cov.fixed_view::<2, 2>(IX, IX).into_owned();
    let period_s = fit.theta[IP];
    let d = drms(&cov);
    let used = || {
        window
            .obs
            .iter()
            .enumerate()
            .filter(|(i, _)| !excluded.contains(i))
            .map(|(_, o)| o)
    };
    let hdop = d / super::bearing_error_scale_m_of(used(), position, period_s);
    check_limits(d, hdop, cfg)?;
    let m = used().count();
    let dof = u32::try_from((m + model.pseudo_observations()).saturating_sub(model.unknowns()))
        .unwrap_or(u32::MAX);
    Ok(Solution {
        method: Method::Wls,
        motion: model.motion,
        position_m: position,
        covariance_m2: cov,
        velocity: (model.motion != FitMotion::Static).then(|| {
            (
                Vector2::new(fit.theta[IVX], fit.theta[IVY]),
                fit.cov.fixed_view::<2, 2>(IVX, IVX).into_owned(),
            )
        }),
        period_s,
        period_sigma_s: (!model.period_known).then(|| fit.cov[(IP, IP)].max(0.0).sqrt()),
        turn_rate_rad_s: (model.motion == FitMotion::ConstantTurn).then_some(fit.theta[IR]),
        antenna_rate_sample,
        hdop,
        chi2: Some(fit.chi2),
        dof,
        used: 0..window.obs.len(),
        excluded,
        iterations: fit.iterations,
    })
}

/// The Cramér–Rao bound on the position (m^2) for the window's hits, were the
/// vessel at `position_m` moving at `velocity_mps`, under `model`: the position
/// block of the inverse Fisher information `(J^T W J)^-1` at the truth. `None` when
/// the information is singular.
#[must_use]
pub fn crlb(
    obs: &[Observation],
    position_m: Vector2<f64>,
    velocity_mps: Vector2<f64>,
    period_s: f64,
    model: Model,
) -> Option<Matrix2<f64>> {
    let mut theta = start_theta(position_m, velocity_mps, period_s);
    theta[ITN] = phase_for(obs, &theta);
    let normal = evaluate(obs, &[], &theta, model).matrix;
    let inv = ActiveCholesky::new(&normal, &model.active())?.inverse();
    let block = inv.fixed_view::<2, 2>(IX, IX).into_owned();
    block.iter().all(|x| x.is_finite()).then_some(block)
}

/// Noiseless observations of a static vessel at `position_m` over `rotations`
/// rotations (beam north at t = 0), for the bound of a geometry without a window.
#[must_use]
pub fn synthetic_observations(
    sensors_m: &[Vector2<f64>],
    sigma_s: &[f64],
    position_m: Vector2<f64>,
    period_s: f64,
    rotations: u32,
) -> Vec<Observation> {
    let mut obs = Vec::with_capacity(sensors_m.len() * rotations as usize);
    for r in 0..rotations {
        for (i, (s, sigma)) in sensors_m.iter().zip(sigma_s).enumerate() {
            let u = super::geometry::wrap_angle(bearing(position_m, *s)) / TAU;
            obs.push(Observation {
                sensor: crate::model::SensorIndex(u16::try_from(i).unwrap_or(u16::MAX)),
                pos_m: *s,
                t_s: period_s * (u + f64::from(r)),
                sigma_s: *sigma,
            });
        }
    }
    obs.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    obs
}

/// The Cramér–Rao bound (m^2) for a static vessel at `position_m` seen by every
/// sensor over `rotations` rotations, the period estimated unless `period_known`.
#[must_use]
pub fn crlb_for_geometry(
    sensors_m: &[Vector2<f64>],
    sigma_s: &[f64],
    position_m: Vector2<f64>,
    period_s: f64,
    rotations: u32,
    period_known: bool,
) -> Option<Matrix2<f64>> {
    let obs = synthetic_observations(sensors_m, sigma_s, position_m, period_s, rotations);
    let model = Model {
        motion: FitMotion::Static,
        period_known: period_known || rotations < 2,
        rate_prior: None,
    };
    crlb(&obs, position_m, Vector2::zeros(), period_s, model)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluate;
    use crate::sim::track::Track;

    /// The normal equations of `obs` at `theta` summed one hit at a time, in
    /// the plainest form: `sum w g g^T`, `sum w g r`, `sum w r^2`.
    fn normal_one_hit_at_a_time(
        obs: &[Observation],
        excluded: &[usize],
        theta: &ParamVec,
        active: [bool; NP],
    ) -> Normal {
        let mut n = Normal::zeros();
        for (i, o) in obs.iter().enumerate() {
            if excluded.contains(&i) {
                continue;
            }
            let (r, g) = residual_and_gradient(o, theta);
            let g = ParamVec::from_fn(|a, _| if active[a] { g[a] } else { 0.0 });
            let w = 1.0 / (o.sigma_s * o.sigma_s);
            n.cost += w * r * r;
            n.rhs += g * (w * r);
            n.matrix += g * g.transpose() * w;
        }
        n
    }

    /// Three rotations of four sensors with unequal sigmas, and parameters off
    /// the solution, moving and turning, so that every residual and gradient
    /// entry is non-zero.
    fn hits_and_parameters_off_the_solution() -> (Vec<Observation>, ParamVec) {
        let sensors: Vec<Vector2<f64>> =
            [(0.0, 0.0), (900.0, 40.0), (420.0, 1300.0), (-300.0, 700.0)]
                .iter()
                .map(|&(x, y)| Vector2::new(x, y))
                .collect();
        let sigmas = [1e-4, 2e-4, 1e-4, 5e-5];
        let obs = synthetic_observations(&sensors, &sigmas, Vector2::new(350.0, 520.0), 2.4, 3);
        let mut theta = start_theta(Vector2::new(340.0, 530.0), Vector2::new(1.5, -2.0), 2.41);
        theta[ITN] = 0.003;
        theta[IR] = 0.01;
        (obs, theta)
    }

    #[test]
    fn the_normal_equations_summed_in_lanes_are_those_summed_hit_by_hit() {
        let (all, theta) = hits_and_parameters_off_the_solution();
        let turning = Model {
            motion: FitMotion::ConstantTurn,
            period_known: false,
            rate_prior: None,
        };
        let still = Model {
            motion: FitMotion::Static,
            period_known: true,
            rate_prior: None,
        };
        // Every fill of the last block, with and without exclusions, and with
        // the rate of turn's row (summed over all seven) and without it.
        for model in [turning, still] {
            for len in 1..=all.len() {
                for excluded in [vec![], vec![0], vec![1, len / 2]] {
                    let obs = &all[..len];
                    let mut got = Normal::zeros();
                    evaluate_with(obs, &excluded, &theta, model, model.active(), &mut got);
                    let want = normal_one_hit_at_a_time(obs, &excluded, &theta, model.active());
                    let close = |a: f64, b: f64, scale: f64| (a - b).abs() <= 1e-12 * scale;
                    assert!(close(got.cost, want.cost, want.cost), "{len} {excluded:?}");
                    let scale = want.matrix.abs().max();
                    for (g, w) in got.matrix.iter().zip(want.matrix.iter()) {
                        assert!(close(*g, *w, scale), "{len} {excluded:?}: {g} vs {w}");
                    }
                    let scale = want.rhs.abs().max();
                    for (g, w) in got.rhs.iter().zip(want.rhs.iter()) {
                        assert!(close(*g, *w, scale), "{len} {excluded:?}: {g} vs {w}");
                    }
                }
            }
        }
    }

    #[test]
    fn each_lane_of_a_quad_is_its_hit_alone_to_the_bit() {
        let (obs, theta) = hits_and_parameters_off_the_solution();
        for four in obs.windows(LANES) {
            let q = Quad::at(&std::array::from_fn(|l| &four[l]), &theta);
            for (l, o) in four.iter().enumerate() {
                let (r, g) = residual_and_gradient(o, &theta);
                assert_eq!(q.r[l].to_bits(), r.to_bits(), "lane {l}");
                assert_eq!(q.w[l].to_bits(), (1.0 / (o.sigma_s * o.sigma_s)).to_bits());
                for (a, g) in g.iter().enumerate() {
                    assert_eq!(q.g[a][l].to_bits(), g.to_bits(), "lane {l}, parameter {a}");
                }
            }
        }
    }

    #[test]
    fn the_portable_rounding_rounds_half_to_even_as_the_standard_library_does() {
        let two_51 = 2_251_799_813_685_248.0_f64;
        let two_52 = 2.0 * two_51;
        let mut xs = vec![
            0.0,
            -0.3,
            0.5,
            1.5,
            2.5,
            -0.5,
            -1.5,
            -2.5,
            0.499_999_999_999_999_94,
            1e-300,
            -3.7,
            123_456.5,
            // Where a trick with a fixed offset of 1.5 * 2^52 goes wrong.
            two_51 + 1.0,
            two_51 + 0.5,
            -(two_51 + 0.5),
            3.9e15 + 1.0,
            two_52 - 0.5,
            -(two_52 - 1.5),
            two_52 + 2.0,
            -1e300,
            f64::INFINITY,
        ];
        // Residuals over periods, as the solver rounds them.
        xs.extend((0..2000).map(|i| (f64::from(i) - 1000.0) * 0.001_234_567 * 7.3));
        for x in xs {
            let (got, want) = (round_portable(x), x.round_ties_even());
            // Equal, and bit for bit but for the sign of a zero.
            assert!(
                got == want && (want == 0.0 || got.to_bits() == want.to_bits()),
                "{x}: {got} against {want}"
            );
        }
    }

    #[test]
    fn a_model_that_holds_the_period_starts_at_the_windows_not_the_hints() {
        let known = Model {
            motion: FitMotion::ConstantVelocity,
            period_known: true,
            rate_prior: None,
        };
        let mut theta = start_theta(Vector2::new(10.0, 20.0), Vector2::new(3.0, 0.0), 2.45);
        theta[IR] = 0.1;
        assert_eq!(start_for(theta, known, 2.4)[IP], 2.4);
        // A turn fit and a fit that estimates the period keep the start's.
        let turn = known.with_motion(FitMotion::ConstantTurn);
        let estimated = Model {
            period_known: false,
            ..known
        };
        assert_eq!(start_for(theta, turn, 2.4), theta);
        assert_eq!(start_for(theta, estimated, 2.4), theta);
    }

    /// `obs` of a steady window (`evaluate::steady_window`) as the solver sees it
    /// with no previous fix, at the period `fix` estimated.
    fn cold_window<'a>(
        obs: &'a [Observation],
        config: &crate::config::Config,
        fix: &crate::pipeline::Fix,
    ) -> Window<'a> {
        Window {
            obs,
            sweep_start: obs.len() - config.network.len(),
            period_s: fix.solution.period_s,
            period_known: false,
            hint: None,
            antenna_rate: None,
            want_antenna_sample: false,
        }
    }

    #[test]
    fn static_fit_conditioned_on_a_straight_line_fit_matches_a_refit() {
        for position in [(60.0, -40.0), (-150.0, 300.0), (120.0, 650.0)] {
            let track = Track::fixed(Vector2::new(position.0, position.1), 0.4);
            let (config, obs, fix) = evaluate::steady_window(track);
            let window = cold_window(&obs, &config, &fix);
            let cfg = &config.solver;
            let cv = Model {
                motion: FitMotion::ConstantVelocity,
                period_known: false,
                rate_prior: None,
            };
            let mut theta0 = start_theta(
                fix.solution.position_m + Vector2::new(0.5, -0.3),
                Vector2::zeros(),
                fix.solution.period_s,
            );
            theta0[ITN] = phase_for(&obs, &theta0);
            let moving = Attempt::run(&window, theta0, cv, cfg, Vec::new(), false).expect("fit");
            assert!(!significant(
                &moving.fit,
                IVX,
                2,
                VELOCITY_SIGNIFICANCE_CHI2
            ));
            let still = cv.with_motion(FitMotion::Static);
            let conditioned = held_still(&moving, still, obs.len(), cfg).expect("conditioned");
            let mut theta = moving.fit.theta;
            theta[IVX] = 0.0;
            theta[IVY] = 0.0;
            let refit = moving.refit(&window, theta, still, cfg).expect("refit");
            let (a, b) = (&conditioned.fit, &refit.fit);
            let sigma_m = b.cov[(IX, IX)].min(b.cov[(IY, IY)]).sqrt();
            let moved_m = position_of(&a.theta) - position_of(&b.theta);
            assert!(
                moved_m.norm() < 1e-3 * sigma_m,
                "{moved_m} against sigma {sigma_m}"
            );
            let pa = a.cov.fixed_view::<2, 2>(IX, IX).into_owned();
            let pb = b.cov.fixed_view::<2, 2>(IX, IX).into_owned();
            assert!((pa - pb).norm() < 1e-3 * pb.norm(), "{pa} against {pb}");
            assert!(
                (a.chi2 - b.chi2).abs() < 1e-3,
                "{} against {}",
                a.chi2,
                b.chi2
            );
            assert_eq!(conditioned.model, refit.model);
        }
    }

    /// A turn fit of a vessel circling at `turn_rate_rad_s`, with the antenna rate
    /// known, from the window's own fix (the rate of turn starting at zero).
    fn turn_fit_of_a_circling_vessel(turn_rate_rad_s: f64) -> Result<Attempt, Failed> {
        let track =
            Track::circle(Vector2::new(100.0, 200.0), 0.3, 5.0, turn_rate_rad_s).expect("a circle");
        let (config, obs, fix) = evaluate::steady_window(track);
        let window = cold_window(&obs, &config, &fix);
        let velocity = fix.solution.velocity.map_or(Vector2::zeros(), |(v, _)| v);
        let mut theta0 = start_theta(fix.solution.position_m, velocity, fix.solution.period_s);
        theta0[ITN] = phase_for(&obs, &theta0);
        // The beam turns at the antenna's rate plus the vessel's.
        let ct = Model {
            motion: FitMotion::ConstantTurn,
            period_known: false,
            rate_prior: Some(RatePrior {
                rate_rad_s: TAU / fix.solution.period_s - turn_rate_rad_s,
                sigma_rad_s: 1e-3,
            }),
        };
        Attempt::run(&window, theta0, ct, &config.solver, Vec::new(), false)
    }

    #[test]
    fn a_turn_fit_that_heads_past_any_vessels_rate_of_turn_is_abandoned() {
        // 3 deg/s, a brisk turn: fitted as that turn.
        let brisk = turn_fit_of_a_circling_vessel(0.052).expect("a turn fit");
        assert!(
            (brisk.fit.theta[IR] - 0.052).abs() < 0.005,
            "rate of turn {}",
            brisk.fit.theta[IR]
        );
        // 20 deg/s on a 14 m circle: the fit heads for it and gives up at once.
        match turn_fit_of_a_circling_vessel(0.35) {
            Err(Failed {
                error: SolveError::NoConvergence { iterations },
                ..
            }) => assert!(iterations < MAX_ITERATIONS, "{iterations} iterations"),
            other => panic!("expected an abandoned fit, got {:?}", other.map(|a| a.fit)),
        }
    }

    #[test]
    fn a_turn_fit_abandoned_for_the_straight_line_holds_the_known_period() {
        // A vessel on a straight leg at 5 m/s. Its previous fix carries a beam
        // period 0.5 ms off the known one, as a turn fit's would (close enough
        // for its start to be clean, so that no trio replaces it), and the antenna
        // rate given would put it in a 20 deg/s turn: the turn fit (the first
        // model, with the antenna rate known and the vessel under way) heads
        // past any vessel's rate of turn and is abandoned. The straight-line
        // fit that follows holds the known period, not the hint's.
        let track = Track::through(
            &[Vector2::new(0.0, -400.0), Vector2::new(0.0, 400.0)],
            5.0,
            0.05,
            false,
        )
        .expect("a straight leg");
        let (config, obs, fix) = evaluate::steady_window(track);
        let period_s = fix.solution.period_s;
        let velocity = fix.solution.velocity.map_or(Vector2::zeros(), |(v, _)| v);
        assert!(velocity.norm() > HINT_MOVING_MPS, "under way: {velocity}");
        let window = Window {
            obs: &obs,
            sweep_start: obs.len() - config.network.len(),
            period_s,
            period_known: true,
            hint: Some(Hint {
                position_m: fix.solution.position_m,
                velocity_mps: velocity,
                turn_rate_rad_s: 0.0,
                period_s: Some(period_s + 5e-4),
            }),
            antenna_rate: Some(RatePrior {
                rate_rad_s: TAU / period_s - 0.35,
                sigma_rad_s: 1e-4,
            }),
            want_antenna_sample: false,
        };
        assert_eq!(
            choose_first_model(&window, &config.solver).motion,
            FitMotion::ConstantTurn
        );
        let solution = solve(&window, &config.solver).expect("the straight-line fit");
        assert_eq!(solution.motion, FitMotion::ConstantVelocity);
        assert_eq!(solution.period_s, period_s);
        assert!(
            (solution.position_m - fix.solution.position_m).norm() < 0.05,
            "{} against {}",
            solution.position_m,
            fix.solution.position_m
        );
    }

    #[test]
    fn the_score_of_a_fit_that_ends_on_a_step_without_a_pass_is_the_score_at_its_solution() {
        let track = Track::fixed(Vector2::new(60.0, -40.0), 0.4);
        let (_, obs, fix) = evaluate::steady_window(track);
        let still = Model {
            motion: FitMotion::Static,
            period_known: false,
            rate_prior: None,
        };
        let cv = still.with_motion(FitMotion::ConstantVelocity);
        let mut theta = start_theta(
            fix.solution.position_m,
            Vector2::zeros(),
            fix.solution.period_s,
        );
        theta[ITN] = phase_for(&obs, &theta);
        let solved = fit(&obs, &[], theta, still, Some(cv), None).expect("fit");
        // A start a sixtieth of a sigma off the solution: the first step lowers
        // the cost by under COST_TOLERANCE (about 3e-4), so the fit takes it
        // without a pass.
        let mut start = solved.theta;
        start[IX] += solved.cov[(IX, IX)].sqrt() / 60.0;
        let f = fit(&obs, &[], start, still, Some(cv), None).expect("fit");
        assert_eq!(f.iterations, 1, "it ends on the first step");
        let mut at_fit = Normal::zeros();
        evaluate_with(&obs, &[], &f.theta, still, cv.active(), &mut at_fit);
        let (n, r) = (at_fit.matrix, at_fit.rhs);
        let at_solution = r.dot(
            &ActiveCholesky::new(&n, &cv.active())
                .expect("positive definite")
                .solve(&r),
        );
        let score = f.score.expect("a score");
        assert!(
            (score - at_solution).abs() < 3e-5,
            "{score} against {at_solution} from a pass at the solution"
        );
    }
}
