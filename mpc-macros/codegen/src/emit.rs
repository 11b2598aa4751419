//! Rust code from the model: typed state, input and parameter structs, the dimensions, and
//! the model functions generic over [`Scalar`](mpc_runtime::Scalar), as straight-line code
//! in the graph's (deterministic) node order.

use proc_macro2::{Literal, TokenStream};
use quote::{format_ident, quote};

use crate::model::Model;
use crate::symbolic::{Binary, Graph, Id, Node, Unary};

/// The code for one `mpc!` instance.
pub fn controller(model: &Model) -> TokenStream {
    let lowered = model.lower();
    let name = &model.name;
    let vis = &model.vis;
    let attrs = &model.attrs;
    let (ns, nu) = (model.states.len(), model.inputs.len());
    let np = lowered.runtime.len();
    let record = |suffix: &str, fields: &[syn::Ident], what: &str| {
        let ty = format_ident!("{}{}", name, suffix);
        let doc = format!("The {what} of [`{name}`], by name.");
        // A record without fields still names its scalar type.
        let marker = fields.is_empty().then(|| {
            quote! {
                #[doc(hidden)]
                pub _scalar: ::core::marker::PhantomData<S>,
            }
        });
        quote! {
            #[doc = #doc]
            #[derive(Clone, Copy, Debug, Default, PartialEq)]
            #vis struct #ty<S = f64> {
                #( #[allow(missing_docs)] pub #fields: S, )*
                #marker
            }
        }
    };
    let scalar_runtime: Vec<syn::Ident> = model
        .runtime
        .iter()
        .filter_map(|r| match r {
            crate::model::Runtime::Scalar(n) => Some(n.clone()),
            crate::model::Runtime::Array { .. } => None,
        })
        .collect();
    let state_struct = record("State", &model.states, "states");
    let input_struct = record("Input", &model.inputs, "inputs");
    let params_struct = record("Params", &scalar_runtime, "run-time parameters");
    let rhs = straight_line(&lowered.graph, &lowered.rhs, ns, nu);
    let next = straight_line(&lowered.graph, &lowered.next, ns, nu);
    let rhs_doc = match model.discretization {
        crate::model::Discretization::Discrete => "The declared dynamics: `x+ = f(x, u, p)`.",
        _ => "The declared continuous dynamics: `x' = f(x, u, p)`.",
    };
    quote! {
        #( #attrs )*
        #vis struct #name;

        #state_struct
        #input_struct
        #params_struct

        impl #name {
            /// Number of states.
            pub const STATES: usize = #ns;
            /// Number of inputs.
            pub const INPUTS: usize = #nu;
            /// Number of scalar run-time parameters.
            pub const PARAMS: usize = #np;

            #[doc = #rhs_doc]
            #[allow(unused_variables, clippy::all)]
            pub fn dynamics<S: ::mpc_runtime::Scalar>(x: &[S; #ns], u: &[S; #nu], p: &[S; #np]) -> [S; #ns] {
                #rhs
            }

            /// The discrete model over one sample: the declared dynamics, discretised.
            #[allow(unused_variables, clippy::all)]
            pub fn step<S: ::mpc_runtime::Scalar>(x: &[S; #ns], u: &[S; #nu], p: &[S; #np]) -> [S; #ns] {
                #next
            }
        }
    }
}

/// `let` statements for the nodes `outputs` need, in id order, then the array of outputs.
/// Graph inputs are `x[..]`, then `u[..]`, then `p[..]`.
fn straight_line(g: &Graph, outputs: &[Id], ns: usize, nu: usize) -> TokenStream {
    let last = outputs.iter().map(|id| id.index() + 1).max().unwrap_or(0);
    let mut needed = vec![false; last];
    for id in outputs {
        needed[id.index()] = true;
    }
    for i in (0..last).rev() {
        if !needed[i] {
            continue;
        }
        for child in children(g.node(g.id(i))) {
            needed[child.index()] = true;
        }
    }
    let t = |id: Id| format_ident!("t{}", id.index());
    let scalar = quote!(::mpc_runtime::Scalar);
    let mut body = TokenStream::new();
    for (i, need) in needed.iter().enumerate() {
        if !need {
            continue;
        }
        let id = g.id(i);
        let value = match g.node(id) {
            Node::Const(bits) => {
                let lit = Literal::f64_unsuffixed(f64::from_bits(bits));
                quote!(<S as #scalar>::constant(#lit))
            }
            Node::Input(k) => {
                let k = k as usize;
                if k < ns {
                    quote!(x[#k])
                } else if k < ns + nu {
                    let k = k - ns;
                    quote!(u[#k])
                } else {
                    let k = k - ns - nu;
                    quote!(p[#k])
                }
            }
            Node::Unary(op, a) => {
                let a = t(a);
                match op {
                    Unary::Neg => quote!(-#a),
                    Unary::Sqrt => quote!(#scalar::sqrt(#a)),
                    Unary::Exp => quote!(#scalar::exp(#a)),
                    Unary::Ln => quote!(#scalar::ln(#a)),
                    Unary::Sin => quote!(#scalar::sin(#a)),
                    Unary::Cos => quote!(#scalar::cos(#a)),
                    Unary::Tan => quote!(#scalar::tan(#a)),
                    Unary::Tanh => quote!(#scalar::tanh(#a)),
                    Unary::Abs => quote!(#scalar::abs(#a)),
                }
            }
            Node::Binary(op, a, b) => {
                let (a, b) = (t(a), t(b));
                match op {
                    Binary::Add => quote!(#a + #b),
                    Binary::Sub => quote!(#a - #b),
                    Binary::Mul => quote!(#a * #b),
                    Binary::Div => quote!(#a / #b),
                    Binary::Atan2 => quote!(#scalar::atan2(#a, #b)),
                    Binary::Min => quote!(#scalar::min(#a, #b)),
                    Binary::Max => quote!(#scalar::max(#a, #b)),
                }
            }
            Node::Powi(a, n) => {
                let a = t(a);
                quote!(#scalar::powi(#a, #n))
            }
            Node::Select { a, b, then, other } => {
                let (a, b, then, other) = (t(a), t(b), t(then), t(other));
                quote!(if #scalar::value(#a) >= #scalar::value(#b) { #then } else { #other })
            }
        };
        let name = t(id);
        body.extend(quote!(let #name: S = #value;));
    }
    let outs = outputs.iter().map(|id| t(*id));
    quote!({ #body [ #( #outs ),* ] })
}

fn children(node: Node) -> Vec<Id> {
    match node {
        Node::Const(_) | Node::Input(_) => Vec::new(),
        Node::Unary(_, a) | Node::Powi(a, _) => vec![a],
        Node::Binary(_, a, b) => vec![a, b],
        Node::Select { a, b, then, other } => vec![a, b, then, other],
    }
}
