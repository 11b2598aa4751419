//! Shared test material: problem generators used by the integration tests in `tests/` and by
//! the benchmarks, so that both exercise the same problems.

pub mod dense;
pub mod mpc_like;
pub mod qp_cases;

/// The paper's ASR parameters with DESIGN.md's reading (SI, dissipative damping as
/// magnitudes, b = 0.10 m): the one place test models and generated problems take them from.
pub mod asr {
    /// Surge mass (with added mass) [kg].
    pub const M_U: f64 = 0.4212;
    /// Yaw inertia (with added inertia) [kg m^2].
    pub const M_R: f64 = 0.0021;
    /// Linear surge damping.
    pub const D11: f64 = 4.818;
    /// Linear yaw damping.
    pub const D22: f64 = 0.1225;
    /// Quadratic surge damping (magnitude).
    pub const XU: f64 = 4.8276;
    /// Quadratic yaw damping (magnitude).
    pub const NR: f64 = 3.2702e-4;
    /// Half distance between the thruster pairs [m].
    pub const B: f64 = 0.10;
    /// Sample time [s].
    pub const T: f64 = 0.05;
    /// Thrust limit per thruster [N].
    pub const F_MAX: f64 = 3.0;
}
