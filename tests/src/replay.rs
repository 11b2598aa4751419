//! Replayed sequences of steps: every contender (a generated controller, another form of
//! it, the witness) solves the same QPs when each step carries the start moves one
//! controller's solve of the step before left (its answer moved on and blocked again, as
//! its `warm_start` says).

use mpc_runtime::mpc::{Arguments, Controller, Model, Outcome, SolveError};
use mpc_runtime::reference::mpc::StepData;

/// Solves `step` from its start moves, writing the decision vector (moves, then slacks)
/// into `decision`.
pub fn solve_step<C: Controller<f64>>(
    c: &mut C,
    step: &StepData,
    decision: &mut [f64],
) -> Result<Outcome<f64>, SolveError> {
    let moves: Vec<f64> = step.start_moves.iter().flatten().copied().collect();
    c.set_moves_flat(&moves)?;
    let track: Vec<f64> = step.track.iter().flatten().copied().collect();
    let args = Arguments {
        state: &step.state,
        track: &track,
        input_reference: &step.input_reference,
        previous_input: &step.previous_input,
        params: &step.params,
        arrays: &[],
    };
    c.solve_flat(&args, decision)
}

/// `steps` with the start moves `c` leaves solving them in order from zero moves: each
/// step's are the answer to the one before, moved on and blocked again.
pub fn warm_started<C: Model + Controller<f64>>(
    c: &mut C,
    steps: &[StepData],
) -> Result<Vec<StepData>, SolveError> {
    let d = C::DESCRIPTION;
    let mut z = vec![0.0; d.inputs.len() * d.control + d.slacks()];
    let mut start = vec![vec![0.0; d.inputs.len()]; d.control];
    c.reset();
    steps
        .iter()
        .map(|s| {
            let step = StepData {
                start_moves: start.clone(),
                ..s.clone()
            };
            solve_step(c, &step, &mut z)?;
            start = next_start::<C>(&z);
            Ok(step)
        })
        .collect()
}

/// The start moves the answer `decision` (moves, then slacks) leaves for the next step: its
/// moves moved on and blocked again, as `C`'s warm start says.
pub fn next_start<C: Model>(decision: &[f64]) -> Vec<Vec<f64>> {
    let d = C::DESCRIPTION;
    let nu = d.inputs.len();
    let mut start: Vec<Vec<f64>> = decision[..nu * d.control]
        .chunks(nu)
        .map(<[f64]>::to_vec)
        .collect();
    d.mode.warm_start().apply(&mut start, d.blocks);
    start
}
