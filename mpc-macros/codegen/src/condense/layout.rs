//! The condensed QP's dimensions and index maps: which quantities are observed, the
//! reference window's columns, the weighted terms, the soft sides and the bounds.

use mpc_runtime::mpc::{Limit, Quantity};

use crate::model::Model;

/// One side of a bound on a state or output: a row per stage it holds at, and for a soft
/// bound a slack per row.
#[derive(Clone, Copy, Debug)]
pub struct SoftSide {
    /// Index into the observed quantities; for a side of an applied input, the input's.
    pub observed: usize,
    /// A bound on the input stage `k` applies under `feedback`, `u_k = K (x_k - x*) +
    /// v_{m(k)}` (its row at stage `k` is taken at the state the stage starts from, not the
    /// one it makes).
    pub applied: bool,
    /// The upper side (else the lower).
    pub upper: bool,
    /// The limit.
    pub limit: Limit,
    /// The slack's l1 weight (0 for a hard side, which has none).
    pub weight: f64,
    /// Its l2 weight (0 for a hard side, and for the pure exact penalty).
    pub l2: f64,
    /// One slack for all its rows (`per_horizon`), else one per row.
    pub per_horizon: bool,
    /// The first stage `k` it holds at (stage `k` makes `x_{k+1}`).
    pub first: usize,
    /// The last.
    pub last: usize,
}

impl SoftSide {
    /// The l2 weight the QP solver sees: its own, or for the pure exact penalty the default
    /// one (a regularisation the driver's refinement takes out of the answer).
    pub fn solver_l2(&self) -> f64 {
        if self.l2 > 0.0 {
            self.l2
        } else {
            self.weight * mpc_runtime::mpc::SOFT_L2_PER_L1
        }
    }

    /// Its rows: one per stage it holds at.
    pub fn rows(&self) -> usize {
        self.last + 1 - self.first
    }

    /// Its slacks: one per row, or one (`per_horizon`); none for a hard side.
    pub fn slacks(&self) -> usize {
        match (self.weight > 0.0, self.per_horizon) {
            (false, _) => 0,
            (true, true) => 1,
            (true, false) => self.rows(),
        }
    }

    /// Whether it holds at stage `k`.
    pub fn holds_at(&self, k: usize) -> bool {
        self.first <= k && k <= self.last
    }

    /// Where a loop's `k` runs over `stages`: `None` when the side holds at none of them,
    /// else the test that it holds at `k` (`k` at least, `k` at most), each part only where
    /// it excludes some of `stages`.
    pub fn guard(&self, stages: std::ops::Range<usize>) -> Option<StageGuard> {
        if self.first.max(stages.start) >= (self.last + 1).min(stages.end) {
            return None;
        }
        Some((
            (self.first > stages.start).then_some(self.first),
            (self.last + 1 < stages.end).then_some(self.last),
        ))
    }
}

/// The test of a loop's stage `k`: at least, at most (see [`SoftSide::guard`]).
pub type StageGuard = (Option<usize>, Option<usize>);

/// A tracked quantity's residual `y - r`: the quantity and its reference column.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Residual {
    /// Index into the observed quantities.
    pub observed: usize,
    /// Column of the reference window.
    pub column: usize,
}

/// One entry of a tracking term's weight matrix: `weight * left * right`. A diagonal
/// weight is one term with `left == right`; a full matrix contributes each nonzero entry
/// off the diagonal, both `(a, b)` and `(b, a)`.
#[derive(Clone, Copy, Debug)]
pub struct Term {
    /// The residual of the entry's row.
    pub left: Residual,
    /// The residual of its column.
    pub right: Residual,
    /// Weight.
    pub weight: f64,
}

/// Dimensions and index maps of the condensed QP.
#[derive(Clone, Debug)]
pub struct Layout {
    /// States.
    pub ns: usize,
    /// Inputs.
    pub nu: usize,
    /// Moves.
    pub nc: usize,
    /// Prediction horizon.
    pub np: usize,
    /// The move each stage applies (stage `k` produces `x_{k+1}`).
    pub stage_move: Vec<usize>,
    /// Move variables, `nu * nc`.
    pub nuc: usize,
    /// The states and outputs the cost and the soft bounds look at, in first-use order.
    pub observed: Vec<Quantity>,
    /// The reference window's columns (tracked and terminal quantities).
    pub reference: Vec<Quantity>,
    /// Stage tracking terms.
    pub track: Vec<Term>,
    /// Terminal terms.
    pub terminal: Vec<Term>,
    /// Input weights.
    pub input_weight: Vec<f64>,
    /// The stages each move is held, for `per stage` input weights (all 1 otherwise).
    pub input_weight_scale: Vec<f64>,
    /// Increment weights.
    pub rate_weight: Vec<f64>,
    /// Whether the first increment term is against the previous input.
    pub rate_from_previous: bool,
    /// The soft sides, in slack order.
    pub soft: Vec<SoftSide>,
    /// The hard sides of the bounds on states and outputs, whose rows follow the soft ones.
    pub hard: Vec<SoftSide>,
    /// Increment bounds: input, lower, upper, and whether the first is against the previous
    /// input (else between moves only).
    pub rate: Vec<(usize, Limit, Limit, bool)>,
    /// Input bounds: input, lower, upper (none under `feedback`, whose input bounds are rows).
    pub input_bounds: Vec<(usize, Limit, Limit)>,
    /// The exact Hessian (`sqp(hessian = exact)`): the stages carry second-order
    /// sensitivities and the model's curvature.
    pub exact_hessian: bool,
    /// Multiple shooting (`shooting = multiple`): the stages carry the defects' drift.
    pub multiple_shooting: bool,
    /// `feedback`: the gain `K` (`inputs x states`) and the operating point's states; the
    /// input bounds are then rows (hard sides of applied inputs), the moves unbounded.
    pub feedback: Option<(Vec<Vec<f64>>, Vec<f64>)>,
}

impl Layout {
    /// The layout of a validated model.
    pub fn new(model: &Model) -> Layout {
        let mut observed: Vec<Quantity> = Vec::new();
        let mut observe = |q: Quantity| match observed.iter().position(|o| *o == q) {
            Some(k) => k,
            None => {
                observed.push(q);
                observed.len() - 1
            }
        };
        let mut reference: Vec<Quantity> = Vec::new();
        let mut terms = |tracking: &Option<crate::model::Tracking>,
                         observe: &mut dyn FnMut(Quantity) -> usize| {
            let Some(t) = tracking else {
                return Vec::new();
            };
            let residuals: Vec<Residual> = t
                .targets
                .iter()
                .map(|q| {
                    let column = match reference.iter().position(|r| r == q) {
                        Some(c) => c,
                        None => {
                            reference.push(*q);
                            reference.len() - 1
                        }
                    };
                    Residual {
                        observed: observe(*q),
                        column,
                    }
                })
                .collect();
            let mut out = Vec::new();
            for (a, left) in residuals.iter().enumerate() {
                for (b, right) in residuals.iter().enumerate() {
                    let weight = t.weights[a][b];
                    if a == b || weight != 0.0 {
                        out.push(Term {
                            left: *left,
                            right: *right,
                            weight,
                        });
                    }
                }
            }
            out
        };
        let track = terms(&model.cost.track, &mut observe);
        let terminal = terms(&model.cost.terminal, &mut observe);
        let (mut soft, mut hard) = (Vec::new(), Vec::new());
        let mut rate = Vec::new();
        let mut input_bounds = Vec::new();
        for b in &model.bounds {
            match b.quantity {
                Quantity::State(_) | Quantity::Output(_) => {
                    let o = observe(b.quantity);
                    let (weight, l2, per_horizon) = b
                        .soft
                        .map_or((0.0, 0.0, false), |s| (s.l1, s.l2, s.per_horizon));
                    let sides = if b.soft.is_some() {
                        &mut soft
                    } else {
                        &mut hard
                    };
                    for (upper, limit) in [(false, b.lower), (true, b.upper)] {
                        if limit != Limit::None {
                            sides.push(SoftSide {
                                observed: o,
                                applied: false,
                                upper,
                                limit,
                                weight,
                                l2,
                                per_horizon,
                                first: b.stages.first - 1,
                                last: b.stages.last - 1,
                            });
                        }
                    }
                }
                Quantity::Input(i) if model.feedback.is_some() => {
                    for (upper, limit) in [(false, b.lower), (true, b.upper)] {
                        if limit != Limit::None {
                            hard.push(SoftSide {
                                observed: i,
                                applied: true,
                                upper,
                                limit,
                                weight: 0.0,
                                l2: 0.0,
                                per_horizon: false,
                                first: 0,
                                last: model.prediction - 1,
                            });
                        }
                    }
                }
                Quantity::Input(i) => input_bounds.push((i, b.lower, b.upper)),
                Quantity::InputRate(i) => rate.push((i, b.lower, b.upper, true)),
                Quantity::MoveRate(i) => rate.push((i, b.lower, b.upper, false)),
            }
        }
        let nu = model.inputs.len();
        Layout {
            ns: model.states.len(),
            nu,
            nc: model.control,
            stage_move: model
                .blocks
                .iter()
                .enumerate()
                .flat_map(|(j, len)| std::iter::repeat_n(j, *len))
                .collect(),
            np: model.prediction,
            nuc: nu * model.control,
            observed,
            reference,
            track,
            terminal,
            input_weight: model.cost.input.clone().unwrap_or_else(|| vec![0.0; nu]),
            input_weight_scale: model
                .blocks
                .iter()
                .map(|len| {
                    if model.cost.input_per_stage {
                        *len as f64
                    } else {
                        1.0
                    }
                })
                .collect(),
            rate_from_previous: !model.cost.rate_between_moves,
            rate_weight: model
                .cost
                .input_rate
                .clone()
                .unwrap_or_else(|| vec![0.0; nu]),
            soft,
            hard,
            rate,
            input_bounds,
            exact_hessian: model.mode.exact_hessian(),
            multiple_shooting: model.mode.shooting() == mpc_runtime::mpc::Shooting::Multiple,
            feedback: (model.feedback.as_ref()).map(|f| (f.gain.clone(), f.point.state.clone())),
        }
    }

    /// Entries of a packed lower triangle over the moves.
    pub fn move_pairs(&self) -> usize {
        self.nuc * (self.nuc + 1) / 2
    }

    /// Slack variables: per soft side one per stage it holds at, or one (`per_horizon`).
    pub fn slacks(&self) -> usize {
        self.soft.iter().map(SoftSide::slacks).sum()
    }

    /// The soft sides' rows.
    pub fn soft_rows(&self) -> usize {
        self.soft.iter().map(SoftSide::rows).sum()
    }

    /// The first slack variable of soft side `s`, counted from the first slack.
    pub fn slack_base(&self, s: usize) -> usize {
        self.soft[..s].iter().map(SoftSide::slacks).sum()
    }

    /// Whether a soft side has one slack for all its rows.
    pub fn shares_slacks(&self) -> bool {
        self.soft.iter().any(|s| s.per_horizon)
    }

    /// The rows of the hard bounds on states and outputs.
    pub fn hard_rows(&self) -> usize {
        self.hard.iter().map(SoftSide::rows).sum()
    }

    /// The rows of the bounds on states and outputs: the soft sides', then the hard sides',
    /// a row per side and stage it holds at.
    pub fn predicted_rows(&self) -> usize {
        self.soft_rows() + self.hard_rows()
    }

    /// The first row of side `s` (in [`Layout::sides`] order): its rows are its stages in
    /// order.
    pub fn side_base(&self, s: usize) -> usize {
        self.sides().take(s).map(SoftSide::rows).sum()
    }

    /// The sides of the bounds on states and outputs in row order: soft, then hard.
    pub fn sides(&self) -> impl Iterator<Item = &SoftSide> {
        self.soft.iter().chain(&self.hard)
    }

    /// Increment rows between consecutive moves.
    pub fn rate_rows(&self) -> usize {
        self.rate.len() * (self.nc - 1)
    }

    /// QP variables.
    pub fn n(&self) -> usize {
        self.nuc + self.slacks()
    }

    /// QP rows: the soft rows, the hard rows on states and outputs, then the increment rows.
    pub fn m(&self) -> usize {
        self.predicted_rows() + self.rate_rows()
    }

    /// The move stage `k` (0-based, producing `x_{k+1}`) applies.
    pub fn move_of(&self, k: usize) -> usize {
        self.stage_move[k]
    }

    /// Whether stage `k` is its block's first (where a penalty of the inputs alone is
    /// taken once per move).
    pub fn starts_block(&self, k: usize) -> bool {
        k == 0 || self.stage_move[k] != self.stage_move[k - 1]
    }

    /// Whether the blocks are those of `control = Nc`: one stage per move but the last,
    /// held to the end (stage `k` applies move `min(k, Nc - 1)`).
    pub fn last_held(&self) -> bool {
        (0..self.np).all(|k| self.stage_move[k] == k.min(self.nc - 1))
    }
}
