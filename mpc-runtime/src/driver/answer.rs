//! The end of every solve: the moves put onto the hard bounds, the answer's states and
//! objective, the next start, and the controller's `Step`.

use super::{Kernels, QpBackend, Solver};
use crate::mpc::{Record, Status, Step, WarmStart};
use crate::real::Real;

/// How a solve's iterations ended, before its answer is formed.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Run<T> {
    /// The objective of `ubar` (the SQP's merit).
    pub merit: T,
    /// QPs solved.
    pub iterations: usize,
    /// QP working-set changes.
    pub qp_iterations: usize,
    /// The QP solver's estimated arithmetic.
    pub qp_operations: usize,
    /// The kernels' arithmetic, pass by pass.
    pub operations: usize,
    /// The last line-search step.
    pub step_length: T,
    /// The last QP's largest increment-row violation.
    pub max_row_violation: T,
    /// The scaled KKT residual.
    pub kkt: T,
    /// Whether the stopping test held (the QP's own, for one QP).
    pub converged: bool,
}

impl<T: Real> Run<T> {
    /// A run whose first linearisation gave `merit` for `operations`.
    pub fn new(merit: T, operations: usize) -> Self {
        Run {
            merit,
            iterations: 0,
            qp_iterations: 0,
            qp_operations: 0,
            operations,
            step_length: T::ONE,
            max_row_violation: T::ZERO,
            kkt: T::INFINITY,
            converged: false,
        }
    }
}

/// Where a solve's moves `ubar` come from, and so where its slacks and states do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum AnswerAt {
    /// A point the solve linearised at (the SQP's iterate): its slacks are the smallest
    /// that hold the soft rows there, its states the linearisation's.
    Linearisation,
    /// The last QP's answer (one QP): its slacks are the QP's, its states simulated.
    QpSolution,
}

/// A solve's answer in flat arrays, as [`step`] turns it into the controller's `Step`.
#[derive(Clone, Copy, Debug)]
pub struct Report<T, S, const NU: usize, const NC: usize, const N: usize> {
    /// The moves, on the hard bounds.
    pub moves: [[T; NU]; NC],
    /// The predicted states under them.
    pub states: S,
    /// The QP point whose entries after the moves are the slacks.
    pub point: [T; N],
    /// The objective of the moves.
    pub objective: T,
    /// QPs solved.
    pub iterations: usize,
    /// QP working-set changes.
    pub qp_iterations: usize,
    /// The scaled KKT residual.
    pub kkt_residual: T,
    /// The last line-search step.
    pub step_length: T,
    /// How the solve ended.
    pub status: Status,
    /// The largest violation of an increment row.
    pub max_row_violation: T,
    /// How far the moves were moved onto the hard bounds.
    pub bound_projection: T,
    /// Arithmetic operations of the solve.
    pub operations: usize,
}

/// The controller's `Step` from a [`Report`]: the moves and states as its records, the
/// `NSL` slacks after the moves.
#[allow(clippy::type_complexity)]
pub fn step<
    T,
    I,
    X,
    const NU: usize,
    const NC: usize,
    const NS: usize,
    const NP: usize,
    const NSL: usize,
    const N: usize,
>(
    report: Report<T, [[T; NS]; NP], NU, NC, N>,
) -> Step<T, I, X, NC, NP, NSL>
where
    T: Real,
    I: Record<T, NU>,
    X: Record<T, NS>,
{
    const { assert!(N == NU * NC + NSL) };
    let r = report;
    Step {
        input: I::from_array(r.moves[0]),
        moves: r.moves.map(I::from_array),
        states: r.states.map(X::from_array),
        slacks: core::array::from_fn(|s| r.point[NU * NC + s]),
        objective: r.objective,
        iterations: r.iterations,
        qp_iterations: r.qp_iterations,
        kkt_residual: r.kkt_residual,
        step_length: r.step_length,
        status: r.status,
        max_row_violation: r.max_row_violation,
        bound_projection: r.bound_projection,
        operations: r.operations,
    }
}

impl<T, K, Q, const NU: usize, const NC: usize, const NUC: usize, const N: usize, const M: usize>
    Solver<T, K, Q, NU, NC, NUC, N, M>
where
    T: Real,
    K: Kernels<T, NU, NC, N, M>,
    Q: QpBackend<T, N, M>,
{
    /// The answer of a run that ended at `ubar`: the moves put onto the hard bounds (which
    /// the QP holds to its tolerance, and an answer at its iteration cap may miss in its
    /// rows), move by move within the increment limits; the states and objective of the
    /// last linearisation unless the projection moved the moves (or `ubar` is a QP's answer,
    /// not a linearised point); the slacks of `at`.
    pub(crate) fn answer(
        &mut self,
        mut run: Run<T>,
        at: AnswerAt,
        warm_start: WarmStart,
        state: &K::State,
        reference: &K::Reference,
        params: &K::Params,
    ) -> Report<T, K::States, NU, NC, N> {
        let limits = K::increment_limits(params);
        let mut bound_projection = T::ZERO;
        for j in 0..NC {
            for i in 0..NU {
                let v = j * NU + i;
                let (mut lo, mut hi) = (self.qp.lb[v], self.qp.ub[v]);
                if j > 0 {
                    lo = lo.max(self.moves[j - 1][i] + limits[i].0);
                    hi = hi.min(self.moves[j - 1][i] + limits[i].1);
                }
                self.moves[j][i] = self.ubar[j][i].max(lo).min(hi);
                bound_projection = bound_projection.max((self.moves[j][i] - self.ubar[j][i]).abs());
            }
        }
        let point = match at {
            AnswerAt::Linearisation => self.nominal_point(),
            AnswerAt::QpSolution => self.z,
        };
        let (objective, states) = if bound_projection != T::ZERO || at == AnswerAt::QpSolution {
            run.operations += K::OBJECTIVE_OPERATIONS;
            K::predict(&self.moves, state, reference, params)
        } else {
            (run.merit, self.kernels.states())
        };
        self.keep_start(warm_start);
        Report {
            moves: self.moves,
            states,
            point,
            objective,
            iterations: run.iterations,
            qp_iterations: run.qp_iterations,
            kkt_residual: run.kkt,
            step_length: run.step_length,
            status: if run.converged {
                Status::Converged
            } else {
                Status::MaxIterations
            },
            max_row_violation: run.max_row_violation,
            bound_projection,
            operations: run.operations + run.qp_operations,
        }
    }
}
