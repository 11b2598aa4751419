// TinyMPC's cart-pole, linearised about the upright pole: a full stage weight coupling the
// cart and the pole, the LQR cost beyond the horizon, and the exact zero-order hold.
mpc_macros::mpc! {
    /// A pole balanced on a cart pushed by a force, about the upright position (`theta = 0`,
    /// unstable at about 4.6 1/s).
    pub controller CartpoleLqr {
        states { x, v, theta, omega }
        inputs { f }
        params { mc = 1.0, mp = 0.1, l = 0.5, g = 9.81 }
        let xdd = (f - mp * g * theta) / mc;
        dynamics continuous {
            x = v,
            v = xdd,
            theta = omega,
            omega = (g * theta - xdd) / l,
        }
        discretize zoh(dt = 0.05);
        horizon { prediction = 20 }
        cost {
            track [x, theta] weight [[1, 0.5], [0.5, 20]];
            terminal lqr;
            input weight 0.01;
        }
        constraints {
            -10 <= f <= 10;
        }
        solver qp;
    }
}
