// A point that must keep out of a disc, as a soft nonlinear constraint on a declared output
// (mode `sqp`): the disc's centre and radius are given at run time.
mpc_macros::mpc! {
    /// A point moved by its velocity, kept out of a disc.
    pub controller SoftCircle {
        states { x, y }
        inputs { vx, vy }
        runtime { cx, cy, r2 }
        outputs { d2 = (x - cx)^2 + (y - cy)^2 }
        dynamics continuous {
            x = vx,
            y = vy,
        }
        discretize euler(dt = 0.1, substeps = 1);
        horizon { prediction = 12, control = 3 }
        cost {
            track [x, y] weight diag(5, 5);
            input weight diag(0.1, 0.1);
        }
        constraints {
            -1 <= vx, vy <= 1;
            r2 <= d2 soft(20);
        }
        solver sqp(max_iter = 60, tol = 1e-10);
    }
}
