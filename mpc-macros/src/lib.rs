//! `mpc!`: declares a model predictive controller. The work is done by `mpc-codegen`
//! (parse, model, symbolic, emit); this crate only hands it the tokens and turns its errors
//! into compile errors at the offending tokens.

use proc_macro::TokenStream;

#[doc = include_str!("mpc.md")]
#[doc = ""]
#[doc = include_str!("language.md")]
#[proc_macro]
pub fn mpc(input: TokenStream) -> TokenStream {
    mpc_codegen::expand_or_stubs(input.into()).into()
}

// README.md's examples, compiled and run as doctests.
#[doc = include_str!("../../README.md")]
#[cfg(doctest)]
mod readme {}
