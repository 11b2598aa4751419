//! SQP with multiple shooting (`sqp(shooting = multiple)`): each iteration linearises at the
//! current moves and at states of their own (the nodes), condenses with the defects between
//! the nodes as offsets, and takes the QP's step whole in both, the moves its answer and the
//! nodes its prediction (the lifted Newton step, whose linearised defects it closes). It stops
//! when the residual at its point, which is at least the largest defect, meets the tolerance,
//! or by the step test of single shooting once the defects are within it.
//!
//! There is no line search: a merit over moves and nodes weighs the defects by the dynamics'
//! multipliers, which the condensed QP does not form (acados' SQP takes full steps by default
//! too). Where full steps do not converge the status says so (`MaxIterations`, `Stalled`),
//! and the answer's states and objective are its moves' simulation, not the nodes.

use super::answer::{Answer, AnswerAt};
use super::{Kernels, QpBackend, Solver, SqpSettings};
use crate::mpc::{SolveError, Status, WarmStart};
use crate::real::Real;

impl<T, K, Q, const NU: usize, const NC: usize, const NUC: usize, const N: usize, const M: usize>
    Solver<T, K, Q, NU, NC, NUC, N, M>
where
    T: Real,
    K: Kernels<T, NU, NC, N, M>,
    Q: QpBackend<T, N, M>,
{
    /// [`Solver::solve_sqp`] with multiple shooting: full steps in the moves and the nodes.
    /// The next solve's nodes are the answer's prediction taken as `warm_start` takes the
    /// moves; a failed solve keeps the ones it started from.
    pub(super) fn solve_sqp_multiple<const NSL: usize>(
        &mut self,
        settings: &SqpSettings,
        state: &K::State,
        reference: &K::Reference,
        params: &K::Params,
    ) -> Result<Answer<T, K::States, NU, NC, NSL>, SolveError> {
        let kept = self.kernels.nodes();
        let (mut run, set) = self.begin(state, reference, params)?;
        let tol = T::from_f64(settings.tol);
        let mut vanished_at: Option<T> = None;
        loop {
            if run.iterations > 0 && self.converged_here(&mut run, tol, reference) {
                break;
            }
            if run.iterations == settings.max_iter {
                run.status = Status::MaxIterations;
                break;
            }
            let solution = match self.iteration_qp(&mut run) {
                Ok(Some(solution)) => solution,
                Ok(None) => break,
                Err(e) => return self.fail(&set, e),
            };
            self.keep_answer(&mut run, &solution);
            if self.kernels.max_defect() <= tol
                && self.vanished_step_ends(&mut run, &mut vanished_at, tol, reference)
            {
                break;
            }
            let linearised = self.ubar;
            self.ubar = self.moves_of_z();
            (self.kernels).keep_nodes(&linearised, &self.ubar, WarmStart::Previous, params);
            run.operations += K::LINEARIZATION_OPERATIONS;
            match self.linearize_at(true, state, reference, params) {
                Ok(objective) => {
                    run.objective = objective;
                    run.violation = self.hard_violation();
                }
                Err(e) => {
                    self.kernels.set_nodes(kept);
                    return self.fail(&set, e);
                }
            }
        }
        let linearised = self.ubar;
        let answer = self.answer(
            run,
            AnswerAt::Linearisation,
            settings.warm_start,
            state,
            reference,
            params,
        );
        (self.kernels).keep_nodes(&linearised, &self.moves, settings.warm_start, params);
        Ok(answer)
    }
}
