//! Runs the embedded (compile-time sized) dense solver on runtime-sized cases.
//!
//! Each case is solved by an instance with exactly `N = n` variables and `M` the smallest of
//! 0, 16 or 56 rows that holds its `m` rows (and 8 x 80 for the state-constrained tracker
//! shape); spare rows are free (infinite bounds), so they never enter the working set.

use mpc_runtime::Real;
use mpc_runtime::qp::{DenseQpSolver, QpProblem, QpSettings, QpStatus, Start};
use mpc_runtime::reference::qp::DenseQpData;

/// What the dense solver returned, unpadded, in `f64`.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// Status.
    pub status: QpStatus,
    /// Minimiser.
    pub z: Vec<f64>,
    /// Bound multipliers.
    pub y_bounds: Vec<f64>,
    /// Row multipliers (the case's rows only).
    pub y_rows: Vec<f64>,
    /// Objective reported by the solver.
    pub objective: f64,
    /// Working-set changes.
    pub iterations: usize,
    /// Largest row violation reported by the solver.
    pub max_row_violation: f64,
}

/// The case as a fixed-size problem (rows padded with free ones).
pub fn to_problem<T: Real, const N: usize, const M: usize>(d: &DenseQpData) -> QpProblem<T, N, M> {
    assert!(
        d.n() == N && d.a.len() <= M,
        "case of size {}x{} in a {N}x{M} instance",
        d.n(),
        d.a.len()
    );
    let mut qp = QpProblem::<T, N, M>::unconstrained();
    let c = T::from_f64;
    for i in 0..N {
        for j in 0..N {
            qp.h[i][j] = c(d.h[i][j]);
        }
        qp.g[i] = c(d.g[i]);
        qp.lb[i] = c(d.lb[i]);
        qp.ub[i] = c(d.ub[i]);
    }
    for (k, row) in d.a.iter().enumerate() {
        for j in 0..N {
            qp.a[k][j] = c(row[j]);
        }
        qp.lba[k] = c(d.lba[k]);
        qp.uba[k] = c(d.uba[k]);
    }
    qp
}

/// Solves the cases in order with one solver; each solve after the first starts from the
/// previous working set when `warm`.
pub fn solve_sequence<T: Real, const N: usize, const M: usize>(
    cases: &[&DenseQpData],
    warm: bool,
    max_iter: Option<usize>,
) -> Vec<Outcome> {
    let mut settings = QpSettings::<T>::for_size(N, M);
    if let Some(cap) = max_iter {
        settings.max_iter = cap;
    }
    let mut solver = Box::new(DenseQpSolver::<T, N, M>::new(settings));
    cases
        .iter()
        .map(|d| {
            let qp = Box::new(to_problem::<T, N, M>(d));
            let start = if warm { Start::Previous } else { Start::Cold };
            let s = solver.solve(&qp, start);
            let m = d.a.len();
            Outcome {
                status: s.status,
                z: s.z.iter().map(|x| x.to_f64()).collect(),
                y_bounds: s.y_bounds.iter().map(|x| x.to_f64()).collect(),
                y_rows: s.y_rows[..m].iter().map(|x| x.to_f64()).collect(),
                objective: s.objective.to_f64(),
                iterations: s.iterations,
                max_row_violation: s.max_row_violation.to_f64(),
            }
        })
        .collect()
}

/// The row capacity used for `m` rows.
pub fn row_capacity(m: usize) -> usize {
    match m {
        0 => 0,
        1..=16 => 16,
        17..=56 => 56,
        _ => 80,
    }
}

macro_rules! dispatch {
    ($t:ty, $n:expr, $m:expr, $args:tt; $($N:literal)*) => {
        match ($n, row_capacity($m)) {
            $(
                ($N, 0) => solve_sequence::<$t, $N, 0> $args,
                ($N, 16) => solve_sequence::<$t, $N, 16> $args,
                ($N, 56) => solve_sequence::<$t, $N, 56> $args,
            )*
            (8, 80) => solve_sequence::<$t, 8, 80> $args,
            (n, m) => panic!("no dense instance for {n} variables and {m} rows"),
        }
    };
}

/// Solves a sequence of cases of one size (1 to 16 variables, up to 56 rows; or 8 x 80) in `T`.
pub fn solve<T: Real>(cases: &[&DenseQpData], warm: bool, max_iter: Option<usize>) -> Vec<Outcome> {
    let n = cases[0].n();
    let m = cases.iter().map(|c| c.a.len()).max().unwrap_or(0);
    dispatch!(T, n, m, (cases, warm, max_iter); 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16)
}

/// One cold solve in `T`.
pub fn solve_one<T: Real>(case: &DenseQpData) -> Outcome {
    solve::<T>(&[case], false, None).remove(0)
}
