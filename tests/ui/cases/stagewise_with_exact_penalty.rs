mpc_macros::mpc! {
    controller Pendulum {
        states { angle, rate }
        inputs { torque }
        dynamics continuous { angle = rate, rate = 9.81 * sin(angle) + torque }
        discretize rk4(dt = 0.05, substeps = 1);
        horizon { prediction = 40, control = 40 }
        cost {
            track [angle] weight 1.0;
            input weight 0.1;
        }
        constraints { -2 <= torque <= 2; -3 <= rate <= 3 soft(10, l2 = 0); }
        solver rti;
        condensing stagewise;
    }
}

fn main() {}
