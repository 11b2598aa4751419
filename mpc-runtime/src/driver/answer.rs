//! The end of every solve: the moves put onto the hard bounds, the answer's states and
//! objective, the next start, and the controller's `Step`.

use super::{Kernels, QpBackend, Solver};
use crate::mpc::{Record, Status, Step, WarmStart};
use crate::real::Real;

/// How a solve's iterations ended, before its answer is formed.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Run<T> {
    /// The objective of `ubar`.
    pub objective: T,
    /// The violation of the hard bounds on states and outputs at `ubar` (the SQP's merit
    /// is the objective plus a multiple of it).
    pub violation: T,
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
    /// How the run ended.
    pub status: Status,
}

impl<T: Real> Run<T> {
    /// A run whose first linearisation gave `objective` and `violation` for `operations`.
    pub fn new(objective: T, violation: T, operations: usize) -> Self {
        Run {
            objective,
            violation,
            iterations: 0,
            qp_iterations: 0,
            qp_operations: 0,
            operations,
            step_length: T::ONE,
            max_row_violation: T::ZERO,
            kkt: T::INFINITY,
            status: Status::MaxIterations,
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

/// The driver's answer: a [`Step`] in arrays.
pub type Answer<T, S, const NU: usize, const NC: usize, const NSL: usize> =
    Step<T, [T; NU], S, NC, NSL>;

/// The controller's `Step` from the driver's: the moves and states as its records.
pub fn step<
    T,
    I,
    X,
    const NU: usize,
    const NC: usize,
    const NS: usize,
    const NP: usize,
    const NSL: usize,
>(
    answer: Answer<T, [[T; NS]; NP], NU, NC, NSL>,
) -> Step<T, I, [X; NP], NC, NSL>
where
    T: Real,
    I: Record<T, NU>,
    X: Record<T, NS>,
{
    let a = answer;
    Step {
        input: I::from_array(a.input),
        moves: a.moves.map(I::from_array),
        states: a.states.map(X::from_array),
        slacks: a.slacks,
        objective: a.objective,
        iterations: a.iterations,
        qp_iterations: a.qp_iterations,
        kkt_residual: a.kkt_residual,
        step_length: a.step_length,
        status: a.status,
        max_row_violation: a.max_row_violation,
        bound_projection: a.bound_projection,
        operations: a.operations,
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
    /// not a linearised point, or the linearisation's states have defects); the slacks of
    /// `at`.
    pub(crate) fn answer<const NSL: usize>(
        &mut self,
        mut run: Run<T>,
        at: AnswerAt,
        warm_start: WarmStart,
        state: &K::State,
        reference: &K::Reference,
        params: &K::Params,
    ) -> Answer<T, K::States, NU, NC, NSL> {
        const { assert!(NUC + NSL == N) };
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
        // Past the QP's answer, the bounds' projection or defects left between the states (an
        // SQP's iterate with multiple shooting that did not converge), the moves' own
        // simulation gives the states and the objective.
        let simulate = bound_projection != T::ZERO
            || at == AnswerAt::QpSolution
            || self.kernels.max_defect() != T::ZERO;
        let (objective, states) = if simulate {
            run.operations += K::OBJECTIVE_OPERATIONS;
            let (objective, _, states) = K::predict(&self.moves, state, reference, params);
            (objective, states)
        } else {
            (run.objective, self.kernels.states())
        };
        self.keep_start(warm_start);
        self.input = K::applied_input(&self.moves, state, params);
        Step {
            input: self.input,
            moves: self.moves,
            states,
            slacks: core::array::from_fn(|s| point[NUC + s]),
            objective,
            iterations: run.iterations,
            qp_iterations: run.qp_iterations,
            kkt_residual: run.kkt,
            step_length: run.step_length,
            status: run.status,
            max_row_violation: run.max_row_violation,
            bound_projection,
            operations: run.operations + run.qp_operations,
        }
    }
}
