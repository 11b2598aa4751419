//! The generic witness path (feature `reference`).
//!
//! A second, deliberately different implementation of everything the generated code does:
//! runtime-sized, heap-using, built on Clarabel. Generated solvers are verified against it;
//! it must never share algorithmic code with them.

mod model;
pub mod mpc;
pub mod qp;
