// A unicycle inside a circular fence (mode `rti`): a hard bound on a nonlinear output, held
// linearised along the start moves' trajectory.
mpc_macros::mpc! {
    /// A unicycle that tracks a path but stays within 1 m of the origin.
    pub controller FencedUnicycle {
        states { x, y, theta }
        inputs { v, w }
        outputs { r2 = x^2 + y^2 }
        dynamics continuous {
            x = v * cos(theta),
            y = v * sin(theta),
            theta = w,
        }
        discretize rk4(dt = 0.1, substeps = 2);
        horizon { prediction = 15, control = 3 }
        cost {
            track [x, y] weight diag(10, 10);
            input weight diag(0.1, 0.1);
            input_rate weight 0.05;
        }
        constraints {
            0 <= v <= 1;
            -1.5 <= w <= 1.5;
            r2 <= 1 hard;
        }
        solver rti;
    }
}
