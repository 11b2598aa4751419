//! Shared test material: problem generators used by the integration tests in `tests/` and by
//! the benchmarks, so that both exercise the same problems.

pub mod dense;
pub mod mpc_like;
pub mod qp_cases;
pub mod replay;

/// The largest difference between an answer and the witness's, relative to the witness's
/// largest entry (at least 1): the measure every agreement test holds to its tolerance.
pub fn relative_gap(answer: &[f64], witness: &[f64]) -> f64 {
    let scale = witness.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    let gap = answer
        .iter()
        .zip(witness)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    gap / scale
}

/// The paper's ASR parameters as docs/paper.md reads them (`asr-models`' own, the one place
/// test models and generated problems take them from), and the two layers' closed-loop
/// solves posed to the witness.
pub mod asr {
    pub use asr_models::params::*;

    use asr_models::scenario::Scenario;
    use asr_models::simulation::run_with;
    use asr_models::two_layer::{ReplannerSolve, TrackerSolve};
    use mpc_runtime::mpc::{Controller, Model, SolveError};
    use mpc_runtime::reference::mpc::{StepData, discrete_step};

    /// The witness's data for the re-planner's solve of a period.
    pub fn replanner_data(r: &ReplannerSolve) -> StepData {
        StepData {
            start_states: Vec::new(),
            state: r.state.to_array().to_vec(),
            track: r.reference.track.iter().map(|row| row.to_vec()).collect(),
            input_reference: r.reference.input.to_array().to_vec(),
            previous_input: r.reference.previous_input.to_array().to_vec(),
            params: r.params.scalars().to_vec(),
            start_moves: r
                .start_moves
                .iter()
                .map(|m| m.to_array().to_vec())
                .collect(),
            arrays: vec![
                r.params
                    .obstacles
                    .as_slice()
                    .iter()
                    .map(|o| o.to_array().to_vec())
                    .collect(),
            ],
        }
    }

    /// The witness's data for the tracker's solve of a period.
    pub fn tracker_data(t: &TrackerSolve) -> StepData {
        StepData {
            start_states: Vec::new(),
            state: t.state.to_array().to_vec(),
            track: t.reference.track.iter().map(|row| row.to_vec()).collect(),
            input_reference: t.reference.input.to_array().to_vec(),
            previous_input: t.reference.previous_input.to_array().to_vec(),
            params: t.params.scalars().to_vec(),
            start_moves: t
                .start_moves
                .iter()
                .map(|m| m.to_array().to_vec())
                .collect(),
            arrays: vec![],
        }
    }

    /// One closed-loop period: the plant's state and both layers' solves.
    #[derive(Clone, Debug)]
    pub struct Period {
        /// The plant's state at the period's start.
        pub state: [f64; 5],
        /// The re-planner's solve.
        pub replan: ReplannerSolve,
        /// The tracker's solve.
        pub track: TrackerSolve,
    }

    /// The benchmarks' periods: the first `per_scenario` of scenario A, then of B.
    pub fn record_a_then_b(per_scenario: usize) -> Vec<Period> {
        let mut v = record(&Scenario::a(), per_scenario);
        v.extend(record(&Scenario::b(), per_scenario));
        v
    }

    /// The tracker's solves of the benchmarks' periods ([`record_a_then_b`]`(300)`), as the
    /// witness's data without start moves (see [`crate::replay::warm_started`]).
    pub fn tracker_periods() -> Vec<StepData> {
        record_a_then_b(300)
            .iter()
            .map(|p| StepData {
                start_moves: Vec::new(),
                ..tracker_data(&p.track)
            })
            .collect()
    }

    /// The line run: `c` (a variant of the tracker, its parameters `[u_max, r_max, cx,
    /// cy]`) steers its own model for `periods` periods from 0.5 m and 0.8 rad off a
    /// straight line along `x` that moves 0.5 m sideways every 50 periods, its reference
    /// points advancing along the line at 0.3 m/s, still water; the steps it solved.
    pub fn line_run<C: Model + Controller<f64>>(
        c: &mut C,
        periods: usize,
    ) -> Result<Vec<StepData>, SolveError> {
        let d = C::DESCRIPTION;
        let params = vec![0.35, 2.0, 0.0, 0.0];
        let mut x = vec![0.0, -0.5, 0.8, 0.0, 0.0];
        let mut previous = vec![0.0; 4];
        let mut steps = Vec::with_capacity(periods);
        let mut z = vec![0.0; 4 * d.control + d.slacks()];
        let mut start = vec![vec![0.0; 4]; d.control];
        c.reset();
        for t in 0..periods {
            let line = 0.5 * (t / 50) as f64;
            let track = (0..d.prediction)
                .map(|k| vec![0.3 * T * (t + k + 1) as f64, line, 0.0])
                .collect();
            let step = StepData {
                start_states: Vec::new(),
                state: x.clone(),
                track,
                input_reference: vec![0.0; 4],
                previous_input: previous.clone(),
                params: params.clone(),
                start_moves: start.clone(),
                arrays: vec![],
            };
            crate::replay::solve_step(c, &step, &mut z)?;
            c.input_flat(&mut previous)?;
            start = crate::replay::next_start::<C>(&z);
            x = discrete_step::<C>(&x, &previous, &params);
            steps.push(step);
        }
        Ok(steps)
    }

    /// The first `periods` periods of `scenario` in the closed loop (fewer if it ends).
    pub fn record(scenario: &Scenario, periods: usize) -> Vec<Period> {
        let scenario = Scenario {
            duration: periods as f64 * T,
            ..scenario.clone()
        };
        let mut out = Vec::new();
        run_with(&scenario, &mut |_, layers| {
            let (replan, track) = (layers.last_replan, layers.last_track);
            let (Some(replan), Some(track)) = (replan, track) else {
                return;
            };
            out.push(Period {
                state: track.state.to_array(),
                replan,
                track,
            });
        })
        .expect("the closed loop runs");
        out.truncate(periods);
        out
    }
}

/// Classical RK4 for the tests' hand-written models (the vehicles' own, the one written
/// independently of the code generator's).
pub use mpc_vehicles::rk4;
