// A unicycle that parks (mode `rti`): a hard nonlinear inequality on the last predicted
// state (within 0.2 m of the origin), a soft heading bound at the end, a soft bound on the
// distance over the horizon's middle stages.
mpc_macros::mpc! {
    /// A unicycle that tracks a path but ends its horizon near the origin.
    pub controller ParkingUnicycle {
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
            -1 <= v <= 1;
            -1.5 <= w <= 1.5;
            r2 <= 0.04 terminal hard;
            -0.5 <= theta <= 0.5 terminal soft(5);
            r2 <= 1.5 stages 4..12 soft(20);
        }
        solver rti;
    }
}
