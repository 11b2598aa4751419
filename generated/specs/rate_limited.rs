// Two coupled tanks whose inflows may change only so fast: increment bounds given at run
// time, between the moves and against the previous applied input.
mpc_macros::mpc! {
    /// Levels of two coupled tanks, driven by two inflows.
    pub controller RateLimited {
        states { h1, h2 }
        inputs { q1, q2 }
        runtime { dq_max }
        dynamics continuous {
            h1 = -0.5 * h1 + 0.2 * h2 + q1,
            h2 = 0.3 * h1 - 0.4 * h2 + q2,
        }
        discretize euler(dt = 0.1, substeps = 1);
        horizon { prediction = 12, control = 4 }
        cost {
            track [h1, h2] weight diag(5, 5);
            input weight 0.01;
            input_rate weight 0.1;
        }
        constraints {
            0 <= q1, q2 <= 2;
            -dq_max <= rate(q1, q2) <= dq_max;
        }
        solver qp;
    }
}
