// A planar quadrotor in the vertical plane: two rotors, thrust limits.
mpc_macros::mpc! {
    /// A 0.5 kg planar quadrotor, rotors 15 cm from the centre, each pushing 0 to 4 N.
    pub controller Quadrotor {
        states { py, pz, phi, vy, vz, omega }  // position [m], roll [rad], velocities
        inputs { t1, t2 }                      // rotor thrusts [N]
        params { m = 0.5, inertia = 0.004, arm = 0.15, g = 9.81, t_max = 4.0 }
        dynamics continuous {
            py = vy,
            pz = vz,
            phi = omega,
            vy = -(t1 + t2) * sin(phi) / m,
            vz = (t1 + t2) * cos(phi) / m - g,
            omega = arm * (t1 - t2) / inertia,
        }
        discretize rk4(dt = 0.05, substeps = 2);
        horizon { prediction = 20, control = 3 }
        cost {
            track [py, pz, phi] weight diag(20, 20, 1);
            terminal [vy, vz, omega] weight diag(5, 5, 1);
            input weight 0.05;                 // against the input reference: the hover thrust
        }
        constraints {
            0 <= t1, t2 <= t_max;
            -0.6 <= phi <= 0.6 soft(100);
        }
        solver rti;
    }
}
