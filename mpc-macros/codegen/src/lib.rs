//! The code generator behind `mpc!`.
//!
//! The pipeline, one module per stage (so far [`parse`], [`model`] and [`symbolic`]; `emit`
//! follows): [`parse`] (tokens to a spanned syntax tree; the grammar is in its docs) ->
//! [`model`] (validated problem, lowered to a graph) -> [`symbolic`] (expression graph,
//! derivatives, simplification, common subexpressions) -> `emit` (Rust code).

pub mod model;
pub mod parse;
pub mod symbolic;
