//! The code generator behind `mpc!`.
//!
//! The pipeline, one module per stage (so far the symbolic stage; parse, model and emit
//! follow): `parse` (tokens to a spanned syntax tree) -> `model` (validated problem) ->
//! [`symbolic`] (expression graph, derivatives, simplification, common subexpressions) ->
//! `emit` (Rust code).

pub mod symbolic;
