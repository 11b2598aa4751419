//! Sequential quadratic programming in the moves (single shooting): each iteration solves
//! the QP of the current linearisation and backtracks along its step on the merit (Armijo),
//! until the scaled KKT residual is below the tolerance, at the new iterate or, when the QP's
//! step vanishes, at its start (the stopping test, see the driver's `kkt_residual_with`,
//! which holds the hard rows' violation to the tolerance too).
//!
//! The merit is the objective plus `mu` times the violation of the hard bounds on states and
//! outputs (an exact penalty: `mu` is kept above twice the largest multiplier of their rows,
//! raised as the QPs' multipliers grow), so that a step may trade objective for feasibility.
//! Without hard bounds it is the objective.

use super::answer::{Answer, AnswerAt, Run};
use super::{Kernels, QpBackend, Solver};
use crate::mpc::{SolveError, Status, WarmStart};
use crate::qp::QpSolution;
use crate::real::Real;

/// The SQP's settings, from the spec's `solver sqp(..)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SqpSettings {
    /// Iteration cap (QPs solved).
    pub max_iter: usize,
    /// The scaled KKT tolerance.
    pub tol: f64,
    /// Where the next solve starts from this one's answer.
    pub warm_start: WarmStart,
}

/// What the gradient-first check decided.
enum Shortcut {
    /// The step is not short, or its point not good enough: take the line search.
    None,
    /// The point is optimal.
    Converged,
    /// The point is taken and the next QP reuses this Hessian.
    Reuse,
}

/// Armijo's sufficient decrease along a step whose QP predicted `predicted` from `merit`;
/// full steps once the predicted decrease is at rounding.
#[derive(Clone, Copy)]
struct Decrease<T> {
    merit: T,
    predicted: T,
    small: T,
}

impl<T: Real> Decrease<T> {
    fn enough(&self, trial: T, alpha: T) -> bool {
        trial <= self.merit - T::from_f64(1e-4) * alpha * self.predicted
            || self.predicted <= self.small
    }
}

impl<T, K, Q, const NU: usize, const NC: usize, const NUC: usize, const N: usize, const M: usize>
    Solver<T, K, Q, NU, NC, NUC, N, M>
where
    T: Real,
    K: Kernels<T, NU, NC, N, M>,
    Q: QpBackend<T, N, M>,
{
    /// Solves one step by SQP from the moves the solve starts from: up to `max_iter` QPs,
    /// each followed by a backtracking line search, until the scaled KKT residual is at most
    /// `tol`. An unusable argument or outcome is an `Err` and leaves the solver as it was.
    pub fn solve_sqp<const NSL: usize>(
        &mut self,
        settings: &SqpSettings,
        state: &K::State,
        reference: &K::Reference,
        params: &K::Params,
    ) -> Result<Answer<T, K::States, NU, NC, NSL>, SolveError> {
        if K::MULTIPLE_SHOOTING {
            return self.solve_sqp_multiple(settings, state, reference, params);
        }
        let (mut run, set) = self.begin(state, reference, params)?;
        let tol = T::from_f64(settings.tol);
        // Whether the QP's Hessian has already served a step since its linearisation: right
        // after such a step the loop's own KKT check would repeat the one that sent it on.
        let mut hessian_reused = false;
        // The residual where the last QP's step vanished, if the last step did.
        let mut vanished_at: Option<T> = None;
        // The merit's weight on the hard rows' violation.
        let mut mu = T::ZERO;
        loop {
            if run.iterations > 0
                && !hessian_reused
                && self.converged_here(&mut run, tol, reference)
            {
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
            mu = self.raised_penalty(mu, &solution);
            let decrease = self.take_qp(&mut run, &solution, mu);
            if self.vanished_step_ends(&mut run, &mut vanished_at, tol, reference) {
                break;
            }
            // Without soft or hard rows the KKT residual needs only the objective's gradient
            // (the box and the increment rows do not move with the linearisation).
            if N == NUC && K::HARD_ROWS == 0 {
                match self.gradient_first(
                    &mut run,
                    decrease,
                    tol,
                    hessian_reused,
                    state,
                    reference,
                    params,
                ) {
                    Shortcut::Converged => break,
                    Shortcut::Reuse => {
                        hessian_reused = true;
                        continue;
                    }
                    Shortcut::None => {}
                }
            }
            if let Err(e) = self.line_search(&mut run, decrease, mu, state, reference, params) {
                return self.fail(&set, e);
            }
            hessian_reused = false;
        }
        Ok(self.answer(
            run,
            AnswerAt::Linearisation,
            settings.warm_start,
            state,
            reference,
            params,
        ))
    }

    /// The stopping test at the current linearisation with the last QP's multipliers: the
    /// run's residual, and whether it is `Converged`.
    pub(super) fn converged_here(
        &self,
        run: &mut Run<T>,
        tol: T,
        reference: &K::Reference,
    ) -> bool {
        run.kkt = self.point_residual(reference);
        if run.kkt <= tol {
            run.status = Status::Converged;
        }
        run.kkt <= tol
    }

    /// One iteration's QP, counted: `Ok(None)` when it failed after the first iteration (the
    /// run ends `QpFailed` at its last iterate), `Err` when the first failed.
    pub(super) fn iteration_qp(
        &mut self,
        run: &mut Run<T>,
    ) -> Result<Option<QpSolution<T, N, M>>, SolveError> {
        let (solution, operations) = self.solve_qp();
        run.qp_operations += operations;
        run.qp_iterations += solution.iterations;
        if let Some(e) = SolveError::from_qp(solution.status) {
            if run.iterations == 0 {
                return Err(e);
            }
            run.status = Status::QpFailed;
            return Ok(None);
        }
        run.iterations += 1;
        Ok(Some(solution))
    }

    /// The step test: whether the run ends because the last QP's step vanished. The QP's
    /// answer is then its start, so its multipliers are the start's: the start has converged
    /// if its residual with them meets the test (a small step of an ill-conditioned QP can
    /// still leave a gradient). Two vanished steps in a row whose residual did not fall are
    /// at the problem's rounding (a slow but converging iteration still falls): `Stalled`.
    /// `vanished_at` keeps the residual of the last vanished step.
    pub(super) fn vanished_step_ends(
        &self,
        run: &mut Run<T>,
        vanished_at: &mut Option<T>,
        tol: T,
        reference: &K::Reference,
    ) -> bool {
        if !self.step_vanished(tol) {
            *vanished_at = None;
            return false;
        }
        let kkt = self.point_residual(reference);
        let stalled = vanished_at.is_some_and(|before| kkt >= before);
        if kkt <= tol || stalled {
            run.kkt = kkt;
            run.status = if kkt <= tol {
                Status::Converged
            } else {
                Status::Stalled
            };
            return true;
        }
        *vanished_at = Some(kkt);
        false
    }

    /// The merit's weight `mu` after a QP: at least twice its hard rows' largest multiplier
    /// (doubled past it, so that it settles).
    fn raised_penalty(&self, mu: T, solution: &QpSolution<T, N, M>) -> T {
        let first = K::SOFT_ROWS;
        let y = (first..first + K::HARD_ROWS).fold(T::ZERO, |m, r| m.max(solution.y_rows[r].abs()));
        if T::from_f64(2.0) * y > mu {
            T::from_f64(4.0) * y
        } else {
            mu
        }
    }

    /// Keeps the QP's answer and multipliers; the decrease its step must make in the merit.
    fn take_qp(&mut self, run: &mut Run<T>, solution: &QpSolution<T, N, M>, mu: T) -> Decrease<T> {
        self.keep_answer(run, solution);
        // The QP's model at the current point is the objective there; its answer holds the
        // linearised hard rows, so the model of the violation falls to zero.
        let predicted =
            self.qp.objective(&self.nominal_point()) - solution.objective + mu * run.violation;
        let merit = run.objective + mu * run.violation;
        Decrease {
            merit,
            predicted,
            small: T::from_f64(1e-12) * (T::ONE + merit.abs()),
        }
    }

    /// After a step short enough for the Newton model to have been accurate (at most
    /// `100 sqrt(tol)` relative), the KKT residual at its end from the adjoint gradient
    /// alone, and if the point is not optimal yet one more QP on the same Hessian with that
    /// gradient (once per linearisation: the Newton step on a Hessian one short step old
    /// converges nearly as fast) instead of a linearisation.
    #[allow(clippy::too_many_arguments)]
    fn gradient_first(
        &mut self,
        run: &mut Run<T>,
        decrease: Decrease<T>,
        tol: T,
        hessian_reused: bool,
        state: &K::State,
        reference: &K::Reference,
        params: &K::Params,
    ) -> Shortcut {
        let (step_size, size) = self.step_and_size();
        if step_size > T::from_f64(100.0) * tol.sqrt() * size.max(T::ONE) {
            return Shortcut::None;
        }
        let trial = self.moves_of_z();
        run.operations += K::GRADIENT_OPERATIONS;
        let Ok((f, grad)) = self
            .kernels
            .value_and_gradient(&trial, state, reference, params)
        else {
            return Shortcut::None;
        };
        if !decrease.enough(f, T::ONE) {
            return Shortcut::None;
        }
        let flat = grad.as_flattened();
        let grad: [T; N] = core::array::from_fn(|c| if c < NUC { flat[c] } else { T::ZERO });
        let point: [T; N] = core::array::from_fn(|c| if c < NUC { self.z[c] } else { T::ZERO });
        let hz = self.qp.hessian_times(&point);
        let r = self.kkt_residual_with(&grad, &hz, &point, reference);
        if r > tol && hessian_reused {
            return Shortcut::None;
        }
        self.ubar = trial;
        run.objective = f;
        run.step_length = T::ONE;
        run.kkt = r;
        if r <= tol {
            run.status = Status::Converged;
            return Shortcut::Converged;
        }
        for c in 0..NUC {
            self.qp.g[c] = grad[c] - hz[c];
        }
        Shortcut::Reuse
    }

    /// Backtracking on the merit (weight `mu`) along the QP's step, 29 halvings at most; the
    /// full step is linearised at once (its objective comes with the linearisation, and its
    /// hard rows' violation with the QP, which the next iteration needs when the step is
    /// taken, the common case), a shorter one after it is found. `Err` when the point's
    /// linearisation is lost.
    fn line_search(
        &mut self,
        run: &mut Run<T>,
        decrease: Decrease<T>,
        mu: T,
        state: &K::State,
        reference: &K::Reference,
        params: &K::Params,
    ) -> Result<(), SolveError> {
        let start = self.ubar;
        let target = self.moves_of_z();
        let mut alpha = T::ONE;
        let mut trial = target;
        self.ubar = trial;
        let full = self.linearize_at(false, state, reference, params);
        run.operations += K::LINEARIZATION_OPERATIONS;
        let mut linearised = full.is_ok();
        let (mut objective, mut violation) = match full {
            Ok(f) => (f, self.hard_violation()),
            Err(_) => (T::INFINITY, T::ZERO),
        };
        if !decrease.enough(objective + mu * violation, alpha) {
            linearised = false;
            for _ in 1..30 {
                alpha *= T::from_f64(0.5);
                for j in 0..NC {
                    for i in 0..NU {
                        trial[j][i] = start[j][i] + alpha * (target[j][i] - start[j][i]);
                    }
                }
                (objective, violation, _) = K::predict(&trial, state, reference, params);
                run.operations += K::OBJECTIVE_OPERATIONS;
                if decrease.enough(objective + mu * violation, alpha) {
                    break;
                }
            }
        }
        run.step_length = alpha;
        self.ubar = trial;
        (run.objective, run.violation) = (objective, violation);
        if !linearised {
            run.operations += K::LINEARIZATION_OPERATIONS;
            self.linearize_at(false, state, reference, params)
                .map_err(|_| SolveError::ModelNonFinite)?;
        }
        Ok(())
    }

    /// Keeps the QP's answer and multipliers, and its rows' violation for the run.
    pub(super) fn keep_answer(&mut self, run: &mut Run<T>, solution: &QpSolution<T, N, M>) {
        run.max_row_violation = solution.max_row_violation;
        self.z = solution.z;
        self.y_bounds = solution.y_bounds;
        self.y_rows = solution.y_rows;
    }

    /// The step test's first half: the last QP's step in the moves is at most `tol` relative
    /// to the moves at either end, so the QP's answer is its start. Relative alone: a step of
    /// any size is large for moves that are all small.
    fn step_vanished(&self, tol: T) -> bool {
        let (step, start) = self.step_and_size();
        let end = (0..NUC).fold(T::ZERO, |m, c| m.max(self.z[c].abs()));
        step <= tol * start.max(end)
    }

    /// The last QP's step in the moves and the size of the moves it starts from, entry by
    /// entry.
    fn step_and_size(&self) -> (T, T) {
        let start = self.ubar.as_flattened();
        let (mut step, mut size) = (T::ZERO, T::ZERO);
        for c in 0..NUC {
            step = step.max((self.z[c] - start[c]).abs());
            size = size.max(start[c].abs());
        }
        (step, size)
    }

    /// The QP answer's moves.
    pub(super) fn moves_of_z(&self) -> [[T; NU]; NC] {
        core::array::from_fn(|j| core::array::from_fn(|i| self.z[j * NU + i]))
    }
}
