//! The embedded dense QP solver.
//!
//! Solves
//!
//! ```text
//! minimise    1/2 z'Hz + g'z
//! subject to  lb  <= z  <= ub
//!             lbA <= Az <= ubA
//! ```
//!
//! with `N` variables and `M` general rows fixed at compile time, no heap and no `unsafe`.
//! Either side of a bound may be infinite; equal sides make an equality. `H` must be
//! symmetric positive definite (only its lower triangle is read).
//!
//! The method is the dual active-set method of Goldfarb and Idnani (1983), the one behind
//! `quadprog`: it starts from the unconstrained minimum, adds the most violated constraint,
//! and keeps the factorisation `J = L^-T Q`, `L^-1 N_W = Q [R; 0]` up to date with Givens
//! rotations, so every iteration costs O(N^2) and is backward stable. It is exact (no
//! tolerance-driven convergence), detects infeasibility as a dual ray, and starts warm from
//! any working set: the set is factorised, multipliers of the wrong sign are dropped, and
//! the dual iterations continue from the resulting dual-feasible point.
//!
//! Multipliers follow the convention `Hz + g + y_bounds + A'y_rows = 0`: positive at an
//! active upper bound, negative at an active lower bound.

mod dual_active_set;
pub(crate) mod factor;
pub(crate) mod problem;
mod soft_first;

pub use dual_active_set::DenseQpSolver;
pub use factor::QpFactor;
pub use problem::{ActiveSet, QpProblem, QpSettings, QpSolution, QpStatus, Side, StageRun, Start};
pub use soft_first::{SoftQpSolver, SoftWarmStart};

/// An estimate of the arithmetic operations of one solve of `n` variables and `m` rows
/// taking `iterations` working-set changes, the Hessian dense in its leading `dense`
/// variables and diagonal after them (the slacks): the factorisation (`dense^3 + n^2`
/// inside the Hessian's envelope, unless the factor was given), the unconstrained start
/// (`2 n^2`), and per iteration a scan of the rows (`2 n m`) and the step and factor
/// updates (about `8 n^2`). It makes operation counts comparable across problems; it is
/// not a measurement.
pub const fn operations(
    n: usize,
    dense: usize,
    m: usize,
    iterations: usize,
    factored: bool,
) -> usize {
    let factor = if factored {
        0
    } else {
        dense * dense * dense + n * n
    };
    factor + 2 * n * n + iterations * (2 * n * m + 8 * n * n)
}
