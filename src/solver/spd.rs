//! Cholesky factorisation of a symmetric positive-definite matrix over a subset
//! of its rows and columns (pure): the least-squares solver's normal matrices
//! hold every parameter of the most general model, and a fit estimates only some
//! of them (four of seven for a vessel that holds still).
//!
//! The factor is to the bit that of nalgebra's `Cholesky` over the whole matrix
//! with the parameters a fit holds fixed as identity rows, which the solver
//! used before: each entry is computed by the same operations in the same order
//! (a test checks it). This one skips the identity rows and has a kernel of
//! constant size for each size, which took 2.0 % off `locate`'s instructions
//! (docs/performance.md, tenth session). Its solutions multiply by the
//! reciprocals of the diagonal, kept with the factor, where nalgebra divides:
//! the substitutions are chains in which each step waits on the last, and a
//! division takes several times a multiplication's latency (they agree with
//! nalgebra's to rounding, tested). The inverse is formed as the solver formed
//! it before, from the triangle.

use nalgebra::{SMatrix, SVector};

/// Most parameters a factor takes: the solver's most general model has seven.
pub const MAX_PARAMETERS: usize = 7;

/// `$kernel::<N, M>(args)` for `M = $n`: each size a kernel of its own with
/// constant bounds, whose small arrays the compiler unrolls into registers.
/// (With the size left at run time the kernels took more instructions than
/// nalgebra's.)
macro_rules! for_size {
    ($n:expr, $kernel:ident::<$N:ident>($($arg:expr),*)) => {{
        const { assert!(MAX_PARAMETERS == 7, "one arm per size up to MAX_PARAMETERS") };
        match $n {
            0 => $kernel::<$N, 0>($($arg),*),
            1 => $kernel::<$N, 1>($($arg),*),
            2 => $kernel::<$N, 2>($($arg),*),
            3 => $kernel::<$N, 3>($($arg),*),
            4 => $kernel::<$N, 4>($($arg),*),
            5 => $kernel::<$N, 5>($($arg),*),
            6 => $kernel::<$N, 6>($($arg),*),
            7 => $kernel::<$N, 7>($($arg),*),
            _ => unreachable!("at most MAX_PARAMETERS parameters"),
        }
    }};
}

/// The lower factor `L` of `A = L L^T`, `A` cut down to the active parameters.
#[derive(Debug, Clone, Copy)]
pub struct ActiveCholesky<const N: usize> {
    /// `l[i][j]`, `j <= i < n`, over the active parameters in their order.
    l: [[f64; N]; N],
    /// `1 / l[i][i]`, `i < n`.
    inv_diag: [f64; N],
    /// The active parameters' indices into the whole vector: the first `n`.
    index: [usize; N],
    n: usize,
}

impl<const N: usize> Default for ActiveCholesky<N> {
    /// The factor of no parameters.
    fn default() -> Self {
        Self {
            l: [[0.0; N]; N],
            inv_diag: [0.0; N],
            index: [0; N],
            n: 0,
        }
    }
}

impl<const N: usize> ActiveCholesky<N> {
    /// Factors the rows and columns of `a` that `active` marks (the rest of `a`
    /// is not read). `None` unless that part is positive definite (a zero, a
    /// negative or a NaN pivot).
    #[must_use]
    pub fn new(a: &SMatrix<f64, N, N>, active: &[bool; N]) -> Option<Self> {
        let mut c = Self::default();
        c.factor(a, active, 0.0).then_some(c)
    }

    /// Factors `a` as [`ActiveCholesky::new`] does, with its diagonal scaled by
    /// `1 + damping` (Levenberg–Marquardt's), in place: the solver refactors
    /// in every iteration, and moving the factor about cost more than the
    /// factoring. Whether the factor exists; if not, `self` holds the factor
    /// of no parameters (whose solutions and inverse are zero).
    #[must_use]
    pub fn factor(&mut self, a: &SMatrix<f64, N, N>, active: &[bool; N], damping: f64) -> bool {
        const { assert!(N <= MAX_PARAMETERS) };
        let mut n = 0;
        for (i, _) in active.iter().enumerate().filter(|(_, on)| **on) {
            self.index[n] = i;
            n += 1;
        }
        self.n = n;
        let positive = for_size!(
            n,
            factor_kernel::<N>(
                a,
                &self.index,
                1.0 + damping,
                &mut self.l,
                &mut self.inv_diag
            )
        );
        if !positive {
            self.n = 0;
        }
        positive
    }

    /// `x` with `A x = b` on the active parameters; the others come out zero
    /// (and their entries of `b` are not read).
    #[must_use]
    pub fn solve(&self, b: &SVector<f64, N>) -> SVector<f64, N> {
        let mut x = SVector::zeros();
        for_size!(
            self.n,
            substitute_kernel::<N>(&self.l, &self.inv_diag, &self.index, b, &mut x)
        );
        x
    }

    /// The inverse of `A` on the active parameters, zero elsewhere: formed as
    /// `L^-T L^-1` from the triangle (LAPACK's `potri`), a third of the
    /// arithmetic of solving against the identity's columns.
    #[must_use]
    pub fn inverse(&self) -> SMatrix<f64, N, N> {
        let mut inv = SMatrix::zeros();
        for_size!(
            self.n,
            invert_kernel::<N>(&self.l, &self.inv_diag, &self.index, &mut inv)
        );
        inv
    }
}

/// Factors the `M` active rows and columns of `a` (at `index`), its diagonal
/// times `diagonal_scale`, into `out`, and the reciprocals of its diagonal
/// into `out_inv_diag`; whether every pivot was positive.
#[allow(clippy::needless_range_loop)] // index loops over the triangle
fn factor_kernel<const N: usize, const M: usize>(
    a: &SMatrix<f64, N, N>,
    index: &[usize; N],
    diagonal_scale: f64,
    out: &mut [[f64; N]; N],
    out_inv_diag: &mut [f64; N],
) -> bool {
    let mut l = [[0.0; M]; M];
    for j in 0..M {
        l[j][j] = a[(index[j], index[j])] * diagonal_scale;
        for i in j + 1..M {
            l[i][j] = a[(index[i], index[j])];
        }
    }
    // Column by column, each less its earlier columns, as nalgebra does.
    for j in 0..M {
        for k in 0..j {
            let f = l[j][k];
            for i in j..M {
                l[i][j] -= f * l[i][k];
            }
        }
        let pivot = l[j][j];
        if !(pivot > 0.0) {
            return false;
        }
        let d = pivot.sqrt();
        l[j][j] = d;
        for i in j + 1..M {
            l[i][j] /= d;
        }
    }
    for j in 0..M {
        for i in j..M {
            out[i][j] = l[i][j];
        }
        out_inv_diag[j] = 1.0 / l[j][j];
    }
    true
}

/// `x` (at `index`) from `L L^T x = b` over the first `M` parameters.
fn substitute_kernel<const N: usize, const M: usize>(
    l: &[[f64; N]; N],
    inv_diag: &[f64; N],
    index: &[usize; N],
    b: &SVector<f64, N>,
    x: &mut SVector<f64, N>,
) {
    let mut y = [0.0; M];
    for i in 0..M {
        y[i] = b[index[i]];
    }
    // L y' = y, then L^T x = y'.
    for i in 0..M {
        let c = y[i] * inv_diag[i];
        y[i] = c;
        for r in i + 1..M {
            y[r] -= c * l[r][i];
        }
    }
    for i in (0..M).rev() {
        let mut dot = 0.0;
        for r in i + 1..M {
            dot += l[r][i] * y[r];
        }
        y[i] = (y[i] - dot) * inv_diag[i];
    }
    for i in 0..M {
        x[index[i]] = y[i];
    }
}

/// `(L L^T)^-1` over the first `M` parameters into `inv` (at `index`).
#[allow(clippy::needless_range_loop)] // index loops over the triangle
fn invert_kernel<const N: usize, const M: usize>(
    l: &[[f64; N]; N],
    inv_diag: &[f64; N],
    index: &[usize; N],
    inv: &mut SMatrix<f64, N, N>,
) {
    // `w = L^-1`, lower triangular, by forward substitution column by column.
    let mut w = [[0.0; M]; M];
    for j in 0..M {
        w[j][j] = inv_diag[j];
        for i in j + 1..M {
            let mut s = 0.0;
            for k in j..i {
                s += l[i][k] * w[k][j];
            }
            w[i][j] = -s * inv_diag[i];
        }
    }
    for a in 0..M {
        for b in 0..=a {
            let mut s = 0.0;
            for k in a..M {
                s += w[k][a] * w[k][b];
            }
            let (ia, ib) = (index[a], index[b]);
            inv[(ia, ib)] = s;
            inv[(ib, ia)] = s;
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::SMatrix;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    const N: usize = 7;

    /// Our solution against nalgebra's: a multiplication by the reciprocal
    /// where nalgebra divides leaves them the same to rounding, which the
    /// substitutions amplify by the matrix's condition (up to about 1e8 for
    /// these, `normal_matrix`): each entry within `SOLUTION_RELATIVE` of its
    /// own size (seen: under 1e-12); zero on the inactive parameters.
    fn assert_same_solution(
        ours: &SVector<f64, N>,
        theirs: &SVector<f64, N>,
        active: &[bool; N],
        case: usize,
    ) {
        const SOLUTION_RELATIVE: f64 = 1e-10;
        for i in 0..N {
            let (o, t) = (ours[i], theirs[i]);
            if active[i] {
                assert!(
                    (o - t).abs() <= SOLUTION_RELATIVE * t.abs(),
                    "case {case}, x[{i}]: {o} vs {t}"
                );
            } else {
                assert_eq!(o, 0.0, "case {case}, x[{i}]");
            }
        }
    }

    /// A random positive-definite matrix of badly scaled parameters (as the
    /// solver's are: metres, m/s, seconds), with the inactive parameters' rows
    /// and columns the identity, as nalgebra needs them to leave the active
    /// ones alone.
    fn normal_matrix(rng: &mut ChaCha8Rng, active: &[bool; N]) -> SMatrix<f64, N, N> {
        let scale: [f64; N] = [1e4, 1e4, 1e3, 1e3, 1.0, 1e2, 1e1];
        let mut n = SMatrix::<f64, N, N>::zeros();
        for _ in 0..12 {
            let g = SVector::<f64, N>::from_fn(|a, _| scale[a] * rng.random_range(-1.0..1.0));
            n += g * g.transpose();
        }
        for a in (0..N).filter(|a| !active[*a]) {
            for b in 0..N {
                n[(a, b)] = 0.0;
                n[(b, a)] = 0.0;
            }
            n[(a, a)] = 1.0;
        }
        n
    }

    /// `a` with NaN in every entry of an inactive row or column: what
    /// [`ActiveCholesky`] must not read.
    fn poisoned(a: &SMatrix<f64, N, N>, active: &[bool; N]) -> SMatrix<f64, N, N> {
        SMatrix::from_fn(|i, j| {
            if active[i] && active[j] {
                a[(i, j)]
            } else {
                f64::NAN
            }
        })
    }

    fn random_active(rng: &mut ChaCha8Rng) -> [bool; N] {
        std::array::from_fn(|_| rng.random_bool(0.7))
    }

    /// Calls `check` with the case number, the generator, a random active set
    /// and a normal matrix for it, `cases` times from `seed`.
    fn for_random_normal_matrices(
        seed: u64,
        cases: usize,
        mut check: impl FnMut(usize, &mut ChaCha8Rng, [bool; N], SMatrix<f64, N, N>),
    ) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for case in 0..cases {
            let active = random_active(&mut rng);
            let a = normal_matrix(&mut rng, &active);
            check(case, &mut rng, active, a);
        }
    }

    /// The right-hand side, zero on the inactive parameters (as nalgebra needs
    /// for its identity rows to give a zero step there).
    fn rhs(rng: &mut ChaCha8Rng, active: &[bool; N]) -> SVector<f64, N> {
        SVector::from_fn(|i, _| {
            if active[i] {
                rng.random_range(-1.0..1.0)
            } else {
                0.0
            }
        })
    }

    #[test]
    fn the_factor_is_nalgebras_to_the_bit_and_solves_to_rounding_without_the_inactive_rows() {
        for_random_normal_matrices(7, 500, |case, rng, active, a| {
            let b = rhs(rng, &active);
            let theirs = nalgebra::Cholesky::new(a).expect("positive definite");
            let ours = ActiveCholesky::new(&poisoned(&a, &active), &active).expect("factor");
            let index: Vec<usize> = (0..N).filter(|i| active[*i]).collect();
            for (r, &i) in index.iter().enumerate() {
                for (c, &j) in index.iter().enumerate().take(r + 1) {
                    assert_eq!(
                        ours.l[r][c].to_bits(),
                        theirs.l_dirty()[(i, j)].to_bits(),
                        "case {case}, L({i}, {j})"
                    );
                }
            }
            assert_same_solution(&ours.solve(&b), &theirs.solve(&b), &active, case);
        });
    }

    #[test]
    fn the_inverse_is_nalgebras_on_the_active_parameters_and_zero_elsewhere() {
        for_random_normal_matrices(8, 500, |case, _, active, a| {
            let theirs = nalgebra::Cholesky::new(a)
                .expect("positive definite")
                .inverse();
            let ours = ActiveCholesky::new(&poisoned(&a, &active), &active)
                .expect("factor")
                .inverse();
            for i in 0..N {
                for j in 0..N {
                    let want = if active[i] && active[j] {
                        theirs[(i, j)]
                    } else {
                        0.0
                    };
                    let tol = 1e-9 * (theirs[(i, i)] * theirs[(j, j)]).sqrt();
                    assert!(
                        (ours[(i, j)] - want).abs() <= tol,
                        "case {case}, ({i}, {j}): {} against {want}",
                        ours[(i, j)]
                    );
                }
            }
            let identity_on_active =
                SMatrix::<f64, N, N>::from_fn(|i, j| if i == j && active[i] { 1.0 } else { 0.0 });
            let residual = (a * ours - identity_on_active).abs().max();
            assert!(
                residual < 1e-6,
                "case {case}: A A^-1 - I reaches {residual}"
            );
        });
    }

    #[test]
    fn damping_factors_the_matrix_with_its_active_diagonal_scaled() {
        for_random_normal_matrices(9, 200, |case, rng, active, a| {
            let lambda = 10f64.powf(rng.random_range(-9.0..3.0));
            let mut damped = a;
            for i in (0..N).filter(|i| active[*i]) {
                damped[(i, i)] *= 1.0 + lambda;
            }
            let b = rhs(rng, &active);
            let mut ours = ActiveCholesky::default();
            assert!(ours.factor(&a, &active, lambda), "case {case}");
            let theirs = nalgebra::Cholesky::new(damped).expect("positive definite");
            assert_same_solution(&ours.solve(&b), &theirs.solve(&b), &active, case);
        });
    }

    #[test]
    fn a_factor_refactored_in_place_forgets_the_last_one_even_after_a_failure() {
        let mut rng = ChaCha8Rng::seed_from_u64(10);
        let mut c = ActiveCholesky::default();
        let all = [true; N];
        let a = normal_matrix(&mut rng, &all);
        assert!(c.factor(&a, &all, 0.0));
        // A failed factor holds no parameters: no step, no variance.
        let mut bad = a;
        bad[(3, 3)] = -1.0;
        assert!(!c.factor(&bad, &all, 0.0));
        let b = rhs(&mut rng, &all);
        assert_eq!(c.solve(&b), SVector::<f64, N>::zeros());
        assert_eq!(c.inverse(), SMatrix::<f64, N, N>::zeros());
        // Then a smaller active set, as a static fit after a turn fit has.
        let fewer = [true, true, false, false, true, true, false];
        let a = normal_matrix(&mut rng, &fewer);
        assert!(c.factor(&a, &fewer, 0.0));
        let fresh = ActiveCholesky::new(&a, &fewer).expect("factor");
        assert_eq!(c.solve(&b), fresh.solve(&b));
        assert_eq!(c.inverse(), fresh.inverse());
    }

    #[test]
    fn a_matrix_that_is_not_positive_definite_on_the_active_parameters_has_no_factor() {
        let mut a = SMatrix::<f64, 3, 3>::identity();
        a[(1, 1)] = -1.0;
        assert!(ActiveCholesky::new(&a, &[true, true, true]).is_none());
        assert!(
            ActiveCholesky::new(&a, &[true, false, true]).is_some(),
            "row 1 is not read"
        );
        a[(0, 0)] = 0.0;
        assert!(ActiveCholesky::new(&a, &[true, false, true]).is_none());
        a[(0, 0)] = f64::NAN;
        assert!(ActiveCholesky::new(&a, &[true, false, false]).is_none());
        // Singular: the second row is twice the first.
        let s = SMatrix::<f64, 2, 2>::new(1.0, 2.0, 2.0, 4.0);
        assert!(ActiveCholesky::new(&s, &[true, true]).is_none());
    }

    #[test]
    fn no_active_parameter_gives_a_zero_solution_and_inverse() {
        let a = SMatrix::<f64, 2, 2>::identity();
        let c = ActiveCholesky::new(&a, &[false, false]).expect("empty factor");
        assert_eq!(
            c.solve(&SVector::from([1.0, 2.0])),
            SVector::<f64, 2>::zeros()
        );
        assert_eq!(c.inverse(), SMatrix::<f64, 2, 2>::zeros());
    }
}
