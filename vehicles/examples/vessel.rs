//! `cargo run --release --example vessel`: the surface vessel from rest at the origin to a
//! point 10 m north and 5 m east, in a current of (0.1, -0.05) m/s it is told of.
use mpc_vehicles::vessel::{CURRENT, GOAL, PERIOD, run};

fn main() -> Result<(), mpc_runtime::mpc::SolveError> {
    let t = run(300)?;
    for (k, (x, tau)) in t.states.iter().zip(&t.inputs).enumerate().step_by(25) {
        println!(
            "t = {:5.1} s  position ({:6.2}, {:6.2})  heading {:6.2}  surge {:5.2} m/s  tau ({:5.2} N, {:5.2} N m)",
            k as f64 * PERIOD,
            x[0],
            x[1],
            x[2],
            x[3],
            tau[0],
            tau[1]
        );
    }
    let end = t.states.last().expect("a state");
    let miss = (end[0] - GOAL[0]).hypot(end[1] - GOAL[1]);
    println!(
        "current {CURRENT:?} m/s; end ({:.2}, {:.2}): {miss:.2} m from the goal",
        end[0], end[1]
    );
    Ok(())
}
