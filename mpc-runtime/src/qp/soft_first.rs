//! Soft bounds without their slacks, while they are not needed.
//!
//! A soft bound enters the QP as a slack variable per side and stage, with an l1 weight `w`
//! (and a small quadratic one), a lower bound of zero and one row `a'z -+ s` against the
//! limit. The slacks make the problem large (the ASR tracker: 8 moves and 80 slacks) while,
//! in normal operation, every one of them is zero at the optimum. [`SoftQpSolver`] therefore
//! solves first with the slacks fixed at zero: the moves alone, the soft rows as hard rows.
//! That answer is the full problem's optimum exactly when its KKT conditions extend to the
//! slacks, that is, when each slack's reduced cost `(Hz + g + A'y)_s` is non-negative (the
//! multiplier of its row within the row's l1 weight: the exact-penalty condition). Then it
//! is kept, and the full QP is not touched; otherwise (a soft bound that must give, or
//! moves that cannot hold every soft row) the full QP is solved. Both problems are strictly
//! convex, so either way the answer is the full problem's unique minimiser.

use super::factor::QpFactor;
use super::problem::{ActiveSet, QpProblem, QpSolution, QpStatus, Side, StageRun, Start};
use super::{DenseQpSolver, operations};
use crate::real::Real;

/// A dense QP solver for problems whose variables after the first `K` are slacks: lower
/// bound zero, upper bound infinite (or zero, a slack fixed), a Hessian that is diagonal there and does not couple
/// them to the first `K`. Keep one per problem: it holds both warm starts and allocates
/// nothing.
#[derive(Clone, Debug)]
pub struct SoftQpSolver<T, const N: usize, const K: usize, const M: usize> {
    reduced_qp: QpProblem<T, K, M>,
    reduced: DenseQpSolver<T, K, M>,
    full: DenseQpSolver<T, N, M>,
    solution: QpSolution<T, N, M>,
    operations: usize,
    without_slacks: bool,
}

/// Both warm starts of a [`SoftQpSolver`], to be put back after a failed step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SoftWarmStart<const N: usize, const K: usize, const M: usize> {
    reduced: ActiveSet<K, M>,
    full: ActiveSet<N, M>,
}

impl<T: Real, const N: usize, const K: usize, const M: usize> Default for SoftQpSolver<T, N, K, M> {
    fn default() -> Self {
        let mut solver = Self::BLANK;
        solver.prepare();
        solver
    }
}

impl<T: Real, const N: usize, const K: usize, const M: usize> SoftQpSolver<T, N, K, M> {
    /// All zero bits, as [`DenseQpSolver::BLANK`]; [`SoftQpSolver::prepare`] makes it usable.
    pub(crate) const BLANK: Self = Self {
        reduced_qp: QpProblem::BLANK,
        reduced: DenseQpSolver::BLANK,
        full: DenseQpSolver::BLANK,
        solution: QpSolution::empty(QpStatus::Solved),
        operations: 0,
        without_slacks: false,
    };

    /// Makes a [`SoftQpSolver::BLANK`] usable, in place (the reduced QP is written whole by
    /// each solve).
    pub(crate) fn prepare(&mut self) {
        self.reduced.prepare();
        self.full.prepare();
    }

    /// The result of the last solve.
    pub fn solution(&self) -> &QpSolution<T, N, M> {
        &self.solution
    }

    /// Whether the last solve was answered without the slacks.
    pub fn without_slacks(&self) -> bool {
        self.without_slacks
    }

    /// The estimated arithmetic of the last solve ([`operations`]): the reduced solve's, and
    /// the full one's when it was needed.
    pub fn operations(&self) -> usize {
        self.operations
    }

    /// Forgets both working sets.
    pub fn reset(&mut self) {
        self.reduced.reset();
        self.full.reset();
    }

    /// Both working sets, as [`SoftQpSolver::restore_warm_start`] takes them.
    pub fn warm_start(&self) -> SoftWarmStart<N, K, M> {
        SoftWarmStart {
            reduced: self.reduced.warm_start(),
            full: self.full.warm_start(),
        }
    }

    /// Moves both working sets on by a stage ([`ActiveSet::shift`]).
    pub fn shift_warm_start(&mut self, nu: usize, blocks: &[usize], runs: &[StageRun]) {
        self.reduced.shift_warm_start(nu, blocks, runs);
        self.full.shift_warm_start(nu, blocks, runs);
    }

    /// Puts back working sets taken with [`SoftQpSolver::warm_start`].
    pub fn restore_warm_start(&mut self, set: &SoftWarmStart<N, K, M>) {
        self.reduced.restore_warm_start(&set.reduced);
        self.full.restore_warm_start(&set.full);
    }

    /// Solves `qp`, factorising its Hessian first (`Start::From` applies to the full problem;
    /// the problem without slacks starts from its own previous working set).
    pub fn solve(
        &mut self,
        qp: &QpProblem<T, N, M>,
        start: Start<'_, N, M>,
    ) -> &QpSolution<T, N, M> {
        self.solve_with(qp, None, start)
    }

    /// Solves `qp` with a factor of its Hessian computed earlier (`H` unchanged since): the
    /// problem without slacks uses its leading block, which is the factor of the leading
    /// block of `H`.
    pub fn solve_factored(
        &mut self,
        qp: &QpProblem<T, N, M>,
        factor: &QpFactor<T, N>,
        start: Start<'_, N, M>,
    ) -> &QpSolution<T, N, M> {
        self.solve_with(qp, Some(factor), start)
    }

    fn solve_with(
        &mut self,
        qp: &QpProblem<T, N, M>,
        factor: Option<&QpFactor<T, N>>,
        start: Start<'_, N, M>,
    ) -> &QpSolution<T, N, M> {
        let entry = self.warm_start();
        self.restrict(qp);
        let reduced_start = match start {
            Start::Cold => Start::Cold,
            _ => Start::Previous,
        };
        let reduced = match factor {
            Some(f) => *self
                .reduced
                .solve_factored(&self.reduced_qp, &f.leading(), reduced_start),
            None => *self.reduced.solve(&self.reduced_qp, reduced_start),
        };
        let factored = factor.is_some();
        self.operations = operations(K, K, M, reduced.iterations, factored);
        if reduced.status == QpStatus::Solved
            && let Some(solution) = self.extend(qp, &reduced)
        {
            self.solution = solution;
            self.without_slacks = true;
            return &self.solution;
        }
        let full = match factor {
            Some(f) => *self.full.solve_factored(qp, f, start),
            None => *self.full.solve(qp, start),
        };
        self.operations += operations(N, K, M, full.iterations, factored);
        self.solution = QpSolution {
            iterations: reduced.iterations + full.iterations,
            ..full
        };
        self.without_slacks = false;
        if !full.status.is_usable() {
            // A failed solve leaves both warm starts as they were.
            self.restore_warm_start(&entry);
        }
        &self.solution
    }

    /// The problem with the slacks at zero: the leading block of `H`, `g`, the bounds and
    /// the rows' leading columns.
    fn restrict(&mut self, qp: &QpProblem<T, N, M>) {
        let r = &mut self.reduced_qp;
        for (row, full) in r.h.iter_mut().zip(qp.h.iter()) {
            row.copy_from_slice(&full[..K]);
        }
        r.g.copy_from_slice(&qp.g[..K]);
        r.lb.copy_from_slice(&qp.lb[..K]);
        r.ub.copy_from_slice(&qp.ub[..K]);
        for (row, full) in r.a.iter_mut().zip(qp.a.iter()) {
            row.copy_from_slice(&full[..K]);
        }
        r.lba = qp.lba;
        r.uba = qp.uba;
    }

    /// The answer without slacks as the full problem's, if it is its optimum: every slack's
    /// reduced cost `(Hz + g + A'y)_s` at least zero, to rounding.
    fn extend(
        &self,
        qp: &QpProblem<T, N, M>,
        reduced: &QpSolution<T, K, M>,
    ) -> Option<QpSolution<T, N, M>> {
        let mut z = [T::ZERO; N];
        z[..K].copy_from_slice(&reduced.z);
        // The slacks' reduced costs `(Hz + g + A'y)_s`, over the moves and the active rows.
        let mut cost = qp.g;
        for (c, row) in cost.iter_mut().zip(qp.h.iter()).skip(K) {
            for (h, zk) in row[..K].iter().zip(reduced.z.iter()) {
                *c += *h * *zk;
            }
        }
        qp.add_rows_transpose_times(&reduced.y_rows, &mut cost);
        let mut y_bounds = [T::ZERO; N];
        y_bounds[..K].copy_from_slice(&reduced.y_bounds);
        let mut active = ActiveSet::EMPTY;
        active.bounds[..K].copy_from_slice(&reduced.active.bounds);
        active.rows = reduced.active.rows;
        let tol = T::from_f64(1e-9);
        for s in K..N {
            let cost = cost[s];
            if qp.lb[s] != T::ZERO || qp.ub[s] != T::INFINITY {
                // A slack fixed at zero takes a reduced cost of either sign.
                if qp.lb[s] != T::ZERO || qp.ub[s] != T::ZERO || cost.is_nan() {
                    return None;
                }
                y_bounds[s] = -cost;
                active.bounds[s] = if cost < T::ZERO {
                    Side::Upper
                } else {
                    Side::Lower
                };
                continue;
            }
            if cost.is_nan() || cost < -tol * (T::ONE + qp.g[s].abs()) {
                return None;
            }
            // The slack at its lower bound, its multiplier (negative there) closing the
            // stationarity row.
            y_bounds[s] = -cost.max(T::ZERO);
            active.bounds[s] = Side::Lower;
        }
        Some(QpSolution {
            status: QpStatus::Solved,
            z,
            y_bounds,
            y_rows: reduced.y_rows,
            active,
            // With the slacks at zero, the full problem's objective and row values are the
            // reduced one's.
            objective: reduced.objective,
            iterations: reduced.iterations,
            max_row_violation: reduced.max_row_violation,
        })
    }
}
