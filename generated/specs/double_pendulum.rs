// do-mpc's double inverted pendulum on a cart (its `DIP` example's model: two rods on a cart,
// Euler-Lagrange equations solved for the accelerations by Cramer's rule), held upright: a
// second unstable plant, its fastest mode well above 0.1 per 0.04 s sample. With 5 moves over
// 50 stages, the real-time iteration; as a variant under a pre-stabilising feedback.
mpc_macros::mpc! {
    /// Two rods on a cart (`theta1 = theta2 = 0` upright), 50 stages (2 s) and 5 moves.
    pub controller DoublePendulum {
        states { x, theta1, theta2, dx, dtheta1, dtheta2 }
        inputs { f }
        params { m0 = 0.6, m1 = 0.2, m2 = 0.2, l1 = 0.25, l2 = 0.25, len1 = 0.5, g = 9.80665 }
        // The rods' inertia about their centres is m l^2 / 3 in do-mpc's example.
        let h1 = m0 + m1 + m2;
        let h2 = m1 * l1 + m2 * len1;
        let h3 = m2 * l2;
        let h4 = m1 * l1^2 + m2 * len1^2 + m1 * l1^2 / 3;
        let h5 = m2 * l2 * len1;
        let h6 = m2 * l2^2 + m2 * l2^2 / 3;
        let h7 = (m1 * l1 + m2 * len1) * g;
        let h8 = m2 * l2 * g;
        // M(q) qdd = b: M = [[h1, a12, a13], [a12, h4, a23], [a13, a23, h6]].
        let a12 = h2 * cos(theta1);
        let a13 = h3 * cos(theta2);
        let a23 = h5 * cos(theta1 - theta2);
        let b1 = h2 * dtheta1^2 * sin(theta1) + h3 * dtheta2^2 * sin(theta2) + f;
        let b2 = h7 * sin(theta1) - h5 * dtheta2^2 * sin(theta1 - theta2);
        let b3 = h5 * dtheta1^2 * sin(theta1 - theta2) + h8 * sin(theta2);
        let det = h1 * (h4 * h6 - a23^2) - a12 * (a12 * h6 - a23 * a13) + a13 * (a12 * a23 - h4 * a13);
        let ddx = (b1 * (h4 * h6 - a23^2) - a12 * (b2 * h6 - a23 * b3) + a13 * (b2 * a23 - h4 * b3)) / det;
        let ddtheta1 = (h1 * (b2 * h6 - a23 * b3) - b1 * (a12 * h6 - a23 * a13) + a13 * (a12 * b3 - b2 * a13)) / det;
        let ddtheta2 = (h1 * (h4 * b3 - b2 * a23) - a12 * (a12 * b3 - b2 * a13) + b1 * (a12 * a23 - h4 * a13)) / det;
        dynamics continuous {
            x = dx,
            theta1 = dtheta1,
            theta2 = dtheta2,
            dx = ddx,
            dtheta1 = ddtheta1,
            dtheta2 = ddtheta2,
        }
        discretize rk4(dt = 0.04, substeps = 1);
        horizon { prediction = 50, control = 5 }
        cost {
            track [x, theta1, theta2] weight diag(1, 20, 20);
            terminal [x, theta1, theta2, dx, dtheta1, dtheta2] weight diag(10, 100, 100, 1, 10, 10);
            input weight 0.01;
        }
        constraints {
            -6 <= f <= 6;
        }
        solver rti;
    }
}
