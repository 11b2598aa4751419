//! The witness's own reading of a controller's model where the macro computes something
//! from it: the discrete step of a model held by zero-order hold (its own matrix
//! exponential of the continuous dynamics), and the LQR terminal weight (its own Riccati
//! recursion). Neither reads what the macro computed.

use std::vec;
use std::vec::Vec;

use nalgebra::DMatrix;

use crate::mpc::{Model, OperatingPoint, Quantity, Weighted};
use crate::{Dual, Scalar};

/// `F(x, u, p)`: the controller's step, or for a model held by zero-order hold,
/// `exp([[A, B, c], [0, 0, 0]] dt)` applied to `(x, u, 1)`.
pub(super) fn step<M: Model, S: Scalar>(x: &[S], u: &[S], p: &[S], next: &mut [S]) {
    let Some(dt) = M::DESCRIPTION.zero_order_hold else {
        M::step_into(x, u, p, next);
        return;
    };
    let p: Vec<f64> = p.iter().map(|v| v.value()).collect();
    let held = hold::<M>(dt, &p);
    let (ns, nu) = (x.len(), u.len());
    for (i, out) in next.iter_mut().enumerate() {
        let mut v = S::constant(held[(i, ns + nu)]);
        for j in 0..ns {
            v = v + S::constant(held[(i, j)]) * x[j];
        }
        for j in 0..nu {
            v = v + S::constant(held[(i, ns + j)]) * u[j];
        }
        *out = v;
    }
}

/// The top `ns` rows of `exp(M dt)`, `M = [[A, B, c], [0, 0, 0]]` with `A`, `B` and `c`
/// of the continuous dynamics, read by dual numbers at the origin (exact for an affine
/// model).
fn hold<M: Model>(dt: f64, p: &[f64]) -> DMatrix<f64> {
    let d = M::DESCRIPTION;
    let (ns, nu) = (d.states.len(), d.inputs.len());
    let n = ns + nu + 1;
    let pd: Vec<Dual<f64>> = p.iter().map(|v| Dual::constant(*v)).collect();
    let mut m = DMatrix::<f64>::zeros(n, n);
    for seed in 0..=ns + nu {
        let var = |j: usize| {
            if j == seed {
                Dual::variable(0.0)
            } else {
                Dual::constant(0.0)
            }
        };
        let x: Vec<Dual<f64>> = (0..ns).map(var).collect();
        let u: Vec<Dual<f64>> = (ns..ns + nu).map(var).collect();
        let mut dx = vec![Dual::constant(0.0); ns];
        M::derivative_into(&x, &u, &pd, &mut dx);
        for i in 0..ns {
            // The last seed seeds nothing: its values are `c`.
            m[(i, seed)] = if seed < ns + nu { dx[i].eps } else { dx[i].re };
        }
    }
    (m * dt).exp().rows(0, ns).into_owned()
}

/// The witness's terminal terms: the declared ones, or for `terminal lqr` its own `P - C'QC`
/// over every state (see [`crate::mpc::Description::terminal_lqr`]).
pub fn terminal_weights<M: Model>(p: &[f64]) -> Vec<Weighted> {
    let d = M::DESCRIPTION;
    let Some(point) = d.terminal_lqr else {
        return d.terminal.to_vec();
    };
    let ns = d.states.len();
    let (a, b) = jacobians::<M>(&point, p);
    let q = state_weight::<M>(&point, p);
    let r = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(d.input_weight));
    let w = riccati(&a, &b, &q, &r) - &q;
    (0..ns)
        .flat_map(|i| (0..ns).map(move |j| (i, j)))
        .map(|(i, j)| (Quantity::State(i), Quantity::State(j), w[(i, j)]))
        .collect()
}

/// The witness's own gain of `feedback lqr`, `K = -(R + B'PB)^-1 B'PA` (`inputs x states`)
/// from the same Riccati equation as [`terminal_weights`]' (see
/// [`crate::mpc::Description::feedback`]); none without a feedback.
pub fn feedback_gain<M: Model>(p: &[f64]) -> Option<DMatrix<f64>> {
    let d = M::DESCRIPTION;
    let point = d.feedback?;
    let (a, b) = jacobians::<M>(&point, p);
    let q = state_weight::<M>(&point, p);
    let r = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(d.input_weight));
    let p = riccati(&a, &b, &q, &r);
    Some(-gain(&a, &b, &r, &p))
}

/// `A = dF/dx`, `B = dF/du` of the discrete model at the operating point.
fn jacobians<M: Model>(point: &OperatingPoint, p: &[f64]) -> (DMatrix<f64>, DMatrix<f64>) {
    let (ns, nu) = (point.state.len(), point.input.len());
    let (_, a, b) = super::mpc::linearize::<M>(point.state, point.input, p);
    (
        DMatrix::from_fn(ns, ns, |i, j| a[i][j]),
        DMatrix::from_fn(ns, nu, |i, j| b[i][j]),
    )
}

/// `C'QC = sum w c_left c_right'` over the `track` weights' entries, `c` a tracked
/// quantity's gradient in the states at the operating point.
fn state_weight<M: Model>(point: &OperatingPoint, p: &[f64]) -> DMatrix<f64> {
    let ns = point.state.len();
    let gradient = |q: Quantity| -> DMatrix<f64> {
        let (_, c, _) = super::mpc::quantity::<M>(q, point.state, point.input, p);
        DMatrix::from_column_slice(ns, 1, &c)
    };
    let mut q = DMatrix::<f64>::zeros(ns, ns);
    for (left, right, w) in M::DESCRIPTION.track {
        q += gradient(*left) * gradient(*right).transpose() * *w;
    }
    (&q + q.transpose()) * 0.5
}

/// `K = (R + B'PB)^-1 B'PA` (`u = -K x`; the macro's checks guarantee `R + B'PB` is
/// invertible).
fn gain(a: &DMatrix<f64>, b: &DMatrix<f64>, r: &DMatrix<f64>, p: &DMatrix<f64>) -> DMatrix<f64> {
    (r + b.transpose() * p * b)
        .lu()
        .solve(&(b.transpose() * p * a))
        .expect("R + B'PB is invertible")
}

/// The fixed point of `P = Q + A'PA - A'PB (R + B'PB)^-1 B'PA` from `P = Q`: the Riccati
/// recursion run until it stops moving (the macro's checks guarantee it converges).
fn riccati(a: &DMatrix<f64>, b: &DMatrix<f64>, q: &DMatrix<f64>, r: &DMatrix<f64>) -> DMatrix<f64> {
    let mut p = q.clone();
    for _ in 0..1_000_000 {
        let next = q + a.transpose() * &p * a - a.transpose() * &p * b * gain(a, b, r, &p);
        let next = (&next + next.transpose()) * 0.5;
        let change = (&next - &p).amax();
        p = next;
        if change <= 1e-14 * p.amax() {
            break;
        }
    }
    p
}
