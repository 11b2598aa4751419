//! The generic path for a whole MPC step: the problem of [`crate::mpc`], built from a
//! controller's run-time [`Description`] and its generic model functions, solved its own
//! way.
//!
//! Where the generated code condenses (eliminates the states through stacked sensitivities,
//! differentiated symbolically in the macro), this keeps the problem *uncondensed*: the
//! states `x_1..x_Np`, one input per stage `u_0..u_{Np-1}` and the slacks are all
//! variables; the dynamics, linearised with forward-mode dual numbers through the model's
//! `step`, are equality rows, and so is the move blocking (`u_k = u_{Nc-1}` for `k >= Nc`).
//! The first increment bound is a row on `u_0` against the previous input. The resulting
//! sparse QP goes to Clarabel through [`super::qp::solve`].

use std::vec;
use std::vec::Vec;

use super::qp::{DenseQpData, ReferenceQpSolution, ReferenceStatus, solve as solve_qp};
use crate::Dual;
use crate::mpc::{Description, Model, Quantity, SOFT_L2_PER_L1};

/// One step's data, runtime-sized.
#[derive(Clone, Debug, PartialEq)]
pub struct StepData {
    /// The measured state.
    pub state: Vec<f64>,
    /// Reference rows for stages `1..Np`, over [`Description::reference`]'s columns.
    pub track: Vec<Vec<f64>>,
    /// The input reference.
    pub input_reference: Vec<f64>,
    /// The input applied before this step.
    pub previous_input: Vec<f64>,
    /// Scalar run-time parameters.
    pub params: Vec<f64>,
    /// The previous solution's moves (the linearisation point, after the shift).
    pub previous_moves: Vec<Vec<f64>>,
}

/// The witness's answer.
#[derive(Clone, Debug, PartialEq)]
pub struct StepSolution {
    /// Clarabel's verdict.
    pub status: ReferenceStatus,
    /// The decision vector in the condensed order: the moves, then the slacks.
    pub z: Vec<f64>,
    /// The states `x_1..x_Np` of the QP solution (the linearised prediction).
    pub states: Vec<Vec<f64>>,
    /// The uncondensed QP that was solved.
    pub qp: DenseQpData,
    /// Clarabel's solution of it.
    pub solution: ReferenceQpSolution,
    /// Constraints active at the solution: input bounds, increment bounds, soft sides
    /// (a slack in use or its row at its limit).
    pub active: ActiveCounts,
}

/// How many constraints are active at a solution (within 1e-7).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ActiveCounts {
    /// Input bounds.
    pub input: usize,
    /// Increment bounds.
    pub rate: usize,
    /// Soft bounds at or beyond their limit.
    pub soft: usize,
}

/// Value and gradient (in `x`) of quantity `q` at `x`.
fn quantity<M: Model>(q: Quantity, x: &[f64], p: &[f64]) -> (f64, Vec<f64>) {
    let ns = x.len();
    match q {
        Quantity::State(i) => {
            let mut c = vec![0.0; ns];
            c[i] = 1.0;
            (x[i], c)
        }
        Quantity::Output(k) => {
            let no = M::DESCRIPTION.outputs.len();
            let pd: Vec<Dual<f64>> = p.iter().map(|v| Dual::constant(*v)).collect();
            let mut y = vec![0.0; no];
            M::outputs_into(x, p, &mut y);
            let value = y[k];
            let mut c = vec![0.0; ns];
            for (seed, ci) in c.iter_mut().enumerate() {
                let xd: Vec<Dual<f64>> = x
                    .iter()
                    .enumerate()
                    .map(|(j, v)| {
                        if j == seed {
                            Dual::variable(*v)
                        } else {
                            Dual::constant(*v)
                        }
                    })
                    .collect();
                let mut y = vec![Dual::constant(0.0); no];
                M::outputs_into(&xd, &pd, &mut y);
                *ci = y[k].eps;
            }
            (value, c)
        }
        Quantity::Input(_) | Quantity::InputRate(_) => {
            unreachable!("inputs are not functions of the state")
        }
    }
}

/// `F(x, u)` and its Jacobians `A = dF/dx`, `B = dF/du`, by dual numbers.
fn linearize<M: Model>(
    x: &[f64],
    u: &[f64],
    p: &[f64],
) -> (Vec<f64>, Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let (ns, nu) = (x.len(), u.len());
    let pd: Vec<Dual<f64>> = p.iter().map(|v| Dual::constant(*v)).collect();
    let mut next = vec![0.0; ns];
    M::step_into(x, u, p, &mut next);
    let mut a = vec![vec![0.0; ns]; ns];
    let mut b = vec![vec![0.0; nu]; ns];
    for seed in 0..ns + nu {
        let d = |j: usize, v: f64| {
            if j == seed {
                Dual::variable(v)
            } else {
                Dual::constant(v)
            }
        };
        let xd: Vec<Dual<f64>> = x.iter().enumerate().map(|(j, v)| d(j, *v)).collect();
        let ud: Vec<Dual<f64>> = u.iter().enumerate().map(|(j, v)| d(ns + j, *v)).collect();
        let mut nd = vec![Dual::constant(0.0); ns];
        M::step_into(&xd, &ud, &pd, &mut nd);
        for i in 0..ns {
            if seed < ns {
                a[i][seed] = nd[i].eps;
            } else {
                b[i][seed - ns] = nd[i].eps;
            }
        }
    }
    (next, a, b)
}

/// Builds and solves one step of controller `M`'s problem.
pub fn solve<M: Model>(data: &StepData) -> StepSolution {
    let d: Description = M::DESCRIPTION;
    let (ns, nu, np, nc) = (d.states.len(), d.inputs.len(), d.prediction, d.control);
    let p = &data.params;
    // The linearisation point: the previous moves shifted by one stage, then simulated.
    let shifted: Vec<&Vec<f64>> = (0..nc)
        .map(|j| &data.previous_moves[(j + 1).min(nc - 1)])
        .collect();
    let stage_input = |k: usize| shifted[k.min(nc - 1)];
    let mut xbar = vec![data.state.clone()];
    let mut jac = Vec::with_capacity(np);
    for k in 0..np {
        let (next, a, b) = linearize::<M>(&xbar[k], stage_input(k), p);
        jac.push((a, b));
        xbar.push(next);
    }
    // Variables.
    let nslack = d.slacks();
    let xi = |k: usize, i: usize| (k - 1) * ns + i; // k = 1..Np
    let ui = |k: usize, i: usize| ns * np + k * nu + i; // k = 0..Np-1
    let si = |s: usize| ns * np + nu * np + s;
    let n = ns * np + nu * np + nslack;
    let mut h = vec![vec![0.0; n]; n];
    let mut g = vec![0.0; n];
    let mut lb = vec![f64::NEG_INFINITY; n];
    let mut ub = vec![f64::INFINITY; n];
    let mut rows: Vec<(Vec<f64>, f64, f64)> = Vec::new();
    let mut row = |entries: &[(usize, f64)], lo: f64, hi: f64| {
        let mut r = vec![0.0; n];
        for (j, v) in entries {
            r[*j] += v;
        }
        rows.push((r, lo, hi));
    };
    // Tracking, linearised for outputs: y = c x + (ybar - c xbar).
    for k in 1..=np {
        let terms = d.track.iter().chain(if k == np { d.terminal } else { &[] });
        for (q, w) in terms {
            let (ybar, c) = quantity::<M>(*q, &xbar[k], p);
            let col = d
                .reference_column(*q)
                .expect("tracked quantities have a column");
            let cx: f64 = c.iter().zip(&xbar[k]).map(|(a, b)| a * b).sum();
            let e0 = ybar - cx - data.track[k - 1][col];
            for i in 0..ns {
                g[xi(k, i)] += 2.0 * w * e0 * c[i];
                for j in 0..ns {
                    h[xi(k, i)][xi(k, j)] += 2.0 * w * c[i] * c[j];
                }
            }
        }
    }
    // Inputs, per move, and increments.
    for j in 0..nc {
        for i in 0..nu {
            let (w, r) = (d.input_weight[i], d.input_rate_weight[i]);
            h[ui(j, i)][ui(j, i)] += 2.0 * w;
            g[ui(j, i)] -= 2.0 * w * data.input_reference[i];
            h[ui(j, i)][ui(j, i)] += 2.0 * r;
            if j == 0 {
                g[ui(0, i)] -= 2.0 * r * data.previous_input[i];
            } else {
                h[ui(j - 1, i)][ui(j - 1, i)] += 2.0 * r;
                h[ui(j, i)][ui(j - 1, i)] -= 2.0 * r;
                h[ui(j - 1, i)][ui(j, i)] -= 2.0 * r;
            }
        }
    }
    // Dynamics: x_{k+1} - A x_k - B u_k = F(xbar, ubar) - A xbar - B ubar (x_0 fixed).
    for k in 0..np {
        let (a, b) = &jac[k];
        let ubar = stage_input(k);
        for i in 0..ns {
            let mut entries = vec![(xi(k + 1, i), 1.0)];
            let mut rhs = xbar[k + 1][i];
            for l in 0..ns {
                if k == 0 {
                    // A x_0 - A xbar_0 vanishes: x_0 is the measured state.
                } else {
                    entries.push((xi(k, l), -a[i][l]));
                    rhs -= a[i][l] * xbar[k][l];
                }
            }
            for l in 0..nu {
                entries.push((ui(k, l), -b[i][l]));
                rhs -= b[i][l] * ubar[l];
            }
            row(&entries, rhs, rhs);
        }
    }
    // Move blocking.
    for k in nc..np {
        for i in 0..nu {
            row(&[(ui(k, i), 1.0), (ui(nc - 1, i), -1.0)], 0.0, 0.0);
        }
    }
    // Bounds, in declaration order; slacks in description order.
    let mut s = 0;
    for b in d.bounds {
        let lo = b.lower.value(p);
        let hi = b.upper.value(p);
        match b.quantity {
            Quantity::Input(i) => {
                for j in 0..nc {
                    if let Some(lo) = lo {
                        lb[ui(j, i)] = lb[ui(j, i)].max(lo);
                    }
                    if let Some(hi) = hi {
                        ub[ui(j, i)] = ub[ui(j, i)].min(hi);
                    }
                }
            }
            Quantity::InputRate(i) => {
                let lo = lo.unwrap_or(f64::NEG_INFINITY);
                let hi = hi.unwrap_or(f64::INFINITY);
                let u_prev = data.previous_input[i];
                row(&[(ui(0, i), 1.0)], u_prev + lo, u_prev + hi);
                for j in 1..nc {
                    row(&[(ui(j, i), 1.0), (ui(j - 1, i), -1.0)], lo, hi);
                }
            }
            Quantity::State(_) | Quantity::Output(_) => {
                let weight = b.soft.expect("state bounds are soft");
                for (upper, limit) in [(false, lo), (true, hi)] {
                    let Some(limit) = limit else { continue };
                    for k in 1..=np {
                        let (ybar, c) = quantity::<M>(b.quantity, &xbar[k], p);
                        let cx: f64 = c.iter().zip(&xbar[k]).map(|(a, b)| a * b).sum();
                        let y0 = ybar - cx;
                        let mut entries: Vec<(usize, f64)> =
                            (0..ns).map(|i| (xi(k, i), c[i])).collect();
                        entries.push((si(s), if upper { -1.0 } else { 1.0 }));
                        if upper {
                            row(&entries, f64::NEG_INFINITY, limit - y0);
                        } else {
                            row(&entries, limit - y0, f64::INFINITY);
                        }
                        g[si(s)] += weight;
                        h[si(s)][si(s)] += 2.0 * weight * SOFT_L2_PER_L1;
                        lb[si(s)] = 0.0;
                        s += 1;
                    }
                }
            }
        }
    }
    debug_assert_eq!(s, nslack);
    let qp = DenseQpData {
        h,
        g,
        lb,
        ub,
        a: rows.iter().map(|r| r.0.clone()).collect(),
        lba: rows.iter().map(|r| r.1).collect(),
        uba: rows.iter().map(|r| r.2).collect(),
    };
    let solution = solve_qp(&qp);
    let zq = &solution.z;
    let mut z: Vec<f64> = (0..nc)
        .flat_map(|j| (0..nu).map(move |i| (j, i)))
        .map(|(j, i)| zq[ui(j, i)])
        .collect();
    z.extend((0..nslack).map(|s| zq[si(s)]));
    let states = (1..=np)
        .map(|k| (0..ns).map(|i| zq[xi(k, i)]).collect())
        .collect();
    let active = active_counts(&d, &qp, zq, data);
    StepSolution {
        status: solution.status.clone(),
        z,
        states,
        qp,
        solution,
        active,
    }
}

fn active_counts(d: &Description, qp: &DenseQpData, z: &[f64], data: &StepData) -> ActiveCounts {
    let (ns, nu, np, nc) = (d.states.len(), d.inputs.len(), d.prediction, d.control);
    let tol = 1e-7;
    let near = |v: f64, b: f64| b.is_finite() && (v - b).abs() <= tol * b.abs().max(1.0);
    let mut counts = ActiveCounts::default();
    for j in 0..nc {
        for i in 0..nu {
            let k = ns * np + j * nu + i;
            if near(z[k], qp.lb[k]) || near(z[k], qp.ub[k]) {
                counts.input += 1;
            }
        }
    }
    let dot = |r: &[f64]| r.iter().zip(z).map(|(a, b)| a * b).sum::<f64>();
    // Rows after the dynamics and blocking rows: increments (one per move per rate bound)
    // and soft rows, in declaration order.
    let mut r = ns * np + nu * (np - nc);
    for b in d.bounds {
        match b.quantity {
            Quantity::Input(_) => {}
            Quantity::InputRate(_) => {
                for _ in 0..nc {
                    let v = dot(&qp.a[r]);
                    if near(v, qp.lba[r]) || near(v, qp.uba[r]) {
                        counts.rate += 1;
                    }
                    r += 1;
                }
            }
            Quantity::State(_) | Quantity::Output(_) => {
                let sides = usize::from(b.lower.value(&data.params).is_some())
                    + usize::from(b.upper.value(&data.params).is_some());
                for _ in 0..sides * np {
                    let v = dot(&qp.a[r]);
                    if near(v, qp.lba[r]) || near(v, qp.uba[r]) {
                        counts.soft += 1;
                    }
                    r += 1;
                }
            }
        }
    }
    counts
}
