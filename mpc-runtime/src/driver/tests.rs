//! The driver on hand-written kernels, not an expansion: a Rosenbrock valley in two moves of
//! one input, `f(u) = (a - u0)^2 + 100 (u1 - u0^2)^2` with its minimum at `(a, a^2)`, as
//! least squares (Gauss-Newton) or with its exact Hessian, in a box. The target `a` is the
//! reference; the state is only checked.

use super::{Kernels, Solver, SqpSettings};
use crate::mpc::{Argument, SolveError, Status, WarmStart};
use crate::qp::{DenseQpSolver, QpProblem};

/// Kernels of the valley; `EXACT` gives the exact Hessian, indefinite away from the valley.
#[derive(Clone, Debug)]
struct Valley<const EXACT: bool> {
    /// Where the last linearisation was.
    at: [f64; 2],
    /// Whether the curvature is dropped (the Gauss-Newton fallback), and how often it was.
    gauss_newton: bool,
    fallbacks: usize,
    /// The box on the first move's input is `[-2, first_max]`.
    first_max: f64,
    /// The model gives a NaN beyond this first move.
    finite_below: f64,
}

impl<const EXACT: bool> Valley<EXACT> {
    fn value(a: f64, u: [f64; 2]) -> f64 {
        (a - u[0]).powi(2) + 100.0 * (u[1] - u[0] * u[0]).powi(2)
    }

    fn gradient(a: f64, u: [f64; 2]) -> [f64; 2] {
        let r = u[1] - u[0] * u[0];
        [-2.0 * (a - u[0]) - 400.0 * u[0] * r, 200.0 * r]
    }
}

type Moves = [[f64; 1]; 2];

fn flat(m: &Moves) -> [f64; 2] {
    [m[0][0], m[1][0]]
}

impl<const EXACT: bool> Kernels<f64, 1, 2, 2, 0> for Valley<EXACT> {
    type State = f64;
    type Reference = f64;
    type Params = ();
    type States = [[f64; 2]; 1];
    const BLOCKS: &'static [usize] = &[1, 1];
    const LINEARIZATION_OPERATIONS: usize = 10;
    const GRADIENT_OPERATIONS: usize = 7;
    const OBJECTIVE_OPERATIONS: usize = 5;
    const EXACT_HESSIAN: bool = EXACT;
    const BLANK: Self = Valley {
        at: [0.0; 2],
        gauss_newton: false,
        fallbacks: 0,
        first_max: 2.0,
        finite_below: f64::INFINITY,
    };

    fn init(&mut self, _: &mut QpProblem<f64, 2, 0>) {}

    fn check(state: &f64, a: &f64, _: &()) -> Result<(), SolveError> {
        match (state.is_finite(), a.is_finite()) {
            (true, true) => Ok(()),
            (false, _) => Err(SolveError::NonFinite(Argument::State)),
            (_, false) => Err(SolveError::NonFinite(Argument::Reference)),
        }
    }

    fn linearize(
        &mut self,
        moves: &Moves,
        _: bool,
        _: &f64,
        a: &f64,
        _: &(),
    ) -> Result<f64, SolveError> {
        self.at = flat(moves);
        self.gauss_newton = false;
        if self.at[0] >= self.finite_below {
            return Err(SolveError::ModelNonFinite);
        }
        Ok(Self::value(*a, self.at))
    }

    fn condense(&mut self, qp: &mut QpProblem<f64, 2, 0>, moves: &Moves, a: &f64) {
        let u = flat(moves);
        let curvature = if EXACT && !self.gauss_newton {
            // The residual's own curvature: -400 (u1 - u0^2) on the first move.
            -400.0 * (u[1] - u[0] * u[0])
        } else {
            0.0
        };
        qp.h = [
            [2.0 + 800.0 * u[0] * u[0] + curvature, -400.0 * u[0]],
            [-400.0 * u[0], 200.0],
        ];
        qp.g = Self::gradient(*a, u);
    }

    fn gauss_newton(&mut self) {
        self.gauss_newton = true;
        self.fallbacks += 1;
    }

    fn bounds(&self, qp: &mut QpProblem<f64, 2, 0>, _: &f64, _: &()) {
        qp.lb = [-2.0, -2.0];
        qp.ub = [self.first_max, 2.0];
    }

    fn increment_limits(_: &()) -> [(f64, f64); 1] {
        [(f64::NEG_INFINITY, f64::INFINITY)]
    }

    fn value_and_gradient(
        &mut self,
        moves: &Moves,
        _: &f64,
        a: &f64,
        _: &(),
    ) -> Result<(f64, Moves), SolveError> {
        let u = flat(moves);
        let g = Self::gradient(*a, u);
        Ok((Self::value(*a, u), [[g[0]], [g[1]]]))
    }

    /// `(a - u0)^2` is the move term, the valley's walls the stage term.
    fn move_terms_gradient(moves: &Moves, a: &f64) -> Moves {
        [[-2.0 * (a - moves[0][0])], [0.0]]
    }

    fn predict(moves: &Moves, _: &f64, a: &f64, _: &()) -> (f64, f64, [[f64; 2]; 1]) {
        let u = flat(moves);
        (Self::value(*a, u), 0.0, [u])
    }

    fn states(&self) -> [[f64; 2]; 1] {
        [self.at]
    }
}

type GaussNewton = Solver<f64, Valley<false>, DenseQpSolver<f64, 2, 0>, 1, 2, 2, 2, 0>;
type Exact = Solver<f64, Valley<true>, DenseQpSolver<f64, 2, 0>, 1, 2, 2, 2, 0>;

const SQP: SqpSettings = SqpSettings {
    max_iter: 100,
    tol: 1e-10,
    warm_start: WarmStart::Previous,
};

/// Rosenbrock's classic start.
const START: Moves = [[-1.2], [1.0]];

fn near(m: &Moves, u: [f64; 2], tol: f64) -> bool {
    (m[0][0] - u[0]).abs() <= tol && (m[1][0] - u[1]).abs() <= tol
}

#[test]
fn sqp_converges_to_the_minimum_of_the_valley() {
    for a in [1.0, -0.5, 0.7] {
        let mut s = GaussNewton::BLANK;
        s.set_start(START);
        let r = s
            .solve_sqp::<0>(&SQP, &0.0, &a, &())
            .expect("the valley solves");
        assert_eq!(r.status, Status::Converged, "a = {a}");
        assert!(r.kkt_residual <= 1e-10, "a = {a}: KKT {:e}", r.kkt_residual);
        assert!(near(&r.moves, [a, a * a], 1e-8), "a = {a}: {:?}", r.moves);
        assert!(r.iterations > 1, "a = {a}: {} iterations", r.iterations);
        assert!((r.objective - Valley::<false>::value(a, [a, a * a])).abs() <= 1e-14);
        assert_eq!(
            s.start_moves(),
            &r.moves,
            "warm start: the answer as it was"
        );
    }
}

#[test]
fn the_minimum_on_an_active_bound_is_found() {
    let mut s = GaussNewton::BLANK;
    s.kernels.first_max = 0.5;
    s.set_start(START);
    let r = s
        .solve_sqp::<0>(&SQP, &0.0, &1.0, &())
        .expect("the valley solves");
    assert_eq!(r.status, Status::Converged);
    assert!(near(&r.moves, [0.5, 0.25], 1e-9), "{:?}", r.moves);
    assert_eq!(r.bound_projection, 0.0);
}

#[test]
fn the_stopping_test_holds_at_the_optimum_and_the_cap_says_so() {
    let mut s = GaussNewton::BLANK;
    s.set_start([[1.0], [1.0]]);
    let r = s.solve_sqp::<0>(&SQP, &0.0, &1.0, &()).expect("solves");
    assert_eq!((r.status, r.iterations), (Status::Converged, 1));
    assert!(near(&r.moves, [1.0, 1.0], 1e-12));

    let capped = SqpSettings { max_iter: 2, ..SQP };
    s.set_start(START);
    let r = s.solve_sqp::<0>(&capped, &0.0, &1.0, &()).expect("solves");
    assert_eq!((r.status, r.iterations), (Status::MaxIterations, 2));
    assert!(r.kkt_residual > 1e-10, "KKT {:e}", r.kkt_residual);
}

#[test]
fn an_indefinite_exact_hessian_falls_back_to_gauss_newton() {
    let mut s = Exact::BLANK;
    // At (0, 1) the exact Hessian is diag(-398, 200): condensed again without curvature.
    let h = s
        .qp_at(&[[0.0], [1.0]], &0.0, &1.0, &())
        .expect("linearises")
        .h;
    assert_eq!(h, [[2.0, 0.0], [0.0, 200.0]]);
    assert_eq!(s.kernels.fallbacks, 1);
    // Near the minimum the exact Hessian is positive definite and kept.
    let h = s
        .qp_at(&[[1.0], [1.0]], &0.0, &1.0, &())
        .expect("linearises")
        .h;
    assert_eq!(h, [[802.0, -400.0], [-400.0, 200.0]]);
    assert_eq!(s.kernels.fallbacks, 1);

    s.set_start([[0.0], [1.0]]);
    let r = s.solve_sqp::<0>(&SQP, &0.0, &1.0, &()).expect("solves");
    assert_eq!(r.status, Status::Converged);
    assert!(near(&r.moves, [1.0, 1.0], 1e-8), "{:?}", r.moves);
    assert!(s.kernels.fallbacks >= 2);
}

/// The moves, start and answer of `s`'s next solve, to compare a solver with a copy.
fn next_solve(s: &mut GaussNewton) -> (Moves, Moves, Moves, f64, usize) {
    let (moves, start) = (*s.moves(), *s.start_moves());
    let r = s.solve_sqp::<0>(&SQP, &0.0, &1.0, &()).expect("solves");
    (moves, start, r.moves, r.objective, r.qp_iterations)
}

#[test]
fn errors_leave_the_solver_as_it_was() {
    let mut s = GaussNewton::BLANK;
    s.set_start(START);
    s.solve_sqp::<0>(&SQP, &0.0, &0.5, &()).expect("solves");
    s.set_start(START);
    let copy = s.clone();
    let nan = s.solve_sqp::<0>(&SQP, &f64::NAN, &1.0, &());
    assert_eq!(nan.err(), Some(SolveError::NonFinite(Argument::State)));
    let nan = s.solve_once::<0>(WarmStart::Shift, &0.0, &f64::INFINITY, &());
    assert_eq!(nan.err(), Some(SolveError::NonFinite(Argument::Reference)));
    // The model fails past u0 = 0.3, which the line search reaches on the way to 1.
    s.kernels.finite_below = 0.3;
    let lost = s.solve_sqp::<0>(&SQP, &0.0, &1.0, &());
    assert_eq!(lost.err(), Some(SolveError::ModelNonFinite));
    s.kernels.finite_below = f64::INFINITY;
    // A box the QP cannot meet.
    s.kernels.first_max = -3.0;
    assert_eq!(
        s.solve_sqp::<0>(&SQP, &0.0, &1.0, &()).err(),
        Some(SolveError::Infeasible)
    );
    s.kernels.first_max = 2.0;
    assert_eq!(next_solve(&mut s), next_solve(&mut copy.clone()));
}

#[test]
fn one_qp_takes_the_newton_step_of_the_warm_start() {
    let mut s = GaussNewton::BLANK;
    let start = [0.5, 0.0];
    s.set_start([[start[0]], [start[1]]]);
    let r = s
        .solve_once::<0>(WarmStart::Shift, &0.0, &1.0, &())
        .expect("solves");
    // The Gauss-Newton step: H dz = -g at the start.
    let g = Valley::<false>::gradient(1.0, start);
    let h = [[2.0 + 800.0 * 0.25, -200.0], [-200.0, 200.0]];
    let det = h[0][0] * h[1][1] - h[0][1] * h[1][0];
    let dz = [
        -(h[1][1] * g[0] - h[0][1] * g[1]) / det,
        -(h[0][0] * g[1] - h[1][0] * g[0]) / det,
    ];
    let expected = [start[0] + dz[0], start[1] + dz[1]];
    assert!(
        near(&r.moves, expected, 1e-12),
        "{:?} against {expected:?}",
        r.moves
    );
    // One iteration, and the status says so; the residual is the start's (its gradient is
    // not zero), and the objective the answer's.
    assert_eq!((r.status, r.iterations), (Status::OneIteration, 1));
    assert!(r.kkt_residual > 1e-3);
    assert_eq!(r.objective, Valley::<false>::value(1.0, flat(&r.moves)));
    assert_eq!(
        s.start_moves(),
        &[r.moves[1], r.moves[1]],
        "shifted by one move"
    );
}

#[test]
fn the_answers_residual_is_measured_on_request() {
    let mut s = GaussNewton::BLANK;
    s.set_start([[0.5], [0.0]]);
    let r = s
        .solve_once::<0>(WarmStart::Previous, &0.0, &1.0, &())
        .expect("solves");
    let at_answer = s.answer_residual(&0.0, &1.0, &()).expect("linearises");
    // The answer's residual is what a solve that starts there reports for its start (no
    // bound is active, so the multipliers are zero in both), not the start's.
    let mut again = s.clone();
    let there = again
        .solve_once::<0>(WarmStart::Previous, &0.0, &1.0, &())
        .expect("solves");
    assert!(at_answer > 1e-6, "{at_answer:e}");
    assert!(
        (at_answer - there.kkt_residual).abs() <= 1e-12 * at_answer,
        "{at_answer:e} against {:e}",
        there.kkt_residual
    );
    assert!(
        (at_answer - r.kkt_residual).abs() > 1e-3 * at_answer,
        "the start's residual"
    );
    assert_eq!(s.moves(), &r.moves, "the moves are kept");
    assert_eq!(
        s.answer_residual(&f64::NAN, &1.0, &()),
        Err(SolveError::NonFinite(Argument::State))
    );

    s.set_start(START);
    let r = s.solve_sqp::<0>(&SQP, &0.0, &1.0, &()).expect("solves");
    assert_eq!(r.status, Status::Converged);
    let at_answer = s.answer_residual(&0.0, &1.0, &()).expect("linearises");
    assert!(
        at_answer <= SQP.tol,
        "a converged answer's residual {at_answer:e}"
    );
}

#[test]
fn a_linear_models_one_qp_is_its_answer() {
    let mut s = GaussNewton::BLANK;
    let r = s.solve_exact::<0>(&0.0, &1.0, &()).expect("solves");
    assert_eq!((r.status, r.iterations), (Status::Converged, 1));
}

#[test]
fn small_gradients_are_no_excuse_to_stop_early() {
    // Near a = 1e-3 every gradient is of order 1e-3 or less: an absolute test at 1e-10
    // stops where the first move is off by about 5e-11.
    let a = 1e-3;
    let mut s = GaussNewton::BLANK;
    s.set_start([[0.0], [0.0]]);
    let r = s.solve_sqp::<0>(&SQP, &0.0, &a, &()).expect("solves");
    assert_eq!(r.status, Status::Converged);
    assert!(near(&r.moves, [a, a * a], 1e-13), "{:?}", r.moves);
}

#[test]
fn a_tolerance_below_rounding_stalls_and_says_so() {
    // At a = 10 the minimum is on the box and the gradient's terms are of order 1e2, so
    // rounding leaves a residual of about 2e-13: 1e-12 is met, 1e-14 is not, and the QP's
    // steps vanish to it.
    let solve = |tol: f64| {
        let mut s = GaussNewton::BLANK;
        s.set_start([[0.0], [0.0]]);
        let set = SqpSettings { tol, ..SQP };
        s.solve_sqp::<0>(&set, &0.0, &10.0, &()).expect("solves")
    };
    let met = solve(1e-12);
    assert_eq!(met.status, Status::Converged);
    assert!(met.kkt_residual <= 1e-12);
    let below = solve(1e-14);
    assert_eq!(below.status, Status::Stalled, "{below:?}");
    assert!(below.kkt_residual > 1e-14 && below.iterations < SQP.max_iter);
    // Where the one that met 1e-12 ended (the minimum on the box's edge, u1 = 2).
    assert!(
        near(&below.moves, flat(&met.moves), 1e-9),
        "{:?}",
        below.moves
    );
}
