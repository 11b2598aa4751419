//! The dense QP solver against Clarabel (and, with `--features peers`, OSQP) on the QP shapes
//! of the ASR controllers. Each group replays `INSTANCES` different problems in order, drifting
//! like consecutive control steps, so a warm start meets realistic changes and never the same
//! data twice in a row.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use mpc_benches::{INSTANCES, clarabel_solve};
use mpc_runtime::qp::{DenseQpSolver, QpFactor, QpProblem, Start};
use mpc_runtime::reference::qp::DenseQpData;
use mpc_tests::dense::to_problem;
use mpc_tests::mpc_like::{replanner_qp, replanner_steps, tracker_qp, tracker_steps};

fn group<const N: usize, const M: usize>(c: &mut Criterion, name: &str, data: Vec<DenseQpData>) {
    let problems: Vec<QpProblem<f64, N, M>> = data.iter().map(to_problem).collect();
    let mut g = c.benchmark_group(name);
    let mut solver = DenseQpSolver::<f64, N, M>::default();
    let mut k = 0;
    g.bench_function("dense", |b| {
        b.iter(|| {
            k = (k + 1) % INSTANCES;
            solver.solve(black_box(&problems[k]), Start::Cold).z[0]
        })
    });
    g.bench_function("dense_warm", |b| {
        b.iter(|| {
            k = (k + 1) % INSTANCES;
            solver.solve(black_box(&problems[k]), Start::Previous).z[0]
        })
    });
    // The factor of H supplied, as generated code does when H is time-invariant: what the
    // iterations cost without the Cholesky factorisation and inversion.
    let factors: Vec<QpFactor<f64, N>> = problems
        .iter()
        .map(|p| QpFactor::new(&p.h).expect("convex"))
        .collect();
    g.bench_function("dense_factored", |b| {
        b.iter(|| {
            k = (k + 1) % INSTANCES;
            solver
                .solve_factored(black_box(&problems[k]), &factors[k], Start::Cold)
                .z[0]
        })
    });
    g.bench_function("clarabel", |b| {
        b.iter(|| {
            k = (k + 1) % INSTANCES;
            clarabel_solve(black_box(&data[k]))
        })
    });
    #[cfg(feature = "peers")]
    {
        use mpc_benches::osqp_peer;
        g.bench_function("osqp", |b| {
            b.iter(|| {
                k = (k + 1) % INSTANCES;
                osqp_peer::cold(black_box(&data[k]))
            })
        });
        let mut problem = osqp_peer::setup(&data[0]);
        g.bench_function("osqp_warm", |b| {
            b.iter(|| {
                k = (k + 1) % INSTANCES;
                osqp_peer::warm(&mut problem, black_box(&data[k]))
            })
        });
    }
    g.finish();
}

fn qp(c: &mut Criterion) {
    // The same sequences as the test `qp::mpc_shaped_qps_agree_with_clarabel`.
    let tracker = tracker_steps(7, INSTANCES);
    group::<8, 0>(
        c,
        "qp_tracker",
        tracker.iter().map(|s| tracker_qp(s, false)).collect(),
    );
    let replanner = replanner_steps(11, INSTANCES);
    group::<2, 0>(
        c,
        "qp_replanner",
        replanner.iter().map(replanner_qp).collect(),
    );
    group::<8, 80>(
        c,
        "qp_state_constrained",
        tracker.iter().map(|s| tracker_qp(s, true)).collect(),
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(std::time::Duration::from_millis(500))
        .measurement_time(std::time::Duration::from_secs(5));
    targets = qp
}
criterion_main!(benches);
