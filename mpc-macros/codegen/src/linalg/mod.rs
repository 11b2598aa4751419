//! The small dense linear algebra the macro does at compile time, written here so the macro's
//! build stays short: the zero-order hold's matrix exponential ([`expm`]), the LQR terminal
//! weight's Riccati equation ([`dare`]), the symmetric eigenvalues that check a weight
//! matrix ([`symmetric_eigenvalues`]) and the inverse Cholesky factor of mode `qp`'s
//! constant Hessian ([`Matrix::inverse_cholesky_factor`]). Matrices are a few dozen rows at most.

mod expm;
mod riccati;

pub use expm::expm;
pub use riccati::{RiccatiError, dare, gain};

use std::ops::{Index, IndexMut};

/// A dense row-major matrix.
#[derive(Clone, Debug, PartialEq)]
pub struct Matrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

impl Index<(usize, usize)> for Matrix {
    type Output = f64;
    fn index(&self, (i, j): (usize, usize)) -> &f64 {
        &self.data[i * self.cols + j]
    }
}

impl IndexMut<(usize, usize)> for Matrix {
    fn index_mut(&mut self, (i, j): (usize, usize)) -> &mut f64 {
        &mut self.data[i * self.cols + j]
    }
}

impl Matrix {
    /// `rows x cols` zeros.
    pub fn zeros(rows: usize, cols: usize) -> Matrix {
        Matrix {
            rows,
            cols,
            data: vec![0.0; rows * cols],
        }
    }

    /// The `n x n` identity.
    pub fn identity(n: usize) -> Matrix {
        Matrix::from_fn(n, n, |i, j| f64::from(u8::from(i == j)))
    }

    /// The matrix whose entry `(i, j)` is `f(i, j)`.
    pub fn from_fn(rows: usize, cols: usize, f: impl Fn(usize, usize) -> f64) -> Matrix {
        let data = (0..rows * cols).map(|k| f(k / cols, k % cols)).collect();
        Matrix { rows, cols, data }
    }

    /// Rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// The product `self * other`.
    pub fn mul(&self, other: &Matrix) -> Matrix {
        assert_eq!(self.cols, other.rows, "inner dimensions agree");
        let mut out = Matrix::zeros(self.rows, other.cols);
        for i in 0..self.rows {
            for k in 0..self.cols {
                let a = self[(i, k)];
                if a == 0.0 {
                    continue;
                }
                for j in 0..other.cols {
                    out[(i, j)] += a * other[(k, j)];
                }
            }
        }
        out
    }

    /// `self + c other`.
    pub fn add_scaled(&self, c: f64, other: &Matrix) -> Matrix {
        assert_eq!((self.rows, self.cols), (other.rows, other.cols));
        let data = self
            .data
            .iter()
            .zip(&other.data)
            .map(|(a, b)| a + c * b)
            .collect();
        Matrix { data, ..*self }
    }

    /// `c self`.
    pub fn scale(&self, c: f64) -> Matrix {
        Matrix {
            data: self.data.iter().map(|a| c * a).collect(),
            ..*self
        }
    }

    /// The transpose.
    pub fn transpose(&self) -> Matrix {
        Matrix::from_fn(self.cols, self.rows, |i, j| self[(j, i)])
    }

    /// `(self + self') / 2`.
    pub fn symmetric_part(&self) -> Matrix {
        Matrix::from_fn(self.rows, self.cols, |i, j| {
            0.5 * (self[(i, j)] + self[(j, i)])
        })
    }

    /// The largest absolute entry.
    pub fn max_abs(&self) -> f64 {
        self.data.iter().fold(0.0, |m, a| m.max(a.abs()))
    }

    /// The induced infinity norm: the largest absolute row sum.
    pub fn norm_inf(&self) -> f64 {
        (0..self.rows)
            .map(|i| (0..self.cols).map(|j| self[(i, j)].abs()).sum::<f64>())
            .fold(0.0, f64::max)
    }

    /// The block of `rows x cols` entries from `(i, j)`.
    pub fn block(&self, (i, j): (usize, usize), (rows, cols): (usize, usize)) -> Matrix {
        Matrix::from_fn(rows, cols, |a, b| self[(i + a, j + b)])
    }

    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.data.iter().all(|a| a.is_finite())
    }

    /// `X` with `self X = b`, by LU with partial pivoting; `None` when `self` is singular to
    /// working precision.
    pub fn solve(&self, b: &Matrix) -> Option<Matrix> {
        let n = self.rows;
        assert_eq!((n, n), (self.rows, self.cols), "a square system");
        assert_eq!(b.rows, n, "one right-hand side row per equation");
        let (mut a, mut x) = (self.clone(), b.clone());
        let scale = a.max_abs();
        for c in 0..n {
            let p = (c..n).max_by(|&i, &j| a[(i, c)].abs().total_cmp(&a[(j, c)].abs()))?;
            let pivot = a[(p, c)].abs();
            if pivot.is_nan() || pivot <= scale * 1e-14 {
                return None;
            }
            for j in 0..n {
                a.data.swap(c * n + j, p * n + j);
            }
            for j in 0..x.cols {
                x.data.swap(c * x.cols + j, p * x.cols + j);
            }
            for i in c + 1..n {
                let f = a[(i, c)] / a[(c, c)];
                for j in c..n {
                    a[(i, j)] -= f * a[(c, j)];
                }
                for j in 0..x.cols {
                    x[(i, j)] -= f * x[(c, j)];
                }
            }
        }
        for c in (0..n).rev() {
            for j in 0..x.cols {
                let mut v = x[(c, j)];
                for k in c + 1..n {
                    v -= a[(c, k)] * x[(k, j)];
                }
                x[(c, j)] = v / a[(c, c)];
            }
        }
        x.is_finite().then_some(x)
    }

    /// `L^-1` for `self = L L'` (Cholesky, then forward substitution against the identity);
    /// `None` when `self` is not positive definite to working precision.
    pub fn inverse_cholesky_factor(&self) -> Option<Matrix> {
        let n = self.rows;
        assert_eq!((n, n), (self.rows, self.cols), "a square matrix");
        let mut l = Matrix::zeros(n, n);
        for j in 0..n {
            let d = self[(j, j)] - (0..j).map(|k| l[(j, k)] * l[(j, k)]).sum::<f64>();
            if d.is_nan() || d <= 0.0 {
                return None;
            }
            l[(j, j)] = d.sqrt();
            for i in j + 1..n {
                let s = self[(i, j)] - (0..j).map(|k| l[(i, k)] * l[(j, k)]).sum::<f64>();
                l[(i, j)] = s / l[(j, j)];
            }
        }
        let mut inv = Matrix::zeros(n, n);
        for c in 0..n {
            for i in c..n {
                let e = f64::from(u8::from(i == c));
                let s = e - (c..i).map(|k| l[(i, k)] * inv[(k, c)]).sum::<f64>();
                inv[(i, c)] = s / l[(i, i)];
            }
        }
        inv.is_finite().then_some(inv)
    }
}

/// The eigenvalues of a symmetric matrix, ascending: cyclic Jacobi rotations (Golub & Van
/// Loan 8.5) until the off-diagonal part is at rounding.
pub fn symmetric_eigenvalues(m: &Matrix) -> Vec<f64> {
    let n = m.rows;
    let mut a = m.symmetric_part();
    let total = a.max_abs();
    for _sweep in 0..100 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |j| *j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[(i, j)] * a[(i, j)])
            .sum();
        if off.sqrt() <= f64::EPSILON * total {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                if a[(p, q)] == 0.0 {
                    continue;
                }
                let theta = (a[(q, q)] - a[(p, p)]) / (2.0 * a[(p, q)]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (akp, akq) = (a[(k, p)], a[(k, q)]);
                    a[(k, p)] = c * akp - s * akq;
                    a[(k, q)] = s * akp + c * akq;
                }
                for k in 0..n {
                    let (apk, aqk) = (a[(p, k)], a[(q, k)]);
                    a[(p, k)] = c * apk - s * aqk;
                    a[(q, k)] = s * apk + c * aqk;
                }
            }
        }
    }
    let mut d: Vec<f64> = (0..n).map(|i| a[(i, i)]).collect();
    d.sort_by(f64::total_cmp);
    d
}

/// The smallest eigenvalue of the symmetric `m` if it is below `-1e-12` of `m`'s largest
/// entry (beyond the rounding of a semidefinite matrix typed in decimals): `None` when `m`
/// is positive semidefinite.
pub fn negative_eigenvalue(m: &Matrix) -> Option<f64> {
    let lowest = symmetric_eigenvalues(m).first().copied().unwrap_or(0.0);
    (lowest < -1e-12 * m.max_abs()).then_some(lowest)
}

/// Whether the spectral radius of `m` is below 1: some `|m^(2^j)|_inf < 1` proves it; norms
/// that grow past 1e100, or neither within 60 squarings, say it is not.
pub fn is_schur_stable(m: &Matrix) -> bool {
    let mut p = m.clone();
    for _ in 0..60 {
        let norm = p.norm_inf();
        if norm < 1.0 {
            return true;
        }
        if norm.is_nan() || norm >= 1e100 {
            return false;
        }
        p = p.mul(&p);
    }
    false
}
