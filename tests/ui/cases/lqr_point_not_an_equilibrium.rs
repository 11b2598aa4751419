mpc_macros::mpc! {
    controller Cart {
        states { p, v, theta, omega }
        inputs { f }
        runtime { d }
        dynamics continuous { p = v, v = f, theta = omega, omega = 9.81 * sin(theta) - cos(theta) * f }
        discretize rk4(dt = 0.05);
        horizon { prediction = 10 }
        cost { track [p, theta] weight diag(1, 10); terminal lqr(theta = 0.1); input weight 0.1; }
        constraints { -1 <= f <= 1; }
        solver sqp(max_iter = 20, tol = 1e-8);
    }
}

fn main() {}
