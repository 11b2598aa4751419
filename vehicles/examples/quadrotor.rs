//! `cargo run --release --example quadrotor`: the planar quadrotor from hover at the origin
//! to hover 1 m aside and 1 m up, each rotor within [0, 4] N.
use mpc_vehicles::quadrotor::{GOAL, PERIOD, T_MAX, run};

fn main() -> Result<(), mpc_runtime::mpc::SolveError> {
    let t = run(100)?;
    for (k, (x, f)) in t.states.iter().zip(&t.inputs).enumerate().step_by(5) {
        println!(
            "t = {:4.2} s  position ({:6.3}, {:6.3})  roll {:6.3}  thrusts ({:5.2}, {:5.2}) N",
            k as f64 * PERIOD,
            x[0],
            x[1],
            x[2],
            f[0],
            f[1]
        );
    }
    let end = t.states.last().expect("a state");
    let miss = (end[0] - GOAL[0]).hypot(end[1] - GOAL[1]);
    let (lo, hi) = t
        .inputs
        .iter()
        .flatten()
        .fold((f64::MAX, f64::MIN), |(a, b), f| (a.min(*f), b.max(*f)));
    println!(
        "end {end:.3?}: {miss:.4} m from the goal; thrusts in [{lo:.2}, {hi:.2}] of [0, {T_MAX}] N"
    );
    Ok(())
}
