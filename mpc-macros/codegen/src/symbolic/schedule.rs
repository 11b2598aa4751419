//! What computing some nodes of a graph takes: the nodes needed, how often each is used,
//! which denominators get a shared reciprocal, and the operations. Code is printed from
//! it (`emit`), and operation counts are read from it.

use super::{Binary, Graph, Id, Node, children};

/// The evaluation of `outputs` in id order (a topological and deterministic order).
pub struct Schedule {
    /// Per node up to the last output: whether it is computed.
    pub needed: Vec<bool>,
    /// Per node: its uses by needed nodes (a square uses its operand twice), plus two for a
    /// requested node, so that a node used once and not requested can be written in place.
    pub uses: Vec<usize>,
    /// Per node: it is the denominator of more than one needed division, so its reciprocal
    /// is taken once and the divisions become products.
    pub reciprocal: Vec<bool>,
    /// Arithmetic operations (each function call counts one, each reciprocal one).
    pub operations: usize,
}

impl Schedule {
    /// The schedule of `outputs` in `g`.
    pub fn new(g: &Graph, outputs: &[Id]) -> Schedule {
        let last = outputs.iter().map(|id| id.index() + 1).max().unwrap_or(0);
        let mut needed = vec![false; last];
        for id in outputs {
            needed[id.index()] = true;
        }
        for i in (0..last).rev() {
            if needed[i] {
                for child in children(g.node(g.id(i))) {
                    needed[child.index()] = true;
                }
            }
        }
        let mut uses = vec![0usize; last];
        let mut divisions = vec![0usize; last];
        let mut operations = 0;
        for (i, need) in needed.iter().enumerate() {
            if !need {
                continue;
            }
            let node = g.node(g.id(i));
            let weight = if matches!(node, Node::Powi(_, 2)) {
                2
            } else {
                1
            };
            for child in children(node) {
                uses[child.index()] += weight;
            }
            if let Node::Binary(Binary::Div, _, b) = node
                && g.as_constant(b).is_none()
            {
                divisions[b.index()] += 1;
            }
            if !matches!(node, Node::Input(_) | Node::Const(_)) {
                operations += 1;
            }
        }
        for id in outputs {
            uses[id.index()] += 2;
        }
        let reciprocal: Vec<bool> = divisions.iter().map(|d| *d > 1).collect();
        operations += reciprocal
            .iter()
            .zip(&needed)
            .filter(|(r, n)| **r && **n)
            .count();
        Schedule {
            needed,
            uses,
            reciprocal,
            operations,
        }
    }
}
