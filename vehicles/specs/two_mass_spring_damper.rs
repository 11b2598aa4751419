// Two masses on springs with every move free (30) and a soft speed limit on each mass at
// every stage (60 soft rows): the dense QP's many-iteration case, where a set-point change
// brings many soft rows into the working set one at a time.
mpc_macros::mpc! {
    /// Two 1 kg masses: a spring (4 N/m) and damper (0.4 N s/m) from the wall to the first,
    /// another pair (2 N/m, 0.4 N s/m) between the two; at most 3 N on the first.
    pub controller TwoMassSpringDamper {
        states { p1, v1, p2, v2 }
        inputs { f }
        params { m1 = 1.0, m2 = 1.0, k1 = 4.0, k2 = 2.0, c1 = 0.4, c2 = 0.4 }
        dynamics continuous {
            p1 = v1,
            v1 = (f - k1 * p1 - c1 * v1 - k2 * (p1 - p2) - c2 * (v1 - v2)) / m1,
            p2 = v2,
            v2 = (k2 * (p1 - p2) + c2 * (v1 - v2)) / m2,
        }
        discretize rk4(dt = 0.05, substeps = 1);
        horizon { prediction = 30, control = 30 }
        cost {
            track [p2] weight 50;
            terminal [p1, v1, p2, v2] weight diag(10, 1, 100, 10);
            input weight 0.01;
            input_rate weight 0.05;
        }
        constraints {
            -3.0 <= f <= 3.0;
            -0.3 <= v1 <= 0.3 soft(200);
            -0.3 <= v2 <= 0.3 soft(200);
        }
        solver qp;
    }
}
