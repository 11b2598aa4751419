// A cart between two walls (linear, mode `qp`): hard bounds on a state held in the
// prediction, so a solve whose walls cannot be kept is `Err(Infeasible)`.
mpc_macros::mpc! {
    /// A cart on a track between walls, its speed limited too.
    pub controller FencedCart {
        states { p, v }
        inputs { f }
        dynamics continuous { p = v, v = f }
        discretize zoh(dt = 0.1);
        horizon { prediction = 20, control = 5 }
        cost {
            track [p] weight 10;
            input weight 0.05;
        }
        constraints {
            -2 <= f <= 2;
            -1 <= p <= 1 hard;
            -0.8 <= v <= 0.8 hard;
        }
        solver qp;
    }
}
