mpc_macros::mpc! {
    controller Robot {
        states { x, y }
        inputs { vx, vy }
        runtime { obstacles[4] { ox, oy } }
        dynamics continuous { x = vx, y = vy }
        discretize euler(dt = 0.1);
        horizon { prediction = 10, control = 2 }
        cost {
            track [x, y] weight 1.0;
            input weight 0.1;
            penalty for o in obstacles: 1 / ((x - o.ox)^2 + 0.1) per stage;
        }
        constraints { -1 <= vx, vy <= 1; }
        solver sqp(max_iter = 20, tol = 1e-8);
    }
}

fn main() {}
