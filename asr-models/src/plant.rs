//! The robot as the simulations see it: the nonlinear five-state model with the thrust
//! allocation, written here by hand (independent of the controllers' `mpc!` equations) and
//! integrated by RK4 at 1 ms.

use crate::params::{B, D11, D22, M_R, M_U, NR, XU};

/// Surge force and yaw moment of the four thrusts (H layout: 1, 2 on the left, 3, 4 on the
/// right, all along the body's x axis).
pub fn allocate(f: &[f64; 4]) -> [f64; 2] {
    [f[0] + f[1] + f[2] + f[3], B * (f[2] + f[3] - f[0] - f[1])]
}

/// `x' = f(x, f)` for the state `(x, y, theta, u, r)`: kinematics, and surge and yaw
/// dynamics with linear and quadratic (dissipative) damping.
pub fn derivative(state: &[f64; 5], thrust: &[f64; 4]) -> [f64; 5] {
    derivative_off(state, thrust, &Deviation::default())
}

/// How the real robot differs from the paper's: its masses and its damping scaled, and a
/// constant water current.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Deviation {
    /// Factor on both masses (surge mass and yaw inertia, added mass included).
    pub mass: f64,
    /// Factor on every damping coefficient.
    pub damping: f64,
    /// The current's velocity `(x, y)` [m/s].
    pub current: [f64; 2],
}

impl Default for Deviation {
    /// The paper's robot in still water.
    fn default() -> Self {
        Self {
            mass: 1.0,
            damping: 1.0,
            current: [0.0; 2],
        }
    }
}

/// [`derivative`] for the robot that deviates by `d` (the velocities `(u, r)` relative to
/// the water, which the current carries).
pub fn derivative_off(state: &[f64; 5], thrust: &[f64; 4], d: &Deviation) -> [f64; 5] {
    let [_, _, theta, u, r] = *state;
    let [fu, fr] = allocate(thrust);
    let (m, c) = (d.mass, d.damping);
    [
        u * theta.cos() + d.current[0],
        u * theta.sin() + d.current[1],
        r,
        (fu - c * (D11 + XU * u.abs()) * u) / (m * M_U),
        (fr - c * (D22 + NR * r.abs()) * r) / (m * M_R),
    ]
}

/// The plant: its state and its integration step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plant {
    /// `(x, y, theta, u, r)`.
    pub state: [f64; 5],
    /// Integration step \[s\].
    pub step: f64,
    /// How it differs from the paper's robot.
    pub deviation: Deviation,
}

impl Plant {
    /// A plant at `state`, integrated at 1 ms.
    pub fn new(state: [f64; 5]) -> Self {
        Self {
            state,
            step: 1e-3,
            deviation: Deviation::default(),
        }
    }

    /// Advances by `duration` under constant thrusts (RK4 steps of at most `self.step`).
    pub fn advance(&mut self, thrust: &[f64; 4], duration: f64) {
        let steps = (duration / self.step).ceil().max(1.0) as usize;
        let h = duration / steps as f64;
        for _ in 0..steps {
            let x = self.state;
            let add =
                |k: &[f64; 5], c: f64| -> [f64; 5] { std::array::from_fn(|i| x[i] + c * k[i]) };
            let f = |x: &[f64; 5]| derivative_off(x, thrust, &self.deviation);
            let k1 = f(&x);
            let k2 = f(&add(&k1, h / 2.0));
            let k3 = f(&add(&k2, h / 2.0));
            let k4 = f(&add(&k3, h));
            self.state = std::array::from_fn(|i| {
                x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            });
        }
    }
}
