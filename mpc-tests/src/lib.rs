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

/// Classical RK4 for the tests' hand-written models: `substeps` steps of `dt / substeps`
/// of `x' = f(x)` (the input held), written independently of the code generator's.
pub fn rk4<const N: usize>(
    f: impl Fn(&[f64; N]) -> [f64; N],
    x: &[f64; N],
    dt: f64,
    substeps: usize,
) -> [f64; N] {
    let h = dt / substeps as f64;
    let add = |a: &[f64; N], k: &[f64; N], c: f64| -> [f64; N] {
        std::array::from_fn(|i| a[i] + c * k[i])
    };
    let mut x = *x;
    for _ in 0..substeps {
        let k1 = f(&x);
        let k2 = f(&add(&x, &k1, h / 2.0));
        let k3 = f(&add(&x, &k2, h / 2.0));
        let k4 = f(&add(&x, &k3, h));
        x = std::array::from_fn(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
    }
    x
}
