// A unicycle with economic terms (mode `rti`, explicit blocks): a drag that grows with the
// heading (a penalty of a state and an input together, its Hessian indefinite in places and
// clipped), a turn-rate preference counted once per move (its Hessian a constant), and a
// quartic speed cost counted at every stage.
mpc_macros::mpc! {
    /// A unicycle that tracks a path and pays for its speed and turning.
    pub controller EconomicUnicycle {
        states { x, y, theta }
        inputs { v, w }
        dynamics continuous {
            x = v * cos(theta),
            y = v * sin(theta),
            theta = w,
        }
        discretize rk4(dt = 0.1, substeps = 2);
        horizon { prediction = 15, control = [1, 2, 4, 8] }
        cost {
            track [x, y] weight diag(5, 5);
            input weight diag(0.01, 0.01);
            penalty 0.4 * v^2 * (1 + 0.5 * sin(theta)^2);
            penalty 0.3 * (w - 0.2)^2;
            penalty 0.05 * v^4 per stage;
        }
        constraints {
            0 <= v <= 1;
            -1.5 <= w <= 1.5;
        }
        solver rti;
    }
}
