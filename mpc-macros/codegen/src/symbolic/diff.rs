//! Symbolic differentiation: forward mode, one pass over the graph per variable.
//!
//! Each node's derivative is built from its children's, in id order, so shared
//! subexpressions are differentiated once and the derivative nodes are themselves shared
//! (hash-consing). `abs`, `min` and `max` take the one-sided derivatives their evaluation
//! implies: `d|x| = dx` at `x = 0`, and `min`/`max` follow the first argument on a tie.

use super::{Binary, Graph, Id, Node, Unary};

impl Graph {
    /// `d f / d input` for each `f` in `outputs`. `input` may be any node: the derivative
    /// is then through it alone (the nodes below it count as constants), which is the
    /// derivative in it where it dominates the outputs (see [`Graph::dominator`]).
    pub fn derivative(&mut self, outputs: &[Id], input: Id) -> Vec<Id> {
        let last = outputs.iter().map(|id| id.index() + 1).max().unwrap_or(0);
        let zero = self.constant(0.0);
        let one = self.constant(1.0);
        let mut d: Vec<Id> = Vec::with_capacity(last);
        for i in 0..last {
            let id = Id(i as u32);
            if id == input {
                d.push(one);
                continue;
            }
            let di = match self.node(id) {
                Node::Const(_) => zero,
                Node::Input(_) => {
                    if id == input {
                        one
                    } else {
                        zero
                    }
                }
                Node::Unary(op, a) => {
                    let da = d[a.index()];
                    if da == zero {
                        zero
                    } else {
                        self.unary_derivative(op, id, a, da)
                    }
                }
                Node::Binary(op, a, b) => {
                    let (da, db) = (d[a.index()], d[b.index()]);
                    if da == zero && db == zero {
                        zero
                    } else {
                        self.binary_derivative(op, a, b, da, db)
                    }
                }
                Node::Powi(a, n) => {
                    let da = d[a.index()];
                    if da == zero {
                        zero
                    } else {
                        let p = self.powi(a, n - 1);
                        let np = self.scale(f64::from(n), p);
                        self.mul(np, da)
                    }
                }
                Node::Select { a, b, then, other } => {
                    let (dt, de) = (d[then.index()], d[other.index()]);
                    self.select(a, b, dt, de)
                }
            };
            d.push(di);
        }
        outputs.iter().map(|id| d[id.index()]).collect()
    }

    /// The lowest node other than `inputs` and `output` through which `output` depends on
    /// all of `inputs` (every path from an input to the output passes through it), if any.
    /// Where one exists, `output = f(u)` with `u` a scalar function of the inputs, and its
    /// derivatives are the chain rule's `f'(u) grad u` and `f''(u) grad u grad u' + f'(u)
    /// Hess u`: the univariate outer part is differentiated once, not once per input (an
    /// obstacle's clearance penalty is a function of the squared distance).
    pub fn dominator(&self, output: Id, inputs: &[Id]) -> Option<Id> {
        let last = output.index() + 1;
        // The nodes the output depends on, and which of them depend on the inputs.
        let mut cone = vec![false; last];
        cone[output.index()] = true;
        for i in (0..last).rev() {
            if cone[i] {
                for c in super::children(self.node(Id(i as u32))) {
                    cone[c.index()] = true;
                }
            }
        }
        let depends = |cut: Option<usize>| {
            let mut dep = vec![false; last];
            for i in 0..last {
                if !cone[i] || Some(i) == cut {
                    continue;
                }
                let id = Id(i as u32);
                dep[i] = inputs.contains(&id)
                    || super::children(self.node(id))
                        .iter()
                        .any(|c| dep[c.index()]);
            }
            dep
        };
        let dep = depends(None);
        (0..output.index())
            .filter(|i| dep[*i] && !inputs.contains(&Id(*i as u32)))
            .find(|i| !depends(Some(*i))[output.index()])
            .map(|i| Id(i as u32))
    }

    /// The Jacobian `d outputs / d inputs`, row `i` for output `i`.
    pub fn jacobian(&mut self, outputs: &[Id], inputs: &[Id]) -> Vec<Vec<Id>> {
        let columns: Vec<Vec<Id>> = inputs
            .iter()
            .map(|x| self.derivative(outputs, *x))
            .collect();
        (0..outputs.len())
            .map(|i| columns.iter().map(|c| c[i]).collect())
            .collect()
    }

    /// `d op(a)` given `y = op(a)` and `da`.
    fn unary_derivative(&mut self, op: Unary, y: Id, a: Id, da: Id) -> Id {
        let slope = match op {
            Unary::Neg => return self.neg(da),
            // d sqrt(a) = da / (2 sqrt(a))
            Unary::Sqrt => {
                let two_y = self.scale(2.0, y);
                return self.div(da, two_y);
            }
            Unary::Exp => y,
            Unary::Ln => return self.div(da, a),
            Unary::Sin => self.unary(Unary::Cos, a),
            Unary::Cos => {
                let s = self.unary(Unary::Sin, a);
                self.neg(s)
            }
            // d tan(a) = (1 + tan^2 a) da
            Unary::Tan => {
                let one = self.constant(1.0);
                let t2 = self.powi(y, 2);
                self.add(one, t2)
            }
            // d tanh(a) = (1 - tanh^2 a) da
            Unary::Tanh => {
                let one = self.constant(1.0);
                let t2 = self.powi(y, 2);
                self.sub(one, t2)
            }
            // d |a| = sign(a) da, with sign(0) = +1
            Unary::Abs => {
                let zero = self.constant(0.0);
                let neg = self.neg(da);
                return self.select(a, zero, da, neg);
            }
        };
        self.mul(slope, da)
    }

    /// `d (a op b)` given `da`, `db`.
    fn binary_derivative(&mut self, op: Binary, a: Id, b: Id, da: Id, db: Id) -> Id {
        match op {
            Binary::Add => self.add(da, db),
            Binary::Sub => self.sub(da, db),
            Binary::Mul => {
                let x = self.mul(da, b);
                let y = self.mul(a, db);
                self.add(x, y)
            }
            // d (a / b) = (da - (a / b) db) / b
            Binary::Div => {
                let q = self.div(a, b);
                let qdb = self.mul(q, db);
                let num = self.sub(da, qdb);
                self.div(num, b)
            }
            // d atan2(a, b) = (b da - a db) / (a^2 + b^2)
            Binary::Atan2 => {
                let x = self.mul(b, da);
                let y = self.mul(a, db);
                let num = self.sub(x, y);
                let a2 = self.powi(a, 2);
                let b2 = self.powi(b, 2);
                let den = self.add(a2, b2);
                self.div(num, den)
            }
            // min(a, b) is a when b >= a; max(a, b) is a when a >= b.
            Binary::Min => self.select(b, a, da, db),
            Binary::Max => self.select(a, b, da, db),
        }
    }
}
