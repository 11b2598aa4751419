// The ASR re-planner (the paper's upper layer, as docs/paper.md reads it): the kinematic model at
// the fixed surge u0 with the yaw rate as input in [-0.5, 0.5] rad/s, Euler T = 0.05 s,
// Np = 15, Nc = 2, Q = diag(10, 10, 0.5), input weight 0.1, and the obstacle term
// `S_obs * v / (clearance^2 + zeta)` for every obstacle, v = u0^2, with the smoothed
// clearance to each obstacle's circle (finite, pointing outward everywhere; the loop gives the
// circumscribed circle grown by the robot's radius); the estimated water current (cx, cy)
// carries the robot (0 in still water). The solve starts from the previous moves as they
// were: with two moves on fifteen stages the plan is not time-consistent, and the optimum
// moves little between periods in its own shape (see `mpc_runtime::mpc::WarmStart`).
mpc_macros::mpc! {
    /// The ASR's re-planner: bends the path around the obstacles.
    pub controller AsrReplanner {
        states { x, y, theta }
        inputs { r }
        params { zeta = 0.01, eps = 0.01 }
        runtime { u0, s_obs, cx, cy, obstacles[16] { ox, oy, radius } }
        dynamics continuous {
            x = u0 * cos(theta) + cx,
            y = u0 * sin(theta) + cy,
            theta = r,
        }
        discretize euler(dt = 0.05, substeps = 1);
        horizon { prediction = 15, control = 2 }
        cost {
            track [x, y, theta] weight diag(10, 10, 0.5);
            input weight 0.1;
            penalty for o in obstacles:
                s_obs * u0^2 / ((sqrt((x - o.ox)^2 + (y - o.oy)^2 + eps^2) - o.radius
                    + sqrt((sqrt((x - o.ox)^2 + (y - o.oy)^2 + eps^2) - o.radius)^2 + eps^2))^2 / 4
                    + zeta);
        }
        constraints {
            -0.5 <= r <= 0.5;
        }
        solver sqp(max_iter = 50, tol = 1e-8, hessian = exact, warm_start = previous);
    }
}
