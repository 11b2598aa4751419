// A three-degree-of-freedom surface vessel (Fossen's model: diagonal mass and linear
// damping, Coriolis from the rigid body and added mass) in a constant current.
mpc_macros::mpc! {
    /// A model ship (about 1.2 m long, Cybership II-like) with surge force and yaw moment,
    /// no sway actuation, in a current `(cx, cy)` given at each solve.
    pub controller Vessel {
        states { x, y, psi, u, v, r }          // NED position, heading; velocities relative to the water
        inputs { tau_u, tau_r }                // surge force [N], yaw moment [N m]
        params { m11 = 25.8, m22 = 33.8, m33 = 2.76, d11 = 2.0, d22 = 7.0, d33 = 1.9 }
        runtime { cx, cy }                     // the current's velocity in NED [m/s]
        dynamics continuous {
            x = u * cos(psi) - v * sin(psi) + cx,
            y = u * sin(psi) + v * cos(psi) + cy,
            psi = r,
            u = (tau_u + m22 * v * r - d11 * u) / m11,
            v = (-m11 * u * r - d22 * v) / m22,
            r = (tau_r + (m11 - m22) * u * v - d33 * r) / m33,
        }
        discretize rk4(dt = 0.2, substeps = 2);
        horizon { prediction = 25, control = 3 }
        cost {
            track [x, y] weight 10;
            input weight diag(1e-3, 1e-2);
        }
        constraints {
            -2.0 <= tau_u <= 4.0;
            -0.5 <= tau_r <= 0.5;
            -0.3 <= r <= 0.3 soft(100);
        }
        solver rti;
    }
}
