//! The model's derivatives as nodes of its graph: what each stage linearises, and which
//! entries are constants.

use mpc_runtime::mpc::Quantity;

use crate::model::Lowered;
use crate::symbolic::{Graph, Id};

use super::Layout;

/// The model's Jacobians, as nodes of its graph: what each stage linearises.
#[derive(Clone, Debug)]
pub struct Jacobians {
    /// `d next / d x` (row-major, `ns x ns`) then `d next / d u` (`ns x nu`).
    pub dynamics: Vec<Id>,
    /// The observed quantities' values.
    pub observed: Vec<Id>,
    /// `d observed / d x`, row-major (`observed x ns`), then `d observed / d u`
    /// (`observed x nu`: an output of the inputs, taken with the input that makes its state).
    pub observed_dz: Vec<Id>,
    /// The penalties' derivatives in their arguments.
    pub penalties: Vec<PenaltyDerivatives>,
    /// With the exact Hessian: per next state, its Hessian in `(x, u)` (packed lower
    /// triangle over the `ns + nu` variables), the states' Hessians one after another.
    pub dynamics_hess: Vec<Id>,
    /// With the exact Hessian: per observed quantity, its Hessian in the states (packed;
    /// the tracked quantities are functions of the states alone).
    pub observed_hess: Vec<Id>,
}

/// The packed lower triangle of the Hessians of `outputs` in `vars`, one after another,
/// from their gradient rows (`rows[i]` = `d outputs[i] / d vars`).
fn packed_hessians(g: &mut Graph, rows: &[Vec<Id>], vars: &[Id]) -> Vec<Id> {
    let mut out = Vec::new();
    for row in rows {
        for (a, ga) in row.iter().enumerate() {
            let second = g.jacobian(&[*ga], vars).remove(0);
            out.extend_from_slice(&second[..=a]);
        }
    }
    out
}

/// A penalty's value, gradient and Hessian in its arguments: the states and inputs it
/// depends on.
#[derive(Clone, Debug)]
pub struct PenaltyDerivatives {
    /// The value.
    pub value: Id,
    /// The variables it depends on, in order: states by index, then inputs from `ns`.
    pub args: Vec<usize>,
    /// `d phi / d z_args`, `z = (x, u)`.
    pub grad: Vec<Id>,
    /// `d2 phi / d z_args2`, packed lower triangle.
    pub hess: Vec<Id>,
    /// The graph inputs of its array entry's fields.
    pub fields: Vec<Id>,
}

impl Jacobians {
    /// Differentiates the lowered model in its own graph.
    pub fn new(lowered: &mut Lowered, layout: &Layout) -> Jacobians {
        let vars = lowered.variables();
        let g = &mut lowered.graph;
        let jac = g.jacobian(&lowered.next, &vars);
        let ns = layout.ns;
        let mut dynamics: Vec<Id> = jac.iter().flat_map(|row| row[..ns].to_vec()).collect();
        dynamics.extend(jac.iter().flat_map(|row| row[ns..].to_vec()));
        let observed: Vec<Id> = layout
            .observed
            .iter()
            .map(|q| match *q {
                Quantity::State(i) => lowered.states[i],
                Quantity::Output(k) => lowered.outputs[k],
                _ => unreachable!("only states and outputs are observed"),
            })
            .collect();
        let observed_rows = g.jacobian(&observed, &vars);
        let in_states: Vec<Vec<Id>> = observed_rows.iter().map(|r| r[..ns].to_vec()).collect();
        let (dynamics_hess, observed_hess) = if layout.exact_hessian {
            (
                packed_hessians(g, &jac, &vars),
                packed_hessians(g, &in_states, &lowered.states),
            )
        } else {
            (Vec::new(), Vec::new())
        };
        let mut observed_dz: Vec<Id> = in_states.into_iter().flatten().collect();
        observed_dz.extend(observed_rows.iter().flat_map(|r| r[ns..].to_vec()));
        let penalties = lowered
            .penalties
            .iter()
            .map(|(value, fields)| {
                let all: Vec<Id> = g.jacobian(&[*value], &vars).remove(0);
                let args: Vec<usize> = (0..vars.len())
                    .filter(|i| g.as_constant(all[*i]) != Some(0.0))
                    .collect();
                let arg_nodes: Vec<Id> = args.iter().map(|i| vars[*i]).collect();
                let (grad, hess) = match g.dominator(*value, &arg_nodes) {
                    // phi = f(u): grad = f' grad u, Hess = f'' grad u grad u' + f' Hess u.
                    Some(u) => {
                        let f1 = g.derivative(&[*value], u)[0];
                        let f2 = g.derivative(&[f1], u)[0];
                        let du = g.jacobian(&[u], &arg_nodes).remove(0);
                        let grad: Vec<Id> = du.iter().map(|d| g.mul(f1, *d)).collect();
                        let mut hess = Vec::new();
                        for a in 0..du.len() {
                            let d2u = g.jacobian(&[du[a]], &arg_nodes[..=a]).remove(0);
                            for (b, d2) in d2u.iter().enumerate() {
                                let outer = g.mul(du[a], du[b]);
                                let outer = g.mul(f2, outer);
                                let inner = g.mul(f1, *d2);
                                hess.push(g.add(outer, inner));
                            }
                        }
                        (grad, hess)
                    }
                    None => {
                        let grad: Vec<Id> = args.iter().map(|i| all[*i]).collect();
                        let mut hess = Vec::new();
                        for (a, ga) in grad.iter().enumerate() {
                            let row = g.jacobian(&[*ga], &arg_nodes).remove(0);
                            hess.extend_from_slice(&row[..=a]);
                        }
                        (grad, hess)
                    }
                };
                PenaltyDerivatives {
                    value: *value,
                    args,
                    grad,
                    hess,
                    fields: fields.clone(),
                }
            })
            .collect();
        Jacobians {
            dynamics,
            observed,
            observed_dz,
            penalties,
            dynamics_hess,
            observed_hess,
        }
    }
}

/// A value entering the condensing graph: known at compile time, or read at run time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Entry {
    /// A constant.
    Constant(f64),
    /// The `k`-th non-constant entry of its array.
    Variable(usize),
}

/// Which Jacobian entries are constants and where the others are stored.
pub fn classify(g: &Graph, ids: &[Id]) -> (Vec<Entry>, Vec<Id>) {
    let mut variable = Vec::new();
    let entries = ids
        .iter()
        .map(|id| match g.as_constant(*id) {
            Some(c) => Entry::Constant(c),
            None => {
                variable.push(*id);
                Entry::Variable(variable.len() - 1)
            }
        })
        .collect();
    (entries, variable)
}
