// A cart that must dock (linear, mode `qp`): bounds that hold at some predicted states only,
// a hard terminal box (a terminal set around the dock), a soft speed limit on the first
// stages (written from x_0, whose term is a constant and dropped), a hard wall from x_5 on.
mpc_macros::mpc! {
    /// A cart that ends its horizon at rest at the dock, the origin.
    pub controller DockingCart {
        states { p, v }
        inputs { f }
        dynamics continuous { p = v, v = f }
        discretize zoh(dt = 0.1);
        horizon { prediction = 20, control = [1, 1, 2, 4, 4, 4, 4] }
        cost {
            track [p] weight 10;
            input weight 0.05;
        }
        constraints {
            -2 <= f <= 2;
            -0.05 <= p, v <= 0.05 terminal hard;
            -0.6 <= v <= 0.6 stages 0..=10 soft(50);
            p <= 0.8 stages 5.. hard;
        }
        solver qp;
    }
}
