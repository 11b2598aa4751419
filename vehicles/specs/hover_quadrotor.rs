// A quadrotor linearised at hover: twelve states (position, roll-pitch-yaw, their rates),
// the four rotor thrusts as inputs, the exact zero-order hold; the long-horizon issue's
// large model (mode `qp`, its prediction matrices and factor constants of the code).
mpc_macros::mpc! {
    /// A 1 kg quadrotor in the plus configuration, linearised at hover: rotors 1 to 4 at
    /// +x, +y, -x and -y, 0.2 m from the centre, each pushing 0 to 6 N; small angles.
    pub controller HoverQuadrotor {
        states { x, y, z, phi, theta, psi, vx, vy, vz, p, q, r }
        inputs { f1, f2, f3, f4 }
        params { m = 1.0, g = 9.81, arm = 0.2, ixx = 0.01, iyy = 0.01, izz = 0.02,
                 kappa = 0.016, f_max = 6.0 }
        dynamics continuous {
            x = vx, y = vy, z = vz,
            phi = p, theta = q, psi = r,
            vx = g * theta,
            vy = -g * phi,
            vz = (f1 + f2 + f3 + f4) / m - g,
            p = arm * (f2 - f4) / ixx,
            q = arm * (f3 - f1) / iyy,
            r = kappa * (f1 - f2 + f3 - f4) / izz,
        }
        discretize zoh(dt = 0.05);
        horizon { prediction = 20, control = 5 }
        cost {
            track [x, y, z, psi] weight diag(10, 10, 20, 2);
            terminal [x, y, z, phi, theta, psi, vx, vy, vz, p, q, r]
                weight diag(50, 50, 50, 5, 5, 5, 10, 10, 10, 1, 1, 1);
            input weight 0.1;                 // against the input reference: the hover thrust
            input_rate weight 0.1;
        }
        constraints {
            0 <= f1, f2, f3, f4 <= f_max;
        }
        solver qp;
    }
}
