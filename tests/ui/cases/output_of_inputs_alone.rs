mpc_macros::mpc! {
    controller Thrusters {
        states { x, y }
        inputs { fx, fy }
        outputs { thrust = fx^2 + fy^2 }
        dynamics continuous { x = fx, y = fy }
        discretize euler(dt = 0.1);
        horizon { prediction = 10 }
        cost { track [x, y] weight 1; input weight 0.1; }
        constraints { thrust <= 1 hard; }
        solver sqp;
    }
}

fn main() {}
