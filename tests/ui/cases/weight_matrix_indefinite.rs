mpc_macros::mpc! {
    controller Cart {
        states { p, v, theta, omega }
        inputs { f }
        runtime { d }
        dynamics continuous { p = v, v = f, theta = omega, omega = 9.81 * theta - f }
        discretize zoh(dt = 0.05);
        horizon { prediction = 10 }
        cost { track [p, theta] weight [[1, 2], [2, 1]]; input weight 0.1; }
        constraints { -1 <= f <= 1; }
        solver qp;
    }
}

fn main() {}
