//! Evaluating a graph, in any [`Scalar`]: `f64` for constant folding and tests, dual numbers
//! for an independent check of the symbolic derivatives.

use mpc_runtime::Scalar;

use super::{Binary, Graph, Id, Node, Unary};

/// `op(x)` in `f64`, as constant folding computes it (libm, like the runtime).
pub(super) fn unary(op: Unary, x: f64) -> f64 {
    apply_unary(op, x)
}

/// `a op b` in `f64`, as constant folding computes it.
pub(super) fn binary(op: Binary, a: f64, b: f64) -> f64 {
    apply_binary(op, a, b)
}

/// `x^n` in `f64`, as constant folding computes it.
pub(super) fn powi(x: f64, n: i32) -> f64 {
    Scalar::powi(x, n)
}

fn apply_unary<S: Scalar>(op: Unary, x: S) -> S {
    match op {
        Unary::Neg => -x,
        Unary::Sqrt => x.sqrt(),
        Unary::Exp => x.exp(),
        Unary::Ln => x.ln(),
        Unary::Sin => x.sin(),
        Unary::Cos => x.cos(),
        Unary::Tan => x.tan(),
        Unary::Tanh => x.tanh(),
        Unary::Abs => Scalar::abs(x),
    }
}

fn apply_binary<S: Scalar>(op: Binary, a: S, b: S) -> S {
    match op {
        Binary::Add => a + b,
        Binary::Sub => a - b,
        Binary::Mul => a * b,
        Binary::Div => a / b,
        Binary::Atan2 => a.atan2(b),
        Binary::Min => Scalar::min(a, b),
        Binary::Max => Scalar::max(a, b),
    }
}

impl Graph {
    /// The values of `outputs` for the given input values (one per graph input), in any
    /// [`Scalar`]. One pass in id order over the nodes the outputs need.
    pub fn eval<S: Scalar>(&self, inputs: &[S], outputs: &[Id]) -> Vec<S> {
        assert_eq!(
            inputs.len(),
            self.inputs as usize,
            "one value per graph input"
        );
        let last = outputs.iter().map(|id| id.index() + 1).max().unwrap_or(0);
        let mut v: Vec<S> = Vec::with_capacity(last);
        for node in &self.nodes[..last] {
            let x = match *node {
                Node::Const(bits) => S::constant(f64::from_bits(bits)),
                Node::Input(k) => inputs[k as usize],
                Node::Unary(op, a) => apply_unary(op, v[a.index()]),
                Node::Binary(op, a, b) => apply_binary(op, v[a.index()], v[b.index()]),
                Node::Powi(a, n) => v[a.index()].powi(n),
                Node::Select { a, b, then, other } => {
                    if v[a.index()].value() >= v[b.index()].value() {
                        v[then.index()]
                    } else {
                        v[other.index()]
                    }
                }
            };
            v.push(x);
        }
        outputs.iter().map(|id| v[id.index()]).collect()
    }
}
