//! The controller: its workspace, `new`/`reset`, and `solve` (simulate and linearise along
//! the nominal trajectory, condense, set the bounds, solve the QP, report).
//!
//! The condensing code comes from [`crate::condense`]'s graph, either unrolled over the
//! stages or as a loop whose body is one stage unrolled; both evaluate the same operations
//! in the same order.

use proc_macro2::TokenStream;
use quote::{format_ident, quote};

use super::code::{constant, straight_line};
use super::{ModelFunctions, type_name};
use crate::condense::{Condenser, Entry, Layout, Running, SoftRow, StageInputs, lower_index};
use crate::model::{Limit, Mode, Model, WarmStart};
use crate::symbolic::Id;

/// The instance size up to which the condensing is unrolled unless `unroll` says otherwise;
/// the size is `Np (ns^2 nuc + nuc^2 observed)`, the multiply-adds of the condensing.
///
/// Set from measurements on the two forms of two instances (`solve_loop` under callgrind,
/// see `benches/examples/solve_loop.rs`, and `cargo run --release -p mpc-regenerate --
/// --compile-times`): the unicycle (size 2,430) takes 32,800 instructions a step unrolled
/// against 36,300 looped (10% fewer) and compiles in 0.8 s against 0.5 s; the ASR tracker
/// (size 7,840) takes 2.33 million either way (its 88-variable QP dominates) and compiles in
/// 6.0 s against 1.7 s. Unrolling pays where the condensing is a large part of a step, which
/// is where the instance is small.
pub const UNROLL_THRESHOLD: usize = 5_000;

/// The controller's struct fields and its `impl` blocks.
pub struct Solver {
    /// Fields of the controller struct.
    pub fields: TokenStream,
    /// `impl` blocks.
    pub items: TokenStream,
}

/// The stage index an expression reads: a literal (unrolled) or the loop's `k`.
#[derive(Clone, Copy)]
enum Stage {
    At(usize),
    Loop,
}

impl quote::ToTokens for Stage {
    fn to_tokens(&self, tokens: &mut TokenStream) {
        match self {
            Stage::At(k) => k.to_tokens(tokens),
            Stage::Loop => format_ident!("k").to_tokens(tokens),
        }
    }
}

/// Where a placeholder of the condensing graph is read from at run time.
#[derive(Clone, Copy)]
enum Source {
    Ubar(usize),
    Uref(usize),
    Uprev(usize),
    Jac(Stage, usize),
    Obs(Stage, usize),
    ObsJac(Stage, usize),
    Ref(Stage, usize),
    Sens(usize, usize),
    /// The second-order sensitivities (state, packed pair), exact Hessian only.
    Curv(usize, usize),
    H(usize, usize),
    G(usize),
    Applies(usize),
    /// Penalty `j`'s clipped Hessian entry / gradient entry at a stage.
    PenH(Stage, usize, usize),
    PenG(Stage, usize, usize),
}

/// A condensing graph and where its placeholders come from.
struct Graph<'a> {
    c: Condenser<'a>,
    sources: Vec<Source>,
}

impl<'a> Graph<'a> {
    fn new(layout: &'a Layout) -> Self {
        let c = Condenser::new(layout);
        let sources = (0..layout.nuc).map(Source::Ubar).collect();
        Graph { c, sources }
    }

    fn input(&mut self, s: Source) -> Id {
        self.sources.push(s);
        self.c.graph.input()
    }

    fn entry(&mut self, e: &Entry, s: impl Fn(usize) -> Source) -> Id {
        match *e {
            Entry::Constant(v) => self.c.graph.constant(v),
            Entry::Variable(i) => self.input(s(i)),
        }
    }

    fn start(&mut self) -> Running {
        let nu = self.c.layout.nu;
        let uref: Vec<Id> = (0..nu).map(|i| self.input(Source::Uref(i))).collect();
        let uprev: Vec<Id> = (0..nu).map(|i| self.input(Source::Uprev(i))).collect();
        self.c.start(&uref, &uprev)
    }

    fn stage_inputs(
        &mut self,
        f: &ModelFunctions,
        stage: Stage,
        applies: Vec<Id>,
        terminal: bool,
    ) -> StageInputs {
        let l = self.c.layout;
        let dynamics = f
            .jacobian
            .0
            .iter()
            .map(|e| self.entry(e, |i| Source::Jac(stage, i)))
            .collect();
        let observed = (0..l.observed.len())
            .map(|o| self.input(Source::Obs(stage, o)))
            .collect();
        let observed_dx = f
            .observe_jacobian
            .0
            .iter()
            .map(|e| self.entry(e, |i| Source::ObsJac(stage, i)))
            .collect();
        let reference = (0..l.reference.len())
            .map(|c| self.input(Source::Ref(stage, c)))
            .collect();
        let nj = f.jacobian.1.len();
        let dynamics_hess = f
            .curvature
            .0
            .iter()
            .map(|e| self.entry(e, |i| Source::Jac(stage, nj + i)))
            .collect();
        let noj = f.observe_jacobian.1.len();
        let observed_hess = f
            .observe_curvature
            .0
            .iter()
            .map(|e| self.entry(e, |i| Source::ObsJac(stage, noj + i)))
            .collect();
        let penalties = f
            .penalties
            .iter()
            .enumerate()
            .map(|(j, pf)| {
                let na = pf.args.len();
                let hess = (0..na * (na + 1) / 2)
                    .map(|i| self.input(Source::PenH(stage, j, i)))
                    .collect();
                let grad = (0..na)
                    .map(|i| self.input(Source::PenG(stage, j, i)))
                    .collect();
                (pf.args.clone(), hess, grad)
            })
            .collect();
        StageInputs {
            dynamics,
            observed,
            observed_dx,
            reference,
            applies,
            terminal,
            penalties,
            dynamics_hess,
            observed_hess,
        }
    }

    /// The Rust expression of each placeholder.
    fn expression(&self, k: u32) -> TokenStream {
        let one = quote!(<T as ::mpc_runtime::Real>::ONE);
        let zero = quote!(<T as ::mpc_runtime::Real>::ZERO);
        let last = self.c.layout.nc - 1;
        match self.sources[k as usize] {
            Source::Ubar(c) => quote!(self.ubar[#c]),
            Source::Uref(i) => quote!(uref[#i]),
            Source::Uprev(i) => quote!(uprev[#i]),
            Source::Jac(s, i) => quote!(self.jac[#s][#i]),
            Source::Obs(s, i) => quote!(self.obs[#s][#i]),
            Source::ObsJac(s, i) => quote!(self.obs_jac[#s][#i]),
            Source::Ref(s, c) => quote!(reference.track[#s][#c]),
            Source::Sens(i, c) => quote!(self.sens[#i][#c]),
            Source::Curv(i, e) => quote!(self.curv[#i][#e]),
            Source::H(a, b) => quote!(self.hsum[#a][#b]),
            Source::G(a) => quote!(self.gsum[#a]),
            Source::Applies(j) => quote!(if k.min(#last) == #j { #one } else { #zero }),
            Source::PenH(s, j, i) => {
                let f = format_ident!("pen{}_h", j);
                quote!(self.#f[#s][#i])
            }
            Source::PenG(s, j, i) => {
                let f = format_ident!("pen{}_g", j);
                quote!(self.#f[#s][#i])
            }
        }
    }
}

/// A graph output and the statement storing it.
struct Store {
    id: Id,
    place: TokenStream,
    /// Also stored in the mirrored place (the Hessian's upper triangle).
    mirror: Option<TokenStream>,
}

/// The code computing `stores` from a graph: per-solve assignments of the non-constant
/// ones, and (for `init`) assignments of the constant ones.
fn emit_stores(
    graph: &Graph<'_>,
    stores: &[Store],
    prefix: &str,
) -> (TokenStream, TokenStream, usize) {
    let ty = quote!(T);
    let g = &graph.c.graph;
    let (constants, variables): (Vec<&Store>, Vec<&Store>) =
        stores.iter().partition(|s| g.as_constant(s.id).is_some());
    let ids: Vec<Id> = variables.iter().map(|s| s.id).collect();
    let input = |k: u32| graph.expression(k);
    let sl = straight_line(g, &ids, &ty, prefix, &input);
    let body = sl.body;
    let assign = variables.iter().zip(&sl.values).map(|(s, v)| {
        let place = &s.place;
        let mirror = s.mirror.as_ref().map(|m| quote!(#m = #v;));
        quote!(#place = #v; #mirror)
    });
    let per_solve = quote!({ #body #( #assign )* });
    let init = constants.iter().map(|s| {
        let v = constant(&ty, g.as_constant(s.id).unwrap_or(0.0));
        let place = &s.place;
        let mirror = s.mirror.as_ref().map(|m| quote!(#m = #v;));
        quote!(#place = #v; #mirror)
    });
    (per_solve, quote!(#( #init )*), sl.operations)
}

/// Stores for the Hessian's move block, the gradient's move part, the soft rows.
fn qp_stores(
    layout: &Layout,
    run: &Running,
    rows: &[(TokenStream, Vec<SoftRow>)],
    with_h: bool,
) -> Vec<Store> {
    let mut stores = Vec::new();
    if with_h {
        for a in 0..layout.nuc {
            for b in 0..=a {
                stores.push(Store {
                    id: run.h[lower_index(a, b)],
                    place: quote!(self.qp.h[#a][#b]),
                    mirror: (a != b).then(|| quote!(self.qp.h[#b][#a])),
                });
            }
        }
    }
    for (a, id) in run.g.iter().enumerate() {
        stores.push(Store {
            id: *id,
            place: quote!(self.qp.g[#a]),
            mirror: None,
        });
    }
    stores.extend(row_stores(layout, rows, with_h));
    stores
}

/// Stores for soft rows: `(row index expression, rows of that stage)`.
fn row_stores(layout: &Layout, rows: &[(TokenStream, Vec<SoftRow>)], coeffs: bool) -> Vec<Store> {
    let np = layout.np;
    let mut stores = Vec::new();
    for (k, stage_rows) in rows {
        for (s, row) in stage_rows.iter().enumerate() {
            let base = s * np;
            let r = quote!(#base + #k);
            if coeffs {
                for (c, id) in row.coeffs.iter().enumerate() {
                    stores.push(Store {
                        id: *id,
                        place: quote!(self.qp.a[#r][#c]),
                        mirror: None,
                    });
                }
            }
            stores.push(Store {
                id: row.offset,
                place: quote!(self.offset[#r]),
                mirror: None,
            });
        }
    }
    stores
}

/// The condensing code: (init of constants, per-solve code, operations, the constant
/// Hessian's move block for `qp` mode).
struct Condensing {
    init: TokenStream,
    per_solve: TokenStream,
    operations: usize,
    hessian: Option<Vec<Vec<f64>>>,
}

fn applies_constants(g: &mut Graph<'_>, k: usize) -> Vec<Id> {
    let l = g.c.layout;
    (0..l.nc)
        .map(|j| {
            g.c.graph
                .constant(if l.move_of(k) == j { 1.0 } else { 0.0 })
        })
        .collect()
}

/// All stages chained in one graph.
fn unrolled<'a>(
    layout: &'a Layout,
    f: &ModelFunctions,
) -> (Graph<'a>, Running, Vec<(TokenStream, Vec<SoftRow>)>) {
    let mut g = Graph::new(layout);
    let mut run = g.start();
    let mut rows = Vec::new();
    for k in 0..layout.np {
        let applies = applies_constants(&mut g, k);
        let input = g.stage_inputs(f, Stage::At(k), applies, k + 1 == layout.np);
        let (next, stage_rows) = g.c.stage(&input, &run);
        run = next;
        rows.push((quote!(#k), stage_rows));
    }
    (g, run, rows)
}

fn condensing(layout: &Layout, f: &ModelFunctions, qp_mode: bool, unroll: bool) -> Condensing {
    let mut init = TokenStream::new();
    let mut hessian = None;
    // Mode `qp`: the Hessian and the row coefficients are constants of the unrolled graph.
    if qp_mode || unroll {
        let (g, run, rows) = unrolled(layout, f);
        if qp_mode {
            let h = (0..layout.nuc)
                .map(|a| {
                    (0..layout.nuc)
                        .map(|b| {
                            let id = run.h[lower_index(a.max(b), a.min(b))];
                            g.c.graph.as_constant(id).unwrap_or(f64::NAN)
                        })
                        .collect()
                })
                .collect();
            hessian = Some(h);
        }
        let stores = qp_stores(layout, &run, &rows, true);
        let (per_solve, constants, operations) = emit_stores(&g, &stores, "c");
        init.extend(constants);
        if unroll {
            return Condensing {
                init,
                per_solve,
                operations,
                hessian,
            };
        }
    }
    // A loop over the stages, the body one stage unrolled; the last stage adds the terminal
    // terms, so it has its own body.
    let (nuc, ns, np) = (layout.nuc, layout.ns, layout.np);
    let pairs = layout.move_pairs();
    let mut start = Graph::new(layout);
    let run0 = start.start();
    let mut stores = Vec::new();
    if !qp_mode {
        for a in 0..nuc {
            for b in 0..=a {
                stores.push(Store {
                    id: run0.h[lower_index(a, b)],
                    place: quote!(self.hsum[#a][#b]),
                    mirror: None,
                });
            }
        }
    }
    for (a, id) in run0.g.iter().enumerate() {
        stores.push(Store {
            id: *id,
            place: quote!(self.gsum[#a]),
            mirror: None,
        });
    }
    let (start_code, start_init, mut operations) = emit_stores(&start, &stores, "c");
    // Constants of the start go to the per-solve code too: the sums are overwritten.
    let start_init = start_init;
    let body = |terminal: bool| {
        let mut g = Graph::new(layout);
        let zero = g.c.graph.constant(0.0);
        let sens = (0..ns * nuc)
            .map(|x| g.input(Source::Sens(x / nuc, x % nuc)))
            .collect();
        let mut h = vec![zero; nuc * (nuc + 1) / 2];
        if !qp_mode {
            for a in 0..nuc {
                for b in 0..=a {
                    h[lower_index(a, b)] = g.input(Source::H(a, b));
                }
            }
        }
        let grad = (0..nuc).map(|a| g.input(Source::G(a))).collect();
        let curv = (0..ns * pairs)
            .filter(|_| layout.exact_hessian)
            .map(|x| g.input(Source::Curv(x / pairs, x % pairs)))
            .collect();
        let applies = (0..layout.nc)
            .map(|j| g.input(Source::Applies(j)))
            .collect();
        let input = g.stage_inputs(f, Stage::Loop, applies, terminal);
        let run = Running {
            sens,
            h,
            g: grad,
            curv,
        };
        let (next, rows) = g.c.stage(&input, &run);
        let mut stores = Vec::new();
        for (x, id) in next.sens.iter().enumerate() {
            let (i, c) = (x / nuc, x % nuc);
            stores.push(Store {
                id: *id,
                place: quote!(self.sens[#i][#c]),
                mirror: None,
            });
        }
        for (x, id) in next.curv.iter().enumerate() {
            let (i, e) = (x / pairs, x % pairs);
            stores.push(Store {
                id: *id,
                place: quote!(self.curv[#i][#e]),
                mirror: None,
            });
        }
        if !qp_mode {
            for a in 0..nuc {
                for b in 0..=a {
                    stores.push(Store {
                        id: next.h[lower_index(a, b)],
                        place: quote!(self.hsum[#a][#b]),
                        mirror: None,
                    });
                }
            }
        }
        for (a, id) in next.g.iter().enumerate() {
            stores.push(Store {
                id: *id,
                place: quote!(self.gsum[#a]),
                mirror: None,
            });
        }
        stores.extend(row_stores(layout, &[(quote!(k), rows)], !qp_mode));
        // Constant stores are per-solve too: the loop writes every stage.
        let (code, constants, ops) = emit_stores(&g, &stores, "c");
        (quote!({ #code #constants }), ops)
    };
    let (stage, stage_ops) = body(false);
    let (last, last_ops) = body(true);
    operations += stage_ops * (np - 1) + last_ops;
    let zero = quote!(<T as ::mpc_runtime::Real>::ZERO);
    let last_k = np - 1;
    let copy_h = (!qp_mode).then(|| {
        quote! {
            for a in 0..#nuc {
                for b in 0..=a {
                    self.qp.h[a][b] = self.hsum[a][b];
                    self.qp.h[b][a] = self.hsum[a][b];
                }
            }
        }
    });
    let reset_curv = layout
        .exact_hessian
        .then(|| quote!(self.curv = [[#zero; #pairs]; #ns];));
    let per_solve = quote! {
        #start_code
        #start_init
        self.sens = [[#zero; #nuc]; #ns];
        #reset_curv
        for k in 0..#last_k #stage
        {
            let k: usize = #last_k;
            #last
        }
        #copy_h
        for a in 0..#nuc {
            self.qp.g[a] = self.gsum[a];
        }
    };
    Condensing {
        init,
        per_solve,
        operations,
        hessian,
    }
}

/// Rows of `L^-1` for `H = L L'` (Cholesky), or `None` when `H` is not positive definite.
fn inverse_factor(h: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
    let n = h.len();
    let m = nalgebra::DMatrix::from_fn(n, n, |i, j| h[i][j]);
    let chol = m.cholesky()?;
    let l = chol.l();
    let l_inv = l.solve_lower_triangular(&nalgebra::DMatrix::identity(n, n))?;
    if l_inv.iter().any(|x| !x.is_finite()) {
        return None;
    }
    Some(
        (0..n)
            .map(|i| (0..n).map(|j| l_inv[(i, j)]).collect())
            .collect(),
    )
}

/// The name of run-time array `k` (among the arrays): its field in the params record.
fn array_name(model: &Model, k: usize) -> syn::Ident {
    model.arrays().nth(k).expect("validated array").0.clone()
}

/// The entries a penalty sums over at a stage: its array's in use, or one empty entry.
fn penalty_entries(model: &Model, pf: &super::PenaltyFunction) -> TokenStream {
    match &pf.array {
        Some((k, _)) => {
            let field = array_name(model, *k);
            quote!(params.#field.as_slice().iter().map(|e| e.to_array()))
        }
        None => quote!(::core::iter::once([<T as ::mpc_runtime::Real>::ZERO; 0])),
    }
}

fn limit_expr(l: &Limit) -> Option<TokenStream> {
    match *l {
        Limit::None => None,
        Limit::Constant(v) => Some(constant(&quote!(T), v)),
        Limit::Runtime { index, negated } => Some(if negated {
            quote!(-p[#index])
        } else {
            quote!(p[#index])
        }),
    }
}

/// The controller's fields and methods.
pub fn solver(model: &Model, layout: &Layout, f: &ModelFunctions) -> syn::Result<Solver> {
    let name = &model.name;
    let qp_mode = model.mode == Mode::Qp;
    let (ns, nu, nc, np) = (layout.ns, layout.nu, layout.nc, layout.np);
    let (nuc, n, m) = (layout.nuc, layout.n(), layout.m());
    let nj = f.linearize_entries();
    let no = layout.observed.len();
    let noj = f.observe_entries();
    let nsoft = layout.slacks();
    let np1 = np + 1;
    let size = np * (ns * ns * nuc + nuc * nuc * no.max(1));
    let unroll = model.unroll.unwrap_or(size <= UNROLL_THRESHOLD);
    let cond = condensing(layout, f, qp_mode, unroll);

    let real = quote!(::mpc_runtime::Real);
    let rt = quote!(::mpc_runtime);
    let zero = quote!(<T as #real>::ZERO);
    let inf = quote!(<T as #real>::INFINITY);

    // Constants of the QP set once: slack weights and bounds, the rows' slack and increment
    // coefficients, and whatever the condensing found constant.
    let mut init = cond.init.clone();
    for (s, side) in layout.soft.iter().enumerate() {
        let l1 = constant(&quote!(T), side.weight);
        let l2 = constant(
            &quote!(T),
            2.0 * side.weight * mpc_runtime::mpc::SOFT_L2_PER_L1,
        );
        let sign = constant(&quote!(T), if side.upper { -1.0 } else { 1.0 });
        let base = s * np;
        init.extend(quote! {
            for k in 0..#np {
                let (v, r) = (#nuc + #base + k, #base + k);
                self.qp.h[v][v] = #l2;
                self.qp.g[v] = #l1;
                self.qp.lb[v] = #zero;
                self.qp.a[r][v] = #sign;
            }
        });
    }
    for (t, (i, _, _)) in layout.rate.iter().enumerate() {
        let rows = layout.slacks();
        let nrate = layout.rate.len();
        init.extend(quote! {
            for j in 1..#nc {
                let r = #rows + (j - 1) * #nrate + #t;
                self.qp.a[r][j * #nu + #i] = <T as #real>::ONE;
                self.qp.a[r][(j - 1) * #nu + #i] = -<T as #real>::ONE;
            }
        });
    }

    // With soft bounds, the solver that tries their rows without the slacks first.
    let solver_type = if nsoft > 0 {
        quote!(#rt::qp::SoftQpSolver<T, #n, #nuc, #m>)
    } else {
        quote!(#rt::qp::DenseQpSolver<T, #n, #m>)
    };

    // The constant factor of mode `qp`.
    let (factor_field, factor_init, factor_const, qp_solve) = match &cond.hessian {
        Some(hm) => {
            let mut h = vec![vec![0.0; n]; n];
            for a in 0..nuc {
                for b in 0..nuc {
                    h[a][b] = hm[a][b];
                }
            }
            for (s, side) in layout.soft.iter().enumerate() {
                for k in 0..np {
                    let v = nuc + s * np + k;
                    h[v][v] = 2.0 * side.weight * mpc_runtime::mpc::SOFT_L2_PER_L1;
                }
            }
            let Some(l_inv) = inverse_factor(&h) else {
                return Err(syn::Error::new(
                    model.mode_span,
                    "the condensed QP Hessian is not positive definite, so the minimiser is not \
                     unique: give every input a weight (`input weight ...;`) or track enough \
                     quantities",
                ));
            };
            let rows = l_inv.iter().map(|r| quote!([ #( #r ),* ]));
            (
                quote!(factor: #rt::qp::QpFactor<T, #n>,),
                quote!(factor: #rt::__private::factor_from_rows_of_l_inv(
                    #name::FACTOR.map(|row| row.map(<T as #real>::from_f64))
                ),),
                quote! {
                    /// Rows of `L^-1` for the constant condensed Hessian `H = L L'`.
                    #[allow(clippy::all)]
                    const FACTOR: [[f64; #n]; #n] = [ #( #rows ),* ];
                },
                quote!(self.solver.solve_factored(&self.qp, &self.factor, #rt::qp::Start::Previous)),
            )
        }
        None => (
            TokenStream::new(),
            TokenStream::new(),
            TokenStream::new(),
            quote!(self.solver.solve(&self.qp, #rt::qp::Start::Previous)),
        ),
    };

    // Simulation (and linearisation) along the nominal moves, with the penalties' clipped
    // Hessians and gradients summed over their arrays' entries at each predicted state.
    let simulate = if qp_mode {
        quote!(let next = #name::step(&self.xbar[k], &u, &p);)
    } else {
        quote! {
            let (next, jac) = #name::linearize(&self.xbar[k], &u, &p);
            finite_model = finite_model & finite(&jac);
            self.jac[k] = jac;
        }
    };
    let mut penalty_fields = TokenStream::new();
    let mut penalty_init = TokenStream::new();
    let mut penalty_stage = TokenStream::new();
    let mut penalty_cost = TokenStream::new();
    for (j, pf) in f.penalties.iter().enumerate() {
        let (fh, fg) = (format_ident!("pen{}_h", j), format_ident!("pen{}_g", j));
        let fname = format_ident!("penalty{}", j);
        let na = pf.args.len();
        let nh = na * (na + 1) / 2;
        penalty_fields.extend(quote!(#fh: [[T; #nh]; #np], #fg: [[T; #na]; #np],));
        penalty_init.extend(quote!(#fh: [[#zero; #nh]; #np], #fg: [[#zero; #na]; #np],));
        let entries = penalty_entries(model, pf);
        // The exact Hessian takes the penalty's own; Gauss-Newton its semidefinite part.
        let clip = (!layout.exact_hessian)
            .then(|| quote!(let hess = #rt::__private::clip_psd::<T, #na, #nh>(&hess);));
        penalty_stage.extend(quote! {
            let mut h = [#zero; #nh];
            let mut g = [#zero; #na];
            for e in #entries {
                let (value, grad, hess) = #name::#fname(&next, &p, &e);
                cost += value;
                #clip
                for i in 0..#nh { h[i] += hess[i]; }
                for i in 0..#na { g[i] += grad[i]; }
            }
            finite_model = finite_model & finite(&h) & finite(&g);
            self.#fh[k] = h;
            self.#fg[k] = g;
        });
        let vname = format_ident!("penalty{}_value", j);
        penalty_cost.extend(quote! {
            for e in #entries {
                cost += #name::#vname(&x, &p, &e);
            }
        });
    }
    // The penalties' operations, one entry each, in one of their functions.
    let penalties_ops = |code: fn(&super::PenaltyFunction) -> &super::code::StraightLine| {
        f.penalties
            .iter()
            .map(|pf| code(pf).operations)
            .sum::<usize>()
    };
    let penalty_ops = penalties_ops(|pf| &pf.code);
    let per_stage_model_ops = if qp_mode {
        f.step.operations
    } else {
        f.linearize.operations
    } + f.observe.operations
        + penalty_ops;

    // Bounds.
    let mut bounds = TokenStream::new();
    for (i, lo, hi) in &layout.input_bounds {
        if let Some(lo) = limit_expr(lo) {
            bounds.extend(quote!(lo[#i] = #real::max(lo[#i], #lo);));
        }
        if let Some(hi) = limit_expr(hi) {
            bounds.extend(quote!(hi[#i] = #real::min(hi[#i], #hi);));
        }
    }
    bounds.extend(quote! {
        for j in 0..#nc {
            for i in 0..#nu {
                self.qp.lb[j * #nu + i] = lo[i];
                self.qp.ub[j * #nu + i] = hi[i];
            }
        }
    });
    for (t, (i, lo, hi)) in layout.rate.iter().enumerate() {
        let nrate = layout.rate.len();
        if let Some(lo) = limit_expr(lo) {
            bounds.extend(quote! {
                self.qp.lb[#i] = #real::max(self.qp.lb[#i], uprev[#i] + #lo);
                for j in 1..#nc { self.qp.lba[#nsoft + (j - 1) * #nrate + #t] = #lo; }
            });
        }
        if let Some(hi) = limit_expr(hi) {
            bounds.extend(quote! {
                self.qp.ub[#i] = #real::min(self.qp.ub[#i], uprev[#i] + #hi);
                for j in 1..#nc { self.qp.uba[#nsoft + (j - 1) * #nrate + #t] = #hi; }
            });
        }
    }
    for (s, side) in layout.soft.iter().enumerate() {
        let base = s * np;
        let Some(limit) = limit_expr(&side.limit) else {
            continue;
        };
        let set = if side.upper {
            quote!(self.qp.uba[r] = #limit - self.offset[r];)
        } else {
            quote!(self.qp.lba[r] = #limit - self.offset[r];)
        };
        bounds.extend(quote! {
            for k in 0..#np {
                let r = #base + k;
                #set
            }
        });
    }

    // The objective of the moves, the model simulated: what the SQP's line search
    // decreases and what the QP models at its linearisation point; beside each term, its
    // derivative in the observed quantities (`dy`, for the adjoint gradient).
    let mut stage_cost = TokenStream::new();
    let mut adjoint_cost = TokenStream::new();
    let term = |t: &crate::condense::Term| {
        let (o, c) = (t.observed, t.column);
        let (w, w2) = (
            constant(&quote!(T), t.weight),
            constant(&quote!(T), 2.0 * t.weight),
        );
        (
            quote! {
                let e = obs[#o] - reference.track[k][#c];
                cost += #w * e * e;
            },
            quote!(dy[#o] += #w2 * (obs[#o] - reference.track[k][#c]);),
        )
    };
    for t in &layout.track {
        let (value, derivative) = term(t);
        stage_cost.extend(value);
        adjoint_cost.extend(derivative);
    }
    let (terminal_cost, terminal_grad): (TokenStream, TokenStream) =
        layout.terminal.iter().map(term).unzip();
    for side in &layout.soft {
        let o = side.observed;
        let Some(limit) = limit_expr(&side.limit) else {
            continue;
        };
        let (viol, sign) = if side.upper {
            (quote!(obs[#o] - #limit), quote!(<T as #real>::ONE))
        } else {
            (quote!(#limit - obs[#o]), quote!(-<T as #real>::ONE))
        };
        let (w, rho) = (
            constant(&quote!(T), side.weight),
            constant(&quote!(T), side.weight * mpc_runtime::mpc::SOFT_L2_PER_L1),
        );
        let rho2 = constant(
            &quote!(T),
            2.0 * side.weight * mpc_runtime::mpc::SOFT_L2_PER_L1,
        );
        stage_cost.extend(quote! {
            let v = #viol;
            if v > #zero {
                cost += #w * v + #rho * v * v;
            }
        });
        adjoint_cost.extend(quote! {
            let v = #viol;
            if v > #zero {
                dy[#o] += #sign * (#w + #rho2 * v);
            }
        });
    }
    let move_gradient: TokenStream = (0..nu)
        .map(|i| {
            let (r2, w2) = (
                constant(&quote!(T), 2.0 * layout.input_weight[i]),
                constant(&quote!(T), 2.0 * layout.rate_weight[i]),
            );
            quote! {
                for j in 0..#nc {
                    let previous = if j == 0 { uprev[#i] } else { moves[j - 1][#i] };
                    grad[j * #nu + #i] += #r2 * (moves[j][#i] - uref[#i]) + #w2 * (moves[j][#i] - previous);
                    if j > 0 {
                        grad[(j - 1) * #nu + #i] -= #w2 * (moves[j][#i] - previous);
                    }
                }
            }
        })
        .collect();
    let move_cost: TokenStream = (0..nu)
        .map(|i| {
            let (r, w) = (
                constant(&quote!(T), layout.input_weight[i]),
                constant(&quote!(T), layout.rate_weight[i]),
            );
            quote! {
                for j in 0..#nc {
                    let e = moves[j][#i] - uref[#i];
                    let d = moves[j][#i] - if j == 0 { uprev[#i] } else { moves[j - 1][#i] };
                    cost += #r * e * e + #w * d * d;
                }
            }
        })
        .collect();

    // The objective's gradient by the adjoint: a forward pass storing the Jacobians, then
    // `lambda = d cost / d x_{k+1}` swept back (`lambda_k = A_k' lambda_{k+1}` plus stage
    // k's cost gradient), each stage's `B_k' lambda` added to the move it applies.
    let entry_expr = |e: &Entry, place: &dyn Fn(usize) -> TokenStream| match *e {
        Entry::Constant(v) => constant(&quote!(T), v),
        Entry::Variable(i) => place(i),
    };
    let jac_at = |i: usize| quote!(self.jac[k][#i]);
    let obs_jac_at = |i: usize| quote!(self.obs_jac[k][#i]);
    let a_rows = (0..ns).map(|i| {
        let row = (0..ns).map(|j| entry_expr(&f.jacobian.0[i * ns + j], &jac_at));
        quote!([ #( #row ),* ])
    });
    let b_rows = (0..ns).map(|i| {
        let row = (0..nu).map(|j| entry_expr(&f.jacobian.0[ns * ns + i * nu + j], &jac_at));
        quote!([ #( #row ),* ])
    });
    let c_rows = (0..no).map(|o| {
        let row = (0..ns).map(|i| entry_expr(&f.observe_jacobian.0[o * ns + i], &obs_jac_at));
        quote!([ #( #row ),* ])
    });
    let mut adjoint_penalties = TokenStream::new();
    let mut adjoint_penalty_stage = TokenStream::new();
    for (j, pf) in f.penalties.iter().enumerate() {
        let fg = format_ident!("pen{}_g", j);
        let gname = format_ident!("penalty{}_gradient", j);
        let na = pf.args.len();
        let entries = penalty_entries(model, pf);
        adjoint_penalty_stage.extend(quote! {
            let mut g = [#zero; #na];
            for e in #entries {
                let (value, grad) = #name::#gname(&next, &p, &e);
                cost += value;
                for i in 0..#na { g[i] += grad[i]; }
            }
            finite_model = finite_model & finite(&g);
            self.#fg[k] = g;
        });
        let args = &pf.args;
        adjoint_penalties.extend(quote! {
            for (i, s) in [ #( #args ),* ].iter().enumerate() {
                lambda[*s] += self.#fg[k][i];
            }
        });
    }

    // The increment limits from the previous move (the first move's are in its box).
    let increment_window: TokenStream = layout
        .rate
        .iter()
        .map(|(r, lo, hi)| {
            let lo =
                limit_expr(lo).map(|l| quote!(lo = #real::max(lo, self.moves[j - 1][i] + #l);));
            let hi =
                limit_expr(hi).map(|h| quote!(hi = #real::min(hi, self.moves[j - 1][i] + #h);));
            quote! {
                if j > 0 && i == #r {
                    #lo
                    #hi
                }
            }
        })
        .collect();
    let state = type_name(model, "State");
    let input = type_name(model, "Input");
    let params = type_name(model, "Params");
    let reference = type_name(model, "Reference");
    let step = type_name(model, "Step");
    let condense = &cond.per_solve;
    let generated_ops = np * per_stage_model_ops + cond.operations + 2 * nuc * nuc;
    // The adjoint gradient: the forward pass with the step's Jacobians and the penalties'
    // gradients, and the backward sweep (counted dense: the Jacobians' transposes times the
    // costate, the observed quantities' weighted errors), then the moves' terms.
    let nobs = layout.observed.len();
    let gradient_ops = np
        * (f.linearize.operations
            + f.observe.operations
            + penalties_ops(|pf| &pf.gradient)
            + 2 * (ns * ns + ns * nu + nobs * ns + nobs))
        + 8 * nuc;
    let objective_ops = np
        * (f.step.operations + f.observed.operations + penalties_ops(|pf| &pf.value) + 3 * nobs)
        + 6 * nuc;
    let last_move = nc - 1;
    let loop_note = if unroll {
        "unrolled"
    } else {
        "looped over the stages"
    };
    let (max_iter, tol, line_search) = match model.mode {
        Mode::Sqp { max_iter, tol } => (max_iter, tol, true),
        _ => (1, 0.0, false),
    };
    // Without soft rows, the KKT residual at a point needs only the objective's gradient
    // there (the box and the increment rows do not move with the linearisation): after a
    // step short enough for the Newton model to have been accurate, the SQP checks that
    // first, by the adjoint, and if the point is not optimal yet takes one more QP on the
    // same Hessian with that gradient. "Short": at most 100 sqrt(tol) relative, measured on
    // the re-planner's benchmark solves (callgrind, `solve_loop replanner`, instructions a
    // solve): 18,800 with 10 sqrt(tol), 17,400 with 100, 17,800 with 1,000 and checking
    // always (from the shifted moves, before the reused Hessian, 100 was also the best).
    let gradient_first_step = constant(&quote!(T), 100.0 * tol.sqrt());
    let gradient_first = (nsoft == 0 && line_search).then(|| {
        let tol = constant(&quote!(T), tol);
        quote! {
            let step_size = (0..#nuc).fold(#zero, |m, c| #real::max(m, #real::abs(self.z[c] - start[c])));
            let scale = (0..#nuc).fold(<T as #real>::ONE, |m, c| #real::max(m, #real::abs(start[c])));
            if step_size <= #gradient_first_step * scale {
                let trial: [T; #nuc] = ::core::array::from_fn(|c| self.z[c]);
                operations += #name::GRADIENT_OPERATIONS;
                if let Ok((f, grad)) = self.value_and_gradient(state, &to_moves(&trial), reference, params) {
                    if enough(f, <T as #real>::ONE) {
                        let r = self.kkt_residual_with(&grad, &trial, &self.y_bounds, &self.y_rows);
                        if r <= #tol || !hessian_reused {
                            self.ubar = trial;
                            merit = f;
                            step_length = <T as #real>::ONE;
                            kkt = r;
                            if r <= #tol {
                                converged = true;
                                break;
                            }
                            // Not optimal yet, but the step was short: the next QP keeps this
                            // Hessian and takes the gradient here, a gradient pass instead of
                            // a linearisation (once per linearisation: the Newton step on a
                            // Hessian one short step old converges nearly as fast).
                            let hz = self.qp.hessian_times(&trial);
                            for c in 0..#nuc {
                                self.qp.g[c] = grad[c] - hz[c];
                            }
                            hessian_reused = true;
                            continue;
                        }
                    }
                }
            }
        }
    });
    // Only the gradient-first check reuses a Hessian.
    // Right after that step the loop's own KKT check would repeat the one that sent it on.
    let (reuse_declare, reuse_reset, reuse_checked) = if gradient_first.is_some() {
        (
            quote! {
                // Whether the QP's Hessian has already served a step since its linearisation.
                let mut hessian_reused = false;
            },
            quote!(hessian_reused = false;),
            quote!(&&!hessian_reused),
        )
    } else {
        (TokenStream::new(), TokenStream::new(), TokenStream::new())
    };
    let tol = constant(&quote!(T), tol);
    let warm_start = super::warm_start(model);
    let (nominal, taken) = match model.warm_start {
        WarmStart::Shift => (
            "the previous moves shifted by one stage",
            "shifted by one stage",
        ),
        WarmStart::Previous => ("the previous moves as they were", "as they were"),
    };
    let moves_doc = "The moves of the last successful solve.";
    let (start_doc, set_moves_doc) = if model.mode == Mode::Qp {
        (
            "The moves the next solve would start from (a linear model's solve does not use \
             them): the last answer's, or what [`Self::set_moves`] set."
                .to_string(),
            "Sets the moves the next solve starts from (a linear model's solve does not use \
             them)."
                .to_string(),
        )
    } else {
        (
            format!(
                "The moves the next solve starts from: the last answer's moves {taken}, or \
                 exactly what [`Self::set_moves`] set since."
            ),
            "Sets exactly the moves the next solve starts from (its nominal moves: the \
             linearisation point, or the SQP's first iterate)."
                .to_string(),
        )
    };
    let how = match model.mode {
        Mode::Qp => "solves the QP of the linear model exactly".to_string(),
        Mode::Ltv | Mode::Rti => format!(
            "linearises the model along the trajectory simulated under {nominal}, condenses and solves one QP, and takes its answer (one real-time iteration)"
        ),
        Mode::Sqp { max_iter, .. } => format!(
            "runs up to {max_iter} SQP iterations from {nominal}: each linearises along the current moves ({}), solves the condensed QP, and backtracks along its step until the objective decreases enough; it stops when the scaled KKT residual is below the tolerance",
            if layout.exact_hessian {
                "the exact Hessian of the objective in the moves, the model's curvature carried by second-order sensitivities, its eigenvalues floored so the QP stays convex"
            } else {
                "Gauss-Newton Hessian for the squares, clipped Hessians for the penalties"
            }
        ),
    };
    let solve_doc = format!(
        "Solves one step: {how}. The condensing is {loop_note}; each QP starts warm from the \
         previous working set. Allocates nothing and never panics: an unusable argument or \
         outcome is an `Err`, and leaves the controller as it was."
    );
    let (offset_field, offset_init) = if nsoft > 0 {
        (
            quote!(offset: [T; #nsoft],),
            quote!(offset: [#zero; #nsoft],),
        )
    } else {
        (TokenStream::new(), TokenStream::new())
    };
    let pairs = layout.move_pairs();
    let (looped_fields, looped_init) = if unroll {
        (TokenStream::new(), TokenStream::new())
    } else if layout.exact_hessian {
        (
            quote!(sens: [[T; #nuc]; #ns], hsum: [[T; #nuc]; #nuc], gsum: [T; #nuc], curv: [[T; #pairs]; #ns],),
            quote!(sens: [[#zero; #nuc]; #ns], hsum: [[#zero; #nuc]; #nuc], gsum: [#zero; #nuc], curv: [[#zero; #pairs]; #ns],),
        )
    } else {
        (
            quote!(sens: [[T; #nuc]; #ns], hsum: [[T; #nuc]; #nuc], gsum: [T; #nuc],),
            quote!(sens: [[#zero; #nuc]; #ns], hsum: [[#zero; #nuc]; #nuc], gsum: [#zero; #nuc],),
        )
    };
    // The exact Hessian's condensed move block, made positive definite: where it is
    // indefinite, the condensing runs again on the
    // Gauss-Newton terms: the model's curvature entries zeroed, each stage's penalty Hessian
    // clipped to its semidefinite part. A floored indefinite block gives steps the line
    // search cuts to little progress: on `ObstacleUnicycleExact` against the witness, 17 of
    // 200 cases stopped at the 200-iteration cap without this and 1 with it (mean
    // iterations 17.1 and 11.7; Gauss-Newton alone 23.2).
    let condense_step = if layout.exact_hessian {
        let (jac_from, obs_from) = (f.jacobian.1.len(), f.observe_jacobian.1.len());
        let clip: TokenStream = f
            .penalties
            .iter()
            .enumerate()
            .map(|(j, pf)| {
                let fh = format_ident!("pen{}_h", j);
                let na = pf.args.len();
                let nh = na * (na + 1) / 2;
                quote!(self.#fh[k] = #rt::__private::clip_psd::<T, #na, #nh>(&self.#fh[k]);)
            })
            .collect();
        quote! {
            let mut gauss_newton = false;
            loop {
                #condense
                if gauss_newton || !#rt::__private::indefinite_block::<T, #n, #nuc>(&self.qp.h) {
                    break;
                }
                gauss_newton = true;
                for k in 0..#np {
                    for i in #jac_from..#nj {
                        self.jac[k][i] = #zero;
                    }
                    for i in #obs_from..#noj {
                        self.obs_jac[k][i] = #zero;
                    }
                    #clip
                }
            }
            // Positive definite unless the Gauss-Newton terms replaced it: only those can
            // still have an eigenvalue below the floor.
            if gauss_newton {
                #rt::__private::convexify_block::<T, #n, #nuc, #pairs>(&mut self.qp.h);
            }
        }
    } else {
        quote!(#condense)
    };
    let fields = quote! {
        qp: #rt::qp::QpProblem<T, #n, #m>,
        solver: #solver_type,
        #factor_field
        moves: [[T; #nu]; #nc],
        start: [[T; #nu]; #nc],
        ubar: [T; #nuc],
        xbar: [[T; #ns]; #np1],
        jac: [[T; #nj]; #np],
        obs: [[T; #no]; #np],
        obs_jac: [[T; #noj]; #np],
        #penalty_fields
        #offset_field
        #looped_fields
        z: [T; #n],
        y_bounds: [T; #n],
        y_rows: [T; #m],
    };
    let nominal_slacks = if nsoft > 0 {
        quote! {
            for r in 0..#nsoft {
                let mut v = #zero;
                for c in 0..#nuc {
                    v += self.qp.a[r][c] * self.ubar[c];
                }
                let s = if #real::is_finite(self.qp.uba[r]) { v - self.qp.uba[r] } else { self.qp.lba[r] - v };
                z[#nuc + r] = #real::max(s, #zero);
            }
        }
    } else {
        TokenStream::new()
    };
    let items = quote! {
        impl #name {
            /// A controller in `f64` (`Default` gives any precision, e.g. `f32`).
            pub fn new() -> Self {
                Self::default()
            }

            /// Arithmetic operations of one linearisation (simulation, Jacobians, penalty
            /// derivatives, condensing), counted in the macro (a penalty over an array for
            /// one entry).
            pub const GENERATED_OPERATIONS: usize = #generated_ops;

            /// Arithmetic operations of one adjoint gradient with the objective (the
            /// backward sweep counted dense), as [`Self::GENERATED_OPERATIONS`].
            pub const GRADIENT_OPERATIONS: usize = #gradient_ops;

            /// Arithmetic operations of one objective, as [`Self::GENERATED_OPERATIONS`].
            pub const OBJECTIVE_OPERATIONS: usize = #objective_ops;

            /// Whether the condensing code is unrolled over the stages (else a loop).
            pub const UNROLLED: bool = #unroll;

            #factor_const
        }

        impl<T: #real + #rt::Scalar> Default for #name<T> {
            fn default() -> Self {
                let mut c = Self {
                    qp: #rt::qp::QpProblem::unconstrained(),
                    solver: ::core::default::Default::default(),
                    #factor_init
                    moves: [[#zero; #nu]; #nc],
                    start: [[#zero; #nu]; #nc],
                    ubar: [#zero; #nuc],
                    xbar: [[#zero; #ns]; #np1],
                    jac: [[#zero; #nj]; #np],
                    obs: [[#zero; #no]; #np],
                    obs_jac: [[#zero; #noj]; #np],
                    #penalty_init
                    #offset_init
                    #looped_init
                    z: [#zero; #n],
                    y_bounds: [#zero; #n],
                    y_rows: [#zero; #m],
                };
                c.init();
                c
            }
        }

        impl<T: #real + #rt::Scalar> #name<T> {
            #[allow(clippy::all)]
            fn init(&mut self) {
                #init
            }

            /// Forgets the previous solution: the next solve starts cold, from zero moves.
            pub fn reset(&mut self) {
                self.moves = [[#zero; #nu]; #nc];
                self.start = [[#zero; #nu]; #nc];
                self.solver.reset();
            }

            #[doc = #moves_doc]
            pub fn moves(&self) -> [#input<T>; #nc] {
                self.moves.map(#input::from_array)
            }

            #[doc = #start_doc]
            pub fn start_moves(&self) -> [#input<T>; #nc] {
                self.start.map(#input::from_array)
            }

            #[doc = #set_moves_doc]
            pub fn set_moves(&mut self, moves: &[#input<T>; #nc]) {
                self.start = moves.map(|m| m.to_array());
            }

            /// The QP of the last linearisation (the tests compare it with the witness's); after
            /// an SQP step on a reused Hessian, that Hessian with the gradient where it ended.
            pub fn qp(&self) -> &#rt::qp::QpProblem<T, #n, #m> {
                &self.qp
            }

            /// The QP a solve would build at `moves`: the model linearised and condensed along
            /// them, in the moves themselves (to inspect the local model; the SQP's last QP is
            /// at the iterate before its answer when it stopped on the gradient alone).
            /// Changes the linearisation, not the moves or the warm start.
            pub fn qp_at(&mut self, state: &#state<T>, moves: &[[T; #nu]; #nc], reference: &#reference<T>, params: &#params<T>) -> Result<&#rt::qp::QpProblem<T, #n, #m>, #rt::mpc::SolveError> {
                Self::check(state, reference, params)?;
                self.ubar.copy_from_slice(moves.as_flattened());
                self.linearize_at(state, reference, params)?;
                Ok(&self.qp)
            }

            /// `Err` for a non-finite argument.
            fn check(state: &#state<T>, reference: &#reference<T>, params: &#params<T>) -> Result<(), #rt::mpc::SolveError> {
                use #rt::mpc::{Argument, SolveError};
                let finite = |v: &[T]| v.iter().all(|x| #real::is_finite(*x));
                if !finite(&state.to_array()) {
                    return Err(SolveError::NonFinite(Argument::State));
                }
                if !reference.track.iter().all(|r| finite(r)) || !finite(&reference.input.to_array()) {
                    return Err(SolveError::NonFinite(Argument::Reference));
                }
                if !finite(&reference.previous_input.to_array()) {
                    return Err(SolveError::NonFinite(Argument::PreviousInput));
                }
                if !params.is_finite() {
                    return Err(SolveError::NonFinite(Argument::Params));
                }
                Ok(())
            }

            /// Simulates and linearises the model along the nominal moves `self.ubar`,
            /// evaluates the penalties, condenses, and sets the QP's bounds; returns the
            /// objective of the nominal moves, [`Self::objective`]'s sums in its order, from
            /// the values the linearisation computes anyway (the SQP's line search needs no
            /// other pass at a point it linearises).
            #[allow(clippy::all, unused_variables, unused_mut)]
            fn linearize_at(&mut self, state: &#state<T>, reference: &#reference<T>, params: &#params<T>) -> Result<T, #rt::mpc::SolveError> {
                let finite = |v: &[T]| v.iter().fold(true, |ok, x| ok & #real::is_finite(*x));
                let p = params.scalars();
                let uref = reference.input.to_array();
                let uprev = reference.previous_input.to_array();
                let mut cost = #zero;
                // Checked as the values are made (the state, by `check`).
                let mut finite_model = true;
                self.xbar[0] = state.to_array();
                for k in 0..#np {
                    let m = k.min(#last_move);
                    let u: [T; #nu] = ::core::array::from_fn(|i| self.ubar[m * #nu + i]);
                    #simulate
                    let (obs, obs_jac) = #name::observe(&next, &p);
                    finite_model = finite_model & finite(&next) & finite(&obs) & finite(&obs_jac);
                    #stage_cost
                    if k + 1 == #np {
                        #terminal_cost
                    }
                    self.obs[k] = obs;
                    self.obs_jac[k] = obs_jac;
                    #penalty_stage
                    self.xbar[k + 1] = next;
                }
                let moves: [[T; #nu]; #nc] = ::core::array::from_fn(|j| ::core::array::from_fn(|i| self.ubar[j * #nu + i]));
                #move_cost
                if !finite_model {
                    return Err(#rt::mpc::SolveError::ModelNonFinite);
                }
                #condense_step
                // The QP's linear term: the objective's gradient at ubar (the condensing's
                // sums) minus H ubar.
                for a in 0..#nuc {
                    let mut s = #zero;
                    for b in 0..#nuc {
                        s += self.qp.h[a][b] * self.ubar[b];
                    }
                    self.qp.g[a] -= s;
                }
                let mut lo = [-#inf; #nu];
                let mut hi = [#inf; #nu];
                #bounds
                Ok(cost)
            }

            /// The QP's point for the nominal moves: the moves and the smallest slacks that
            /// hold the soft rows (the violations).
            fn nominal_point(&self) -> [T; #n] {
                let mut z = [#zero; #n];
                z[..#nuc].copy_from_slice(&self.ubar);
                #nominal_slacks
                z
            }

            /// The scaled KKT residual of the current linearisation's point (`nominal_point`)
            /// with the multipliers `y_bounds`, `y_rows` (convention `Hz + g + y_b + A'y_r
            /// = 0`): stationarity and complementarity over `max(1, |grad|)`, and the
            /// violation of the increment rows. The QP models the objective exactly to first
            /// order, so this is the problem's own KKT residual.
            #[allow(clippy::all)]
            fn kkt_residual(&self, z: &[T; #n], y_bounds: &[T; #n], y_rows: &[T; #m]) -> T {
                let hz = self.qp.hessian_times(z);
                let grad: [T; #n] = ::core::array::from_fn(|i| hz[i] + self.qp.g[i]);
                self.kkt_residual_with(&grad, z, y_bounds, y_rows)
            }

            /// [`Self::kkt_residual`] with the objective's gradient `grad` at `z` given.
            #[allow(clippy::all)]
            fn kkt_residual_with(&self, grad: &[T; #n], z: &[T; #n], y_bounds: &[T; #n], y_rows: &[T; #m]) -> T {
                let mut grad_norm = <T as #real>::ONE;
                let mut stat = #zero;
                let mut compl = #zero;
                let mut primal = #zero;
                let mut residual: [T; #n] = ::core::array::from_fn(|i| grad[i] + y_bounds[i]);
                self.qp.add_rows_transpose_times(y_rows, &mut residual);
                for i in 0..#n {
                    let gi = grad[i];
                    grad_norm = #real::max(grad_norm, #real::abs(gi));
                    stat = #real::max(stat, #real::abs(residual[i]));
                    let (lb, ub, y) = (self.qp.lb[i], self.qp.ub[i], y_bounds[i]);
                    if y > #zero && #real::is_finite(ub) { compl = #real::max(compl, y * #real::max(ub - z[i], #zero)); }
                    if y < #zero && #real::is_finite(lb) { compl = #real::max(compl, -y * #real::max(z[i] - lb, #zero)); }
                    primal = #real::max(primal, #real::max(lb - z[i], z[i] - ub));
                }
                let values = self.qp.rows_times(z);
                for r in 0..#m {
                    let (lo, hi, y, v) = (self.qp.lba[r], self.qp.uba[r], y_rows[r], values[r]);
                    if y > #zero && #real::is_finite(hi) { compl = #real::max(compl, y * #real::max(hi - v, #zero)); }
                    if y < #zero && #real::is_finite(lo) { compl = #real::max(compl, -y * #real::max(v - lo, #zero)); }
                }
                // The soft rows hold by the slacks' choice; the increment rows must hold.
                for r in #nsoft..#m {
                    let (lo, hi, v) = (self.qp.lba[r], self.qp.uba[r], values[r]);
                    primal = #real::max(primal, #real::max(lo - v, v - hi));
                }
                #real::max(#real::max(stat, compl) / grad_norm, primal)
            }

            /// The objective of `moves` from `state`: the cost of the declared problem with
            /// the model simulated, the soft bounds' slacks at their smallest (the
            /// violations), and the penalties summed over their arrays' entries.
            #[allow(clippy::all, unused_variables, unused_mut)]
            pub fn objective(state: &#state<T>, moves: &[[T; #nu]; #nc], reference: &#reference<T>, params: &#params<T>) -> T {
                Self::predict(state, moves, reference, params).0
            }

            /// [`Self::objective`] and the states it simulated, `x_1 .. x_Np` (inlined, so
            /// that `objective` alone stores none).
            #[allow(clippy::all, unused_variables, unused_mut)]
            #[inline(always)]
            fn predict(state: &#state<T>, moves: &[[T; #nu]; #nc], reference: &#reference<T>, params: &#params<T>) -> (T, [[T; #ns]; #np]) {
                let p = params.scalars();
                let uref = reference.input.to_array();
                let uprev = reference.previous_input.to_array();
                let mut cost = #zero;
                let mut x = state.to_array();
                let mut states = [[#zero; #ns]; #np];
                for k in 0..#np {
                    x = #name::step(&x, &moves[k.min(#last_move)], &p);
                    states[k] = x;
                    let obs = #name::observed(&x, &p);
                    #stage_cost
                    if k + 1 == #np {
                        #terminal_cost
                    }
                    #penalty_cost
                }
                #move_cost
                (cost, states)
            }

            /// The gradient of [`Self::objective`] in the moves (flat, move by move), exact
            /// where the objective is differentiable (a soft bound exactly at its limit takes
            /// the side without its slack), by the adjoint: one pass simulating `moves` with
            /// the step's Jacobians (no Hessian, no condensing), one sweeping the cost's
            /// gradient back. Overwrites the controller's linearisation (not its moves).
            #[allow(clippy::all, unused_variables, unused_mut)]
            pub fn objective_gradient(&mut self, state: &#state<T>, moves: &[[T; #nu]; #nc], reference: &#reference<T>, params: &#params<T>) -> Result<[T; #nuc], #rt::mpc::SolveError> {
                Self::check(state, reference, params)?;
                self.value_and_gradient(state, moves, reference, params).map(|(_, g)| g)
            }

            /// [`Self::objective`] and [`Self::objective_gradient`] in one pass (the
            /// arguments checked by the caller).
            #[allow(clippy::all, unused_variables, unused_mut)]
            fn value_and_gradient(&mut self, state: &#state<T>, moves: &[[T; #nu]; #nc], reference: &#reference<T>, params: &#params<T>) -> Result<(T, [T; #nuc]), #rt::mpc::SolveError> {
                let finite = |v: &[T]| v.iter().fold(true, |ok, x| ok & #real::is_finite(*x));
                let p = params.scalars();
                let uref = reference.input.to_array();
                let uprev = reference.previous_input.to_array();
                let mut cost = #zero;
                let mut finite_model = true;
                self.xbar[0] = state.to_array();
                for k in 0..#np {
                    let (next, jac) = #name::linearize(&self.xbar[k], &moves[k.min(#last_move)], &p);
                    self.jac[k] = jac;
                    let (obs, obs_jac) = #name::observe(&next, &p);
                    #stage_cost
                    if k + 1 == #np {
                        #terminal_cost
                    }
                    finite_model = finite_model & finite(&next) & finite(&jac) & finite(&obs) & finite(&obs_jac);
                    self.obs[k] = obs;
                    self.obs_jac[k] = obs_jac;
                    #adjoint_penalty_stage
                    self.xbar[k + 1] = next;
                }
                if !finite_model {
                    return Err(#rt::mpc::SolveError::ModelNonFinite);
                }
                let mut grad = [#zero; #nuc];
                let mut lambda = [#zero; #ns];
                for k in (0..#np).rev() {
                    let obs = &self.obs[k];
                    let mut dy = [#zero; #no];
                    #adjoint_cost
                    if k + 1 == #np {
                        #terminal_grad
                    }
                    let c: [[T; #ns]; #no] = [ #( #c_rows ),* ];
                    for o in 0..#no {
                        for i in 0..#ns {
                            lambda[i] += dy[o] * c[o][i];
                        }
                    }
                    #adjoint_penalties
                    let b: [[T; #nu]; #ns] = [ #( #b_rows ),* ];
                    let m = k.min(#last_move);
                    for i in 0..#nu {
                        for r in 0..#ns {
                            grad[m * #nu + i] += b[r][i] * lambda[r];
                        }
                    }
                    let a: [[T; #ns]; #ns] = [ #( #a_rows ),* ];
                    lambda = ::core::array::from_fn(|i| {
                        let mut s = #zero;
                        for r in 0..#ns {
                            s += a[r][i] * lambda[r];
                        }
                        s
                    });
                }
                #move_gradient
                #move_cost
                if !finite(&grad) {
                    return Err(#rt::mpc::SolveError::ModelNonFinite);
                }
                Ok((cost, grad))
            }

            #[doc = #solve_doc]
            #[allow(clippy::all, unused_variables, unused_mut)]
            pub fn solve(
                &mut self,
                state: &#state<T>,
                reference: &#reference<T>,
                params: &#params<T>,
            ) -> Result<#step<T>, #rt::mpc::SolveError> {
                use #rt::mpc::SolveError;
                Self::check(state, reference, params)?;
                // The warm start a failed step puts back.
                let warm = self.solver.warm_start();
                self.ubar.copy_from_slice(self.start.as_flattened());
                let mut merit = self.linearize_at(state, reference, params)?;
                // The model's operations of this solve, pass by pass.
                let mut operations = #name::GENERATED_OPERATIONS;
                let to_moves = |u: &[T; #nuc]| -> [[T; #nu]; #nc] {
                    ::core::array::from_fn(|j| ::core::array::from_fn(|i| u[j * #nu + i]))
                };
                let mut iterations = 0;
                let mut qp_iterations = 0;
                let mut qp_operations = 0;
                let mut step_length = <T as #real>::ONE;
                let mut max_row_violation = #zero;
                let mut kkt = #inf;
                let mut converged = false;
                #reuse_declare
                loop {
                    if #line_search && iterations > 0 #reuse_checked {
                        let z0 = self.nominal_point();
                        kkt = self.kkt_residual(&z0, &self.y_bounds, &self.y_rows);
                        if kkt <= #tol {
                            converged = true;
                            break;
                        }
                    }
                    if iterations == #max_iter {
                        break;
                    }
                    let solution = *#qp_solve;
                    qp_operations += self.solver.operations();
                    qp_iterations += solution.iterations;
                    if let Some(e) = SolveError::from_qp(solution.status) {
                        if iterations == 0 {
                            return Err(e);
                        }
                        break;
                    }
                    let qp_converged = solution.status == #rt::qp::QpStatus::Solved;
                    max_row_violation = solution.max_row_violation;
                    self.z = solution.z;
                    self.y_bounds = solution.y_bounds;
                    self.y_rows = solution.y_rows;
                    let qp_objective = solution.objective;
                    iterations += 1;
                    if !#line_search {
                        // One iteration: the QP's answer, and the KKT residual of the point
                        // it was linearised at.
                        let z0 = self.nominal_point();
                        kkt = self.kkt_residual(&z0, &self.y_bounds, &self.y_rows);
                        for c in 0..#nuc {
                            self.ubar[c] = self.z[c];
                        }
                        converged = qp_converged;
                        break;
                    }
                    // Backtracking on the objective along the QP's step; the QP's predicted
                    // decrease (its model at the current point is the objective there).
                    let z0 = self.nominal_point();
                    let predicted = self.qp.objective(&z0) - qp_objective;
                    let small = T::from_f64(1e-12) * (<T as #real>::ONE + #real::abs(merit));
                    let start = self.ubar;
                    let enough = |trial_merit: T, alpha: T| {
                        trial_merit <= merit - T::from_f64(1e-4) * alpha * predicted || predicted <= small
                    };
                    #gradient_first
                    // The full step is linearised at once: its objective comes with the
                    // linearisation, which the next iteration needs when the step is taken
                    // (the common case).
                    let mut alpha = <T as #real>::ONE;
                    let mut trial: [T; #nuc] = ::core::array::from_fn(|c| self.z[c]);
                    self.ubar = trial;
                    let full = self.linearize_at(state, reference, params);
                    operations += #name::GENERATED_OPERATIONS;
                    let mut trial_merit = full.unwrap_or(#inf);
                    let mut linearised = full.is_ok();
                    if !enough(trial_merit, alpha) {
                        // Backtracking on the objective alone, 29 halvings at most.
                        linearised = false;
                        for _ in 1..30 {
                            alpha = alpha * T::from_f64(0.5);
                            for c in 0..#nuc {
                                trial[c] = start[c] + alpha * (self.z[c] - start[c]);
                            }
                            trial_merit = Self::objective(state, &to_moves(&trial), reference, params);
                            operations += #name::OBJECTIVE_OPERATIONS;
                            if enough(trial_merit, alpha) {
                                break;
                            }
                        }
                    }
                    step_length = alpha;
                    self.ubar = trial;
                    merit = trial_merit;
                    if !linearised {
                        operations += #name::GENERATED_OPERATIONS;
                        if self.linearize_at(state, reference, params).is_err() {
                            // The point's linearisation is lost: report it, and leave the
                            // controller as it was before this step.
                            self.solver.restore_warm_start(&warm);
                            return Err(SolveError::ModelNonFinite);
                        }
                    }
                    #reuse_reset
                }
                // Onto the hard bounds, which the QP holds to its tolerance (and an answer at
                // its iteration cap may miss in its rows): so that every input is within its
                // box and every increment within its limits exactly, move by move.
                let mut bound_projection = #zero;
                {
                    let p = params.scalars();
                    for j in 0..#nc {
                        for i in 0..#nu {
                            let v = j * #nu + i;
                            let (mut lo, mut hi) = (self.qp.lb[v], self.qp.ub[v]);
                            #increment_window
                            self.moves[j][i] = #real::min(#real::max(self.ubar[v], lo), hi);
                            bound_projection = #real::max(bound_projection, #real::abs(self.moves[j][i] - self.ubar[v]));
                        }
                    }
                }
                // The linearisation's trajectory and objective are the answer's, unless the
                // projection moved it.
                let projected = bound_projection != #zero || !#line_search;
                let mut states: [#state<T>; #np] = ::core::array::from_fn(|k| #state::from_array(self.xbar[k + 1]));
                let mut objective = merit;
                if projected {
                    operations += #name::OBJECTIVE_OPERATIONS;
                    let (value, predicted) = Self::predict(state, &self.moves, reference, params);
                    objective = value;
                    states = predicted.map(#state::from_array);
                }
                let slacks: [T; #nsoft] = if #line_search {
                    let z0 = self.nominal_point();
                    ::core::array::from_fn(|s| z0[#nuc + s])
                } else {
                    ::core::array::from_fn(|s| self.z[#nuc + s])
                };
                self.start = self.moves;
                #warm_start.apply(&mut self.start);
                let status = if converged { #rt::mpc::Status::Converged } else { #rt::mpc::Status::MaxIterations };
                Ok(#step {
                    input: #input::from_array(self.moves[0]),
                    moves: self.moves.map(#input::from_array),
                    states,
                    slacks,
                    objective,
                    iterations,
                    qp_iterations,
                    kkt_residual: kkt,
                    step_length,
                    status,
                    max_row_violation,
                    bound_projection,
                    operations: operations + qp_operations,
                })
            }
        }
    };
    let nr = layout.reference.len();
    let track_len = np * nr;
    let array_list: Vec<(syn::Ident, usize)> = model
        .arrays()
        .map(|(name, _, fields)| (name.clone(), fields.len()))
        .collect();
    let narrays = array_list.len();
    let arrays_len_check = if narrays == 0 {
        quote!(if !a.arrays.is_empty() { return Err(#rt::mpc::SolveError::Dimensions); })
    } else {
        quote!(if a.arrays.len() != #narrays { return Err(#rt::mpc::SolveError::Dimensions); })
    };
    let params_mut = if narrays > 0 {
        quote!(mut)
    } else {
        TokenStream::new()
    };
    let fill_arrays: TokenStream = array_list
        .iter()
        .enumerate()
        .map(|(k, (name, nf))| {
            let entry = format_ident!("{}{}Entry", model.name, crate::emit::records::camel(name));
            quote! {
                if !a.arrays[#k].len().is_multiple_of(#nf) {
                    return Err(#rt::mpc::SolveError::Dimensions);
                }
                params.#name.clear();
                for e in a.arrays[#k].chunks_exact(#nf) {
                    let entry = #entry::from_array(::core::array::from_fn(|i| e[i]));
                    if params.#name.push(entry).is_err() {
                        return Err(#rt::mpc::SolveError::Dimensions);
                    }
                }
            }
        })
        .collect();
    let npar = f.params;
    let flat = quote! {
        // Index arithmetic over the emitted sizes (`j * 1 + i` for one input).
        #[allow(clippy::identity_op)]
        impl<T: #real + #rt::Scalar> #rt::mpc::Controller<T> for #name<T> {
            fn solve_flat(
                &mut self,
                a: &#rt::mpc::Arguments<'_, T>,
                decision: &mut [T],
            ) -> Result<#rt::mpc::Outcome<T>, #rt::mpc::SolveError> {
                let lengths = [
                    (a.state.len(), #ns),
                    (a.track.len(), #track_len),
                    (a.input_reference.len(), #nu),
                    (a.previous_input.len(), #nu),
                    (a.params.len(), #npar),
                    (decision.len(), #n),
                ];
                if lengths.iter().any(|(got, want)| got != want) {
                    return Err(#rt::mpc::SolveError::Dimensions);
                }
                let reference = #reference {
                    track: ::core::array::from_fn(|k| ::core::array::from_fn(|c| a.track[k * #nr + c])),
                    input: #input::from_array(::core::array::from_fn(|i| a.input_reference[i])),
                    previous_input: #input::from_array(::core::array::from_fn(|i| a.previous_input[i])),
                };
                let state = #state::from_array(::core::array::from_fn(|i| a.state[i]));
                let #params_mut params = #params::from_scalars(::core::array::from_fn(|i| a.params[i]));
                #arrays_len_check
                #fill_arrays
                let step = self.solve(&state, &reference, &params)?;
                for (j, m) in step.moves.iter().enumerate() {
                    for (i, v) in m.to_array().iter().enumerate() {
                        decision[j * #nu + i] = *v;
                    }
                }
                for (s, v) in step.slacks.iter().enumerate() {
                    decision[#nuc + s] = *v;
                }
                Ok(#rt::mpc::Outcome {
                    status: step.status,
                    iterations: step.iterations,
                    qp_iterations: step.qp_iterations,
                    kkt_residual: step.kkt_residual,
                    objective: step.objective,
                    step_length: step.step_length,
                })
            }

            fn set_moves_flat(&mut self, moves: &[T]) -> Result<(), #rt::mpc::SolveError> {
                if moves.len() != #nuc {
                    return Err(#rt::mpc::SolveError::Dimensions);
                }
                self.start = ::core::array::from_fn(|j| ::core::array::from_fn(|i| moves[j * #nu + i]));
                Ok(())
            }

            fn reset(&mut self) {
                #name::reset(self)
            }
        }
    };
    let items = quote!(#items #flat);
    Ok(Solver { fields, items })
}
