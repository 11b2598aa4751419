//! Rust code from the model: typed records, the dimensions, the model functions generic
//! over [`Scalar`](mpc_runtime::Scalar), the problem description for the generic path, and
//! the controller with its condensed-QP solver ([`solver`]).

mod code;
pub(crate) mod records;
mod solver;
mod stubs;

use proc_macro2::TokenStream;
use quote::{format_ident, quote};

use crate::condense::{Jacobians, Layout, classify};
use crate::model::{Discretization, Hessian, Limit, Lowered, Mode, Model, Quantity, WarmStart};
use code::{index, straight_line};

pub use code::StraightLine;
pub use stubs::stubs;

/// The code for one `mpc!` instance, or the mistakes only the generator can see (a `qp`
/// model that is not linear, a Hessian that is not positive definite).
pub fn controller(model: &Model) -> syn::Result<TokenStream> {
    let mut lowered = model.lower();
    let layout = Layout::new(model);
    let jacobians = Jacobians::new(&mut lowered, &layout);
    let functions = ModelFunctions::new(model, &lowered, &jacobians);
    let linear = functions.jacobian.1.is_empty() && functions.observe_jacobian.1.is_empty();
    if model.mode == Mode::Qp && !linear {
        return Err(syn::Error::new(
            model.mode_span,
            "`qp` needs a linear model with constant coefficients, but the Jacobian of the \
             dynamics or of an output depends on the state, input or a run-time parameter: \
             use `solver ltv;`",
        ));
    }
    let shapes = records::Shapes::new(model, &layout);
    let records = records::records(&shapes);
    let dimensions = shapes.dimensions();
    let model_fns = functions.emit(model);
    let description = description(model, &layout);
    let npen = functions.penalties.len();
    let name_text = model.name.to_string();
    let name = &model.name;
    let penalty_arms: Vec<TokenStream> = functions
        .penalties
        .iter()
        .enumerate()
        .map(|(j, pf)| {
            let f = format_ident!("penalty{}", j);
            let nf = pf.fields;
            quote!(#j => #name::#f(&x, &p, &::core::array::from_fn::<S, #nf, _>(|i| entry[i])).0,)
        })
        .collect();
    let penalty_body = if npen == 0 {
        quote!(panic!("{} has no penalty {j}", #name_text))
    } else {
        quote! {
            match j {
                #( #penalty_arms )*
                _ => panic!("penalty {j} of {}", #npen),
            }
        }
    };
    let solver = solver::solver(model, &layout, &functions)?;
    let (solver_fields, solver_types, solver_impl) = (&solver.fields, &solver.types, &solver.items);
    let (record_types, record_impls) = (&records.types, &records.impls);
    let name = &model.name;
    let vis = &model.vis;
    let attrs = &model.attrs;
    let (ns, nu, np) = (layout.ns, layout.nu, functions.params);
    let nout = model.outputs.len();
    let (n, m, nsl) = (layout.n(), layout.m(), layout.slacks());
    let doc = format!(
        "The controller's workspace: its QP ({n} variables, {m} rows), the previous moves \
         (its warm start) and the condensing arrays. Create it once; [`{name}::solve`] \
         allocates nothing."
    );
    Ok(quote! {
        #( #attrs )*
        #[doc = ""]
        #[doc = #doc]
        #[derive(Clone, Debug)]
        #vis struct #name<T = f64> {
            #solver_fields
        }

        #record_types
        #solver_types

        // The generated arithmetic and its index loops as they are written (`x * 1.0`,
        // `j * 1 + i`), parameters a function may not use, accumulators it may not change.
        #[allow(clippy::all, unused_variables, unused_mut)]
        const _: () = {
        #record_impls

        impl #name {
            #dimensions
            /// Number of declared outputs.
            pub const OUTPUTS: usize = #nout;
            /// Slack variables (one per soft bound, side and stage).
            pub const SLACKS: usize = #nsl;
            /// Variables of the condensed QP: the moves, then the slacks.
            pub const QP_VARIABLES: usize = #n;
            /// General rows of the condensed QP: the soft rows, then the increment rows.
            pub const QP_ROWS: usize = #m;

            #model_fns
        }

        impl<T> ::mpc_runtime::mpc::Model for #name<T> {
            const DESCRIPTION: ::mpc_runtime::mpc::Description = #description;

            fn step_into<S: ::mpc_runtime::Scalar>(x: &[S], u: &[S], p: &[S], next: &mut [S]) {
                let x: [S; #ns] = ::core::array::from_fn(|i| x[i]);
                let u: [S; #nu] = ::core::array::from_fn(|i| u[i]);
                let p: [S; #np] = ::core::array::from_fn(|i| p[i]);
                next.copy_from_slice(&#name::step(&x, &u, &p));
            }

            fn outputs_into<S: ::mpc_runtime::Scalar>(x: &[S], p: &[S], y: &mut [S]) {
                let x: [S; #ns] = ::core::array::from_fn(|i| x[i]);
                let p: [S; #np] = ::core::array::from_fn(|i| p[i]);
                y.copy_from_slice(&#name::outputs(&x, &p));
            }

            fn penalty<S: ::mpc_runtime::Scalar>(j: usize, x: &[S], p: &[S], entry: &[S]) -> S {
                let x: [S; #ns] = ::core::array::from_fn(|i| x[i]);
                let p: [S; #np] = ::core::array::from_fn(|i| p[i]);
                #penalty_body
            }
        }

        #solver_impl
        };
    })
}

/// The step's size (operations) up to which it is inlined where the solver calls it. Set
/// from instruction counts (`scripts/instructions`): inlined, the unicycle's step (RK4, two
/// sub-steps) saves 2%; the ASR tracker's (RK4, five sub-steps) costs 2.7%.
const INLINE_STEP_OPERATIONS: usize = 150;

/// The model functions and which of their Jacobian entries are not constants.
pub struct ModelFunctions {
    /// The declared right-hand side.
    pub rhs: StraightLine,
    /// The discrete step.
    pub step: StraightLine,
    /// The declared outputs.
    pub outputs: StraightLine,
    /// The step and its non-constant Jacobian entries; the entry map of `A` then `B`.
    pub jacobian: (Vec<crate::condense::Entry>, Vec<crate::symbolic::Id>),
    /// With the exact Hessian: the step's second derivatives
    /// ([`Jacobians::dynamics_hess`]), their non-constant entries returned by `linearize`
    /// after the Jacobian's.
    pub curvature: (Vec<crate::condense::Entry>, Vec<crate::symbolic::Id>),
    /// With the exact Hessian: the observed quantities' second derivatives
    /// ([`Jacobians::observed_hess`]), returned by `observe` after their Jacobian.
    pub observe_curvature: (Vec<crate::condense::Entry>, Vec<crate::symbolic::Id>),
    /// The step and the non-constant Jacobian entries, as code.
    pub linearize: StraightLine,
    /// The observed quantities' entry map of `d y / d x`.
    pub observe_jacobian: (Vec<crate::condense::Entry>, Vec<crate::symbolic::Id>),
    /// The observed values and the non-constant entries of `d y / d x`, as code.
    pub observe: StraightLine,
    /// The observed values alone (for the objective).
    pub observed: StraightLine,
    /// Scalar run-time parameters.
    pub params: usize,
    /// Per penalty: its code (value, gradient, packed Hessian), arguments, the array it
    /// sums over and its entry's field count.
    pub penalties: Vec<PenaltyFunction>,
}

/// One penalty's emitted function and shape.
pub struct PenaltyFunction {
    /// Value, gradient and packed Hessian, as code.
    pub code: StraightLine,
    /// The value alone (for the objective).
    pub value: StraightLine,
    /// The value and the gradient (for the objective's gradient).
    pub gradient: StraightLine,
    /// The states it depends on.
    pub args: Vec<usize>,
    /// The run-time array it sums over (its index among the arrays and its field name).
    pub array: Option<(usize, syn::Ident)>,
    /// Fields of an entry.
    pub fields: usize,
}

impl ModelFunctions {
    fn new(model: &Model, lowered: &Lowered, jac: &Jacobians) -> ModelFunctions {
        let g = &lowered.graph;
        let (ns, nu, np) = (
            model.states.len(),
            model.inputs.len(),
            lowered.runtime.len(),
        );
        let s = quote!(S);
        // Graph inputs: the states, the inputs, the scalar parameters, then the penalties'
        // entry fields (from `first_field` on for the penalty being emitted).
        let arg_from = move |first_field: usize| {
            move |k: u32| {
                let k = k as usize;
                if k < ns {
                    let k = index(k);
                    quote!(x[#k])
                } else if k < ns + nu {
                    let k = index(k - ns);
                    quote!(u[#k])
                } else if k < ns + nu + np {
                    let k = index(k - ns - nu);
                    quote!(p[#k])
                } else {
                    let k = index(k - first_field);
                    quote!(e[#k])
                }
            }
        };
        let arg = arg_from(0);
        let jacobian = classify(g, &jac.dynamics);
        let observe_jacobian = classify(g, &jac.observed_dx);
        let curvature = classify(g, &jac.dynamics_hess);
        let observe_curvature = classify(g, &jac.observed_hess);
        let lin_outputs: Vec<_> = lowered
            .next
            .iter()
            .chain(&jacobian.1)
            .chain(&curvature.1)
            .copied()
            .collect();
        let obs_outputs: Vec<_> = jac
            .observed
            .iter()
            .chain(&observe_jacobian.1)
            .chain(&observe_curvature.1)
            .copied()
            .collect();
        ModelFunctions {
            rhs: straight_line(g, &lowered.rhs, &s, "t", &arg),
            step: straight_line(g, &lowered.next, &s, "t", &arg),
            outputs: straight_line(g, &lowered.outputs, &s, "t", &arg),
            linearize: straight_line(g, &lin_outputs, &s, "t", &arg),
            observe: straight_line(g, &obs_outputs, &s, "t", &arg),
            observed: straight_line(g, &jac.observed, &s, "t", &arg),
            penalties: jac
                .penalties
                .iter()
                .zip(&model.penalties)
                .map(|(d, p)| {
                    // The input number of the entry's first field.
                    let first = d.fields.first().map_or(0, |f| match g.node(*f) {
                        crate::symbolic::Node::Input(k) => k as usize,
                        _ => unreachable!("fields are graph inputs"),
                    });
                    let outputs: Vec<_> = std::iter::once(d.value)
                        .chain(d.grad.iter().copied())
                        .chain(d.hess.iter().copied())
                        .collect();
                    PenaltyFunction {
                        code: straight_line(g, &outputs, &s, "t", &arg_from(first)),
                        value: straight_line(g, &[d.value], &s, "t", &arg_from(first)),
                        gradient: straight_line(
                            g,
                            &std::iter::once(d.value)
                                .chain(d.grad.iter().copied())
                                .collect::<Vec<_>>(),
                            &s,
                            "t",
                            &arg_from(first),
                        ),
                        args: d.args.clone(),
                        array: p.over.clone(),
                        fields: d.fields.len(),
                    }
                })
                .collect(),
            jacobian,
            observe_jacobian,
            curvature,
            observe_curvature,
            params: lowered.runtime.len(),
        }
    }

    /// The entries `linearize` returns beside the step: the Jacobian's, then the
    /// curvature's.
    pub fn linearize_entries(&self) -> usize {
        self.jacobian.1.len() + self.curvature.1.len()
    }

    /// The entries `observe` returns beside the values: the Jacobian's, then the
    /// curvature's.
    pub fn observe_entries(&self) -> usize {
        self.observe_jacobian.1.len() + self.observe_curvature.1.len()
    }

    fn emit(&self, model: &Model) -> TokenStream {
        let (ns, nu, np) = (model.states.len(), model.inputs.len(), self.params);
        let nout = model.outputs.len();
        let array = |sl: &StraightLine, range: std::ops::Range<usize>| {
            let v = &sl.values[range];
            quote!([ #( #v ),* ])
        };
        let body = |sl: &StraightLine, len: usize| {
            let b = &sl.body;
            let a = array(sl, 0..len);
            quote!({ #b #a })
        };
        let rhs = body(&self.rhs, ns);
        let step = body(&self.step, ns);
        let outputs = body(&self.outputs, nout);
        let nj = self.linearize_entries();
        let lin = {
            let b = &self.linearize.body;
            let (a, j) = (
                array(&self.linearize, 0..ns),
                array(&self.linearize, ns..ns + nj),
            );
            quote!({ #b (#a, #j) })
        };
        let noj = self.observe_entries();
        let no = self.observe.values.len() - noj;
        let obs = {
            let b = &self.observe.body;
            let (a, j) = (
                array(&self.observe, 0..no),
                array(&self.observe, no..no + noj),
            );
            quote!({ #b (#a, #j) })
        };
        let observed = {
            let b = &self.observed.body;
            let a = array(&self.observed, 0..no);
            quote!({ #b #a })
        };
        let rhs_doc = match model.discretization {
            Discretization::Discrete => "The declared dynamics: `x+ = f(x, u, p)`.",
            _ => "The declared continuous dynamics: `x' = f(x, u, p)`.",
        };
        let lin_doc = format!(
            "The step and its Jacobian's {} non-constant entries (of `d x+ / d x`, \
             row-major, then `d x+ / d u`; the constant ones are folded into the condensing){}.",
            self.jacobian.1.len(),
            if self.curvature.1.is_empty() {
                String::new()
            } else {
                format!(
                    ", then the {} non-constant entries of its Hessians in `(x, u)` (for the exact \
                     Hessian: state by state, packed lower triangles)",
                    self.curvature.1.len()
                )
            }
        );
        let obs_doc = format!(
            "The {no} observed quantities (tracked or bounded states and outputs) and the \
             {} non-constant entries of their Jacobian in the states{}.",
            self.observe_jacobian.1.len(),
            if self.observe_curvature.1.is_empty() {
                String::new()
            } else {
                format!(
                    ", then the {} of their Hessians (for the exact Hessian)",
                    self.observe_curvature.1.len()
                )
            }
        );
        // Inlined where the solver calls them; the step only while it is small, since the
        // objective's stage loop calls it and a long one is better left a call.
        let inline = quote!(#[inline]);
        let inline_step = (self.step.operations <= INLINE_STEP_OPERATIONS).then(|| inline.clone());
        let penalties = self.penalties.iter().enumerate().map(|(j, pf)| {
            let fname = format_ident!("penalty{}", j);
            let (na, nf) = (pf.args.len(), pf.fields);
            let nh = na * (na + 1) / 2;
            let b = &pf.code.body;
            let v = &pf.code.values;
            let (value, grad, hess) = (&v[0], &v[1..1 + na], &v[1 + na..]);
            let args: Vec<String> = pf.args.iter().map(|i| model.states[*i].to_string()).collect();
            let doc = format!(
                "Penalty {j} at a state (and an entry of its array): its value, its gradient in \
                 its arguments `({})` and their Hessian (packed lower triangle).",
                args.join(", ")
            );
            let vname = format_ident!("penalty{}_value", j);
            let (vb, vv) = (&pf.value.body, &pf.value.values[0]);
            let vdoc = format!("Penalty {j}'s value alone (what the objective sums).");
            let gname = format_ident!("penalty{}_gradient", j);
            let (gb, gv0, gvr) = (&pf.gradient.body, &pf.gradient.values[0], &pf.gradient.values[1..]);
            let gdoc = format!("Penalty {j}'s value and gradient (what the objective's gradient sums), without its Hessian.");
            quote! {
                #[doc = #doc]
                #inline
                pub fn #fname<S: ::mpc_runtime::Scalar>(x: &[S; #ns], p: &[S; #np], e: &[S; #nf]) -> (S, [S; #na], [S; #nh]) {
                    #b
                    (#value, [ #( #grad ),* ], [ #( #hess ),* ])
                }

                #[doc = #vdoc]
                #inline
                pub fn #vname<S: ::mpc_runtime::Scalar>(x: &[S; #ns], p: &[S; #np], e: &[S; #nf]) -> S {
                    #vb
                    #vv
                }

                #[doc = #gdoc]
                #inline
                pub fn #gname<S: ::mpc_runtime::Scalar>(x: &[S; #ns], p: &[S; #np], e: &[S; #nf]) -> (S, [S; #na]) {
                    #gb
                    (#gv0, [ #( #gvr ),* ])
                }
            }
        });
        quote! {
            #( #penalties )*

            #[doc = #rhs_doc]
            pub fn dynamics<S: ::mpc_runtime::Scalar>(x: &[S; #ns], u: &[S; #nu], p: &[S; #np]) -> [S; #ns] #rhs

            /// The discrete model over one sample: the declared dynamics, discretised.
            #inline_step
            pub fn step<S: ::mpc_runtime::Scalar>(x: &[S; #ns], u: &[S; #nu], p: &[S; #np]) -> [S; #ns] #step

            /// The declared outputs.
            #inline
            pub fn outputs<S: ::mpc_runtime::Scalar>(x: &[S; #ns], p: &[S; #np]) -> [S; #nout] #outputs

            #[doc = #lin_doc]
            #inline
            pub fn linearize<S: ::mpc_runtime::Scalar>(x: &[S; #ns], u: &[S; #nu], p: &[S; #np]) -> ([S; #ns], [S; #nj]) #lin

            #[doc = #obs_doc]
            #inline
            pub fn observe<S: ::mpc_runtime::Scalar>(x: &[S; #ns], p: &[S; #np]) -> ([S; #no], [S; #noj]) #obs

            /// The observed quantities alone (what the objective needs).
            #inline
            pub fn observed<S: ::mpc_runtime::Scalar>(x: &[S; #ns], p: &[S; #np]) -> [S; #no] #observed
        }
    }
}

/// The run-time description: `mpc_runtime::mpc::Description` as a constant expression.
fn description(model: &Model, layout: &Layout) -> TokenStream {
    let rt = quote!(::mpc_runtime::mpc);
    let name = model.name.to_string();
    let strings = |v: &[syn::Ident]| {
        let s = v.iter().map(|i| i.to_string());
        quote!(&[ #( #s ),* ])
    };
    let scalars: Vec<syn::Ident> = model.scalars().cloned().collect();
    let outputs: Vec<syn::Ident> = model.outputs.iter().map(|(n, _)| n.clone()).collect();
    let quantity = |q: &Quantity| match *q {
        Quantity::State(k) => quote!(#rt::Quantity::State(#k)),
        Quantity::Output(k) => quote!(#rt::Quantity::Output(#k)),
        Quantity::Input(k) => quote!(#rt::Quantity::Input(#k)),
        Quantity::InputRate(k) => quote!(#rt::Quantity::InputRate(#k)),
    };
    let limit = |l: &Limit| match *l {
        Limit::None => quote!(#rt::Limit::None),
        Limit::Constant(v) => quote!(#rt::Limit::Constant(#v)),
        Limit::Runtime { index, negated } => {
            quote!(#rt::Limit::Runtime { index: #index, negated: #negated })
        }
    };
    let weighted = |t: &Option<crate::model::Tracking>| {
        let items = t.iter().flat_map(|t| {
            t.targets.iter().zip(&t.weights).map(|(q, w)| {
                let q = quantity(q);
                quote!((#q, #w))
            })
        });
        quote!(&[ #( #items ),* ])
    };
    let reference = layout.reference.iter().map(quantity);
    let bounds = model.bounds.iter().map(|b| {
        let (q, lo, hi) = (quantity(&b.quantity), limit(&b.lower), limit(&b.upper));
        let soft = match b.soft {
            Some(w) => quote!(Some(#w)),
            None => quote!(None),
        };
        quote!(#rt::Bound { quantity: #q, lower: #lo, upper: #hi, soft: #soft })
    });
    let mode = mode(&model.mode);
    let (states, inputs) = (strings(&model.states), strings(&model.inputs));
    let (params, outputs) = (strings(&scalars), strings(&outputs));
    let (track, terminal) = (weighted(&model.cost.track), weighted(&model.cost.terminal));
    let (iw, rw) = (&layout.input_weight, &layout.rate_weight);
    let penalties = model.penalties.iter().map(|p| match &p.over {
        Some((k, _)) => quote!(Some(#k)),
        None => quote!(None),
    });
    let arrays = model.arrays().map(|(name, capacity, fields)| {
        let (name, fields) = (name.to_string(), fields.iter().map(|f| f.to_string()));
        quote!((#name, #capacity, &[ #( #fields ),* ]))
    });
    let (np, nc) = (layout.np, layout.nc);
    quote! {
        #rt::Description {
            name: #name,
            states: #states,
            inputs: #inputs,
            params: #params,
            outputs: #outputs,
            prediction: #np,
            control: #nc,
            reference: &[ #( #reference ),* ],
            track: #track,
            terminal: #terminal,
            input_weight: &[ #( #iw ),* ],
            input_rate_weight: &[ #( #rw ),* ],
            bounds: &[ #( #bounds ),* ],
            penalties: &[ #( #penalties ),* ],
            arrays: &[ #( #arrays ),* ],
            mode: #mode,
        }
    }
}

/// The runtime's [`Mode`] with its settings, as a constant expression.
fn mode(mode: &Mode) -> TokenStream {
    let rt = quote!(::mpc_runtime::mpc);
    let warm_start = warm_start(mode.warm_start());
    match *mode {
        Mode::Qp => quote!(#rt::Mode::Qp),
        Mode::Ltv { .. } => quote!(#rt::Mode::Ltv { warm_start: #warm_start }),
        Mode::Rti { .. } => quote!(#rt::Mode::Rti { warm_start: #warm_start }),
        Mode::Sqp {
            max_iter,
            tol,
            hessian,
            ..
        } => {
            let hessian = match hessian {
                Hessian::GaussNewton => quote!(#rt::Hessian::GaussNewton),
                Hessian::Exact => quote!(#rt::Hessian::Exact),
            };
            quote!(#rt::Mode::Sqp { max_iter: #max_iter, tol: #tol, hessian: #hessian, warm_start: #warm_start })
        }
    }
}

/// The runtime's [`WarmStart`], as a path.
pub(crate) fn warm_start(warm_start: WarmStart) -> TokenStream {
    match warm_start {
        WarmStart::Shift => quote!(::mpc_runtime::mpc::WarmStart::Shift),
        WarmStart::Previous => quote!(::mpc_runtime::mpc::WarmStart::Previous),
    }
}

/// The identifier `{name}{suffix}`.
pub(crate) fn type_name(model: &Model, suffix: &str) -> syn::Ident {
    format_ident!("{}{}", model.name, suffix)
}
