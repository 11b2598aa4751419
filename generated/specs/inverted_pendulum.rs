// The inverted pendulum on a cart of the unstable-plants issue, exactly as a new user
// declared it (a diagonal terminal weight), with the declarations of its table as variants:
// the real-time iteration at 30 / 5, with the previous moves as its start, at 30 / 30, 50 / 5
// and 100 / 5; SQP at 30 / 5, 50 / 5 and 100 / 5.
mpc_macros::mpc! {
    /// A pole on a cart pushed by a force (`theta = 0` upright), 30 stages and 5 moves.
    pub controller InvertedPendulum {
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
            terminal [x, xdot, theta, thetadot] weight diag(10, 1, 100, 10);
            input weight 0.01;
        }
        constraints {
            -10 <= f <= 10;
        }
        solver rti;
    }
}
