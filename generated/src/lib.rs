//! The expansions of the `mpc!` instances in `specs/`, formatted and compiled.
//!
//! Each module is written by `cargo run -p mpc-regenerate` from the spec file of the same
//! name; `mpc-tests` fails when one is stale. The instances:
//!
//! - [`double_integrator`]: linear, mode `qp` (prediction, Hessian and factor are constants);
//! - [`mass_spring`]: linear, run-time input bounds, soft bounds on a state and an output;
//!   also as `MassSpringExact`, the state's bound a pure exact penalty (`l2 = 0`) with a
//!   weight tracking often overrides, the output's with its own l2 weight, and as
//!   `MassSpringRegularised`, the same with the default l2 weight, and as
//!   `MassSpringPerHorizon`, the state's bound one slack per side for the whole horizon;
//! - [`unicycle`]: nonlinear, RK4 with sub-steps, mode `ltv`, tracking declared outputs; also
//!   as `UnicycleLooped`, its condensing a loop over the stages;
//! - [`rate_limited`]: increment bounds given at run time;
//! - [`obstacle_unicycle`]: nonlinear, obstacle penalties over a run-time array, mode `sqp`;
//! - [`soft_circle`]: a soft nonlinear constraint (a bounded output), mode `sqp`; also as
//!   `SoftCircleExact`, a pure exact penalty, and as `SoftCirclePerHorizon`, one slack for
//!   the whole horizon;
//! - [`bicycle`]: a nonlinear tracker, mode `rti`;
//! - [`cartpole`]: the nonlinear cart-pole, mode `sqp`, with `terminal lqr` taken at the
//!   upright equilibrium;
//! - [`cartpole_lqr`]: TinyMPC's cart-pole linearised upright: a full stage weight matrix,
//!   `terminal lqr`, the exact zero-order hold (`discretize zoh`);
//! - [`heating`]: a heated room, mode `qp`: an economic cost on the input at every stage (a
//!   run-time price), a least-squares penalty on a state and the input together; also
//!   looped (its constants tables, its linear term by the adjoint);
//! - [`economic_unicycle`]: penalties of a state and an input, of the inputs alone once per
//!   move and per stage, mode `rti` with explicit blocks; also looped, and as mode `sqp`
//!   with the exact Hessian;
//! - [`windy_cart`]: a wind forecast per stage entering a linear model additively, mode
//!   `qp`; also looped;
//! - [`drifting_unicycle`]: a current forecast and a scheduled steering gain per stage (the
//!   gain multiplies an input), mode `rti`;
//! - [`fenced_cart`]: hard bounds on states, mode `qp` (`Err(Infeasible)` when they cannot
//!   be kept);
//! - [`fenced_unicycle`]: a hard bound on a nonlinear output, mode `rti`; also as mode `sqp`,
//!   whose line search weighs the bound's violation;
//! - [`docking_cart`]: bounds that hold at some predicted states: a hard terminal box, a
//!   soft speed limit on the first stages, a hard wall from a stage on, mode `qp`; also
//!   looped;
//! - [`parking_unicycle`]: a hard nonlinear terminal inequality and soft bounds on stage
//!   ranges, mode `rti`; also looped;
//! - [`powered_cart`]: a hard bound on an output of a state and an input together (a drive
//!   power `f v`), mode `rti`; also as mode `sqp`, hard and soft;
//! - [`inverted_pendulum`]: the unstable-plants issue's cart-pole as a new user declared
//!   it, mode `rti` at 30 stages and 5 moves; also with `warm_start = previous`, unblocked, at
//!   50 and 100 stages, and as mode `sqp` at 30, 50 and 100 stages; with multiple shooting,
//!   a pre-stabilising feedback (`feedback lqr`), and a swing-up under `sqp`;
//! - [`double_pendulum`]: do-mpc's double inverted pendulum on a cart, mode `rti` at 50
//!   stages and 5 moves; also under a pre-stabilising feedback;
//! - [`cstr`]: do-mpc's stirred tank reactor in physical units (gradients of order 1e-3),
//!   mode `sqp` at `tol = 1e-12`;
//! - the ASR's controllers and the other vehicles (`asr-models`, `mpc-vehicles`), whose
//!   spec files live in their crates.
#![no_std]

// The expansions are prettyplease's formatting, which the staleness test compares.
#[rustfmt::skip]
pub mod asr_replanner;
#[rustfmt::skip]
pub mod asr_tracker;
#[rustfmt::skip]
pub mod asr_tracker_rti;
#[rustfmt::skip]
pub mod bicycle;
#[rustfmt::skip]
pub mod cartpole;
#[rustfmt::skip]
pub mod cartpole_lqr;
#[rustfmt::skip]
pub mod cstr;
#[rustfmt::skip]
pub mod diff_drive;
#[rustfmt::skip]
pub mod docking_cart;
#[rustfmt::skip]
pub mod double_integrator;
#[rustfmt::skip]
pub mod double_pendulum;
#[rustfmt::skip]
pub mod drifting_unicycle;
#[rustfmt::skip]
pub mod economic_unicycle;
#[rustfmt::skip]
pub mod fenced_cart;
#[rustfmt::skip]
pub mod fenced_unicycle;
#[rustfmt::skip]
pub mod heating;
#[rustfmt::skip]
pub mod hover_quadrotor;
#[rustfmt::skip]
pub mod inverted_pendulum;
#[rustfmt::skip]
pub mod mass_spring;
#[rustfmt::skip]
pub mod mass_spring_damper;
#[rustfmt::skip]
pub mod obstacle_unicycle;
#[rustfmt::skip]
pub mod parking_unicycle;
#[rustfmt::skip]
pub mod powered_cart;
#[rustfmt::skip]
pub mod quadrotor;
#[rustfmt::skip]
pub mod rate_limited;
#[rustfmt::skip]
pub mod soft_circle;
#[rustfmt::skip]
pub mod two_mass_spring_damper;
#[rustfmt::skip]
pub mod unicycle;
#[rustfmt::skip]
pub mod vessel;
#[rustfmt::skip]
pub mod windy_cart;
