//! Shared test material: problem generators used by the integration tests in `tests/` and by
//! the benchmarks, so that both exercise the same problems.

pub mod dense;
pub mod mpc_like;
pub mod qp_cases;

/// The paper's ASR parameters with DESIGN.md's reading: `asr-models`' own, the one place
/// test models and generated problems take them from.
pub mod asr {
    pub use asr_models::params::*;
}
