// A nonlinear unicycle, RK4 with sub-steps, linearised once per call (mode `ltv`); it
// tracks a point ahead of the axle, a declared output.
mpc_macros::mpc! {
    /// A unicycle steered by its speed and turn rate.
    pub controller Unicycle {
        states { x, y, theta }
        inputs { v, w }
        params { l = 0.2 }
        outputs {
            px = x + l * cos(theta),
            py = y + l * sin(theta),
        }
        dynamics continuous {
            x = v * cos(theta),
            y = v * sin(theta),
            theta = w,
        }
        discretize rk4(dt = 0.1, substeps = 2);
        horizon { prediction = 15, control = 3 }
        cost {
            track [px, py, theta] weight diag(10, 10, 0.5);
            input weight diag(0.1, 0.1);
            input_rate weight 0.05;
        }
        constraints {
            0 <= v <= 1;
            -1.5 <= w <= 1.5;
        }
        solver ltv;
    }
}
