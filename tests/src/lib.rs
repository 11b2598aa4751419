//! Shared test material: problem generators used by the integration tests in `tests/` and by
//! the benchmarks, so that both exercise the same problems.

pub mod dense;
pub mod mpc_like;
pub mod qp_cases;

/// The paper's ASR parameters as docs/paper.md reads them (`asr-models`' own, the one place
/// test models and generated problems take them from), and the two layers' closed-loop
/// solves posed to the witness.
pub mod asr {
    pub use asr_models::params::*;

    use asr_models::scenario::Scenario;
    use asr_models::simulation::run_with;
    use asr_models::two_layer::{ReplannerSolve, TrackerSolve};
    use mpc_runtime::reference::mpc::StepData;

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
