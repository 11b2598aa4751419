// The ASR tracker (the paper's lower layer, as docs/paper.md reads it): the nonlinear five-state
// model with the thrust allocation, the four thrusts as inputs in [-3, 3] N (the saturation
// as box constraints), Np = 20, Nc = 2, RK4 with 5 sub-steps per T = 0.05 s, Q = diag(100,
// 100, 10) on (x, y, theta), R = 0.01 I, and the state limits as soft bounds.
mpc_macros::mpc! {
    /// The ASR's tracker: follows the local plan with the four thrusters.
    pub controller AsrTrackerRti {
        states { x, y, theta, u, r }
        inputs { f1, f2, f3, f4 }
        params { m_u = 0.4212, m_r = 0.0021, d11 = 4.818, d22 = 0.1225,
                 xu = 4.8276, nr = 3.2702e-4, b = 0.10 }
        runtime { u_max, r_max, cx, cy }
        let fu = f1 + f2 + f3 + f4;
        let fr = b * (f3 + f4 - f1 - f2);
        dynamics continuous {
            x = u * cos(theta) + cx,
            y = u * sin(theta) + cy,
            theta = r,
            u = (fu - (d11 + xu * abs(u)) * u) / m_u,
            r = (fr - (d22 + nr * abs(r)) * r) / m_r,
        }
        discretize rk4(dt = 0.05, substeps = 5);
        horizon { prediction = 20, control = 2 }
        cost {
            track [x, y, theta] weight diag(100, 100, 10);
            input weight diag(0.01, 0.01, 0.01, 0.01);
        }
        constraints {
            -3.0 <= f1, f2, f3, f4 <= 3.0;
            -u_max <= u <= u_max soft(1e3);
            -r_max <= r <= r_max soft(1e3);
        }
        solver rti;
    }
}
