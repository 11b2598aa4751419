//! The nonlinear instances (`sqp` with penalties and a soft nonlinear constraint, `rti`)
//! against the witness's own SQP: optimality of the generated answer in the witness's KKT
//! residual, the witness warm-started there staying put, cold-started objectives agreeing;
//! and for `rti`, each call's QP and answer against the witness's at the same point.

use std::cell::RefCell;

use mpc_generated::bicycle::*;
use mpc_generated::cstr::*;
use mpc_generated::obstacle_unicycle::*;
use mpc_generated::soft_circle::*;
use mpc_runtime::mpc::{Controller, Model, Status};
use mpc_runtime::reference::mpc::{kkt_residual, objective, sqp};
use proptest::prelude::*;
use proptest::test_runner::TestRunner;

use crate::config;
use crate::controllers::{Case, agree, in_box, relative_gap, solve_outcome};

// --- Hand-written models -------------------------------------------------------------

/// The smoothed clearance penalty, written out: `s / (pos(|p - c|_e - r)^2 + zeta)`.
fn obstacle_penalty(x: f64, y: f64, o: &[f64; 3]) -> f64 {
    let (s, zeta, eps) = (0.5, 0.01, 0.01);
    let d = ((x - o[0]).powi(2) + (y - o[1]).powi(2) + eps * eps).sqrt();
    let t = d - o[2];
    let pos = (t + (t * t + eps * eps).sqrt()) / 2.0;
    s / (pos * pos + zeta)
}

fn bicycle_rhs(x: &[f64; 4], u: &[f64; 2]) -> [f64; 4] {
    [
        x[3] * x[2].cos(),
        x[3] * x[2].sin(),
        x[3] * u[1].tan() / 0.5,
        u[0],
    ]
}

fn bicycle(x: &[f64; 4], u: &[f64; 2]) -> [f64; 4] {
    mpc_tests::rk4(|x| bicycle_rhs(x, u), x, 0.1, 2)
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * b.abs().max(1.0)
}

proptest! {
    #![proptest_config(config::cases(300))]

    /// The parsed penalty, output and dynamics equal their hand-written forms.
    #[test]
    fn parsed_models_match_the_hand_written_ones(
        x in prop::array::uniform4(-2.0..2.0f64),
        u in prop::array::uniform2(-0.5..0.5f64),
        o in prop::array::uniform3(-2.0..2.0f64),
    ) {
        let o = [o[0], o[1], o[2].abs() * 0.5];
        let (v, ..) = ObstacleUnicycle::penalty0(&[x[0], x[1], x[2]], &[0.0; 2], &[], &o);
        prop_assert!(close(v, obstacle_penalty(x[0], x[1], &o)), "{v} vs {}", obstacle_penalty(x[0], x[1], &o));
        let p = [o[0], o[1], 0.3];
        let d2 = SoftCircle::outputs(&[x[0], x[1]], &u, &p)[0];
        prop_assert!(close(d2, (x[0] - o[0]).powi(2) + (x[1] - o[1]).powi(2)));
        let next = SoftCircle::step(&[x[0], x[1]], &u, &p);
        prop_assert!(close(next[0], x[0] + 0.1 * u[0]) && close(next[1], x[1] + 0.1 * u[1]));
        let next = Bicycle::step(&x, &u, &[]);
        let want = bicycle(&x, &u);
        for i in 0..4 {
            prop_assert!(close(next[i], want[i]), "{i}: {} vs {}", next[i], want[i]);
        }
    }
}

/// The penalty's gradient is finite everywhere: on the obstacle's centre, inside its circle
/// (pointing outward there), on its edge and far away.
#[test]
fn penalty_gradients_are_finite_everywhere() {
    let o = [1.0, 2.0, 0.4];
    let at = |x: f64, y: f64| ObstacleUnicycle::penalty0(&[x, y, 0.3], &[0.0; 2], &[], &o);
    let (v, g, h) = at(1.0, 2.0);
    assert!(v.is_finite() && g.iter().chain(&h).all(|x| x.is_finite()));
    assert_eq!(g, [0.0, 0.0], "the centre is a maximum of the penalty");
    for (dx, dy) in [
        (1e-9, 0.0),
        (0.1, 0.05),
        (-0.2, 0.3),
        (0.4, 0.0),
        (0.0, -0.41),
        (3.0, 4.0),
    ] {
        let (v, g, h) = at(1.0 + dx, 2.0 + dy);
        assert!(
            v.is_finite() && g.iter().chain(&h).all(|x| x.is_finite()),
            "at ({dx}, {dy})"
        );
        // Descending the penalty moves away from the centre.
        assert!(
            g[0] * dx + g[1] * dy < 0.0,
            "at ({dx}, {dy}): gradient {g:?}"
        );
    }
}

/// What the comparison of a generated SQP with the witness's found.
#[derive(Default, Debug)]
pub(crate) struct SqpTally {
    pub(crate) cases: usize,
    pub(crate) active: usize,
    pub(crate) converged: usize,
    pub(crate) iterations: usize,
    pub(crate) max_iterations: usize,
    pub(crate) worst_kkt: f64,
    pub(crate) worst_warm: f64,
    pub(crate) other_minimum: usize,
    pub(crate) flat: usize,
    /// Solves that did not converge: at the iteration cap, or stalled.
    pub(crate) capped: usize,
    /// Of those, the stalled ones.
    pub(crate) stalled: usize,
    pub(crate) worst_capped_kkt: f64,
}

impl SqpTally {
    /// What `active` says matters (`what`) does in at least a quarter of the cases and not
    /// in at least a twentieth.
    pub(crate) fn assert_active_share(&self, what: &str) {
        assert!(
            self.active * 4 >= self.cases,
            "{what} in {} of {} cases",
            self.active,
            self.cases
        );
        assert!(
            self.active * 20 <= self.cases * 19,
            "{what} in all but {} of {} cases",
            self.cases - self.active,
            self.cases
        );
    }

    /// At most a twentieth of the solves did not converge.
    pub(crate) fn assert_mostly_converged(&self) {
        assert!(
            self.capped * 20 <= self.cases,
            "{} of {} solves did not converge (worst witness KKT {:e})",
            self.capped,
            self.cases,
            self.worst_capped_kkt
        );
    }
}

/// `cases` random steps: the generated `sqp` answer, checked by the witness. `active`
/// says whether the penalty or the soft constraint matters at the answer.
pub(crate) fn sqp_agree<M: Model + Controller<f64>>(
    cases: u32,
    strategy: impl Strategy<Value = Case>,
    controller: &mut M,
    active: &dyn Fn(&Case, &[f64]) -> bool,
) -> SqpTally {
    let tally = RefCell::new(SqpTally::default());
    let controller = RefCell::new(controller);
    let mut runner = TestRunner::new(config::cases(cases));
    let d = M::DESCRIPTION;
    let (nu, nc) = (d.inputs.len(), d.control);
    let result = runner.run(&strategy, |case| {
        let data = case.data();
        let (z, outcome) = solve_outcome(*controller.borrow_mut(), &case)
            .map_err(|e| TestCaseError::fail(format!("{e}")))?;
        let moves: Vec<Vec<f64>> = (0..nc).map(|j| z[j * nu..(j + 1) * nu].to_vec()).collect();
        if outcome.status != Status::Converged {
            // Stopped at the iteration cap or stalled at rounding: counted, and checked only
            // for being a usable answer (its objective is the witness's).
            let mine = objective::<M>(&data, &moves);
            prop_assert!((mine - outcome.objective).abs() <= 1e-10 * mine.abs().max(1.0));
            let mut t = tally.borrow_mut();
            t.cases += 1;
            t.capped += 1;
            t.stalled += usize::from(outcome.status == Status::Stalled);
            t.worst_capped_kkt = t.worst_capped_kkt.max(kkt_residual::<M>(&data, &moves));
            return Ok(());
        }
        // Optimal in the witness's own terms.
        let kkt = kkt_residual::<M>(&data, &moves);
        prop_assert!(
            kkt <= 1e-8,
            "witness KKT residual {kkt:e} (generated says {:e}, {:?})",
            outcome.kkt_residual,
            outcome.status
        );
        // The objective is the witness's.
        let mine = objective::<M>(&data, &moves);
        prop_assert!((mine - outcome.objective).abs() <= 1e-10 * mine.abs().max(1.0));
        // The witness started at the answer stays there.
        let warm = sqp::<M>(&data, &moves, 30, 1e-11);
        let flat: Vec<f64> = warm.moves.iter().flatten().copied().collect();
        let moved = relative_gap(&flat, &z[..nu * nc]);
        // Started where the generated one started, it finds the same objective (or another
        // local minimum, counted).
        let cold = sqp::<M>(&data, &data.start_moves, 100, 1e-11);
        let mut t = tally.borrow_mut();
        t.cases += 1;
        t.active += usize::from(active(&case, &z));
        t.converged += usize::from(outcome.status == Status::Converged);
        t.iterations += outcome.iterations;
        t.max_iterations = t.max_iterations.max(outcome.iterations);
        t.worst_kkt = t.worst_kkt.max(kkt);
        if moved > 1e-6 {
            // A flat valley: the witness moves along it without changing the objective.
            prop_assert!(
                (warm.objective - mine).abs() <= 1e-8 * mine.abs().max(1.0),
                "warm start moved by {moved:e} and changed the objective"
            );
            t.flat += 1;
        } else {
            t.worst_warm = t.worst_warm.max(moved);
        }
        if (cold.objective - mine).abs() > 1e-8 * mine.abs().max(1.0) {
            t.other_minimum += 1;
        }
        Ok(())
    });
    if let Err(e) = result {
        panic!("{}: {e}", d.name);
    }
    let t = tally.into_inner();
    eprintln!(
        "{}: {} cases, active in {}, converged {} (not {}: {} stalled, the others at the cap; worst witness KKT there {:.1e}), SQP iterations mean {:.3} max {}, worst witness KKT {:.1e}, warm-start drift {:.1e}, flat valleys {}, other local minima {}",
        d.name,
        t.cases,
        t.active,
        t.converged,
        t.capped,
        t.stalled,
        t.worst_capped_kkt,
        t.iterations as f64 / t.converged.max(1) as f64,
        t.max_iterations,
        t.worst_kkt,
        t.worst_warm,
        t.flat,
        t.other_minimum
    );
    t
}

/// A unicycle near the origin, a path along the x axis, one to four obstacles near it.
fn obstacle_cases() -> impl Strategy<Value = Case> {
    (
        in_box(vec![-0.2, -0.2, -0.3], vec![0.2, 0.2, 0.3]),
        0.3..0.9f64,
        prop::collection::vec(in_box(vec![0.2, -1.0, 0.05], vec![1.2, 1.0, 0.25]), 1..=4),
        prop::collection::vec(in_box(vec![0.0, -1.5], vec![1.0, 1.5]), 3),
    )
        .prop_map(|(state, speed, obstacles, start_moves)| Case {
            start_states: Vec::new(),
            state,
            track: (1..=15)
                .map(|k| vec![speed * 0.1 * k as f64, 0.0])
                .collect(),
            input_reference: vec![0.0, 0.0],
            previous_input: start_moves[0].clone(),
            params: vec![],
            start_moves,
            arrays: vec![obstacles],
        })
}

/// Both Hessians: the Gauss-Newton one (condensing unrolled) and the exact one (looped).
#[test]
fn obstacle_unicycle_is_optimal_for_the_witness() {
    let gauss_newton = obstacle_unicycle_agrees(&mut *Box::new(ObstacleUnicycle::new()));
    let exact = obstacle_unicycle_agrees(&mut *Box::new(ObstacleUnicycleExact::new()));
    let mean = |t: &SqpTally| t.iterations as f64 / t.converged.max(1) as f64;
    eprintln!(
        "obstacle unicycle: {:.2} SQP iterations per converged solve with the exact Hessian, {:.2} with Gauss-Newton",
        mean(&exact),
        mean(&gauss_newton)
    );
    assert!(
        mean(&exact) < mean(&gauss_newton),
        "the exact Hessian takes no fewer iterations"
    );
}

/// Multiple shooting (full steps, the states kept between iterations, the cases' start
/// moves simulated for the first): optimal for the witness where it converges, and it
/// converges in all but a twentieth of the cases.
#[test]
fn obstacle_unicycle_multiple_shooting_is_optimal_for_the_witness() {
    let t = obstacle_unicycle_agrees(&mut *Box::new(ObstacleUnicycleMultiple::new()));
    t.assert_mostly_converged();
}

fn obstacle_unicycle_agrees<M: Model + Controller<f64>>(c: &mut M) -> SqpTally {
    // Active: the penalty is at least 1% of the objective at the answer.
    let active = |case: &Case, z: &[f64]| {
        let moves: Vec<Vec<f64>> = (0..3).map(|j| z[2 * j..2 * j + 2].to_vec()).collect();
        let total = objective::<ObstacleUnicycle>(&case.data(), &moves);
        let mut x = [case.state[0], case.state[1], case.state[2]];
        let mut penalty = 0.0;
        for k in 0..15 {
            let m = &moves[k.min(2)];
            x = ObstacleUnicycle::step(&x, &[m[0], m[1]], &[]);
            for o in &case.arrays[0] {
                penalty += ObstacleUnicycle::penalty0(&x, &[0.0; 2], &[], &[o[0], o[1], o[2]]).0;
            }
        }
        penalty >= 0.01 * total
    };
    let t = sqp_agree(200, obstacle_cases(), c, &active);
    assert!(
        t.active * 4 >= t.cases,
        "the penalty matters in too few cases"
    );
    assert!(
        t.other_minimum * 10 <= t.cases,
        "too many cases end in another local minimum"
    );
    t
}

/// A point near the origin tracking a path along x, the disc near the path.
pub(crate) fn soft_circle_cases() -> impl Strategy<Value = Case> {
    (
        in_box(vec![-0.2, -0.2], vec![0.2, 0.2]),
        (0.4..1.2f64, -0.3..0.3f64, 0.1..0.4f64),
        prop::collection::vec(in_box(vec![-1.0, -1.0], vec![1.0, 1.0]), 3),
    )
        .prop_map(|(state, (cx, cy, r), start_moves)| Case {
            start_states: Vec::new(),
            state,
            track: (1..=12).map(|k| vec![0.15 * k as f64, 0.0]).collect(),
            input_reference: vec![0.0, 0.0],
            previous_input: vec![0.0, 0.0],
            params: vec![cx, cy, r * r],
            start_moves,
            arrays: vec![],
        })
}

/// Whether the disc matters at `z`: a slack in use, or the constraint at its limit.
pub(crate) fn soft_circle_active(case: &Case, z: &[f64]) -> bool {
    let slacks = &z[6..];
    let moves: Vec<[f64; 2]> = (0..3).map(|j| [z[2 * j], z[2 * j + 1]]).collect();
    let mut x = [case.state[0], case.state[1]];
    let mut at_limit = false;
    for k in 0..12 {
        x = SoftCircle::step(&x, &moves[k.min(2)], &case.params[..].try_into().unwrap());
        let d2 = (x[0] - case.params[0]).powi(2) + (x[1] - case.params[1]).powi(2);
        at_limit |= (d2 - case.params[2]).abs() <= 1e-7;
    }
    at_limit || slacks.iter().any(|s| *s > 1e-9)
}

#[test]
fn soft_circle_is_optimal_for_the_witness() {
    let mut c = Box::new(SoftCircle::new());
    let t = sqp_agree(200, soft_circle_cases(), &mut *c, &soft_circle_active);
    assert!(
        t.active * 4 >= t.cases,
        "the soft constraint matters in too few cases"
    );
    assert!(
        t.other_minimum * 10 <= t.cases,
        "too many cases end in another local minimum"
    );
}

/// A bicycle near the origin heading along x, a reference along a gentle curve.
fn bicycle_cases() -> impl Strategy<Value = Case> {
    (
        in_box(vec![-0.2, -0.2, -0.2, 0.0], vec![0.2, 0.2, 0.2, 1.0]),
        (0.2..1.2f64, -0.3..0.3f64),
        prop::collection::vec(in_box(vec![-2.0, -0.5], vec![2.0, 0.5]), 3),
    )
        .prop_map(|(state, (speed, curve), start_moves)| Case {
            start_states: Vec::new(),
            state,
            track: (1..=15)
                .map(|k| {
                    let s = speed * 0.1 * k as f64;
                    let psi = curve * s;
                    vec![s, 0.5 * curve * s * s, psi, speed]
                })
                .collect(),
            input_reference: vec![0.0, 0.0],
            previous_input: start_moves[0].clone(),
            params: vec![],
            start_moves,
            arrays: vec![],
        })
}

/// `rti`: each call's answer is the witness's QP solution at the same linearisation point.
#[test]
fn bicycle_rti_agrees_with_the_witness() {
    let t = agree(200, bicycle_cases(), &mut *Box::new(Bicycle::new()));
    assert!(t.input_active * 4 >= t.cases && t.rate_active > 0);
}

proptest! {
    #![proptest_config(config::cases(100))]

    /// `rti`: each call's QP is the witness's at the same linearisation point, to 1e-9: the
    /// witness's uncondensed QP, its states eliminated by its own dynamics rows, has the
    /// same Hessian, gradient and rows in the moves.
    #[test]
    fn bicycle_rti_qp_equals_the_witness_qp(case in bicycle_cases()) {
        let mut c = Bicycle::new();
        solve_outcome(&mut c, &case).unwrap();
        let view = mpc_runtime::reference::mpc::condensed::<Bicycle>(&case.data(), &case.data().start_moves);
        let qp = c.qp();
        let flat = |m: &Vec<Vec<f64>>| m.iter().flatten().copied().collect::<Vec<f64>>();
        prop_assert!(relative_gap(qp.h.as_flattened(), &flat(&view.h)) <= 1e-9, "H\n{:?}\n{:?}", qp.h, view.h);
        prop_assert!(relative_gap(&qp.g, &view.g) <= 1e-9, "g {:?} vs {:?}", qp.g, view.g);
        let rows: Vec<f64> = qp.a.as_flattened().to_vec();
        prop_assert!(relative_gap(&rows, &flat(&view.a)) <= 1e-9);
    }
}

proptest! {
    #![proptest_config(config::cases(100))]

    /// The emitted objective is the witness's, and its emitted gradient matches central
    /// differences of it (the peer solvers of the benchmarks use both).
    #[test]
    fn emitted_objective_and_gradient(case in obstacle_cases()) {
        let data = case.data();
        let moves: [[f64; 2]; 3] = std::array::from_fn(|j| [case.start_moves[j][0].clamp(0.0, 1.0), case.start_moves[j][1]]);
        let state = ObstacleUnicycleState::from_array([case.state[0], case.state[1], case.state[2]]);
        let reference = ObstacleUnicycleReference {
            track: std::array::from_fn(|k| [case.track[k][0], case.track[k][1]]),
            input: Default::default(),
            previous_input: ObstacleUnicycleInput::from_array([case.previous_input[0], case.previous_input[1]]),
        };
        let mut params = ObstacleUnicycleParams::default();
        for o in &case.arrays[0] {
            params.obstacles.push(ObstacleUnicycleObstaclesEntry::from_array([o[0], o[1], o[2]])).unwrap();
        }
        let value = ObstacleUnicycle::objective(&state, &moves, &reference, &params);
        let witness = objective::<ObstacleUnicycle>(&data, &moves.iter().map(|m| m.to_vec()).collect::<Vec<_>>());
        prop_assert!((value - witness).abs() <= 1e-12 * witness.abs().max(1.0));
        let mut c = ObstacleUnicycle::new();
        let grad = c.objective_gradient(&state, &moves, &reference, &params).unwrap();
        for i in 0..6 {
            let h = 1e-6;
            let (mut up, mut down) = (moves, moves);
            up[i / 2][i % 2] += h;
            down[i / 2][i % 2] -= h;
            let fd = (ObstacleUnicycle::objective(&state, &up, &reference, &params)
                - ObstacleUnicycle::objective(&state, &down, &reference, &params)) / (2.0 * h);
            prop_assert!((grad[i] - fd).abs() <= 1e-5 * fd.abs().max(1.0), "d/du{i}: {} vs {fd}", grad[i]);
        }
    }
}

/// The semidefinite part of a symmetric matrix against nalgebra's eigendecomposition: the
/// closed form for 2 x 2 (semidefinite, indefinite, negative, diagonal) and the Jacobi
/// sweeps for 3 x 3.
#[test]
fn semidefinite_parts_match_an_eigendecomposition() {
    use mpc_runtime::__private_0_1_0::psd::floor_eigenvalues;
    use nalgebra::DMatrix;
    fn expected(a: &DMatrix<f64>, floor: f64) -> DMatrix<f64> {
        let eig = a.clone().symmetric_eigen();
        &eig.eigenvectors
            * DMatrix::from_diagonal(&eig.eigenvalues.map(|l| l.max(floor)))
            * eig.eigenvectors.transpose()
    }
    // `clip_psd` is the floor 0; the exact-Hessian SQP floors at a positive value.
    fn check<const N: usize, const L: usize>(values: &[f64], floor: f64) -> f64 {
        let a = DMatrix::from_fn(N, N, |i, j| {
            let (i, j) = (i.max(j), i.min(j));
            values[i * (i + 1) / 2 + j]
        });
        let packed: [f64; L] = std::array::from_fn(|k| values[k]);
        let got = floor_eigenvalues::<f64, N, L>(&packed, floor);
        let want = expected(&a, floor);
        let scale = 1.0 + a.abs().max();
        let mut k = 0;
        let mut worst = 0.0f64;
        for i in 0..N {
            for j in 0..=i {
                worst = worst.max((got[k] - want[(i, j)]).abs() / scale);
                k += 1;
            }
        }
        worst
    }
    let mut runner = TestRunner::new(config::cases(2000));
    let value = prop_oneof![4 => -5.0..5.0f64, 1 => Just(0.0), 1 => -1e-6..1e-6f64];
    runner
        .run(
            &(
                prop::collection::vec(value, 6),
                prop_oneof![Just(0.0), 0.0..2.0f64],
            ),
            |(v, floor)| {
                let (two, three) = (check::<2, 3>(&v, floor), check::<3, 6>(&v, floor));
                prop_assert!(two <= 1e-12, "2 x 2 {v:?}, floor {floor}: {two:e}");
                prop_assert!(three <= 1e-12, "3 x 3 {v:?}, floor {floor}: {three:e}");
                Ok(())
            },
        )
        .unwrap();
    // clip_psd is the floor at zero.
    let packed = [1.0, 2.0, -1.0];
    assert_eq!(
        mpc_runtime::__private_0_1_0::psd::clip_psd::<f64, 2, 3>(&packed),
        floor_eigenvalues::<f64, 2, 3>(&packed, 0.0)
    );
}

/// `psd::indefinite_block` (which sends the exact-Hessian SQP to its Gauss-Newton terms)
/// against nalgebra's eigenvalues: indefinite exactly when the block's smallest eigenvalue is
/// below `RELATIVE_FLOOR` times its largest entry (cases within 1e-9 of that line are
/// skipped), only the leading block counting.
#[test]
fn indefinite_blocks_are_the_ones_with_an_eigenvalue_below_the_floor() {
    use mpc_runtime::__private_0_1_0::psd::{RELATIVE_FLOOR, indefinite_block};
    use nalgebra::DMatrix;
    let mut runner = TestRunner::new(config::cases(2000));
    let counts = std::cell::Cell::new([0usize; 2]);
    runner
        .run(
            &(prop::collection::vec(-1.0..1.0f64, 16), 0.0..3.0f64),
            |(v, shift)| {
                // A 3 x 3 block with eigenvalues spread around zero, inside a 4 x 4 matrix
                // whose last row and column must not count.
                let b = DMatrix::from_fn(3, 3, |i, j| v[i * 3 + j]);
                let a = &b * b.transpose() - DMatrix::identity(3, 3) * (shift * shift * 0.5);
                let mut h = [[0.0f64; 4]; 4];
                for i in 0..3 {
                    for j in 0..3 {
                        h[i][j] = a[(i, j)];
                    }
                }
                h[3][3] = -100.0 * v[15].abs();
                h[3][0] = 50.0;
                h[0][3] = 50.0;
                let floor = RELATIVE_FLOOR * a.abs().max();
                let smallest = a.clone().symmetric_eigen().eigenvalues.min();
                prop_assume!((smallest - floor).abs() > 1e-9);
                let got = indefinite_block::<f64, 4, 3>(&h);
                prop_assert_eq!(
                    got,
                    smallest < floor,
                    "smallest eigenvalue {}, floor {}",
                    smallest,
                    floor
                );
                let mut c = counts.get();
                c[usize::from(got)] += 1;
                counts.set(c);
                Ok(())
            },
        )
        .unwrap();
    let [definite, indefinite] = counts.get();
    assert!(
        indefinite > 100 && definite > 100,
        "{indefinite} indefinite, {definite} definite"
    );
    assert!(indefinite_block::<f64, 2, 2>(&[
        [f64::NAN, 0.0],
        [0.0, 1.0]
    ]));
}

/// The Hessian `check` compares: the QP's move block against central differences of the
/// emitted gradient, where the latter is positive definite (there the eigenvalue floor
/// leaves the exact Hessian alone): `(compared, worst relative difference)`.
fn hessian_gap<const N: usize>(
    h: &[[f64; N]; N],
    moves: [f64; N],
    gradient: &mut dyn FnMut(&[f64; N]) -> [f64; N],
) -> Option<f64> {
    use nalgebra::DMatrix;
    let step = 1e-5;
    let mut fd = DMatrix::zeros(N, N);
    for i in 0..N {
        let (mut up, mut down) = (moves, moves);
        up[i] += step;
        down[i] -= step;
        let (gu, gd) = (gradient(&up), gradient(&down));
        for j in 0..N {
            fd[(j, i)] = (gu[j] - gd[j]) / (2.0 * step);
        }
    }
    let fd = (&fd + fd.transpose()) * 0.5;
    let scale = fd.amax().max(1.0);
    if fd.clone().symmetric_eigen().eigenvalues.min() <= 1e-4 * scale {
        return None;
    }
    let mut worst = 0.0f64;
    for i in 0..N {
        for j in 0..N {
            worst = worst.max((h[i][j] - fd[(i, j)]).abs() / scale);
        }
    }
    Some(worst)
}

/// `sqp(hessian = exact)` takes the objective's own Hessian: at the answers of random
/// obstacle steps (looped condensing, RK4, six moves: the Jacobi floor) and of the
/// re-planner along scenario A (unrolled, two moves: the closed form), the QP's Hessian there
/// (`qp_at`) is central differences of the emitted gradient (itself checked against differences of the
/// objective in `emitted_objective_and_gradient`).
#[test]
fn exact_hessians_are_the_objectives() {
    use asr_models::controllers::AsrReplanner;
    use asr_models::scenario::Scenario;
    // The controllers and the tally, shared with the proptest closure.
    let shared = RefCell::new((
        Box::new(ObstacleUnicycleExact::new()),
        Box::new(ObstacleUnicycleExact::new()),
        0.0f64,
        0usize,
    ));
    let mut runner = TestRunner::new(config::cases(60));
    runner
        .run(&obstacle_cases(), |case| {
            let (c, g, worst, compared) = &mut *shared.borrow_mut();
            let state = ObstacleUnicycleExactState::from_array([
                case.state[0],
                case.state[1],
                case.state[2],
            ]);
            let reference = ObstacleUnicycleExactReference {
                track: std::array::from_fn(|k| [case.track[k][0], case.track[k][1]]),
                input: Default::default(),
                previous_input: ObstacleUnicycleExactInput::from_array([
                    case.previous_input[0],
                    case.previous_input[1],
                ]),
            };
            let mut params = ObstacleUnicycleExactParams::default();
            for o in &case.arrays[0] {
                params
                    .obstacles
                    .push(ObstacleUnicycleExactObstaclesEntry::from_array([
                        o[0], o[1], o[2],
                    ]))
                    .unwrap();
            }
            c.set_moves(&std::array::from_fn(|j| {
                ObstacleUnicycleExactInput::from_array([
                    case.start_moves[j][0].clamp(0.0, 1.0),
                    case.start_moves[j][1],
                ])
            }));
            let Ok(step) = c.solve(&state, &reference, &params) else {
                return Ok(());
            };
            // At a converged answer linearised where it stands (a bound projection of the
            // order of rounding moves it nowhere).
            if step.status != Status::Converged || step.bound_projection > 1e-12 {
                return Ok(());
            }
            let moves: [f64; 6] = std::array::from_fn(|i| step.moves[i / 2].to_array()[i % 2]);
            let at = std::array::from_fn(|j| [moves[2 * j], moves[2 * j + 1]]);
            let qp = c.qp_at(&state, &at, &reference, &params).unwrap();
            let h: [[f64; 6]; 6] = std::array::from_fn(|i| std::array::from_fn(|j| qp.h[i][j]));
            let mut gradient = |u: &[f64; 6]| {
                let m = std::array::from_fn(|j| [u[2 * j], u[2 * j + 1]]);
                g.objective_gradient(&state, &m, &reference, &params)
                    .unwrap()
            };
            if let Some(gap) = hessian_gap(&h, moves, &mut gradient) {
                *worst = worst.max(gap);
                *compared += 1;
            }
            Ok(())
        })
        .unwrap();
    let (_, _, mut worst, mut compared) = *shared.borrow();
    let obstacle_compared = compared;
    let mut c = Box::new(AsrReplanner::new());
    let mut g = Box::new(AsrReplanner::new());
    for p in mpc_tests::asr::record(&Scenario::a(), 300)
        .iter()
        .step_by(3)
    {
        let r = &p.replan;
        c.set_moves(&r.start_moves);
        let step = c.solve(&r.state, &r.reference, &r.params).unwrap();
        if step.bound_projection > 1e-12 {
            continue;
        }
        let moves = [step.moves[0].r, step.moves[1].r];
        let h = c
            .qp_at(&r.state, &[[moves[0]], [moves[1]]], &r.reference, &r.params)
            .unwrap()
            .h;
        let mut gradient = |u: &[f64; 2]| {
            g.objective_gradient(&r.state, &[[u[0]], [u[1]]], &r.reference, &r.params)
                .unwrap()
        };
        if let Some(gap) = hessian_gap(&h, moves, &mut gradient) {
            worst = worst.max(gap);
            compared += 1;
        }
    }
    eprintln!(
        "exact Hessians: {obstacle_compared} obstacle-unicycle and {} re-planner answers compared, worst difference {worst:.1e} of the largest entry",
        compared - obstacle_compared
    );
    assert!(
        obstacle_compared >= 20 && compared - obstacle_compared >= 50,
        "too few answers compared"
    );
    assert!(worst <= 1e-5, "the exact Hessian is off by {worst:e}");
}

/// do-mpc's CSTR in physical units, where every gradient of the cost is of order 1e-3: a
/// closed loop from do-mpc's initial state, the controller's own model as the plant. Every
/// step's objective is at most 1e-6 relative above the witness's SQP, ten iterations from the
/// generated answer (a local optimum must not move) and to `1e-12` from the generated start,
/// whether it says `Converged` or stopped at its 100 iterations (Gauss-Newton converges
/// linearly here, and `tol = 1e-12` is near rounding).
#[test]
fn cstr_converges_where_its_gradients_are_small() {
    // The controller's workspace is 1.4 MB (200 stages), made by value before it is boxed:
    // more than a test thread's 2 MB stack holds beside the solve and the witness.
    std::thread::Builder::new()
        .stack_size(64 << 20)
        .spawn(cstr_closed_loop)
        .expect("a thread")
        .join()
        .unwrap_or_else(|e| std::panic::resume_unwind(e));
}

fn cstr_closed_loop() {
    let mut c = Box::new(Cstr::new());
    let (mut x, mut previous) = ([0.8, 0.5, 134.14, 130.0], [0.0, 0.0]);
    let (mut worst, mut iterations) = (0.0f64, 0);
    let (mut converged, mut stalled, mut worst_capped) = (0, 0, 0.0f64);
    let mut witness_iterations = 0;
    const STEPS: usize = 16;
    for k in 0..STEPS {
        let case = Case {
            start_states: Vec::new(),
            state: x.to_vec(),
            track: vec![vec![0.6]; Cstr::HORIZON],
            input_reference: vec![0.0; 2],
            previous_input: previous.to_vec(),
            params: vec![],
            start_moves: c
                .start_moves()
                .iter()
                .map(|m| m.to_array().to_vec())
                .collect(),
            arrays: vec![],
        };
        let (z, outcome) = solve_outcome(&mut *c, &case).expect("the CSTR solves");
        match outcome.status {
            Status::Converged => converged += 1,
            Status::MaxIterations | Status::Stalled => {
                stalled += usize::from(outcome.status == Status::Stalled);
                worst_capped = worst_capped.max(outcome.kkt_residual)
            }
            other => panic!("step {k}: {other:?}"),
        }
        iterations += outcome.iterations;
        let data = case.data();
        let moves: Vec<Vec<f64>> = z[..2 * Cstr::MOVES].chunks(2).map(|m| m.to_vec()).collect();
        let from_answer = sqp::<Cstr>(&data, &moves, 10, 1e-15);
        let from_start = sqp::<Cstr>(&data, &data.start_moves, 40, 1e-12);
        let best = from_answer.objective.min(from_start.objective);
        witness_iterations += from_answer.iterations + from_start.iterations;
        let gap = (outcome.objective - best) / best;
        assert!(
            gap <= 1e-6,
            "step {k}: objective {:e} against the witness's {best:e} ({gap:e} relative)",
            outcome.objective
        );
        worst = worst.max(gap);
        let u = [z[0], z[1]];
        x = Cstr::step(&x, &u, &[]);
        previous = u;
    }
    eprintln!(
        "CSTR: {STEPS} steps, {converged} converged ({stalled} of the others stalled, the rest at the cap; KKT at most {worst_capped:.1e}), SQP iterations mean {:.1} (the witness's {witness_iterations} in all), worst objective gap to the witness {worst:.1e} relative, c_b = {:.4} at the end",
        iterations as f64 / STEPS as f64,
        x[1]
    );
    // A tolerance of 1e-12 is near this problem's rounding: where a solve stops short of it,
    // it stops there, not far away.
    assert!(
        worst_capped <= 1e-9,
        "a solve stopped short of the tolerance at the residual {worst_capped:e}"
    );
    assert!(converged > 0, "no step met the tolerance");
}
