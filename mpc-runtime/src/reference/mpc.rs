//! The generic path for a whole MPC step: the problem of [`crate::mpc`], built from a
//! controller's run-time [`Description`] and its generic model functions, solved its own
//! way.
//!
//! Where the generated code condenses (eliminates the states through stacked sensitivities,
//! differentiated symbolically in the macro), this keeps the problem *uncondensed*: the
//! states `x_1..x_Np`, one input per stage `u_0..u_{Np-1}` and the slacks are all
//! variables; the dynamics, linearised with forward-mode dual numbers through the model's
//! `step`, are equality rows, and so is the move blocking (each stage's input equals its
//! block's first; under `feedback`, `u_k = K (x_k - x*) + v_{m(k)}` with the moves `v`
//! variables of their own and the witness's own gain `K`).
//! The first increment bound is a row on `u_0` against the previous input. The resulting
//! sparse QP goes to Clarabel through [`super::qp::solve`].

use std::vec;
use std::vec::Vec;

use super::model::step;
pub use super::model::{feedback_gain, terminal_weights};
use super::qp::{DenseQpData, ReferenceQpSolution, ReferenceStatus, solve as solve_qp};
use crate::Dual;
use crate::mpc::{Description, Model, Quantity};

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
    /// The scalar run-time parameters, then the values per stage, stage by stage
    /// ([`Arguments::params`](crate::mpc::Arguments::params)'s layout).
    pub params: Vec<f64>,
    /// The moves the solve starts from: the one-iteration modes' linearisation point and the
    /// SQP's first iterate (a controller's `start_moves`, or what its `set_moves` set).
    pub start_moves: Vec<Vec<f64>>,
    /// The states `x_1 .. x_Np` a solve of multiple shooting linearises at (a controller's
    /// `start_states`); empty for the states the start moves simulate (single shooting).
    pub start_states: Vec<Vec<f64>>,
    /// The run-time arrays' entries in use: per array, per entry, its fields.
    pub arrays: Vec<Vec<Vec<f64>>>,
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
    /// Hard bounds on states and outputs at their limit.
    pub hard: usize,
}

/// Value and gradients (in `x`, then in `u`) of quantity `q` at `x`, with `u` the input that
/// makes `x`.
pub(super) fn quantity<M: Model>(
    q: Quantity,
    x: &[f64],
    u: &[f64],
    p: &[f64],
) -> (f64, Vec<f64>, Vec<f64>) {
    let (ns, nu) = (x.len(), u.len());
    match q {
        Quantity::State(i) => {
            let mut c = vec![0.0; ns];
            c[i] = 1.0;
            (x[i], c, vec![0.0; nu])
        }
        Quantity::Output(k) => {
            let no = M::DESCRIPTION.outputs.len();
            let pd: Vec<Dual<f64>> = p.iter().map(|v| Dual::constant(*v)).collect();
            let value = value_of::<M>(q, x, u, p);
            let mut cd = vec![0.0; ns + nu];
            for (seed, ci) in cd.iter_mut().enumerate() {
                let (xd, ud) = seeded(x, u, seed);
                let mut y = vec![Dual::constant(0.0); no];
                M::outputs_into(&xd, &ud, &pd, &mut y);
                *ci = y[k].eps;
            }
            let d = cd.split_off(ns);
            (value, cd, d)
        }
        Quantity::Input(_) | Quantity::InputRate(_) | Quantity::MoveRate(_) => {
            unreachable!("inputs are not functions of the state")
        }
    }
}

/// `x` and `u` as dual numbers, the `seed`-th of `(x, u)` the variable.
fn seeded(x: &[f64], u: &[f64], seed: usize) -> (Vec<Dual<f64>>, Vec<Dual<f64>>) {
    let d = |j: usize, v: f64| {
        if j == seed {
            Dual::variable(v)
        } else {
            Dual::constant(v)
        }
    };
    let xd = x.iter().enumerate().map(|(j, v)| d(j, *v)).collect();
    let ud = u
        .iter()
        .enumerate()
        .map(|(j, v)| d(x.len() + j, *v))
        .collect();
    (xd, ud)
}

/// `F(x, u)` and its Jacobians `A = dF/dx`, `B = dF/du`, by dual numbers.
pub(super) fn linearize<M: Model>(
    x: &[f64],
    u: &[f64],
    p: &[f64],
) -> (Vec<f64>, Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let (ns, nu) = (x.len(), u.len());
    let pd: Vec<Dual<f64>> = p.iter().map(|v| Dual::constant(*v)).collect();
    let mut next = vec![0.0; ns];
    step::<M, _>(x, u, p, &mut next);
    let mut a = vec![vec![0.0; ns]; ns];
    let mut b = vec![vec![0.0; nu]; ns];
    for seed in 0..ns + nu {
        let (xd, ud) = seeded(x, u, seed);
        let mut nd = vec![Dual::constant(0.0); ns];
        step::<M, _>(&xd, &ud, &pd, &mut nd);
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

/// The witness's discrete model: the controller's step, or its own zero-order hold of the
/// continuous dynamics ([`Description::zero_order_hold`]).
pub fn discrete_step<M: Model>(x: &[f64], u: &[f64], p: &[f64]) -> Vec<f64> {
    let mut next = vec![0.0; x.len()];
    step::<M, _>(x, u, p, &mut next);
    next
}

/// Builds and solves one step of controller `M`'s problem, linearised along its nominal
/// moves ([`StepData::start_moves`]: what modes `qp`, `ltv` and `rti` solve).
pub fn solve<M: Model>(data: &StepData) -> StepSolution {
    solve_at::<M>(data, &data.start_moves)
}

/// The step's uncondensed QP linearised along `moves` (one per move), solved by Clarabel.
pub fn solve_at<M: Model>(data: &StepData, moves: &[Vec<f64>]) -> StepSolution {
    let (qp, layout) = build::<M>(data, moves);
    let solution = solve_qp(&qp);
    let zq = &solution.z;
    let mut z: Vec<f64> = (0..layout.nc)
        .flat_map(|j| (0..layout.nu).map(move |i| (j, i)))
        .map(|(j, i)| zq[layout.mi(j, i)])
        .collect();
    z.extend((0..layout.nslack).map(|s| zq[layout.si(s)]));
    let states = (1..=layout.np)
        .map(|k| (0..layout.ns).map(|i| zq[layout.xi(k, i)]).collect())
        .collect();
    let active = active_counts(&layout, &qp, zq, data);
    StepSolution {
        status: solution.status.clone(),
        z,
        states,
        qp,
        solution,
        active,
    }
}

/// Where each variable sits in the uncondensed QP.
#[derive(Clone, Debug)]
struct Layout {
    ns: usize,
    nu: usize,
    np: usize,
    nc: usize,
    nslack: usize,
    /// The problem (the stages each move is held).
    description: Description,
    /// The rows of the hard bounds on states and outputs.
    hard_rows: Vec<usize>,
    /// `feedback`: the moves are variables of their own (after the slacks), each stage's
    /// input tied to its move and state by a row.
    feedback: bool,
    /// The first row after the dynamics and the rows that tie the inputs to the moves.
    first_bound_row: usize,
}

impl Layout {
    /// Input `i` of move `j`: the variable of its block's first stage (under `feedback`, its
    /// own variable).
    fn mi(&self, j: usize, i: usize) -> usize {
        match self.feedback {
            true => self.si(self.nslack) + j * self.nu + i,
            false => self.ui(self.description.first_stage(j), i),
        }
    }
    /// State `i` of `x_k`, `k = 1..Np`.
    fn xi(&self, k: usize, i: usize) -> usize {
        (k - 1) * self.ns + i
    }
    /// Input `i` of `u_k`, `k = 0..Np-1`.
    fn ui(&self, k: usize, i: usize) -> usize {
        self.ns * self.np + k * self.nu + i
    }
    /// Slack `s`.
    fn si(&self, s: usize) -> usize {
        self.ns * self.np + self.nu * self.np + s
    }
}

/// The parameters stage `k`'s model takes (its step, and the outputs and penalties at the
/// state it makes): the scalars, then row `k` of the values per stage.
pub(super) fn at_stage(d: &Description, params: &[f64], k: usize) -> Vec<f64> {
    let (scalars, n) = (d.params.len(), d.stage_params.len());
    let row = &params[scalars + k * n..scalars + (k + 1) * n];
    params[..scalars].iter().chain(row).copied().collect()
}

/// The input each stage applies: its move, or under `feedback` `K (x - x*) + v` with the
/// witness's own gain ([`feedback_gain`]).
struct Applied {
    gain: Option<(nalgebra::DMatrix<f64>, &'static [f64])>,
}

impl Applied {
    fn of<M: Model>(data: &StepData) -> Applied {
        let d = M::DESCRIPTION;
        let gain = feedback_gain::<M>(&at_stage(&d, &data.params, 0));
        Applied {
            gain: gain.zip(d.feedback.map(|f| f.state)),
        }
    }

    /// The input applied at state `x` with move `v`.
    fn at(&self, x: &[f64], v: &[f64]) -> Vec<f64> {
        let Some((k, xs)) = &self.gain else {
            return v.to_vec();
        };
        (0..v.len())
            .map(|i| {
                v[i] + (0..x.len())
                    .map(|j| k[(i, j)] * (x[j] - xs[j]))
                    .sum::<f64>()
            })
            .collect()
    }
}

/// Penalty `j`'s value and gradient in `z = (x, u)` (dual numbers) for one entry.
fn penalty_gradient<M: Model>(j: usize, z: &[f64], p: &[f64], entry: &[f64]) -> (f64, Vec<f64>) {
    let ns = M::DESCRIPTION.states.len();
    let pd: Vec<Dual<f64>> = p.iter().map(|v| Dual::constant(*v)).collect();
    let ed: Vec<Dual<f64>> = entry.iter().map(|v| Dual::constant(*v)).collect();
    let value = M::penalty(j, &z[..ns], &z[ns..], p, entry);
    let grad = (0..z.len())
        .map(|seed| {
            let zd: Vec<Dual<f64>> = z
                .iter()
                .enumerate()
                .map(|(i, v)| {
                    if i == seed {
                        Dual::variable(*v)
                    } else {
                        Dual::constant(*v)
                    }
                })
                .collect();
            M::penalty(j, &zd[..ns], &zd[ns..], &pd, &ed).eps
        })
        .collect();
    (value, grad)
}

/// The entries a penalty sums over (one empty entry for a penalty without an array).
fn entries<'a>(d: &Description, data: &'a StepData, j: usize) -> Vec<&'a [f64]> {
    match d.penalties[j].array {
        Some(a) => data.arrays[a].iter().map(|e| e.as_slice()).collect(),
        None => vec![&[]],
    }
}

/// The penalties taken at stage `k`, at `z = (x_{k+1}, u_k)`: value, gradient in `z`, and
/// the positive semidefinite part of the Hessian (central differences of the exact
/// gradient, then a symmetric eigendecomposition).
fn penalties_at<M: Model>(data: &StepData, k: usize, z: &[f64]) -> (f64, Vec<f64>, Vec<Vec<f64>>) {
    let d = M::DESCRIPTION;
    let nz = z.len();
    let p = &at_stage(&d, &data.params, k);
    let (mut value, mut grad) = (0.0, vec![0.0; nz]);
    let mut hess = nalgebra::DMatrix::<f64>::zeros(nz, nz);
    for j in (0..d.penalties.len()).filter(|j| d.penalty_at(*j, k)) {
        for e in entries(&d, data, j) {
            let (v, g) = penalty_gradient::<M>(j, z, p, e);
            value += v;
            let mut h = nalgebra::DMatrix::<f64>::zeros(nz, nz);
            for c in 0..nz {
                let step = 1e-5 * z[c].abs().max(1.0);
                let (mut zp, mut zm) = (z.to_vec(), z.to_vec());
                zp[c] += step;
                zm[c] -= step;
                let (gp, gm) = (
                    penalty_gradient::<M>(j, &zp, p, e).1,
                    penalty_gradient::<M>(j, &zm, p, e).1,
                );
                for r in 0..nz {
                    h[(r, c)] = (gp[r] - gm[r]) / (2.0 * step);
                }
            }
            let h = (&h + h.transpose()) * 0.5;
            let eig = h.symmetric_eigen();
            let clipped = eig.eigenvalues.map(|l| l.max(0.0));
            hess += &eig.eigenvectors
                * nalgebra::DMatrix::from_diagonal(&clipped)
                * eig.eigenvectors.transpose();
            for i in 0..nz {
                grad[i] += g[i];
            }
        }
    }
    let hess = (0..nz)
        .map(|r| (0..nz).map(|c| hess[(r, c)]).collect())
        .collect();
    (value, grad, hess)
}

/// The uncondensed QP of one step, linearised along `moves`.
fn build<M: Model>(data: &StepData, moves: &[Vec<f64>]) -> (DenseQpData, Layout) {
    let d: Description = M::DESCRIPTION;
    let (ns, nu, np, nc) = (d.states.len(), d.inputs.len(), d.prediction, d.control);
    let p = &data.params;
    // Stage k's parameters, which x_{k+1} and what is taken there see.
    let at: Vec<Vec<f64>> = (0..np).map(|k| at_stage(&d, p, k)).collect();
    let applied = Applied::of::<M>(data);
    // The linearisation points: simulated, or the given states (multiple shooting), where
    // the model's step from the one before need not land; the inputs applied there.
    let mut xbar = vec![data.state.clone()];
    let mut ubar = Vec::with_capacity(np);
    let (mut jac, mut stepped) = (Vec::with_capacity(np), Vec::with_capacity(np));
    for k in 0..np {
        ubar.push(applied.at(&xbar[k], &moves[d.move_of(k)]));
        let (next, a, b) = linearize::<M>(&xbar[k], &ubar[k], &at[k]);
        jac.push((a, b));
        xbar.push(match data.start_states.get(k) {
            Some(node) => node.clone(),
            None => next.clone(),
        });
        stepped.push(next);
    }
    let stage_input = |k: usize| &ubar[k];
    // Variables.
    let nslack = d.slacks();
    let feedback = applied.gain.is_some();
    let layout = Layout {
        ns,
        nu,
        np,
        nc,
        nslack,
        description: d,
        hard_rows: Vec::new(),
        feedback,
        first_bound_row: 0,
    };
    let xi = |k: usize, i: usize| layout.xi(k, i);
    let ui = |k: usize, i: usize| layout.ui(k, i);
    let mi = |j: usize, i: usize| layout.mi(j, i);
    let si = |s: usize| layout.si(s);
    let n = ns * np + nu * np + nslack + if feedback { nu * nc } else { 0 };
    let mut h = vec![vec![0.0; n]; n];
    let mut g = vec![0.0; n];
    let mut lb = vec![f64::NEG_INFINITY; n];
    let mut ub = vec![f64::INFINITY; n];
    let mut rows: Vec<(Vec<f64>, f64, f64)> = Vec::new();
    // Adds a row; its index.
    let mut row = |entries: &[(usize, f64)], lo: f64, hi: f64| {
        let mut r = vec![0.0; n];
        for (j, v) in entries {
            r[*j] += v;
        }
        rows.push((r, lo, hi));
        rows.len() - 1
    };
    let mut hard_rows = Vec::new();
    // Tracking, linearised for outputs: y = c x + (ybar - c xbar), so the residual is
    // c x + e0; the entry w e_a e_b adds w (c_a c_b' + c_b c_a') to H and w (e0_b c_a + e0_a
    // c_b) to g.
    let terminal = terminal_weights::<M>(&at[np - 1]);
    for k in 1..=np {
        let terms = d
            .track
            .iter()
            .chain(if k == np { &terminal[..] } else { &[] });
        let residual = |q: Quantity| {
            let (ybar, c, _) = quantity::<M>(q, &xbar[k], stage_input(k - 1), &at[k - 1]);
            let col = d
                .reference_column(q)
                .expect("tracked quantities have a column");
            let cx: f64 = c.iter().zip(&xbar[k]).map(|(a, b)| a * b).sum();
            (ybar - cx - data.track[k - 1][col], c)
        };
        for (left, right, w) in terms {
            let ((ea, ca), (eb, cb)) = (residual(*left), residual(*right));
            for i in 0..ns {
                g[xi(k, i)] += w * (eb * ca[i] + ea * cb[i]);
                for j in 0..ns {
                    h[xi(k, i)][xi(k, j)] += w * (ca[i] * cb[j] + cb[i] * ca[j]);
                }
            }
        }
    }
    // Penalties, by generalised Gauss-Newton at zbar = (xbar_{k+1}, ubar_k): phi + q'(z -
    // zbar) + 1/2 (z - zbar)' P (z - zbar), P the positive semidefinite part of the Hessian.
    if !d.penalties.is_empty() {
        for k in 0..np {
            let zbar: Vec<f64> = xbar[k + 1].iter().chain(stage_input(k)).copied().collect();
            let (_, q, hp) = penalties_at::<M>(data, k, &zbar);
            let var = |a: usize| if a < ns { xi(k + 1, a) } else { ui(k, a - ns) };
            for a in 0..ns + nu {
                let mut pz = 0.0;
                for b in 0..ns + nu {
                    h[var(a)][var(b)] += hp[a][b];
                    pz += hp[a][b] * zbar[b];
                }
                g[var(a)] += q[a] - pz;
            }
        }
    }
    move_terms(&d, data, &layout, &mut h, &mut g);
    // Dynamics: x_{k+1} - A x_k - B u_k = F(xbar, ubar) - A xbar - B ubar (x_0 fixed).
    for k in 0..np {
        let (a, b) = &jac[k];
        let ubar = stage_input(k);
        for i in 0..ns {
            let mut entries = vec![(xi(k + 1, i), 1.0)];
            let mut rhs = stepped[k][i];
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
    for (entries, rhs) in input_rows(&layout, data, &applied) {
        row(&entries, rhs, rhs);
    }
    let first_bound_row = ns * np + nu * if feedback { np } else { np - nc };
    // Bounds, in declaration order; slacks in description order.
    let mut s = 0;
    for b in d.bounds {
        let lo = b.lower.value(p);
        let hi = b.upper.value(p);
        match b.quantity {
            Quantity::Input(i) => {
                // Under `feedback`, on the input of every stage; else on the moves.
                let bounded: Vec<usize> = match feedback {
                    true => (0..np).map(|k| ui(k, i)).collect(),
                    false => (0..nc).map(|j| mi(j, i)).collect(),
                };
                for v in bounded {
                    if let Some(lo) = lo {
                        lb[v] = lb[v].max(lo);
                    }
                    if let Some(hi) = hi {
                        ub[v] = ub[v].min(hi);
                    }
                }
            }
            Quantity::InputRate(i) | Quantity::MoveRate(i) => {
                let lo = lo.unwrap_or(f64::NEG_INFINITY);
                let hi = hi.unwrap_or(f64::INFINITY);
                let u_prev = data.previous_input[i];
                if b.quantity == Quantity::InputRate(i) {
                    row(&[(mi(0, i), 1.0)], u_prev + lo, u_prev + hi);
                }
                for j in 1..nc {
                    row(&[(mi(j, i), 1.0), (mi(j - 1, i), -1.0)], lo, hi);
                }
            }
            Quantity::State(_) | Quantity::Output(_) => {
                // A soft side's rows each have a slack (all the same one, `per_horizon`); a
                // hard side's rows hold as they are.
                for (upper, limit) in [(false, lo), (true, hi)] {
                    let Some(limit) = limit else { continue };
                    let side_slack = s;
                    for k in b.stages.first..=b.stages.last {
                        let u = stage_input(k - 1);
                        let (ybar, c, du) = quantity::<M>(b.quantity, &xbar[k], u, &at[k - 1]);
                        let cx: f64 = c.iter().zip(&xbar[k]).map(|(a, b)| a * b).sum();
                        let du_u: f64 = du.iter().zip(u).map(|(a, b)| a * b).sum();
                        let y0 = ybar - cx - du_u;
                        let mut entries: Vec<(usize, f64)> =
                            (0..ns).map(|i| (xi(k, i), c[i])).collect();
                        entries.extend((0..nu).map(|i| (ui(k - 1, i), du[i])));
                        if let Some(soft) = b.soft {
                            let shared = soft.per_horizon && k > b.stages.first;
                            let slack = if shared { side_slack } else { s };
                            entries.push((si(slack), if upper { -1.0 } else { 1.0 }));
                            if !shared {
                                g[si(slack)] += soft.l1;
                                h[si(slack)][si(slack)] += 2.0 * soft.l2;
                                lb[si(slack)] = 0.0;
                                s += 1;
                            }
                        }
                        let r = if upper {
                            row(&entries, f64::NEG_INFINITY, limit - y0)
                        } else {
                            row(&entries, limit - y0, f64::INFINITY)
                        };
                        if b.soft.is_none() {
                            hard_rows.push(r);
                        }
                    }
                }
            }
        }
    }
    debug_assert_eq!(s, nslack);
    let layout = Layout {
        hard_rows,
        first_bound_row,
        ..layout
    };
    let qp = DenseQpData {
        h,
        g,
        lb,
        ub,
        a: rows.iter().map(|r| r.0.clone()).collect(),
        lba: rows.iter().map(|r| r.1).collect(),
        uba: rows.iter().map(|r| r.2).collect(),
    };
    (qp, layout)
}

/// The equality rows that give each stage its input, as entries and right-hand side: move
/// blocking (each stage's input is its block's first), or under `feedback` `u_k - K x_k -
/// v_{m(k)} = -K x*` (`x_0` the measured state, on the right).
fn input_rows(l: &Layout, data: &StepData, applied: &Applied) -> Vec<(Vec<(usize, f64)>, f64)> {
    let (d, ns, nu, np) = (&l.description, l.ns, l.nu, l.np);
    let mut rows = Vec::new();
    let Some((gain, xs)) = &applied.gain else {
        for k in 0..np {
            let first = d.first_stage(d.move_of(k));
            for i in (0..nu).filter(|_| k != first) {
                rows.push((vec![(l.ui(k, i), 1.0), (l.ui(first, i), -1.0)], 0.0));
            }
        }
        return rows;
    };
    for k in 0..np {
        for i in 0..nu {
            let mut entries = vec![(l.ui(k, i), 1.0), (l.mi(d.move_of(k), i), -1.0)];
            let mut rhs = 0.0;
            for j in 0..ns {
                match k {
                    0 => rhs += gain[(i, j)] * (data.state[j] - xs[j]),
                    _ => {
                        entries.push((l.xi(k, j), -gain[(i, j)]));
                        rhs -= gain[(i, j)] * xs[j];
                    }
                }
            }
            rows.push((entries, rhs));
        }
    }
    rows
}

/// The input terms, per move, and the increment terms, into the witness's `h` and `g`.
fn move_terms(
    d: &Description,
    data: &StepData,
    layout: &Layout,
    h: &mut [Vec<f64>],
    g: &mut [f64],
) {
    let mi = |j: usize, i: usize| layout.mi(j, i);
    for j in 0..d.control {
        for i in 0..d.inputs.len() {
            let (w, r) = (d.move_input_weight(j, i), d.input_rate_weight[i]);
            h[mi(j, i)][mi(j, i)] += 2.0 * w;
            g[mi(j, i)] -= 2.0 * w * data.input_reference[i];
            if j == 0 {
                if !d.input_rate_between_moves {
                    h[mi(0, i)][mi(0, i)] += 2.0 * r;
                    g[mi(0, i)] -= 2.0 * r * data.previous_input[i];
                }
            } else {
                h[mi(j, i)][mi(j, i)] += 2.0 * r;
                h[mi(j - 1, i)][mi(j - 1, i)] += 2.0 * r;
                h[mi(j, i)][mi(j - 1, i)] -= 2.0 * r;
                h[mi(j - 1, i)][mi(j, i)] -= 2.0 * r;
            }
        }
    }
}

fn active_counts(l: &Layout, qp: &DenseQpData, z: &[f64], data: &StepData) -> ActiveCounts {
    let (d, ns, nu, np, nc) = (&l.description, l.ns, l.nu, l.np, l.nc);
    let tol = 1e-7;
    let near = |v: f64, b: f64| b.is_finite() && (v - b).abs() <= tol * b.abs().max(1.0);
    let mut counts = ActiveCounts::default();
    // The inputs of the first `nc` stages (under `feedback`, of every stage).
    for k in 0..if l.feedback { np } else { nc } {
        for i in 0..nu {
            let k = ns * np + k * nu + i;
            if near(z[k], qp.lb[k]) || near(z[k], qp.ub[k]) {
                counts.input += 1;
            }
        }
    }
    let dot = |r: &[f64]| r.iter().zip(z).map(|(a, b)| a * b).sum::<f64>();
    // Rows after the dynamics and blocking rows: increments (one per move per rate bound)
    // and soft rows, in declaration order.
    let mut r = l.first_bound_row;
    for b in d.bounds {
        match b.quantity {
            Quantity::Input(_) => {}
            Quantity::InputRate(_) | Quantity::MoveRate(_) => {
                let first = usize::from(matches!(b.quantity, Quantity::InputRate(_)));
                for _ in 0..nc - 1 + first {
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
                for _ in 0..sides * b.stages.count() {
                    let v = dot(&qp.a[r]);
                    if near(v, qp.lba[r]) || near(v, qp.uba[r]) {
                        if b.soft.is_some() {
                            counts.soft += 1;
                        } else {
                            counts.hard += 1;
                        }
                    }
                    r += 1;
                }
            }
        }
    }
    counts
}

/// The value of quantity `q` at `x`, with `u` the input that makes `x`.
fn value_of<M: Model>(q: Quantity, x: &[f64], u: &[f64], p: &[f64]) -> f64 {
    match q {
        Quantity::State(i) => x[i],
        Quantity::Output(k) => {
            let mut y = vec![0.0; M::DESCRIPTION.outputs.len()];
            M::outputs_into(x, u, p, &mut y);
            y[k]
        }
        Quantity::Input(_) | Quantity::InputRate(_) | Quantity::MoveRate(_) => {
            unreachable!("not a function of x")
        }
    }
}

/// The objective of `moves` (one per move) from the step's state: the model simulated,
/// tracking and terminal terms, soft bounds at their violations, penalties, input and
/// increment terms. The witness's own evaluation, for its line search and the checks.
pub fn objective<M: Model>(data: &StepData, moves: &[Vec<f64>]) -> f64 {
    let d = M::DESCRIPTION;
    let (ns, nu, np, nc) = (d.states.len(), d.inputs.len(), d.prediction, d.control);
    let mut x = data.state.clone();
    let mut cost = 0.0;
    let terminal = terminal_weights::<M>(&at_stage(&d, &data.params, np - 1));
    let applied = Applied::of::<M>(data);
    // Per bound and side, the worst violation over its stages (its term, `per_horizon`).
    let mut worst = vec![[0.0f64; 2]; d.bounds.len()];
    for k in 1..=np {
        // Stage k - 1's parameters, which make x_k.
        let p = &at_stage(&d, &data.params, k - 1);
        let u = &applied.at(&x, &moves[d.move_of(k - 1)]);
        let mut next = vec![0.0; ns];
        step::<M, _>(&x, u, p, &mut next);
        x = next;
        let terms = d
            .track
            .iter()
            .chain(if k == np { &terminal[..] } else { &[] });
        let residual = |q: Quantity| {
            let col = d
                .reference_column(q)
                .expect("tracked quantities have a column");
            value_of::<M>(q, &x, u, p) - data.track[k - 1][col]
        };
        for (left, right, w) in terms {
            cost += w * residual(*left) * residual(*right);
        }
        for (n, b) in d
            .bounds
            .iter()
            .enumerate()
            .filter(|(_, b)| b.stages.contains(k))
        {
            let Some(soft) = b.soft else { continue };
            let y = value_of::<M>(b.quantity, &x, u, p);
            let sides = [
                b.lower.value(p).map(|lo| lo - y),
                b.upper.value(p).map(|hi| y - hi),
            ];
            for (side, v) in sides.into_iter().enumerate() {
                let Some(v) = v else { continue };
                if soft.per_horizon {
                    worst[n][side] = worst[n][side].max(v);
                } else if v > 0.0 {
                    cost += soft.l1 * v + soft.l2 * v * v;
                }
            }
        }
        for j in (0..d.penalties.len()).filter(|j| d.penalty_at(*j, k - 1)) {
            for e in entries(&d, data, j) {
                cost += M::penalty(j, &x, u, p, e);
            }
        }
    }
    for (b, worst) in d.bounds.iter().zip(&worst) {
        if let Some(soft) = b.soft.filter(|s| s.per_horizon) {
            cost += worst
                .iter()
                .map(|v| soft.l1 * v + soft.l2 * v * v)
                .sum::<f64>();
        }
    }
    for j in 0..nc {
        for i in 0..nu {
            let e = moves[j][i] - data.input_reference[i];
            let r = match j {
                0 if d.input_rate_between_moves => 0.0,
                0 => moves[0][i] - data.previous_input[i],
                _ => moves[j][i] - moves[j - 1][i],
            };
            cost += d.move_input_weight(j, i) * e * e + d.input_rate_weight[i] * r * r;
        }
    }
    cost
}

/// The QP at `moves`, Clarabel's solution of it, and the QP's point for `moves` itself:
/// the simulated states, the inputs stage by stage, the smallest slacks.
fn qp_at<M: Model>(
    data: &StepData,
    moves: &[Vec<f64>],
) -> (DenseQpData, Layout, ReferenceQpSolution, Vec<f64>) {
    let (qp, l) = build::<M>(data, moves);
    let solution = solve_qp(&qp);
    let n = qp.n();
    let mut z0 = vec![0.0; n];
    let mut x = data.state.clone();
    let applied = Applied::of::<M>(data);
    for (j, m) in moves.iter().enumerate() {
        for i in 0..l.nu {
            z0[l.mi(j, i)] = m[i];
        }
    }
    for k in 0..l.np {
        let u = &applied.at(&x, &moves[M::DESCRIPTION.move_of(k)]);
        for i in 0..l.nu {
            z0[l.ui(k, i)] = u[i];
        }
        let mut next = vec![0.0; l.ns];
        let p = at_stage(&M::DESCRIPTION, &data.params, k);
        step::<M, _>(&x, u, &p, &mut next);
        x = next;
        for i in 0..l.ns {
            z0[l.xi(k + 1, i)] = x[i];
        }
    }
    // Each slack at the smallest value its rows allow (a `per_horizon` slack has several).
    for s in 0..l.nslack {
        let v = l.si(s);
        let mut smallest = 0.0f64;
        for (i, row) in qp.a.iter().enumerate().filter(|(_, row)| row[v] != 0.0) {
            let value: f64 = (0..n).filter(|j| *j != v).map(|j| row[j] * z0[j]).sum();
            let miss = if qp.uba[i].is_finite() {
                value - qp.uba[i]
            } else {
                qp.lba[i] - value
            };
            smallest = smallest.max(miss);
        }
        z0[v] = smallest;
    }
    (qp, l, solution, z0)
}

/// The scaled KKT residual at `z` with multipliers (`Hz + g + y_b + A'y_r = 0`):
/// stationarity and complementarity over `max(1, |Hz + g|)`, and the largest violation.
fn residual(qp: &DenseQpData, z: &[f64], y_bounds: &[f64], y_rows: &[f64]) -> f64 {
    let n = qp.n();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let grad: Vec<f64> = (0..n).map(|i| dot(&qp.h[i], z) + qp.g[i]).collect();
    let scale = grad.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    let mut stat = grad.clone();
    for i in 0..n {
        stat[i] += y_bounds[i];
    }
    let mut compl = 0.0f64;
    let mut primal = 0.0f64;
    let mut side = |y: f64, v: f64, lo: f64, hi: f64| {
        if y > 0.0 && hi.is_finite() {
            compl = compl.max(y * (hi - v).max(0.0));
        }
        if y < 0.0 && lo.is_finite() {
            compl = compl.max(-y * (v - lo).max(0.0));
        }
        primal = primal.max((lo - v).max(v - hi));
    };
    for i in 0..n {
        side(y_bounds[i], z[i], qp.lb[i], qp.ub[i]);
    }
    for (r, row) in qp.a.iter().enumerate() {
        for i in 0..n {
            stat[i] += row[i] * y_rows[r];
        }
        side(y_rows[r], dot(row, z), qp.lba[r], qp.uba[r]);
    }
    let stat = stat.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    (stat.max(compl) / scale).max(primal)
}

/// The witness's KKT residual of the step's problem at `moves`: its QP built there
/// (uncondensed, dual-number derivatives), solved by Clarabel for the multipliers, and the
/// residual of `moves`' own point with them.
pub fn kkt_residual<M: Model>(data: &StepData, moves: &[Vec<f64>]) -> f64 {
    let (qp, _, solution, z0) = qp_at::<M>(data, moves);
    residual(&qp, &z0, &solution.y_bounds, &solution.y_rows)
}

/// The witness's SQP answer.
#[derive(Clone, Debug, PartialEq)]
pub struct SqpSolution {
    /// The moves.
    pub moves: Vec<Vec<f64>>,
    /// Their objective.
    pub objective: f64,
    /// Iterations taken.
    pub iterations: usize,
    /// The KKT residual at the answer.
    pub kkt_residual: f64,
}

/// The witness's own SQP from `start` (one entry per move): uncondensed Clarabel sub-QPs at
/// the current moves, a backtracking line search on [`objective`] along the QP's step in
/// the moves, until [`kkt_residual`] is at most `tol` or `max_iter` iterations.
pub fn sqp<M: Model>(
    data: &StepData,
    start: &[Vec<f64>],
    max_iter: usize,
    tol: f64,
) -> SqpSolution {
    let mut moves = start.to_vec();
    let mut value = objective::<M>(data, &moves);
    let mut violation = hard_violation::<M>(data, &moves);
    // The weight of the hard bounds' violation in the merit: above the QPs' multipliers.
    let mut mu = 0.0f64;
    let mut kkt = f64::INFINITY;
    let mut iterations = 0;
    while iterations < max_iter {
        let (qp, l, solution, z0) = qp_at::<M>(data, &moves);
        kkt = residual(&qp, &z0, &solution.y_bounds, &solution.y_rows);
        if kkt <= tol || solution.status != ReferenceStatus::Solved {
            break;
        }
        let largest = l
            .hard_rows
            .iter()
            .fold(0.0f64, |m, r| m.max(solution.y_rows[*r].abs()));
        mu = mu.max(2.0 * largest);
        let target: Vec<Vec<f64>> = (0..l.nc)
            .map(|j| (0..l.nu).map(|i| solution.z[l.mi(j, i)]).collect())
            .collect();
        let merit = value + mu * violation;
        let predicted = qp.objective(&z0) - qp.objective(&solution.z) + mu * violation;
        let mut alpha = 1.0;
        loop {
            let trial: Vec<Vec<f64>> = moves
                .iter()
                .zip(&target)
                .map(|(m, t)| m.iter().zip(t).map(|(a, b)| a + alpha * (b - a)).collect())
                .collect();
            let (f, v) = (
                objective::<M>(data, &trial),
                hard_violation::<M>(data, &trial),
            );
            if f + mu * v <= merit - 1e-4 * alpha * predicted
                || predicted <= 1e-13 * (1.0 + merit.abs())
                || alpha < 1e-9
            {
                moves = trial;
                (value, violation) = (f, v);
                break;
            }
            alpha *= 0.5;
        }
        iterations += 1;
    }
    if iterations == max_iter {
        kkt = kkt_residual::<M>(data, &moves);
    }
    SqpSolution {
        moves,
        objective: value,
        iterations,
        kkt_residual: kkt,
    }
}

/// How far `moves` leave the hard bounds on states and outputs (and under `feedback` the
/// input bounds, rows then): the sum over bounds, sides and the stages each holds at of the
/// distance outside (the model simulated).
pub fn hard_violation<M: Model>(data: &StepData, moves: &[Vec<f64>]) -> f64 {
    let d = M::DESCRIPTION;
    let mut x = data.state.clone();
    let mut total = 0.0;
    let applied = Applied::of::<M>(data);
    for k in 1..=d.prediction {
        let p = &at_stage(&d, &data.params, k - 1);
        let u = applied.at(&x, &moves[d.move_of(k - 1)]);
        if applied.gain.is_some() {
            // The inputs' bounds are rows in the states and moves under `feedback`.
            for b in d.bounds {
                if let Quantity::Input(i) = b.quantity {
                    total += b.lower.value(p).map_or(0.0, |lo| (lo - u[i]).max(0.0));
                    total += b.upper.value(p).map_or(0.0, |hi| (u[i] - hi).max(0.0));
                }
            }
        }
        let mut next = vec![0.0; x.len()];
        step::<M, _>(&x, &u, p, &mut next);
        x = next;
        for b in d
            .bounds
            .iter()
            .filter(|b| b.soft.is_none() && b.stages.contains(k))
        {
            if !matches!(b.quantity, Quantity::State(_) | Quantity::Output(_)) {
                continue;
            }
            let y = value_of::<M>(b.quantity, &x, &u, p);
            total += b.lower.value(p).map_or(0.0, |lo| (lo - y).max(0.0));
            total += b.upper.value(p).map_or(0.0, |hi| (y - hi).max(0.0));
        }
    }
    total
}

/// The witness's QP at `moves` seen in the condensed decision vector `z = [moves, slacks]`:
/// its states eliminated by forward substitution through its own dynamics rows, so that
/// `H = E'PE` and `g = E'(P w0 + q)` for the uncondensed point `w = E z + w0`. Rows: the
/// soft rows in slack order, then the increment rows between moves ordered by move, then
/// bound (the first increment, against the previous input, is a box in the condensed form).
#[derive(Clone, Debug, PartialEq)]
pub struct CondensedView {
    /// The Hessian in `z`.
    pub h: Vec<Vec<f64>>,
    /// The gradient in `z` at `z = 0`.
    pub g: Vec<f64>,
    /// The rows' coefficients in `z`.
    pub a: Vec<Vec<f64>>,
}

/// See [`CondensedView`].
pub fn condensed<M: Model>(data: &StepData, moves: &[Vec<f64>]) -> CondensedView {
    let (qp, l) = build::<M>(data, moves);
    let nw = qp.n();
    let nz = l.nu * l.nc + l.nslack;
    // w(z): the moves and slacks as given; stage by stage, the inputs by blocking (under
    // `feedback`, by their rows from the state), the next states by the dynamics rows (each
    // row's coefficient of the variable it gives is 1).
    let expand = |z: &[f64]| -> Vec<f64> {
        let mut w = vec![0.0; nw];
        for s in 0..l.nslack {
            w[l.si(s)] = z[l.nu * l.nc + s];
        }
        for j in (0..l.nc).filter(|_| l.feedback) {
            for i in 0..l.nu {
                w[l.mi(j, i)] = z[j * l.nu + i];
            }
        }
        let by_row = |w: &mut Vec<f64>, r: usize, v: usize| {
            let others: f64 = (0..nw).filter(|c| *c != v).map(|c| qp.a[r][c] * w[c]).sum();
            w[v] = qp.lba[r] - others;
        };
        for k in 0..l.np {
            for i in 0..l.nu {
                match l.feedback {
                    true => by_row(&mut w, l.ns * l.np + k * l.nu + i, l.ui(k, i)),
                    false => w[l.ui(k, i)] = z[M::DESCRIPTION.move_of(k) * l.nu + i],
                }
            }
            for i in 0..l.ns {
                by_row(&mut w, k * l.ns + i, l.xi(k + 1, i));
            }
        }
        w
    };
    let w0 = expand(&vec![0.0; nz]);
    let columns: Vec<Vec<f64>> = (0..nz)
        .map(|c| {
            let mut e = vec![0.0; nz];
            e[c] = 1.0;
            expand(&e).iter().zip(&w0).map(|(a, b)| a - b).collect()
        })
        .collect();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let pe: Vec<Vec<f64>> = columns
        .iter()
        .map(|col| (0..nw).map(|r| dot(&qp.h[r], col)).collect())
        .collect();
    let h = (0..nz)
        .map(|a| (0..nz).map(|b| dot(&columns[a], &pe[b])).collect())
        .collect();
    let pw0: Vec<f64> = (0..nw).map(|r| dot(&qp.h[r], &w0) + qp.g[r]).collect();
    let g = columns.iter().map(|col| dot(col, &pw0)).collect();
    // Rows in the condensed order.
    let row_in_z =
        |r: usize| -> Vec<f64> { columns.iter().map(|col| dot(&qp.a[r], col)).collect() };
    let mut a: Vec<Vec<f64>> = (0..l.nslack)
        .map(|s| {
            let v = l.si(s);
            let r =
                qp.a.iter()
                    .position(|row| row[v] != 0.0)
                    .expect("a slack has a row");
            row_in_z(r)
        })
        .collect();
    let mut rate: Vec<(usize, usize)> = Vec::new();
    for (r, row) in qp.a.iter().enumerate().skip(l.first_bound_row) {
        let slack = (0..l.nslack).any(|s| row[l.si(s)] != 0.0);
        let moves_touched: Vec<usize> = (0..l.nc)
            .filter(|j| (0..l.nu).any(|i| row[l.ui(*j, i)] != 0.0))
            .collect();
        if !slack && moves_touched.len() == 2 {
            rate.push((moves_touched[1], r));
        }
    }
    rate.sort_by_key(|(j, _)| *j);
    a.extend(rate.iter().map(|(_, r)| row_in_z(*r)));
    CondensedView { h, g, a }
}
