//! The model functions as Rust, generic over [`Scalar`](mpc_runtime::Scalar): the
//! dynamics, the discrete step, the outputs, the linearisation and observation the kernels
//! call, the penalties with their derivatives.

use proc_macro2::TokenStream;
use quote::{format_ident, quote};

use super::code::{StraightLine, constant, index, straight_line};
use crate::condense::ModelFunctions;
use crate::model::{Discretization, Model};
use crate::symbolic::Id;

/// The step's size (operations) up to which it is inlined where the solver calls it. Set
/// from instruction counts (`scripts/instructions`): inlined, the unicycle's step (RK4, two
/// sub-steps) saves 2%; the ASR tracker's (RK4, five sub-steps) costs 2.7%.
const INLINE_STEP_OPERATIONS: usize = 150;

/// The code of one function: the graph's inputs are the states, the inputs, the scalar
/// parameters (`x`, `u`, `p`), then the penalties' entry fields (`e`, from `first_field`).
fn code(f: &ModelFunctions, outputs: &[Id], first_field: usize) -> StraightLine {
    let (ns, nu, np) = (f.states, f.inputs, f.params);
    let arg = move |k: u32| {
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
    };
    straight_line(&f.graph, outputs, &quote!(S), "t", &arg)
}

/// The model functions of `model`, as associated functions of the controller.
pub fn model_functions(model: &Model, f: &ModelFunctions) -> TokenStream {
    let code0 = |outputs: &[Id]| code(f, outputs, 0);
    let (rhs_code, step_code, outputs_code) = (code0(&f.rhs), code0(&f.step), code0(&f.outputs));
    let (linearize, observe, observed_code) =
        (code0(&f.linearize), code0(&f.observe), code0(&f.observed));
    let (ns, nu, np) = (model.states.len(), model.inputs.len(), f.params);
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
    let rhs = body(&rhs_code, ns);
    let step = body(&step_code, ns);
    let outputs = body(&outputs_code, nout);
    let nj = f.linearize_entries();
    let lin = {
        let b = &linearize.body;
        let (a, j) = (array(&linearize, 0..ns), array(&linearize, ns..ns + nj));
        quote!({ #b (#a, #j) })
    };
    let noj = f.observe_entries();
    let no = observe.values.len() - noj;
    let obs = {
        let b = &observe.body;
        let (a, j) = (array(&observe, 0..no), array(&observe, no..no + noj));
        quote!({ #b (#a, #j) })
    };
    let observed = {
        let b = &observed_code.body;
        let a = array(&observed_code, 0..no);
        quote!({ #b #a })
    };
    let rhs_doc = match model.discretization {
        Discretization::Discrete => "The declared dynamics: `x+ = f(x, u, p)`.",
        _ => "The declared continuous dynamics: `x' = f(x, u, p)`.",
    };
    let lin_doc = format!(
        "The step and its Jacobian's {} non-constant entries (of `d x+ / d x`, \
         row-major, then `d x+ / d u`; the constant ones are folded into the condensing){}{}.",
        f.jacobian.1.len(),
        if f.closed_step.is_some() {
            " of the closed loop's step (`feedback`), `u` the move `v`"
        } else {
            ""
        },
        if f.curvature.1.is_empty() {
            String::new()
        } else {
            format!(
                ", then the {} non-constant entries of its Hessians in `(x, u)` (for the exact \
                 Hessian: state by state, packed lower triangles)",
                f.curvature.1.len()
            )
        }
    );
    let obs_doc = format!(
        "The {no} observed quantities (tracked or bounded states and outputs) and the \
         {} non-constant entries of their Jacobian in the states, then in the inputs{}.",
        f.observe_jacobian.1.len(),
        if f.observe_curvature.1.is_empty() {
            String::new()
        } else {
            format!(
                ", then the {} of their Hessians (for the exact Hessian)",
                f.observe_curvature.1.len()
            )
        }
    );
    // Inlined where the solver calls them; the step only while it is small, since the
    // objective's stage loop calls it and a long one is better left a call.
    let inline = quote!(#[inline]);
    let inline_step = (step_code.operations <= INLINE_STEP_OPERATIONS).then(|| inline.clone());
    let closed_step = f.closed_step.as_ref().map(|c| {
        let code = body(&code0(c), ns);
        quote! {
            /// The closed loop's step, `F(x, K (x - x*) + u, p)` in the move `u`: what the
            /// prediction takes under `feedback`.
            #inline_step
            pub fn closed_step<S: ::mpc_runtime::Scalar>(x: &[S; #ns], u: &[S; #nu], p: &[S; #np]) -> [S; #ns] #code
        }
    });
    let penalties = f.penalties.iter().enumerate().map(|(j, pf)| {
        let fname = format_ident!("penalty{}", j);
        let (na, nf) = (pf.args.len(), pf.fields);
        let nh = na * (na + 1) / 2;
        let (all, value_code, gradient_code) = (
            code(f, &pf.code, pf.first_field),
            code(f, pf.value(), pf.first_field),
            code(f, pf.gradient(), pf.first_field),
        );
        let b = &all.body;
        let v = &all.values;
        let (value, grad, hess) = (&v[0], &v[1..1 + na], &v[1 + na..]);
        let args: Vec<String> = pf
            .args
            .iter()
            .map(|v| model.states.get(*v).unwrap_or_else(|| &model.inputs[v - ns]).to_string())
            .collect();
        let doc = format!(
            "Penalty {j} at a state and an input (and an entry of its array): its value, its \
             gradient in its arguments `({})` and their Hessian (packed lower triangle).",
            args.join(", ")
        );
        let vname = format_ident!("penalty{}_value", j);
        let (vb, vv) = (&value_code.body, &value_code.values[0]);
        let vdoc = format!("Penalty {j}'s value alone (what the objective sums).");
        let gname = format_ident!("penalty{}_gradient", j);
        let (gb, gv0, gvr) = (&gradient_code.body, &gradient_code.values[0], &gradient_code.values[1..]);
        let gdoc = format!("Penalty {j}'s value and gradient (what the objective's gradient sums), without its Hessian.");
        quote! {
            #[doc = #doc]
            #inline
            pub fn #fname<S: ::mpc_runtime::Scalar>(x: &[S; #ns], u: &[S; #nu], p: &[S; #np], e: &[S; #nf]) -> (S, [S; #na], [S; #nh]) {
                #b
                (#value, [ #( #grad ),* ], [ #( #hess ),* ])
            }

            #[doc = #vdoc]
            #inline
            pub fn #vname<S: ::mpc_runtime::Scalar>(x: &[S; #ns], u: &[S; #nu], p: &[S; #np], e: &[S; #nf]) -> S {
                #vb
                #vv
            }

            #[doc = #gdoc]
            #inline
            pub fn #gname<S: ::mpc_runtime::Scalar>(x: &[S; #ns], u: &[S; #nu], p: &[S; #np], e: &[S; #nf]) -> (S, [S; #na]) {
                #gb
                (#gv0, [ #( #gvr ),* ])
            }
        }
    });
    let applied_input = applied_input(model);
    quote! {
        #( #penalties )*

        #applied_input

        #[doc = #rhs_doc]
        pub fn dynamics<S: ::mpc_runtime::Scalar>(x: &[S; #ns], u: &[S; #nu], p: &[S; #np]) -> [S; #ns] #rhs

        /// The discrete model over one sample: the declared dynamics, discretised.
        #inline_step
        pub fn step<S: ::mpc_runtime::Scalar>(x: &[S; #ns], u: &[S; #nu], p: &[S; #np]) -> [S; #ns] #step

        #closed_step

        /// The declared outputs at a state and the input that makes it.
        #inline
        pub fn outputs<S: ::mpc_runtime::Scalar>(x: &[S; #ns], u: &[S; #nu], p: &[S; #np]) -> [S; #nout] #outputs

        #[doc = #lin_doc]
        #inline
        pub fn linearize<S: ::mpc_runtime::Scalar>(x: &[S; #ns], u: &[S; #nu], p: &[S; #np]) -> ([S; #ns], [S; #nj]) #lin

        #[doc = #obs_doc]
        #inline
        pub fn observe<S: ::mpc_runtime::Scalar>(x: &[S; #ns], u: &[S; #nu], p: &[S; #np]) -> ([S; #no], [S; #noj]) #obs

        /// The observed quantities alone (what the objective needs).
        #inline
        pub fn observed<S: ::mpc_runtime::Scalar>(x: &[S; #ns], u: &[S; #nu], p: &[S; #np]) -> [S; #no] #observed
    }
}

/// Under `feedback`, the input a stage applies: `K (x - x*) + v`.
fn applied_input(model: &Model) -> Option<TokenStream> {
    let law = model.feedback.as_ref()?;
    let (ns, nu) = (model.states.len(), model.inputs.len());
    let s = quote!(S);
    let rows = law.gain.iter().enumerate().map(|(i, k)| {
        let i = index(i);
        let terms = (k.iter().zip(&law.point.state).enumerate())
            .filter(|(_, (kj, _))| **kj != 0.0)
            .map(|(j, (kj, xs))| {
                let (j, kj) = (index(j), constant(&s, *kj));
                match *xs == 0.0 {
                    true => quote!(+ #kj * x[#j]),
                    false => {
                        let xs = constant(&s, *xs);
                        quote!(+ #kj * (x[#j] - #xs))
                    }
                }
            });
        quote!(v[#i] #( #terms )*)
    });
    Some(quote! {
        /// The input a stage applies under `feedback` at state `x` with move `v`: `K (x -
        /// x*) + v`.
        #[inline(always)]
        pub fn applied_input<S: ::mpc_runtime::Scalar>(x: &[S; #ns], v: &[S; #nu]) -> [S; #nu] {
            [ #( #rows ),* ]
        }
    })
}
