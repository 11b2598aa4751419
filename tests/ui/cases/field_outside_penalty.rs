mpc_macros::mpc! {
    controller Robot {
        states { x, y }
        inputs { vx, vy }
        runtime { gain }
        dynamics continuous { x = vx, y = vy }
        discretize euler(dt = 0.1);
        horizon { prediction = 10, control = 2 }
        cost {
            track [x, y] weight 1.0;
            input weight 0.1;
            penalty: (x - q.ox)^2 + gain;
        }
        constraints { -1 <= vx, vy <= 1; }
        solver rti;
    }
}

fn main() {}
