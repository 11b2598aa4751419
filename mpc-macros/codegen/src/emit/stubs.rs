//! What the macro emits beside a mistake in the specification: the controller's types with
//! the names and sizes the specification declares, and methods without bodies, so that code
//! using them compiles as far as the types go and one mistake in the spec is one error.
//! Sizes the spec does not state legibly are taken as 1 (0 for the slacks).

use proc_macro2::TokenStream;
use quote::{format_ident, quote};
use syn::Ident;

use super::records::{Shapes, records};
use crate::parse::{Section, Spec};

/// The records and the controller of `spec`, as stubs.
pub fn stubs(spec: &Spec) -> TokenStream {
    let shapes = shapes(spec);
    let (records, dimensions) = (records(&shapes), shapes.dimensions());
    let (record_types, record_impls) = (&records.types, &records.impls);
    let (name, vis, attrs) = (&spec.name, &spec.vis, &spec.attrs);
    let ty = |suffix: &str| format_ident!("{}{}", name, suffix);
    let (state, input, params, reference, step) = (
        ty("State"),
        ty("Input"),
        ty("Params"),
        ty("Reference"),
        ty("Step"),
    );
    let (ns, nu, np) = (
        shapes.states.len(),
        shapes.inputs.len(),
        shapes.scalars.len(),
    );
    let moves = shapes.control;
    // A placeholder beside the mistake (nothing runs: the crate does not compile).
    let feedback = (spec.sections.iter())
        .any(|s| matches!(s, Section::Feedback { .. }))
        .then(|| {
            quote! {
                /// `feedback lqr`'s gain.
                pub const FEEDBACK_GAIN: [[f64; #ns]; #nu] = [[0.0; #ns]; #nu];
            }
        });
    let rt = quote!(::mpc_runtime);
    let absent = quote!(::core::unimplemented!(
        "the `mpc!` specification has mistakes"
    ));
    quote! {
        #( #attrs )*
        #[derive(Clone, Debug, Default)]
        #vis struct #name<T = f64> {
            _scalar: ::core::marker::PhantomData<T>,
        }

        #record_types

        #[allow(unused_variables)]
        const _: () = {
        #record_impls

        impl #name {
            #dimensions
            #feedback

            /// A controller in `f64` (a `const fn`, as the controller's is).
            pub const fn new() -> Self {
                Self { _scalar: ::core::marker::PhantomData }
            }

            /// The discrete model over one sample.
            pub fn step<S: #rt::Scalar>(x: &[S; #ns], u: &[S; #nu], p: &[S; #np]) -> [S; #ns] {
                #absent
            }
        }

        impl<T: #rt::Real + #rt::Scalar> #name<T> {
            /// Solves one step.
            pub fn solve(
                &mut self,
                state: &#state<T>,
                reference: &#reference<T>,
                params: &#params<T>,
            ) -> Result<#step<T>, #rt::mpc::SolveError> {
                #absent
            }

            /// The controller not yet prepared.
            pub const BLANK: Self = Self { _scalar: ::core::marker::PhantomData };

            /// Prepares the controller in place.
            pub fn prepare(&mut self) {
                #absent
            }

            /// Forgets the previous solution.
            pub fn reset(&mut self) {
                #absent
            }

            /// The moves of the last successful solve.
            pub fn moves(&self) -> [#input<T>; #moves] {
                #absent
            }

            /// The moves the next solve starts from.
            pub fn start_moves(&self) -> [#input<T>; #moves] {
                #absent
            }

            /// Sets the moves the next solve starts from.
            pub fn set_moves(&mut self, moves: &[#input<T>; #moves]) {
                #absent
            }
        }
        };
    }
}

/// The record shapes the specification declares, read off its sections without checking.
fn shapes(spec: &Spec) -> Shapes {
    let mut shapes = Shapes {
        name: spec.name.clone(),
        vis: spec.vis.clone(),
        states: Vec::new(),
        inputs: Vec::new(),
        scalars: Vec::new(),
        staged: Vec::new(),
        arrays: Vec::new(),
        columns: Vec::new(),
        columns_span: spec.name.span(),
        prediction: 1,
        control: 0,
        slacks: 0,
    };
    for section in &spec.sections {
        match section {
            Section::States(_, names) => shapes.states.extend(names.iter().cloned()),
            Section::Inputs(_, names) => shapes.inputs.extend(names.iter().cloned()),
            Section::Runtime(_, params) => {
                for p in params {
                    match &p.array {
                        None if p.scope.is_some() => shapes.staged.push(p.name.clone()),
                        None => shapes.scalars.push(p.name.clone()),
                        Some((capacity, fields)) => shapes.arrays.push((
                            p.name.clone(),
                            capacity.base10_parse().unwrap_or(1),
                            fields.clone(),
                        )),
                    }
                }
            }
            Section::Horizon(_, options) => {
                for o in options {
                    let count = crate::model::horizon_count(o.value.value);
                    match (o.name.to_string().as_str(), count) {
                        ("prediction", Some(n)) => shapes.prediction = n,
                        ("control", Some(n)) => shapes.control = n,
                        _ => {}
                    }
                }
            }
            Section::Cost(_, terms, _) => {
                let tracked = terms
                    .iter()
                    .filter(|t| t.kind == "track" || t.kind == "terminal")
                    .flat_map(|t| t.targets.iter().flatten());
                for target in tracked {
                    push_new(&mut shapes.columns, target);
                }
            }
            _ => {}
        }
    }
    if shapes.control == 0 || shapes.control > shapes.prediction {
        shapes.control = shapes.prediction;
    }
    shapes
}

fn push_new(columns: &mut Vec<String>, name: &Ident) {
    let name = name.to_string();
    if !columns.contains(&name) {
        columns.push(name);
    }
}
