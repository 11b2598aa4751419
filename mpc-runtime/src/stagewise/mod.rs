//! The linearisation of an unblocked horizon kept stage by stage, and the two things the
//! dense QP needs from it computed from the stages in O(N^2) instead of O(N^3): the
//! condensed Hessian and gradient ([`LqStages::condense`]), and the factor of that Hessian
//! the dual active-set method starts from ([`LqStages::factor`]), by a Riccati recursion.
//!
//! Why this path and not another: with every stage its own move, the condensed Hessian of
//! `N` stages of `m` inputs has `N m` variables, and the dense path's symbolic condensing
//! and its Cholesky factorisation and inversion grow as `N^3`. Chained through the stages,
//! the Hessian's block `(i, j)` is `G_i A_i-1 .. A_j+1 B_j` (a product carried back one
//! stage at a time) and the reverse block Cholesky factor of the Hessian is the backward
//! Riccati recursion: eliminating the last move leaves the condensed Hessian of the
//! horizon one stage shorter with the Riccati cost-to-go as its terminal weight. The rows of
//! its inverse, which the dual method keeps (`J = L^-T`), are closed-loop simulations of
//! a unit move. The QP stays the dense one, so the working set, its warm start and its
//! shift, the slacks and the rows are unchanged; a stage-wise interior point would need a
//! tight tolerance and warm-starts poorly, and a stage-wise active set would refactorise the
//! whole horizon per working-set change.
//!
//! Stage `k` (`0 <= k < N`) moves the state by `x_k+1 = A_k x_k + B_k u_k` from `x_0 = 0`
//! (deviations from the nominal trajectory; `A_0` is never read) and weighs
//! `1/2 [x_k+1; u_k]' [[Q_k, S_k], [S_k', R_k]] [x_k+1; u_k] + q_k' x_k+1 + r_k' u_k`.

mod small;

use crate::qp::{QpFactor, QpStatus, factor::factorise_into};
use crate::real::Real;
use small::{add, cholesky_inverse, mul, mul_tn, mul_tv, sub, transpose};

/// `N` = `NS` stages of `NX` states and `NU` inputs, with the Riccati recursion's per-stage
/// results (the workspace of [`LqStages::factor`]).
#[derive(Clone, Debug)]
pub struct LqStages<T, const NX: usize, const NU: usize, const NS: usize> {
    /// `A_k = d x_k+1 / d x_k`.
    pub a: [[[T; NX]; NX]; NS],
    /// `B_k = d x_k+1 / d u_k`.
    pub b: [[[T; NU]; NX]; NS],
    /// `Q_k`: stage `k`'s curvature in `x_k+1`.
    pub q: [[[T; NX]; NX]; NS],
    /// `S_k`: its mixed curvature, `x_k+1` by `u_k`.
    pub s: [[[T; NU]; NX]; NS],
    /// `R_k`: its curvature in `u_k`.
    pub r: [[[T; NU]; NU]; NS],
    /// `q_k`: its gradient in `x_k+1`.
    pub qv: [[T; NX]; NS],
    /// `r_k`: its gradient in `u_k`.
    pub rv: [[T; NU]; NS],
    /// The feedback `-F_k`, `F_k = Huu_k^-1 Hux_k`, of the eliminated move.
    neg_gain: [[[T; NX]; NU]; NS],
    /// `A_k - B_k F_k`.
    closed: [[[T; NX]; NX]; NS],
    /// `L_k^-1`, `L_k L_k' = Huu_k`.
    root_inv: [[[T; NU]; NU]; NS],
}

impl<T: Real, const NX: usize, const NU: usize, const NS: usize> Default
    for LqStages<T, NX, NU, NS>
{
    fn default() -> Self {
        Self::BLANK
    }
}

impl<T: Real, const NX: usize, const NU: usize, const NS: usize> LqStages<T, NX, NU, NS> {
    const MOVES: usize = NU * NS;

    /// Every stage zero: a constant, so that a controller holding the stages can be built
    /// where it is kept rather than on the stack.
    pub const BLANK: Self = Self {
        a: [[[T::ZERO; NX]; NX]; NS],
        b: [[[T::ZERO; NU]; NX]; NS],
        q: [[[T::ZERO; NX]; NX]; NS],
        s: [[[T::ZERO; NU]; NX]; NS],
        r: [[[T::ZERO; NU]; NU]; NS],
        qv: [[T::ZERO; NX]; NS],
        rv: [[T::ZERO; NU]; NS],
        neg_gain: [[[T::ZERO; NX]; NU]; NS],
        closed: [[[T::ZERO; NX]; NX]; NS],
        root_inv: [[[T::ZERO; NU]; NU]; NS],
    };

    /// Writes the condensed Hessian of the moves into `h`'s leading `NU NS` block (both
    /// triangles) and the gradient at the nominal moves into `g`'s leading entries. Block
    /// `(i, j)`, `j < i`, is `G_i A_i .. A_j+1 B_j` with `G_i = B_i' P_i+1 + S_i'`, and
    /// `P_i+1 = Q_i + A_i+1' P_i+2 A_i+1` the stages' curvature carried back to `x_i+1`;
    /// the diagonal block is `G_i B_i + B_i' S_i + R_i`.
    pub fn condense<const N: usize>(&self, h: &mut [[T; N]; N], g: &mut [T; N]) {
        const { assert!(NU * NS <= N && NS >= 1) };
        let mut p = [[T::ZERO; NX]; NX];
        let mut costate = [T::ZERO; NX];
        for i in (0..NS).rev() {
            if i + 1 < NS {
                p = mul_tn(&self.a[i + 1], &mul(&p, &self.a[i + 1]));
                costate = mul_tv(&self.a[i + 1], &costate);
            }
            add(&mut p, &self.q[i]);
            for (c, q) in costate.iter_mut().zip(&self.qv[i]) {
                *c += *q;
            }
            let mut gi = mul_tn(&self.b[i], &p);
            add(&mut gi, &transpose(&self.s[i]));
            let mut diagonal = mul(&gi, &self.b[i]);
            add(&mut diagonal, &mul_tn(&self.b[i], &self.s[i]));
            add(&mut diagonal, &self.r[i]);
            write_block(h, i, i, &diagonal);
            let gradient = mul_tv(&self.b[i], &costate);
            for (u, (r, c)) in self.rv[i].iter().zip(&gradient).enumerate() {
                g[i * NU + u] = *r + *c;
            }
            let mut carried = gi;
            for j in (0..i).rev() {
                carried = mul(&carried, &self.a[j + 1]);
                write_block(h, i, j, &mul(&carried, &self.b[j]));
            }
        }
    }

    /// The coefficients in the moves of a row on stage `k`'s quantity `y = c' x_k+1 + d'
    /// u_k` (a bound on a state or an output, linearised): `c' A_k .. A_j+1 B_j` for move
    /// `j < k`, `c' B_k + d'` for move `k`, zero after it, written into `row`'s leading `NU
    /// NS` entries (the slacks' after them are left as they are).
    pub fn row_into<const N: usize>(&self, k: usize, c: &[T; NX], d: &[T; NU], row: &mut [T; N]) {
        const { assert!(NU * NS <= N && NS >= 1) };
        row[(k + 1) * NU..Self::MOVES].fill(T::ZERO);
        let mut carried = *c;
        for j in (0..=k).rev() {
            let coefficients = mul_tv(&self.b[j], &carried);
            for (i, x) in coefficients.iter().enumerate() {
                row[j * NU + i] = *x + if j == k { d[i] } else { T::ZERO };
            }
            if j > 0 {
                carried = mul_tv(&self.a[j], &carried);
            }
        }
    }

    /// The factor of the QP's Hessian `h`, whose leading `NU NS` block is this horizon's
    /// condensed Hessian ([`LqStages::condense`]): that block's by the Riccati recursion,
    /// the rest by its own factorisation when it is diagonal and uncoupled (the slacks), by a
    /// dense factorisation of the whole `h` otherwise. `Err(NotConvex)` when a stage's
    /// input curvature `Huu_k` (or the dense factorisation) has a pivot that is not
    /// positive relative to its largest diagonal entry, `Err(NonFinite)` for a non-finite
    /// entry of `h`; on `Err` the factor is not one of `h`.
    pub fn factor<const N: usize>(
        &mut self,
        h: &[[T; N]; N],
        out: &mut QpFactor<T, N>,
    ) -> Result<(), QpStatus> {
        const { assert!(NU * NS <= N && NS >= 1) };
        if !h.iter().all(|row| crate::qp::problem::all_finite(row)) {
            return Err(QpStatus::NonFinite);
        }
        if !rest_is_diagonal(h, Self::MOVES) {
            out.triangular = true;
            return factorise_into(h, &mut out.l_inv);
        }
        self.recursion()?;
        out.triangular = false;
        self.inverse_rows(&mut out.l_inv);
        for (i, row) in out.l_inv.iter_mut().enumerate().skip(Self::MOVES) {
            *row = [T::ZERO; N];
            let d = h[i][i];
            if d.is_nan() || d <= T::ZERO {
                return Err(QpStatus::NotConvex);
            }
            row[i] = T::ONE / d.sqrt();
        }
        Ok(())
    }

    /// The backward Riccati recursion: per stage, with `M_k = Q_k + W_k+1` (`W_N = 0`),
    /// `Huu_k = B_k' M_k B_k + S_k' B_k + B_k' S_k + R_k`, `Hux_k = (B_k' M_k + S_k') A_k`,
    /// the gain `F_k = Huu_k^-1 Hux_k` and `W_k = A_k' M_k A_k - Hux_k' F_k`.
    fn recursion(&mut self) -> Result<(), QpStatus> {
        let mut w = [[T::ZERO; NX]; NX];
        for k in (0..NS).rev() {
            let mut m = self.q[k];
            add(&mut m, &w);
            let mut gt = mul_tn(&self.b[k], &m);
            add(&mut gt, &transpose(&self.s[k]));
            let mut huu = mul(&gt, &self.b[k]);
            add(&mut huu, &mul_tn(&self.b[k], &self.s[k]));
            add(&mut huu, &self.r[k]);
            let root_inv = cholesky_inverse(&huu, T::EPSILON).ok_or(QpStatus::NotConvex)?;
            let hux = mul(&gt, &self.a[k]);
            let scaled = mul(&root_inv, &hux);
            let mut neg_gain = mul_tn(&root_inv, &scaled);
            for x in neg_gain.iter_mut().flatten() {
                *x = -*x;
            }
            let mut closed = self.a[k];
            add(&mut closed, &mul(&self.b[k], &neg_gain));
            if k > 0 {
                // Hux' F = (L^-1 Hux)' (L^-1 Hux), symmetric as computed.
                w = mul_tn(&self.a[k], &mul(&m, &self.a[k]));
                sub(&mut w, &mul_tn(&scaled, &scaled));
            }
            self.neg_gain[k] = neg_gain;
            self.closed[k] = closed;
            self.root_inv[k] = root_inv;
        }
        Ok(())
    }

    /// Rows `0 .. NU NS` of `U^-1`, `H = U U'` the reverse block Cholesky factorisation
    /// (`U` block upper triangular, `U_kk = L_k`): row `t NU + a` solves `U' y = e`, which
    /// is zero before stage `t`, `L_t^-T e_a` at it, and after it the closed loop from the
    /// state that move leaves, `y_s = -F_s xi_s`, `xi_s+1 = (A_s - B_s F_s) xi_s`.
    fn inverse_rows<const N: usize>(&self, rows: &mut [[T; N]; N]) {
        for t in 0..NS {
            // Column `a` of `y` is row `t NU + a`'s block at the current stage; the rows
            // are zero before stage `t` and after the moves, and written in between.
            let mut y = transpose(&self.root_inv[t]);
            for a in 0..NU {
                let row = &mut rows[t * NU + a];
                row[..t * NU].fill(T::ZERO);
                row[Self::MOVES..].fill(T::ZERO);
            }
            write_rows(rows, t, t, &y);
            let mut xi = mul(&self.b[t], &y);
            for s in t + 1..NS {
                y = mul(&self.neg_gain[s], &xi);
                write_rows(rows, t, s, &y);
                if s + 1 < NS {
                    xi = mul(&self.closed[s], &xi);
                }
            }
        }
    }
}

fn write_block<T: Real, const N: usize, const NU: usize>(
    h: &mut [[T; N]; N],
    i: usize,
    j: usize,
    block: &[[T; NU]; NU],
) {
    for (a, row) in block.iter().enumerate() {
        for (b, x) in row.iter().enumerate() {
            h[i * NU + a][j * NU + b] = *x;
            h[j * NU + b][i * NU + a] = *x;
        }
    }
}

/// Writes `y` (column `a` for row `t NU + a`) into the rows of stage `t` at stage `s`.
fn write_rows<T: Real, const N: usize, const NU: usize>(
    rows: &mut [[T; N]; N],
    t: usize,
    s: usize,
    y: &[[T; NU]; NU],
) {
    for (b, yr) in y.iter().enumerate() {
        for (a, x) in yr.iter().enumerate() {
            rows[t * NU + a][s * NU + b] = *x;
        }
    }
}

/// Whether `h`'s entries from `first` on are diagonal and coupled to nothing before.
fn rest_is_diagonal<T: Real, const N: usize>(h: &[[T; N]; N], first: usize) -> bool {
    h.iter()
        .enumerate()
        .skip(first)
        .all(|(i, row)| row[..i].iter().all(|x| *x == T::ZERO))
}

#[cfg(test)]
mod tests;
