//! The stage-wise condensing and factor against their definitions: the Hessian and gradient
//! of the stages' cost substituted by brute force, `J0 J0' H = I`, and the dense solver's
//! answers with the Riccati factor against its own factorisation.

use super::LqStages;
use crate::qp::{DenseQpSolver, QpFactor, QpProblem, QpStatus, Start};

const NX: usize = 3;
const NU: usize = 2;
const NS: usize = 6;
const MOVES: usize = NU * NS;
/// The moves and two slacks.
const N: usize = MOVES + 2;

/// A linear congruential generator: reproducible numbers in [-1, 1).
struct Numbers(u64);

impl Numbers {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// Random stages: a near-unit `A`, a random `B`, a semidefinite stage curvature `J'J` over
/// `[x_k+1; u_k]` (so `S_k` is what that makes it) plus `rho I` on the inputs.
fn random_stages(seed: u64, rho: f64) -> LqStages<f64, NX, NU, NS> {
    let mut r = Numbers(seed);
    let mut st = LqStages::default();
    for k in 0..NS {
        for i in 0..NX {
            for j in 0..NX {
                st.a[k][i][j] = f64::from(u8::from(i == j)) + 0.3 * r.next();
            }
            for j in 0..NU {
                st.b[k][i][j] = r.next();
            }
            st.qv[k][i] = r.next();
        }
        let jac: [[f64; NX + NU]; 4] = core::array::from_fn(|_| core::array::from_fn(|_| r.next()));
        let curvature = |a: usize, b: usize| (0..4).map(|o| jac[o][a] * jac[o][b]).sum::<f64>();
        for i in 0..NX {
            for j in 0..NX {
                st.q[k][i][j] = curvature(i, j);
            }
            for j in 0..NU {
                st.s[k][i][j] = curvature(i, NX + j);
            }
        }
        for i in 0..NU {
            for j in 0..NU {
                st.r[k][i][j] = curvature(NX + i, NX + j) + if i == j { rho } else { 0.0 };
            }
            st.rv[k][i] = r.next();
        }
    }
    st
}

/// `sens[k][x][c]`: `d x_k+1[x] / d` move variable `c`, by simulation.
fn sensitivities(st: &LqStages<f64, NX, NU, NS>) -> [[[f64; MOVES]; NX]; NS] {
    let mut sens = [[[0.0; MOVES]; NX]; NS];
    for k in 0..NS {
        for x in 0..NX {
            for c in 0..MOVES {
                let mut v = if c / NU == k { st.b[k][x][c % NU] } else { 0.0 };
                if k > 0 {
                    v += (0..NX)
                        .map(|y| st.a[k][x][y] * sens[k - 1][y][c])
                        .sum::<f64>();
                }
                sens[k][x][c] = v;
            }
        }
    }
    sens
}

/// The cost's Hessian and gradient in the moves summed term by term over the simulated
/// sensitivities.
fn brute_force(st: &LqStages<f64, NX, NU, NS>) -> ([[f64; MOVES]; MOVES], [f64; MOVES]) {
    let sens = sensitivities(st);
    // d [x_k+1; u_k] / d move c.
    let column = |k: usize, i: usize, c: usize| {
        if i < NX {
            sens[k][i][c]
        } else {
            f64::from(u8::from(c == k * NU + i - NX))
        }
    };
    let weight = |k: usize, i: usize, j: usize| match (i < NX, j < NX) {
        (true, true) => st.q[k][i][j],
        (true, false) => st.s[k][i][j - NX],
        (false, true) => st.s[k][j][i - NX],
        (false, false) => st.r[k][i - NX][j - NX],
    };
    let mut h = [[0.0; MOVES]; MOVES];
    let mut g = [0.0; MOVES];
    for k in 0..NS {
        for c in 0..MOVES {
            for i in 0..NX + NU {
                let linear = if i < NX {
                    st.qv[k][i]
                } else {
                    st.rv[k][i - NX]
                };
                g[c] += linear * column(k, i, c);
                for d in 0..MOVES {
                    for j in 0..NX + NU {
                        h[c][d] += column(k, i, c) * weight(k, i, j) * column(k, j, d);
                    }
                }
            }
        }
    }
    (h, g)
}

fn qp_of(st: &LqStages<f64, NX, NU, NS>, slack_weights: [f64; 2]) -> QpProblem<f64, N, 0> {
    let mut qp = QpProblem::unconstrained();
    st.condense(&mut qp.h, &mut qp.g);
    for (i, w) in slack_weights.iter().enumerate() {
        qp.h[MOVES + i][MOVES + i] = *w;
        qp.g[MOVES + i] = -1.0;
    }
    qp
}

#[test]
fn the_condensing_is_the_cost_substituted() {
    for seed in 1..20 {
        let st = random_stages(seed, 0.1);
        let (h, g) = brute_force(&st);
        let qp = qp_of(&st, [1.0, 2.0]);
        let scale = h.iter().flatten().fold(1.0f64, |m, x| m.max(x.abs()));
        for c in 0..MOVES {
            assert!(
                (qp.g[c] - g[c]).abs() <= 1e-12 * scale,
                "g[{c}], seed {seed}"
            );
            for d in 0..MOVES {
                let e = (qp.h[c][d] - h[c][d]).abs();
                assert!(e <= 1e-12 * scale, "h[{c}][{d}] off by {e:e}, seed {seed}");
            }
        }
    }
}

#[test]
fn a_rows_coefficients_are_its_quantitys_sensitivities() {
    let st = random_stages(7, 0.1);
    let sens = sensitivities(&st);
    let mut r = Numbers(11);
    for k in 0..NS {
        let c: [f64; NX] = core::array::from_fn(|_| r.next());
        let d: [f64; NU] = core::array::from_fn(|_| r.next());
        let mut row = [7.0; N];
        st.row_into(k, &c, &d, &mut row);
        for m in 0..MOVES {
            let mut want: f64 = (0..NX).map(|x| c[x] * sens[k][x][m]).sum();
            if m / NU == k {
                want += d[m % NU];
            }
            assert!(
                (row[m] - want).abs() <= 1e-12,
                "stage {k}, move variable {m}"
            );
        }
        assert_eq!(
            row[MOVES..],
            [7.0; N - MOVES],
            "the slacks' entries are left"
        );
    }
}

#[test]
fn the_riccati_factor_inverts_the_hessian() {
    for seed in 1..20 {
        let mut st = random_stages(seed, 0.05);
        let qp = qp_of(&st, [1.0, 4.0]);
        let mut factor = QpFactor::zeros();
        st.factor(&qp.h, &mut factor)
            .expect("a convex horizon factorises");
        // J0 J0' H = I, J0 = L^-T: (L^-1)' L^-1 H.
        let l_inv = factor.rows_of_l_inv();
        let scale = qp.h.iter().flatten().fold(1.0f64, |m, x| m.max(x.abs()));
        for i in 0..N {
            for j in 0..N {
                let v: f64 = (0..N)
                    .map(|k| {
                        let jj: f64 = (0..N).map(|r| l_inv[r][i] * l_inv[r][k]).sum();
                        jj * qp.h[k][j]
                    })
                    .sum();
                let e = (v - f64::from(u8::from(i == j))).abs();
                assert!(e <= 1e-10 * scale, "({i}, {j}) off by {e:e}, seed {seed}");
            }
        }
    }
}

#[test]
fn the_dense_solver_answers_alike_from_either_factor() {
    let mut numbers = Numbers(99);
    let mut active = 0;
    for seed in 1..60 {
        let mut st = random_stages(seed, 0.05);
        let mut qp = qp_of(&st, [1.0, 4.0]);
        for c in 0..MOVES {
            qp.lb[c] = -0.3 - 0.2 * numbers.next().abs();
            qp.ub[c] = 0.3 + 0.2 * numbers.next().abs();
        }
        let mut factor = QpFactor::zeros();
        st.factor(&qp.h, &mut factor)
            .expect("a convex horizon factorises");
        let mut riccati = DenseQpSolver::<f64, N, 0>::default();
        let mut dense = DenseQpSolver::<f64, N, 0>::default();
        let a = *riccati.solve_factored(&qp, &factor, Start::Cold);
        let b = *dense.solve(&qp, Start::Cold);
        assert_eq!(a.status, QpStatus::Solved, "seed {seed}");
        assert_eq!(b.status, QpStatus::Solved, "seed {seed}");
        assert_eq!(a.active, b.active, "seed {seed}");
        let largest = b.z.iter().fold(1.0f64, |m, x| m.max(x.abs()));
        for (x, y) in a.z.iter().zip(&b.z) {
            assert!(
                (x - y).abs() <= 1e-10 * largest,
                "seed {seed}: {x} against {y}"
            );
        }
        active += usize::from(b.y_bounds.iter().any(|y| *y != 0.0));
    }
    assert!(active >= 30, "only {active} of 59 with an active bound");
}

#[test]
fn an_input_curvature_that_is_not_positive_is_refused() {
    let mut st = random_stages(3, 0.0);
    // A stage whose input has no curvature at all (and no effect on later stages' cost).
    st.b[NS - 1] = [[0.0; NU]; NX];
    st.s[NS - 1] = [[0.0; NU]; NX];
    st.r[NS - 1] = [[0.0; NU]; NU];
    let qp = qp_of(&st, [1.0, 1.0]);
    let mut factor = QpFactor::zeros();
    assert_eq!(st.factor(&qp.h, &mut factor), Err(QpStatus::NotConvex));
    let mut bad = qp;
    bad.h[0][0] = f64::NAN;
    assert_eq!(st.factor(&bad.h, &mut factor), Err(QpStatus::NonFinite));
}

#[test]
fn slacks_coupled_to_the_moves_take_the_dense_factorisation() {
    let mut st = random_stages(5, 0.1);
    let mut qp = qp_of(&st, [3.0, 3.0]);
    qp.h[MOVES][0] = 0.1;
    qp.h[0][MOVES] = 0.1;
    let mut factor = QpFactor::zeros();
    st.factor(&qp.h, &mut factor).expect("convex");
    assert_eq!(factor, QpFactor::new(&qp.h).expect("convex"));
}
