mpc_macros::mpc! {
    controller Cart {
        states { p, v }
        inputs { f }
        outputs { power = f * v }
        dynamics continuous { p = v, v = f }
        discretize rk4(dt = 0.1);
        horizon { prediction = 10 }
        cost { track [p, power] weight diag(1, 0.1); input weight 0.1; }
        constraints { -1 <= f <= 1; }
        solver sqp;
    }
}

fn main() {}
