//! The code generator behind `mpc!`.
//!
//! The pipeline runs one way, one module per stage: [`parse`] (tokens to a spanned syntax
//! tree; the grammar is in its docs) -> [`model`] (the validated problem, each rule a named
//! check; lowered to a graph) -> [`condense`] (a data product: the QP's layout, the model
//! functions and the condensing programs as graph nodes, the constant factor, the operation
//! counts) -> [`emit`] (prints that product as Rust). [`symbolic`] is the expression graph
//! the middle stages build on (derivatives, simplification, common subexpressions, the
//! schedule of a computation); [`formula`] reads run-time formulas in the same language;
//! [`linalg`] is the small dense linear algebra the model stage computes with (the
//! zero-order hold, the LQR terminal weight, weight matrices' eigenvalues).
#![deny(clippy::too_many_lines)]

pub mod condense;
pub mod emit;
pub mod formula;
pub mod linalg;
pub mod model;
pub mod parse;
pub mod symbolic;

use proc_macro2::{TokenStream, TokenTree};

/// Expands one `mpc!` invocation: the generated code, or every mistake found as errors at
/// their tokens.
pub fn expand(input: TokenStream) -> syn::Result<TokenStream> {
    expand_spec(syn::parse2(input)?)
}

/// What `mpc!` expands to: the generated code, or every mistake found as errors at their
/// tokens beside stubs of the controller's types ([`emit::stubs`]), so that the code using
/// them adds no errors of its own.
pub fn expand_or_stubs(input: TokenStream) -> TokenStream {
    let spec: parse::Spec = match syn::parse2(input) {
        Ok(spec) => spec,
        Err(e) => return e.into_compile_error(),
    };
    let krate = spec.krate.clone();
    expand_spec(spec.clone()).unwrap_or_else(|e| {
        let mut out = reroot(emit::stubs(&spec), krate.as_ref());
        out.extend(e.into_compile_error());
        out
    })
}

/// The expansion of a parsed specification.
pub fn expand_spec(spec: parse::Spec) -> syn::Result<TokenStream> {
    let krate = spec.krate.clone();
    let model = model::Model::new(spec)?;
    let condensed = condense::Condensed::new(&model)?;
    Ok(reroot(emit::controller(&model, &condensed), krate.as_ref()))
}

/// `tokens` with the runtime's path, written `::mpc_runtime` throughout the emitter, replaced
/// by the one the specification chose (`#[mpc(crate = path)]`, for a crate that reaches the
/// runtime through a re-export).
fn reroot(tokens: TokenStream, krate: Option<&syn::Path>) -> TokenStream {
    let Some(krate) = krate else {
        return tokens;
    };
    let trees: Vec<TokenTree> = tokens.into_iter().collect();
    let mut out = TokenStream::new();
    let mut i = 0;
    while i < trees.len() {
        let runtime = matches!(
            &trees[i..(i + 3).min(trees.len())],
            [TokenTree::Punct(a), TokenTree::Punct(b), TokenTree::Ident(name)]
                if a.as_char() == ':' && b.as_char() == ':' && name == "mpc_runtime"
        );
        if runtime {
            quote::ToTokens::to_tokens(krate, &mut out);
            i += 3;
            continue;
        }
        match &trees[i] {
            TokenTree::Group(g) => {
                let mut group =
                    proc_macro2::Group::new(g.delimiter(), reroot(g.stream(), Some(krate)));
                group.set_span(g.span());
                out.extend([TokenTree::Group(group)]);
            }
            tree => out.extend([tree.clone()]),
        }
        i += 1;
    }
    out
}
