//! The model functions an expansion carries, as the graph nodes each computes: the step,
//! its Jacobian and curvature entries that are not constants, the observed quantities, the
//! penalties' derivatives.

use crate::model::{Lowered, Model};
use crate::symbolic::{Graph, Id, Node, Schedule};

use super::{Entry, Jacobians, classify, lower_index};
use crate::linalg::{Matrix, negative_eigenvalue};

/// A function's outputs, and a constant entry map beside the non-constant ones it returns.
pub type EntryMap = (Vec<Entry>, Vec<Id>);

/// The model functions and which of their Jacobian entries are not constants.
pub struct ModelFunctions {
    /// The model's graph; its inputs are the states, the inputs, the scalar parameters, then
    /// the penalties' entry fields.
    pub graph: Graph,
    /// States.
    pub states: usize,
    /// Inputs.
    pub inputs: usize,
    /// Scalar run-time parameters.
    pub params: usize,
    /// The declared right-hand side.
    pub rhs: Vec<Id>,
    /// The discrete step (the plant's).
    pub step: Vec<Id>,
    /// With `feedback`, the step the prediction takes: the closed loop's, in the moves.
    pub closed_step: Option<Vec<Id>>,
    /// The declared outputs.
    pub outputs: Vec<Id>,
    /// The step's Jacobian: the entry map of `A` then `B`.
    pub jacobian: EntryMap,
    /// With the exact Hessian: the step's second derivatives
    /// ([`Jacobians::dynamics_hess`]), their non-constant entries returned by `linearize`
    /// after the Jacobian's.
    pub curvature: EntryMap,
    /// With the exact Hessian: the observed quantities' second derivatives
    /// ([`Jacobians::observed_hess`]), returned by `observe` after their Jacobian.
    pub observe_curvature: EntryMap,
    /// The step and the non-constant Jacobian and curvature entries.
    pub linearize: Vec<Id>,
    /// The observed quantities' entry map of `d y / d x`, then `d y / d u`.
    pub observe_jacobian: EntryMap,
    /// The observed values and the non-constant entries of `d y / d (x, u)` and the
    /// curvature.
    pub observe: Vec<Id>,
    /// The observed values alone (for the objective).
    pub observed: Vec<Id>,
    /// Per penalty: what it computes, its arguments, the array it sums over.
    pub penalties: Vec<PenaltyFunction>,
}

/// One penalty's functions and shape.
pub struct PenaltyFunction {
    /// Value, gradient and packed Hessian, in that order.
    pub code: Vec<Id>,
    /// The variables it depends on: states by index, then inputs from `ns`.
    pub args: Vec<usize>,
    /// Its packed Hessian, when that is a constant positive semidefinite matrix (a convex
    /// quadratic or linear penalty): folded into the condensing, not computed per stage.
    pub constant_hessian: Option<Vec<f64>>,
    /// Taken once per move (a penalty of the inputs alone), at each block's first stage.
    pub once_per_move: bool,
    /// The run-time array it sums over (its index among the arrays and its field name).
    pub array: Option<(usize, syn::Ident)>,
    /// Fields of an entry.
    pub fields: usize,
    /// The graph input of its entry's first field.
    pub first_field: usize,
}

impl PenaltyFunction {
    /// The value alone (for the objective).
    pub fn value(&self) -> &[Id] {
        &self.code[..1]
    }

    /// The value and the gradient (for the objective's gradient).
    pub fn gradient(&self) -> &[Id] {
        &self.code[..1 + self.args.len()]
    }

    /// The packed Hessian's entries.
    pub fn hessian_entries(&self) -> usize {
        let na = self.args.len();
        na * (na + 1) / 2
    }
}

/// The packed Hessian `hess` of `n` arguments, when its entries are constants and it is
/// positive semidefinite (to `-1e-12` of its largest entry).
fn constant_semidefinite(g: &Graph, hess: &[Id], n: usize) -> Option<Vec<f64>> {
    let values: Vec<f64> = hess
        .iter()
        .map(|h| g.as_constant(*h))
        .collect::<Option<_>>()?;
    let m = Matrix::from_fn(n, n, |i, j| values[lower_index(i.max(j), i.min(j))]);
    negative_eigenvalue(&m).is_none().then_some(values)
}

impl ModelFunctions {
    /// The functions of a lowered model whose derivatives are `jac`.
    pub fn new(model: &Model, lowered: Lowered, jac: &Jacobians) -> ModelFunctions {
        let g = &lowered.graph;
        let jacobian = classify(g, &jac.dynamics);
        let observe_jacobian = classify(g, &jac.observed_dz);
        let curvature = classify(g, &jac.dynamics_hess);
        let observe_curvature = classify(g, &jac.observed_hess);
        let linearize = lowered
            .next
            .iter()
            .chain(&jacobian.1)
            .chain(&curvature.1)
            .copied()
            .collect();
        let observe = jac
            .observed
            .iter()
            .chain(&observe_jacobian.1)
            .chain(&observe_curvature.1)
            .copied()
            .collect();
        let penalties = jac
            .penalties
            .iter()
            .zip(&model.penalties)
            .map(|(d, p)| PenaltyFunction {
                code: std::iter::once(d.value)
                    .chain(d.grad.iter().copied())
                    .chain(d.hess.iter().copied())
                    .collect(),
                args: d.args.clone(),
                constant_hessian: constant_semidefinite(g, &d.hess, d.args.len()),
                once_per_move: p.once_per_move,
                array: p.over.clone(),
                fields: d.fields.len(),
                first_field: d.fields.first().map_or(0, |f| match g.node(*f) {
                    Node::Input(k) => k as usize,
                    _ => unreachable!("fields are graph inputs"),
                }),
            })
            .collect();
        ModelFunctions {
            states: lowered.states.len(),
            inputs: lowered.inputs.len(),
            params: lowered.runtime.len(),
            rhs: lowered.rhs,
            closed_step: model.feedback.is_some().then(|| lowered.next.clone()),
            step: lowered.plant,
            outputs: lowered.outputs,
            jacobian,
            curvature,
            observe_curvature,
            linearize,
            observe_jacobian,
            observe,
            observed: jac.observed.clone(),
            penalties,
            graph: lowered.graph,
        }
    }

    /// The entries `linearize` returns beside the step: the Jacobian's, then the
    /// curvature's.
    pub fn linearize_entries(&self) -> usize {
        self.jacobian.1.len() + self.curvature.1.len()
    }

    /// The entries `observe` returns beside the values: the Jacobian's, then the
    /// curvature's.
    pub fn observe_entries(&self) -> usize {
        self.observe_jacobian.1.len() + self.observe_curvature.1.len()
    }

    /// Whether every node of `ids` is a constant.
    pub fn graph_constants(&self, ids: &[Id]) -> bool {
        ids.iter().all(|id| self.graph.as_constant(*id).is_some())
    }

    /// The arithmetic operations computing `outputs`.
    pub fn operations(&self, outputs: &[Id]) -> usize {
        Schedule::new(&self.graph, outputs).operations
    }

    /// Whether the model is linear with constant coefficients: no Jacobian entry of the
    /// dynamics or of an observed quantity depends on the state, input or a parameter.
    pub fn is_linear(&self) -> bool {
        self.jacobian.1.is_empty() && self.observe_jacobian.1.is_empty()
    }
}
