mpc_macros::mpc! {
    controller Fenced {
        states { x, y }
        inputs { vx, vy }
        outputs { r2 = x^2 + y^2 }
        dynamics continuous { x = vx, y = vy }
        discretize euler(dt = 0.1);
        horizon { prediction = 10, control = 2 }
        cost { track [x, y] weight 1.0; input weight 0.1; }
        constraints { -1 <= vx, vy <= 1; r2 <= 1 hard; }
        solver sqp(max_iter = 20, tol = 1e-8);
    }
}

fn main() {}
