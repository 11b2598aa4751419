mpc_macros::mpc! {
    controller Di {
        states { p, v }
        inputs { a }
        dynamics continuous { p = v, v = a }
        discretize euler(dt = 0.1);
        horizon { prediction = 10 }
        cost { track [p] weight 1.0; terminal [p, v] weight diag(10, 1); input weight 0.1; }
        constraints { -1 <= a <= 1; }
        solver qp;
    }
}

fn main() {
    // The window's columns are p (tracked), then v (terminal): two, not one.
    let _ = DiReference::constant([1.0]);
}
