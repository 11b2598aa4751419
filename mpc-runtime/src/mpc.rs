//! What every generated controller shares: the outcome types of `solve`, and the run-time
//! description of its problem that the generic path consumes.
//!
//! The problem a controller solves at each call (the conventions are fixed here, and both
//! the generated code and the witness follow them):
//!
//! ```text
//! minimise   sum_{k=1..Np} e_k' W e_k,  e_k = y_k - r_k                tracking
//!          + e_Np' Wf e_Np  (over the terminal quantities)               terminal
//!          + sum_{j=0..Nc-1} sum_i R_i (u_{j,i} - uref_i)^2              input, once per move
//!          + sum_{j=0..Nc-1} sum_i W_i (u_{j,i} - u_{j-1,i})^2           rate, u_{-1} = previous
//!          + sum_slacks  (l1 s + l2 s^2)                                  soft bounds
//!          + sum_{k=0..Np-1} phi_j(x_{k+1}, u_{m(k)}, p_k)                  penalties
//! subject to x_{k+1} = F(x_k, u_{m(k)}, p_k),  m(k) the block of stage k  move blocking
//!            hard input bounds on every move, hard increment bounds on u_j - u_{j-1}
//!            lo - s <= y_k <= hi + s,  s >= 0, k in K                    soft bounds
//!            lo <= y_k <= hi, k in K                                      hard bounds
//!            y_k = y(x_k, u_{m(k-1)}, p_{k-1})                            outputs
//! ```
//!
//! `K` is the bound's predicted states ([`Bound::stages`]): `1..=Np` unless the spec says
//! `stages a..b` or `terminal` (`x_Np` alone, a terminal set). `x_0` is the measurement, not a
//! decision: a soft bound written over it drops its (constant) term there, and a hard one may
//! not include it.
//!
//! A hard bound on a state or output is a row of the QP: a solve whose QP it makes
//! infeasible is `Err(Infeasible)`, the controller unchanged. Modes `ltv` and `rti` hold its
//! linearisation along the start moves' trajectory, which can be infeasible where the
//! nonlinear problem is not (or feasible where it is not); a caller that must keep going
//! falls back (its previous plan shifted, as the ASR loop does) or declares the bound soft
//! with a large weight. Mode `sqp` treats it as a nonlinear constraint: its line search
//! weighs the violation in an exact-penalty merit, and `Converged` holds it to `tol`.
//!
//! `W` and `Wf` are symmetric positive semidefinite matrices over their quantities
//! (diagonal for `diag(..)` or a number; see [`Weighted`]). `terminal lqr` makes `Wf = P -
//! C'QC` over every state, `P` the stabilising solution of the discrete algebraic Riccati
//! equation of the model linearised at an operating point ([`Description::terminal_lqr`]):
//! the cost of the infinite horizon after `Np` under the LQR feedback, exact for a linear
//! model with `Nc = Np` wherever no bound binds. The model `F` is the declared discrete map, an
//! explicit integration of the continuous one, or its exact zero-order hold
//! ([`Description::zero_order_hold`]).
//!
//! `p_k` is the scalar run-time parameters and stage `k`'s row of the values given per stage
//! ([`Description::stage_params`]); the outputs at `x_{k+1}` (tracked or bounded) see `p_k`
//! too. An output may use the inputs with the states (a power `f v`, a friction cone): like a
//! penalty it takes the input that makes its state (`u_{m(k)}` with `x_{k+1}`, so the applied
//! input is held with `x_1`), and it is bounded, never tracked. A penalty `phi_j` pairs each stage's input with the state it produces (`u_{m(k)}` with
//! `x_{k+1}`), so one of the states alone is taken at `x_1 .. x_Np` as before. One of the
//! inputs alone (an economic cost on an input) counts once per move, at its block's first
//! stage, as the input weights do, or at every stage with `per stage`
//! ([`Penalty::once_per_move`]). A penalty over a run-time array sums over its entries.
//!
//! Slacks are ordered bound by bound (in declaration order, one bound per quantity), then
//! side (lower, then upper, where the side exists), then stage `k` in `K` (one slack for
//! all of them with `per_horizon`, the same `s` in each stage's constraint). A linear model
//! (mode `qp`) is solved exactly; a nonlinear one (mode `ltv`) is linearised once per call
//! along the trajectory simulated from the current state with the previous plan moved on by
//! one stage and blocked again (with `control = Nc`, `[u0, u1, .., u_{Nc-1}]` becomes `[u1,
//! .., u_{Nc-1}, u_{Nc-1}]`; with longer blocks each move is the previous plan's input one
//! stage after its block's first), or the previous moves as they were ([`WarmStart`]). With multiple shooting ([`Shooting::Multiple`], modes `ltv` and
//! `rti`) the states `xbar_1 .. xbar_Np` it linearises at are the previous answer's
//! predicted states, shifted as its moves are: the QP's prediction is then `x_k = xbar_k +
//! o_k + S_k (U - ubar)` with the defects' drift `o_0 = 0`, `o_{k+1} = A_k o_k + d_k`, `d_k =
//! F(xbar_k, ubar_{m(k)}) - xbar_{k+1}`, every output and penalty taken in its linearisation
//! (or quadratic model) at `xbar`: the uncondensed QP with the defects in its dynamics rows,
//! condensed.

use crate::qp::QpStatus;

/// Each slack's quadratic weight, as a fraction of its l1 weight: small, so the l1 penalty
/// stays exact, and positive, so the QP Hessian stays positive definite.
pub const SOFT_L2_PER_L1: f64 = 1e-2;

/// How a solve that returned a usable answer ended: no more than what happened.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Status {
    /// The answer met the stopping test: for `sqp`, the scaled KKT residual at the answer is
    /// at most `tol` (with the multipliers of the QP at the answer, when that QP's step
    /// vanished); for `qp`, the QP of the linear model, which is the problem, was solved to
    /// its tolerance.
    Converged,
    /// One QP was solved and its answer taken whole (modes `ltv` and `rti`): one iteration
    /// towards the optimum, not tested for it. The step's `kkt_residual` is the residual of
    /// the linearisation point, which comes free; the controller's `answer_residual` gives
    /// the answer's, at the cost of a linearisation.
    OneIteration,
    /// The SQP solved its `max_iter` QPs without meeting the stopping test; the answer is its
    /// last iterate, `kkt_residual` its residual.
    MaxIterations,
    /// Two SQP iterations in a row took QP steps that vanished (to `tol` relative to the
    /// moves), the residual did not fall between them and is above `tol`: the iterate cannot
    /// be improved at working precision (acados' `MINSTEP`). The answer is that iterate,
    /// `kkt_residual` its residual: a `tol` below the problem's rounding asks for this.
    Stalled,
    /// An SQP iteration after the first could not solve its QP (see [`SolveError`] for why a
    /// QP fails); the answer is the last iterate, `kkt_residual` its residual.
    QpFailed,
    /// The (one) QP stopped at its own iteration cap: the moves satisfy the hard input
    /// bounds, increment rows may be violated by up to the step's `max_row_violation`.
    QpMaxIterations,
}

/// Which argument of `solve` was unusable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Argument {
    /// The measured state.
    State,
    /// The reference window or the input reference.
    Reference,
    /// The previous applied input.
    PreviousInput,
    /// A run-time parameter.
    Params,
}

/// Why `solve` gave no answer. The controller is unchanged by a failed call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SolveError {
    /// A NaN or infinity in an argument.
    NonFinite(Argument),
    /// The model produced a NaN or infinity along the predicted trajectory (e.g. `sqrt` of
    /// a negative number, or a state that diverges over the horizon).
    ModelNonFinite,
    /// The hard constraints contradict each other (e.g. increment bounds that exclude the
    /// input box from the previous input, or a run-time lower bound above its upper bound).
    Infeasible,
    /// The QP's Hessian is not numerically positive definite (a weight too small for the
    /// problem to have a unique minimiser).
    NotConvex,
    /// The QP data became non-finite (overflow in the condensing).
    QpNonFinite,
    /// The QP's answer was swamped by rounding: the arguments are scaled far beyond the
    /// problem's (say a state of 1e300 against unit bounds).
    Inaccurate,
    /// A slice given to [`Controller`] has the wrong length.
    Dimensions,
}

impl SolveError {
    /// The error for a failed QP status (`None` for a usable one).
    pub fn from_qp(status: QpStatus) -> Option<SolveError> {
        match status {
            QpStatus::Solved | QpStatus::MaxIterations => None,
            QpStatus::Infeasible => Some(SolveError::Infeasible),
            QpStatus::NotConvex => Some(SolveError::NotConvex),
            QpStatus::NonFinite => Some(SolveError::QpNonFinite),
            QpStatus::Inaccurate => Some(SolveError::Inaccurate),
        }
    }
}

impl core::error::Error for SolveError {}

impl core::fmt::Display for SolveError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SolveError::NonFinite(a) => write!(f, "non-finite value in the {a:?} argument"),
            SolveError::ModelNonFinite => {
                write!(f, "the model is non-finite along the predicted trajectory")
            }
            SolveError::Infeasible => write!(f, "the hard constraints contradict each other"),
            SolveError::NotConvex => write!(f, "the QP Hessian is not positive definite"),
            SolveError::QpNonFinite => write!(f, "the condensed QP is non-finite"),
            SolveError::Inaccurate => {
                write!(
                    f,
                    "the QP's answer is swamped by rounding (badly scaled arguments)"
                )
            }
            SolveError::Dimensions => write!(f, "a slice has the wrong length"),
        }
    }
}

/// A quantity a cost term or a bound applies to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quantity {
    /// State `k`.
    State(usize),
    /// Declared output `k` (a function of the states and run-time parameters).
    Output(usize),
    /// Input `k`, on every move.
    Input(usize),
    /// The increment of input `k`: against the previous applied input, then between moves.
    InputRate(usize),
    /// The increment of input `k` between consecutive moves only (`between moves`): the
    /// first move is free of the previous input.
    MoveRate(usize),
}

/// A bound's value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Limit {
    /// Absent (infinite).
    None,
    /// A literal.
    Constant(f64),
    /// Scalar run-time parameter `index`, negated if `negated`.
    Runtime {
        /// Which run-time parameter.
        index: usize,
        /// Written `-name`.
        negated: bool,
    },
}

impl Limit {
    /// The value for the given run-time parameters; `None` when absent.
    pub fn value(&self, params: &[f64]) -> Option<f64> {
        match *self {
            Limit::None => None,
            Limit::Constant(v) => Some(v),
            Limit::Runtime { index, negated } => {
                let v = params[index];
                Some(if negated { -v } else { v })
            }
        }
    }
}

/// A bound on one quantity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bound {
    /// What is bounded.
    pub quantity: Quantity,
    /// Lower limit.
    pub lower: Limit,
    /// Upper limit.
    pub upper: Limit,
    /// The weights of its slacks, for a soft bound; `None` for a hard one.
    pub soft: Option<Soft>,
    /// The predicted states a bound on states or outputs holds at (`stages a..b`,
    /// `terminal`); every one, `1..=Np`, unless the spec says otherwise. Input and increment
    /// bounds hold at every move and carry `1..=Np`.
    pub stages: Stages,
}

/// A soft bound's weights: `l1 s + l2 s^2` per slack `s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Soft {
    /// The l1 weight (positive): the exact penalty, whose optimum keeps the bound wherever
    /// its multiplier would be at most this.
    pub l1: f64,
    /// The l2 weight (`soft(w)`: [`SOFT_L2_PER_L1`] times `l1`; `soft(w, l2 = v)`: `v`, 0
    /// the pure exact penalty).
    pub l2: f64,
    /// `soft(w, per_horizon)`: one slack per side for all the stages the bound holds at
    /// (the weight on the worst violation), rather than one per side and stage.
    pub per_horizon: bool,
}

impl Soft {
    /// The slacks of one side holding at `stages` predicted states.
    pub const fn slacks(&self, stages: usize) -> usize {
        if self.per_horizon { 1 } else { stages }
    }
}

/// The predicted states `x_first ..= x_last` a bound holds at, within `1..=Np` (`x_0` is the
/// measurement, not a decision).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stages {
    /// The first predicted state, at least 1.
    pub first: usize,
    /// The last, at most `Np`.
    pub last: usize,
}

impl Stages {
    /// Every predicted state of a horizon `np`.
    pub const fn all(np: usize) -> Stages {
        Stages { first: 1, last: np }
    }

    /// Whether it holds at `x_k`.
    pub const fn contains(&self, k: usize) -> bool {
        self.first <= k && k <= self.last
    }

    /// How many predicted states it holds at.
    pub const fn count(&self) -> usize {
        self.last + 1 - self.first
    }
}

/// An entry of a tracking term's weight matrix: `weight * (y_left - r_left) * (y_right -
/// r_right)`. A diagonal weight is an entry with `left == right`; a full matrix lists its
/// diagonal and each nonzero entry off it, both `(a, b)` and `(b, a)`.
pub type Weighted = (Quantity, Quantity, f64);

/// A stage penalty: the run-time array it sums over, and the stages it is taken at.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Penalty {
    /// The run-time array it sums over (its index in [`Description::arrays`]), if any.
    pub array: Option<usize>,
    /// A function of the inputs alone, taken once per move (at each block's first stage)
    /// rather than at every stage.
    pub once_per_move: bool,
}

/// Where the LQR terminal cost is linearised: the model's Jacobians and the tracked
/// quantities' gradients are taken there (for a linear model, anywhere: zeros).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OperatingPoint {
    /// The states.
    pub state: &'static [f64],
    /// The inputs.
    pub input: &'static [f64],
}

/// Where a solve of a nonlinear model starts (its nominal moves: the linearisation point of
/// modes `ltv` and `rti`, the first iterate of `sqp`) from the previous solve's moves.
///
/// Shifting suits a horizon whose moves each cover one stage: the previous plan's tail is
/// the new plan's head. A blocked horizon (`control` well below `prediction`, the last move
/// held to the end) is not time-consistent: its first move is a one-stage correction and its
/// last the long-run rate, and the optimum moves little between calls in that shape. On the
/// ASR re-planner (`control = 2`, `prediction = 15`), the benchmark's 600 solves land on
/// average 0.0073 rad/s (sum over both moves) from the previous moves as they were, and
/// 0.17 rad/s from them shifted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WarmStart {
    /// The previous plan moved on by one stage and blocked again, the last move held (the
    /// default; see [`WarmStart::apply`]).
    Shift,
    /// The previous moves as they were.
    Previous,
}

/// The block of `blocks` (stage counts, in order) that holds stage `k`: the last past their
/// end.
fn block_holding(blocks: &[usize], k: usize) -> usize {
    let mut end = 0;
    for (j, len) in blocks.iter().enumerate() {
        end += len;
        if k < end {
            return j;
        }
    }
    blocks.len().saturating_sub(1)
}

impl WarmStart {
    /// Turns the previous answer's moves, held `blocks[j]` stages each, into the moves the
    /// next solve starts from, in place. `Shift` moves the plan on by one stage and blocks it
    /// again: each move becomes the previous plan's input one stage after its block's first
    /// (the move held there), the last move held. Where every block but the last is one
    /// stage (`control = Nc`) that is the moves shifted by one; with longer blocks a move
    /// shifted whole would jump its block's length ahead of the stage the plan moved on.
    pub fn apply<U: Clone>(self, moves: &mut [U], blocks: &[usize]) {
        if self == WarmStart::Shift {
            for (j, from) in shift_sources(blocks, moves.len()).enumerate() {
                moves[j] = moves[from].clone();
            }
        }
    }
}

/// Under [`WarmStart::Shift`], for each of `moves` moves in order, the previous plan's move
/// it becomes: the one whose block holds the stage after its block's first (the last past
/// the horizon), never one before it, so a copy in order reads no move it has overwritten.
pub(crate) fn shift_sources(blocks: &[usize], moves: usize) -> impl Iterator<Item = usize> + '_ {
    (0..moves).scan(0, move |first, j| {
        let from = block_holding(blocks, *first + 1).clamp(j, moves - 1);
        *first += blocks.get(j).copied().unwrap_or(1);
        Some(from)
    })
}

/// Where the states a one-QP solve linearises at come from.
///
/// Single shooting linearises along the trajectory the start moves simulate from the
/// measured state: for an unstable plant that trajectory runs away over a long horizon, and
/// the QP's model with it. Multiple shooting linearises at states of their own, the previous
/// answer's predicted states shifted with its moves, where the defects `F(xbar_k, ubar_k) -
/// xbar_{k+1}` need not vanish: the QP closes them (they enter its prediction as offsets),
/// and its variables stay the moves and slacks. Its next states are the QP's own prediction
/// `xbar + offsets + S (U - ubar)`, not a simulation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shooting {
    /// The states simulated along the start moves (no defects).
    Single,
    /// The states kept from the previous answer (the first solve, and the first after a
    /// reset or after the start moves are set, simulates).
    Multiple,
}

/// The Hessian of an SQP's QPs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Hessian {
    /// Gauss-Newton for the squares, clipped Hessians for the penalties (the default).
    GaussNewton,
    /// The exact Hessian of the objective in the moves (the model's curvature too), its
    /// eigenvalues floored so the QP stays convex.
    Exact,
}

/// The solver mode, with the settings that belong to it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mode {
    /// One QP, for a linear model.
    Qp,
    /// One QP linearised along the trajectory of the start moves.
    Ltv {
        /// Where the start moves come from.
        warm_start: WarmStart,
        /// Where the linearisation's states come from.
        shooting: Shooting,
    },
    /// One real-time iteration per call.
    Rti {
        /// Where the start moves come from.
        warm_start: WarmStart,
        /// Where the linearisation's states come from.
        shooting: Shooting,
    },
    /// Sequential quadratic programming.
    Sqp {
        /// Iteration cap.
        max_iter: usize,
        /// Scaled KKT tolerance.
        tol: f64,
        /// The QPs' Hessian.
        hessian: Hessian,
        /// Where the first iterate comes from.
        warm_start: WarmStart,
        /// Where the linearisations' states come from.
        shooting: Shooting,
    },
}

impl Mode {
    /// How the next solve's start is taken from an answer's moves: a linear model's solve
    /// does not use its start, which shifts as the default does.
    pub const fn warm_start(&self) -> WarmStart {
        match *self {
            Mode::Qp => WarmStart::Shift,
            Mode::Ltv { warm_start, .. }
            | Mode::Rti { warm_start, .. }
            | Mode::Sqp { warm_start, .. } => warm_start,
        }
    }

    /// Where the linearisation's states come from: single shooting but for `ltv`, `rti` and
    /// `sqp` declared `shooting = multiple`.
    pub const fn shooting(&self) -> Shooting {
        match *self {
            Mode::Ltv { shooting, .. }
            | Mode::Rti { shooting, .. }
            | Mode::Sqp { shooting, .. } => shooting,
            Mode::Qp => Shooting::Single,
        }
    }

    /// Whether the QPs take the exact Hessian (`sqp(hessian = exact)`).
    pub const fn exact_hessian(&self) -> bool {
        matches!(
            self,
            Mode::Sqp {
                hessian: Hessian::Exact,
                ..
            }
        )
    }
}

/// Everything about a controller's problem except its equations, which come through
/// [`Model`]: what the generic path needs to build and solve the same problem its own way.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Description {
    /// The controller's name.
    pub name: &'static str,
    /// State names, in order.
    pub states: &'static [&'static str],
    /// Input names, in order.
    pub inputs: &'static [&'static str],
    /// Scalar run-time parameter names, in order.
    pub params: &'static [&'static str],
    /// The names of the run-time values given per stage (`runtime { d per stage }`), in
    /// order: stage `k`'s model (its step, and the outputs and penalties at the state it
    /// makes) takes the `k`-th of each after the scalars.
    pub stage_params: &'static [&'static str],
    /// Output names, in order.
    pub outputs: &'static [&'static str],
    /// Prediction horizon `Np`.
    pub prediction: usize,
    /// Control moves `Nc`.
    pub control: usize,
    /// The stages each move is held, in order, summing to `Np`: `control = Nc` holds `Nc - 1`
    /// moves one stage each and the last to the end, `control = [1, 1, 2, 4]` says them.
    pub blocks: &'static [usize],
    /// The quantities with a reference column, in the column order of the reference window.
    pub reference: &'static [Quantity],
    /// Stage tracking terms (stages `1..Np`).
    pub track: &'static [Weighted],
    /// Terminal terms (stage `Np`, in addition).
    pub terminal: &'static [Weighted],
    /// `terminal lqr`: the terminal term is `(x_Np - r)' (P - C'QC) (x_Np - r)` over every
    /// state (`r` their reference columns), `P` the stabilising solution of the discrete
    /// algebraic Riccati equation of `(A, B, C'QC, R)` at this point: `A`, `B` the discrete
    /// model's Jacobians, `C` the tracked quantities' gradients, `Q` the `track` weights, `R`
    /// the `input` weights. [`Description::terminal`] is empty then.
    pub terminal_lqr: Option<OperatingPoint>,
    /// `feedback lqr`: a pre-stabilising feedback, linearised at this point. Stage `k`
    /// applies `u_k = K (x_k - x*) + v_{m(k)}`, the moves `v` the corrections to the feedback,
    /// held over their blocks while the feedback keeps acting on each stage's state. `K =
    /// -(R + B'PB)^-1 B'PA` is the LQR gain of the discretised model at the point, `P` the
    /// stabilising solution of the Riccati equation of `(A, B, C'QC, R)` (as for
    /// [`Description::terminal_lqr`]), so `A + BK` is stable and the predicted states do
    /// not grow with an unstable mode over a held move. The input bounds hold on `u_k` at
    /// every stage (rows in the states and moves), and the input weights weigh the moves.
    pub feedback: Option<OperatingPoint>,
    /// The sample time, when the discrete model is the exact zero-order hold of the linear
    /// continuous one ([`Model::derivative_into`]).
    pub zero_order_hold: Option<f64>,
    /// Input weights, one per input (applied once per move), against the input reference.
    pub input_weight: &'static [f64],
    /// `input weight .. per stage`: each move's input term times its block's length.
    pub input_per_stage: bool,
    /// Increment weights, one per input.
    pub input_rate_weight: &'static [f64],
    /// `input_rate weight .. between moves`: no increment term against the previous input.
    pub input_rate_between_moves: bool,
    /// Bounds, in declaration order.
    pub bounds: &'static [Bound],
    /// Stage penalties, in declaration order.
    pub penalties: &'static [Penalty],
    /// Run-time arrays: name, capacity, field names.
    pub arrays: &'static [(&'static str, usize, &'static [&'static str])],
    /// The solver mode and its settings.
    pub mode: Mode,
}

impl Description {
    /// The move stage `k` applies (stage `k` produces `x_{k+1}`, `k = 0..Np-1`).
    pub fn move_of(&self, k: usize) -> usize {
        block_holding(self.blocks, k)
    }

    /// The first stage of move `j`.
    pub fn first_stage(&self, j: usize) -> usize {
        self.blocks[..j].iter().sum()
    }

    /// Whether penalty `j` is taken at stage `k` (at `(x_{k+1}, u_{m(k)})`).
    pub fn penalty_at(&self, j: usize, k: usize) -> bool {
        !self.penalties[j].once_per_move || k == self.first_stage(self.move_of(k))
    }

    /// The weight of input `i`'s term at move `j`: its input weight, times the block's length
    /// for `per stage`.
    pub fn move_input_weight(&self, j: usize, i: usize) -> f64 {
        let length = if self.input_per_stage {
            self.blocks[j]
        } else {
            1
        };
        self.input_weight[i] * length as f64
    }

    /// The column of `q` in the reference window.
    pub fn reference_column(&self, q: Quantity) -> Option<usize> {
        self.reference.iter().position(|r| *r == q)
    }

    /// The number of flat run-time parameters: the scalars and a row per stage.
    pub fn flat_params(&self) -> usize {
        self.params.len() + self.prediction * self.stage_params.len()
    }

    /// The number of slacks: per soft bound and existing side, one per stage it holds at
    /// (or one, `per_horizon`).
    pub fn slacks(&self) -> usize {
        self.bounds
            .iter()
            .filter_map(|b| b.soft.map(|soft| (b, soft)))
            .map(|(b, soft)| {
                (usize::from(b.lower != Limit::None) + usize::from(b.upper != Limit::None))
                    * soft.slacks(b.stages.count())
            })
            .sum()
    }
}

/// A controller's equations, generic over the number type, for the generic path: slices of
/// the declared lengths (a wrong length panics; the generated `solve` never calls these).
pub trait Model {
    /// The rest of the problem.
    const DESCRIPTION: Description;
    /// The discrete model over one sample: `next = F(x, u, p)`.
    fn step_into<S: crate::Scalar>(x: &[S], u: &[S], p: &[S], next: &mut [S]);
    /// The declared outputs at `x`, with `u` the input that makes `x`.
    fn outputs_into<S: crate::Scalar>(x: &[S], u: &[S], p: &[S], y: &mut [S]);
    /// Penalty `j` at `(x, u)` for one entry of its array (`entry` empty for a penalty
    /// without).
    fn penalty<S: crate::Scalar>(j: usize, x: &[S], u: &[S], p: &[S], entry: &[S]) -> S;
    /// The continuous dynamics `dx = f(x, u, p)` of a model discretised by zero-order hold
    /// ([`Description::zero_order_hold`]), from which the generic path holds the model over
    /// the sample its own way. Other models do not define it, and it fills `dx` with NaN.
    fn derivative_into<S: crate::Scalar>(x: &[S], u: &[S], p: &[S], dx: &mut [S]) {
        let _ = (x, u, p);
        dx.fill(S::constant(f64::NAN));
    }
}

/// The arguments of one solve as flat slices (see [`Controller`]).
#[derive(Clone, Copy, Debug)]
pub struct Arguments<'a, T> {
    /// The measured state (`STATES` values).
    pub state: &'a [T],
    /// The reference window, row by row (`HORIZON` rows of `REFERENCE` values).
    pub track: &'a [T],
    /// The input reference (`INPUTS` values).
    pub input_reference: &'a [T],
    /// The input applied before this step (`INPUTS` values).
    pub previous_input: &'a [T],
    /// The scalar run-time parameters (`PARAMS` values), then the values per stage, stage by
    /// stage (`HORIZON` rows of `STAGE_PARAMS` values).
    pub params: &'a [T],
    /// Per run-time array, the entries in use, their fields one after the other.
    pub arrays: &'a [&'a [T]],
}

/// What a solve reports besides its decision vector (see the generated `Step`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outcome<T> {
    /// How it ended.
    pub status: Status,
    /// Linearisations solved as QPs.
    pub iterations: usize,
    /// QP working-set changes.
    pub qp_iterations: usize,
    /// The scaled KKT residual.
    pub kkt_residual: T,
    /// The objective of the returned moves.
    pub objective: T,
    /// The last line-search step.
    pub step_length: T,
}

/// A record of `N` named values (a controller's state, input or array entry), as arrays in
/// declaration order.
pub trait Record<T, const N: usize>: Copy {
    /// The values in declaration order.
    fn to_array(&self) -> [T; N];
    /// The record of values in declaration order.
    fn from_array(values: [T; N]) -> Self;
}

/// The answer of a generated controller's `solve` (each controller names its own as
/// `{Controller}Step`: its input record `I`, its predicted states `S` (`[State; Np]`), its
/// `NC` moves and its `NSL` slacks). The runtime's driver answers in arrays (`I = [T; NU]`,
/// `S = [[T; NS]; NP]`) before the records are put in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step<T, I, S, const NC: usize, const NSL: usize> {
    /// The input to apply now: the first move.
    pub input: I,
    /// All moves; the last is held to the end of the horizon.
    pub moves: [I; NC],
    /// The predicted states `x_1 .. x_Np`: the model simulated under the moves.
    pub states: S,
    /// The slacks of the soft bounds (bound, side, then stage order).
    pub slacks: [T; NSL],
    /// The objective of the returned moves (the model simulated).
    pub objective: T,
    /// Linearisations solved as QPs: SQP iterations (1 in the other modes).
    pub iterations: usize,
    /// QP working-set changes, over all iterations.
    pub qp_iterations: usize,
    /// The scaled KKT residual: at the returned moves for `sqp`, at the linearisation point
    /// for the one-iteration modes.
    pub kkt_residual: T,
    /// The last line-search step (1 for a full step, and in the modes without one).
    pub step_length: T,
    /// How the solve ended.
    pub status: Status,
    /// The largest violation of an increment row (0 when converged).
    pub max_row_violation: T,
    /// How far the QP's moves lay outside the hard input bounds before they were put onto
    /// them (at most the QP's tolerance): the raw solver output's violation, since nothing
    /// else moves the inputs.
    pub bound_projection: T,
    /// Arithmetic operations of this solve: the generated part counted in the macro for each
    /// pass the solve made (linearisations, adjoint gradients, objectives; a penalty over an
    /// array for one entry), the QP solver's part estimated from its iterations.
    pub operations: usize,
}

/// A generated controller seen through flat slices, for code that works with any
/// controller (the tests against the witness, benchmarks, closed loops). Each generated
/// controller implements it by converting to its typed records and calling its `solve`.
pub trait Controller<T> {
    /// Solves one step and writes the decision vector (the moves, then the slacks) into
    /// `decision` (`QP_VARIABLES` values). A wrong length is `Err(Dimensions)`.
    fn solve_flat(
        &mut self,
        args: &Arguments<'_, T>,
        decision: &mut [T],
    ) -> Result<Outcome<T>, SolveError>;
    /// The input the last successful solve applies now (its `Step::input`: the first move,
    /// or under `feedback` the feedback's input with it; zeros before any solve), into
    /// `input` (`INPUTS` values; else `Err(Dimensions)`).
    fn input_flat(&self, input: &mut [T]) -> Result<(), SolveError>;
    /// Sets the moves the next solve starts from (`MOVES` moves of `INPUTS` values, flat).
    fn set_moves_flat(&mut self, moves: &[T]) -> Result<(), SolveError>;
    /// Sets the states `x_1 .. x_Np` the next solve linearises at (`Np` states, flat), for
    /// a controller of multiple shooting, after the moves. A controller of single shooting
    /// keeps no states: `Err(Dimensions)` for any slice.
    fn set_states_flat(&mut self, states: &[T]) -> Result<(), SolveError> {
        let _ = states;
        Err(SolveError::Dimensions)
    }
    /// Forgets the previous solution.
    fn reset(&mut self);
}

/// A fixed-capacity list with an active count: a run-time array parameter (e.g. the
/// obstacles), of which the first `len` entries are in use.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Slots<T, const N: usize> {
    items: [T; N],
    len: usize,
}

impl<T: Copy + Default, const N: usize> Default for Slots<T, N> {
    fn default() -> Self {
        Self {
            items: [T::default(); N],
            len: 0,
        }
    }
}

impl<T: Copy + Default, const N: usize> Slots<T, N> {
    /// The capacity.
    pub const CAPACITY: usize = N;

    /// How many entries fit ([`Slots::CAPACITY`], read off a value).
    pub fn capacity(&self) -> usize {
        N
    }

    /// The first `min(len, N)` entries of `items` in use.
    pub fn from_slice(items: &[T]) -> Self {
        let mut s = Self::default();
        for x in items.iter().take(N) {
            s.items[s.len] = *x;
            s.len += 1;
        }
        s
    }

    /// Appends `x`; `Err(x)` when full.
    pub fn push(&mut self, x: T) -> Result<(), T> {
        if self.len == N {
            return Err(x);
        }
        self.items[self.len] = x;
        self.len += 1;
        Ok(())
    }

    /// Empties the list.
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// The entries in use.
    pub fn as_slice(&self) -> &[T] {
        &self.items[..self.len]
    }

    /// How many entries are in use.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no entry is in use.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

#[cfg(test)]
mod tests {
    use super::WarmStart;

    /// The shifted plan, blocked again: the moves shifted by one where each block but the
    /// last is one stage; a move held over the stage the plan moves on to where blocks are
    /// longer; the previous moves kept where every block is longer than a stage.
    #[test]
    fn the_shift_moves_the_plan_one_stage_on() {
        let shifted = |mut moves: [u8; 4], blocks: &[usize]| {
            WarmStart::Shift.apply(&mut moves, blocks);
            moves
        };
        assert_eq!(shifted([0, 1, 2, 3], &[1, 1, 1, 12]), [1, 2, 3, 3]);
        assert_eq!(shifted([0, 1, 2, 3], &[1, 1, 1, 1]), [1, 2, 3, 3]);
        assert_eq!(shifted([0, 1, 2, 3], &[1, 2, 4, 8]), [1, 1, 2, 3]);
        assert_eq!(shifted([0, 1, 2, 3], &[5, 5, 5, 5]), [0, 1, 2, 3]);
        assert_eq!(shifted([0, 1, 2, 3], &[2, 1, 1, 4]), [0, 2, 3, 3]);
        let mut kept = [0, 1, 2, 3];
        WarmStart::Previous.apply(&mut kept, &[1, 2, 4, 8]);
        assert_eq!(kept, [0, 1, 2, 3]);
    }

    /// The working set moves on with the plan: the moves' bounds as the moves (two inputs,
    /// blocks `[1, 2, 4]`), each run's rows and own slacks by one stage with the last kept,
    /// a run without slacks its rows only, a row outside every run unchanged.
    #[test]
    fn the_working_set_moves_on_with_the_plan() {
        use crate::qp::{ActiveSet, Side, StageRun};
        use Side::{Inactive as O, Lower as L, Upper as U};
        // Variables: 3 moves of 2 inputs, then 3 slacks; rows: a soft run of 3 (its
        // slacks 6..9), a hard run of 2, a row of its own.
        let mut set = ActiveSet::<9, 6> {
            bounds: [U, O, O, L, L, O, O, L, O],
            rows: [O, U, L, L, O, U],
        };
        let runs = [
            StageRun {
                row: 0,
                count: 3,
                slack: Some(6),
            },
            StageRun {
                row: 3,
                count: 2,
                slack: None,
            },
        ];
        set.shift(2, &[1, 2, 4], &runs);
        assert_eq!(set.bounds, [O, L, O, L, L, O, L, O, O]);
        assert_eq!(set.rows, [U, L, L, O, O, U]);
    }
}
