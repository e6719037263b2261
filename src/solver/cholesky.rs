//! Cholesky factorisation of the active block of a small symmetric matrix, for
//! the least-squares solver's normal equations: the parameters a model holds
//! fixed are left out of the factor instead of being carried as identity rows,
//! and fixed-size arrays keep it free of allocation and of nalgebra's generic
//! dimension handling (which cost the solver a fifth of its time).

use nalgebra::{SMatrix, SVector};

/// `L` with `L L^T = A[active, active]`, `A` symmetric positive definite.
#[derive(Debug, Clone)]
pub(crate) struct Factor<const N: usize> {
    /// Lower triangle, in the packed (active-only) index space.
    l: [[f64; N]; N],
    /// Packed index -> index of `A`.
    map: [usize; N],
    n: usize,
}

impl<const N: usize> Factor<N> {
    /// Factors the rows and columns of `a` marked in `active` (only its lower
    /// triangle is read). `None` when that block is not positive definite
    /// (a pivot not above zero, or not a number).
    pub(crate) fn new(a: &SMatrix<f64, N, N>, active: &[bool; N]) -> Option<Self> {
        let mut map = [0; N];
        let mut n = 0;
        for (i, on) in active.iter().enumerate() {
            if *on {
                map[n] = i;
                n += 1;
            }
        }
        let mut l = [[0.0; N]; N];
        for j in 0..n {
            let mut d = a[(map[j], map[j])];
            for k in 0..j {
                d -= l[j][k] * l[j][k];
            }
            if !(d > 0.0) {
                return None;
            }
            let djj = d.sqrt();
            l[j][j] = djj;
            let inv = 1.0 / djj;
            for i in j + 1..n {
                let mut s = a[(map[i], map[j])];
                for k in 0..j {
                    s -= l[i][k] * l[j][k];
                }
                l[i][j] = s * inv;
            }
        }
        Some(Self { l, map, n })
    }

    /// `x` with `A x = b` on the active block; inactive components are zero.
    pub(crate) fn solve(&self, b: &SVector<f64, N>) -> SVector<f64, N> {
        let (l, n) = (&self.l, self.n);
        let mut y = [0.0; N];
        for i in 0..n {
            let mut s = b[self.map[i]];
            for k in 0..i {
                s -= l[i][k] * y[k];
            }
            y[i] = s / l[i][i];
        }
        for i in (0..n).rev() {
            let mut s = y[i];
            for k in i + 1..n {
                s -= l[k][i] * y[k];
            }
            y[i] = s / l[i][i];
        }
        let mut x = SVector::<f64, N>::zeros();
        for i in 0..n {
            x[self.map[i]] = y[i];
        }
        x
    }

    /// The inverse of the active block, in place in an `N x N` matrix whose
    /// inactive rows and columns are zero.
    pub(crate) fn inverse(&self) -> SMatrix<f64, N, N> {
        let (l, n) = (&self.l, self.n);
        // M = L^-1 (lower triangular), then A^-1 = M^T M.
        let mut m = [[0.0; N]; N];
        for j in 0..n {
            m[j][j] = 1.0 / l[j][j];
            for i in j + 1..n {
                let mut s = 0.0;
                for k in j..i {
                    s -= l[i][k] * m[k][j];
                }
                m[i][j] = s / l[i][i];
            }
        }
        let mut inv = SMatrix::<f64, N, N>::zeros();
        for i in 0..n {
            for j in 0..=i {
                let mut s = 0.0;
                for k in i..n {
                    s += m[k][i] * m[k][j];
                }
                inv[(self.map[i], self.map[j])] = s;
                inv[(self.map[j], self.map[i])] = s;
            }
        }
        inv
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use nalgebra::{Matrix4, Vector4};

    fn spd() -> Matrix4<f64> {
        let b = Matrix4::new(
            2.0, 0.3, -0.1, 0.5, 0.1, 1.5, 0.2, -0.3, 0.0, 0.4, 3.0, 0.2, 0.7, -0.2, 0.1, 1.2,
        );
        b * b.transpose() + Matrix4::identity() * 0.1
    }

    #[test]
    fn solve_and_inverse_match_nalgebra_on_the_full_matrix() {
        let a = spd();
        let f = Factor::new(&a, &[true; 4]).expect("positive definite");
        let b = Vector4::new(1.0, -2.0, 0.5, 3.0);
        let want = a.cholesky().expect("spd").solve(&b);
        assert_abs_diff_eq!(f.solve(&b), want, epsilon = 1e-12);
        let inv = a.try_inverse().expect("invertible");
        assert_abs_diff_eq!(f.inverse(), inv, epsilon = 1e-12);
    }

    #[test]
    fn inactive_rows_are_left_out_and_come_back_as_zero() {
        let a = spd();
        let active = [true, false, true, true];
        let f = Factor::new(&a, &active).expect("positive definite");
        let b = Vector4::new(1.0, 99.0, 0.5, 3.0);
        let x = f.solve(&b);
        assert_eq!(x[1], 0.0);
        // The same system with the inactive row and column made the identity
        // and its right-hand side zero.
        let mut a1 = a;
        for k in 0..4 {
            a1[(1, k)] = 0.0;
            a1[(k, 1)] = 0.0;
        }
        a1[(1, 1)] = 1.0;
        let mut b1 = b;
        b1[1] = 0.0;
        assert_abs_diff_eq!(x, a1.cholesky().expect("spd").solve(&b1), epsilon = 1e-12);
        let mut inv1 = a1.try_inverse().expect("invertible");
        inv1[(1, 1)] = 0.0;
        assert_abs_diff_eq!(f.inverse(), inv1, epsilon = 1e-12);
    }

    #[test]
    fn an_indefinite_matrix_is_refused() {
        let mut a = spd();
        a[(2, 2)] = -1.0;
        assert!(Factor::new(&a, &[true; 4]).is_none());
        a[(2, 2)] = f64::NAN;
        assert!(Factor::new(&a, &[true; 4]).is_none());
    }
}
