//! The contenders of the benchmarks, each called the way its user would call it every
//! control step, on data replayed from a fixed set of instances.

use clarabel::solver::{DefaultSettingsBuilder, IPSolver};
use mpc_runtime::reference::qp::{ClarabelForm, DenseQpData};

/// How many different instances each benchmark replays.
pub const INSTANCES: usize = 200;

/// Clarabel with its default settings (quiet): build the problem, set up, solve. Returns the
/// first entry of the solution (so nothing is optimised away).
pub fn clarabel_solve(data: &DenseQpData) -> f64 {
    let form = ClarabelForm::new(data);
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .expect("valid settings");
    let mut solver = form.solver(settings).expect("valid problem");
    solver.solve();
    solver.solution.x[0]
}

/// The `osqp` crate (OSQP 0.6) at `eps = 1e-9` with polishing, on `l <= [I; A] z <= u`.
#[cfg(feature = "peers")]
pub mod osqp_peer {
    use mpc_runtime::reference::qp::DenseQpData;
    use osqp::{CscMatrix, Problem, Settings};

    /// OSQP's stand-in for an absent bound.
    const INF: f64 = 1e30;

    fn settings() -> Settings {
        Settings::default()
            .verbose(false)
            .eps_abs(1e-9)
            .eps_rel(1e-9)
            .polish(true)
            .max_iter(100_000)
    }

    /// Dense upper triangle of `H` (every entry kept, so updates keep the pattern).
    fn p_matrix(d: &DenseQpData) -> CscMatrix<'static> {
        let n = d.n();
        CscMatrix::from_row_iter_dense(n, n, d.h.iter().flatten().copied()).into_upper_tri()
    }

    fn a_matrix(d: &DenseQpData) -> CscMatrix<'static> {
        let n = d.n();
        let rows = n + d.a.len();
        let identity = (0..n).map(|i| (0..n).map(move |j| if i == j { 1.0 } else { 0.0 }));
        let dense: Vec<f64> = identity
            .flatten()
            .chain(d.a.iter().flatten().copied())
            .collect();
        CscMatrix::from_row_iter_dense(rows, n, dense)
    }

    fn bounds(d: &DenseQpData) -> (Vec<f64>, Vec<f64>) {
        let clip = |x: &f64| x.clamp(-INF, INF);
        (
            d.lb.iter().chain(&d.lba).map(clip).collect(),
            d.ub.iter().chain(&d.uba).map(clip).collect(),
        )
    }

    /// A problem set up for `d`.
    pub fn setup(d: &DenseQpData) -> Problem {
        let (l, u) = bounds(d);
        Problem::new(p_matrix(d), &d.g, a_matrix(d), &l, &u, &settings()).expect("valid problem")
    }

    /// First entry of the solution of a solved problem.
    pub fn first(problem: &mut Problem) -> f64 {
        problem.solve().x().map_or(f64::NAN, |x| x[0])
    }

    /// Set up and solve from scratch.
    pub fn cold(d: &DenseQpData) -> f64 {
        first(&mut setup(d))
    }

    /// Update a problem set up earlier with `d`'s data and solve, warm-started from its last
    /// solution.
    pub fn warm(problem: &mut Problem, d: &DenseQpData) -> f64 {
        let (l, u) = bounds(d);
        problem.update_P_A(p_matrix(d), a_matrix(d));
        problem.update_lin_cost(&d.g);
        problem.update_bounds(&l, &u);
        first(problem)
    }
}
