//! What an expansion provides for its problem ([`Kernels`]), and the QP solvers the driver
//! runs on the condensed QP ([`QpBackend`]).

use crate::mpc::SolveError;
use crate::qp::{ActiveSet, DenseQpSolver, QpFactor, QpProblem, QpSolution, SoftQpSolver};
use crate::qp::{SoftWarmStart, StageRun, Start};
use crate::real::Real;

/// The problem-specific half of a controller, emitted by `mpc!`: the model simulated and
/// linearised along given moves, the condensing of that linearisation into the QP, the
/// QP's bounds, the objective and its gradient. Moves are `NC` moves of `NU` inputs; the
/// condensed QP has `N` variables (the moves, then the slacks) and `M` rows (the soft rows,
/// then the increment rows). The kernels keep their own workspace (the trajectory, the
/// Jacobians, the condensing's sums) inside the controller.
pub trait Kernels<T: Real, const NU: usize, const NC: usize, const N: usize, const M: usize> {
    /// The measured state.
    type State;
    /// The reference window, the input reference and the previous input.
    type Reference;
    /// The run-time parameters.
    type Params;
    /// The predicted states `x_1 .. x_Np`.
    type States: Copy;

    /// The stages each move is held, in order (as [`crate::mpc::Description::blocks`]): the
    /// warm start re-blocks the shifted plan with them.
    const BLOCKS: &'static [usize];
    /// Arithmetic operations of one linearisation and condensing, counted in the macro.
    const LINEARIZATION_OPERATIONS: usize;
    /// Arithmetic operations of one objective with its adjoint gradient.
    const GRADIENT_OPERATIONS: usize;
    /// Arithmetic operations of one objective.
    const OBJECTIVE_OPERATIONS: usize;
    /// Rows of the hard bounds on states and outputs, after the soft rows
    /// ([`Kernels::SOFT_ROWS`]): their linearisation moves with the point, and the SQP's
    /// merit weighs their violation.
    const HARD_ROWS: usize = 0;
    /// The soft rows, the QP's first: one per slack unless a side shares one slack among
    /// its rows ([`Kernels::SOFT_SIDES`]).
    const SOFT_ROWS: usize = N - NU * NC;
    /// The soft rows and their slacks, as runs of a first row, its count, the first slack
    /// variable and whether the rows share it (`per_horizon`): by default one run, each row
    /// `r` with its own slack, the variable `NU * NC + r`; per soft side where one shares.
    const SOFT_SIDES: &'static [(usize, usize, usize, bool)] = &[(0, N - NU * NC, NU * NC, false)];
    /// The slacks of soft bounds declared `soft(w, l2 = 0)`, as runs `(first variable,
    /// count)`: their Hessian entry is zero in the QP, and the driver solves their exact
    /// penalty (see the driver's `exact_penalty` module).
    const EXACT_PENALTY: &'static [(usize, usize)] = &[];
    /// The rows of each bound on states and outputs, one per stage, and their slacks: the
    /// working set moves on with them when the plan is shifted ([`crate::qp::ActiveSet::shift`]).
    const STAGE_RUNS: &'static [StageRun] = &[];
    /// Whether the linearisations take their states from kept nodes (multiple shooting,
    /// [`Kernels::nodes`]) rather than from the simulation of the moves.
    const MULTIPLE_SHOOTING: bool = false;
    /// Whether [`Kernels::condense`] gives the exact Hessian of the objective, which may be
    /// indefinite, rather than a Gauss-Newton one, which is not.
    const EXACT_HESSIAN: bool = false;

    /// The workspace with every entry zero (all its bits zero), which [`Kernels::init`]
    /// prepares: a constant, so that a controller can be built where it is kept.
    const BLANK: Self;

    /// Sets what never changes in the QP (slack weights and bounds, increment rows, the
    /// constant parts of the condensing) and in the kernels (a constant factor), on
    /// [`Kernels::BLANK`] and a QP without bounds.
    fn init(&mut self, qp: &mut QpProblem<T, N, M>);

    /// `Err(NonFinite(..))` for a non-finite argument.
    fn check(
        state: &Self::State,
        reference: &Self::Reference,
        params: &Self::Params,
    ) -> Result<(), SolveError>;

    /// Simulates and linearises the model along `moves` from `state`, keeping what the
    /// condensing needs; returns the objective of `moves`. `Err(ModelNonFinite)` when a
    /// value along the way is not finite. With multiple shooting, `at_nodes` and nodes
    /// kept ([`Kernels::nodes`]), stage `k` linearises at `(x_k, moves)` with `x_k` the
    /// kept node instead of the simulated state, and keeps the defects; the objective is
    /// then that of the nodes. Single shooting ignores `at_nodes`.
    fn linearize(
        &mut self,
        moves: &[[T; NU]; NC],
        at_nodes: bool,
        state: &Self::State,
        reference: &Self::Reference,
        params: &Self::Params,
    ) -> Result<T, SolveError>;

    /// Condenses the last linearisation: the Hessian's move block, the objective's gradient
    /// at `moves` in `g`'s move part, and the soft rows (their coefficients and offsets).
    fn condense(
        &mut self,
        qp: &mut QpProblem<T, N, M>,
        moves: &[[T; NU]; NC],
        reference: &Self::Reference,
    );

    /// With the exact Hessian: replaces the last linearisation's curvature by its
    /// Gauss-Newton part (the model's second derivatives dropped, the penalties' Hessians
    /// clipped to their semidefinite parts), for a block [`Kernels::condense`] found
    /// indefinite.
    fn gauss_newton(&mut self) {}

    /// Sets the QP's bounds: the input box (within the increment limits of the first move),
    /// the increment rows' limits and the soft rows' limits against the condensed offsets.
    fn bounds(
        &self,
        qp: &mut QpProblem<T, N, M>,
        reference: &Self::Reference,
        params: &Self::Params,
    );

    /// Per input, the limits on its increment between consecutive moves (infinite where
    /// there are none).
    fn increment_limits(params: &Self::Params) -> [(T, T); NU];

    /// The constant factor of a constant Hessian (a linear model), if any.
    fn factor(&self) -> Option<&QpFactor<T, N>> {
        None
    }

    /// The objective of `moves` and its gradient in them, by the adjoint.
    fn value_and_gradient(
        &mut self,
        moves: &[[T; NU]; NC],
        state: &Self::State,
        reference: &Self::Reference,
        params: &Self::Params,
    ) -> Result<(T, [[T; NU]; NC]), SolveError>;

    /// The gradient of the move terms alone (the input and increment weights) at `moves`:
    /// the stopping test sets it against the stage terms' (see the driver's
    /// `kkt_residual_with`).
    fn move_terms_gradient(moves: &[[T; NU]; NC], reference: &Self::Reference) -> [[T; NU]; NC];

    /// The objective of `moves`, the violation of the hard bounds on states and outputs
    /// along them (the sum over their rows of how far each lies outside), and the states it
    /// simulated.
    fn predict(
        moves: &[[T; NU]; NC],
        state: &Self::State,
        reference: &Self::Reference,
        params: &Self::Params,
    ) -> (T, T, Self::States);

    /// The input the first stage applies with `moves` at `state`: the first move, or under
    /// `feedback` the feedback's input with it (within the input bounds, which the QP holds
    /// as rows to its tolerance).
    fn applied_input(moves: &[[T; NU]; NC], state: &Self::State, params: &Self::Params) -> [T; NU] {
        let _ = (state, params);
        moves[0]
    }

    /// The states of the last linearisation.
    fn states(&self) -> Self::States;

    /// The largest defect of the last linearisation (zero in single shooting).
    fn max_defect(&self) -> T {
        T::ZERO
    }

    /// Multiple shooting: keeps the states the next solve linearises at, from the last
    /// linearisation (at `ubar`) and the answer's `moves`, taken as `warm_start` takes the
    /// moves. Single shooting keeps none.
    fn keep_nodes(
        &mut self,
        ubar: &[[T; NU]; NC],
        moves: &[[T; NU]; NC],
        warm_start: crate::mpc::WarmStart,
        params: &Self::Params,
    ) {
        let _ = (ubar, moves, warm_start, params);
    }

    /// Multiple shooting: the states kept for the next linearisation (`None` when it will
    /// simulate them, and always in single shooting).
    fn nodes(&self) -> Option<Self::States> {
        None
    }

    /// Multiple shooting: sets the states kept for the next linearisation (`None` to
    /// simulate). Single shooting keeps none.
    fn set_nodes(&mut self, nodes: Option<Self::States>) {
        let _ = nodes;
    }
}

/// A dense QP solver as the driver uses it: solve from the previous working set (with a
/// factor of the Hessian, when one is given), count, keep and put back the working set.
pub trait QpBackend<T, const N: usize, const M: usize> {
    /// The solver with every entry zero (all its bits zero), not usable before
    /// [`QpBackend::prepare`]: a constant, so that a controller can be built where it is kept.
    const BLANK: Self;
    /// Makes [`QpBackend::BLANK`] usable, in place: its settings for its size.
    fn prepare(&mut self);
    /// The working sets a failed step puts back.
    type WorkingSet: Copy;
    /// Solves `qp` from the previous working set.
    fn solve_qp(
        &mut self,
        qp: &QpProblem<T, N, M>,
        factor: Option<&QpFactor<T, N>>,
    ) -> &QpSolution<T, N, M>;
    /// The estimated arithmetic of the last solve.
    fn qp_operations(&self) -> usize;
    /// The working sets the next solve starts from.
    fn working_set(&self) -> Self::WorkingSet;
    /// Puts back working sets taken with [`QpBackend::working_set`].
    fn restore_working_set(&mut self, set: &Self::WorkingSet);
    /// Forgets the working sets.
    fn forget(&mut self);
    /// Moves the working sets on by a stage, as the plan is ([`crate::qp::ActiveSet::shift`]).
    fn shift_working_set(&mut self, nu: usize, blocks: &[usize], runs: &[StageRun]);
}

/// The two solvers have the same methods under their own names.
macro_rules! qp_backend {
    ($solver:ty, $set:ty, $($k:ident),*) => {
        impl<T: Real, const N: usize, $(const $k: usize,)* const M: usize> QpBackend<T, N, M>
            for $solver
        {
            type WorkingSet = $set;
            const BLANK: Self = <$solver>::BLANK;
            fn prepare(&mut self) {
                <$solver>::prepare(self);
            }
            fn solve_qp(
                &mut self,
                qp: &QpProblem<T, N, M>,
                factor: Option<&QpFactor<T, N>>,
            ) -> &QpSolution<T, N, M> {
                match factor {
                    Some(f) => self.solve_factored(qp, f, Start::Previous),
                    None => self.solve(qp, Start::Previous),
                }
            }
            fn qp_operations(&self) -> usize {
                self.operations()
            }
            fn working_set(&self) -> Self::WorkingSet {
                self.warm_start()
            }
            fn restore_working_set(&mut self, set: &Self::WorkingSet) {
                self.restore_warm_start(set);
            }
            fn forget(&mut self) {
                self.reset();
            }
            fn shift_working_set(&mut self, nu: usize, blocks: &[usize], runs: &[StageRun]) {
                self.shift_warm_start(nu, blocks, runs);
            }
        }
    };
}

qp_backend!(DenseQpSolver<T, N, M>, ActiveSet<N, M>,);
qp_backend!(SoftQpSolver<T, N, K, M>, SoftWarmStart<N, K, M>, K);
