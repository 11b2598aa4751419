//! The factor of `H` the dual active-set method starts from.

use super::problem::{QpStatus, all_finite};
use crate::real::Real;

/// `J0 = L^-T`, where `H = L L'` is the Cholesky factorisation of the Hessian.
///
/// Computing it is the only O(N^3) part of a solve. When `H` does not change between solves
/// (a time-invariant MPC), compute it once, or have the code generator emit it as a constant
/// through the rows of `L^-1`, and pass it to
/// [`DenseQpSolver::solve_factored`](super::DenseQpSolver::solve_factored).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpFactor<T, const N: usize> {
    /// Row `k` of `L^-1` (equivalently column `k` of `J0`).
    pub(crate) l_inv: [[T; N]; N],
    /// Whether `L` is lower triangular, so row `k` of `L^-1` is zero after entry `k` (a
    /// factor by the Riccati recursion is block upper triangular in the moves instead).
    pub(crate) triangular: bool,
}

impl<T: Real, const N: usize> QpFactor<T, N> {
    /// Factorises `H` (reading its lower triangle). `Err(NonFinite)` for a non-finite entry,
    /// `Err(NotConvex)` when a pivot is not positive relative to the largest diagonal entry.
    pub fn new(h: &[[T; N]; N]) -> Result<Self, QpStatus> {
        if !h.iter().all(|row| all_finite(row)) {
            return Err(QpStatus::NonFinite);
        }
        let mut factor = Self::zeros();
        factor.refactor(h)?;
        Ok(factor)
    }

    /// A factor of zeros, to be set by [`QpFactor::refactor`]; all zero bits, so that a
    /// controller holding one can be a constant (not taken as triangular until set).
    pub const fn zeros() -> Self {
        Self {
            l_inv: [[T::ZERO; N]; N],
            triangular: false,
        }
    }

    /// Factorises `H` into this factor's own storage, as [`QpFactor::new`] does, with no
    /// `N x N` temporary on the stack: a generated controller whose constant Hessian is too
    /// large to emit as a literal factorises it this way once, when it is made. On `Err`
    /// the factor is not one of `H`.
    pub fn refactor(&mut self, h: &[[T; N]; N]) -> Result<(), QpStatus> {
        if !h.iter().all(|row| all_finite(row)) {
            return Err(QpStatus::NonFinite);
        }
        self.triangular = true;
        factorise_into(h, &mut self.l_inv)
    }

    /// The factor of the leading `K x K` block of `H`, when `H` is block diagonal there.
    pub(crate) fn leading<const K: usize>(&self) -> QpFactor<T, K> {
        QpFactor {
            l_inv: core::array::from_fn(|i| core::array::from_fn(|j| self.l_inv[i][j])),
            triangular: self.triangular,
        }
    }

    /// Row `k` of `L^-1`, for each `k` (`J0 = L^-T`; `L` is lower triangular unless the
    /// factor came from [`crate::stagewise::LqStages::factor`]).
    pub fn rows_of_l_inv(&self) -> &[[T; N]; N] {
        &self.l_inv
    }
}

/// Writes the rows of `L_chol^-1` (`H = L_chol L_chol'`) into `out`; `h` is assumed finite
/// (a non-finite entry shows as a failed pivot, `NotConvex`). Works in place (the `LDL'`
/// factor is formed in `out`, then inverted and scaled there), so a solver factorises
/// straight into its workspace and no N x N temporary lands on the stack.
pub(crate) fn factorise_into<T: Real, const N: usize>(
    h: &[[T; N]; N],
    out: &mut [[T; N]; N],
) -> Result<(), QpStatus> {
    let mut max_diag = T::ZERO;
    for (i, row) in h.iter().enumerate() {
        max_diag = max_diag.max(row[i].abs());
    }
    let pivot_floor = T::EPSILON * max_diag;
    // The envelope: row i of H (lower triangle) is zero left of column `first[i]`. The
    // factor keeps that envelope, so the loops run only inside it: a QP whose slacks have a
    // diagonal Hessian block costs the dense block's cube, not the whole problem's.
    let mut first = [0usize; N];
    for (i, row) in h.iter().enumerate() {
        first[i] = row[..i].iter().position(|x| *x != T::ZERO).unwrap_or(i);
    }
    // H = L D L' with L unit lower triangular (into `out`), then L_chol^-1 = D^-1/2 L^-1.
    // The LDL' form keeps square roots off the critical path: one division per column is
    // all the recurrence waits for, and the N square roots at the end are independent.
    let mut d_of = [T::ZERO; N];
    let mut inv_d = [T::ZERO; N];
    let mut w = [T::ZERO; N];
    for row in out.iter_mut() {
        *row = [T::ZERO; N];
    }
    for j in 0..N {
        let mut d = h[j][j];
        for k in first[j]..j {
            w[k] = out[j][k] * d_of[k];
            d -= out[j][k] * w[k];
        }
        // NaN from overflowing data is caught too.
        if d.is_nan() || d <= pivot_floor || !d.is_finite() {
            return Err(QpStatus::NotConvex);
        }
        let inv = T::ONE / d;
        d_of[j] = d;
        inv_d[j] = inv;
        out[j][j] = T::ONE;
        for i in j + 1..N {
            if j < first[i] {
                continue;
            }
            let mut s = h[i][j];
            for k in first[i].max(first[j])..j {
                s -= out[i][k] * w[k];
            }
            out[i][j] = s * inv;
        }
    }
    // L^-1 in place (unit diagonal, so no division), column by column from the left:
    // column i of the inverse needs only columns >= i of L, which are not yet overwritten,
    // and the entries of its own column above the current row, which already are. Row k
    // of L is zero left of `first[k]`, which bounds each sum.
    for i in 0..N {
        for k in i + 1..N {
            let mut s = out[k][i];
            for j in (i + 1).max(first[k])..k {
                s += out[k][j] * out[j][i];
            }
            out[k][i] = -s;
        }
    }
    // Row k of L_chol^-1 is row k of L^-1 over sqrt(d_k).
    for (row, inv) in out.iter_mut().zip(inv_d.iter()) {
        let scale = inv.sqrt();
        for x in row.iter_mut() {
            *x *= scale;
        }
    }
    Ok(())
}

/// Sets `factor` to one the code generator computed for a block-diagonal `H` (unchecked),
/// in place: `L^-1`'s leading `K x K` block `block`, then its diagonal in runs of equal
/// values, `(count, value)`, filling the rest.
pub fn block_factor<T: Real, const N: usize, const K: usize>(
    factor: &mut QpFactor<T, N>,
    block: &[[f64; K]; K],
    diagonal: &[(usize, f64)],
) {
    let l_inv = &mut factor.l_inv;
    for row in l_inv.iter_mut() {
        row.fill(T::ZERO);
    }
    for (row, given) in l_inv.iter_mut().zip(block) {
        for (x, v) in row.iter_mut().zip(given) {
            *x = T::from_f64(*v);
        }
    }
    let mut i = K;
    for &(count, value) in diagonal {
        for _ in 0..count {
            if i < N {
                l_inv[i][i] = T::from_f64(value);
            }
            i += 1;
        }
    }
    factor.triangular = true;
}
