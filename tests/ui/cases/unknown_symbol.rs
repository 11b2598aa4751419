mpc_macros::mpc! {
    controller Di {
        states { p, v }
        inputs { a }
        dynamics continuous { p = vv, v = a }
        discretize euler(dt = 0.1);
        horizon { prediction = 10, control = 3 }
        cost { track [p] weight 1.0; input weight 0.1; }
        constraints { -1 <= a <= 1; }
        solver qp;
    }
}

fn main() {}
