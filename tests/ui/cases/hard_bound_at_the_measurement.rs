mpc_macros::mpc! {
    controller Di {
        states { x, v }
        inputs { a }
        dynamics continuous { x = v, v = a - x }
        discretize euler(dt = 0.1);
        horizon { prediction = 10 }
        cost { track [x] weight 1.0; input weight 0.1; }
        constraints { -1 <= a <= 1; -1 <= v <= 1 stages 0..5 hard; }
        solver qp;
    }
}

fn main() {}
