//! A controller for a microcontroller: `mpc!` in a `#![no_std]` crate, in `f32`.
//!
//! CI builds this crate on its own (`cargo build -p mpc-no-std-check --target
//! thumbv7em-none-eabihf`), so no feature of another workspace crate can bring `std` in.
//! The crate depends on the runtime under another name and re-exports it, as a crate that
//! wraps the toolkit would: `#[mpc(crate = ...)]` gives the expansion that path.
#![no_std]

/// The runtime, re-exported.
pub use embedded_mpc as runtime;

mpc_macros::mpc! {
    /// A cart on a rail: position and speed under a bounded force.
    #[mpc(crate = crate::runtime)]
    pub controller Cart {
        states { p, v }
        inputs { f }
        params { m = 2.0 }
        runtime { f_max }
        dynamics continuous { p = v, v = f / m }
        discretize rk4(dt = 0.05, substeps = 1);
        horizon { prediction = 10, control = 2 }
        cost {
            track [p] weight 10;
            input weight 0.1;
        }
        constraints { -f_max <= f <= f_max; }
        solver qp;
    }
}

/// One step towards `target` from rest at `p`, in `f32`: the force to apply.
pub fn force(controller: &mut Cart<f32>, p: f32, target: f32, f_max: f32) -> Option<f32> {
    let state = CartState { p, v: 0.0 };
    let reference = CartReference::constant([target]);
    let params = CartParams::from_scalars([f_max]);
    controller
        .solve(&state, &reference, &params)
        .ok()
        .map(|step| step.input.f)
}
