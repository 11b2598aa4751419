//! The code generator behind `mpc!`.
//!
//! The pipeline, one module per stage: [`parse`] (tokens to a spanned syntax tree; the
//! grammar is in its docs) -> [`model`] (validated problem, lowered to a graph) ->
//! [`symbolic`] (expression graph, derivatives, simplification, common subexpressions) ->
//! [`emit`] (Rust code). So far the emitted code holds the typed records, the dimensions
//! and the model functions; the condensed solver is the next step.

pub mod emit;
pub mod model;
pub mod parse;
pub mod symbolic;

/// Expands one `mpc!` invocation: the generated code, or every mistake found as errors at
/// their tokens.
pub fn expand(input: proc_macro2::TokenStream) -> syn::Result<proc_macro2::TokenStream> {
    let spec: parse::Spec = syn::parse2(input)?;
    let model = model::Model::new(spec)?;
    Ok(emit::controller(&model))
}
