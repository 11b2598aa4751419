mpc_macros::mpc! {
    controller Cart {
        states { p, v }
        inputs { f }
        runtime { gain per stage }
        dynamics continuous { p = v, v = gain * f }
        discretize euler(dt = 0.1);
        horizon { prediction = 20, control = 5 }
        cost { track [p] weight 1; input weight 0.1; }
        constraints { -2 <= f <= 2; }
        solver qp;
    }
}

fn main() {}
