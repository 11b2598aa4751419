//! Vehicles other than the ASR, each declared with `mpc!` in a spec file of `specs/` (whose
//! expansion is committed under `generated/src`, like every instance's) beside a
//! hand-written model of the same vehicle, independent of the macro's equations, that the
//! closed loops use as the plant ([`closed_loop`]).
//!
//! - [`diff_drive`]: a differential-drive ground robot, wheel-speed limits (`rti`);
//! - [`vessel`]: a three-degree-of-freedom surface vessel (Fossen's model) in a current
//!   given at run time (`rti`);
//! - [`quadrotor`]: a planar quadrotor, thrust limits (`rti`);
//! - [`hover_quadrotor`]: a quadrotor linearised at hover, twelve states and four rotor
//!   thrusts (`qp`): the long-horizon issue's large model;
//! - [`mass_spring_damper`]: linear, on the compile-time path (`qp`);
//! - [`two_mass_spring_damper`]: two masses, 30 free moves and 60 soft rows (`qp`): the
//!   dense QP's many-iteration case.

use mpc_runtime::mpc::{Arguments, Controller, Model, SolveError};

/// Classical RK4: `substeps` steps of `dt / substeps` of `x' = f(x)`.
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

/// A closed loop's record: the plant's states (one more than the inputs) and the inputs
/// applied.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trajectory {
    /// The plant's state at each period's start, and after the last.
    pub states: Vec<Vec<f64>>,
    /// The inputs applied.
    pub inputs: Vec<Vec<f64>>,
    /// Each solve's moves, flat (the next solve's starting point, shifted).
    pub moves: Vec<Vec<f64>>,
    /// Each solve's QP working-set changes.
    pub qp_iterations: Vec<usize>,
}

/// A plant over one control period: the next state from the state and the input.
pub type PlantStep = dyn Fn(&[f64], &[f64]) -> Vec<f64>;

/// What a closed loop needs besides the controller: the hand-written plant, a constant
/// reference row for every stage, the input reference and the run-time parameters.
pub struct Setup<'a> {
    /// `x+ = plant(x, u)` over one control period (the hand-written model, integrated finely).
    pub plant: &'a PlantStep,
    /// The reference row (the goal) at every stage.
    pub goal: &'a [f64],
    /// The input reference.
    pub input_reference: &'a [f64],
    /// The scalar run-time parameters.
    pub params: &'a [f64],
}

/// Runs `controller` against the plant from `start` for `periods` periods.
pub fn closed_loop<C: Model + Controller<f64>>(
    controller: &mut C,
    setup: &Setup,
    start: &[f64],
    periods: usize,
) -> Result<Trajectory, SolveError> {
    let goal = |_| (setup.goal.to_vec(), setup.input_reference.to_vec());
    let (plant, params, previous) = (setup.plant, setup.params, setup.input_reference);
    closed_loop_between(controller, plant, params, start, previous, periods, &goal)
}

/// [`closed_loop`] between set-points: the goal row and the input reference of period `k`
/// are `set_point(k)`, the input applied before the first period `previous`.
pub fn closed_loop_between<C: Model + Controller<f64>>(
    controller: &mut C,
    plant: &PlantStep,
    params: &[f64],
    start: &[f64],
    previous: &[f64],
    periods: usize,
    set_point: &dyn Fn(usize) -> (Vec<f64>, Vec<f64>),
) -> Result<Trajectory, SolveError> {
    let d = C::DESCRIPTION;
    let mut z = vec![0.0; d.inputs.len() * d.control + d.slacks()];
    let mut x = start.to_vec();
    let mut previous = previous.to_vec();
    let mut out = Trajectory::default();
    for k in 0..periods {
        let (goal, input_reference) = set_point(k);
        let track: Vec<f64> = (0..d.prediction)
            .flat_map(|_| goal.iter().copied())
            .collect();
        let args = Arguments {
            state: &x,
            track: &track,
            input_reference: &input_reference,
            previous_input: &previous,
            params,
            arrays: &[],
        };
        let outcome = controller.solve_flat(&args, &mut z)?;
        let mut u = vec![0.0; d.inputs.len()];
        controller.input_flat(&mut u)?;
        out.moves.push(z[..d.inputs.len() * d.control].to_vec());
        out.qp_iterations.push(outcome.qp_iterations);
        out.states.push(x.clone());
        x = plant(&x, &u);
        previous.clone_from(&u);
        out.inputs.push(u);
    }
    out.states.push(x);
    Ok(out)
}

/// Plant integration steps per control period.
pub const PLANT_STEPS: usize = 50;

/// The differential-drive robot.
pub mod diff_drive {
    include!("../specs/diff_drive.rs");

    /// Wheel radius, wheel separation \[m\], wheel-speed limit [rad/s].
    pub const RADIUS: f64 = 0.05;
    /// Wheel separation \[m\].
    pub const TRACK: f64 = 0.30;
    /// Wheel-speed limit [rad/s].
    pub const W_MAX: f64 = 10.0;

    /// The hand-written kinematics: `(x, y, theta)' ` under wheel speeds `(wl, wr)`.
    pub fn derivative(s: &[f64; 3], w: &[f64; 2]) -> [f64; 3] {
        let v = RADIUS * (w[0] + w[1]) / 2.0;
        let omega = RADIUS * (w[1] - w[0]) / TRACK;
        [v * s[2].cos(), v * s[2].sin(), omega]
    }

    /// Control period \[s\].
    pub const PERIOD: f64 = 0.1;
    /// Start pose.
    pub const START: [f64; 3] = [0.0, 0.0, 0.0];
    /// Goal pose `(x, y, theta)`: 2 m ahead, 1 m to the left, facing ahead again.
    pub const GOAL: [f64; 3] = [2.0, 1.0, 0.0];

    /// One period of the plant.
    pub fn plant(x: &[f64], w: &[f64]) -> Vec<f64> {
        let (x, w) = ([x[0], x[1], x[2]], [w[0], w[1]]);
        crate::rk4(|s| derivative(s, &w), &x, PERIOD, crate::PLANT_STEPS).to_vec()
    }

    /// The closed loop from [`START`] to [`GOAL`].
    pub fn run(periods: usize) -> Result<crate::Trajectory, ::mpc_runtime::mpc::SolveError> {
        let setup = crate::Setup {
            plant: &plant,
            goal: &GOAL,
            input_reference: &[0.0; 2],
            params: &[],
        };
        crate::closed_loop(&mut DiffDrive::new(), &setup, &START, periods)
    }
}

/// The surface vessel.
pub mod vessel {
    include!("../specs/vessel.rs");

    /// Mass with added mass in surge, sway, yaw [kg, kg, kg m^2].
    pub const M: [f64; 3] = [25.8, 33.8, 2.76];
    /// Linear damping in surge, sway, yaw.
    pub const D: [f64; 3] = [2.0, 7.0, 1.9];

    /// The hand-written model: `eta' = R(psi) nu + current`, `M nu' + C(nu) nu + D nu = tau`
    /// with `tau = (tau_u, 0, tau_r)`, written in matrix form.
    pub fn derivative(s: &[f64; 6], tau: &[f64; 2], current: &[f64; 2]) -> [f64; 6] {
        let [_, _, psi, u, v, r] = *s;
        let (c, sn) = (psi.cos(), psi.sin());
        // C(nu) nu for diagonal M: (-m22 v r, m11 u r, (m22 - m11) u v).
        let coriolis = [-M[1] * v * r, M[0] * u * r, (M[1] - M[0]) * u * v];
        let force = [tau[0], 0.0, tau[1]];
        let nu = [u, v, r];
        let accel: [f64; 3] =
            std::array::from_fn(|i| (force[i] - coriolis[i] - D[i] * nu[i]) / M[i]);
        [
            c * u - sn * v + current[0],
            sn * u + c * v + current[1],
            r,
            accel[0],
            accel[1],
            accel[2],
        ]
    }

    /// Control period \[s\].
    pub const PERIOD: f64 = 0.2;
    /// Start: at rest at the origin, heading north.
    pub const START: [f64; 6] = [0.0; 6];
    /// Goal position `(x, y)`.
    pub const GOAL: [f64; 2] = [10.0, 5.0];
    /// The current of the closed loop [m/s].
    pub const CURRENT: [f64; 2] = [0.1, -0.05];

    /// One period of the plant in [`CURRENT`].
    pub fn plant(x: &[f64], tau: &[f64]) -> Vec<f64> {
        let x: [f64; 6] = std::array::from_fn(|i| x[i]);
        let tau = [tau[0], tau[1]];
        crate::rk4(
            |s| derivative(s, &tau, &CURRENT),
            &x,
            PERIOD,
            crate::PLANT_STEPS,
        )
        .to_vec()
    }

    /// The closed loop from [`START`] to [`GOAL`] in [`CURRENT`].
    pub fn run(periods: usize) -> Result<crate::Trajectory, ::mpc_runtime::mpc::SolveError> {
        let setup = crate::Setup {
            plant: &plant,
            goal: &GOAL,
            input_reference: &[0.0; 2],
            params: &CURRENT,
        };
        crate::closed_loop(&mut Vessel::new(), &setup, &START, periods)
    }
}

/// The planar quadrotor.
pub mod quadrotor {
    include!("../specs/quadrotor.rs");

    /// Mass \[kg\], roll inertia [kg m^2], rotor arm \[m\], gravity [m/s^2], thrust limit \[N\].
    pub const MASS: f64 = 0.5;
    /// Roll inertia [kg m^2].
    pub const INERTIA: f64 = 0.004;
    /// Rotor arm \[m\].
    pub const ARM: f64 = 0.15;
    /// Gravity [m/s^2].
    pub const G: f64 = 9.81;
    /// Thrust limit per rotor \[N\].
    pub const T_MAX: f64 = 4.0;

    /// The hand-written model: thrust along the body's z axis, rolled by `phi`.
    pub fn derivative(s: &[f64; 6], t: &[f64; 2]) -> [f64; 6] {
        let [_, _, phi, vy, vz, omega] = *s;
        let total = t[0] + t[1];
        [
            vy,
            vz,
            omega,
            -total * phi.sin() / MASS,
            total * phi.cos() / MASS - G,
            ARM * (t[0] - t[1]) / INERTIA,
        ]
    }

    /// Each rotor's thrust at hover.
    pub const HOVER: f64 = MASS * G / 2.0;

    /// Control period \[s\].
    pub const PERIOD: f64 = 0.05;
    /// Start: hovering at the origin.
    pub const START: [f64; 6] = [0.0; 6];
    /// Goal: hovering 1 m to the side and 1 m up, level.
    pub const GOAL: [f64; 6] = [1.0, 1.0, 0.0, 0.0, 0.0, 0.0];

    /// One period of the plant.
    pub fn plant(x: &[f64], t: &[f64]) -> Vec<f64> {
        let x: [f64; 6] = std::array::from_fn(|i| x[i]);
        let t = [t[0], t[1]];
        crate::rk4(|s| derivative(s, &t), &x, PERIOD, crate::PLANT_STEPS).to_vec()
    }

    /// The closed loop from [`START`] to [`GOAL`], the hover thrust as input reference.
    pub fn run(periods: usize) -> Result<crate::Trajectory, ::mpc_runtime::mpc::SolveError> {
        let setup = crate::Setup {
            plant: &plant,
            goal: &GOAL,
            input_reference: &[HOVER; 2],
            params: &[],
        };
        crate::closed_loop(&mut Quadrotor::new(), &setup, &START, periods)
    }
}

/// The quadrotor linearised at hover.
pub mod hover_quadrotor {
    include!("../specs/hover_quadrotor.rs");

    /// Mass \[kg\].
    pub const MASS: f64 = 1.0;
    /// Gravity [m/s^2].
    pub const G: f64 = 9.81;
    /// Rotor arm \[m\].
    pub const ARM: f64 = 0.2;
    /// Inertias about the body axes [kg m^2].
    pub const INERTIA: [f64; 3] = [0.01, 0.01, 0.02];
    /// Yaw moment per newton of thrust \[m\].
    pub const KAPPA: f64 = 0.016;
    /// Thrust limit per rotor \[N\].
    pub const F_MAX: f64 = 6.0;
    /// Each rotor's thrust at hover \[N\].
    pub const HOVER: f64 = MASS * G / 4.0;

    /// The hand-written model, `(position, roll pitch yaw, velocity, body rates)`: the
    /// rotors' torques `(arm (f2 - f4), arm (f3 - f1), kappa (f1 - f2 + f3 - f4))`, the
    /// thrust tilted by the small angles.
    pub fn derivative(s: &[f64; 12], f: &[f64; 4]) -> [f64; 12] {
        let (angles, velocity, rates) = (&s[3..6], &s[6..9], &s[9..12]);
        let torque = [
            ARM * (f[1] - f[3]),
            ARM * (f[2] - f[0]),
            KAPPA * (f[0] - f[1] + f[2] - f[3]),
        ];
        let thrust: f64 = f.iter().sum();
        let acceleration = [G * angles[1], -G * angles[0], thrust / MASS - G];
        let mut d = [0.0; 12];
        d[..3].copy_from_slice(velocity);
        d[3..6].copy_from_slice(rates);
        d[6..9].copy_from_slice(&acceleration);
        for i in 0..3 {
            d[9 + i] = torque[i] / INERTIA[i];
        }
        d
    }

    /// Control period \[s\].
    pub const PERIOD: f64 = 0.05;
    /// Start: hovering at the origin.
    pub const START: [f64; 12] = [0.0; 12];
    /// Goal: hovering 1 m ahead, 1 m to the side and 0.5 m up, turned 0.5 rad. The
    /// reference's columns are `[x, y, z, psi]` (tracked), then `phi, theta` and the rates.
    pub const GOAL: [f64; 12] = [1.0, 1.0, 0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];

    /// One period of the plant.
    pub fn plant(x: &[f64], f: &[f64]) -> Vec<f64> {
        let x: [f64; 12] = std::array::from_fn(|i| x[i]);
        let f = [f[0], f[1], f[2], f[3]];
        crate::rk4(|s| derivative(s, &f), &x, PERIOD, crate::PLANT_STEPS).to_vec()
    }

    /// The closed loop from [`START`] to [`GOAL`], the hover thrust as input reference.
    pub fn run(periods: usize) -> Result<crate::Trajectory, ::mpc_runtime::mpc::SolveError> {
        let setup = crate::Setup {
            plant: &plant,
            goal: &GOAL,
            input_reference: &[HOVER; 4],
            params: &[],
        };
        crate::closed_loop(&mut HoverQuadrotor::new(), &setup, &START, periods)
    }
}

/// The mass-spring-damper.
pub mod mass_spring_damper {
    include!("../specs/mass_spring_damper.rs");

    /// Mass \[kg\], stiffness [N/m], damping [N s/m], force limit \[N\].
    pub const MASS: f64 = 1.0;
    /// Stiffness [N/m].
    pub const K: f64 = 4.0;
    /// Damping [N s/m].
    pub const C: f64 = 0.8;
    /// Force limit \[N\].
    pub const F_MAX: f64 = 3.0;

    /// The hand-written model.
    pub fn derivative(s: &[f64; 2], f: &[f64; 1]) -> [f64; 2] {
        [s[1], (f[0] - K * s[0] - C * s[1]) / MASS]
    }

    /// Control period \[s\].
    pub const PERIOD: f64 = 0.05;
    /// Start: at rest at the spring's rest length.
    pub const START: [f64; 2] = [0.0, 0.0];
    /// Goal: held 0.5 m out (2 N against the spring), at rest.
    pub const GOAL: [f64; 2] = [0.5, 0.0];

    /// One period of the plant.
    pub fn plant(x: &[f64], f: &[f64]) -> Vec<f64> {
        let (x, f) = ([x[0], x[1]], [f[0]]);
        crate::rk4(|s| derivative(s, &f), &x, PERIOD, crate::PLANT_STEPS).to_vec()
    }

    /// The closed loop from [`START`] to [`GOAL`].
    pub fn run(periods: usize) -> Result<crate::Trajectory, ::mpc_runtime::mpc::SolveError> {
        let setup = crate::Setup {
            plant: &plant,
            goal: &GOAL,
            input_reference: &[0.0],
            params: &[],
        };
        crate::closed_loop(&mut MassSpringDamper::new(), &setup, &START, periods)
    }
}

/// The two-mass spring-damper, steered between set-points of the second mass.
pub mod two_mass_spring_damper {
    include!("../specs/two_mass_spring_damper.rs");

    /// Masses \[kg\].
    pub const MASS: [f64; 2] = [1.0, 1.0];
    /// Stiffness of the wall's spring and of the one between the masses [N/m].
    pub const K: [f64; 2] = [4.0, 2.0];
    /// Damping of the wall's damper and of the one between the masses [N s/m].
    pub const C: [f64; 2] = [0.4, 0.4];
    /// Force limit \[N\].
    pub const F_MAX: f64 = 3.0;
    /// The soft speed limit of each mass [m/s].
    pub const V_MAX: f64 = 0.3;

    /// The hand-written model: `(p1, v1, p2, v2)'` under the force on the first mass.
    pub fn derivative(s: &[f64; 4], f: &[f64; 1]) -> [f64; 4] {
        let [p1, v1, p2, v2] = *s;
        let coupling = K[1] * (p1 - p2) + C[1] * (v1 - v2);
        [
            v1,
            (f[0] - K[0] * p1 - C[0] * v1 - coupling) / MASS[0],
            v2,
            coupling / MASS[1],
        ]
    }

    /// Control period \[s\].
    pub const PERIOD: f64 = 0.05;
    /// Start: at rest at the springs' rest lengths.
    pub const START: [f64; 4] = [0.0; 4];
    /// The second mass's set-points, switched every [`SWITCH`] periods \[m\].
    pub const SET_POINTS: [f64; 2] = [0.5, -0.5];
    /// Periods between set-point changes.
    pub const SWITCH: usize = 160;

    /// One period of the plant.
    pub fn plant(x: &[f64], f: &[f64]) -> Vec<f64> {
        let (x, f) = ([x[0], x[1], x[2], x[3]], [f[0]]);
        crate::rk4(|s| derivative(s, &f), &x, PERIOD, crate::PLANT_STEPS).to_vec()
    }

    /// The set-point of period `k`: the second mass at [`SET_POINTS`], switched every
    /// [`SWITCH`] periods, both masses there at rest (the springs' equilibrium: the first
    /// mass level with the second, the force `K[0]` times the position).
    pub fn set_point(k: usize) -> ([f64; 4], f64) {
        let p = SET_POINTS[(k / SWITCH) % SET_POINTS.len()];
        ([p, 0.0, p, 0.0], K[0] * p)
    }

    /// A closed loop of `periods` periods from [`START`] between the set-points. The
    /// reference's columns are `[p2, p1, v1, v2]` (the tracked quantity, then the terminal
    /// ones).
    pub fn run(periods: usize) -> Result<crate::Trajectory, ::mpc_runtime::mpc::SolveError> {
        let reference = |k| {
            let (goal, force) = set_point(k);
            (vec![goal[2], goal[0], goal[1], goal[3]], vec![force])
        };
        let mut c = TwoMassSpringDamper::new();
        crate::closed_loop_between(&mut c, &plant, &[], &START, &[0.0], periods, &reference)
    }
}
