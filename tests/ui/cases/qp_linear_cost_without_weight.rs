mpc_macros::mpc! {
    controller Tank {
        states { level, stock }
        inputs { inflow, pump }
        runtime { price }
        dynamics discrete { level = 0.9 * level + 0.1 * inflow, stock = stock + 0.1 * pump }
        horizon { prediction = 10, control = 3 }
        cost {
            track [level] weight 1.0;
            input weight diag(0.1, 0);
            penalty price * pump per stage;
        }
        constraints { 0 <= inflow <= 2; }
        solver qp;
    }
}

fn main() {}
