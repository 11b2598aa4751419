// A nonlinear tracker in mode `rti`: one linearisation along the shifted previous moves
// per call, a full step.
mpc_macros::mpc! {
    /// A kinematic bicycle: position, heading and speed under acceleration and steering.
    pub controller Bicycle {
        states { x, y, psi, v }
        inputs { a, delta }
        params { wheelbase = 0.5 }
        dynamics continuous {
            x = v * cos(psi),
            y = v * sin(psi),
            psi = v * tan(delta) / wheelbase,
            v = a,
        }
        discretize rk4(dt = 0.1, substeps = 2);
        horizon { prediction = 15, control = 3 }
        cost {
            track [x, y, psi, v] weight diag(5, 5, 1, 1);
            input weight diag(0.1, 0.5);
            input_rate weight 0.1;
        }
        constraints {
            -2 <= a <= 2;
            -0.5 <= delta <= 0.5;
            -0.3 <= rate(delta) <= 0.3;
        }
        solver rti;
    }
}
