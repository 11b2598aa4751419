// One mistake in the spec (an unknown symbol in the dynamics) is one error: the controller's
// types are still emitted, so the code below that uses them adds none.
mpc_macros::mpc! {
    pub controller Cart {
        states { p, v }
        inputs { f }
        runtime { f_max, obstacles[2] { ox, radius } }
        dynamics continuous { p = v, v = f / mass }
        discretize euler(dt = 0.1);
        horizon { prediction = 10, control = 2 }
        cost { track [p] weight 1.0; input weight 0.1; }
        constraints { -f_max <= f <= f_max; }
        solver rti;
    }
}

static SHARED: std::sync::Mutex<Cart> = std::sync::Mutex::new(Cart::new());

fn main() {
    let mut controller = Cart::new();
    if let Ok(mut kept) = SHARED.lock() {
        kept.prepare();
    }
    let _blank: Cart<f32> = Cart::BLANK;
    let state = CartState { p: 0.0, v: 0.0 };
    let reference = CartReference::constant([1.0]);
    let mut params = CartParams::from_scalars([2.0]);
    let _ = params.obstacles.push(CartObstaclesEntry { ox: 0.5, radius: 0.1 });
    controller.set_moves(&[CartInput { f: 0.0 }; 2]);
    let step: Result<CartStep, _> = controller.solve(&state, &reference, &params);
    let force: f64 = step.map_or(0.0, |s| s.input.f + s.states[9].v);
    let next = Cart::step(&state.to_array(), &[force], &params.scalars());
    let _ = (next, Cart::HORIZON, controller.moves());
}
