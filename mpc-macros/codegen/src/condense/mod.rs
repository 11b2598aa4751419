//! Condensing, done symbolically: the stacked prediction, the QP Hessian and gradient in the
//! control moves, and the soft-bound rows, as nodes of an expression graph.
//!
//! Along the nominal trajectory `xbar` (simulated from the current state with the nominal
//! moves `ubar`), the predicted state is `x_k = xbar_k + S_k (U - ubar)` with the
//! sensitivities `S_0 = 0`, `S_{k+1} = A_k S_k + B_k E_{m(k)}` (`E_j` picks move `j`,
//! `m(k) = min(k, Nc - 1)`), and an observed quantity is `y_k = ybar_k + C_k S_k (U - ubar)`.
//! One function, [`Condenser::stage`], builds stage `k`'s share of the problem in a graph; it
//! serves three uses:
//!
//! - a linear model with constant weights (mode `qp`): the Jacobians are constant nodes, so
//!   the whole Hessian and the row coefficients fold to constants inside the macro;
//! - unrolled code: the stages chained in one graph, whose structural zeros (a sensitivity
//!   column not yet reached by its move, a zero Jacobian entry) vanish as it is built;
//! - looped code: one stage whose running sums and sensitivities are placeholders, emitted
//!   as the body of a loop over the stages, so long horizons stay cheap to compile.
//!
//! The QP's decision vector is `z = [u_0, .., u_{Nc-1}, slacks]`; its objective is the cost
//! of [`mpc_runtime::mpc`] (so `H` carries the factor 2 of the squares). The graph sums the
//! objective's gradient at `ubar`; the QP's linear term is that minus `H ubar`, taken once
//! after the stages (not per stage and quantity).

mod jacobians;
mod layout;
mod stage;

pub use functions::{EntryMap, ModelFunctions, PenaltyFunction};
pub use jacobians::{Entry, Jacobians, PenaltyDerivatives, classify};
pub use layout::{Layout, SoftSide, StageGuard, Term};
pub use program::{Condensing, Looped, Place, Program, Row, Source, Stage, Store};
pub use stage::{Condenser, Running, SoftRow, StageInputs, lower_index};

mod functions;
mod program;
mod stagewise;

pub use stagewise::{STAGEWISE_THRESHOLD, StagePlace, Stagewise};

use crate::linalg::Matrix;
use crate::model::{Mode, Model};

/// The instance size up to which the condensing is unrolled unless `unroll` says otherwise;
/// the size is `Np (ns^2 nuc + nuc^2 observed)`, the multiply-adds of the condensing.
///
/// Set from measurements on the two forms of two instances (`solve_loop` under callgrind,
/// see `benches/examples/solve_loop.rs`, and `cargo run --release -p mpc-regenerate --
/// --compile-times`): the unicycle (size 2,430) takes 32,800 instructions a step unrolled
/// against 36,300 looped (10% fewer) and compiles in 0.8 s against 0.5 s; the ASR tracker
/// (size 7,840) takes 2.33 million either way (its 88-variable QP dominates) and compiles in
/// 6.0 s against 1.7 s. Unrolling pays where the condensing is a large part of a step, which
/// is where the instance is small.
pub const UNROLL_THRESHOLD: usize = 5_000;

/// What the generator knows of a controller before it prints it: the layout of its QP, its
/// model functions, its condensing programs, mode `qp`'s constant factor and the counts of
/// operations. [`crate::emit`] prints this and decides nothing.
pub struct Condensed {
    /// The QP's dimensions and index maps.
    pub layout: Layout,
    /// The model functions.
    pub functions: ModelFunctions,
    /// The condensing.
    pub condensing: Condensing,
    /// Mode `qp` unrolled: rows of `L^-1` for the constant Hessian `H = L L'` (moves, then
    /// slacks), emitted; looped, the controller factorises its Hessian when it is made.
    pub factor: Option<Vec<Vec<f64>>>,
    /// The operations of one pass of each kind.
    pub operations: OperationCounts,
}

/// The arithmetic of one pass of each kind, counted in the macro (a penalty over an array
/// for one entry).
pub struct OperationCounts {
    /// Simulation, Jacobians, penalty derivatives, condensing.
    pub linearization: usize,
    /// The adjoint gradient with the objective (the backward sweep counted dense).
    pub gradient: usize,
    /// The objective.
    pub objective: usize,
}

impl Condensed {
    /// The condensed form of a validated model, or the mistakes only it shows: a `qp` model
    /// that is not linear, a constant Hessian that is not positive definite.
    pub fn new(model: &Model) -> syn::Result<Condensed> {
        let mut lowered = model.lower();
        let layout = Layout::new(model);
        let jacobians = Jacobians::new(&mut lowered, &layout);
        let functions = ModelFunctions::new(model, lowered, &jacobians);
        let qp_mode = model.mode == Mode::Qp;
        if qp_mode && !functions.is_linear() {
            return Err(syn::Error::new(
                model.mode_span,
                "`qp` needs a linear model with constant coefficients, but the Jacobian of the \
                 dynamics or of an output depends on the state, input or a run-time parameter: \
                 use `solver ltv;`",
            ));
        }
        if qp_mode {
            qp_penalties_are_quadratic(model, &functions)?;
        }
        let (ns, nuc, no) = (layout.ns, layout.nuc, layout.observed.len());
        let size = layout.np * (ns * ns * nuc + nuc * nuc * no.max(1));
        let unroll = model.unroll.unwrap_or(size <= UNROLL_THRESHOLD);
        let condensing = match stagewise(model, &layout)? {
            true => Condensing::stagewise(&layout, &functions),
            false => Condensing::new(&layout, &functions, qp_mode, unroll),
        };
        // Every constant Hessian is checked here; the looped condensing's factor is
        // computed again when the controller is made, not emitted.
        let factor = match &condensing.hessian {
            Some(h) => Some(constant_factor(model, &layout, h)?)
                .filter(|_| condensing.row_coefficients.is_none()),
            None => None,
        };
        let operations =
            OperationCounts::new(qp_mode, &layout, &functions, condensing.operations(&layout));
        Ok(Condensed {
            layout,
            functions,
            condensing,
            factor,
            operations,
        })
    }
}

impl OperationCounts {
    fn new(
        qp_mode: bool,
        layout: &Layout,
        f: &ModelFunctions,
        condensing_operations: usize,
    ) -> OperationCounts {
        let (ns, nu, np, nuc) = (layout.ns, layout.nu, layout.np, layout.nuc);
        let nobs = layout.observed.len();
        let ops = |ids: &[crate::symbolic::Id]| f.operations(ids);
        // The penalties' operations, one entry each, in one of their functions.
        let penalties_ops = |code: fn(&PenaltyFunction) -> &[crate::symbolic::Id]| {
            f.penalties.iter().map(|pf| ops(code(pf))).sum::<usize>()
        };
        let (step, linearize) = (ops(&f.step), ops(&f.linearize));
        let (observe, observed) = (ops(&f.observe), ops(&f.observed));
        let per_stage_model_ops =
            if qp_mode { step } else { linearize } + observe + penalties_ops(|pf| &pf.code);
        // The adjoint gradient: the forward pass with the step's Jacobians and the
        // penalties' gradients, and the backward sweep (counted dense: the Jacobians'
        // transposes times the costate, the observed quantities' weighted errors), then the
        // moves' terms.
        OperationCounts {
            linearization: np * per_stage_model_ops + condensing_operations + 2 * nuc * nuc,
            gradient: np
                * (linearize
                    + observe
                    + penalties_ops(|pf| pf.gradient())
                    + 2 * (ns * ns + ns * nu + nobs * ns + nobs))
                + 8 * nuc,
            objective: np * (step + observed + penalties_ops(|pf| pf.value()) + 3 * nobs) + 6 * nuc,
        }
    }
}

/// Whether the condensing is stage-wise: as `condensing` says (a compile error at it when
/// the path does not apply, naming what it needs), else where it applies from
/// [`STAGEWISE_THRESHOLD`] moves.
fn stagewise(model: &Model, layout: &Layout) -> syn::Result<bool> {
    let unsupported = stagewise::unsupported(model, layout);
    match (model.condensing, unsupported) {
        (Some((false, _)), _) => Ok(false),
        (Some((true, _)), None) => Ok(true),
        (Some((true, span)), Some(needs)) => Err(syn::Error::new(
            span,
            format!(
                "`condensing stagewise` needs {needs}: use `condensing dense;` (the dense \
                 condensing covers every problem)"
            ),
        )),
        (None, unsupported) => Ok(unsupported.is_none() && layout.nuc >= STAGEWISE_THRESHOLD),
    }
}

/// Mode `qp` solves one convex QP: each penalty's Hessian is a constant positive
/// semidefinite matrix (a convex quadratic or linear function of the states and inputs).
fn qp_penalties_are_quadratic(model: &Model, f: &ModelFunctions) -> syn::Result<()> {
    let mut errors: Option<syn::Error> = None;
    for (p, pf) in model.penalties.iter().zip(&f.penalties) {
        if pf.constant_hessian.is_some() {
            continue;
        }
        let constant = f.graph_constants(&pf.code[1 + pf.args.len()..]);
        let message = if constant {
            "`qp` solves a convex QP, but this penalty's Hessian is constant and not positive \
             semidefinite: make it convex, or use `solver sqp(max_iter = .., tol = ..);`"
        } else {
            "`qp` takes only terms whose Hessian is constant, but this penalty's depends on the \
             states, inputs or run-time parameters: use `solver sqp(max_iter = .., tol = ..);` \
             or `solver rti;`"
        };
        let e = syn::Error::new(p.span, message);
        match &mut errors {
            Some(all) => all.combine(e),
            None => errors = Some(e),
        }
    }
    errors.map_or(Ok(()), Err)
}

/// The rows of `L^-1` of mode `qp`'s constant Hessian (the moves' block and the slacks'
/// diagonal), or the error that it is not positive definite.
fn constant_factor(model: &Model, layout: &Layout, hm: &[Vec<f64>]) -> syn::Result<Vec<Vec<f64>>> {
    let (nuc, n) = (layout.nuc, layout.n());
    let mut h = vec![vec![0.0; n]; n];
    for a in 0..nuc {
        for b in 0..nuc {
            h[a][b] = hm[a][b];
        }
    }
    for (s, side) in layout.soft.iter().enumerate() {
        for k in 0..side.slacks() {
            let v = nuc + layout.slack_base(s) + k;
            h[v][v] = 2.0 * side.solver_l2();
        }
    }
    inverse_factor(&h).ok_or_else(|| {
        syn::Error::new(
            model.mode_span,
            "the condensed QP Hessian is not positive definite, so the minimiser is not \
             unique: give every input a weight (`input weight ...;`) or track enough \
             quantities (a linear penalty, such as an economic cost on an input, adds no \
             curvature)",
        )
    })
}

/// Rows of `L^-1` for `H = L L'` (Cholesky), or `None` when `H` is not positive definite.
fn inverse_factor(h: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
    let n = h.len();
    let l_inv = Matrix::from_fn(n, n, |i, j| h[i][j]).inverse_cholesky_factor()?;
    Some(
        (0..n)
            .map(|i| (0..n).map(|j| l_inv[(i, j)]).collect())
            .collect(),
    )
}
