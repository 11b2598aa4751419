//! The paper's parameters (Section IV) as docs/paper.md reads them: SI units, damping as
//! dissipative magnitudes, the H-layout allocation with `b = 0.10 m`.

/// Surge mass with added mass \[kg\].
pub const M_U: f64 = 0.4212;
/// Yaw inertia with added inertia [kg m^2].
pub const M_R: f64 = 0.0021;
/// Linear surge damping [kg/s].
pub const D11: f64 = 4.818;
/// Linear yaw damping [kg m^2/s].
pub const D22: f64 = 0.1225;
/// Quadratic surge damping, magnitude [kg/m].
pub const XU: f64 = 4.8276;
/// Quadratic yaw damping, magnitude [kg m^2].
pub const NR: f64 = 3.2702e-4;
/// Half the distance between the thruster pairs \[m\].
pub const B: f64 = 0.10;
/// Thrust limit of each thruster \[N\].
pub const F_MAX: f64 = 3.0;
/// Control period of both layers \[s\].
pub const T: f64 = 0.05;
/// Surge speed of the re-planner's kinematic model and of the nominal runs [m/s].
pub const U0: f64 = 0.15;
/// Body radius, for judging clearance \[m\] (not in the paper).
pub const ROBOT_RADIUS: f64 = 0.15;
/// Obstacle weight of the re-planner (the paper's `S_obs`).
pub const S_OBS: f64 = 50.0;
/// Soft surge-speed limit of the tracker [m/s].
pub const U_MAX: f64 = 1.0;
/// Soft yaw-rate limit of the tracker [rad/s].
pub const R_MAX: f64 = 2.0;

/// The top steady surge speed [m/s], about 1.155: all four thrusters at [`F_MAX`] against
/// the surge damping, `4 F_MAX = D11 u + XU u^2`.
pub fn top_speed() -> f64 {
    let thrust = 4.0 * F_MAX;
    (-D11 + (D11 * D11 + 4.0 * XU * thrust).sqrt()) / (2.0 * XU)
}
