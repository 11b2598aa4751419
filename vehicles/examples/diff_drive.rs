//! `cargo run --release --example diff_drive`: the differential-drive robot from the origin
//! to 2 m ahead and 1 m to the left, facing ahead, its wheels within 10 rad/s.
use mpc_vehicles::diff_drive::{GOAL, PERIOD, W_MAX, run};

fn main() -> Result<(), mpc_runtime::mpc::SolveError> {
    let t = run(150)?;
    for (k, (x, w)) in t.states.iter().zip(&t.inputs).enumerate().step_by(10) {
        println!(
            "t = {:4.1} s  pose ({:6.3}, {:6.3}, {:6.3})  wheels ({:6.2}, {:6.2}) rad/s",
            k as f64 * PERIOD,
            x[0],
            x[1],
            x[2],
            w[0],
            w[1]
        );
    }
    let end = t.states.last().expect("a state");
    let miss = (end[0] - GOAL[0]).hypot(end[1] - GOAL[1]);
    let fastest = t
        .inputs
        .iter()
        .flatten()
        .fold(0.0f64, |m, w| m.max(w.abs()));
    println!(
        "end {:.3?}: {miss:.3} m from the goal; fastest wheel {fastest:.2} of {W_MAX} rad/s",
        end
    );
    Ok(())
}
