// A unicycle in a current forecast per stage, its turn-rate gain scheduled per stage (mode
// `rti`): values per stage that enter additively and multiply an input (so the model is
// linearised along the stages), and a scalar run-time bound beside them.
mpc_macros::mpc! {
    /// A unicycle drifting in a forecast current, its steering gain scheduled.
    pub controller DriftingUnicycle {
        states { x, y, theta }
        inputs { v, w }
        runtime { vmax, cx per stage, cy per stage, gain per stage }
        outputs { heading = theta }
        dynamics continuous {
            x = v * cos(theta) + cx,
            y = v * sin(theta) + cy,
            theta = gain * w,
        }
        discretize rk4(dt = 0.1, substeps = 2);
        horizon { prediction = 15, control = 3 }
        cost {
            track [x, y] weight diag(10, 10);
            input weight diag(0.1, 0.1);
            input_rate weight 0.05;
        }
        constraints {
            0 <= v <= vmax;
            -1.5 <= w <= 1.5;
            -0.6 <= heading <= 0.6 soft(20);
        }
        solver rti;
    }
}
