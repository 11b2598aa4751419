mpc_macros::mpc! {
    controller Di {
        states { x, v }
        inputs { a }
        dynamics continuous { x = v, v = a - x }
        discretize euler(dt = 0.1);
        horizon { prediction = 10 }
        cost { track [x] weight 1.0; input weight 0.1; }
        constraints { -1 <= a <= 1; -1 <= v <= 1 soft(1000, l2 = 0, per_horizon); }
        solver qp;
    }
}

fn main() {}
