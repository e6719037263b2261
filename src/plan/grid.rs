//! The coverage map (the paper's verification phase 2, corrected): a grid over
//! the sensors' bounding box plus a margin, and for every cell the predicted error
//! of a static vessel there for a set of active sensors: the Cramér–Rao DRMS, its
//! 95 % circular radius, the dilution, and optionally the paper's own figure.
//!
//! Frame: local plane metres (x east, y north) of the network
//! ([`crate::config::Network`]); cell `(ix, iy)` has `iy = 0` at the south edge.

use std::sync::OnceLock;

use nalgebra::{Matrix2, Vector2};

use super::PlanError;
use crate::config::{Config, SolverConfig};
use crate::solver::fisher::StaticInformation;
use crate::solver::{drms, paper, wls, Window};

/// A regular grid of square cells.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// South-west corner of the grid (outer edge), local metres.
    pub min_m: Vector2<f64>,
    pub cell_m: f64,
    pub nx: usize,
    pub ny: usize,
}

impl Grid {
    /// A grid over the bounding box of `points_m` grown by `margin_m`, with
    /// `cells_long_side` cells along its longer side.
    pub fn around(
        points_m: &[Vector2<f64>],
        margin_m: f64,
        cells_long_side: usize,
    ) -> Result<Self, PlanError> {
        let first = points_m
            .first()
            .ok_or(PlanError::TooFewSensors { needed: 3, got: 0 })?;
        let (mut lo, mut hi) = (*first, *first);
        for p in points_m {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        lo -= Vector2::repeat(margin_m);
        hi += Vector2::repeat(margin_m);
        let size = hi - lo;
        let long = size.x.max(size.y);
        if !(long > 0.0) || cells_long_side < 2 {
            return Err(PlanError::EmptyRegion);
        }
        let cell_m = long / cells_long_side as f64;
        let nx = ((size.x / cell_m).round() as usize).max(1);
        let ny = ((size.y / cell_m).round() as usize).max(1);
        Ok(Self {
            min_m: lo,
            cell_m,
            nx,
            ny,
        })
    }

    #[must_use]
    pub fn len(&self) -> usize {
        self.nx * self.ny
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// North-east corner (outer edge), local metres.
    #[must_use]
    pub fn max_m(&self) -> Vector2<f64> {
        self.min_m + Vector2::new(self.nx as f64, self.ny as f64) * self.cell_m
    }

    #[must_use]
    pub fn centre(&self, ix: usize, iy: usize) -> Vector2<f64> {
        self.min_m + Vector2::new(ix as f64 + 0.5, iy as f64 + 0.5) * self.cell_m
    }

    /// Index of cell `(ix, iy)` in the map's vectors (row-major from the south).
    #[must_use]
    pub fn index(&self, ix: usize, iy: usize) -> usize {
        iy * self.nx + ix
    }

    /// The cell containing a local position, if any.
    #[must_use]
    pub fn cell_of(&self, p: Vector2<f64>) -> Option<(usize, usize)> {
        let f = (p - self.min_m) / self.cell_m;
        (f.x >= 0.0 && f.y >= 0.0 && f.x < self.nx as f64 && f.y < self.ny as f64)
            .then(|| (f.x as usize, f.y as usize))
    }

    /// Every cell centre, row-major from the south.
    #[must_use]
    pub fn centres(&self) -> Vec<Vector2<f64>> {
        (0..self.ny)
            .flat_map(|iy| (0..self.nx).map(move |ix| self.centre(ix, iy)))
            .collect()
    }
}

/// What the map assumes of the radar and the solver.
#[derive(Debug, Clone, PartialEq)]
pub struct Assumptions {
    pub period_s: f64,
    /// Rotations of hits per fix (`grouping.window_rotations`).
    pub rotations: u32,
    /// Whether the period is known (`radar.period_s` set) or estimated per window.
    pub period_known: bool,
    pub singular_hdop: f64,
}

impl Assumptions {
    /// The solver's own assumptions from a config.
    #[must_use]
    pub fn from_config(cfg: &Config) -> Self {
        Self {
            period_s: cfg.radar.known_period_s.unwrap_or(cfg.plan.plan.period_s),
            rotations: cfg.grouping.window_rotations,
            period_known: cfg.radar.known_period_s.is_some() || cfg.grouping.window_rotations < 2,
            singular_hdop: cfg.plan.plan.singular_hdop,
        }
    }
}

/// Sensor positions and timing sigmas of the active set.
#[derive(Debug, Clone, PartialEq)]
pub struct ActiveSet {
    pub positions_m: Vec<Vector2<f64>>,
    pub sigma_s: Vec<f64>,
}

impl ActiveSet {
    /// The sensors of `cfg` whose index is in `active` (all when `None`).
    #[must_use]
    pub fn from_config(cfg: &Config, active: Option<&[usize]>) -> Self {
        let net = &cfg.network;
        let all: Vec<usize> = (0..net.len()).collect();
        let idx = active.unwrap_or(&all);
        Self {
            positions_m: idx.iter().map(|&i| net.positions_m[i]).collect(),
            sigma_s: idx.iter().map(|&i| net.timing_sigma_s[i]).collect(),
        }
    }
}

/// The predicted error of one cell; `None` fields where the geometry is singular.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellError {
    pub crlb: Option<Matrix2<f64>>,
    pub hdop: Option<f64>,
}

/// The Cramér–Rao bound and dilution at one position.
#[must_use]
pub fn cell_error(set: &ActiveSet, a: &Assumptions, p: Vector2<f64>) -> CellError {
    let mut info = StaticInformation::default();
    let mut scale = 0.0;
    for (s, sigma) in set.positions_m.iter().zip(&set.sigma_s) {
        info.add(&StaticInformation::of_sensor(
            *s,
            *sigma,
            p,
            a.period_s,
            a.rotations,
        ));
        scale += (s - p).norm() * std::f64::consts::TAU * sigma / a.period_s;
    }
    let crlb = info.position_crlb(a.period_known || a.rotations < 2);
    let hdop = crlb.map(|c| drms(&c) / (scale / set.positions_m.len() as f64));
    CellError { crlb, hdop }
}

/// The map: per cell values as `f32`, `f32::INFINITY` where the bound does not
/// exist (read them through the accessors, which say `None`).
#[derive(Debug, Clone)]
pub struct CoverageMap {
    pub grid: Grid,
    pub assumptions: Assumptions,
    drms_m: Vec<f32>,
    r95_m: Vec<f32>,
    hdop: Vec<f32>,
    paper_drms_m: Option<Vec<f32>>,
}

fn finite(v: f32) -> Option<f64> {
    v.is_finite().then_some(f64::from(v))
}

impl CoverageMap {
    /// The Cramér–Rao DRMS (1 sigma), metres.
    #[must_use]
    pub fn drms_m(&self, i: usize) -> Option<f64> {
        finite(self.drms_m[i])
    }

    /// Radius of the circle holding the position with 95 % probability, metres.
    #[must_use]
    pub fn r95_m(&self, i: usize) -> Option<f64> {
        finite(self.r95_m[i])
    }

    #[must_use]
    pub fn hdop(&self, i: usize) -> Option<f64> {
        finite(self.hdop[i])
    }

    /// The paper's predicted DRMS, when the map was computed with it.
    #[must_use]
    pub fn paper_drms_m(&self, i: usize) -> Option<f64> {
        self.paper_drms_m.as_ref().and_then(|v| finite(v[i]))
    }

    #[must_use]
    pub fn has_paper(&self) -> bool {
        self.paper_drms_m.is_some()
    }

    /// Whether the geometry at cell `i` is singular or nearly so.
    #[must_use]
    pub fn near_singular(&self, i: usize) -> bool {
        self.hdop(i)
            .is_none_or(|h| h > self.assumptions.singular_hdop)
    }

    /// Share of cells whose DRMS is at most `threshold_m`.
    #[must_use]
    pub fn share_within(&self, threshold_m: f64) -> f64 {
        let n = (0..self.grid.len())
            .filter(|&i| self.drms_m(i).is_some_and(|d| d <= threshold_m))
            .count();
        n as f64 / self.grid.len().max(1) as f64
    }
}

/// Computes the map for `set` on `grid`, on `threads` threads (rows split
/// evenly; 1 computes on the caller's thread). With `paper` the paper's predicted
/// error is computed too (its solver on noiseless hits, far slower).
pub fn coverage_map(
    grid: Grid,
    set: &ActiveSet,
    a: &Assumptions,
    paper: Option<&SolverConfig>,
    threads: usize,
) -> Result<CoverageMap, PlanError> {
    super::topology::check_set(&set.positions_m)?;
    let n = grid.len();
    let mut drms_m = vec![0.0_f32; n];
    let mut r95_m = vec![0.0_f32; n];
    let mut hdop = vec![0.0_f32; n];
    let mut paper_v = paper.map(|_| vec![0.0_f32; n]);
    let threads = threads.clamp(1, grid.ny.max(1));
    let rows_per = grid.ny.div_ceil(threads);
    let chunk = rows_per * grid.nx;
    let fill =
        |row0: usize, d: &mut [f32], r: &mut [f32], h: &mut [f32], pv: Option<&mut [f32]>| {
            let mut pv = pv;
            for (k, ((d, r), h)) in d.iter_mut().zip(r.iter_mut()).zip(h.iter_mut()).enumerate() {
                let (ix, iy) = (k % grid.nx, row0 + k / grid.nx);
                let p = grid.centre(ix, iy);
                let e = cell_error(set, a, p);
                *d = e.crlb.map_or(f32::INFINITY, |c| drms(&c) as f32);
                *r = e
                    .crlb
                    .map_or(f32::INFINITY, |c| circular95_radius(&c) as f32);
                *h = e.hdop.map_or(f32::INFINITY, |x| x as f32);
                if let (Some(pv), Some(cfg)) = (pv.as_deref_mut(), paper) {
                    pv[k] = paper_drms(set, a, p, cfg).map_or(f32::INFINITY, |x| x as f32);
                }
            }
        };
    std::thread::scope(|scope| {
        let mut pv_chunks: Vec<Option<&mut [f32]>> = match paper_v.as_mut() {
            Some(v) => v.chunks_mut(chunk).map(Some).collect(),
            None => (0..threads).map(|_| None).collect(),
        };
        pv_chunks.resize_with(threads, || None);
        let parts = drms_m
            .chunks_mut(chunk)
            .zip(r95_m.chunks_mut(chunk))
            .zip(hdop.chunks_mut(chunk))
            .zip(pv_chunks)
            .enumerate();
        let mut handles = Vec::new();
        for (t, (((d, r), h), pv)) in parts {
            let fill = &fill;
            if t + 1 == threads || threads == 1 {
                fill(t * rows_per, d, r, h, pv);
            } else {
                handles.push(scope.spawn(move || fill(t * rows_per, d, r, h, pv)));
            }
        }
        for h in handles {
            // A panicking worker is a bug; propagate it.
            if let Err(e) = h.join() {
                std::panic::resume_unwind(e);
            }
        }
    });
    Ok(CoverageMap {
        grid,
        assumptions: a.clone(),
        drms_m,
        r95_m,
        hdop,
        paper_drms_m: paper_v,
    })
}

/// The paper's predicted DRMS at `p` (its fused covariance), from noiseless hits
/// of the active set over the assumed rotations.
#[must_use]
pub fn paper_drms(
    set: &ActiveSet,
    a: &Assumptions,
    p: Vector2<f64>,
    cfg: &SolverConfig,
) -> Option<f64> {
    let obs = wls::synthetic_observations(
        &set.positions_m,
        &set.sigma_s,
        p,
        a.period_s,
        a.rotations.max(1),
    );
    let w = Window {
        obs: &obs,
        sweep_start: obs.len() - set.positions_m.len(),
        period_s: a.period_s,
        period_known: a.period_known,
        hint: None,
        antenna_rate: None,
        want_antenna_sample: false,
    };
    paper::solve(&w, cfg).ok().map(|s| s.drms_m())
}

/// Entries of the table of the 95 % circular radius against the axis ratio.
const R95_TABLE_LEN: usize = 129;

/// Radius (m) of the circle about the mean that holds a 2-D Gaussian of
/// covariance `cov` with probability 0.95: `sigma_major * f(sigma_minor /
/// sigma_major)`, `f` tabulated once (exact to about 1e-5) and interpolated.
/// Between 1.96 sigma (a line) and 2.4477 sigma (a circle).
#[must_use]
pub fn circular95_radius(cov: &Matrix2<f64>) -> f64 {
    static TABLE: OnceLock<Vec<f64>> = OnceLock::new();
    let table = TABLE.get_or_init(|| {
        (0..R95_TABLE_LEN)
            .map(|k| radius_for_ratio(k as f64 / (R95_TABLE_LEN - 1) as f64))
            .collect()
    });
    // The eigenvalues alone (no eigenvector: this runs once per cell).
    let (a, b, d) = (cov[(0, 0)], 0.5 * (cov[(0, 1)] + cov[(1, 0)]), cov[(1, 1)]);
    let (mean, radius) = (0.5 * (a + d), (0.5 * (a - d)).hypot(b));
    let (l1, l2) = (mean + radius, mean - radius);
    let s1 = l1.max(0.0).sqrt();
    if !(s1 > 0.0) {
        return 0.0;
    }
    let ratio = (l2.max(0.0).sqrt() / s1).clamp(0.0, 1.0);
    let f = ratio * (R95_TABLE_LEN - 1) as f64;
    let k = (f as usize).min(R95_TABLE_LEN - 2);
    let t = f - k as f64;
    s1 * (table[k] * (1.0 - t) + table[k + 1] * t)
}

/// Probability that `|(X1, q X2)| <= r` for independent standard normals:
/// `integral over x in [-r, r] of phi(x) erf(sqrt(r^2 - x^2) / (q sqrt 2))`, with
/// `x = r sin(t)` so that the integrand is smooth; Simpson's rule.
fn prob_within(r: f64, q: f64) -> f64 {
    const STEPS: usize = 256;
    let h = std::f64::consts::PI / STEPS as f64;
    let f = |t: f64| {
        let x = r * t.sin();
        let phi = (-0.5 * x * x).exp() / (std::f64::consts::TAU).sqrt();
        let inner = r * t.cos();
        let e = if q > 0.0 {
            libm::erf(inner / (q * std::f64::consts::SQRT_2))
        } else {
            1.0
        };
        phi * e * r * t.cos()
    };
    let mut sum = f(-std::f64::consts::FRAC_PI_2) + f(std::f64::consts::FRAC_PI_2);
    for i in 1..STEPS {
        let t = -std::f64::consts::FRAC_PI_2 + i as f64 * h;
        sum += if i % 2 == 1 { 4.0 } else { 2.0 } * f(t);
    }
    sum * h / 3.0
}

fn radius_for_ratio(q: f64) -> f64 {
    let (mut lo, mut hi) = (1.9, 2.5);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if prob_within(mid, q) < 0.95 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::fisher::crlb_static;

    #[test]
    fn circular_radius_depends_on_the_eigenvalues_only() {
        let c = Matrix2::new(5.0, 2.0, 2.0, 3.0);
        let (l1, l2, _) = crate::solver::geometry::eigen_sym2(&c);
        let diag = circular95_radius(&Matrix2::new(l1, 0.0, 0.0, l2));
        assert!((circular95_radius(&c) - diag).abs() < 1e-12);
    }

    #[test]
    fn circular_radius_spans_a_line_and_a_circle() {
        let line = circular95_radius(&Matrix2::new(1.0, 0.0, 0.0, 0.0));
        let circle = circular95_radius(&Matrix2::new(4.0, 0.0, 0.0, 4.0));
        assert!((line - 1.959_964).abs() < 1e-4, "{line}");
        assert!((circle - 2.0 * 2.447_747).abs() < 1e-3, "{circle}");
    }

    #[test]
    fn a_grid_covers_the_sensors_with_its_margin() {
        let pts = [Vector2::new(0.0, 0.0), Vector2::new(1000.0, 500.0)];
        let g = Grid::around(&pts, 100.0, 120).expect("grid");
        assert_eq!(g.nx, 120);
        assert_eq!(g.ny, 70);
        assert!((g.min_m - Vector2::new(-100.0, -100.0)).norm() < 1e-9);
        assert!((g.max_m() - Vector2::new(1100.0, 600.0)).norm() < 1e-6);
        assert_eq!(g.cell_of(Vector2::new(-99.0, -99.0)), Some((0, 0)));
        assert_eq!(g.cell_of(Vector2::new(-101.0, 0.0)), None);
    }

    #[test]
    fn the_map_holds_the_closed_form_bound_per_cell_on_any_thread_count() {
        let cfg = Config::embedded_default().expect("config");
        let set = ActiveSet::from_config(&cfg, None);
        let a = Assumptions::from_config(&cfg);
        let grid = Grid::around(&set.positions_m, 200.0, 30).expect("grid");
        let one = coverage_map(grid, &set, &a, None, 1).expect("map");
        let three = coverage_map(grid, &set, &a, None, 3).expect("map");
        for i in [0, 17, grid.len() / 2, grid.len() - 1] {
            let (ix, iy) = (i % grid.nx, i / grid.nx);
            let b = crlb_static(
                &set.positions_m,
                &set.sigma_s,
                grid.centre(ix, iy),
                a.period_s,
                a.rotations,
                a.period_known,
            )
            .expect("bound");
            let want = drms(&b);
            assert!((one.drms_m(i).expect("cell") - want).abs() <= 1e-6 * want);
            assert_eq!(one.drms_m(i), three.drms_m(i));
        }
    }

    /// The map's prediction against the solver: static vessels at sampled cells of
    /// the Forggensee map, simulated hits (timing noise, propagation delay) through
    /// grouping and least squares, the RMS error over many windows against the
    /// map's CRLB DRMS of that cell.
    #[test]
    fn predicted_crlb_matches_the_solvers_monte_carlo_rms_at_sampled_cells() {
        use crate::evaluate::{run_case, Case, Layout, Motion, FORGGENSEE};
        let base = Layout::from_scenario("forggensee", FORGGENSEE, 1).expect("layout");
        let cfg = &base.config;
        let set = ActiveSet::from_config(cfg, None);
        let a = Assumptions::from_config(cfg);
        assert_eq!(a.period_s, crate::evaluate::BENCH_PERIOD_S);
        let grid = Grid::around(&set.positions_m, cfg.plan.plan.margin_m, 40).expect("grid");
        let map = coverage_map(grid, &set, &a, None, 1).expect("map");
        // The centre of the lake, between two shore sensors, and outside the
        // network beyond its south-west corner.
        for (ix, iy) in [
            (grid.nx / 2, grid.ny / 2),
            (grid.nx - 3, grid.ny / 3),
            (1, 1),
        ] {
            let i = grid.index(ix, iy);
            let layout = Layout {
                positions_m: vec![grid.centre(ix, iy)],
                tracks: Vec::new(),
                ..base.clone()
            };
            let case = Case {
                sigma_s: cfg.radar.timing_sigma_s,
                motion: Motion::Static,
                period_known: false,
                method: crate::config::Method::Wls,
            };
            let stats = run_case(&layout, &case, 1500, 11 + i as u64);
            let predicted = map.drms_m(i).expect("bound");
            let ratio = stats.rms_m() / predicted;
            eprintln!(
                "cell ({ix}, {iy}): {} fixes, RMS {:.4} m, map {predicted:.4} m, ratio {ratio:.3}",
                stats.fixes,
                stats.rms_m()
            );
            assert!(stats.fixes > 1000, "{} fixes", stats.fixes);
            assert!(
                (ratio - 1.0).abs() <= 0.10,
                "cell ({ix}, {iy}): RMS {:.4} m vs predicted {predicted:.4} m (ratio {ratio:.3})",
                stats.rms_m()
            );
        }
    }
}
