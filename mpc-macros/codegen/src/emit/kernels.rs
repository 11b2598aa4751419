//! The kernels of one controller, the problem-specific half of the runtime's driver:
//! `init`, `check`, `linearize` (simulate and linearise along given moves), `condense`,
//! `bounds`, `factor`, the objective and its adjoint gradient, and their workspace. The
//! condensing is printed by [`super::condensing`].

use proc_macro2::TokenStream;
use quote::{format_ident, quote};

use super::code::constant;
use super::condensing::{CondensingCode, stage_move, starts_block};
use super::costs::Costs;
use super::solver::Names;
use crate::condense::{Entry, Layout, ModelFunctions, PenaltyFunction};
use crate::model::{Limit, Mode, Model, Quantity};

/// The kernels of one controller: their workspace struct and their `Kernels` impl.
pub(super) struct KernelCode<'a> {
    pub(super) model: &'a Model,
    pub(super) layout: &'a Layout,
    pub(super) f: &'a ModelFunctions,
    pub(super) x: &'a Names,
    pub(super) costs: &'a Costs,
    pub(super) cond: &'a CondensingCode,
    /// Where mode `qp`'s constant factor comes from, if the workspace keeps one.
    pub(super) factor: ConstantFactor,
}

/// Where mode `qp`'s constant factor of the Hessian comes from.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum ConstantFactor {
    /// None kept: the Hessian changes, or it is not constant.
    None,
    /// Computed in the macro and emitted (the unrolled condensing's constants).
    Emitted,
    /// Computed when the controller is made, from the Hessian's emitted table (the looped
    /// condensing): a factor of `N^2` literals is not emitted.
    AtConstruction,
    /// Computed with each condensing (the stage-wise one, by its Riccati recursion).
    PerSolve,
}

impl KernelCode<'_> {
    /// The step the prediction takes: the plant's, or the closed loop's under `feedback`.
    fn step(&self) -> syn::Ident {
        match self.f.closed_step {
            Some(_) => format_ident!("closed_step"),
            None => format_ident!("step"),
        }
    }

    /// The workspace struct, and its impls.
    pub(super) fn emit(&self) -> (TokenStream, TokenStream) {
        let x = self.x;
        let (name, kernels, kernels_trait) = (&x.name, &x.kernels, &x.kernels_trait);
        let (state, reference, params) = (&x.state, &x.reference, &x.params);
        let (ns, np, n) = (x.ns, x.np, x.n);
        let (fields, blank) = self.workspace();
        let blocks = self.model.blocks.iter();
        let doc = format!("The kernels of [`{name}`]'s problem and their workspace.");
        let exact = self.layout.exact_hessian.then(|| {
            quote!(
                const EXACT_HESSIAN: bool = true;
            )
        });
        let hard_rows = self.layout.hard_rows();
        let hard_rows = (hard_rows > 0).then(|| quote!(const HARD_ROWS: usize = #hard_rows;));
        let exact_penalty = self.exact_penalty();
        let shared_slacks = self.shared_slacks();
        let stage_runs = self.stage_runs();
        let factor = match self.factor {
            ConstantFactor::None => None,
            ConstantFactor::Emitted => Some(quote!(Some(&self.factor))),
            // A factorisation that failed (in a lower precision than the macro's check)
            // leaves the solver to factorise, and report, each solve.
            ConstantFactor::AtConstruction | ConstantFactor::PerSolve => {
                Some(quote!(self.factored.then_some(&self.factor)))
            }
        }
        .map(|body| {
            quote! {
                fn factor(&self) -> Option<&::mpc_runtime::qp::QpFactor<T, #n>> {
                    #body
                }
            }
        });
        let gauss_newton = self.gauss_newton();
        let shooting = self.shooting();
        let applied_input = self.applied_input();
        let methods = [
            self.init(),
            self.check(),
            self.linearize(),
            self.condense(),
            self.bounds(),
            self.increment_limits(),
            self.gradient(),
            self.move_terms_gradient(),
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
            impl<T: ::mpc_runtime::Real + ::mpc_runtime::Scalar> #kernels_trait for #kernels<T> {
                type State = #state<T>;
                type Reference = #reference<T>;
                type Params = #params<T>;
                type States = [[T; #ns]; #np];
                const BLOCKS: &'static [usize] = &[ #( #blocks ),* ];
                const LINEARIZATION_OPERATIONS: usize = #name::GENERATED_OPERATIONS;
                const GRADIENT_OPERATIONS: usize = #name::GRADIENT_OPERATIONS;
                const OBJECTIVE_OPERATIONS: usize = #name::OBJECTIVE_OPERATIONS;
                const BLANK: Self = Self { #blank };
                #exact
                #hard_rows
                #exact_penalty
                #shared_slacks
                #stage_runs

                #( #methods )*
                #gauss_newton
                #factor
                #shooting
                #applied_input

                fn states(&self) -> [[T; #ns]; #np] {
                    ::core::array::from_fn(|k| self.xbar[k + 1])
                }
            }
        };
        (types, impls)
    }

    /// Multiple shooting: the largest defect of the last linearisation, and the next solve's
    /// states, the last linearisation's prediction of the answer's moves (`xbar + o + S (U -
    /// ubar)`, rolled out stage by stage with the stored Jacobians and defects), shifted by a
    /// stage with the moves (the last node the model's step from the one before it).
    fn shooting(&self) -> Option<TokenStream> {
        if !self.layout.multiple_shooting {
            return None;
        }
        let (x, f) = (self.x, self.f);
        let (name, params, moves_ty) = (&x.name, &x.params, x.moves());
        let (ns, nu, np) = (x.ns, x.nu, x.np);
        let step = self.step();
        let zero = quote!(<T as ::mpc_runtime::Real>::ZERO);
        let entry = |e: &Entry| match *e {
            Entry::Constant(0.0) => None,
            Entry::Constant(v) => Some(constant(&quote!(T), v)),
            Entry::Variable(i) => Some(quote!(self.jac[k][#i])),
        };
        let rows = (0..ns).map(|i| {
            let mut sum = quote!(self.defect[k][#i]);
            for m in 0..ns + nu {
                let (e, v) = if m < ns {
                    (&f.jacobian.0[i * ns + m], quote!(dx[#m]))
                } else {
                    let j = m - ns;
                    (&f.jacobian.0[ns * ns + i * nu + j], quote!(du[#j]))
                };
                if let Some(c) = entry(e) {
                    sum = quote!(#sum + #c * #v);
                }
            }
            sum
        });
        let (at_stage, stage_move) = (at_stage(self.model), stage_move(self.layout));
        let last = np - 1;
        Some(quote! {
            const MULTIPLE_SHOOTING: bool = true;

            fn max_defect(&self) -> T {
                let mut worst = #zero;
                for d in self.defect.as_flattened() {
                    worst = ::mpc_runtime::Real::max(worst, ::mpc_runtime::Real::abs(*d));
                }
                worst
            }

            fn nodes(&self) -> Option<[[T; #ns]; #np]> {
                self.nodes
            }

            fn set_nodes(&mut self, nodes: Option<[[T; #ns]; #np]>) {
                self.nodes = nodes;
            }

            fn keep_nodes(&mut self, ubar: &#moves_ty, moves: &#moves_ty, warm_start: ::mpc_runtime::mpc::WarmStart, params: &#params<T>) {
                let p = params.scalars();
                let mut dx = [#zero; #ns];
                let mut nodes = [[#zero; #ns]; #np];
                let mut after = [#zero; #ns];
                for k in 0..#np {
                    #at_stage
                    let m = #stage_move;
                    let du: [T; #nu] = ::core::array::from_fn(|i| moves[m][i] - ubar[m][i]);
                    dx = [ #( #rows ),* ];
                    nodes[k] = ::core::array::from_fn(|i| self.xbar[k + 1][i] + dx[i]);
                    if k == #last {
                        after = #name::#step(&nodes[k], &moves[m], &p);
                    }
                }
                if warm_start == ::mpc_runtime::mpc::WarmStart::Shift {
                    for k in 1..#np {
                        nodes[k - 1] = nodes[k];
                    }
                    nodes[#last] = after;
                }
                self.nodes = Some(nodes);
            }
        })
    }

    /// The slacks of the pure exact penalty (`soft(w, l2 = 0)`), as runs, if any.
    fn exact_penalty(&self) -> Option<TokenStream> {
        let (layout, nuc) = (self.layout, self.x.nuc);
        let runs: Vec<TokenStream> = (layout.soft.iter().enumerate())
            .filter(|(_, side)| side.l2 == 0.0)
            .map(|(s, side)| {
                let (first, count) = (nuc + layout.slack_base(s), side.slacks());
                quote!((#first, #count))
            })
            .collect();
        (!runs.is_empty())
            .then(|| quote!(const EXACT_PENALTY: &'static [(usize, usize)] = &[ #( #runs ),* ];))
    }

    /// Where a side has one slack for all its rows: the soft rows' count and, per soft side,
    /// its first row, its rows, its first slack variable and whether they share it.
    /// The rows of each bound on states and outputs and their own slacks, for the working
    /// set's shift.
    fn stage_runs(&self) -> Option<TokenStream> {
        let (layout, nuc) = (self.layout, self.x.nuc);
        let soft = layout.soft.len();
        let runs: Vec<TokenStream> = layout
            .sides()
            .enumerate()
            .map(|(s, side)| {
                let (row, count) = (layout.side_base(s), side.rows());
                let slack = match s < soft && side.slacks() == count {
                    true => {
                        let v = nuc + layout.slack_base(s);
                        quote!(Some(#v))
                    }
                    false => quote!(None),
                };
                quote!(::mpc_runtime::qp::StageRun { row: #row, count: #count, slack: #slack })
            })
            .collect();
        (!runs.is_empty()).then(|| {
            quote!(const STAGE_RUNS: &'static [::mpc_runtime::qp::StageRun] = &[ #( #runs ),* ];)
        })
    }

    fn shared_slacks(&self) -> Option<TokenStream> {
        let (layout, nuc) = (self.layout, self.x.nuc);
        if !layout.shares_slacks() {
            return None;
        }
        let rows = layout.soft_rows();
        let runs = layout.soft.iter().enumerate().map(|(s, side)| {
            let (first, count, slack, shared) = (
                layout.side_base(s),
                side.rows(),
                nuc + layout.slack_base(s),
                side.per_horizon,
            );
            quote!((#first, #count, #slack, #shared))
        });
        Some(quote! {
            const SOFT_ROWS: usize = #rows;
            const SOFT_SIDES: &'static [(usize, usize, usize, bool)] = &[ #( #runs ),* ];
        })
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
        let mut blank = quote! {
            xbar: [[#zero; #ns]; #np1],
            jac: [[#zero; #nj]; #np],
            obs: [[#zero; #no]; #np],
            obs_jac: [[#zero; #noj]; #np],
        };
        for (j, pf) in f.penalties.iter().enumerate() {
            let (fh, fg) = (format_ident!("pen{}_h", j), format_ident!("pen{}_g", j));
            let (na, nh) = (pf.args.len(), pf.hessian_entries());
            if pf.constant_hessian.is_none() {
                fields.extend(quote!(#fh: [[T; #nh]; #np],));
                blank.extend(quote!(#fh: [[#zero; #nh]; #np],));
            }
            fields.extend(quote!(#fg: [[T; #na]; #np],));
            blank.extend(quote!(#fg: [[#zero; #na]; #np],));
        }
        if layout.multiple_shooting {
            fields.extend(quote!(nodes: Option<[[T; #ns]; #np]>, defect: [[T; #ns]; #np],));
            blank.extend(quote!(nodes: None, defect: [[#zero; #ns]; #np],));
            if !self.cond.unrolled {
                fields.extend(quote!(drift: [T; #ns],));
                blank.extend(quote!(drift: [#zero; #ns],));
            }
        }
        let nrows = layout.predicted_rows();
        if nrows > 0 {
            fields.extend(quote!(offset: [T; #nrows],));
            blank.extend(quote!(offset: [#zero; #nrows],));
        }
        if !self.cond.unrolled && !self.cond.adjoint && !self.cond.stagewise {
            fields.extend(quote!(sens: [[T; #nuc]; #ns],));
            blank.extend(quote!(sens: [[#zero; #nuc]; #ns],));
            if self.cond.sums_hessian {
                fields.extend(quote!(hsum: [[T; #nuc]; #nuc],));
                blank.extend(quote!(hsum: [[#zero; #nuc]; #nuc],));
            }
            fields.extend(quote!(gsum: [T; #nuc],));
            blank.extend(quote!(gsum: [#zero; #nuc],));
            if layout.exact_hessian {
                let pairs = layout.move_pairs();
                fields.extend(quote!(curv: [[T; #pairs]; #ns],));
                blank.extend(quote!(curv: [[#zero; #pairs]; #ns],));
            }
        }
        match self.factor {
            ConstantFactor::None => {}
            ConstantFactor::Emitted => {
                fields.extend(quote!(factor: ::mpc_runtime::qp::QpFactor<T, #n>,));
                blank.extend(quote!(factor: ::mpc_runtime::qp::QpFactor::zeros(),));
            }
            ConstantFactor::AtConstruction | ConstantFactor::PerSolve => {
                fields.extend(quote!(factor: ::mpc_runtime::qp::QpFactor<T, #n>, factored: bool,));
                blank.extend(quote! {
                    factor: ::mpc_runtime::qp::QpFactor::zeros(),
                    factored: false,
                });
            }
        }
        if self.cond.stagewise {
            let nu = x.nu;
            fields.extend(quote!(stages: ::mpc_runtime::stagewise::LqStages<T, #ns, #nu, #np>,));
            blank.extend(quote!(stages: ::mpc_runtime::stagewise::LqStages::BLANK,));
            if nrows > 0 {
                fields.extend(quote! {
                    row_c: [[[T; #ns]; #no]; #np],
                    row_d: [[[T; #nu]; #no]; #np],
                    row_y: [[T; #no]; #np],
                });
                blank.extend(quote! {
                    row_c: [[[#zero; #ns]; #no]; #np],
                    row_d: [[[#zero; #nu]; #no]; #np],
                    row_y: [[#zero; #no]; #np],
                });
            }
        }
        (fields, blank)
    }

    /// What never changes in the QP: the slacks' weights and bounds, the rows' slack and
    /// increment coefficients, and whatever the condensing found constant.
    fn init(&self) -> TokenStream {
        let (layout, x) = (self.layout, self.x);
        let (nu, nc, nuc, n, m) = (x.nu, x.nc, x.nuc, x.n, x.m);
        let t = |v: f64| constant(&quote!(T), v);
        let mut init = self.cond.init.clone();
        for (s, side) in layout.soft.iter().enumerate() {
            let l1 = t(side.weight);
            let l2 = t(2.0 * side.l2);
            let sign = t(if side.upper { -1.0 } else { 1.0 });
            let (base, rows, slack) = (layout.side_base(s), side.rows(), layout.slack_base(s));
            // Row `k`'s slack: its own, or the side's one (`per_horizon`).
            let v = if side.per_horizon {
                quote!(#nuc + #slack)
            } else {
                quote!(#nuc + #slack + k)
            };
            init.extend(quote! {
                for k in 0..#rows {
                    let (v, r) = (#v, #base + k);
                    qp.h[v][v] = #l2;
                    qp.g[v] = #l1;
                    qp.lb[v] = <T as ::mpc_runtime::Real>::ZERO;
                    qp.a[r][v] = #sign;
                }
            });
        }
        let (rows, nrate) = (layout.predicted_rows(), layout.rate.len());
        for (t, (i, _, _, _)) in layout.rate.iter().enumerate() {
            init.extend(quote! {
                for j in 1..#nc {
                    let r = #rows + (j - 1) * #nrate + #t;
                    qp.a[r][j * #nu + #i] = <T as ::mpc_runtime::Real>::ONE;
                    qp.a[r][(j - 1) * #nu + #i] = -<T as ::mpc_runtime::Real>::ONE;
                }
            });
        }
        match self.factor {
            ConstantFactor::AtConstruction => {
                init.extend(quote!(self.factored = self.factor.refactor(&qp.h).is_ok();));
            }
            ConstantFactor::Emitted => {
                let (name, private) = (&x.name, super::private());
                init.extend(quote! {
                    #private::block_factor(&mut self.factor, &#name::FACTOR, #name::SLACK_FACTOR);
                });
            }
            ConstantFactor::None | ConstantFactor::PerSolve => {}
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
        let at_stage = at_stage(self.model);
        let (model, f, x) = (self.model, self.f, self.x);
        let (name, args, moves_ty) = (&x.name, x.arguments(), x.moves());
        let (np, stage_move) = (x.np, stage_move(self.layout));
        let step = self.step();
        let simulate = if model.mode == Mode::Qp {
            quote!(let next = #name::#step(&self.xbar[k], &u, &p);)
        } else {
            quote! {
                let (next, jac) = #name::linearize(&self.xbar[k], &u, &p);
                finite_model = finite_model & finite(&jac);
                self.jac[k] = jac;
            }
        };
        let mut penalties = TokenStream::new();
        for (j, pf) in f.penalties.iter().enumerate() {
            penalties.extend(self.penalty_derivatives(j, pf));
        }
        let (stage, moves) = (&self.costs.stage, &self.costs.moves);
        let terminal = Costs::at_terminal(&self.costs.terminal, np);
        let (prologue, before) = (pass_prologue(), &self.costs.before);
        let ns = x.ns;
        let zero = quote!(<T as ::mpc_runtime::Real>::ZERO);
        // Multiple shooting: the stage's state is the given node, its defect kept.
        let shoot = self.layout.multiple_shooting.then(|| {
            quote! {
                finite_model = finite_model & finite(&next);
                let next = match nodes {
                    Some(nodes) if at_nodes => {
                        let node = nodes[k];
                        self.defect[k] = ::core::array::from_fn(|i| next[i] - node[i]);
                        node
                    }
                    _ => {
                        self.defect[k] = [#zero; #ns];
                        next
                    }
                };
            }
        });
        let (at_nodes, nodes) = if self.layout.multiple_shooting {
            (quote!(at_nodes), Some(quote!(let nodes = self.nodes;)))
        } else {
            (quote!(_at_nodes), None)
        };
        quote! {
            #[inline(always)]
            fn linearize(&mut self, moves: &#moves_ty, #at_nodes: bool, #args) -> Result<T, ::mpc_runtime::mpc::SolveError> {
                #prologue
                #nodes
                #before
                for k in 0..#np {
                    #at_stage
                    let u = moves[#stage_move];
                    #simulate
                    #shoot
                    let (obs, obs_jac) = #name::observe(&next, &u, &p);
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

    /// Penalty `j`'s derivatives at stage `k` of `linearize`, summed over its array's
    /// entries and stored: its gradient, and its Hessian unless that is a constant (clipped
    /// to its semidefinite part unless the Hessian is exact). A penalty taken once per move
    /// stores zeros at the other stages.
    fn penalty_derivatives(&self, j: usize, pf: &PenaltyFunction) -> TokenStream {
        let private = super::private();
        let (model, layout, name) = (self.model, self.layout, &self.x.name);
        let zero = quote!(<T as ::mpc_runtime::Real>::ZERO);
        let (fh, fg) = (format_ident!("pen{}_h", j), format_ident!("pen{}_g", j));
        let (na, nh) = (pf.args.len(), pf.hessian_entries());
        let entries = penalty_entries(model, pf);
        let sum = if pf.constant_hessian.is_some() {
            gradient_sum(model, name, j, pf, &quote!(u))
        } else {
            let fname = format_ident!("penalty{}", j);
            // The exact Hessian takes the penalty's own; Gauss-Newton its semidefinite part.
            let clip = (!layout.exact_hessian)
                .then(|| quote!(let hess = #private::clip_psd::<T, #na, #nh>(&hess);));
            quote! {
                for e in #entries {
                    let (value, grad, hess) = #name::#fname(&next, &u, &p, &e);
                    cost += value;
                    #clip
                    for i in 0..#nh { h[i] += hess[i]; }
                    for i in 0..#na { g[i] += grad[i]; }
                }
            }
        };
        let sum = taken_only(layout, pf, sum);
        match pf.constant_hessian {
            Some(_) => quote! {
                let mut g = [#zero; #na];
                #sum
                finite_model = finite_model & finite(&g);
                self.#fg[k] = g;
            },
            None => quote! {
                let mut h = [#zero; #nh];
                let mut g = [#zero; #na];
                #sum
                finite_model = finite_model & finite(&h) & finite(&g);
                self.#fh[k] = h;
                self.#fg[k] = g;
            },
        }
    }

    /// The condensing of the last linearisation.
    fn condense(&self) -> TokenStream {
        let x = self.x;
        let (reference, moves_ty, n, m) = (&x.reference, x.moves(), x.n, x.m);
        let code = match self.cond.adjoint {
            true => self.adjoint_condense(),
            false => self.cond.per_solve.clone(),
        };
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
        let private = super::private();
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
            if pf.constant_hessian.is_some() {
                continue;
            }
            let fh = format_ident!("pen{}_h", j);
            let (na, nh) = (pf.args.len(), pf.hessian_entries());
            body.extend(quote!(self.#fh[k] = #private::clip_psd::<T, #na, #nh>(&self.#fh[k]);));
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
    /// for the first move; the increment rows' limits; the limits of the rows of the bounds
    /// on states and outputs (soft, then hard) less the condensed offsets.
    fn bounds(&self) -> TokenStream {
        let (layout, x) = (self.layout, self.x);
        let (nu, nc, n, m) = (x.nu, x.nc, x.n, x.m);
        let (reference, params) = (&x.reference, &x.params);
        let real = quote!(::mpc_runtime::Real);
        let input = layout.input_bounds.iter().map(|(i, lo, hi)| (*i, lo, hi));
        let (lo, hi) = per_input(input, nu);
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
        let (nrows, nrate) = (layout.predicted_rows(), layout.rate.len());
        for (t, (i, lo, hi, from_previous)) in layout.rate.iter().enumerate() {
            if let Some(lo) = limit_expr(lo) {
                if *from_previous {
                    body.extend(quote!(qp.lb[#i] = #real::max(qp.lb[#i], uprev[#i] + #lo);));
                }
                body.extend(
                    quote!(for j in 1..#nc { qp.lba[#nrows + (j - 1) * #nrate + #t] = #lo; }),
                );
            }
            if let Some(hi) = limit_expr(hi) {
                if *from_previous {
                    body.extend(quote!(qp.ub[#i] = #real::min(qp.ub[#i], uprev[#i] + #hi);));
                }
                body.extend(
                    quote!(for j in 1..#nc { qp.uba[#nrows + (j - 1) * #nrate + #t] = #hi; }),
                );
            }
        }
        for (s, side) in layout.sides().enumerate() {
            let (base, end) = (layout.side_base(s), layout.side_base(s) + side.rows());
            let Some(limit) = limit_expr(&side.limit) else {
                continue;
            };
            let set = if side.upper {
                quote!(qp.uba[r] = #limit - self.offset[r];)
            } else {
                quote!(qp.lba[r] = #limit - self.offset[r];)
            };
            body.extend(quote! {
                for r in #base..#end {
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

    /// Under `feedback`, the input the first stage applies, within the input bounds.
    fn applied_input(&self) -> Option<TokenStream> {
        self.layout.feedback.as_ref()?;
        let x = self.x;
        let (name, nu, moves_ty) = (&x.name, x.nu, x.moves());
        let (state, params) = (&x.state, &x.params);
        let bounds = self.model.bounds.iter().filter_map(|b| match b.quantity {
            Quantity::Input(i) => Some((i, &b.lower, &b.upper)),
            _ => None,
        });
        let (lo, hi) = per_input(bounds, nu);
        Some(quote! {
            fn applied_input(moves: &#moves_ty, state: &#state<T>, params: &#params<T>) -> [T; #nu] {
                let p = params.scalars();
                let (lo, hi): ([T; #nu], [T; #nu]) = (#lo, #hi);
                let u = #name::applied_input(&state.to_array(), &moves[0]);
                ::core::array::from_fn(|i| ::mpc_runtime::Real::min(::mpc_runtime::Real::max(u[i], lo[i]), hi[i]))
            }
        })
    }

    /// Per input, the limits of its increments between moves.
    fn increment_limits(&self) -> TokenStream {
        let x = self.x;
        let (nu, params) = (x.nu, &x.params);
        let rate = self.layout.rate.iter().map(|(i, lo, hi, _)| (*i, lo, hi));
        let (lo, hi) = per_input(rate, nu);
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
        let at_stage = at_stage(self.model);
        let x = self.x;
        let (name, args, moves_ty) = (&x.name, x.arguments(), x.moves());
        let np = x.np;
        let stage_move = stage_move(self.layout);
        let (forward, sweep) = self.backward_sweep(&self.costs.stage_derivative);
        let (stage, moves) = (&self.costs.stage, &self.costs.moves);
        let terminal = Costs::at_terminal(&self.costs.terminal, np);
        let (prologue, before) = (pass_prologue(), &self.costs.before);
        let nu = x.nu;
        quote! {
            fn value_and_gradient(&mut self, moves: &#moves_ty, #args) -> Result<(T, #moves_ty), ::mpc_runtime::mpc::SolveError> {
                #prologue
                #before
                for k in 0..#np {
                    #at_stage
                    let (next, jac) = #name::linearize(&self.xbar[k], &moves[#stage_move], &p);
                    self.jac[k] = jac;
                    let (obs, obs_jac) = #name::observe(&next, &moves[#stage_move], &p);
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
                #sweep
                #moves
                if !finite(&grad) {
                    return Err(::mpc_runtime::mpc::SolveError::ModelNonFinite);
                }
                Ok((cost, ::core::array::from_fn(|j| ::core::array::from_fn(|i| grad[j * #nu + i]))))
            }
        }
    }

    /// The adjoint's two halves over a linearisation's stored stages (`self.obs`,
    /// `self.obs_jac`, `self.jac`, the penalties' gradients): what a forward pass must store
    /// of the penalties, and the backward sweep into the flat `grad` (the moves' terms
    /// included), the stage terms' derivatives in the observed quantities given by
    /// `derivative` (into `dy`, at `obs`).
    fn backward_sweep(&self, derivative: &TokenStream) -> (TokenStream, TokenStream) {
        let (model, f, x) = (self.model, self.f, self.x);
        let name = &x.name;
        let (ns, nu, np, nuc) = (x.ns, x.nu, x.np, x.nuc);
        let no = self.layout.observed.len();
        let stage_move = stage_move(self.layout);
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
        // An output of the inputs: `D' dy` enters the move that made the state.
        let d_entries = &f.observe_jacobian.0[no * ns..];
        if d_entries.iter().any(|e| *e != Entry::Constant(0.0)) {
            let d_rows = (0..no).map(|o| {
                let row = (0..nu).map(|i| entry_expr(&d_entries[o * nu + i], &obs_jac_at));
                quote!([ #( #row ),* ])
            });
            backward.extend(quote! {
                let d: [[T; #nu]; #no] = [ #( #d_rows ),* ];
                for o in 0..#no {
                    for i in 0..#nu {
                        grad[#stage_move * #nu + i] += dy[o] * d[o][i];
                    }
                }
            });
        }
        for (j, pf) in f.penalties.iter().enumerate() {
            let fg = format_ident!("pen{}_g", j);
            let na = pf.args.len();
            let input = quote!(moves[#stage_move]);
            let sum = taken_only(self.layout, pf, gradient_sum(model, name, j, pf, &input));
            forward.extend(quote! {
                let mut g = [#zero; #na];
                #sum
                finite_model = finite_model & finite(&g);
                self.#fg[k] = g;
            });
            // A state argument's gradient enters the costate, an input's the move's (the
            // states come first among the arguments).
            let (states, inputs): (Vec<usize>, Vec<usize>) = pf.args.iter().partition(|v| **v < ns);
            if !states.is_empty() {
                backward.extend(quote! {
                    for (i, s) in [ #( #states ),* ].iter().enumerate() {
                        lambda[*s] += self.#fg[k][i];
                    }
                });
            }
            if !inputs.is_empty() {
                let first = states.len();
                let inputs = inputs.iter().map(|v| v - ns);
                backward.extend(quote! {
                    for (i, v) in [ #( #inputs ),* ].iter().enumerate() {
                        grad[#stage_move * #nu + *v] += self.#fg[k][#first + i];
                    }
                });
            }
        }
        let terminal_derivative = Costs::at_terminal(&self.costs.terminal_derivative, np);
        let moves_gradient = &self.costs.moves_gradient;
        let sweep = quote! {
            let mut grad = [#zero; #nuc];
            let mut lambda = [#zero; #ns];
            for k in (0..#np).rev() {
                let obs = &self.obs[k];
                let mut dy = [#zero; #no];
                #derivative
                #terminal_derivative
                let c: [[T; #ns]; #no] = [ #( #c_rows ),* ];
                for o in 0..#no {
                    for i in 0..#ns {
                        lambda[i] += dy[o] * c[o][i];
                    }
                }
                #backward
                let b: [[T; #nu]; #ns] = [ #( #b_rows ),* ];
                let m = #stage_move;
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
        };
        (forward, sweep)
    }

    /// Mode `qp` looped, per solve: the smooth objective's gradient at `ubar` (its tracking,
    /// terminal, penalty and move terms; the soft bounds are the slacks') by the adjoint
    /// over the linearisation just made (the driver subtracts `H ubar`), and each row's
    /// offset `y(ubar) - a' ubar` from its observed value, against the constant Hessian and
    /// coefficients already in the QP: `O(Np ns^2 + Nc nu rows)` operations and as much
    /// code at every horizon, where condensing anew would take `O(Np ns^2 Nc nu)`.
    fn adjoint_condense(&self) -> TokenStream {
        let (layout, x) = (self.layout, self.x);
        let (nu, nuc) = (x.nu, x.nuc);
        let (_, sweep) = self.backward_sweep(&self.costs.tracking_derivative);
        let mut offsets = TokenStream::new();
        for (s, side) in layout.sides().enumerate() {
            let (base, o) = (layout.side_base(s), side.observed);
            let (first, last) = (side.first, side.last);
            offsets.extend(quote! {
                for k in #first..=#last {
                    let r = #base + k - #first;
                    let mut v = self.obs[k][#o];
                    for c in 0..#nuc {
                        v -= qp.a[r][c] * moves[c / #nu][c % #nu];
                    }
                    self.offset[r] = v;
                }
            });
        }
        quote! {
            #sweep
            qp.g[..#nuc].copy_from_slice(&grad);
            #offsets
        }
    }

    /// The gradient of the input and increment terms alone, for the stopping test.
    fn move_terms_gradient(&self) -> TokenStream {
        let x = self.x;
        let (reference, moves_ty, nu, nuc) = (&x.reference, x.moves(), x.nu, x.nuc);
        let gradient = &self.costs.moves_gradient;
        let zero = quote!(<T as ::mpc_runtime::Real>::ZERO);
        quote! {
            fn move_terms_gradient(moves: &#moves_ty, reference: &#reference<T>) -> #moves_ty {
                let uref = reference.input.to_array();
                let uprev = reference.previous_input.to_array();
                let mut grad = [#zero; #nuc];
                #gradient
                ::core::array::from_fn(|j| ::core::array::from_fn(|i| grad[j * #nu + i]))
            }
        }
    }

    /// The objective of `moves` from `state` with the model simulated, the soft bounds'
    /// slacks at their smallest (the violations) and the penalties summed over their
    /// arrays' entries; the hard bounds' violation; the states it simulated (inlined, so
    /// that the objective alone stores none).
    fn predict(&self) -> TokenStream {
        let at_stage = at_stage(self.model);
        let (model, f, x) = (self.model, self.f, self.x);
        let (name, args, moves_ty) = (&x.name, x.arguments(), x.moves());
        let (ns, np, stage_move) = (x.ns, x.np, stage_move(self.layout));
        let step = self.step();
        let zero = quote!(<T as ::mpc_runtime::Real>::ZERO);
        let penalties: TokenStream = f
            .penalties
            .iter()
            .enumerate()
            .map(|(j, pf)| {
                let vname = format_ident!("penalty{}_value", j);
                let entries = penalty_entries(model, pf);
                let sum = quote! {
                    for e in #entries {
                        cost += #name::#vname(&x, &moves[#stage_move], &p, &e);
                    }
                };
                taken_only(self.layout, pf, sum)
            })
            .collect();
        let (stage, moves) = (&self.costs.stage, &self.costs.moves);
        let (hard, before) = (&self.costs.hard_violation, &self.costs.before);
        let applied = self
            .layout
            .feedback
            .as_ref()
            .map(|_| quote!(let applied = #name::applied_input(&x, &moves[#stage_move]);));
        let terminal = Costs::at_terminal(&self.costs.terminal, np);
        quote! {
            #[inline(always)]
            fn predict(moves: &#moves_ty, #args) -> (T, T, [[T; #ns]; #np]) {
                let p = params.scalars();
                let uref = reference.input.to_array();
                let uprev = reference.previous_input.to_array();
                let mut cost = #zero;
                let mut violation = #zero;
                #before
                let mut x = state.to_array();
                let mut states = [[#zero; #ns]; #np];
                for k in 0..#np {
                    #at_stage
                    #applied
                    x = #name::#step(&x, &moves[#stage_move], &p);
                    states[k] = x;
                    let obs = #name::observed(&x, &moves[#stage_move], &p);
                    #stage
                    #terminal
                    #penalties
                    #hard
                }
                #moves
                (cost, violation, states)
            }
        }
    }
}

/// Where the model takes values per stage, the line that gives stage `k` its parameters
/// (the scalars, then each value's `k`-th) in place of the scalars alone.
fn at_stage(model: &Model) -> Option<TokenStream> {
    (model.staged().next().is_some()).then(|| quote!(let p = params.at(k);))
}

/// What a pass along the horizon starts with: the finiteness test, the run-time values, the
/// cost's accumulator, the model's finiteness (the values are checked as they are made; the
/// state, by `check`), and the state as the first point of the trajectory.
fn pass_prologue() -> TokenStream {
    let real = quote!(::mpc_runtime::Real);
    quote! {
        let finite = |v: &[T]| v.iter().fold(true, |ok, x| ok & #real::is_finite(*x));
        let p = params.scalars();
        let uref = reference.input.to_array();
        let uprev = reference.previous_input.to_array();
        let mut cost = <T as #real>::ZERO;
        let mut finite_model = true;
        self.xbar[0] = state.to_array();
    }
}

/// Penalty `j`'s value and gradient at `(next, input)`, summed over its array's entries into
/// `cost` and `g`.
fn gradient_sum(
    model: &Model,
    name: &syn::Ident,
    j: usize,
    pf: &PenaltyFunction,
    input: &TokenStream,
) -> TokenStream {
    let gname = format_ident!("penalty{}_gradient", j);
    let (na, entries) = (pf.args.len(), penalty_entries(model, pf));
    quote! {
        for e in #entries {
            let (value, grad) = #name::#gname(&next, &#input, &p, &e);
            cost += value;
            for i in 0..#na { g[i] += grad[i]; }
        }
    }
}

/// `code` where a penalty is taken: for one taken once per move, guarded by stage `k`
/// starting its block.
fn taken_only(layout: &Layout, pf: &PenaltyFunction, code: TokenStream) -> TokenStream {
    if !pf.once_per_move {
        return code;
    }
    let starts = starts_block(layout);
    quote!(if #starts { #code })
}

/// The name of run-time array `k` (among the arrays): its field in the params record.
fn array_name(model: &Model, k: usize) -> syn::Ident {
    model.arrays().nth(k).expect("validated array").0.clone()
}

/// The entries a penalty sums over at a stage: its array's in use, or one empty entry.
fn penalty_entries(model: &Model, pf: &PenaltyFunction) -> TokenStream {
    match &pf.array {
        Some((k, _)) => {
            let field = array_name(model, *k);
            quote!(params.#field.as_slice().iter().map(|e| e.to_array()))
        }
        None => quote!(::core::iter::once([<T as ::mpc_runtime::Real>::ZERO; 0])),
    }
}

pub(super) fn limit_expr(l: &Limit) -> Option<TokenStream> {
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
fn per_input<'a>(
    bounds: impl Iterator<Item = (usize, &'a Limit, &'a Limit)> + Clone,
    nu: usize,
) -> (TokenStream, TokenStream) {
    let side = |upper: bool| {
        let items = (0..nu).map(|i| {
            let limits = bounds
                .clone()
                .filter(|(j, _, _)| *j == i)
                .filter_map(|(_, lo, hi)| limit_expr(if upper { hi } else { lo }))
                .collect();
            tightest(limits, upper)
        });
        quote!([ #( #items ),* ])
    };
    (side(false), side(true))
}
