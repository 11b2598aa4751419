//! `cargo run --release --example mass_spring_damper`: the linear example on the
//! compile-time path (its condensed Hessian and factor are constants), from rest to 0.5 m.
use mpc_vehicles::mass_spring_damper::{F_MAX, GOAL, MassSpringDamper, PERIOD, run};

fn main() -> Result<(), mpc_runtime::mpc::SolveError> {
    let t = run(80)?;
    for (k, (x, f)) in t.states.iter().zip(&t.inputs).enumerate().step_by(5) {
        println!(
            "t = {:4.2} s  position {:6.3} m  speed {:6.3} m/s  force {:6.3} N",
            k as f64 * PERIOD,
            x[0],
            x[1],
            f[0]
        );
    }
    let end = t.states.last().expect("a state");
    println!(
        "end {end:.4?} (goal {GOAL:?}); force within {F_MAX} N; {} QP variables, their Hessian's factor a constant",
        MassSpringDamper::<f64>::QP_VARIABLES
    );
    Ok(())
}
