//! Rust code from the model and its condensed form ([`crate::condense::Condensed`]), which
//! this stage prints and does not compute: typed records, the dimensions, the model
//! functions generic over [`Scalar`](mpc_runtime::Scalar), the problem description for the
//! generic path, the kernels and the controller's methods.

mod code;
mod condensing;
mod controller;
mod costs;
mod functions;
mod kernels;
pub(crate) mod records;
mod solver;
mod stubs;

use proc_macro2::TokenStream;
use quote::{format_ident, quote};

use crate::condense::{Condensed, Layout};
use crate::model::{Hessian, Limit, Mode, Model, Quantity, Shooting, WarmStart};

pub use code::StraightLine;
pub use stubs::stubs;

/// The code for one `mpc!` instance: its condensed form printed.
pub fn controller(model: &Model, c: &Condensed) -> TokenStream {
    let (layout, functions) = (&c.layout, &c.functions);
    let shapes = records::Shapes::new(model, layout);
    let records = records::records(&shapes);
    let dimensions = shapes.dimensions();
    let model_fns = functions::model_functions(model, functions);
    let description = description(model, layout);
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
            quote!(#j => #name::#f(&x, &u, &p, &::core::array::from_fn::<S, #nf, _>(|i| entry[i])).0,)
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
    // The continuous dynamics, for the witness to hold over the sample its own way.
    let derivative = matches!(
        model.discretization,
        crate::model::Discretization::Zoh { .. }
    )
    .then(|| {
        let (ns, nu, np) = (layout.ns, layout.nu, functions.params);
        quote! {
            fn derivative_into<S: ::mpc_runtime::Scalar>(x: &[S], u: &[S], p: &[S], dx: &mut [S]) {
                let x: [S; #ns] = ::core::array::from_fn(|i| x[i]);
                let u: [S; #nu] = ::core::array::from_fn(|i| u[i]);
                let p: [S; #np] = ::core::array::from_fn(|i| p[i]);
                dx.copy_from_slice(&#name::dynamics(&x, &u, &p));
            }
        }
    });
    let solver = solver::solver(model, c);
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
    quote! {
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

            fn outputs_into<S: ::mpc_runtime::Scalar>(x: &[S], u: &[S], p: &[S], y: &mut [S]) {
                let x: [S; #ns] = ::core::array::from_fn(|i| x[i]);
                let u: [S; #nu] = ::core::array::from_fn(|i| u[i]);
                let p: [S; #np] = ::core::array::from_fn(|i| p[i]);
                y.copy_from_slice(&#name::outputs(&x, &u, &p));
            }

            #derivative

            fn penalty<S: ::mpc_runtime::Scalar>(j: usize, x: &[S], u: &[S], p: &[S], entry: &[S]) -> S {
                let x: [S; #ns] = ::core::array::from_fn(|i| x[i]);
                let u: [S; #nu] = ::core::array::from_fn(|i| u[i]);
                let p: [S; #np] = ::core::array::from_fn(|i| p[i]);
                #penalty_body
            }
        }

        #solver_impl
        };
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
    let staged: Vec<syn::Ident> = model.staged().cloned().collect();
    let outputs: Vec<syn::Ident> = model.outputs.iter().map(|(n, _)| n.clone()).collect();
    let quantity = |q: &Quantity| match *q {
        Quantity::State(k) => quote!(#rt::Quantity::State(#k)),
        Quantity::Output(k) => quote!(#rt::Quantity::Output(#k)),
        Quantity::Input(k) => quote!(#rt::Quantity::Input(#k)),
        Quantity::InputRate(k) => quote!(#rt::Quantity::InputRate(#k)),
        Quantity::MoveRate(k) => quote!(#rt::Quantity::MoveRate(#k)),
    };
    let limit = |l: &Limit| match *l {
        Limit::None => quote!(#rt::Limit::None),
        Limit::Constant(v) => quote!(#rt::Limit::Constant(#v)),
        Limit::Runtime { index, negated } => {
            quote!(#rt::Limit::Runtime { index: #index, negated: #negated })
        }
    };
    // The layout's weight-matrix entries, by their quantities.
    let weighted = |terms: &[crate::condense::Term]| {
        let items = terms.iter().map(|t| {
            let left = quantity(&layout.observed[t.left.observed]);
            let right = quantity(&layout.observed[t.right.observed]);
            let w = t.weight;
            quote!((#left, #right, #w))
        });
        quote!(&[ #( #items ),* ])
    };
    let reference = layout.reference.iter().map(quantity);
    let bounds = model.bounds.iter().map(|b| {
        let (q, lo, hi) = (quantity(&b.quantity), limit(&b.lower), limit(&b.upper));
        let soft = match b.soft {
            Some(mpc_runtime::mpc::Soft {
                l1,
                l2,
                per_horizon,
            }) => quote!(Some(#rt::Soft { l1: #l1, l2: #l2, per_horizon: #per_horizon })),
            None => quote!(None),
        };
        let (first, last) = (b.stages.first, b.stages.last);
        let stages = quote!(#rt::Stages { first: #first, last: #last });
        quote!(#rt::Bound { quantity: #q, lower: #lo, upper: #hi, soft: #soft, stages: #stages })
    });
    let mode = mode(&model.mode);
    let (states, inputs) = (strings(&model.states), strings(&model.inputs));
    let (params, outputs) = (strings(&scalars), strings(&outputs));
    let stage_params = strings(&staged);
    let track = weighted(&layout.track);
    // The witness computes its own LQR weight from the operating point.
    let (terminal, terminal_lqr) = match &model.cost.terminal_lqr {
        Some(point) => {
            let point = operating_point(point);
            (quote!(&[]), quote!(Some(#point)))
        }
        None => (weighted(&layout.terminal), quote!(None)),
    };
    let feedback = match &model.feedback {
        Some(law) => {
            let point = operating_point(&law.point);
            quote!(Some(#point))
        }
        None => quote!(None),
    };
    let zero_order_hold = match model.discretization {
        crate::model::Discretization::Zoh { dt, .. } => quote!(Some(#dt)),
        _ => quote!(None),
    };
    let (iw, rw) = (&layout.input_weight, &layout.rate_weight);
    let penalties = model.penalties.iter().map(|p| {
        let array = match &p.over {
            Some((k, _)) => quote!(Some(#k)),
            None => quote!(None),
        };
        let once_per_move = p.once_per_move;
        quote!(#rt::Penalty { array: #array, once_per_move: #once_per_move })
    });
    let arrays = model.arrays().map(|(name, capacity, fields)| {
        let (name, fields) = (name.to_string(), fields.iter().map(|f| f.to_string()));
        quote!((#name, #capacity, &[ #( #fields ),* ]))
    });
    let (np, nc) = (layout.np, layout.nc);
    let blocks = &model.blocks;
    let (per_stage, between_moves) = (model.cost.input_per_stage, model.cost.rate_between_moves);
    quote! {
        #rt::Description {
            name: #name,
            states: #states,
            inputs: #inputs,
            params: #params,
            stage_params: #stage_params,
            outputs: #outputs,
            prediction: #np,
            control: #nc,
            blocks: &[ #( #blocks ),* ],
            reference: &[ #( #reference ),* ],
            track: #track,
            terminal: #terminal,
            terminal_lqr: #terminal_lqr,
            feedback: #feedback,
            zero_order_hold: #zero_order_hold,
            input_weight: &[ #( #iw ),* ],
            input_per_stage: #per_stage,
            input_rate_weight: &[ #( #rw ),* ],
            input_rate_between_moves: #between_moves,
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
    let shooting = match mode.shooting() {
        Shooting::Single => quote!(#rt::Shooting::Single),
        Shooting::Multiple => quote!(#rt::Shooting::Multiple),
    };
    match *mode {
        Mode::Qp => quote!(#rt::Mode::Qp),
        Mode::Ltv { .. } => quote!(#rt::Mode::Ltv { warm_start: #warm_start, shooting: #shooting }),
        Mode::Rti { .. } => quote!(#rt::Mode::Rti { warm_start: #warm_start, shooting: #shooting }),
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
            quote!(#rt::Mode::Sqp { max_iter: #max_iter, tol: #tol, hessian: #hessian, warm_start: #warm_start, shooting: #shooting })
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

/// An operating point (`terminal lqr`, `feedback lqr`) as the description's.
fn operating_point(point: &crate::model::OperatingPoint) -> TokenStream {
    let (x, u) = (&point.state, &point.input);
    quote!(::mpc_runtime::mpc::OperatingPoint { state: &[ #( #x ),* ], input: &[ #( #u ),* ] })
}

/// The runtime's module of items only expansions name, `::mpc_runtime::__private_X_Y_Z`
/// after this crate's version: the three library crates are released together with exact
/// requirements between them, and an expansion that met another runtime version would fail
/// to compile at this path rather than misbehave (serde's scheme).
pub(crate) fn private() -> TokenStream {
    let module = format_ident!(
        "__private_{}",
        env!("CARGO_PKG_VERSION").replace(['.', '-', '+'], "_")
    );
    quote!(::mpc_runtime::#module)
}

/// The identifier `{name}{suffix}`.
pub(crate) fn type_name(model: &Model, suffix: &str) -> syn::Ident {
    format_ident!("{}{}", model.name, suffix)
}
