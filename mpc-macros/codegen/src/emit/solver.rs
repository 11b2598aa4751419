//! The controller: its kernels (simulate and linearise along given moves, condense, set
//! the bounds, the objective and its gradient), their workspace, and the thin methods that
//! hand them to the runtime's driver (`mpc_runtime::__private::Solver`), which holds the
//! algorithms: the QP, the SQP, the warm start, the answer.
//!
//! The condensing code comes from [`crate::condense`]'s graph, either unrolled over the
//! stages or as a loop whose body is one stage unrolled; both evaluate the same operations
//! in the same order.

use proc_macro2::TokenStream;
use quote::{format_ident, quote};

use super::code::{constant, index, straight_line};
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

/// The controller's struct fields, its kernels' workspace type and its `impl` blocks.
pub struct Solver {
    /// Fields of the controller struct.
    pub fields: TokenStream,
    /// The kernels' workspace struct.
    pub types: TokenStream,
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
            Stage::At(k) => index(*k).to_tokens(tokens),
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
        let last = index(self.c.layout.nc - 1);
        let nu = self.c.layout.nu;
        match self.sources[k as usize] {
            Source::Ubar(c) => {
                let (j, i) = (index(c / nu), index(c % nu));
                quote!(moves[#j][#i])
            }
            Source::Uref(i) => {
                let i = index(i);
                quote!(uref[#i])
            }
            Source::Uprev(i) => {
                let i = index(i);
                quote!(uprev[#i])
            }
            Source::Jac(s, i) => {
                let i = index(i);
                quote!(self.jac[#s][#i])
            }
            Source::Obs(s, i) => {
                let i = index(i);
                quote!(self.obs[#s][#i])
            }
            Source::ObsJac(s, i) => {
                let i = index(i);
                quote!(self.obs_jac[#s][#i])
            }
            Source::Ref(s, c) => {
                let c = index(c);
                quote!(reference.track[#s][#c])
            }
            Source::Sens(i, c) => {
                let (i, c) = (index(i), index(c));
                quote!(self.sens[#i][#c])
            }
            Source::Curv(i, e) => {
                let (i, e) = (index(i), index(e));
                quote!(self.curv[#i][#e])
            }
            Source::H(a, b) => {
                let (a, b) = (index(a), index(b));
                quote!(self.hsum[#a][#b])
            }
            Source::G(a) => {
                let a = index(a);
                quote!(self.gsum[#a])
            }
            Source::Applies(j) => {
                let j = index(j);
                quote!(if k.min(#last) == #j { #one } else { #zero })
            }
            Source::PenH(s, j, i) => {
                let (f, i) = (format_ident!("pen{}_h", j), index(i));
                quote!(self.#f[#s][#i])
            }
            Source::PenG(s, j, i) => {
                let (f, i) = (format_ident!("pen{}_g", j), index(i));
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
                let (ia, ib) = (index(a), index(b));
                stores.push(Store {
                    id: run.h[lower_index(a, b)],
                    place: quote!(qp.h[#ia][#ib]),
                    mirror: (a != b).then(|| quote!(qp.h[#ib][#ia])),
                });
            }
        }
    }
    for (a, id) in run.g.iter().enumerate() {
        let a = index(a);
        stores.push(Store {
            id: *id,
            place: quote!(qp.g[#a]),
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
            let base = index(s * np);
            let r = quote!(#base + #k);
            if coeffs {
                for (c, id) in row.coeffs.iter().enumerate() {
                    let c = index(c);
                    stores.push(Store {
                        id: *id,
                        place: quote!(qp.a[#r][#c]),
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
    /// Unrolled over the stages, or a loop.
    unrolled: bool,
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
        let stage = index(k);
        rows.push((quote!(#stage), stage_rows));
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
                unrolled: true,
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
                    qp.h[a][b] = self.hsum[a][b];
                    qp.h[b][a] = self.hsum[a][b];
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
            qp.g[a] = self.gsum[a];
        }
    };
    Condensing {
        unrolled: false,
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

/// The tightest of `limits` (the largest lower or smallest upper limit, by `upper`), in
/// declaration order; infinite when there is none.
fn tightest(limits: Vec<TokenStream>, upper: bool) -> TokenStream {
    let real = quote!(::mpc_runtime::Real);
    let mut limits = limits.into_iter();
    let Some(first) = limits.next() else {
        return if upper {
            quote!(<T as #real>::INFINITY)
        } else {
            quote!(-<T as #real>::INFINITY)
        };
    };
    limits.fold(first, |acc, l| {
        if upper {
            quote!(#real::min(#acc, #l))
        } else {
            quote!(#real::max(#acc, #l))
        }
    })
}

/// Per input, the tightest limits among `bounds` (input, lower, upper), as two arrays.
fn per_input(bounds: &[(usize, Limit, Limit)], nu: usize) -> (TokenStream, TokenStream) {
    let side = |upper: bool| {
        let items = (0..nu).map(|i| {
            let limits = bounds
                .iter()
                .filter(|(j, _, _)| *j == i)
                .filter_map(|(_, lo, hi)| limit_expr(if upper { hi } else { lo }))
                .collect();
            tightest(limits, upper)
        });
        quote!([ #( #items ),* ])
    };
    (side(false), side(true))
}

/// The names and sizes the controller's code uses throughout.
struct Names {
    name: syn::Ident,
    kernels: syn::Ident,
    state: syn::Ident,
    input: syn::Ident,
    params: syn::Ident,
    reference: syn::Ident,
    step: syn::Ident,
    /// The kernel trait with its sizes.
    kernels_trait: TokenStream,
    ns: usize,
    nu: usize,
    nc: usize,
    np: usize,
    nuc: usize,
    n: usize,
    m: usize,
}

impl Names {
    fn new(model: &Model, layout: &Layout) -> Names {
        let (nu, nc, n, m) = (layout.nu, layout.nc, layout.n(), layout.m());
        Names {
            name: model.name.clone(),
            kernels: type_name(model, "Kernels"),
            state: type_name(model, "State"),
            input: type_name(model, "Input"),
            params: type_name(model, "Params"),
            reference: type_name(model, "Reference"),
            step: type_name(model, "Step"),
            kernels_trait: quote!(::mpc_runtime::__private::Kernels<T, #nu, #nc, #n, #m>),
            ns: layout.ns,
            nu,
            nc,
            np: layout.np,
            nuc: layout.nuc,
            n,
            m,
        }
    }

    /// `fn name(moves, state, reference, params)`'s arguments, after `moves`.
    fn arguments(&self) -> TokenStream {
        let (state, reference, params) = (&self.state, &self.reference, &self.params);
        quote!(state: &#state<T>, reference: &#reference<T>, params: &#params<T>)
    }

    fn moves(&self) -> TokenStream {
        let (nu, nc) = (self.nu, self.nc);
        quote!([[T; #nu]; #nc])
    }
}

/// The controller's fields and methods.
pub fn solver(model: &Model, layout: &Layout, f: &ModelFunctions) -> syn::Result<Solver> {
    let qp_mode = model.mode == Mode::Qp;
    let (ns, nuc, no) = (layout.ns, layout.nuc, layout.observed.len());
    let size = layout.np * (ns * ns * nuc + nuc * nuc * no.max(1));
    let unroll = model.unroll.unwrap_or(size <= UNROLL_THRESHOLD);
    let cond = condensing(layout, f, qp_mode, unroll);
    let factor = match &cond.hessian {
        Some(h) => Some(constant_factor(model, layout, h)?),
        None => None,
    };
    let x = Names::new(model, layout);
    let costs = Costs::new(layout);
    let kernels = KernelCode {
        model,
        layout,
        f,
        x: &x,
        costs: &costs,
        cond: &cond,
        factor: factor.is_some(),
    };
    let (name, kernel_ty) = (&x.name, &x.kernels);
    let backend = if layout.slacks() > 0 {
        let (n, m) = (x.n, x.m);
        quote!(::mpc_runtime::qp::SoftQpSolver<T, #n, #nuc, #m>)
    } else {
        let (n, m) = (x.n, x.m);
        quote!(::mpc_runtime::qp::DenseQpSolver<T, #n, #m>)
    };
    let (nu, nc, n, m) = (x.nu, x.nc, x.n, x.m);
    let fields = quote! {
        solver: ::mpc_runtime::__private::Solver<T, #kernel_ty<T>, #backend, #nu, #nc, #nuc, #n, #m>,
    };
    let (types, kernel_items) = kernels.emit();
    let constants = controller_constants(
        model,
        layout,
        f,
        (unroll, cond.operations),
        factor.as_deref(),
    );
    let methods = controller_methods(model, layout, &x, unroll);
    let flat = flat_impl(model, layout, f, &x);
    let items = quote! {
        #kernel_items
        #constants

        impl<T: ::mpc_runtime::Real + ::mpc_runtime::Scalar> Default for #name<T> {
            fn default() -> Self {
                Self { solver: ::mpc_runtime::__private::Solver::new(#kernel_ty::default()) }
            }
        }

        #methods
        #flat
    };
    Ok(Solver {
        fields,
        types,
        items,
    })
}

/// The rows of `L^-1` of mode `qp`'s constant Hessian (the moves' block and the slacks'
/// diagonal), or the error that it is not positive definite.
fn constant_factor(model: &Model, layout: &Layout, hm: &[Vec<f64>]) -> syn::Result<Vec<Vec<f64>>> {
    let (nuc, n, np) = (layout.nuc, layout.n(), layout.np);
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
    inverse_factor(&h).ok_or_else(|| {
        syn::Error::new(
            model.mode_span,
            "the condensed QP Hessian is not positive definite, so the minimiser is not \
             unique: give every input a weight (`input weight ...;`) or track enough \
             quantities",
        )
    })
}

/// The controller's constants: the operation counts, the form of the condensing and the
/// constant factor.
fn controller_constants(
    model: &Model,
    layout: &Layout,
    f: &ModelFunctions,
    (unroll, condensing_operations): (bool, usize),
    factor: Option<&[Vec<f64>]>,
) -> TokenStream {
    let name = &model.name;
    let ops = operation_counts(model, layout, f, condensing_operations);
    let (generated_ops, gradient_ops, objective_ops) =
        (ops.linearization, ops.gradient, ops.objective);
    // `H` is block diagonal (the moves' block, then the slacks' diagonal), and so is
    // `L^-1`: its moves' block, and per soft side its stages' one diagonal value.
    let nuc = layout.nuc;
    let factor_const = factor.map(|l_inv| {
        let rows = l_inv[..nuc].iter().map(|r| {
            let r = &r[..nuc];
            quote!([ #( #r ),* ])
        });
        let runs = (0..layout.soft.len()).map(|s| {
            let (v, np) = (nuc + s * layout.np, layout.np);
            let d = l_inv[v][v];
            quote!((#np, #d))
        });
        quote! {
            /// Rows of `L^-1` for the constant condensed Hessian `H = L L'`: the moves' block.
            const FACTOR: [[f64; #nuc]; #nuc] = [ #( #rows ),* ];
            /// The slacks' diagonal of `L^-1`: per soft side, its stages and their value.
            const SLACK_FACTOR: &[(usize, f64)] = &[ #( #runs ),* ];
        }
    });
    quote! {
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
    }
}

/// The arithmetic of one pass of each kind, counted in the macro.
struct OperationCounts {
    linearization: usize,
    gradient: usize,
    objective: usize,
}

fn operation_counts(
    model: &Model,
    layout: &Layout,
    f: &ModelFunctions,
    condensing_operations: usize,
) -> OperationCounts {
    let qp_mode = model.mode == Mode::Qp;
    let (ns, nu, np, nuc) = (layout.ns, layout.nu, layout.np, layout.nuc);
    let nobs = layout.observed.len();
    // The penalties' operations, one entry each, in one of their functions.
    let penalties_ops = |code: fn(&super::PenaltyFunction) -> &super::code::StraightLine| {
        f.penalties
            .iter()
            .map(|pf| code(pf).operations)
            .sum::<usize>()
    };
    let per_stage_model_ops = if qp_mode {
        f.step.operations
    } else {
        f.linearize.operations
    } + f.observe.operations
        + penalties_ops(|pf| &pf.code);
    // The adjoint gradient: the forward pass with the step's Jacobians and the penalties'
    // gradients, and the backward sweep (counted dense: the Jacobians' transposes times the
    // costate, the observed quantities' weighted errors), then the moves' terms.
    OperationCounts {
        linearization: np * per_stage_model_ops + condensing_operations + 2 * nuc * nuc,
        gradient: np
            * (f.linearize.operations
                + f.observe.operations
                + penalties_ops(|pf| &pf.gradient)
                + 2 * (ns * ns + ns * nu + nobs * ns + nobs))
            + 8 * nuc,
        objective: np
            * (f.step.operations
                + f.observed.operations
                + penalties_ops(|pf| &pf.value)
                + 3 * nobs)
            + 6 * nuc,
    }
}

/// The objective's terms as code: what the linearisation, the adjoint gradient and the
/// prediction sum at each stage and over the moves, beside each term its derivative in the
/// observed quantities (`dy`, for the adjoint gradient).
struct Costs {
    /// Stage `k`'s tracking and soft-bound terms, at `obs`.
    stage: TokenStream,
    /// Their derivatives in the observed quantities, into `dy`.
    stage_derivative: TokenStream,
    /// The terminal terms (at the last stage), if any.
    terminal: Option<TokenStream>,
    /// Their derivatives.
    terminal_derivative: Option<TokenStream>,
    /// The input and increment terms of `moves`.
    moves: TokenStream,
    /// Their gradient in the moves, into the flat `grad`.
    moves_gradient: TokenStream,
}

impl Costs {
    fn new(layout: &Layout) -> Costs {
        let real = quote!(::mpc_runtime::Real);
        let zero = quote!(<T as #real>::ZERO);
        let t = |v: f64| constant(&quote!(T), v);
        let term = |term: &crate::condense::Term| {
            let (o, c) = (term.observed, term.column);
            let (w, w2) = (t(term.weight), t(2.0 * term.weight));
            (
                quote! {
                    let e = obs[#o] - reference.track[k][#c];
                    cost += #w * e * e;
                },
                quote!(dy[#o] += #w2 * (obs[#o] - reference.track[k][#c]);),
            )
        };
        let (mut stage, mut stage_derivative): (TokenStream, TokenStream) =
            layout.track.iter().map(term).unzip();
        let (terminal, terminal_derivative): (TokenStream, TokenStream) =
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
            let l2 = side.weight * mpc_runtime::mpc::SOFT_L2_PER_L1;
            let (w, rho, rho2) = (t(side.weight), t(l2), t(2.0 * l2));
            stage.extend(quote! {
                let v = #viol;
                if v > #zero {
                    cost += #w * v + #rho * v * v;
                }
            });
            stage_derivative.extend(quote! {
                let v = #viol;
                if v > #zero {
                    dy[#o] += #sign * (#w + #rho2 * v);
                }
            });
        }
        let (nu, nc) = (layout.nu, layout.nc);
        let mut moves = TokenStream::new();
        let mut moves_gradient = TokenStream::new();
        for i in 0..nu {
            let (r, w) = (layout.input_weight[i], layout.rate_weight[i]);
            let (r1, w1, r2, w2) = (t(r), t(w), t(2.0 * r), t(2.0 * w));
            moves.extend(quote! {
                for j in 0..#nc {
                    let e = moves[j][#i] - uref[#i];
                    let d = moves[j][#i] - if j == 0 { uprev[#i] } else { moves[j - 1][#i] };
                    cost += #r1 * e * e + #w1 * d * d;
                }
            });
            moves_gradient.extend(quote! {
                for j in 0..#nc {
                    let previous = if j == 0 { uprev[#i] } else { moves[j - 1][#i] };
                    grad[j * #nu + #i] += #r2 * (moves[j][#i] - uref[#i]) + #w2 * (moves[j][#i] - previous);
                    if j > 0 {
                        grad[(j - 1) * #nu + #i] -= #w2 * (moves[j][#i] - previous);
                    }
                }
            });
        }
        let present = |code: TokenStream| (!code.is_empty()).then_some(code);
        Costs {
            stage,
            stage_derivative,
            terminal: present(terminal),
            terminal_derivative: present(terminal_derivative),
            moves,
            moves_gradient,
        }
    }

    /// The terminal terms at the last stage `np - 1`, where there are any.
    fn at_terminal(code: &Option<TokenStream>, np: usize) -> Option<TokenStream> {
        let last = np - 1;
        code.as_ref().map(|c| quote!(if k == #last { #c }))
    }
}

/// The kernels of one controller: their workspace struct and their `Kernels` impl.
struct KernelCode<'a> {
    model: &'a Model,
    layout: &'a Layout,
    f: &'a ModelFunctions,
    x: &'a Names,
    costs: &'a Costs,
    cond: &'a Condensing,
    /// Mode `qp`'s constant factor is in the workspace.
    factor: bool,
}

impl KernelCode<'_> {
    /// The workspace struct, and its impls.
    fn emit(&self) -> (TokenStream, TokenStream) {
        let x = self.x;
        let (name, kernels, kernels_trait) = (&x.name, &x.kernels, &x.kernels_trait);
        let (state, reference, params) = (&x.state, &x.reference, &x.params);
        let (ns, np, n) = (x.ns, x.np, x.n);
        let (fields, defaults) = self.workspace();
        let doc = format!("The kernels of [`{name}`]'s problem and their workspace.");
        let exact = self.layout.exact_hessian.then(|| {
            quote!(
                const EXACT_HESSIAN: bool = true;
            )
        });
        let factor = self.factor.then(|| {
            quote! {
                fn factor(&self) -> Option<&::mpc_runtime::qp::QpFactor<T, #n>> {
                    Some(&self.factor)
                }
            }
        });
        let gauss_newton = self.gauss_newton();
        let methods = [
            self.init(),
            self.check(),
            self.linearize(),
            self.condense(),
            self.bounds(),
            self.increment_limits(),
            self.gradient(),
            self.predict(),
        ];
        let types = quote! {
            #[doc = #doc]
            #[derive(Clone, Debug)]
            struct #kernels<T> {
                #fields
            }
        };
        let impls = quote! {
            impl<T: ::mpc_runtime::Real + ::mpc_runtime::Scalar> Default for #kernels<T> {
                fn default() -> Self {
                    Self { #defaults }
                }
            }

            impl<T: ::mpc_runtime::Real + ::mpc_runtime::Scalar> #kernels_trait for #kernels<T> {
                type State = #state<T>;
                type Reference = #reference<T>;
                type Params = #params<T>;
                type States = [[T; #ns]; #np];
                const LINEARIZATION_OPERATIONS: usize = #name::GENERATED_OPERATIONS;
                const GRADIENT_OPERATIONS: usize = #name::GRADIENT_OPERATIONS;
                const OBJECTIVE_OPERATIONS: usize = #name::OBJECTIVE_OPERATIONS;
                #exact

                #( #methods )*
                #gauss_newton
                #factor

                fn states(&self) -> [[T; #ns]; #np] {
                    ::core::array::from_fn(|k| self.xbar[k + 1])
                }
            }
        };
        (types, impls)
    }

    /// The workspace's fields and their zero values.
    fn workspace(&self) -> (TokenStream, TokenStream) {
        let (layout, f, x) = (self.layout, self.f, self.x);
        let zero = quote!(<T as ::mpc_runtime::Real>::ZERO);
        let (ns, np, nuc, n) = (x.ns, x.np, x.nuc, x.n);
        let (np1, nj, no, noj) = (
            np + 1,
            f.linearize_entries(),
            layout.observed.len(),
            f.observe_entries(),
        );
        let mut fields = quote! {
            xbar: [[T; #ns]; #np1],
            jac: [[T; #nj]; #np],
            obs: [[T; #no]; #np],
            obs_jac: [[T; #noj]; #np],
        };
        let mut defaults = quote! {
            xbar: [[#zero; #ns]; #np1],
            jac: [[#zero; #nj]; #np],
            obs: [[#zero; #no]; #np],
            obs_jac: [[#zero; #noj]; #np],
        };
        for (j, pf) in f.penalties.iter().enumerate() {
            let (fh, fg) = (format_ident!("pen{}_h", j), format_ident!("pen{}_g", j));
            let na = pf.args.len();
            let nh = na * (na + 1) / 2;
            fields.extend(quote!(#fh: [[T; #nh]; #np], #fg: [[T; #na]; #np],));
            defaults.extend(quote!(#fh: [[#zero; #nh]; #np], #fg: [[#zero; #na]; #np],));
        }
        let nsoft = layout.slacks();
        if nsoft > 0 {
            fields.extend(quote!(offset: [T; #nsoft],));
            defaults.extend(quote!(offset: [#zero; #nsoft],));
        }
        if !self.cond.unrolled {
            fields
                .extend(quote!(sens: [[T; #nuc]; #ns], hsum: [[T; #nuc]; #nuc], gsum: [T; #nuc],));
            defaults.extend(quote!(sens: [[#zero; #nuc]; #ns], hsum: [[#zero; #nuc]; #nuc], gsum: [#zero; #nuc],));
            if layout.exact_hessian {
                let pairs = layout.move_pairs();
                fields.extend(quote!(curv: [[T; #pairs]; #ns],));
                defaults.extend(quote!(curv: [[#zero; #pairs]; #ns],));
            }
        }
        if self.factor {
            let name = &x.name;
            fields.extend(quote!(factor: ::mpc_runtime::qp::QpFactor<T, #n>,));
            defaults.extend(quote! {
                factor: ::mpc_runtime::__private::block_factor(&#name::FACTOR, #name::SLACK_FACTOR),
            });
        }
        (fields, defaults)
    }

    /// What never changes in the QP: the slacks' weights and bounds, the rows' slack and
    /// increment coefficients, and whatever the condensing found constant.
    fn init(&self) -> TokenStream {
        let (layout, x) = (self.layout, self.x);
        let (nu, nc, np, nuc, n, m) = (x.nu, x.nc, x.np, x.nuc, x.n, x.m);
        let t = |v: f64| constant(&quote!(T), v);
        let mut init = self.cond.init.clone();
        for (s, side) in layout.soft.iter().enumerate() {
            let l1 = t(side.weight);
            let l2 = t(2.0 * side.weight * mpc_runtime::mpc::SOFT_L2_PER_L1);
            let sign = t(if side.upper { -1.0 } else { 1.0 });
            let base = s * np;
            init.extend(quote! {
                for k in 0..#np {
                    let (v, r) = (#nuc + #base + k, #base + k);
                    qp.h[v][v] = #l2;
                    qp.g[v] = #l1;
                    qp.lb[v] = <T as ::mpc_runtime::Real>::ZERO;
                    qp.a[r][v] = #sign;
                }
            });
        }
        let (rows, nrate) = (layout.slacks(), layout.rate.len());
        for (t, (i, _, _)) in layout.rate.iter().enumerate() {
            init.extend(quote! {
                for j in 1..#nc {
                    let r = #rows + (j - 1) * #nrate + #t;
                    qp.a[r][j * #nu + #i] = <T as ::mpc_runtime::Real>::ONE;
                    qp.a[r][(j - 1) * #nu + #i] = -<T as ::mpc_runtime::Real>::ONE;
                }
            });
        }
        quote! {
            fn init(&mut self, qp: &mut ::mpc_runtime::qp::QpProblem<T, #n, #m>) {
                #init
            }
        }
    }

    fn check(&self) -> TokenStream {
        let x = self.x;
        let (state, reference, params) = (&x.state, &x.reference, &x.params);
        quote! {
            fn check(state: &#state<T>, reference: &#reference<T>, params: &#params<T>) -> Result<(), ::mpc_runtime::mpc::SolveError> {
                use ::mpc_runtime::mpc::{Argument, SolveError};
                let finite = |v: &[T]| v.iter().all(|x| ::mpc_runtime::Real::is_finite(*x));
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
        }
    }

    /// The simulation and linearisation along `moves`, the penalties' clipped Hessians and
    /// gradients summed over their arrays' entries at each predicted state, and the objective
    /// of `moves` from the values it makes anyway (the line search needs no other pass at a
    /// point the SQP linearises).
    fn linearize(&self) -> TokenStream {
        let (model, layout, f, x) = (self.model, self.layout, self.f, self.x);
        let (name, args, moves_ty) = (&x.name, x.arguments(), x.moves());
        let (np, last) = (x.np, x.nc - 1);
        let real = quote!(::mpc_runtime::Real);
        let zero = quote!(<T as #real>::ZERO);
        let simulate = if model.mode == Mode::Qp {
            quote!(let next = #name::step(&self.xbar[k], &u, &p);)
        } else {
            quote! {
                let (next, jac) = #name::linearize(&self.xbar[k], &u, &p);
                finite_model = finite_model & finite(&jac);
                self.jac[k] = jac;
            }
        };
        let mut penalties = TokenStream::new();
        for (j, pf) in f.penalties.iter().enumerate() {
            let (fh, fg) = (format_ident!("pen{}_h", j), format_ident!("pen{}_g", j));
            let fname = format_ident!("penalty{}", j);
            let na = pf.args.len();
            let nh = na * (na + 1) / 2;
            let entries = penalty_entries(model, pf);
            // The exact Hessian takes the penalty's own; Gauss-Newton its semidefinite part.
            let clip = (!layout.exact_hessian).then(
                || quote!(let hess = ::mpc_runtime::__private::clip_psd::<T, #na, #nh>(&hess);),
            );
            penalties.extend(quote! {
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
        }
        let (stage, moves) = (&self.costs.stage, &self.costs.moves);
        let terminal = Costs::at_terminal(&self.costs.terminal, np);
        quote! {
            #[inline(always)]
            fn linearize(&mut self, moves: &#moves_ty, #args) -> Result<T, ::mpc_runtime::mpc::SolveError> {
                let finite = |v: &[T]| v.iter().fold(true, |ok, x| ok & #real::is_finite(*x));
                let p = params.scalars();
                let uref = reference.input.to_array();
                let uprev = reference.previous_input.to_array();
                let mut cost = #zero;
                // Checked as the values are made (the state, by `check`).
                let mut finite_model = true;
                self.xbar[0] = state.to_array();
                for k in 0..#np {
                    let u = moves[k.min(#last)];
                    #simulate
                    let (obs, obs_jac) = #name::observe(&next, &p);
                    finite_model = finite_model & finite(&next) & finite(&obs) & finite(&obs_jac);
                    #stage
                    #terminal
                    self.obs[k] = obs;
                    self.obs_jac[k] = obs_jac;
                    #penalties
                    self.xbar[k + 1] = next;
                }
                #moves
                if !finite_model {
                    return Err(::mpc_runtime::mpc::SolveError::ModelNonFinite);
                }
                Ok(cost)
            }
        }
    }

    /// The condensing of the last linearisation.
    fn condense(&self) -> TokenStream {
        let x = self.x;
        let (reference, moves_ty, n, m) = (&x.reference, x.moves(), x.n, x.m);
        let code = &self.cond.per_solve;
        quote! {
            #[inline(always)]
            fn condense(&mut self, qp: &mut ::mpc_runtime::qp::QpProblem<T, #n, #m>, moves: &#moves_ty, reference: &#reference<T>) {
                let uref = reference.input.to_array();
                let uprev = reference.previous_input.to_array();
                #code
            }
        }
    }

    /// With the exact Hessian: the model's curvature entries zeroed, each stage's penalty
    /// Hessian clipped to its semidefinite part.
    fn gauss_newton(&self) -> Option<TokenStream> {
        let (layout, f, x) = (self.layout, self.f, self.x);
        if !layout.exact_hessian {
            return None;
        }
        let np = x.np;
        let zero = quote!(<T as ::mpc_runtime::Real>::ZERO);
        let mut body = TokenStream::new();
        let (jac_from, nj) = (f.jacobian.1.len(), f.linearize_entries());
        if jac_from < nj {
            body.extend(quote!(for i in #jac_from..#nj { self.jac[k][i] = #zero; }));
        }
        let (obs_from, noj) = (f.observe_jacobian.1.len(), f.observe_entries());
        if obs_from < noj {
            body.extend(quote!(for i in #obs_from..#noj { self.obs_jac[k][i] = #zero; }));
        }
        for (j, pf) in f.penalties.iter().enumerate() {
            let fh = format_ident!("pen{}_h", j);
            let na = pf.args.len();
            let nh = na * (na + 1) / 2;
            body.extend(quote!(self.#fh[k] = ::mpc_runtime::__private::clip_psd::<T, #na, #nh>(&self.#fh[k]);));
        }
        Some(quote! {
            fn gauss_newton(&mut self) {
                for k in 0..#np {
                    #body
                }
            }
        })
    }

    /// The QP's bounds: the input box, within the increment limits from the previous input
    /// for the first move; the increment rows' limits; the soft rows' limits less the
    /// condensed offsets.
    fn bounds(&self) -> TokenStream {
        let (layout, x) = (self.layout, self.x);
        let (nu, nc, np, n, m) = (x.nu, x.nc, x.np, x.n, x.m);
        let (reference, params) = (&x.reference, &x.params);
        let real = quote!(::mpc_runtime::Real);
        let (lo, hi) = per_input(&layout.input_bounds, nu);
        let mut body = quote! {
            let lo: [T; #nu] = #lo;
            let hi: [T; #nu] = #hi;
            for j in 0..#nc {
                for i in 0..#nu {
                    qp.lb[j * #nu + i] = lo[i];
                    qp.ub[j * #nu + i] = hi[i];
                }
            }
        };
        let (nsoft, nrate) = (layout.slacks(), layout.rate.len());
        for (t, (i, lo, hi)) in layout.rate.iter().enumerate() {
            if let Some(lo) = limit_expr(lo) {
                body.extend(quote! {
                    qp.lb[#i] = #real::max(qp.lb[#i], uprev[#i] + #lo);
                    for j in 1..#nc { qp.lba[#nsoft + (j - 1) * #nrate + #t] = #lo; }
                });
            }
            if let Some(hi) = limit_expr(hi) {
                body.extend(quote! {
                    qp.ub[#i] = #real::min(qp.ub[#i], uprev[#i] + #hi);
                    for j in 1..#nc { qp.uba[#nsoft + (j - 1) * #nrate + #t] = #hi; }
                });
            }
        }
        for (s, side) in layout.soft.iter().enumerate() {
            let base = s * np;
            let Some(limit) = limit_expr(&side.limit) else {
                continue;
            };
            let set = if side.upper {
                quote!(qp.uba[r] = #limit - self.offset[r];)
            } else {
                quote!(qp.lba[r] = #limit - self.offset[r];)
            };
            body.extend(quote! {
                for k in 0..#np {
                    let r = #base + k;
                    #set
                }
            });
        }
        quote! {
            #[inline(always)]
            fn bounds(&self, qp: &mut ::mpc_runtime::qp::QpProblem<T, #n, #m>, reference: &#reference<T>, params: &#params<T>) {
                let p = params.scalars();
                let uprev = reference.previous_input.to_array();
                #body
            }
        }
    }

    /// Per input, the limits of its increments between moves.
    fn increment_limits(&self) -> TokenStream {
        let x = self.x;
        let (nu, params) = (x.nu, &x.params);
        let (lo, hi) = per_input(&self.layout.rate, nu);
        quote! {
            fn increment_limits(params: &#params<T>) -> [(T, T); #nu] {
                let p = params.scalars();
                let (lo, hi): ([T; #nu], [T; #nu]) = (#lo, #hi);
                ::core::array::from_fn(|i| (lo[i], hi[i]))
            }
        }
    }

    /// The objective's gradient by the adjoint: a forward pass storing the Jacobians, then
    /// `lambda = d cost / d x_{k+1}` swept back (`lambda_k = A_k' lambda_{k+1}` plus stage
    /// k's cost gradient), each stage's `B_k' lambda` added to the move it applies.
    fn gradient(&self) -> TokenStream {
        let (model, f, x) = (self.model, self.f, self.x);
        let (name, args, moves_ty) = (&x.name, x.arguments(), x.moves());
        let (ns, nu, nc, np, nuc) = (x.ns, x.nu, x.nc, x.np, x.nuc);
        let no = self.layout.observed.len();
        let last = nc - 1;
        let real = quote!(::mpc_runtime::Real);
        let zero = quote!(<T as #real>::ZERO);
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
        let mut forward = TokenStream::new();
        let mut backward = TokenStream::new();
        for (j, pf) in f.penalties.iter().enumerate() {
            let fg = format_ident!("pen{}_g", j);
            let gname = format_ident!("penalty{}_gradient", j);
            let na = pf.args.len();
            let entries = penalty_entries(model, pf);
            forward.extend(quote! {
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
            backward.extend(quote! {
                for (i, s) in [ #( #args ),* ].iter().enumerate() {
                    lambda[*s] += self.#fg[k][i];
                }
            });
        }
        let costs = self.costs;
        let (stage, stage_derivative, moves, moves_gradient) = (
            &costs.stage,
            &costs.stage_derivative,
            &costs.moves,
            &costs.moves_gradient,
        );
        let terminal = Costs::at_terminal(&costs.terminal, np);
        let terminal_derivative = Costs::at_terminal(&costs.terminal_derivative, np);
        quote! {
            fn value_and_gradient(&mut self, moves: &#moves_ty, #args) -> Result<(T, #moves_ty), ::mpc_runtime::mpc::SolveError> {
                let finite = |v: &[T]| v.iter().fold(true, |ok, x| ok & #real::is_finite(*x));
                let p = params.scalars();
                let uref = reference.input.to_array();
                let uprev = reference.previous_input.to_array();
                let mut cost = #zero;
                let mut finite_model = true;
                self.xbar[0] = state.to_array();
                for k in 0..#np {
                    let (next, jac) = #name::linearize(&self.xbar[k], &moves[k.min(#last)], &p);
                    self.jac[k] = jac;
                    let (obs, obs_jac) = #name::observe(&next, &p);
                    #stage
                    #terminal
                    finite_model = finite_model & finite(&next) & finite(&jac) & finite(&obs) & finite(&obs_jac);
                    self.obs[k] = obs;
                    self.obs_jac[k] = obs_jac;
                    #forward
                    self.xbar[k + 1] = next;
                }
                if !finite_model {
                    return Err(::mpc_runtime::mpc::SolveError::ModelNonFinite);
                }
                let mut grad = [#zero; #nuc];
                let mut lambda = [#zero; #ns];
                for k in (0..#np).rev() {
                    let obs = &self.obs[k];
                    let mut dy = [#zero; #no];
                    #stage_derivative
                    #terminal_derivative
                    let c: [[T; #ns]; #no] = [ #( #c_rows ),* ];
                    for o in 0..#no {
                        for i in 0..#ns {
                            lambda[i] += dy[o] * c[o][i];
                        }
                    }
                    #backward
                    let b: [[T; #nu]; #ns] = [ #( #b_rows ),* ];
                    let m = k.min(#last);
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
                #moves_gradient
                #moves
                if !finite(&grad) {
                    return Err(::mpc_runtime::mpc::SolveError::ModelNonFinite);
                }
                Ok((cost, ::core::array::from_fn(|j| ::core::array::from_fn(|i| grad[j * #nu + i]))))
            }
        }
    }

    /// The objective of `moves` from `state` with the model simulated, the soft bounds'
    /// slacks at their smallest (the violations) and the penalties summed over their
    /// arrays' entries, and the states it simulated (inlined, so that the objective alone
    /// stores none).
    fn predict(&self) -> TokenStream {
        let (model, f, x) = (self.model, self.f, self.x);
        let (name, args, moves_ty) = (&x.name, x.arguments(), x.moves());
        let (ns, np, last) = (x.ns, x.np, x.nc - 1);
        let zero = quote!(<T as ::mpc_runtime::Real>::ZERO);
        let penalties: TokenStream = f
            .penalties
            .iter()
            .enumerate()
            .map(|(j, pf)| {
                let vname = format_ident!("penalty{}_value", j);
                let entries = penalty_entries(model, pf);
                quote! {
                    for e in #entries {
                        cost += #name::#vname(&x, &p, &e);
                    }
                }
            })
            .collect();
        let (stage, moves) = (&self.costs.stage, &self.costs.moves);
        let terminal = Costs::at_terminal(&self.costs.terminal, np);
        quote! {
            #[inline(always)]
            fn predict(moves: &#moves_ty, #args) -> (T, [[T; #ns]; #np]) {
                let p = params.scalars();
                let uref = reference.input.to_array();
                let uprev = reference.previous_input.to_array();
                let mut cost = #zero;
                let mut x = state.to_array();
                let mut states = [[#zero; #ns]; #np];
                for k in 0..#np {
                    x = #name::step(&x, &moves[k.min(#last)], &p);
                    states[k] = x;
                    let obs = #name::observed(&x, &p);
                    #stage
                    #terminal
                    #penalties
                }
                #moves
                (cost, states)
            }
        }
    }
}

/// The controller's methods: each hands its work to the runtime's driver or to the
/// kernels.
fn controller_methods(model: &Model, layout: &Layout, x: &Names, unroll: bool) -> TokenStream {
    let (name, kernels, kernels_trait) = (&x.name, &x.kernels, &x.kernels_trait);
    let (state, input, params, reference, step) =
        (&x.state, &x.input, &x.params, &x.reference, &x.step);
    let (nu, nc, nuc, n, m) = (x.nu, x.nc, x.nuc, x.n, x.m);
    let args = x.arguments();
    let warm_start = super::warm_start(model.mode.warm_start());
    let solve_call = match model.mode {
        Mode::Sqp { max_iter, tol, .. } => quote! {
            self.solver.solve_sqp(
                &::mpc_runtime::__private::SqpSettings { max_iter: #max_iter, tol: #tol, warm_start: #warm_start },
                state, reference, params,
            )
        },
        _ => quote!(self.solver.solve_once(#warm_start, state, reference, params)),
    };
    let docs = Docs::new(model, layout, unroll);
    let (solve_doc, start_doc, set_moves_doc) = (&docs.solve, &docs.start, &docs.set_moves);
    quote! {
        impl<T: ::mpc_runtime::Real + ::mpc_runtime::Scalar> #name<T> {
            /// Forgets the previous solution: the next solve starts cold, from zero moves.
            pub fn reset(&mut self) {
                self.solver.reset();
            }

            /// The moves of the last successful solve.
            pub fn moves(&self) -> [#input<T>; #nc] {
                self.solver.moves().map(#input::from_array)
            }

            #[doc = #start_doc]
            pub fn start_moves(&self) -> [#input<T>; #nc] {
                self.solver.start_moves().map(#input::from_array)
            }

            #[doc = #set_moves_doc]
            pub fn set_moves(&mut self, moves: &[#input<T>; #nc]) {
                self.solver.set_start(moves.map(|m| m.to_array()));
            }

            /// The QP of the last linearisation (the tests compare it with the witness's); after
            /// an SQP step on a reused Hessian, that Hessian with the gradient where it ended.
            pub fn qp(&self) -> &::mpc_runtime::qp::QpProblem<T, #n, #m> {
                self.solver.qp()
            }

            /// The QP a solve would build at `moves`: the model linearised and condensed along
            /// them, in the moves themselves (to inspect the local model; the SQP's last QP is
            /// at the iterate before its answer when it stopped on the gradient alone).
            /// Changes the linearisation, not the moves or the warm start.
            pub fn qp_at(&mut self, state: &#state<T>, moves: &[[T; #nu]; #nc], reference: &#reference<T>, params: &#params<T>) -> Result<&::mpc_runtime::qp::QpProblem<T, #n, #m>, ::mpc_runtime::mpc::SolveError> {
                self.solver.qp_at(moves, state, reference, params)
            }

            /// The objective of `moves` from `state`: the cost of the declared problem with
            /// the model simulated, the soft bounds' slacks at their smallest (the
            /// violations), and the penalties summed over their arrays' entries.
            pub fn objective(state: &#state<T>, moves: &[[T; #nu]; #nc], reference: &#reference<T>, params: &#params<T>) -> T {
                <#kernels<T> as #kernels_trait>::predict(moves, state, reference, params).0
            }

            /// The gradient of [`Self::objective`] in the moves (flat, move by move), exact
            /// where the objective is differentiable (a soft bound exactly at its limit takes
            /// the side without its slack), by the adjoint: one pass simulating `moves` with
            /// the step's Jacobians (no Hessian, no condensing), one sweeping the cost's
            /// gradient back. Overwrites the controller's linearisation (not its moves).
            pub fn objective_gradient(&mut self, state: &#state<T>, moves: &[[T; #nu]; #nc], reference: &#reference<T>, params: &#params<T>) -> Result<[T; #nuc], ::mpc_runtime::mpc::SolveError> {
                <#kernels<T> as #kernels_trait>::check(state, reference, params)?;
                let (_, grad) = <#kernels<T> as #kernels_trait>::value_and_gradient(&mut self.solver.kernels, moves, state, reference, params)?;
                let mut flat = [<T as ::mpc_runtime::Real>::ZERO; #nuc];
                flat.copy_from_slice(grad.as_flattened());
                Ok(flat)
            }

            #[doc = #solve_doc]
            pub fn solve(&mut self, #args) -> Result<#step<T>, ::mpc_runtime::mpc::SolveError> {
                #solve_call.map(::mpc_runtime::__private::step)
            }
        }
    }
}

/// The controller's method docs, which say what its mode does.
struct Docs {
    solve: String,
    start: String,
    set_moves: String,
}

impl Docs {
    fn new(model: &Model, layout: &Layout, unroll: bool) -> Docs {
        let (nominal, taken) = match model.mode.warm_start() {
            WarmStart::Shift => (
                "the previous moves shifted by one stage",
                "shifted by one stage",
            ),
            WarmStart::Previous => ("the previous moves as they were", "as they were"),
        };
        let (start, set_moves) = if model.mode == Mode::Qp {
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
            Mode::Ltv { .. } | Mode::Rti { .. } => format!(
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
        let loop_note = if unroll {
            "unrolled"
        } else {
            "looped over the stages"
        };
        Docs {
            solve: format!(
                "Solves one step: {how}. The condensing is {loop_note}; each QP starts warm from \
                 the previous working set. Allocates nothing and never panics: an unusable \
                 argument or outcome is an `Err`, and leaves the controller as it was."
            ),
            start,
            set_moves,
        }
    }
}

/// `impl Controller`: the controller on flat slices.
fn flat_impl(model: &Model, layout: &Layout, f: &ModelFunctions, x: &Names) -> TokenStream {
    let rt = quote!(::mpc_runtime);
    let real = quote!(::mpc_runtime::Real);
    let name = &x.name;
    let (state, input, params, reference) = (&x.state, &x.input, &x.params, &x.reference);
    let (ns, nu, np, nuc, n) = (x.ns, x.nu, x.np, x.nuc, x.n);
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
                self.solver.set_start(::core::array::from_fn(|j| ::core::array::from_fn(|i| moves[j * #nu + i])));
                Ok(())
            }

            fn reset(&mut self) {
                #name::reset(self)
            }
        }
    };
    flat
}
