//! The expression graph: hash-consed, simplified as it is built, differentiated in place.
//!
//! Every node is stored once ([`Graph::intern`]): building the same subexpression twice
//! yields the same [`Id`], so common subexpressions are shared by construction and the
//! derivatives of an RK4 step with sub-steps grow linearly with the graph, not exponentially
//! as tree differentiation would. Children always have smaller ids than their parents, so
//! ascending id order is a topological order: evaluation and differentiation are single
//! passes without recursion, and emitted code follows the same deterministic order.

mod diff;
mod discretize;
mod eval;
mod schedule;

pub use discretize::{RightHandSide, euler, rk4};
pub use schedule::Schedule;

use std::collections::HashMap;

/// A node of a [`Graph`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Id(u32);

impl Id {
    /// The node's position in the graph.
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// One-argument functions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Unary {
    /// `-x`
    Neg,
    /// `sqrt(x)`
    Sqrt,
    /// `exp(x)`
    Exp,
    /// `ln(x)`
    Ln,
    /// `sin(x)`
    Sin,
    /// `cos(x)`
    Cos,
    /// `tan(x)`
    Tan,
    /// `tanh(x)`
    Tanh,
    /// `abs(x)`, derivative +1 at 0.
    Abs,
}

/// Two-argument functions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Binary {
    /// `a + b`
    Add,
    /// `a - b`
    Sub,
    /// `a * b`
    Mul,
    /// `a / b`
    Div,
    /// `atan2(a, b)`: the angle of the point `(b, a)`.
    Atan2,
    /// `min(a, b)`, the first on a tie.
    Min,
    /// `max(a, b)`, the first on a tie.
    Max,
}

/// What a node computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Node {
    /// A constant, by its bits (`-0.0` is stored as `0.0`).
    Const(u64),
    /// Input `k` of the graph (a state, an input, a run-time parameter).
    Input(u32),
    /// A function of one node.
    Unary(Unary, Id),
    /// A function of two nodes.
    Binary(Binary, Id, Id),
    /// An integer power.
    Powi(Id, i32),
    /// `if a >= b { then } else { other }`: the branches of `abs`, `min`, `max` and their
    /// one-sided derivatives.
    Select {
        /// Compared ...
        a: Id,
        /// ... against this.
        b: Id,
        /// Value when `a >= b`.
        then: Id,
        /// Value otherwise.
        other: Id,
    },
}

/// A hash-consed expression graph.
#[derive(Clone, Debug, Default)]
pub struct Graph {
    nodes: Vec<Node>,
    index: HashMap<Node, Id>,
    inputs: u32,
}

impl Graph {
    /// An empty graph.
    pub fn new() -> Self {
        Self::default()
    }

    /// The number of nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether the graph has no node.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// The number of inputs created so far.
    pub fn inputs(&self) -> u32 {
        self.inputs
    }

    /// The node at position `index` (ids are positions, in topological order).
    pub fn id(&self, index: usize) -> Id {
        assert!(
            index < self.nodes.len(),
            "node {index} of {}",
            self.nodes.len()
        );
        Id(index as u32)
    }

    /// What node `id` computes.
    pub fn node(&self, id: Id) -> Node {
        self.nodes[id.index()]
    }

    /// The node for `node`, created if it is new.
    pub fn intern(&mut self, node: Node) -> Id {
        if let Some(id) = self.index.get(&node) {
            return *id;
        }
        let id = Id(u32::try_from(self.nodes.len()).expect("fewer than 2^32 nodes"));
        self.nodes.push(node);
        self.index.insert(node, id);
        id
    }

    /// A new input.
    pub fn input(&mut self) -> Id {
        let k = self.inputs;
        self.inputs += 1;
        self.intern(Node::Input(k))
    }

    /// A constant.
    pub fn constant(&mut self, x: f64) -> Id {
        let x = if x == 0.0 { 0.0 } else { x };
        self.intern(Node::Const(x.to_bits()))
    }

    /// The value of a constant node.
    pub fn as_constant(&self, id: Id) -> Option<f64> {
        match self.node(id) {
            Node::Const(bits) => Some(f64::from_bits(bits)),
            _ => None,
        }
    }

    fn is(&self, id: Id, x: f64) -> bool {
        self.as_constant(id) == Some(x)
    }

    /// `f(a)`, folded when `a` is constant.
    pub fn unary(&mut self, op: Unary, a: Id) -> Id {
        if let Some(x) = self.as_constant(a) {
            return self.constant(eval::unary(op, x));
        }
        match (op, self.node(a)) {
            (Unary::Neg, Node::Unary(Unary::Neg, inner)) => inner,
            (Unary::Neg, Node::Binary(Binary::Sub, x, y)) => self.binary(Binary::Sub, y, x),
            (Unary::Abs, Node::Unary(Unary::Abs | Unary::Sqrt | Unary::Exp, _)) => a,
            _ => self.intern(Node::Unary(op, a)),
        }
    }

    /// `a op b`, folded and simplified: constants computed, `0` and `1` dropped where they
    /// are neutral, commutative operands put in id order so `a + b` and `b + a` share a node.
    pub fn binary(&mut self, op: Binary, a: Id, b: Id) -> Id {
        if let (Some(x), Some(y)) = (self.as_constant(a), self.as_constant(b)) {
            return self.constant(eval::binary(op, x, y));
        }
        match op {
            Binary::Add => {
                if self.is(a, 0.0) {
                    return b;
                }
                if self.is(b, 0.0) {
                    return a;
                }
                if let Node::Unary(Unary::Neg, nb) = self.node(b) {
                    return self.binary(Binary::Sub, a, nb);
                }
                if let Node::Unary(Unary::Neg, na) = self.node(a) {
                    return self.binary(Binary::Sub, b, na);
                }
            }
            Binary::Sub => {
                if self.is(b, 0.0) {
                    return a;
                }
                if self.is(a, 0.0) {
                    return self.unary(Unary::Neg, b);
                }
                if a == b {
                    return self.constant(0.0);
                }
                if let Node::Unary(Unary::Neg, nb) = self.node(b) {
                    return self.binary(Binary::Add, a, nb);
                }
            }
            Binary::Mul => {
                if self.is(a, 0.0) || self.is(b, 0.0) {
                    return self.constant(0.0);
                }
                if self.is(a, 1.0) {
                    return b;
                }
                if self.is(b, 1.0) {
                    return a;
                }
                if self.is(a, -1.0) {
                    return self.unary(Unary::Neg, b);
                }
                if self.is(b, -1.0) {
                    return self.unary(Unary::Neg, a);
                }
                if a == b {
                    return self.powi(a, 2);
                }
                // c1 (c2 x) = (c1 c2) x: a chain of constant factors (time steps, weights
                // through the condensing) is one product.
                for (c, other) in [(a, b), (b, a)] {
                    if let (Some(c1), Node::Binary(Binary::Mul, p, q)) =
                        (self.as_constant(c), self.node(other))
                    {
                        for (k, x) in [(p, q), (q, p)] {
                            if let Some(c2) = self.as_constant(k)
                                && (c1 * c2).is_normal()
                            {
                                let k = self.constant(c1 * c2);
                                return self.binary(Binary::Mul, k, x);
                            }
                        }
                    }
                }
            }
            Binary::Div => {
                if self.is(a, 0.0) {
                    return self.constant(0.0);
                }
                if self.is(b, 1.0) {
                    return a;
                }
                if a == b {
                    return self.constant(1.0);
                }
                // By a power of two: the product with its reciprocal is the same number.
                if let Some(c) = self.as_constant(b)
                    && c.is_normal()
                    && c.abs().to_bits() & ((1u64 << 52) - 1) == 0
                    && (1.0 / c).is_normal()
                {
                    return self.scale(1.0 / c, a);
                }
            }
            Binary::Min | Binary::Max if a == b => return a,
            _ => {}
        }
        let commutative = matches!(op, Binary::Add | Binary::Mul);
        let (a, b) = if commutative && b < a { (b, a) } else { (a, b) };
        self.intern(Node::Binary(op, a, b))
    }

    /// `a^n`.
    pub fn powi(&mut self, a: Id, n: i32) -> Id {
        match n {
            0 => self.constant(1.0),
            1 => a,
            _ => {
                if let Some(x) = self.as_constant(a) {
                    return self.constant(eval::powi(x, n));
                }
                if let Node::Powi(inner, m) = self.node(a)
                    && let Some(nm) = n.checked_mul(m)
                {
                    return self.powi(inner, nm);
                }
                self.intern(Node::Powi(a, n))
            }
        }
    }

    /// `if a >= b { then } else { other }`.
    pub fn select(&mut self, a: Id, b: Id, then: Id, other: Id) -> Id {
        if then == other {
            return then;
        }
        if let (Some(x), Some(y)) = (self.as_constant(a), self.as_constant(b)) {
            return if x >= y { then } else { other };
        }
        self.intern(Node::Select { a, b, then, other })
    }

    /// `a + b`.
    pub fn add(&mut self, a: Id, b: Id) -> Id {
        self.binary(Binary::Add, a, b)
    }
    /// `a - b`.
    pub fn sub(&mut self, a: Id, b: Id) -> Id {
        self.binary(Binary::Sub, a, b)
    }
    /// `a * b`.
    pub fn mul(&mut self, a: Id, b: Id) -> Id {
        self.binary(Binary::Mul, a, b)
    }
    /// `a / b`.
    pub fn div(&mut self, a: Id, b: Id) -> Id {
        self.binary(Binary::Div, a, b)
    }
    /// `-a`.
    pub fn neg(&mut self, a: Id) -> Id {
        self.unary(Unary::Neg, a)
    }
    /// `c * a` for a constant `c`.
    pub fn scale(&mut self, c: f64, a: Id) -> Id {
        let c = self.constant(c);
        self.mul(c, a)
    }
}

/// The nodes `node` reads.
pub fn children(node: Node) -> Vec<Id> {
    match node {
        Node::Const(_) | Node::Input(_) => Vec::new(),
        Node::Unary(_, a) | Node::Powi(a, _) => vec![a],
        Node::Binary(_, a, b) => vec![a, b],
        Node::Select { a, b, then, other } => vec![a, b, then, other],
    }
}
