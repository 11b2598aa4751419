//! The code generator behind `mpc!`.
//!
//! The pipeline, one module per stage: [`parse`] (tokens to a spanned syntax tree; the
//! grammar is in its docs) -> [`model`] (validated problem, lowered to a graph) ->
//! [`symbolic`] (expression graph, derivatives, simplification, common subexpressions) ->
//! [`condense`] (the stacked prediction and the condensed QP, as graph nodes) -> [`emit`]
//! (Rust code: records, model functions, the problem description, the controller).
//! [`formula`] reads run-time formulas in the same language.

pub mod condense;
pub mod emit;
pub mod formula;
pub mod model;
pub mod parse;
pub mod symbolic;

/// Expands one `mpc!` invocation: the generated code, or every mistake found as errors at
/// their tokens.
pub fn expand(input: proc_macro2::TokenStream) -> syn::Result<proc_macro2::TokenStream> {
    let spec: parse::Spec = syn::parse2(input)?;
    let model = model::Model::new(spec)?;
    emit::controller(&model)
}
