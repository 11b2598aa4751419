// A linear time-invariant example on the compile-time path: the prediction, the condensed
// Hessian and its factor are constants computed in the macro.
mpc_macros::mpc! {
    /// A 1 kg mass on a spring (4 N/m) and damper (0.8 N s/m), pushed by at most 3 N.
    pub controller MassSpringDamper {
        states { p, v }
        inputs { f }
        params { m = 1.0, k = 4.0, c = 0.8 }
        dynamics continuous {
            p = v,
            v = (f - k * p - c * v) / m,
        }
        discretize rk4(dt = 0.05, substeps = 1);
        horizon { prediction = 30, control = 4 }
        cost {
            track [p] weight 50;
            terminal [p, v] weight diag(100, 10);
            input weight 0.01;
            input_rate weight 0.05;
        }
        constraints {
            -3.0 <= f <= 3.0;
            -0.8 <= v <= 0.8 soft(200);
        }
        solver qp;
    }
}
