// A sketch of the ASR tracker, with a run-time limit on a soft bound, an output,
// an unused run-time array and increment bounds: the largest instance here (88 QP
// variables), so it is also the one the unrolled and looped forms are measured on.
mpc_macros::mpc! {
    /// Tracker of the amphibious spherical robot.
    pub controller AsrTracker {
        states { x, y, theta, u, r }
        inputs { f1, f2, f3, f4 }
        params { m_u = 0.4212, m_r = 0.0021, d11 = 4.818, d22 = 0.1225,
                 xu = 4.8276, nr = 3.2702e-4, b = 0.10 }
        runtime { u_max, obstacles[8] { x, y, radius } }
        outputs { heading = theta }
        let fu = f1 + f2 + f3 + f4;
        let fr = b * (f3 + f4 - f1 - f2);
        dynamics continuous {
            x = u * cos(theta),
            y = u * sin(theta),
            theta = r,
            u = (fu - (d11 + xu * abs(u)) * u) / m_u,
            r = (fr - (d22 + nr * abs(r)) * r) / m_r,
        }
        discretize rk4(dt = 0.05, substeps = 5);
        horizon { prediction = 20, control = 2 }
        cost {
            track [x, y, theta] weight diag(100, 100, 10);
            input weight diag(0.01, 0.01, 0.01, 0.01);
            input_rate weight 0.1;
        }
        constraints {
            -3.0 <= f1, f2, f3, f4 <= 3.0;
            -u_max <= u <= u_max soft(1e3);
            -2 <= r <= 2 soft(1e3);
            -0.5 <= rate(f1, f2) <= 0.5;
        }
        solver rti;
        unroll never;
    }
}
