mpc_macros::mpc! {
    controller Di {
        states { x, v }
        inputs { a }
        dynamics continuous { x = v, v = a - x ** 2 }
        discretize euler(dt = 0.1);
        horizon { prediction = 10 }
        cost { track [x] weight 1.0; input weight 0.1; }
        constraints { -1 <= a <= 1; }
        solver ltv;
    }
}

fn main() {}
