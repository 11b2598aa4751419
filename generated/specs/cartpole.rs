// The nonlinear cart-pole of the unstable-plants issue, with the LQR cost beyond the
// horizon taken at the upright equilibrium.
mpc_macros::mpc! {
    /// A pole on a cart pushed by a force (`theta = 0` upright).
    pub controller Cartpole {
        states { x, xdot, theta, thetadot }
        inputs { f }
        params { mc = 1.0, mp = 0.1, l = 0.5, g = 9.81 }
        let s = sin(theta);
        let c = cos(theta);
        let xdd = (f + mp * l * s * thetadot^2 - mp * g * s * c) / (mc + mp * s^2);
        dynamics continuous {
            x = xdot,
            xdot = xdd,
            theta = thetadot,
            thetadot = (g * s - c * xdd) / l,
        }
        discretize rk4(dt = 0.05, substeps = 1);
        horizon { prediction = 30, control = 5 }
        cost {
            track [x, theta] weight diag(1, 20);
            terminal lqr(theta = 0, f = 0);
            input weight 0.01;
        }
        constraints {
            -10 <= f <= 10;
        }
        solver sqp(max_iter = 50, tol = 1e-8);
    }
}
