// A differential-drive ground robot: unicycle kinematics driven by its two wheel speeds.
mpc_macros::mpc! {
    /// A differential-drive robot: wheel radius 5 cm, wheels 30 cm apart, each wheel at
    /// most 10 rad/s (0.5 m/s at the rim).
    pub controller DiffDrive {
        states { x, y, theta }
        inputs { wl, wr }                       // wheel speeds [rad/s]
        params { radius = 0.05, track = 0.30, w_max = 10.0 }
        let v = radius * (wl + wr) / 2;
        let w = radius * (wr - wl) / track;
        dynamics continuous {
            x = v * cos(theta),
            y = v * sin(theta),
            theta = w,
        }
        discretize rk4(dt = 0.1, substeps = 2);
        horizon { prediction = 20, control = 3 }
        cost {
            track [x, y] weight 10;
            terminal [x, y, theta] weight diag(50, 50, 2);
            input weight 1e-3;
            input_rate weight 1e-2;
        }
        constraints {
            -w_max <= wl, wr <= w_max;
            -4.0 <= rate(wl, wr) <= 4.0;          // wheel acceleration per step
        }
        solver rti;
    }
}
