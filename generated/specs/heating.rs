// A heated room (linear, mode `qp`, the exact zero-order hold): an economic cost on the
// input at every stage (the energy bought at a run-time price), a least-squares term on a
// state and the input together, explicit blocks and a soft comfort bound.
mpc_macros::mpc! {
    /// A room heated through its wall, buying energy at a run-time price.
    pub controller Heating {
        states { room, wall }
        inputs { heat }
        params { outside = 5.0 }
        runtime { price }
        dynamics continuous {
            room = 0.4 * (wall - room) + 0.6 * heat,
            wall = 0.2 * (room - wall) + 0.1 * (outside - wall),
        }
        discretize zoh(dt = 0.5);
        horizon { prediction = 24, control = [1, 1, 2, 4, 8, 8] }
        cost {
            track [room] weight 2;
            input weight 0.05 per stage;
            // The energy bought over each stage.
            penalty price * heat per stage;
            // The heater's output against what the wall takes (zero in steady state).
            penalty 0.5 * (room - wall - 1.5 * heat)^2;
        }
        constraints {
            0 <= heat <= 4;
            19 <= room soft(20);
        }
        solver qp;
    }
}
