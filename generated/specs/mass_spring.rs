// A linear model with run-time bounds and soft bounds on a state and on an output.
mpc_macros::mpc! {
    /// A mass on a damped spring, pushed by a force.
    pub controller MassSpring {
        states { x, v }
        inputs { f }
        params { m = 1.0, k = 2.0, c = 0.4 }
        runtime { f_max, v_max }
        outputs { spring = k * x }
        dynamics continuous {
            x = v,
            v = (f - k * x - c * v) / m,
        }
        discretize euler(dt = 0.05, substeps = 2);
        horizon { prediction = 15, control = 3 }
        cost {
            track [x] weight 10;
            input weight 0.05;
            input_rate weight 0.01;
        }
        constraints {
            -f_max <= f <= f_max;
            -v_max <= v <= v_max soft(100);
            spring <= 1.5 soft(50);
        }
        solver qp;
    }
}
