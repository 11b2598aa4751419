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
use crate::model::{Limit, Mode, Model};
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
    H(usize, usize),
    G(usize),
    Applies(usize),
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
        StageInputs {
            dynamics,
            observed,
            observed_dx,
            reference,
            applies,
            terminal,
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
            Source::H(a, b) => quote!(self.hsum[#a][#b]),
            Source::G(a) => quote!(self.gsum[#a]),
            Source::Applies(j) => quote!(if k.min(#last) == #j { #one } else { #zero }),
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
        let applies = (0..layout.nc)
            .map(|j| g.input(Source::Applies(j)))
            .collect();
        let input = g.stage_inputs(f, Stage::Loop, applies, terminal);
        let run = Running { sens, h, g: grad };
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
    let per_solve = quote! {
        #start_code
        #start_init
        self.sens = [[#zero; #nuc]; #ns];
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
    let nj = f.jacobian.1.len();
    let no = layout.observed.len();
    let noj = f.observe_jacobian.1.len();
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
                quote!(factor: #rt::qp::QpFactor::from_rows_of_l_inv(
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

    // Simulation (and linearisation) along the nominal moves.
    let simulate = if qp_mode {
        quote!(let next = #name::step(&self.xbar[k], &u, &p);)
    } else {
        quote! {
            let (next, jac) = #name::linearize(&self.xbar[k], &u, &p);
            self.jac[k] = jac;
        }
    };
    let per_stage_model_ops = if qp_mode {
        f.step.operations
    } else {
        f.linearize.operations
    } + f.observe.operations;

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

    let state = type_name(model, "State");
    let input = type_name(model, "Input");
    let params = type_name(model, "Params");
    let reference = type_name(model, "Reference");
    let step = type_name(model, "Step");
    let condense = &cond.per_solve;
    let generated_ops = np * per_stage_model_ops + cond.operations + np * f.step.operations;
    let last_move = nc - 1;
    let factored = cond.hessian.is_some();
    let loop_note = if unroll {
        "unrolled"
    } else {
        "looped over the stages"
    };
    let solve_doc = format!(
        "Solves one step: simulates the model from `state` under the previous moves shifted \
         by one stage{}, condenses ({loop_note}), solves the QP (warm-started from the \
         previous working set) and returns the moves. Allocates nothing and never panics: \
         an unusable argument or outcome is an `Err`, and leaves the controller as it was.",
        if qp_mode {
            ""
        } else {
            ", linearising along the way"
        }
    );
    let (offset_field, offset_init) = if nsoft > 0 {
        (
            quote!(offset: [T; #nsoft],),
            quote!(offset: [#zero; #nsoft],),
        )
    } else {
        (TokenStream::new(), TokenStream::new())
    };
    let (looped_fields, looped_init) = if unroll {
        (TokenStream::new(), TokenStream::new())
    } else {
        (
            quote!(sens: [[T; #nuc]; #ns], hsum: [[T; #nuc]; #nuc], gsum: [T; #nuc],),
            quote!(sens: [[#zero; #nuc]; #ns], hsum: [[#zero; #nuc]; #nuc], gsum: [#zero; #nuc],),
        )
    };
    let fields = quote! {
        qp: #rt::qp::QpProblem<T, #n, #m>,
        solver: #rt::qp::DenseQpSolver<T, #n, #m>,
        #factor_field
        moves: [[T; #nu]; #nc],
        ubar: [T; #nuc],
        xbar: [[T; #ns]; #np1],
        jac: [[T; #nj]; #np],
        obs: [[T; #no]; #np],
        obs_jac: [[T; #noj]; #np],
        #offset_field
        #looped_fields
    };
    let items = quote! {
        impl #name {
            /// A controller in `f64` (`Default` gives any precision, e.g. `f32`).
            pub fn new() -> Self {
                Self::default()
            }

            /// Arithmetic operations per solve of the generated code (simulation,
            /// linearisation, condensing, prediction), counted in the macro.
            pub const GENERATED_OPERATIONS: usize = #generated_ops;

            /// Whether the condensing code is unrolled over the stages (else a loop).
            pub const UNROLLED: bool = #unroll;

            #factor_const
        }

        impl<T: #real + #rt::Scalar> Default for #name<T> {
            fn default() -> Self {
                let mut c = Self {
                    qp: #rt::qp::QpProblem::unconstrained(),
                    solver: #rt::qp::DenseQpSolver::default(),
                    #factor_init
                    moves: [[#zero; #nu]; #nc],
                    ubar: [#zero; #nuc],
                    xbar: [[#zero; #ns]; #np1],
                    jac: [[#zero; #nj]; #np],
                    obs: [[#zero; #no]; #np],
                    obs_jac: [[#zero; #noj]; #np],
                    #offset_init
                    #looped_init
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
                self.solver.reset();
            }

            /// The moves of the last successful solve (the next solve's nominal moves, shifted).
            pub fn moves(&self) -> [#input<T>; #nc] {
                self.moves.map(#input::from_array)
            }

            /// Sets the moves the next solve starts from (shifted by one stage first).
            pub fn set_moves(&mut self, moves: &[#input<T>; #nc]) {
                self.moves = moves.map(|m| m.to_array());
            }

            /// The QP of the last solve (the generic path and the tests compare against it).
            pub fn qp(&self) -> &#rt::qp::QpProblem<T, #n, #m> {
                &self.qp
            }

            #[doc = #solve_doc]
            #[allow(clippy::all, unused_variables, unused_mut)]
            pub fn solve(
                &mut self,
                state: &#state<T>,
                reference: &#reference<T>,
                params: &#params<T>,
            ) -> Result<#step<T>, #rt::mpc::SolveError> {
                use #rt::mpc::{Argument, SolveError};
                let finite = |v: &[T]| v.iter().all(|x| #real::is_finite(*x));
                let x0 = state.to_array();
                if !finite(&x0) {
                    return Err(SolveError::NonFinite(Argument::State));
                }
                let uref = reference.input.to_array();
                if !reference.track.iter().all(|r| finite(r)) || !finite(&uref) {
                    return Err(SolveError::NonFinite(Argument::Reference));
                }
                let uprev = reference.previous_input.to_array();
                if !finite(&uprev) {
                    return Err(SolveError::NonFinite(Argument::PreviousInput));
                }
                if !params.is_finite() {
                    return Err(SolveError::NonFinite(Argument::Params));
                }
                let p = params.scalars();
                // Nominal moves: the previous ones shifted by a stage, the last held.
                for j in 0..#nc {
                    let src = (j + 1).min(#last_move);
                    for i in 0..#nu {
                        self.ubar[j * #nu + i] = self.moves[src][i];
                    }
                }
                self.xbar[0] = x0;
                for k in 0..#np {
                    let m = k.min(#last_move);
                    let u: [T; #nu] = ::core::array::from_fn(|i| self.ubar[m * #nu + i]);
                    #simulate
                    let (obs, obs_jac) = #name::observe(&next, &p);
                    self.obs[k] = obs;
                    self.obs_jac[k] = obs_jac;
                    self.xbar[k + 1] = next;
                }
                let model_finite = self.xbar.iter().all(|r| finite(r))
                    && self.jac.iter().all(|r| finite(r))
                    && self.obs.iter().all(|r| finite(r))
                    && self.obs_jac.iter().all(|r| finite(r));
                if !model_finite {
                    return Err(SolveError::ModelNonFinite);
                }
                #condense
                let mut lo = [-#inf; #nu];
                let mut hi = [#inf; #nu];
                #bounds
                let solution = #qp_solve;
                if let Some(e) = SolveError::from_qp(solution.status) {
                    return Err(e);
                }
                let status = if solution.status == #rt::qp::QpStatus::Solved {
                    #rt::mpc::Status::Converged
                } else {
                    #rt::mpc::Status::MaxIterations
                };
                // Onto the hard bounds, which the QP holds to its tolerance: so that every
                // input is within them exactly.
                let z = solution.z;
                for j in 0..#nc {
                    for i in 0..#nu {
                        let v = j * #nu + i;
                        self.moves[j][i] = #real::min(#real::max(z[v], self.qp.lb[v]), self.qp.ub[v]);
                    }
                }
                let mut x = x0;
                let mut states = [#state::from_array(x0); #np];
                for k in 0..#np {
                    x = #name::step(&x, &self.moves[k.min(#last_move)], &p);
                    states[k] = #state::from_array(x);
                }
                let slacks: [T; #nsoft] = ::core::array::from_fn(|s| z[#nuc + s]);
                Ok(#step {
                    input: #input::from_array(self.moves[0]),
                    moves: self.moves.map(#input::from_array),
                    states,
                    slacks,
                    objective: solution.objective,
                    iterations: solution.iterations,
                    status,
                    max_row_violation: solution.max_row_violation,
                    operations: #name::GENERATED_OPERATIONS
                        + #rt::qp::operations(#n, #m, solution.iterations, #factored),
                })
            }
        }
    };
    let nr = layout.reference.len();
    let track_len = np * nr;
    let npar = f.params;
    let flat = quote! {
        // Index arithmetic over the emitted sizes (`j * 1 + i` for one input).
        #[allow(clippy::identity_op)]
        impl<T: #real + #rt::Scalar> #rt::mpc::Controller<T> for #name<T> {
            fn solve_flat(
                &mut self,
                a: &#rt::mpc::Arguments<'_, T>,
                decision: &mut [T],
            ) -> Result<#rt::mpc::Status, #rt::mpc::SolveError> {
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
                let params = #params::from_scalars(::core::array::from_fn(|i| a.params[i]));
                let step = self.solve(&state, &reference, &params)?;
                for (j, m) in step.moves.iter().enumerate() {
                    for (i, v) in m.to_array().iter().enumerate() {
                        decision[j * #nu + i] = *v;
                    }
                }
                for (s, v) in step.slacks.iter().enumerate() {
                    decision[#nuc + s] = *v;
                }
                Ok(step.status)
            }

            fn set_moves_flat(&mut self, moves: &[T]) -> Result<(), #rt::mpc::SolveError> {
                if moves.len() != #nuc {
                    return Err(#rt::mpc::SolveError::Dimensions);
                }
                self.moves = ::core::array::from_fn(|j| ::core::array::from_fn(|i| moves[j * #nu + i]));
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
