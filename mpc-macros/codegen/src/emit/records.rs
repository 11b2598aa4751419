//! The typed records a controller is called with and answers in: `State`, `Input`,
//! `Params` (with a record type per run-time array), `Reference` and `Step`.

use proc_macro2::TokenStream;
use quote::{format_ident, quote};
use syn::Ident;

use super::type_name;
use crate::condense::Layout;
use crate::model::{Model, Runtime};

/// A record of scalars named `fields`, with `to_array` and `from_array`.
fn record(ty: &Ident, fields: &[Ident], doc: &str, vis: &syn::Visibility) -> TokenStream {
    // A record without fields still names its scalar type.
    let marker = fields.is_empty().then(|| {
        quote! {
            #[doc(hidden)]
            pub _scalar: ::core::marker::PhantomData<S>,
        }
    });
    let marker_init = fields
        .is_empty()
        .then(|| quote!(_scalar: ::core::marker::PhantomData,));
    let n = fields.len();
    let k = 0..n;
    quote! {
        #[doc = #doc]
        #[derive(Clone, Copy, Debug, Default, PartialEq)]
        #vis struct #ty<S = f64> {
            #( #[allow(missing_docs)] pub #fields: S, )*
            #marker
        }

        impl<S: Copy> #ty<S> {
            /// The values in declaration order.
            pub fn to_array(&self) -> [S; #n] {
                [ #( self.#fields ),* ]
            }

            /// The record of values in declaration order.
            #[allow(unused_variables)]
            pub fn from_array(values: [S; #n]) -> Self {
                Self { #( #fields: values[#k], )* #marker_init }
            }
        }
    }
}

pub(crate) fn camel(name: &Ident) -> String {
    name.to_string()
        .split('_')
        .map(|w| {
            let mut c = w.chars();
            match c.next() {
                Some(f) => f.to_uppercase().chain(c).collect(),
                None => String::new(),
            }
        })
        .collect()
}

/// All records of one controller.
pub fn records(model: &Model, layout: &Layout) -> TokenStream {
    let name = &model.name;
    let vis = &model.vis;
    let state = type_name(model, "State");
    let input = type_name(model, "Input");
    let params = type_name(model, "Params");
    let reference = type_name(model, "Reference");
    let mut out = record(
        &state,
        &model.states,
        &format!("The states of [`{name}`], by name."),
        vis,
    );
    out.extend(record(
        &input,
        &model.inputs,
        &format!("The inputs of [`{name}`], by name."),
        vis,
    ));
    // Params: the scalars, then one `Slots` per array of records.
    let mut scalars = Vec::new();
    let mut arrays = Vec::new();
    for r in &model.runtime {
        match r {
            Runtime::Scalar(n) => scalars.push(n.clone()),
            Runtime::Array {
                name: array,
                capacity,
                fields,
            } => {
                let entry = format_ident!("{}{}Entry", name, camel(array));
                out.extend(record(
                    &entry,
                    fields,
                    &format!("One entry of [`{name}`]'s run-time array `{array}`."),
                    vis,
                ));
                arrays.push((array.clone(), entry, *capacity));
            }
        }
    }
    let np = scalars.len();
    let array_fields = arrays.iter().map(|(a, e, c)| {
        let doc = format!("Up to {c} entries, the first `len()` in use.");
        quote!(#[doc = #doc] pub #a: ::mpc_runtime::mpc::Slots<#e<S>, #c>,)
    });
    let marker = (scalars.is_empty() && arrays.is_empty()).then(|| {
        quote! {
            #[doc(hidden)]
            pub _scalar: ::core::marker::PhantomData<S>,
        }
    });
    let array_checks = arrays.iter().map(|(a, _, _)| {
        quote!(self.#a.as_slice().iter().all(|e| e.to_array().iter().all(|v| ::mpc_runtime::Real::is_finite(*v))))
    });
    let scalar_index = 0..np;
    let rest = (!arrays.is_empty() || scalars.is_empty()).then(|| quote!(..Default::default()));
    let array_names: Vec<&Ident> = arrays.iter().map(|(a, _, _)| a).collect();
    let marker_default = (scalars.is_empty() && arrays.is_empty())
        .then(|| quote!(_scalar: ::core::marker::PhantomData,));
    let params_doc = format!("The run-time parameters of [`{name}`], given at each solve.");
    out.extend(quote! {
        #[doc = #params_doc]
        #[derive(Clone, Copy, Debug, PartialEq)]
        #vis struct #params<S = f64> {
            #( #[allow(missing_docs)] pub #scalars: S, )*
            #( #array_fields )*
            #marker
        }

        impl<S: Copy + Default> Default for #params<S> {
            fn default() -> Self {
                Self {
                    #( #scalars: S::default(), )*
                    #( #array_names: Default::default(), )*
                    #marker_default
                }
            }
        }

        impl<S: Copy> #params<S> {
            /// The scalar parameters in declaration order.
            pub fn scalars(&self) -> [S; #np] {
                [ #( self.#scalars ),* ]
            }
        }

        impl<S: Copy + Default> #params<S> {
            /// Parameters with these scalars (in declaration order) and empty arrays.
            #[allow(unused_variables)]
            pub fn from_scalars(values: [S; #np]) -> Self {
                Self { #( #scalars: values[#scalar_index], )* #rest }
            }
        }

        impl<S: ::mpc_runtime::Real> #params<S> {
            /// Whether every scalar and every entry in use is finite.
            pub fn is_finite(&self) -> bool {
                self.scalars().iter().all(|v| ::mpc_runtime::Real::is_finite(*v))
                    #( && #array_checks )*
            }
        }
    });
    // Reference: the window over stages 1..Np, the input reference, the previous input.
    let (nr, npred) = (layout.reference.len(), layout.np);
    let columns: Vec<String> = layout
        .reference
        .iter()
        .map(|q| crate::model::quantity_name(model, q))
        .collect();
    let ref_doc = format!(
        "What [`{name}`] tracks at one solve. `track[k]` is the reference for stage `k + 1` \
         (`k = 0..{npred}`), over the columns `[{}]`.",
        columns.join(", ")
    );
    out.extend(quote! {
        #[doc = #ref_doc]
        #[derive(Clone, Copy, Debug, PartialEq)]
        #vis struct #reference<S = f64> {
            /// Row `k`: the reference for stage `k + 1`.
            pub track: [[S; #nr]; #npred],
            /// The input reference of the input weight.
            pub input: #input<S>,
            /// The input applied before this step: the increments' starting point.
            pub previous_input: #input<S>,
        }

        impl<S: Copy + Default> Default for #reference<S> {
            fn default() -> Self {
                Self {
                    track: [[S::default(); #nr]; #npred],
                    input: Default::default(),
                    previous_input: Default::default(),
                }
            }
        }

        impl<S: Copy + Default> #reference<S> {
            /// The same reference row at every stage.
            pub fn constant(row: [S; #nr]) -> Self {
                Self { track: [row; #npred], ..Default::default() }
            }
        }
    });
    // Step: the answer.
    let step = type_name(model, "Step");
    let (nc, nsl) = (layout.nc, layout.slacks());
    let step_doc = format!("The answer of [`{name}::solve`].");
    out.extend(quote! {
        #[doc = #step_doc]
        #[derive(Clone, Copy, Debug, PartialEq)]
        #vis struct #step<T = f64> {
            /// The input to apply now: the first move.
            pub input: #input<T>,
            /// All moves; the last is held to the end of the horizon.
            pub moves: [#input<T>; #nc],
            /// The predicted states `x_1 .. x_Np`: the model simulated under the moves.
            pub states: [#state<T>; #npred],
            /// The slacks of the soft bounds (bound, side, then stage order).
            pub slacks: [T; #nsl],
            /// The objective of the returned moves (the model simulated).
            pub objective: T,
            /// Linearisations solved as QPs: SQP iterations (1 in the other modes).
            pub iterations: usize,
            /// QP working-set changes, over all iterations.
            pub qp_iterations: usize,
            /// The scaled KKT residual: at the returned moves for `sqp`, at the linearisation
            /// point for the one-iteration modes.
            pub kkt_residual: T,
            /// The last line-search step (1 for a full step, and in the modes without one).
            pub step_length: T,
            /// How the solve ended.
            pub status: ::mpc_runtime::mpc::Status,
            /// The largest violation of an increment row (0 when converged).
            pub max_row_violation: T,
            /// How far the QP's moves lay outside the hard input bounds before they were
            /// put onto them (at most the QP's tolerance): the raw solver output's
            /// violation, since nothing else moves the inputs.
            pub bound_projection: T,
            /// Arithmetic operations of this solve: the generated part counted in the macro
            /// for each pass the solve made (linearisations, adjoint gradients, objectives;
            /// a penalty over an array for one entry), the QP solver's part estimated from
            /// its iterations.
            pub operations: usize,
        }
    });
    out
}
