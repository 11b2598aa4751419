//! The embedded dense QP solver against the Clarabel witness and against known minimisers.

use mpc_runtime::qp::{DenseQpSolver, QpFactor, QpProblem, QpSettings, QpStatus, Start};
use mpc_runtime::reference::qp::{self as witness, DenseQpData, ReferenceStatus};
use mpc_tests::dense::{self, Outcome};
use mpc_tests::qp_cases::{Case, CaseSpec, Infeasibility};
use proptest::prelude::*;

use crate::config;

fn rel_inf(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(1f64, |m, x| m.max(x.abs()));
    a.iter().zip(b).fold(0f64, |m, (x, y)| m.max((x - y).abs())) / scale
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1.0)
}

/// Random case specs: sizes, conditioning and the degenerate structures in every mix.
fn specs(
    log10_cond: std::ops::RangeInclusive<f64>,
    infeasible: bool,
) -> impl Strategy<Value = CaseSpec> {
    let kind = if infeasible {
        prop_oneof![
            Just(Some(Infeasibility::Farkas)),
            Just(Some(Infeasibility::RowAgainstBox))
        ]
        .boxed()
    } else {
        Just(None).boxed()
    };
    (
        1usize..=16,
        0usize..=48,
        log10_cond,
        prop_oneof![Just(1.0), 0.0..1.0],
        0.0..0.8,
        prop_oneof![Just(0.0), 0.0..0.6],
        0usize..4,
        0usize..5,
        any::<bool>(),
        kind,
        any::<u64>(),
    )
        .prop_map(
            |(n, m, c, bounded, active, weak, equalities, duplicates, twins, infeasible, seed)| {
                // Certificates add up to four rows: stay within the 56-row instance.
                let m = if infeasible.is_some() { m.min(44) } else { m };
                CaseSpec {
                    n,
                    m,
                    log10_cond: c,
                    bounded,
                    active,
                    weak,
                    equalities,
                    duplicates,
                    twins,
                    infeasible,
                    seed,
                }
            },
        )
}

fn ours(case: &Case) -> Outcome {
    dense::solve_one::<f64>(&case.data)
}

fn kkt(case: &Case, o: &Outcome) -> f64 {
    witness::kkt_residual(&case.data, &o.z, &o.y_bounds, &o.y_rows).max()
}

proptest! {
    #![proptest_config(config::cases(1000))]

    /// Condition numbers up to 1e4: the solution agrees with Clarabel's to 1e-6 and with the
    /// known minimiser, the objective to 1e-8.
    #[test]
    fn well_conditioned_agree_with_clarabel(spec in specs(0.0..=4.0, false)) {
        let case = Case::generate(&spec);
        let reference = witness::solve(&case.data);
        prop_assert_eq!(&reference.status, &ReferenceStatus::Solved);
        let o = ours(&case);
        prop_assert_eq!(o.status, QpStatus::Solved);
        let known = case.solution.as_ref().unwrap();
        prop_assert!(rel_inf(&o.z, &reference.z) <= 1e-6, "vs Clarabel {:e}", rel_inf(&o.z, &reference.z));
        prop_assert!(rel_inf(&o.z, known) <= 1e-8, "vs known {:e}", rel_inf(&o.z, known));
        prop_assert!(rel(o.objective, reference.objective) <= 1e-8,
            "objective {} vs {}", o.objective, reference.objective);
        prop_assert!(kkt(&case, &o) <= 1e-9, "kkt {:e}", kkt(&case, &o));
    }
}

proptest! {
    #![proptest_config(config::cases(600))]

    /// Condition numbers 1e4 to 1e8: no solver's vector is accurate in the flat directions,
    /// so the checks are our KKT residual and the objective.
    #[test]
    fn ill_conditioned_are_optimal(spec in specs(4.0..=8.0, false)) {
        let case = Case::generate(&spec);
        let reference = witness::solve(&case.data);
        prop_assert_eq!(&reference.status, &ReferenceStatus::Solved);
        let o = ours(&case);
        prop_assert_eq!(o.status, QpStatus::Solved);
        prop_assert!(kkt(&case, &o) <= 1e-8, "kkt {:e}", kkt(&case, &o));
        prop_assert!(rel(o.objective, reference.objective) <= 1e-8,
            "objective {} vs {}", o.objective, reference.objective);
    }
}

proptest! {
    #![proptest_config(config::cases(400))]

    /// Certified infeasible problems: both solvers say so.
    #[test]
    fn infeasible_verdicts_agree(spec in specs(0.0..=6.0, true)) {
        let case = Case::generate(&spec);
        prop_assert_eq!(witness::solve(&case.data).status, ReferenceStatus::Infeasible);
        prop_assert_eq!(ours(&case).status, QpStatus::Infeasible);
    }
}

proptest! {
    #![proptest_config(config::cases(300))]

    /// The `f32` instance on the well-conditioned problems: within 1e-3 of the minimiser.
    #[test]
    fn f32_solves_well_conditioned(spec in specs(0.0..=4.0, false)) {
        let case = Case::generate(&spec);
        let o = dense::solve_one::<f32>(&case.data);
        prop_assert_eq!(o.status, QpStatus::Solved);
        let known = case.solution.as_ref().unwrap();
        prop_assert!(rel_inf(&o.z, known) <= 1e-3, "f32 error {:e}", rel_inf(&o.z, known));
    }
}

/// A sequence of QPs like consecutive MPC steps: one problem whose linear term drifts.
fn drifting_sequence(spec: &CaseSpec, steps: usize) -> Vec<DenseQpData> {
    use rand::{RngExt, SeedableRng};
    let case = Case::generate(spec);
    let mut rng = rand::rngs::StdRng::seed_from_u64(spec.seed ^ 0xd1f7);
    let scale = case.data.g.iter().fold(1e-3f64, |m, x| m.max(x.abs()));
    let mut data = case.data.clone();
    (0..steps)
        .map(|_| {
            for gi in &mut data.g {
                *gi += 0.05 * scale * (rng.random::<f64>() - 0.5);
            }
            data.clone()
        })
        .collect()
}

/// Warm starts from the previous working set give the cold answer, in no more iterations
/// (median over all steps of 80 drifting sequences).
#[test]
fn warm_start_matches_cold_in_fewer_iterations() {
    let (mut cold_iters, mut warm_iters) = (Vec::new(), Vec::new());
    for s in 0..80u64 {
        let spec = CaseSpec {
            n: 1 + (s as usize * 7) % 16,
            m: (s as usize * 13) % 49,
            log10_cond: (s % 5) as f64,
            bounded: 1.0,
            active: 0.5,
            weak: if s % 3 == 0 { 0.3 } else { 0.0 },
            equalities: (s % 3) as usize,
            duplicates: (s % 4) as usize,
            twins: s % 2 == 0,
            infeasible: None,
            seed: 1000 + s,
        };
        let seq = drifting_sequence(&spec, 25);
        let refs: Vec<&DenseQpData> = seq.iter().collect();
        let cold = dense::solve::<f64>(&refs, false, None);
        let warm = dense::solve::<f64>(&refs, true, None);
        for (k, (c, w)) in cold.iter().zip(&warm).enumerate() {
            assert_eq!(c.status, QpStatus::Solved, "sequence {s} step {k}");
            assert_eq!(w.status, QpStatus::Solved, "sequence {s} step {k}");
            let err = rel_inf(&w.z, &c.z);
            assert!(
                err <= 1e-9,
                "sequence {s} step {k}: warm differs by {err:e}"
            );
            assert!(rel(w.objective, c.objective) <= 1e-12);
            if k > 0 {
                cold_iters.push(c.iterations);
                warm_iters.push(w.iterations);
            }
        }
    }
    let median = |v: &mut Vec<usize>| {
        v.sort_unstable();
        v[v.len() / 2]
    };
    let (mc, mw) = (median(&mut cold_iters), median(&mut warm_iters));
    let mean = |v: &[usize]| v.iter().sum::<usize>() as f64 / v.len() as f64;
    eprintln!(
        "warm start: median iterations cold {mc}, warm {mw}; mean cold {:.2}, warm {:.2} over {} solves",
        mean(&cold_iters),
        mean(&warm_iters),
        cold_iters.len()
    );
    assert!(mw <= mc, "median warm {mw} > cold {mc}");
    assert!(mean(&warm_iters) < mean(&cold_iters));
}

/// Values that break naive code: NaN, infinities, huge, tiny, zero and ordinary numbers.
fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -10.0..10.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => prop_oneof![Just(1e300), Just(-1e300), Just(1e-300), Just(0.0)],
        1 => any::<f64>(),
    ]
}

proptest! {
    #![proptest_config(config::cases(3000))]

    /// Arbitrary data never panics and always yields a status; a usable answer is finite and
    /// inside the simple bounds; and the next good solve is not disturbed by the bad one.
    #[test]
    fn bad_input_gets_a_status(
        h in prop::array::uniform4(prop::array::uniform4(wild())),
        g in prop::array::uniform4(wild()),
        lb in prop::array::uniform4(wild()),
        ub in prop::array::uniform4(wild()),
        a in prop::array::uniform3(prop::array::uniform4(wild())),
        lba in prop::array::uniform3(wild()),
        uba in prop::array::uniform3(wild()),
        diagonal in any::<bool>(),
    ) {
        let mut qp = QpProblem::<f64, 4, 3> { h, g, lb, ub, a, lba, uba };
        if diagonal {
            // Often convex, so the iterations themselves meet the wild numbers.
            for i in 0..4 {
                qp.h[i] = [0.0; 4];
                qp.h[i][i] = 1.0 + i as f64;
            }
        }
        let mut solver = DenseQpSolver::<f64, 4, 3>::default();
        let s = *solver.solve(&qp, Start::Cold);
        let data_finite = qp.h.iter().flatten().chain(&qp.g).chain(qp.a.iter().flatten()).all(|x| x.is_finite());
        if !data_finite {
            prop_assert_eq!(s.status, QpStatus::NonFinite);
        }
        if s.status.is_usable() {
            for i in 0..4 {
                prop_assert!(s.z[i].is_finite());
                prop_assert!(qp.lb[i] <= s.z[i] && s.z[i] <= qp.ub[i], "z {:?} outside bounds", s.z);
            }
        }
        let mut good = QpProblem::<f64, 4, 3>::unconstrained();
        for i in 0..4 {
            good.h[i][i] = 2.0;
            good.g[i] = -1.0 - i as f64;
            good.ub[i] = 1.5;
        }
        let after = *solver.solve(&good, Start::Previous);
        let fresh = *DenseQpSolver::<f64, 4, 3>::default().solve(&good, Start::Cold);
        prop_assert_eq!(after.status, QpStatus::Solved);
        prop_assert_eq!(after.z, fresh.z);
    }
}

fn small_box_qp() -> QpProblem<f64, 3, 1> {
    let mut qp = QpProblem::<f64, 3, 1>::unconstrained();
    qp.h = [[4.0, 0.0, 0.0], [1.0, 3.0, 0.0], [0.5, -1.0, 2.0]];
    qp.h[0][1] = 1.0;
    qp.h[0][2] = 0.5;
    qp.h[1][2] = -1.0;
    qp.g = [-8.0, 6.0, -5.0];
    qp.lb = [-1.0; 3];
    qp.ub = [1.0; 3];
    qp.a = [[1.0, 1.0, 1.0]];
    qp.uba = [0.5];
    qp
}

/// A supplied factor gives the same answer as factorising inside the solve.
#[test]
fn supplied_factor_matches() {
    let qp = small_box_qp();
    let factor = QpFactor::new(&qp.h).unwrap();
    let mut a = DenseQpSolver::<f64, 3, 1>::default();
    let mut b = DenseQpSolver::<f64, 3, 1>::default();
    let sa = *a.solve(&qp, Start::Cold);
    let sb = *b.solve_factored(&qp, &factor, Start::Cold);
    assert_eq!(sa.status, QpStatus::Solved);
    assert!(
        sa.active.count() > 0,
        "the example should have active constraints"
    );
    assert_eq!(sa, sb);
    let reference = witness::solve(&DenseQpData::from(&qp));
    assert!(rel_inf(&sa.z, &reference.z) <= 1e-8);
    // Starting from the optimal working set needs no iteration.
    let warm = sa.active;
    let sc = *a.solve_factored(&qp, &factor, Start::From(&warm));
    assert_eq!(sc.iterations, 0);
    assert!(rel_inf(&sc.z, &sa.z) <= 1e-14);
}

/// At the iteration cap the iterate is inside the simple bounds and says how far the rows
/// are from holding.
#[test]
fn iteration_cap_keeps_simple_bounds() {
    let qp = small_box_qp();
    let full = *DenseQpSolver::<f64, 3, 1>::default().solve(&qp, Start::Cold);
    assert!(full.iterations >= 2);
    let mut settings = QpSettings::for_size(3, 1);
    settings.max_iter = 1;
    let mut solver = DenseQpSolver::<f64, 3, 1>::new(settings);
    let s = *solver.solve(&qp, Start::Cold);
    assert_eq!(s.status, QpStatus::MaxIterations);
    for i in 0..3 {
        assert!(qp.lb[i] <= s.z[i] && s.z[i] <= qp.ub[i]);
    }
    assert_eq!(s.max_row_violation, qp.max_row_violation(&s.z));
    assert!(
        s.max_row_violation > 0.0,
        "the capped iterate should still violate the row"
    );
    let violated: Vec<(usize, f64)> = qp.row_violations(&s.z).collect();
    assert_eq!(violated, vec![(0, s.max_row_violation)]);
}

/// An indefinite Hessian is reported, not solved; so is a contradictory bound.
#[test]
fn not_convex_and_crossed_bounds() {
    let mut qp = small_box_qp();
    qp.h[2][2] = -2.0;
    assert_eq!(
        DenseQpSolver::<f64, 3, 1>::default()
            .solve(&qp, Start::Cold)
            .status,
        QpStatus::NotConvex
    );
    assert_eq!(QpFactor::new(&qp.h).unwrap_err(), QpStatus::NotConvex);
    let mut qp = small_box_qp();
    qp.lb[1] = 2.0;
    assert_eq!(
        DenseQpSolver::<f64, 3, 1>::default()
            .solve(&qp, Start::Cold)
            .status,
        QpStatus::Infeasible
    );
    let mut qp = small_box_qp();
    qp.a[0] = [0.0; 3];
    qp.lba[0] = 1.0;
    assert_eq!(
        DenseQpSolver::<f64, 3, 1>::default()
            .solve(&qp, Start::Cold)
            .status,
        QpStatus::Infeasible
    );
    assert_eq!(
        witness::solve(&DenseQpData::from(&qp)).status,
        ReferenceStatus::Infeasible
    );
}

/// The MPC-shaped QPs the benchmarks replay (the same sequences): each agrees with Clarabel,
/// warm starts along the sequence agree with cold solves, and the sets hold a fair share of
/// instances with active bounds (twin thrusters saturating together).
#[test]
fn mpc_shaped_qps_agree_with_clarabel() {
    use mpc_tests::mpc_like::*;
    let tracker = tracker_steps(7, 200);
    let families: [(&str, Vec<DenseQpData>); 3] = [
        (
            "tracker",
            tracker.iter().map(|s| tracker_qp(s, false)).collect(),
        ),
        (
            "state_constrained",
            tracker.iter().map(|s| tracker_qp(s, true)).collect(),
        ),
        (
            "replanner",
            replanner_steps(11, 200).iter().map(replanner_qp).collect(),
        ),
    ];
    for (name, cases) in families {
        let (mut active, mut paired) = (0, 0);
        let refs: Vec<&DenseQpData> = cases.iter().collect();
        let cold = dense::solve::<f64>(&refs, false, None);
        let warm = dense::solve::<f64>(&refs, true, None);
        for ((data, c), w) in cases.iter().zip(&cold).zip(&warm) {
            let reference = witness::solve(data);
            assert_eq!(reference.status, ReferenceStatus::Solved, "{name}");
            assert_eq!(c.status, QpStatus::Solved, "{name}");
            assert!(
                rel_inf(&c.z, &reference.z) <= 1e-6,
                "{name}: {:e}",
                rel_inf(&c.z, &reference.z)
            );
            assert!(rel(c.objective, reference.objective) <= 1e-8, "{name}");
            assert!(rel_inf(&w.z, &c.z) <= 1e-9, "{name}: warm differs");
            let at_bound: Vec<bool> = c.y_bounds.iter().map(|y| *y != 0.0).collect();
            if at_bound.iter().any(|b| *b) || c.y_rows.iter().any(|y| *y != 0.0) {
                active += 1;
            }
            if name != "replanner" && at_bound[0] && at_bound[1] {
                paired += 1;
            }
        }
        eprintln!(
            "{name}: {active}/200 with active constraints, {paired} with a twin pair at its bound"
        );
        assert!(
            active >= 40,
            "{name}: only {active} of 200 have an active constraint"
        );
        if name == "tracker" {
            assert!(paired >= 20, "only {paired} twin pairs at a bound");
        }
    }
}

/// A random QP with soft rows as the generated controllers build it: `K` = 4 moves in a
/// box, 6 rows each with its own slack (an upper side `a'z - s <= ub` or a lower side
/// `a'z + s >= lb`), the slacks' l1 weights from 0.01 to 100 so that some must give.
fn soft_qp(seed: u64) -> QpProblem<f64, 10, 6> {
    use mpc_runtime::mpc::SOFT_L2_PER_L1;
    use rand::{RngExt, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let log10_cond = rng.random_range(0.0..3.0);
    let h = mpc_tests::qp_cases::random_hessian(&mut rng, 4, log10_cond);
    let mut qp = QpProblem::<f64, 10, 6>::unconstrained();
    for i in 0..4 {
        for j in 0..4 {
            qp.h[i][j] = h[(i, j)];
        }
        qp.g[i] = rng.random_range(-3.0..3.0);
        let width = rng.random_range(0.5..2.0);
        (qp.lb[i], qp.ub[i]) = (-width, width);
    }
    for r in 0..6 {
        let s = 4 + r;
        let w = 10f64.powf(rng.random_range(-2.0..2.0));
        qp.h[s][s] = 2.0 * w * SOFT_L2_PER_L1;
        qp.g[s] = w;
        qp.lb[s] = 0.0;
        for j in 0..4 {
            qp.a[r][j] = rng.random_range(-1.0..1.0);
        }
        // Mostly loose limits, sometimes tight ones.
        let margin = rng.random_range(-0.5..2.5);
        if rng.random::<bool>() {
            qp.a[r][s] = -1.0;
            qp.uba[r] = margin;
        } else {
            qp.a[r][s] = 1.0;
            qp.lba[r] = -margin;
        }
    }
    qp
}

/// The soft-row solver gives the full solver's answer, whether it answered without the
/// slacks (every row's multiplier within its weight) or had to solve the full problem,
/// factorising or with a given factor, cold and warm from the previous case; both ways
/// occur.
#[test]
fn soft_rows_without_slacks_match_the_full_solve() {
    use mpc_runtime::qp::SoftQpSolver;
    let mut soft = SoftQpSolver::<f64, 10, 4, 6>::default();
    let mut soft_factored = SoftQpSolver::<f64, 10, 4, 6>::default();
    let (mut without, mut with, mut worst) = (0, 0, 0.0f64);
    for seed in 0..2000 {
        let qp = soft_qp(seed);
        let full = *DenseQpSolver::<f64, 10, 6>::default().solve(&qp, Start::Cold);
        assert_eq!(full.status, QpStatus::Solved, "case {seed}");
        let start = if seed % 2 == 0 {
            Start::Cold
        } else {
            Start::Previous
        };
        let factor = QpFactor::new(&qp.h).unwrap();
        let answers = [
            (*soft.solve(&qp, start), soft.without_slacks()),
            (
                *soft_factored.solve_factored(&qp, &factor, start),
                soft_factored.without_slacks(),
            ),
        ];
        for (s, without_slacks) in answers {
            assert_eq!(s.status, QpStatus::Solved, "case {seed}");
            let gap = rel_inf(&s.z, &full.z);
            worst = worst.max(gap);
            assert!(gap <= 1e-8, "case {seed}: gap {gap:e}");
            assert!(rel(s.objective, full.objective) <= 1e-10, "case {seed}");
            assert!(rel_inf(&s.y_rows, &full.y_rows) <= 1e-6, "case {seed}");
            assert!(rel_inf(&s.y_bounds, &full.y_bounds) <= 1e-6, "case {seed}");
            if without_slacks {
                without += 1;
                assert!(s.z[4..].iter().all(|v| *v == 0.0));
            } else {
                with += 1;
            }
        }
    }
    eprintln!(
        "soft rows: {without} answered without the slacks, {with} with; worst gap {worst:.1e}"
    );
    assert!(
        without >= 1000 && with >= 1000,
        "{without} without, {with} with"
    );
}

/// A condensed Hessian with entries of `1e-229` (an obstacle unicycle standing still: its
/// turn-rate sensitivities underflow along the horizon) once made the Givens rotations'
/// `sqrt(a^2 + b^2)` zero and the solve `Infeasible` on a box; the rotation's length is now
/// scaled. The answer is the one without the tiny entries: every speed at its lower bound.
#[test]
fn tiny_hessian_entries_do_not_break_the_rotations() {
    let t = [
        7.753e-229, 7.236e-229, 6.719e-228, 6.383e-228, 3.024e-228, 3.057e-227,
    ];
    let mut qp = QpProblem::<f64, 6, 0>::unconstrained();
    qp.h = [
        [
            87.7552190467774,
            t[0],
            81.43153777699224,
            t[1],
            529.9549955504496,
            t[4],
        ],
        [t[0], 0.4, t[0], -0.1, t[2], 0.0],
        [
            81.43153777699224,
            t[0],
            81.93153777699224,
            t[1],
            529.8549955504495,
            t[4],
        ],
        [t[1], -0.1, t[1], 0.4, t[3], -0.1],
        [
            529.9549955504496,
            t[2],
            529.8549955504495,
            t[3],
            4769.894959954046,
            t[5],
        ],
        [t[4], 0.0, t[4], -0.1, t[5], 0.30000000000000004],
    ];
    qp.g = [
        82.03068829693596,
        0.0,
        76.1419757438069,
        0.0,
        481.2728423347448,
        0.0,
    ];
    qp.lb = [0.0, -1.5, 0.0, -1.5, 0.0, -1.5];
    qp.ub = [1.0, 1.5, 1.0, 1.5, 1.0, 1.5];
    let mut solver = DenseQpSolver::<f64, 6, 0>::new(QpSettings::for_size(6, 0));
    let s = *solver.solve(&qp, Start::Cold);
    assert_eq!(s.status, QpStatus::Solved);
    for (i, z) in s.z.iter().enumerate() {
        assert!(z.abs() <= 1e-12, "z[{i}] = {z:e}");
    }
}
