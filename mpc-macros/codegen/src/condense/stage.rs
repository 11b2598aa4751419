//! One stage of the condensing in a graph ([`Condenser::stage`]): the stacked prediction's
//! sensitivities, the Hessian and gradient sums, the soft rows.

use crate::symbolic::{Graph, Id};

use super::Layout;

/// What one stage reads: graph nodes (constants or placeholders).
#[derive(Clone, Debug)]
pub struct StageInputs {
    /// `A_k` then `B_k`, as in [`Jacobians::dynamics`](super::Jacobians::dynamics).
    pub dynamics: Vec<Id>,
    /// `ybar_{k+1}`.
    pub observed: Vec<Id>,
    /// `C_{k+1}`, then `D_{k+1}` (in the input that makes `x_{k+1}`).
    pub observed_dz: Vec<Id>,
    /// Reference row `k + 1`.
    pub reference: Vec<Id>,
    /// 1 for the move this stage applies, 0 for the others.
    pub applies: Vec<Id>,
    /// Whether this is the last stage (the terminal terms apply).
    pub terminal: bool,
    /// Per penalty taken at this stage: its arguments (states by index, then inputs from
    /// `ns`), its Hessian (packed; clipped to its semidefinite part unless the Hessian is
    /// exact) and its gradient at `(xbar_{k+1}, ubar_{m(k)})`, summed over the array's
    /// entries.
    pub penalties: Vec<(Vec<usize>, Vec<Id>, Vec<Id>)>,
    /// With the exact Hessian: [`Jacobians::dynamics_hess`](super::Jacobians::dynamics_hess) at `(xbar_k, ubar_k)`.
    pub dynamics_hess: Vec<Id>,
    /// With the exact Hessian: [`Jacobians::observed_hess`](super::Jacobians::observed_hess) at `xbar_{k+1}`.
    pub observed_hess: Vec<Id>,
    /// The defect `F(xbar_k, ubar_k) - xbar_{k+1}` (zeros in single shooting).
    pub defect: Vec<Id>,
    /// With `feedback`, `xbar_k`: the state the stage starts from (empty otherwise).
    pub start: Vec<Id>,
}

/// The running state of the condensing: sensitivities and sums.
#[derive(Clone, Debug)]
pub struct Running {
    /// `S_k`, row-major `ns x nuc`.
    pub sens: Vec<Id>,
    /// The Hessian's move block, lower triangle, row-major (`h[a][b]`, `b <= a`).
    pub h: Vec<Id>,
    /// The objective's gradient in the moves at `ubar` (the QP's linear term is this minus
    /// `H ubar`, which the generated code subtracts once `H` is final).
    pub g: Vec<Id>,
    /// With the exact Hessian, the second-order sensitivities `T_k`: per state, its Hessian
    /// in the moves (packed lower triangle, `ns x move_pairs`, state by state).
    pub curv: Vec<Id>,
    /// The defects' drift `o_k`, by state: what the gaps of multiple shooting add to the
    /// prediction, `o_0 = 0`, `o_{k+1} = A_k o_k + d_k` (zeros in single shooting).
    pub drift: Vec<Id>,
}

/// A soft row at one stage: `coeffs . U` against `limit - offset`.
#[derive(Clone, Debug)]
pub struct SoftRow {
    /// The moves' coefficients, `C S` for the quantity.
    pub coeffs: Vec<Id>,
    /// `ybar - C S ubar`.
    pub offset: Id,
}

/// Adds the tracking (and, at the last stage, terminal) terms to a Hessian (packed lower
/// triangle) and gradient in some variables, `rows[o]` observed quantity `o`'s coefficients
/// in them: the entry `w e_a e_b` of a weight matrix, with `e = G (U - ubar) + ybar - r`,
/// adds `2w G_a'G_b` to `H` and `2w G_a'(ybar_b - r_b)` to the gradient (at `ubar`); summed
/// over the matrix's entries, `2 G'WG` and `2 G'W(ybar - r)`.
pub fn add_tracking(
    g: &mut Graph,
    l: &Layout,
    input: &StageInputs,
    rows: &[Vec<Id>],
    h: &mut [Id],
    grad: &mut [Id],
) {
    let terminal = if input.terminal { &l.terminal[..] } else { &[] };
    for t in l.track.iter().chain(terminal) {
        if t.weight == 0.0 {
            continue;
        }
        let (left, right) = (&rows[t.left.observed], &rows[t.right.observed]);
        let d = g.sub(
            input.observed[t.right.observed],
            input.reference[t.right.column],
        );
        for p in 0..left.len() {
            let wp = g.scale(2.0 * t.weight, left[p]);
            let gp = g.mul(wp, d);
            grad[p] = g.add(grad[p], gp);
            for q in 0..=p {
                let hpq = g.mul(wp, right[q]);
                h[lower_index(p, q)] = g.add(h[lower_index(p, q)], hpq);
            }
        }
    }
}

/// Builds condensing graphs for one layout.
pub struct Condenser<'a> {
    /// The layout.
    pub layout: &'a Layout,
    /// The graph being built.
    pub graph: Graph,
    /// The nominal moves, flattened.
    pub ubar: Vec<Id>,
}

/// Index of `(a, b)`, `b <= a`, in a packed lower triangle.
pub fn lower_index(a: usize, b: usize) -> usize {
    a * (a + 1) / 2 + b
}

impl<'a> Condenser<'a> {
    /// A condenser whose nominal moves are the graph's first `nuc` inputs.
    pub fn new(layout: &'a Layout) -> Self {
        let mut graph = Graph::new();
        let ubar = (0..layout.nuc).map(|_| graph.input()).collect();
        Condenser {
            layout,
            graph,
            ubar,
        }
    }

    /// The sums before any stage: the input and increment weights, against the input
    /// reference and the previous input (`uref`, `uprev`: one node per input).
    pub fn start(&mut self, uref: &[Id], uprev: &[Id]) -> Running {
        let l = self.layout;
        let g = &mut self.graph;
        let zero = g.constant(0.0);
        let mut h = vec![zero; l.nuc * (l.nuc + 1) / 2];
        let mut grad = vec![zero; l.nuc];
        for j in 0..l.nc {
            for i in 0..l.nu {
                let a = j * l.nu + i;
                let (r, w) = (
                    l.input_weight[i] * l.input_weight_scale[j],
                    l.rate_weight[i],
                );
                // (u_j - uref)^2 R, (u_j - u_{j-1})^2 W (the first against the previous input,
                // unless between moves only) and, from the next move, (u_{j+1} - u_j)^2 W.
                let next = if j + 1 < l.nc { w } else { 0.0 };
                let own = if j > 0 || l.rate_from_previous {
                    w
                } else {
                    0.0
                };
                let diag = g.constant(2.0 * (r + own + next));
                h[lower_index(a, a)] = diag;
                if j > 0 {
                    h[lower_index(a, a - l.nu)] = g.constant(-2.0 * w);
                }
                let rr = g.scale(-2.0 * r, uref[i]);
                grad[a] = rr;
                if j == 0 && l.rate_from_previous {
                    let ww = g.scale(-2.0 * w, uprev[i]);
                    grad[a] = g.add(rr, ww);
                }
            }
        }
        // The gradient at ubar: these terms' linear part plus their Hessian times ubar.
        for a in 0..l.nuc {
            for b in 0..l.nuc {
                let t = g.mul(h[lower_index(a.max(b), a.min(b))], self.ubar[b]);
                grad[a] = g.add(grad[a], t);
            }
        }
        Running {
            sens: vec![zero; l.ns * l.nuc],
            drift: vec![zero; l.ns],
            h,
            g: grad,
            curv: vec![
                zero;
                if l.exact_hessian {
                    l.ns * l.move_pairs()
                } else {
                    0
                }
            ],
        }
    }

    /// Stage `k`'s share: `S_{k+1}`, the tracking terms at `x_{k+1}` added to the sums, and
    /// the rows of the bounds on states and outputs at `x_{k+1}` (one per side, soft then
    /// hard).
    ///
    /// With multiple shooting the prediction is `x_k = xbar_k + o_k + S_k (U - ubar)`: every
    /// observed quantity's nominal value becomes `ybar + C o` and a penalty's gradient `q + P
    /// o` (its quadratic model at `xbar`), so the terms below read the drifted values.
    pub fn stage(&mut self, input: &StageInputs, run: &Running) -> (Running, Vec<SoftRow>) {
        let l = self.layout;
        let (ns, nu, nuc) = (l.ns, l.nu, l.nuc);
        let g = &mut self.graph;
        let a = |i: usize, j: usize| input.dynamics[i * ns + j];
        let b = |i: usize, j: usize| input.dynamics[ns * ns + i * nu + j];
        // o_{k+1} = A o_k + d_k.
        let drift: Vec<Id> = (0..ns)
            .map(|i| {
                let mut acc = input.defect[i];
                for m in 0..ns {
                    let t = g.mul(a(i, m), run.drift[m]);
                    acc = g.add(acc, t);
                }
                acc
            })
            .collect();
        let no = l.observed.len();
        let observed: Vec<Id> = (0..no)
            .map(|o| {
                let mut acc = input.observed[o];
                for i in 0..ns {
                    let t = g.mul(input.observed_dz[o * ns + i], drift[i]);
                    acc = g.add(acc, t);
                }
                acc
            })
            .collect();
        let penalty_gradients: Vec<Vec<Id>> = input
            .penalties
            .iter()
            .map(|(args, hess, q)| {
                let p = |i: usize, j: usize| hess[lower_index(i.max(j), i.min(j))];
                (0..args.len())
                    .map(|i| {
                        let mut acc = q[i];
                        for (j, v) in args.iter().enumerate().filter(|(_, v)| **v < ns) {
                            let t = g.mul(p(i, j), drift[*v]);
                            acc = g.add(acc, t);
                        }
                        acc
                    })
                    .collect()
            })
            .collect();
        let input = &StageInputs {
            observed,
            penalties: (input.penalties.iter().zip(penalty_gradients))
                .map(|((args, hess, _), q)| (args.clone(), hess.clone(), q))
                .collect(),
            ..input.clone()
        };
        // S_{k+1} = A S_k + B E_m.
        let mut sens = Vec::with_capacity(ns * nuc);
        for i in 0..ns {
            for c in 0..nuc {
                let mut acc = g.constant(0.0);
                for m in 0..ns {
                    let t = g.mul(a(i, m), run.sens[m * nuc + c]);
                    acc = g.add(acc, t);
                }
                let t = g.mul(b(i, c % nu), input.applies[c / nu]);
                acc = g.add(acc, t);
                sens.push(acc);
            }
        }
        // G = C S_{k+1} + D E_m and offset = ybar - G ubar, per observed quantity.
        let mut coeffs = Vec::with_capacity(no);
        let mut offsets = Vec::with_capacity(no);
        for o in 0..no {
            let row: Vec<Id> = (0..nuc)
                .map(|c| {
                    let mut acc = g.constant(0.0);
                    for i in 0..ns {
                        let t = g.mul(input.observed_dz[o * ns + i], sens[i * nuc + c]);
                        acc = g.add(acc, t);
                    }
                    let d = input.observed_dz[no * ns + o * nu + c % nu];
                    let t = g.mul(d, input.applies[c / nu]);
                    g.add(acc, t)
                })
                .collect();
            let mut offset = input.observed[o];
            for c in 0..nuc {
                let t = g.mul(row[c], self.ubar[c]);
                offset = g.sub(offset, t);
            }
            coeffs.push(row);
            offsets.push(offset);
        }
        let mut h = run.h.clone();
        let mut grad = run.g.clone();
        add_tracking(g, l, input, &coeffs, &mut h, &mut grad);
        // Penalties, by generalised Gauss-Newton: with G = d z_args / d U (the rows of S
        // for the states, of E_m for the inputs), P = [Hess phi]_+ and the gradient q, phi
        // adds G'PG to H and G'q to the gradient.
        for (args, hess, q) in &input.penalties {
            let na = args.len();
            let p = |i: usize, j: usize| hess[lower_index(i.max(j), i.min(j))];
            let rows_a: Vec<Vec<Id>> = args
                .iter()
                .map(|v| match v.checked_sub(ns) {
                    None => sens[v * nuc..(v + 1) * nuc].to_vec(),
                    Some(i) => (0..nuc)
                        .map(|c| {
                            if c % nu == i {
                                input.applies[c / nu]
                            } else {
                                g.constant(0.0)
                            }
                        })
                        .collect(),
                })
                .collect();
            // PG, column by column.
            let pg: Vec<Vec<Id>> = (0..na)
                .map(|i| {
                    (0..nuc)
                        .map(|c| {
                            let mut acc = g.constant(0.0);
                            for j in 0..na {
                                let t = g.mul(p(i, j), rows_a[j][c]);
                                acc = g.add(acc, t);
                            }
                            acc
                        })
                        .collect()
                })
                .collect();
            for a in 0..nuc {
                for i in 0..na {
                    let t = g.mul(rows_a[i][a], q[i]);
                    grad[a] = g.add(grad[a], t);
                }
                for b in 0..=a {
                    let mut acc = h[lower_index(a, b)];
                    for i in 0..na {
                        let t = g.mul(rows_a[i][a], pg[i][b]);
                        acc = g.add(acc, t);
                    }
                    h[lower_index(a, b)] = acc;
                }
            }
        }
        let curv = if l.exact_hessian {
            self.curvature(input, run, &sens, &mut h)
        } else {
            Vec::new()
        };
        let applied = self.applied_rows(input, run);
        let rows = l
            .sides()
            .map(|s| match s.applied {
                true => applied[s.observed].clone(),
                false => SoftRow {
                    coeffs: coeffs[s.observed].clone(),
                    offset: offsets[s.observed],
                },
            })
            .collect();
        (
            Running {
                sens,
                drift,
                h,
                g: grad,
                curv,
            },
            rows,
        )
    }

    /// With `feedback`, per input the row of the input stage `k` applies, `u_k = v_{m(k)} +
    /// K (x_k - x*)`, in the moves: `K S_k + E_m` and the offset `K (xbar_k + o_k - x*) - K
    /// S_k ubar` (none without feedback).
    fn applied_rows(&mut self, input: &StageInputs, run: &Running) -> Vec<SoftRow> {
        let l = self.layout;
        let Some((gain, point)) = &l.feedback else {
            return Vec::new();
        };
        let (ns, nu, nuc) = (l.ns, l.nu, l.nuc);
        let g = &mut self.graph;
        (0..nu)
            .map(|i| {
                // `K S_k`, then the move's own coefficient beside it.
                let ks: Vec<Id> = (0..nuc)
                    .map(|c| {
                        let mut acc = g.constant(0.0);
                        for j in (0..ns).filter(|j| gain[i][*j] != 0.0) {
                            let t = g.scale(gain[i][j], run.sens[j * nuc + c]);
                            acc = g.add(acc, t);
                        }
                        acc
                    })
                    .collect();
                let coeffs = (0..nuc)
                    .map(|c| match c % nu == i {
                        true => g.add(ks[c], input.applies[c / nu]),
                        false => ks[c],
                    })
                    .collect();
                let mut offset = g.constant(0.0);
                for j in (0..ns).filter(|j| gain[i][*j] != 0.0) {
                    let x = g.add(input.start[j], run.drift[j]);
                    let c = g.constant(point[j]);
                    let e = g.sub(x, c);
                    let t = g.scale(gain[i][j], e);
                    offset = g.add(offset, t);
                }
                // The value's `+ ubar_m` cancels the move's own `- E_m ubar`.
                for c in 0..nuc {
                    let t = g.mul(ks[c], self.ubar[c]);
                    offset = g.sub(offset, t);
                }
                SoftRow { coeffs, offset }
            })
            .collect()
    }

    /// The exact Hessian's curvature terms at stage `k` (on top of the Gauss-Newton terms
    /// [`Condenser::stage`] adds, with the penalties' Hessians unclipped): `T_{k+1} = A T_k +
    /// Z' F_i Z` per state `i` (`Z = [S_k; E_m]` the sensitivities of `(x_k, u_k)`, `F_i` the
    /// Hessian of `x+_i` in `(x, u)`), then, with `gamma` the gradient of stage `k+1`'s cost
    /// in `x_{k+1}` at the nominal point (tracking residuals and penalty gradients), `C =
    /// sum_i gamma_i T_{k+1,i} + sum_(a,b) 2 w_ab (ybar_b - r_b) S' [Hess y_a] S` added to `H`.
    /// Returns `T_{k+1}`.
    fn curvature(
        &mut self,
        input: &StageInputs,
        run: &Running,
        sens: &[Id],
        h: &mut [Id],
    ) -> Vec<Id> {
        let l = self.layout;
        let (ns, nu, nuc) = (l.ns, l.nu, l.nuc);
        let (nz, pairs) = (ns + nu, l.move_pairs());
        let fz = nz * (nz + 1) / 2;
        let g = &mut self.graph;
        let zero = g.constant(0.0);
        // Z = [S_k; E_m], (ns + nu) x nuc.
        let z = |g: &mut Graph, p: usize, c: usize| -> Id {
            if p < ns {
                run.sens[p * nuc + c]
            } else if c % nu == p - ns {
                input.applies[c / nu]
            } else {
                g.constant(0.0)
            }
        };
        let packed = |m: &[Id], i: usize, j: usize| m[lower_index(i.max(j), i.min(j))];
        let mut curv = Vec::with_capacity(ns * pairs);
        for i in 0..ns {
            let f = &input.dynamics_hess[i * fz..(i + 1) * fz];
            // W = F_i Z, nz x nuc.
            let mut w = vec![zero; nz * nuc];
            for p in 0..nz {
                for c in 0..nuc {
                    let mut acc = zero;
                    for q in 0..nz {
                        let zq = z(g, q, c);
                        let t = g.mul(packed(f, p, q), zq);
                        acc = g.add(acc, t);
                    }
                    w[p * nuc + c] = acc;
                }
            }
            for a in 0..nuc {
                for b in 0..=a {
                    let mut acc = zero;
                    for m in 0..ns {
                        let a_im = input.dynamics[i * ns + m];
                        let t = g.mul(a_im, run.curv[m * pairs + lower_index(a, b)]);
                        acc = g.add(acc, t);
                    }
                    for p in 0..nz {
                        let zp = z(g, p, a);
                        let t = g.mul(zp, w[p * nuc + b]);
                        acc = g.add(acc, t);
                    }
                    curv.push(acc);
                }
            }
        }
        // gamma = d cost_{k+1} / d x_{k+1} at the nominal point, and the outputs' curvature.
        let mut gamma = vec![zero; ns];
        let mut y_curv = vec![zero; ns * (ns + 1) / 2];
        let terminal = if input.terminal { &l.terminal[..] } else { &[] };
        for t in l.track.iter().chain(terminal) {
            if t.weight == 0.0 {
                continue;
            }
            let o = t.left.observed;
            let r = g.sub(
                input.observed[t.right.observed],
                input.reference[t.right.column],
            );
            let wr = g.scale(2.0 * t.weight, r);
            for i in 0..ns {
                let d = g.mul(wr, input.observed_dz[o * ns + i]);
                gamma[i] = g.add(gamma[i], d);
            }
            let pairs_x = ns * (ns + 1) / 2;
            for e in 0..pairs_x {
                let d = g.mul(wr, input.observed_hess[o * pairs_x + e]);
                y_curv[e] = g.add(y_curv[e], d);
            }
        }
        for (args, _, q) in &input.penalties {
            for (i, v) in args.iter().enumerate().filter(|(_, v)| **v < ns) {
                gamma[*v] = g.add(gamma[*v], q[i]);
            }
        }
        // C, added to H.
        let mut c_move = vec![zero; pairs];
        for a in 0..nuc {
            for b in 0..=a {
                let mut acc = zero;
                for i in 0..ns {
                    let t = g.mul(gamma[i], curv[i * pairs + lower_index(a, b)]);
                    acc = g.add(acc, t);
                }
                for i in 0..ns {
                    for j in 0..ns {
                        let yij = packed(&y_curv, i, j);
                        let t = g.mul(sens[i * nuc + a], yij);
                        let t = g.mul(t, sens[j * nuc + b]);
                        acc = g.add(acc, t);
                    }
                }
                c_move[lower_index(a, b)] = acc;
            }
        }
        for (e, c) in c_move.iter().enumerate() {
            h[e] = g.add(h[e], *c);
        }
        curv
    }
}
