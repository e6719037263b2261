//! The cheapest set of sensors (or candidate sites) such that a required number
//! of demand points (track positions or grid cells) have a Cramér–Rao DRMS of at
//! most the threshold Omega.
//!
//! The bound only falls when a sensor is added (Fisher information is additive
//! and the Schur complement is monotone in the Loewner order), so the points a set
//! serves only grow with the set. That makes branch and bound exact: a branch is
//! cut when it already costs more than the best set found, or when even all of its
//! undecided sites together would not serve enough points. [`exact`] is that
//! search; [`brute_force`] enumerates every subset (the test oracle).
//!
//! Large networks get [`heuristic`] (greedy by served points per euro, then
//! dropping redundant sites and trading two sites for one) and a proven lower
//! bound [`lower_bound`]: the optimum of a linear relaxation built from necessary
//! conditions of `trace(J^-1) <= Omega^2` that are linear in the chosen sites (see
//! docs/planning.md), solved by an interior-point method; its dual objective is a
//! lower bound on every feasible set's cost.

use nalgebra::Vector2;

use super::grid::Assumptions;
use super::PlanError;
use crate::solver::drms;
use crate::solver::fisher::StaticInformation;

/// Sets are bit masks: at most this many sites.
pub const MAX_SITES: usize = 64;

/// A set of sites as a bit mask (bit `i` = site `i`).
pub type Mask = u64;

/// The sites of a question.
#[derive(Debug, Clone, PartialEq)]
pub struct Sites {
    pub positions_m: Vec<Vector2<f64>>,
    pub sigma_s: Vec<f64>,
    /// What choosing the site costs, EUR (positive).
    pub cost_eur: Vec<f64>,
}

/// A question: which sites, at least cost, serve `required` of the points.
#[derive(Debug, Clone)]
pub struct Problem {
    n_sites: usize,
    n_points: usize,
    /// Per point, per site (row-major by point).
    info: Vec<StaticInformation>,
    cost_eur: Vec<f64>,
    period_known: bool,
    pub threshold_m: f64,
    pub required: usize,
}

/// A chosen set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Choice {
    pub mask: Mask,
    pub cost_eur: f64,
    /// Points whose DRMS is at most the threshold.
    pub served: usize,
    /// Sum over served points of their DRMS (a tie-break: lower is better).
    pub served_drms_sum_m: f64,
}

impl Choice {
    /// Site indices of the set, ascending.
    #[must_use]
    pub fn sites(&self) -> Vec<usize> {
        (0..MAX_SITES).filter(|i| self.mask >> i & 1 == 1).collect()
    }

    /// The total order of answers: cheaper, then serving more, then a lower
    /// error sum, then the smaller mask. Exact search and brute force agree on it.
    #[must_use]
    pub fn better_than(&self, o: &Choice) -> bool {
        let tol = 1e-9 * self.cost_eur.abs().max(o.cost_eur.abs()).max(1.0);
        if (self.cost_eur - o.cost_eur).abs() > tol {
            return self.cost_eur < o.cost_eur;
        }
        if self.served != o.served {
            return self.served > o.served;
        }
        let tol = 1e-9 * self.served_drms_sum_m.max(o.served_drms_sum_m).max(1e-30);
        if (self.served_drms_sum_m - o.served_drms_sum_m).abs() > tol {
            return self.served_drms_sum_m < o.served_drms_sum_m;
        }
        self.mask < o.mask
    }
}

impl Problem {
    /// `required_share` of `points_m` must have a DRMS of at most `threshold_m`.
    pub fn new(
        sites: &Sites,
        points_m: &[Vector2<f64>],
        a: &Assumptions,
        threshold_m: f64,
        required_share: f64,
    ) -> Result<Self, PlanError> {
        let n_sites = sites.positions_m.len();
        if n_sites > MAX_SITES {
            return Err(PlanError::TooManySites {
                max: MAX_SITES,
                got: n_sites,
            });
        }
        if n_sites < 3 {
            return Err(PlanError::TooFewSensors {
                needed: 3,
                got: n_sites,
            });
        }
        if points_m.is_empty() {
            return Err(PlanError::NoDemand);
        }
        if !(threshold_m > 0.0 && threshold_m.is_finite()) {
            return Err(PlanError::BadInput {
                what: "the threshold",
                requirement: "a positive number of metres",
                value: threshold_m,
            });
        }
        if !(required_share > 0.0 && required_share <= 1.0) {
            return Err(PlanError::BadInput {
                what: "the coverage share",
                requirement: "in (0, 1]",
                value: required_share,
            });
        }
        if let Some(c) = sites
            .cost_eur
            .iter()
            .find(|c| !(**c > 0.0 && c.is_finite()))
        {
            return Err(PlanError::BadInput {
                what: "a site's cost",
                requirement: "a positive number of euros",
                value: *c,
            });
        }
        let mut info = Vec::with_capacity(points_m.len() * n_sites);
        for p in points_m {
            for (s, sigma) in sites.positions_m.iter().zip(&sites.sigma_s) {
                info.push(StaticInformation::of_sensor(
                    *s,
                    *sigma,
                    *p,
                    a.period_s,
                    a.rotations,
                ));
            }
        }
        // Round up: a share of 0.9 of 15 points needs 14.
        let required = ((required_share * points_m.len() as f64) - 1e-9)
            .ceil()
            .max(1.0) as usize;
        Ok(Self {
            n_sites,
            n_points: points_m.len(),
            info,
            cost_eur: sites.cost_eur.clone(),
            period_known: a.period_known || a.rotations < 2,
            threshold_m,
            required,
        })
    }

    #[must_use]
    pub fn sites(&self) -> usize {
        self.n_sites
    }

    #[must_use]
    pub fn points(&self) -> usize {
        self.n_points
    }

    /// Every site.
    #[must_use]
    pub fn all(&self) -> Mask {
        if self.n_sites == 64 {
            Mask::MAX
        } else {
            (1 << self.n_sites) - 1
        }
    }

    fn site_info(&self, point: usize, site: usize) -> &StaticInformation {
        &self.info[point * self.n_sites + site]
    }

    fn sum_info(&self, point: usize, mask: Mask) -> StaticInformation {
        let mut sum = StaticInformation::default();
        let mut m = mask;
        while m != 0 {
            let i = m.trailing_zeros() as usize;
            sum.add(self.site_info(point, i));
            m &= m - 1;
        }
        sum
    }

    fn drms_of(&self, info: &StaticInformation) -> Option<f64> {
        info.position_crlb(self.period_known).map(|c| drms(&c))
    }

    /// The DRMS at a point with the sites of `mask` on.
    #[must_use]
    pub fn drms_m(&self, point: usize, mask: Mask) -> Option<f64> {
        if mask.count_ones() < 3 {
            return None;
        }
        self.drms_of(&self.sum_info(point, mask))
    }

    #[must_use]
    pub fn cost(&self, mask: Mask) -> f64 {
        (0..self.n_sites)
            .filter(|i| mask >> i & 1 == 1)
            .map(|i| self.cost_eur[i])
            .sum()
    }

    /// The answer `mask` gives.
    #[must_use]
    pub fn evaluate(&self, mask: Mask) -> Choice {
        let mut served = 0;
        let mut sum = 0.0;
        for p in 0..self.n_points {
            if let Some(d) = self.drms_m(p, mask).filter(|d| *d <= self.threshold_m) {
                served += 1;
                sum += d;
            }
        }
        Choice {
            mask,
            cost_eur: self.cost(mask),
            served,
            served_drms_sum_m: sum,
        }
    }

    /// Whether `mask` serves enough points, stopping as soon as it is decided.
    #[must_use]
    pub fn feasible(&self, mask: Mask) -> bool {
        if mask.count_ones() < 3 {
            return false;
        }
        let mut served = 0;
        for p in 0..self.n_points {
            if self.drms_m(p, mask).is_some_and(|d| d <= self.threshold_m) {
                served += 1;
                if served >= self.required {
                    return true;
                }
            }
            if served + (self.n_points - p - 1) < self.required {
                return false;
            }
        }
        false
    }

    /// Every site on: the best any set can do. An error when even that does not
    /// serve enough points.
    pub fn check_reachable(&self) -> Result<Choice, PlanError> {
        let all = self.evaluate(self.all());
        if all.served >= self.required {
            return Ok(all);
        }
        let best = (0..self.n_points)
            .filter_map(|p| self.drms_m(p, self.all()))
            .fold(f64::INFINITY, f64::min);
        Err(PlanError::Unreachable {
            threshold_m: self.threshold_m,
            best_m: best,
            achieved_share: 100.0 * all.served as f64 / self.n_points as f64,
            required_share: 100.0 * self.required as f64 / self.n_points as f64,
        })
    }
}

/// Every subset, cheapest first by [`Choice::better_than`]: the oracle. `None`
/// when no set serves enough points.
#[must_use]
pub fn brute_force(problem: &Problem) -> Option<Choice> {
    let mut best: Option<Choice> = None;
    for mask in 1..=problem.all() {
        let c = problem.evaluate(mask);
        if c.served >= problem.required && best.is_none_or(|b| c.better_than(&b)) {
            best = Some(c);
        }
        if mask == problem.all() {
            break;
        }
    }
    best
}

/// Exact branch and bound (see the module text). `None` when no set serves
/// enough points.
#[must_use]
pub fn exact(problem: &Problem) -> Option<Choice> {
    let n = problem.n_sites;
    // Decide the cheapest sites first, so that good answers come early.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|a, b| problem.cost_eur[*a].total_cmp(&problem.cost_eur[*b]));
    // suffix[d] = the sites order[d..] as a mask.
    let mut suffix = vec![0 as Mask; n + 1];
    for d in (0..n).rev() {
        suffix[d] = suffix[d + 1] | 1 << order[d];
    }
    let mut best: Option<Choice> = None;
    search(problem, &order, &suffix, 0, 0, 0.0, &mut best);
    best
}

fn search(
    problem: &Problem,
    order: &[usize],
    suffix: &[Mask],
    depth: usize,
    chosen: Mask,
    cost: f64,
    best: &mut Option<Choice>,
) {
    if let Some(b) = best {
        let tol = 1e-9 * b.cost_eur.max(1.0);
        if cost > b.cost_eur + tol {
            return;
        }
    }
    if problem.feasible(chosen) {
        // Adding a site only adds cost: this branch's answer is `chosen`.
        let c = problem.evaluate(chosen);
        if best.is_none_or(|b| c.better_than(&b)) {
            *best = Some(c);
        }
        return;
    }
    if depth == order.len() || !problem.feasible(chosen | suffix[depth]) {
        return;
    }
    let site = order[depth];
    let with = chosen | 1 << site;
    search(
        problem,
        order,
        suffix,
        depth + 1,
        with,
        cost + problem.cost_eur[site],
        best,
    );
    search(problem, order, suffix, depth + 1, chosen, cost, best);
}

/// A soft score of a set: per point, how close its position information comes to
/// what the threshold needs (1 when met). It grows with the first site, where the
/// served count only moves from the third.
fn soft_score(problem: &Problem, sums: &[StaticInformation]) -> f64 {
    let need = 4.0 / (problem.threshold_m * problem.threshold_m);
    sums.iter()
        .map(|s| match problem.drms_of(s) {
            Some(d) if d <= problem.threshold_m => 1.0,
            Some(d) => 0.5 + 0.5 * (problem.threshold_m / d).powi(2),
            None => 0.5 * ((s.xx + s.yy) / need).min(1.0),
        })
        .sum()
}

/// Greedy construction, then local improvement: drop every site the set can do
/// without (costliest first) and trade two sites for one cheaper-than-both site
/// while that keeps the set feasible. `None` when all sites together are not
/// enough.
#[must_use]
pub fn heuristic(problem: &Problem) -> Option<Choice> {
    if !problem.feasible(problem.all()) {
        return None;
    }
    let n = problem.n_sites;
    let mut mask: Mask = 0;
    let mut sums = vec![StaticInformation::default(); problem.n_points];
    while !problem.feasible(mask) {
        let base_served = problem.evaluate(mask).served as f64;
        let base_soft = soft_score(problem, &sums);
        let mut pick: Option<(f64, usize)> = None;
        for i in (0..n).filter(|i| mask >> i & 1 == 0) {
            let trial: Vec<StaticInformation> = sums
                .iter()
                .enumerate()
                .map(|(p, s)| {
                    let mut t = *s;
                    t.add(problem.site_info(p, i));
                    t
                })
                .collect();
            let served = if (mask | 1 << i).count_ones() >= 3 {
                problem.evaluate(mask | 1 << i).served as f64
            } else {
                0.0
            };
            // Served points dominate; the soft score breaks ties and starts it.
            let gain = (served - base_served) + 1e-3 * (soft_score(problem, &trial) - base_soft);
            let ratio = gain / problem.cost_eur[i];
            if pick.is_none_or(|(r, _)| ratio > r) {
                pick = Some((ratio, i));
            }
        }
        let (_, i) = pick?;
        mask |= 1 << i;
        for (p, s) in sums.iter_mut().enumerate() {
            s.add(problem.site_info(p, i));
        }
    }
    Some(improve(problem, mask))
}

fn improve(problem: &Problem, mut mask: Mask) -> Choice {
    let n = problem.n_sites;
    loop {
        let mut changed = false;
        // Drop redundant sites, costliest first.
        let mut members: Vec<usize> = (0..n).filter(|i| mask >> i & 1 == 1).collect();
        members.sort_by(|a, b| problem.cost_eur[*b].total_cmp(&problem.cost_eur[*a]));
        for i in members {
            if problem.feasible(mask & !(1 << i)) {
                mask &= !(1 << i);
                changed = true;
            }
        }
        // Two out, one in, when it costs less.
        let members: Vec<usize> = (0..n).filter(|i| mask >> i & 1 == 1).collect();
        'swap: for (x, &a) in members.iter().enumerate() {
            for &b in &members[x + 1..] {
                let base = mask & !(1 << a) & !(1 << b);
                for c in (0..n).filter(|c| mask >> c & 1 == 0) {
                    if problem.cost_eur[c] < problem.cost_eur[a] + problem.cost_eur[b]
                        && problem.feasible(base | 1 << c)
                    {
                        mask = base | 1 << c;
                        changed = true;
                        break 'swap;
                    }
                }
            }
        }
        if !changed {
            return problem.evaluate(mask);
        }
    }
}

/// Directions (radians from east) of the linear necessary conditions
/// `u' A(S) u >= 1 / Omega^2`.
const BOUND_DIRECTIONS_RAD: [f64; 4] = [
    0.0,
    std::f64::consts::FRAC_PI_4,
    std::f64::consts::FRAC_PI_2,
    3.0 * std::f64::consts::FRAC_PI_4,
];

/// A proven lower bound (EUR) on the cost of every set that serves the required
/// points: the linear relaxation
///
/// ```text
/// min sum_i c_i x_i  s.t.  sum_p y_p >= required,
///     y_p <= sum_i a_pi^f x_i  for each condition f,   0 <= x, y <= 1,
/// ```
///
/// whose conditions hold for every feasible integer set (docs/planning.md
/// derives them): `a^tr = min(1, Omega^2 tr(A_pi) / 4)`, `a^u = min(1, Omega^2
/// u' A_pi u)` for four directions, and `a^n = 1/3` (three sensors at least),
/// `A_pi` the position block of site `i`'s information at point `p` before the
/// nuisance parameters are eliminated. The interior-point solver's dual
/// objective, less its tolerance, is returned.
pub fn lower_bound(problem: &Problem) -> Result<f64, PlanError> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
    };

    let (n, m) = (problem.n_sites, problem.n_points);
    let omega2 = problem.threshold_m * problem.threshold_m;
    let families = 2 + BOUND_DIRECTIONS_RAD.len();
    // Rows: [served] + m*families + [x <= 1] n + [y <= 1] m + [-x <= 0] n + [-y <= 0] m.
    let rows = 1 + m * families + 2 * (n + m);
    let row_fam = |p: usize, f: usize| 1 + p * families + f;
    let row_x_hi = |i: usize| 1 + m * families + i;
    let row_y_hi = |p: usize| 1 + m * families + n + p;
    let row_x_lo = |i: usize| 1 + m * families + n + m + i;
    let row_y_lo = |p: usize| 1 + m * families + 2 * n + m + p;
    let (mut ri, mut ci, mut v) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..n {
        for p in 0..m {
            let a = problem.site_info(p, i).position_block();
            let coef = |f: usize| -> f64 {
                match f {
                    0 => (omega2 * (a[(0, 0)] + a[(1, 1)]) / 4.0).min(1.0),
                    1 => 1.0 / 3.0,
                    k => {
                        let (s, c) = BOUND_DIRECTIONS_RAD[k - 2].sin_cos();
                        let q = c * c * a[(0, 0)] + 2.0 * s * c * a[(0, 1)] + s * s * a[(1, 1)];
                        (omega2 * q).min(1.0)
                    }
                }
            };
            for f in 0..families {
                ri.push(row_fam(p, f));
                ci.push(i);
                v.push(-coef(f));
            }
        }
        ri.push(row_x_hi(i));
        ci.push(i);
        v.push(1.0);
        ri.push(row_x_lo(i));
        ci.push(i);
        v.push(-1.0);
    }
    for p in 0..m {
        let col = n + p;
        ri.push(0);
        ci.push(col);
        v.push(-1.0);
        for f in 0..families {
            ri.push(row_fam(p, f));
            ci.push(col);
            v.push(1.0);
        }
        ri.push(row_y_hi(p));
        ci.push(col);
        v.push(1.0);
        ri.push(row_y_lo(p));
        ci.push(col);
        v.push(-1.0);
    }
    let a = CscMatrix::new_from_triplets(rows, n + m, ri, ci, v);
    let mut b = vec![0.0; rows];
    b[0] = -(problem.required as f64);
    for i in 0..n {
        b[row_x_hi(i)] = 1.0;
    }
    for p in 0..m {
        b[row_y_hi(p)] = 1.0;
    }
    let mut q = problem.cost_eur.clone();
    q.resize(n + m, 0.0);
    let p_mat = CscMatrix::<f64>::zeros((n + m, n + m));
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(200)
        .build()
        .map_err(|e| PlanError::LowerBound(e.to_string()))?;
    let cones = [NonnegativeConeT(rows)];
    let mut solver = DefaultSolver::new(&p_mat, &q, &a, &b, &cones, settings)
        .map_err(|e| PlanError::LowerBound(e.to_string()))?;
    solver.solve();
    let sol = &solver.solution;
    match sol.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            // The dual objective bounds the relaxation's optimum from below up to
            // the solver's residuals; take off a margin for them.
            let margin = 1e-6 * sol.obj_val_dual.abs().max(1.0);
            Ok((sol.obj_val_dual.min(sol.obj_val) - margin).max(0.0))
        }
        other => Err(PlanError::LowerBound(format!("solver status {other:?}"))),
    }
}

/// How an answer was found.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(tag = "method", rename_all = "snake_case")]
pub enum Proof {
    /// Branch and bound: optimal.
    Exact,
    /// Heuristic, with a proven lower bound on the optimum.
    Heuristic {
        lower_bound_eur: f64,
        /// `(cost - bound) / cost`: the answer is at most this share above optimal.
        gap: f64,
    },
}

/// The answer with its proof: exact up to `exact_max_sites`, else heuristic
/// with its bound.
pub fn solve(problem: &Problem, exact_max_sites: usize) -> Result<(Choice, Proof), PlanError> {
    problem.check_reachable()?;
    if problem.n_sites <= exact_max_sites {
        let c = exact(problem).ok_or(PlanError::NoDemand)?;
        return Ok((c, Proof::Exact));
    }
    let c = heuristic(problem).ok_or(PlanError::NoDemand)?;
    let mut lb = lower_bound(problem)?;
    // With equal site costs, any set costs a whole number of sites.
    let c0 = problem.cost_eur[0];
    let equal = problem
        .cost_eur
        .iter()
        .all(|c| (c - c0).abs() <= 1e-12 * c0);
    if equal {
        lb = (lb / c0 - 1e-9).ceil() * c0;
    }
    if equal {
        // Every set of fewer sites than the bound fails; try the next sizes
        // exhaustively while that is cheap: when none of them serves enough,
        // the bound rises by one site.
        let mut k = (lb / c0).round() as usize;
        let mut budget = ENUMERATION_BUDGET;
        while (k as f64) * c0 < c.cost_eur - 1e-9 * c0 {
            let Some(count) = binomial(problem.n_sites, k).filter(|n| *n <= budget) else {
                break;
            };
            budget -= count;
            if any_feasible_of_size(problem, k) {
                break;
            }
            k += 1;
            lb = lb.max(k as f64 * c0);
        }
    }
    let lb = lb.min(c.cost_eur);
    Ok((
        c,
        Proof::Heuristic {
            lower_bound_eur: lb,
            gap: (c.cost_eur - lb) / c.cost_eur,
        },
    ))
}

/// Subsets the bound's exhaustive step may check in all.
pub const ENUMERATION_BUDGET: u64 = 600_000;

/// `n choose k`, `None` past `u64`.
#[must_use]
pub fn binomial(n: usize, k: usize) -> Option<u64> {
    if k > n {
        return Some(0);
    }
    let k = k.min(n - k);
    let mut r: u64 = 1;
    for i in 0..k {
        r = r.checked_mul((n - i) as u64)? / (i as u64 + 1);
    }
    Some(r)
}

/// Whether any set of exactly `k` sites serves enough points (every one tried).
#[must_use]
pub fn any_feasible_of_size(problem: &Problem, k: usize) -> bool {
    let n = problem.n_sites;
    if k > n || k < 3 {
        return false;
    }
    let mut idx: Vec<usize> = (0..k).collect();
    loop {
        let mask = idx.iter().fold(0 as Mask, |m, i| m | 1 << i);
        if problem.feasible(mask) {
            return true;
        }
        // Next combination in lexicographic order.
        let mut j = k;
        while j > 0 && idx[j - 1] == n - k + j - 1 {
            j -= 1;
        }
        if j == 0 {
            return false;
        }
        idx[j - 1] += 1;
        for t in j..k {
            idx[t] = idx[t - 1] + 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn assumptions() -> Assumptions {
        Assumptions {
            period_s: 2.4,
            rotations: 2,
            period_known: false,
            singular_hdop: 100.0,
        }
    }

    fn problem(
        sites: &[(f64, f64, f64)],
        points: &[(f64, f64)],
        omega: f64,
        share: f64,
    ) -> Problem {
        let s = Sites {
            positions_m: sites.iter().map(|(x, y, _)| Vector2::new(*x, *y)).collect(),
            sigma_s: vec![1e-4; sites.len()],
            cost_eur: sites.iter().map(|(_, _, c)| *c).collect(),
        };
        let p: Vec<Vector2<f64>> = points.iter().map(|(x, y)| Vector2::new(*x, *y)).collect();
        Problem::new(&s, &p, &assumptions(), omega, share).expect("problem")
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn branch_and_bound_equals_brute_force_on_small_networks(
            sites in proptest::collection::vec((-1500.0..1500.0f64, -1500.0..1500.0f64, 1.0..5.0f64), 3..9),
            points in proptest::collection::vec((-1000.0..1000.0f64, -1000.0..1000.0f64), 1..12),
            omega in 0.2..20.0f64,
            share in 0.3..1.0f64,
            equal_costs: bool,
        ) {
            let sites: Vec<(f64, f64, f64)> = sites
                .into_iter()
                .map(|(x, y, c)| (x, y, if equal_costs { 1.0 } else { c }))
                .collect();
            let pr = problem(&sites, &points, omega, share);
            let oracle = brute_force(&pr);
            let found = exact(&pr);
            prop_assert_eq!(found, oracle);
            if let Some(h) = heuristic(&pr) {
                let o = oracle.expect("the heuristic found a set, so one exists");
                prop_assert!(h.served >= pr.required);
                prop_assert!(h.cost_eur >= o.cost_eur - 1e-9);
            }
        }
    }

    #[test]
    fn the_lower_bound_is_below_the_optimum() {
        let sites: Vec<(f64, f64, f64)> = (0..10)
            .map(|k| {
                let a = f64::from(k) * std::f64::consts::TAU / 10.0;
                (1500.0 * a.cos(), 1000.0 * a.sin(), 1.0 + f64::from(k % 3))
            })
            .collect();
        let points: Vec<(f64, f64)> = (0..25)
            .map(|k| {
                (
                    -800.0 + 400.0 * f64::from(k % 5),
                    -600.0 + 300.0 * f64::from(k / 5),
                )
            })
            .collect();
        let pr = problem(&sites, &points, 1.0, 0.8);
        let best = exact(&pr).expect("reachable");
        let lb = lower_bound(&pr).expect("lp");
        assert!(
            lb <= best.cost_eur + 1e-9,
            "bound {lb} above optimum {}",
            best.cost_eur
        );
        assert!(lb > 0.0);
    }

    #[test]
    fn exhaustive_search_by_size_agrees_with_the_exact_optimum() {
        let sites: Vec<(f64, f64, f64)> = (0..9)
            .map(|k| {
                let a = f64::from(k) * std::f64::consts::TAU / 9.0;
                (1500.0 * a.cos(), 1000.0 * a.sin(), 1.0)
            })
            .collect();
        let points: Vec<(f64, f64)> = (0..16)
            .map(|k| {
                (
                    -900.0 + 600.0 * f64::from(k % 4),
                    -600.0 + 400.0 * f64::from(k / 4),
                )
            })
            .collect();
        let pr = problem(&sites, &points, 0.3, 0.9);
        let best = exact(&pr).expect("reachable");
        let k = best.mask.count_ones() as usize;
        assert!(any_feasible_of_size(&pr, k));
        assert!(!any_feasible_of_size(&pr, k - 1));
        assert_eq!(binomial(50, 4), Some(230_300));
    }

    #[test]
    fn an_unreachable_threshold_is_reported_with_the_best_error() {
        let pr = problem(
            &[(0.0, 0.0, 1.0), (500.0, 0.0, 1.0), (0.0, 500.0, 1.0)],
            &[(200.0, 200.0)],
            1e-4,
            1.0,
        );
        match solve(&pr, 16) {
            Err(PlanError::Unreachable { best_m, .. }) => assert!(best_m > 1e-4),
            other => panic!("expected unreachable, got {other:?}"),
        }
    }

    #[test]
    fn a_bad_share_is_rejected() {
        let s = Sites {
            positions_m: vec![Vector2::new(0.0, 0.0); 3],
            sigma_s: vec![1e-4; 3],
            cost_eur: vec![1.0; 3],
        };
        let e = Problem::new(&s, &[Vector2::zeros()], &assumptions(), 1.0, 1.5).expect_err("bad");
        assert!(e.to_string().contains("coverage share"), "{e}");
    }
}
