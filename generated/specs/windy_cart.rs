// A cart pushed by a forecast wind (linear, mode `qp`): a run-time value per stage that
// enters the dynamics additively, so the Hessian stays a constant.
mpc_macros::mpc! {
    /// A cart on a track under a wind force forecast for each stage.
    pub controller WindyCart {
        states { p, v }
        inputs { f }
        params { mass = 2.0, drag = 0.5 }
        runtime { wind per stage }
        dynamics continuous {
            p = v,
            v = (f + wind - drag * v) / mass,
        }
        discretize rk4(dt = 0.1);
        horizon { prediction = 20, control = 5 }
        cost {
            track [p] weight 10;
            input weight 0.05;
            input_rate weight 0.1;
        }
        constraints {
            -2 <= f <= 2;
            -0.8 <= v <= 0.8 soft(50);
        }
        solver qp;
    }
}
