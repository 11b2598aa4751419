//! The typed records a controller is called with and answers in: `State`, `Input`,
//! `Params` (with a record type per run-time array), `Reference` and `Step`.

use proc_macro2::TokenStream;
use quote::{format_ident, quote};
use syn::Ident;

use crate::condense::Layout;
use crate::model::Model;

/// The type definitions of a controller's records and their impls apart: the impls go into
/// the expansion's one block that carries its allow list.
#[derive(Default)]
pub struct Records {
    /// The record types.
    pub types: TokenStream,
    /// Their impls.
    pub impls: TokenStream,
}

impl Records {
    fn add(&mut self, (types, impls): (TokenStream, TokenStream)) {
        self.types.extend(types);
        self.impls.extend(impls);
    }
}

/// A record of scalars named `fields` (each a `kind`, for its doc), with `to_array` and
/// `from_array`.
fn record(
    ty: &Ident,
    fields: &[Ident],
    (doc, kind): (&str, &str),
    vis: &syn::Visibility,
) -> (TokenStream, TokenStream) {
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
    let field_docs = fields.iter().map(|f| format!("{kind} `{f}`."));
    let types = quote! {
        #[doc = #doc]
        #[derive(Clone, Copy, Debug, Default, PartialEq)]
        #vis struct #ty<S = f64> {
            #( #[doc = #field_docs] pub #fields: S, )*
            #marker
        }
    };
    let impls = quote! {
        impl<S: Copy> #ty<S> {
            /// The values in declaration order.
            pub fn to_array(&self) -> [S; #n] {
                [ #( self.#fields ),* ]
            }

            /// The record of values in declaration order.
            pub fn from_array(values: [S; #n]) -> Self {
                Self { #( #fields: values[#k], )* #marker_init }
            }
        }

        impl<S: Copy> ::mpc_runtime::mpc::Record<S, #n> for #ty<S> {
            fn to_array(&self) -> [S; #n] {
                #ty::to_array(self)
            }

            fn from_array(values: [S; #n]) -> Self {
                #ty::from_array(values)
            }
        }
    };
    (types, impls)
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

/// What the records of one controller are made of: names and sizes, nothing else, so that
/// the stubs emitted beside a mistake ([`super::stubs`]) have the same records as the
/// controller would.
pub struct Shapes {
    /// The controller's name.
    pub name: Ident,
    /// Visibility of the records.
    pub vis: syn::Visibility,
    /// State names.
    pub states: Vec<Ident>,
    /// Input names.
    pub inputs: Vec<Ident>,
    /// Scalar run-time parameter names.
    pub scalars: Vec<Ident>,
    /// The names of the run-time values given per stage.
    pub staged: Vec<Ident>,
    /// Run-time arrays: name, capacity and field names.
    pub arrays: Vec<(Ident, usize, Vec<Ident>)>,
    /// The reference window's column names.
    pub columns: Vec<String>,
    /// Where the columns are defined (the `cost` section), for the compiler's notes on a
    /// reference row of the wrong width.
    pub columns_span: proc_macro2::Span,
    /// Prediction horizon.
    pub prediction: usize,
    /// Control moves.
    pub control: usize,
    /// Slack variables.
    pub slacks: usize,
}

impl Shapes {
    /// The records of a validated model.
    pub fn new(model: &Model, layout: &Layout) -> Shapes {
        Shapes {
            name: model.name.clone(),
            vis: model.vis.clone(),
            states: model.states.clone(),
            inputs: model.inputs.clone(),
            scalars: model.scalars().cloned().collect(),
            staged: model.staged().cloned().collect(),
            arrays: model
                .arrays()
                .map(|(n, c, f)| (n.clone(), c, f.to_vec()))
                .collect(),
            columns: layout
                .reference
                .iter()
                .map(|q| crate::model::quantity_name(model, q))
                .collect(),
            columns_span: model.cost.span.unwrap_or_else(|| model.name.span()),
            prediction: layout.np,
            control: layout.nc,
            slacks: layout.slacks(),
        }
    }

    /// The dimensions the records have, as constants.
    pub fn dimensions(&self) -> TokenStream {
        let (ns, nu, np) = (self.states.len(), self.inputs.len(), self.scalars.len());
        let (horizon, moves, nr) = (self.prediction, self.control, self.columns.len());
        let staged = self.staged.len();
        quote! {
            /// Number of states.
            pub const STATES: usize = #ns;
            /// Number of inputs.
            pub const INPUTS: usize = #nu;
            /// Number of scalar run-time parameters.
            pub const PARAMS: usize = #np;
            /// Number of run-time values given per stage (each `HORIZON` of them).
            pub const STAGE_PARAMS: usize = #staged;
            /// Prediction horizon `Np`.
            pub const HORIZON: usize = #horizon;
            /// Control moves `Nc` (the last one held to `Np`).
            pub const MOVES: usize = #moves;
            /// Columns of the reference window.
            pub const REFERENCE: usize = #nr;
        }
    }

    fn type_name(&self, suffix: &str) -> Ident {
        format_ident!("{}{}", self.name, suffix)
    }
}

/// All records of one controller.
pub fn records(shapes: &Shapes) -> Records {
    let name = &shapes.name;
    let vis = &shapes.vis;
    let state = shapes.type_name("State");
    let input = shapes.type_name("Input");
    let params = shapes.type_name("Params");
    let reference = shapes.type_name("Reference");
    let mut out = Records::default();
    out.add(record(
        &state,
        &shapes.states,
        (&format!("The states of [`{name}`], by name."), "State"),
        vis,
    ));
    out.add(record(
        &input,
        &shapes.inputs,
        (&format!("The inputs of [`{name}`], by name."), "Input"),
        vis,
    ));
    // Params: the scalars, then one `Slots` per array of records.
    let scalars = &shapes.scalars;
    let mut arrays = Vec::new();
    for (array, capacity, fields) in &shapes.arrays {
        let entry = format_ident!("{}{}Entry", name, camel(array));
        out.add(record(
            &entry,
            fields,
            (
                &format!("One entry of [`{name}`]'s run-time array `{array}`."),
                "Field",
            ),
            vis,
        ));
        arrays.push((array.clone(), entry, *capacity));
    }
    let np = scalars.len();
    let array_fields = arrays.iter().map(|(a, e, c)| {
        let doc = format!("Up to {c} entries, the first `len()` in use.");
        quote!(#[doc = #doc] pub #a: ::mpc_runtime::mpc::Slots<#e<S>, #c>,)
    });
    let staged = &shapes.staged;
    let horizon = shapes.prediction;
    let nothing = scalars.is_empty() && staged.is_empty() && arrays.is_empty();
    let marker = nothing.then(|| {
        quote! {
            #[doc(hidden)]
            pub _scalar: ::core::marker::PhantomData<S>,
        }
    });
    let array_checks = arrays.iter().map(|(a, _, _)| {
        quote!(self.#a.as_slice().iter().all(|e| e.to_array().iter().all(|v| ::mpc_runtime::Real::is_finite(*v))))
    });
    let scalar_index = 0..np;
    let rest = (!arrays.is_empty() || !staged.is_empty() || scalars.is_empty())
        .then(|| quote!(..Default::default()));
    let array_names: Vec<&Ident> = arrays.iter().map(|(a, _, _)| a).collect();
    let marker_default = nothing.then(|| quote!(_scalar: ::core::marker::PhantomData,));
    let params_doc = format!("The run-time parameters of [`{name}`], given at each solve.");
    let scalar_docs = scalars.iter().map(|f| format!("Run-time parameter `{f}`."));
    let staged_docs = staged.iter().map(|f| {
        format!("Run-time value `{f}` per stage: `{f}[k]` for stage `k` (`x_k` to `x_{{k+1}}`).")
    });
    let from_scalars_doc = if staged.is_empty() {
        " Parameters with these scalars (in declaration order) and empty arrays."
    } else {
        " Parameters with these scalars (in declaration order), the values per stage at zero \
         and the arrays empty."
    };
    let staged_at = (!staged.is_empty()).then(|| {
        let n = np + staged.len();
        quote! {
            impl<S: Copy> #params<S> {
                /// The parameters stage `k` takes: the scalars, then each value per stage at
                /// `k`.
                pub fn at(&self, k: usize) -> [S; #n] {
                    [ #( self.#scalars, )* #( self.#staged[k] ),* ]
                }
            }
        }
    });
    out.types.extend(quote! {
        #[doc = #params_doc]
        #[derive(Clone, Copy, Debug, PartialEq)]
        #vis struct #params<S = f64> {
            #( #[doc = #scalar_docs] pub #scalars: S, )*
            #( #[doc = #staged_docs] pub #staged: [S; #horizon], )*
            #( #array_fields )*
            #marker
        }
    });
    out.impls.extend(quote! {
        impl<S: Copy + Default> Default for #params<S> {
            fn default() -> Self {
                Self {
                    #( #scalars: S::default(), )*
                    #( #staged: [S::default(); #horizon], )*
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
            #[doc = #from_scalars_doc]
            pub fn from_scalars(values: [S; #np]) -> Self {
                Self { #( #scalars: values[#scalar_index], )* #rest }
            }
        }

        impl<S: ::mpc_runtime::Real> #params<S> {
            /// Whether every scalar and every entry in use is finite.
            pub fn is_finite(&self) -> bool {
                self.scalars().iter().all(|v| ::mpc_runtime::Real::is_finite(*v))
                    #( && self.#staged.iter().all(|v| ::mpc_runtime::Real::is_finite(*v)) )*
                    #( && #array_checks )*
            }
        }

        #staged_at
    });
    // Reference: the window over stages 1..Np, the input reference, the previous input.
    let columns = &shapes.columns;
    let (nr, npred) = (columns.len(), shapes.prediction);
    let ref_doc = format!(
        "What [`{name}`] tracks at one solve. `track[k]` is the reference for stage `k + 1` \
         (`k = 0..{npred}`), over the columns `[{}]`.",
        columns.join(", ")
    );
    out.types.extend(quote! {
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
    });
    // Named at the `cost` section, where a row of the wrong width's columns are defined.
    let constant = Ident::new("constant", shapes.columns_span);
    let constant_doc = format!(
        "The same reference row at every stage: the columns `[{}]` (the `track` quantities, \
         then the `terminal` ones not among them).",
        columns.join(", ")
    );
    out.impls.extend(quote! {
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
            #[doc = #constant_doc]
            pub fn #constant(row: [S; #nr]) -> Self {
                Self { track: [row; #npred], ..Default::default() }
            }
        }
    });
    // Step: the answer, the runtime's record with this controller's.
    let step = shapes.type_name("Step");
    let (nc, nsl) = (shapes.control, shapes.slacks);
    let step_doc = format!("The answer of [`{name}::solve`].");
    out.types.extend(quote! {
        #[doc = #step_doc]
        #vis type #step<T = f64> =
            ::mpc_runtime::mpc::Step<T, #input<T>, [#state<T>; #npred], #nc, #nsl>;
    });
    out
}
