//! One QP per call (modes `qp`, `ltv`, `rti`): the model linearised along the warm start,
//! condensed, and the QP's answer taken whole: the problem's answer for a linear model, one
//! real-time iteration for a nonlinear one.

use super::answer::{Answer, AnswerAt};
use super::{Kernels, QpBackend, Solver};
use crate::mpc::{SolveError, Status, WarmStart};
use crate::qp::QpStatus;
use crate::real::Real;

impl<T, K, Q, const NU: usize, const NC: usize, const NUC: usize, const N: usize, const M: usize>
    Solver<T, K, Q, NU, NC, NUC, N, M>
where
    T: Real,
    K: Kernels<T, NU, NC, N, M>,
    Q: QpBackend<T, N, M>,
{
    /// Solves one step with one QP: linearised along the moves the solve starts from, its
    /// answer taken whole (one real-time iteration, status `OneIteration`); the KKT residual
    /// is that of the linearisation point (with multiple shooting, at least its largest
    /// defect). The next start is the answer as `warm_start` takes it, and with multiple
    /// shooting so are the next states. An unusable argument or outcome is an `Err` and
    /// leaves the solver as it was.
    pub fn solve_once<const NSL: usize>(
        &mut self,
        warm_start: WarmStart,
        state: &K::State,
        reference: &K::Reference,
        params: &K::Params,
    ) -> Result<Answer<T, K::States, NU, NC, NSL>, SolveError> {
        self.one_qp(Status::OneIteration, warm_start, state, reference, params)
    }

    /// Solves one step of a linear model, whose QP is the problem: `Converged` when the QP
    /// is solved to its tolerance. Its start moves shift as the default warm start does (the
    /// QP does not depend on them).
    pub fn solve_exact<const NSL: usize>(
        &mut self,
        state: &K::State,
        reference: &K::Reference,
        params: &K::Params,
    ) -> Result<Answer<T, K::States, NU, NC, NSL>, SolveError> {
        self.one_qp(
            Status::Converged,
            WarmStart::Shift,
            state,
            reference,
            params,
        )
    }

    /// One QP, `solved` the status when it is solved to its tolerance.
    fn one_qp<const NSL: usize>(
        &mut self,
        solved: Status,
        warm_start: WarmStart,
        state: &K::State,
        reference: &K::Reference,
        params: &K::Params,
    ) -> Result<Answer<T, K::States, NU, NC, NSL>, SolveError> {
        let (mut run, set) = self.begin(state, reference, params)?;
        let (solution, operations) = self.solve_qp();
        run.qp_operations = operations;
        run.qp_iterations = solution.iterations;
        if let Some(e) = SolveError::from_qp(solution.status) {
            return self.fail(&set, e);
        }
        run.iterations = 1;
        run.max_row_violation = solution.max_row_violation;
        run.status = if solution.status == QpStatus::Solved {
            solved
        } else {
            Status::QpMaxIterations
        };
        self.z = solution.z;
        self.y_bounds = solution.y_bounds;
        self.y_rows = solution.y_rows;
        run.kkt = self.point_residual(reference);
        let linearised = self.ubar;
        for (c, u) in self.ubar.as_flattened_mut().iter_mut().enumerate() {
            *u = self.z[c];
        }
        let answer = self.answer(
            run,
            AnswerAt::QpSolution,
            warm_start,
            state,
            reference,
            params,
        );
        (self.kernels).keep_nodes(&linearised, &self.moves, warm_start, params);
        Ok(answer)
    }
}
