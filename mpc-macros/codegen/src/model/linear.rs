//! What the macro computes from a model's linearisation at compile time: the exact
//! zero-order hold of a linear model, and the LQR terminal weight.

use mpc_runtime::mpc::Quantity;

use super::{Errors, Model, Tracking};
use crate::linalg::{Matrix, RiccatiError, dare, expm, gain};
use crate::symbolic::{Graph, Id};

/// How far the operating point of `terminal lqr(..)` may be from an equilibrium of the
/// discretised model, `|F(x*, u*) - x*|` in any state.
const EQUILIBRIUM_TOLERANCE: f64 = 1e-9;

/// Whether node `id` depends on none of `inputs`.
fn independent(g: &mut Graph, id: Id, inputs: &[Id]) -> bool {
    g.jacobian(&[id], inputs)
        .remove(0)
        .iter()
        .all(|d| g.as_constant(*d) == Some(0.0))
}

impl Model {
    /// `[A_d, B_d, c_d]` of `x' = A x + B u + c` held over `dt`: the top rows of
    /// `exp([[A, B, c], [0, 0, 0]] dt)`. An error unless every equation is affine in the
    /// states and inputs with constant coefficients.
    pub(super) fn zero_order_hold(&self, dt: f64) -> Result<Matrix, String> {
        let mut g = Graph::new();
        let x: Vec<Id> = self.states.iter().map(|_| g.input()).collect();
        let u: Vec<Id> = self.inputs.iter().map(|_| g.input()).collect();
        let p: Vec<Id> = self.parameters().map(|_| g.input()).collect();
        let rhs = self.right_hand_side(&mut g, &x, &u, &p);
        let vars: Vec<Id> = x.iter().chain(&u).copied().collect();
        let jac = g.jacobian(&rhs, &vars);
        let (ns, nu) = (x.len(), u.len());
        let n = ns + nu + 1;
        let mut m = Matrix::zeros(n, n);
        for (i, row) in jac.iter().enumerate() {
            let state = &self.states[i];
            if !independent(&mut g, rhs[i], &p) {
                return Err(format!(
                    "`zoh` needs constant coefficients: the equation of `{state}` uses a \
                     run-time parameter; use `rk4`"
                ));
            }
            for (j, d) in row.iter().enumerate() {
                let Some(v) = g.as_constant(*d) else {
                    let var = self.states.get(j).unwrap_or_else(|| &self.inputs[j - ns]);
                    return Err(format!(
                        "`zoh` needs dynamics linear in the states and inputs: the equation of \
                         `{state}` is not linear in `{var}`; use `rk4`"
                    ));
                };
                m[(i, j)] = v * dt;
            }
        }
        let zero = vec![0.0; g.inputs() as usize];
        for (i, c) in g.eval::<f64>(&zero, &rhs).into_iter().enumerate() {
            m[(i, n - 1)] = c * dt;
        }
        let e = expm(&m).ok_or("the zero-order hold is not finite: check the dynamics' scale")?;
        Ok(e.block((0, 0), (ns, n)))
    }

    /// `terminal lqr`: `P - C'QC` over the states, `P` the stabilising solution of the
    /// Riccati equation of the discretised model linearised at the operating point (`Q` the
    /// `track` weights, `C` the tracked quantities' Jacobian, `R` the `input` weights), set
    /// as the terminal term.
    pub(super) fn set_lqr_terminal(&mut self, errors: &mut Errors) {
        let Some(point) = self.cost.terminal_lqr.clone() else {
            return;
        };
        match self.lqr(&point, "terminal lqr", "the LQR cost") {
            Ok(lqr) => {
                let targets = (0..self.states.len()).map(Quantity::State).collect();
                let w = lqr.p.add_scaled(-1.0, &lqr.q).symmetric_part();
                self.cost.terminal = Some(Tracking {
                    targets,
                    weights: rows(&w),
                });
            }
            Err(message) => errors.push(point.span, message),
        }
    }

    /// `feedback lqr`: the gain `K = -(R + B'PB)^-1 B'PA` of the same Riccati equation as
    /// `terminal lqr`'s, for `u = K (x - x*) + v`.
    pub(super) fn set_feedback_gain(&mut self, errors: &mut Errors) {
        // The LQR problem is the model's without the feedback.
        let Some(mut law) = self.feedback.take() else {
            return;
        };
        match self.lqr(&law.point, "feedback lqr", "the feedback") {
            Ok(lqr) => match gain(&lqr.a, &lqr.b, &lqr.r, &lqr.p) {
                Some(k) => law.gain = rows(&k.scale(-1.0)),
                None => errors.push(law.point.span, "`feedback lqr`: `R + B'PB` is singular"),
            },
            Err(message) => errors.push(law.point.span, message),
        }
        self.feedback = Some(law);
    }

    /// The discretised model's LQR problem at `point` and its Riccati solution; `what` names
    /// the declaration in the errors and `noun` what it linearises.
    fn lqr(&self, point: &super::OperatingPoint, what: &str, noun: &str) -> Result<Lqr, String> {
        let mut lowered = self.lower();
        // The graph grows by the derivatives; the rest of `lowered` names its nodes.
        let mut g = std::mem::take(&mut lowered.graph);
        let (ns, nu) = (lowered.states.len(), lowered.inputs.len());
        let jac: Vec<Id> = g.jacobian(&lowered.next, &lowered.variables()).concat();
        let c_nodes: Vec<Vec<Id>> = self.track_jacobian(&mut g, &lowered);
        let runtime = &lowered.runtime;
        let constant_in_params = jac
            .iter()
            .chain(c_nodes.iter().flatten())
            .all(|d| independent(&mut g, *d, runtime));
        if !constant_in_params {
            return Err(format!(
                "`{what}` needs a model and tracked outputs whose Jacobians do not depend on \
                 run-time parameters: give the terminal weights instead (`terminal [..] weight \
                 ..`)"
            ));
        }
        let linear = jac.iter().all(|d| g.as_constant(*d).is_some());
        if !linear && !point.declared {
            return Err(format!(
                "the model is nonlinear: say where {noun} is linearised, an equilibrium, e.g. \
                 `{what}(theta = 0, f = 0);` (names not given are 0)"
            ));
        }
        let mut at: Vec<f64> = point.state.iter().chain(&point.input).copied().collect();
        at.resize(g.inputs() as usize, 0.0);
        if point.declared {
            let next = g.eval::<f64>(&at, &lowered.next);
            for (i, (a, b)) in next.iter().zip(&point.state).enumerate() {
                let gap = (a - b).abs();
                if gap.is_nan() || gap > EQUILIBRIUM_TOLERANCE {
                    return Err(format!(
                        "the operating point is not an equilibrium of the discretised model: \
                         `{}` moves from {b} to {a} in one step (run-time parameters at 0)",
                        self.states[i]
                    ));
                }
            }
        }
        let values = g.eval::<f64>(&at, &jac);
        let a = Matrix::from_fn(ns, ns, |i, j| values[i * (ns + nu) + j]);
        let b = Matrix::from_fn(ns, nu, |i, j| values[i * (ns + nu) + ns + j]);
        let c_values: Vec<Vec<f64>> = c_nodes.iter().map(|row| g.eval::<f64>(&at, row)).collect();
        let q = self.state_weight(&c_values, ns);
        let input = self.cost.input.clone().unwrap_or_else(|| vec![0.0; nu]);
        let r = Matrix::from_fn(nu, nu, |i, j| if i == j { input[i] } else { 0.0 });
        let p = dare(&a, &b, &q, &r).map_err(|e| match e {
            RiccatiError::SingularInputWeight => format!(
                "`{what}` needs `R + B'PB` invertible: give every input a weight (`input \
                 weight ...;`)"
            ),
            RiccatiError::NotStabilisable => format!(
                "`{what}`: the linearised model is not stabilisable (the Riccati recursion \
                 diverges: a mode the `track` weights see cannot be steered by the inputs)"
            ),
            RiccatiError::NotDetectable => format!(
                "`{what}`: the linearised model is not detectable through the `track` weights \
                 (the LQR feedback leaves an unstable mode they do not see): track the \
                 quantities that show it"
            ),
        })?;
        Ok(Lqr { a, b, q, r, p })
    }

    /// The tracked quantities' gradients in the states, as graph nodes (one row each).
    fn track_jacobian(&self, g: &mut Graph, lowered: &super::Lowered) -> Vec<Vec<Id>> {
        let Some(track) = &self.cost.track else {
            return Vec::new();
        };
        let nodes: Vec<Id> = track
            .targets
            .iter()
            .map(|q| match *q {
                Quantity::Output(k) => lowered.outputs[k],
                Quantity::State(i) => lowered.states[i],
                Quantity::Input(_) | Quantity::InputRate(_) | Quantity::MoveRate(_) => {
                    unreachable!("tracking is on states and outputs")
                }
            })
            .collect();
        g.jacobian(&nodes, &lowered.states)
    }

    /// `C'QC`: the `track` weights seen in the states, `C` the tracked quantities' Jacobian.
    fn state_weight(&self, c: &[Vec<f64>], ns: usize) -> Matrix {
        let Some(track) = &self.cost.track else {
            return Matrix::zeros(ns, ns);
        };
        let nt = track.targets.len();
        let c = Matrix::from_fn(nt, ns, |t, i| c[t][i]);
        let q = Matrix::from_fn(nt, nt, |a, b| track.weights[a][b]);
        c.transpose().mul(&q).mul(&c).symmetric_part()
    }
}

/// The LQR problem of a linearised model and its Riccati solution.
struct Lqr {
    a: Matrix,
    b: Matrix,
    /// `C'QC`.
    q: Matrix,
    r: Matrix,
    p: Matrix,
}

/// A matrix as rows.
fn rows(m: &Matrix) -> Vec<Vec<f64>> {
    (0..m.rows())
        .map(|i| (0..m.cols()).map(|j| m[(i, j)]).collect())
        .collect()
}
