//! The model's equations as nodes of a symbolic graph: compile-time parameters folded,
//! `let`s shared, the continuous dynamics discretised.

use crate::linalg::Matrix;
use crate::parse::{BinOp, Expr};
use crate::symbolic::{self, Binary, Graph, Id, Unary};

use syn::Ident;

use super::{Discretization, Model, Symbol};

/// The graph of a model and the nodes that matter.
#[derive(Clone, Debug)]
pub struct Lowered {
    /// The graph.
    pub graph: Graph,
    /// Graph inputs standing for the states.
    pub states: Vec<Id>,
    /// Graph inputs standing for the inputs.
    pub inputs: Vec<Id>,
    /// Graph inputs standing for the scalar run-time parameters.
    pub runtime: Vec<Id>,
    /// The right-hand sides as declared: `x'` for continuous dynamics, `x+` for discrete.
    pub rhs: Vec<Id>,
    /// The discrete map `x+ = F(x, u, p)` over one sample: the plant's.
    pub plant: Vec<Id>,
    /// The map the prediction steps by: the plant's, or with `feedback` the closed loop's
    /// `F(x, K (x - x*) + v, p)` in the moves `v` (the graph's input nodes).
    pub next: Vec<Id>,
    /// The declared outputs.
    pub outputs: Vec<Id>,
    /// The penalties: each one's value and the graph inputs of its array entry's fields.
    pub penalties: Vec<(Id, Vec<Id>)>,
}

impl Lowered {
    /// The graph inputs the Jacobians are taken in: the states, then the inputs.
    pub fn variables(&self) -> Vec<Id> {
        self.states.iter().chain(&self.inputs).copied().collect()
    }
}

impl Model {
    /// Builds the graph: inputs are the states, then the inputs, then the run-time
    /// parameters ([`Model::parameters`]: the scalars, then the values per stage), then each
    /// penalty's entry fields.
    pub fn lower(&self) -> Lowered {
        let mut g = Graph::new();
        let states: Vec<Id> = self.states.iter().map(|_| g.input()).collect();
        let inputs: Vec<Id> = self.inputs.iter().map(|_| g.input()).collect();
        let runtime: Vec<Id> = self.parameters().map(|_| g.input()).collect();
        let rhs = self.right_hand_side(&mut g, &states, &inputs, &runtime);
        let f = |g: &mut Graph, x: &[Id], u: &[Id]| self.right_hand_side(g, x, u, &runtime);
        let discrete = |g: &mut Graph, u: &[Id]| match &self.discretization {
            Discretization::Discrete => f(g, &states, u),
            Discretization::Euler { dt, substeps } => {
                symbolic::euler(g, &f, &states, u, *dt, *substeps)
            }
            Discretization::Rk4 { dt, substeps } => {
                symbolic::rk4(g, &f, &states, u, *dt, *substeps)
            }
            Discretization::Zoh { map, .. } => affine(g, map, &states, u),
        };
        let plant = discrete(&mut g, &inputs);
        let next = match self.applied_inputs(&mut g, &states, &inputs) {
            Some(applied) => discrete(&mut g, &applied),
            None => plant.clone(),
        };
        let lets = self.lower_lets(&mut g, &states, &inputs, &runtime);
        let env = Env {
            states: &states,
            inputs: &inputs,
            runtime: &runtime,
            lets: &lets,
            model: self,
            entry: None,
        };
        let outputs = self
            .outputs
            .iter()
            .map(|(_, e)| env.lower(&mut g, e))
            .collect();
        let penalties = self
            .penalties
            .iter()
            .map(|p| {
                let names = p
                    .over
                    .as_ref()
                    .map(|(k, entry)| (entry, self.array_fields(*k)));
                let count = names.map_or(0, |(_, f)| f.len());
                let fields: Vec<Id> = (0..count).map(|_| g.input()).collect();
                let env = Env {
                    entry: names.map(|(entry, f)| (entry, f, fields.as_slice())),
                    ..env
                };
                (env.lower(&mut g, &p.expr), fields.clone())
            })
            .collect();
        Lowered {
            graph: g,
            states,
            inputs,
            runtime,
            rhs,
            plant,
            next,
            outputs,
            penalties,
        }
    }

    /// With `feedback`, the input each stage applies, `K (x - x*) + v` with `v` the graph's
    /// input nodes (held over the sample with the state it was taken at).
    fn applied_inputs(&self, g: &mut Graph, x: &[Id], v: &[Id]) -> Option<Vec<Id>> {
        let law = self.feedback.as_ref()?;
        let applied = v
            .iter()
            .zip(&law.gain)
            .map(|(vi, k)| {
                let mut u = *vi;
                for ((xj, kj), xs) in x.iter().zip(k).zip(&law.point.state) {
                    if *kj != 0.0 {
                        let c = g.constant(*xs);
                        let e = g.sub(*xj, c);
                        let t = g.scale(*kj, e);
                        u = g.add(u, t);
                    }
                }
                u
            })
            .collect();
        Some(applied)
    }

    /// The declared right-hand sides at the given state, input and parameter nodes.
    pub(super) fn right_hand_side(&self, g: &mut Graph, x: &[Id], u: &[Id], p: &[Id]) -> Vec<Id> {
        let lets = self.lower_lets(g, x, u, p);
        let env = Env {
            states: x,
            inputs: u,
            runtime: p,
            lets: &lets,
            model: self,
            entry: None,
        };
        self.dynamics.iter().map(|e| env.lower(g, e)).collect()
    }

    fn lower_lets(&self, g: &mut Graph, x: &[Id], u: &[Id], p: &[Id]) -> Vec<Id> {
        let mut lets = Vec::with_capacity(self.lets.len());
        for (_, e) in &self.lets {
            let id = Env {
                states: x,
                inputs: u,
                runtime: p,
                lets: &lets,
                model: self,
                entry: None,
            }
            .lower(g, e);
            lets.push(id);
        }
        lets
    }
}

/// `x+ = A_d x + B_d u + c_d` from `map = [A_d, B_d, c_d]`, its zero entries left out.
fn affine(g: &mut Graph, map: &Matrix, x: &[Id], u: &[Id]) -> Vec<Id> {
    let vars: Vec<Id> = x.iter().chain(u).copied().collect();
    (0..map.rows())
        .map(|i| {
            let mut acc = g.constant(map[(i, vars.len())]);
            for (j, v) in vars.iter().enumerate() {
                if map[(i, j)] != 0.0 {
                    let t = g.scale(map[(i, j)], *v);
                    acc = g.add(acc, t);
                }
            }
            acc
        })
        .collect()
}

/// The nodes names stand for while lowering.
#[derive(Clone, Copy)]
struct Env<'a> {
    states: &'a [Id],
    inputs: &'a [Id],
    runtime: &'a [Id],
    lets: &'a [Id],
    model: &'a Model,
    /// In a penalty over an array: the entry's name, the field names and their nodes.
    entry: Option<(&'a Ident, &'a [Ident], &'a [Id])>,
}

impl Env<'_> {
    /// The node of a validated expression.
    fn lower(&self, g: &mut Graph, e: &Expr) -> Id {
        lower_expr(g, e, &|g, e| self.leaf(g, e))
    }

    /// The node a validated name or field stands for.
    fn leaf(&self, g: &mut Graph, e: &Expr) -> Id {
        match e {
            Expr::Field(_, field) => {
                let (_, names, ids) = self.entry.expect("validated field");
                let k = names
                    .iter()
                    .position(|n| n == field)
                    .expect("validated field");
                ids[k]
            }
            Expr::Name(n) => match self.model.resolve(n).expect("validated name") {
                Symbol::State(k) => self.states[k],
                Symbol::Input(k) => self.inputs[k],
                Symbol::Constant(v) => g.constant(v),
                Symbol::Runtime(k) => self.runtime[k],
                Symbol::Let(k) => self.lets[k],
                Symbol::Output(_) => unreachable!("outputs are rejected in expressions"),
            },
            _ => unreachable!("only names and fields are leaves"),
        }
    }
}

/// The node of a validated expression whose names and fields `leaf` gives: the one lowering
/// of the operators and functions, for the model and for run-time [`crate::formula`]s.
pub(crate) fn lower_expr(g: &mut Graph, e: &Expr, leaf: &dyn Fn(&mut Graph, &Expr) -> Id) -> Id {
    let lower = |g: &mut Graph, e: &Expr| lower_expr(g, e, leaf);
    match e {
        Expr::Number(x, _) => g.constant(*x),
        Expr::Name(_) | Expr::Field(..) => leaf(g, e),
        Expr::Neg(a, _) => {
            let a = lower(g, a);
            g.neg(a)
        }
        Expr::Binary(op, a, b, _) => {
            let (a, b) = (lower(g, a), lower(g, b));
            let op = match op {
                BinOp::Add => Binary::Add,
                BinOp::Sub => Binary::Sub,
                BinOp::Mul => Binary::Mul,
                BinOp::Div => Binary::Div,
            };
            g.binary(op, a, b)
        }
        Expr::Pow(a, n, _) => {
            let a = lower(g, a);
            g.powi(a, *n)
        }
        Expr::Call(f, args) => {
            let args: Vec<Id> = args.iter().map(|a| lower(g, a)).collect();
            let unary = |op| (op, args[0]);
            let (op, a) = match f.to_string().as_str() {
                "sqrt" => unary(Unary::Sqrt),
                "exp" => unary(Unary::Exp),
                "ln" => unary(Unary::Ln),
                "sin" => unary(Unary::Sin),
                "cos" => unary(Unary::Cos),
                "tan" => unary(Unary::Tan),
                "tanh" => unary(Unary::Tanh),
                "abs" => unary(Unary::Abs),
                two => {
                    let op = match two {
                        "atan2" => Binary::Atan2,
                        "min" => Binary::Min,
                        "max" => Binary::Max,
                        other => unreachable!("validated function {other}"),
                    };
                    return g.binary(op, args[0], args[1]);
                }
            };
            g.unary(op, a)
        }
    }
}
