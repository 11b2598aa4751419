mpc_macros::mpc! {
    controller Tank {
        states { level }
        inputs { inflow }
        dynamics discrete { level = 0.9 * level + 0.1 * inflow }
        horizon { prediction = 10, control = 3 }
        cost {
            track [level] weight 1.0;
            input weight 0.1;
            penalty 0.1 * inflow^4 between moves;
        }
        constraints { 0 <= inflow <= 2; }
        solver rti;
    }
}

fn main() {}
