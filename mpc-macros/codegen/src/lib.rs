//! The code generator behind `mpc!`.
//!
//! The pipeline, one module per stage (so far [`parse`] and [`symbolic`]; `model` and `emit`
//! follow): [`parse`] (tokens to a spanned syntax tree; the grammar is in its docs) ->
//! `model` (validated problem) -> [`symbolic`] (expression graph, derivatives,
//! simplification, common subexpressions) -> `emit` (Rust code).

pub mod parse;
pub mod symbolic;
