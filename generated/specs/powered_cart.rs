// A cart whose drive is limited in power (mode `rti`): a hard bound on an output of a state
// and an input together, `f v`, taken with the input that makes the state.
mpc_macros::mpc! {
    /// A cart driven to a set-point with at most 1.5 W of drive power, either way.
    pub controller PoweredCart {
        states { p, v }
        inputs { f }
        params { m = 1.0, c = 0.2 }
        outputs { power = f * v }
        dynamics continuous { p = v, v = (f - c * v) / m }
        discretize rk4(dt = 0.1, substeps = 1);
        horizon { prediction = 20, control = 5 }
        cost {
            track [p] weight 10;
            input weight 0.01;
        }
        constraints {
            -4 <= f <= 4;
            -1.5 <= power <= 1.5 hard;
        }
        solver rti;
    }
}
