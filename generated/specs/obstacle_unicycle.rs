// A unicycle steered around obstacles by a penalty (mode `sqp`): the smoothed
// clearance to each obstacle's circle, `pos(|p - c|_eps - radius)` with `|v|_eps =
// sqrt(|v|^2 + eps^2)` and `pos(t) = (t + |t|_eps) / 2`, finite with a gradient pointing
// outward everywhere, even at an obstacle's centre.
mpc_macros::mpc! {
    /// A unicycle that tracks a path and keeps clear of up to four obstacles.
    pub controller ObstacleUnicycle {
        states { x, y, theta }
        inputs { v, w }
        params { s_obs = 0.5, zeta = 0.01, eps = 0.01 }
        runtime { obstacles[4] { ox, oy, radius } }
        dynamics continuous {
            x = v * cos(theta),
            y = v * sin(theta),
            theta = w,
        }
        discretize rk4(dt = 0.1, substeps = 2);
        horizon { prediction = 15, control = 3 }
        cost {
            track [x, y] weight diag(5, 5);
            input weight diag(0.1, 0.1);
            input_rate weight 0.05;
            penalty for o in obstacles:
                s_obs / ((sqrt((x - o.ox)^2 + (y - o.oy)^2 + eps^2) - o.radius
                    + sqrt((sqrt((x - o.ox)^2 + (y - o.oy)^2 + eps^2) - o.radius)^2 + eps^2))^2 / 4
                    + zeta);
        }
        constraints {
            0 <= v <= 1;
            -1.5 <= w <= 1.5;
        }
        solver sqp(max_iter = 200, tol = 1e-9);
    }
}
