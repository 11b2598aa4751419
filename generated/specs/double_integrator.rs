// A double integrator on the compile-time path (mode `qp`): its prediction matrices, the
// condensed Hessian and its factor are constants of the expansion.
mpc_macros::mpc! {
    /// Position and velocity under a bounded acceleration.
    pub controller DoubleIntegrator {
        states { p, v }
        inputs { a }
        params { dt = 0.1 }
        dynamics discrete {
            p = p + dt * v + 0.5 * dt^2 * a,
            v = v + dt * a,
        }
        horizon { prediction = 20, control = 4 }
        cost {
            track [p, v] weight diag(10, 1);
            terminal [p] weight 50;
            input weight 0.1;
        }
        constraints {
            -1 <= a <= 1;
        }
        solver qp;
    }
}
