//! The embedded dense QP solver against the Clarabel witness and against known minimisers.

use mpc_runtime::qp::{DenseQpSolver, QpFactor, QpProblem, QpSettings, QpStatus, Side, Start};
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
