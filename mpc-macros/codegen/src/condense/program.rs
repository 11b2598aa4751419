//! The condensing as programs: graphs whose placeholders ([`Source`]) are read at run time
//! and whose outputs are stored in the QP or the workspace ([`Place`]). Either all stages
//! are chained in one program (unrolled), or one stage's program is the body of a loop
//! whose running sums and sensitivities are placeholders; both evaluate the same
//! operations in the same order.

use crate::symbolic::{Graph, Id, Schedule};

use super::{
    Condenser, Entry, Layout, ModelFunctions, Running, SoftRow, StageGuard, StageInputs,
    lower_index,
};

/// The stage an expression reads: a given one (unrolled) or the loop's `k`.
#[derive(Clone, Copy, Debug)]
pub enum Stage {
    /// Stage `k`.
    At(usize),
    /// The loop's stage.
    Loop,
}

/// Where a placeholder of a condensing graph is read from at run time.
#[derive(Clone, Copy, Debug)]
pub enum Source {
    /// The nominal moves, flat.
    Ubar(usize),
    /// The input reference.
    Uref(usize),
    /// The input applied before.
    Uprev(usize),
    /// A stage's non-constant `linearize` entry (Jacobian, then curvature).
    Jac(Stage, usize),
    /// A stage's observed value.
    Obs(Stage, usize),
    /// A stage's non-constant `observe` entry (Jacobian, then curvature).
    ObsJac(Stage, usize),
    /// A stage's reference row, by column.
    Ref(Stage, usize),
    /// The running sensitivities (state, move variable).
    Sens(usize, usize),
    /// The second-order sensitivities (state, packed pair), exact Hessian only.
    Curv(usize, usize),
    /// The running Hessian sum.
    H(usize, usize),
    /// The running gradient sum.
    G(usize),
    /// 1 when the loop's stage applies move `j`, else 0.
    Applies(usize),
    /// 1 when the loop's stage is its block's first, else 0.
    StartsBlock,
    /// Penalty `j`'s clipped Hessian entry at a stage.
    PenH(Stage, usize, usize),
    /// Penalty `j`'s gradient entry at a stage.
    PenG(Stage, usize, usize),
    /// A stage's defect, by state (multiple shooting).
    Defect(Stage, usize),
    /// The running drift of the defects, by state (multiple shooting).
    Drift(usize),
    /// The loop's stage's own move, by input (the stage-wise condensing, unblocked).
    StageMove(usize),
    /// The state a stage starts from, by state (`feedback`: its applied input's row).
    Start(Stage, usize),
}

/// A row of a bound on a state or output: its side's first row plus the stage's place among
/// the side's stages.
#[derive(Clone, Copy, Debug)]
pub struct Row {
    /// The first row of its side.
    pub base: usize,
    /// The side's first stage, at row `base`.
    pub first: usize,
    /// The stage.
    pub stage: Stage,
    /// For the loop's stage, the test that the side holds there.
    pub guard: StageGuard,
}

/// Where a program's output is stored.
#[derive(Clone, Copy, Debug)]
pub enum Place {
    /// The QP Hessian, `(a, b)` with `b <= a`, mirrored above the diagonal.
    Hessian(usize, usize),
    /// The QP gradient.
    Gradient(usize),
    /// A soft row's coefficient of move variable `c`.
    RowCoefficient(Row, usize),
    /// A soft row's offset.
    Offset(Row),
    /// The loop's running Hessian sum, lower triangle.
    HessianSum(usize, usize),
    /// The loop's running gradient sum.
    GradientSum(usize),
    /// The loop's running sensitivities.
    Sensitivity(usize, usize),
    /// The loop's second-order sensitivities.
    Curvature(usize, usize),
    /// The loop's running drift of the defects.
    Drift(usize),
    /// An entry of the loop's stage in the stage-wise linearisation.
    Stagewise(super::stagewise::StagePlace),
}

/// A graph output and where it is stored.
#[derive(Clone, Copy, Debug)]
pub struct Store {
    /// The output.
    pub id: Id,
    /// Its place.
    pub place: Place,
}

/// A graph, where its placeholders come from, and what it stores.
pub struct Program {
    /// The graph.
    pub graph: Graph,
    /// Per graph input, its source.
    pub sources: Vec<Source>,
    /// The outputs stored.
    pub stores: Vec<Store>,
}

impl Program {
    /// The stores that are constants of the graph, with their values.
    pub fn constants(&self) -> impl Iterator<Item = (&Store, f64)> {
        self.stores
            .iter()
            .filter_map(|s| self.graph.as_constant(s.id).map(|v| (s, v)))
    }

    /// The stores computed at run time.
    pub fn variables(&self) -> Vec<&Store> {
        let g = &self.graph;
        self.stores
            .iter()
            .filter(|s| g.as_constant(s.id).is_none())
            .collect()
    }

    /// The arithmetic operations of the run-time stores.
    pub fn operations(&self) -> usize {
        let ids: Vec<Id> = self.variables().iter().map(|s| s.id).collect();
        Schedule::new(&self.graph, &ids).operations
    }
}

/// The looped condensing: the sums before the stages, one stage's body, the last stage's.
pub struct Looped {
    /// Sets the running sums.
    pub start: Program,
    /// The body for stages `0 .. Np - 1`.
    pub stage: Program,
    /// The body for the last stage (with the terminal terms).
    pub last: Program,
    /// The loop sums the Hessian (it is not a constant, as in mode `qp`).
    pub sums_hessian: bool,
}

/// The condensing of one controller.
pub struct Condensing {
    /// The stages chained in one program: the code when unrolled; in mode `qp` unrolled,
    /// also the constants (the Hessian, the rows' coefficients) the workspace starts with.
    pub unrolled: Option<Program>,
    /// The looped code, when not unrolled.
    pub looped: Option<Looped>,
    /// Mode `qp`: the Hessian's move block, a constant.
    pub hessian: Option<Vec<Vec<f64>>>,
    /// Mode `qp` looped: the soft and hard rows' constant coefficients, `(row, move
    /// variable, value)` where not zero. With [`Condensing::hessian`] they are tables the
    /// workspace is filled from when it is made, which also factorises the Hessian there.
    pub row_coefficients: Option<RowCoefficients>,
    /// Mode `qp` looped without a feedback: no condensing per solve, the QP's linear term
    /// taken by the adjoint of the linearisation and the rows' offsets from its observed
    /// values (see the emitted `condense`).
    pub adjoint: bool,
    /// The stage-wise condensing, in place of the others.
    pub stagewise: Option<super::stagewise::Stagewise>,
}

/// Constant row coefficients, `(row, move variable, value)`.
pub type RowCoefficients = Vec<(usize, usize, f64)>;

impl Condensing {
    /// The condensing of `layout` with the functions `f`; `qp_mode` when the Hessian is a
    /// constant, unrolled or looped by `unroll`.
    ///
    /// Mode `qp` looped never chains the stages symbolically: its constants come from the
    /// loop's own programs with their Hessian sums, run in `f64` over the stages here, so
    /// the macro's work and the emitted code grow with the moves, not with the horizon.
    pub fn new(layout: &Layout, f: &ModelFunctions, qp_mode: bool, unroll: bool) -> Condensing {
        let unrolled = unroll.then(|| unrolled(layout, f));
        let looped_with_sums = |sums: bool| Looped {
            start: loop_start(layout, !sums),
            stage: loop_body(layout, f, !sums, false),
            last: loop_body(layout, f, !sums, true),
            sums_hessian: sums,
        };
        let (hessian, row_coefficients) = match (&unrolled, qp_mode) {
            (_, false) => (None, None),
            (Some(p), true) => (Some(constant_hessian(layout, p)), None),
            (None, true) => {
                let (h, rows) = looped_constants(layout, &looped_with_sums(true));
                (Some(h), Some(rows))
            }
        };
        let adjoint = row_coefficients.is_some() && layout.feedback.is_none();
        let looped = (!unroll && !adjoint).then(|| looped_with_sums(!qp_mode));
        Condensing {
            unrolled,
            looped,
            hessian,
            row_coefficients,
            adjoint,
            stagewise: None,
        }
    }

    /// The stage-wise condensing of `layout` (which `stagewise::unsupported`
    /// accepts).
    pub fn stagewise(layout: &Layout, f: &ModelFunctions) -> Condensing {
        Condensing {
            unrolled: None,
            looped: None,
            hessian: None,
            row_coefficients: None,
            adjoint: false,
            stagewise: Some(super::stagewise::Stagewise::new(layout, f)),
        }
    }

    /// Whether the code is unrolled over the stages (else a loop, or no condensing per
    /// solve).
    pub fn is_unrolled(&self) -> bool {
        self.unrolled.is_some() && self.looped.is_none()
    }

    /// The arithmetic operations of one condensing at run time.
    pub fn operations(&self, layout: &Layout) -> usize {
        let np = layout.np;
        if let Some(s) = &self.stagewise {
            return s.operations(layout);
        }
        match (&self.looped, &self.unrolled) {
            (Some(l), _) => {
                l.start.operations() + l.stage.operations() * (np - 1) + l.last.operations()
            }
            (None, Some(u)) => u.operations(),
            (None, None) if self.adjoint => adjoint_operations(layout),
            (None, None) => 0,
        }
    }
}

/// The Hessian's move block of an unrolled program whose Hessian is constant (`NaN` where
/// an entry is not).
fn constant_hessian(layout: &Layout, p: &Program) -> Vec<Vec<f64>> {
    let mut h = vec![vec![f64::NAN; layout.nuc]; layout.nuc];
    for s in &p.stores {
        if let Place::Hessian(a, b) = s.place {
            let v = p.graph.as_constant(s.id).unwrap_or(f64::NAN);
            h[a][b] = v;
            h[b][a] = v;
        }
    }
    h
}

/// The Hessian's move block and the rows' coefficients of a linear model's condensing, by
/// running the loop `l` (with its Hessian sums) over the stages in `f64`. They do not depend
/// on the data (the state, the references, the nominal moves), which are read as zeros.
fn looped_constants(layout: &Layout, l: &Looped) -> (Vec<Vec<f64>>, RowCoefficients) {
    let (ns, nuc, np) = (layout.ns, layout.nuc, layout.np);
    let mut sens = vec![vec![0.0; nuc]; ns];
    let mut hsum = vec![vec![0.0; nuc]; nuc];
    let mut gsum = vec![0.0; nuc];
    let mut rows = Vec::new();
    let mut run = |p: &Program, k: usize| {
        let inputs: Vec<f64> = p
            .sources
            .iter()
            .map(|s| match *s {
                Source::Sens(i, c) => sens[i][c],
                Source::H(a, b) => hsum[a][b],
                Source::G(a) => gsum[a],
                Source::Applies(j) => f64::from(u8::from(layout.move_of(k) == j)),
                Source::StartsBlock => f64::from(u8::from(layout.starts_block(k))),
                // What a linear model's loop reads besides: data, zero here. (Its Jacobians
                // and curvatures are constants of the graph, never placeholders.)
                _ => 0.0,
            })
            .collect();
        let ids: Vec<Id> = p.stores.iter().map(|s| s.id).collect();
        for (s, v) in p.stores.iter().zip(p.graph.eval(&inputs, &ids)) {
            match s.place {
                Place::HessianSum(a, b) => hsum[a][b] = v,
                Place::GradientSum(a) => gsum[a] = v,
                Place::Sensitivity(i, c) => sens[i][c] = v,
                Place::RowCoefficient(r, c) if holds(r.guard, k) && v != 0.0 => {
                    rows.push((r.base + k - r.first, c, v));
                }
                _ => {}
            }
        }
    };
    run(&l.start, 0);
    for k in 0..np {
        run(if k + 1 == np { &l.last } else { &l.stage }, k);
    }
    for a in 0..nuc {
        for b in 0..a {
            hsum[b][a] = hsum[a][b];
        }
    }
    (hsum, rows)
}

/// The arithmetic of the adjoint's condensing: the backward sweep counted dense (each
/// stage's `A' lambda`, `B' lambda` and `C' dy`) and the rows' `a' ubar`.
fn adjoint_operations(layout: &Layout) -> usize {
    let (ns, nu, nuc, no) = (layout.ns, layout.nu, layout.nuc, layout.observed.len());
    let rows: usize = layout.sides().map(|s| s.rows()).sum();
    layout.np * 2 * (ns * ns + ns * nu + no * ns + no) + 2 * nuc * rows
}

/// Whether a loop's stage `k` passes `guard` (at least, at most).
fn holds(guard: StageGuard, k: usize) -> bool {
    guard.0.is_none_or(|lo| k >= lo) && guard.1.is_none_or(|hi| k <= hi)
}

/// A condensing graph being built, and where its placeholders come from.
pub(super) struct Builder<'a> {
    pub(super) c: Condenser<'a>,
    sources: Vec<Source>,
}

impl<'a> Builder<'a> {
    pub(super) fn new(layout: &'a Layout) -> Self {
        let c = Condenser::new(layout);
        let sources = (0..layout.nuc).map(Source::Ubar).collect();
        Builder { c, sources }
    }

    pub(super) fn program(self, stores: Vec<Store>) -> Program {
        Program {
            graph: self.c.graph,
            sources: self.sources,
            stores,
        }
    }

    pub(super) fn input(&mut self, s: Source) -> Id {
        self.sources.push(s);
        self.c.graph.input()
    }

    fn entry(&mut self, e: &Entry, s: impl Fn(usize) -> Source) -> Id {
        match *e {
            Entry::Constant(v) => self.c.graph.constant(v),
            Entry::Variable(i) => self.input(s(i)),
        }
    }

    fn start(&mut self) -> Running {
        let nu = self.c.layout.nu;
        let uref: Vec<Id> = (0..nu).map(|i| self.input(Source::Uref(i))).collect();
        let uprev: Vec<Id> = (0..nu).map(|i| self.input(Source::Uprev(i))).collect();
        self.c.start(&uref, &uprev)
    }

    pub(super) fn stage_inputs(
        &mut self,
        f: &ModelFunctions,
        stage: Stage,
        applies: Vec<Id>,
        terminal: bool,
    ) -> StageInputs {
        let l = self.c.layout;
        let dynamics = f
            .jacobian
            .0
            .iter()
            .map(|e| self.entry(e, |i| Source::Jac(stage, i)))
            .collect();
        let observed = (0..l.observed.len())
            .map(|o| self.input(Source::Obs(stage, o)))
            .collect();
        let observed_dz = f
            .observe_jacobian
            .0
            .iter()
            .map(|e| self.entry(e, |i| Source::ObsJac(stage, i)))
            .collect();
        let reference = (0..l.reference.len())
            .map(|c| self.input(Source::Ref(stage, c)))
            .collect();
        let nj = f.jacobian.1.len();
        let dynamics_hess = f
            .curvature
            .0
            .iter()
            .map(|e| self.entry(e, |i| Source::Jac(stage, nj + i)))
            .collect();
        let noj = f.observe_jacobian.1.len();
        let observed_hess = f
            .observe_curvature
            .0
            .iter()
            .map(|e| self.entry(e, |i| Source::ObsJac(stage, noj + i)))
            .collect();
        let penalties = self.stage_penalties(f, stage);
        let defect = (0..l.ns)
            .map(|i| match l.multiple_shooting {
                true => self.input(Source::Defect(stage, i)),
                false => self.c.graph.constant(0.0),
            })
            .collect();
        let start = (0..l.ns)
            .filter(|_| l.feedback.is_some())
            .map(|i| self.input(Source::Start(stage, i)))
            .collect();
        StageInputs {
            start,
            dynamics,
            observed,
            observed_dz,
            reference,
            applies,
            terminal,
            penalties,
            dynamics_hess,
            observed_hess,
            defect,
        }
    }

    /// The penalties taken at `stage`: a penalty of the inputs alone only at its blocks'
    /// first stages (in the loop, its constant Hessian times the loop's indicator; its
    /// gradient, and a Hessian computed per stage, are zero elsewhere).
    fn stage_penalties(&mut self, f: &ModelFunctions, stage: Stage) -> Vec<StagePenalty> {
        let l = self.c.layout;
        let mut penalties = Vec::new();
        for (j, pf) in f.penalties.iter().enumerate() {
            let taken = match stage {
                Stage::At(k) if pf.once_per_move && !l.starts_block(k) => continue,
                Stage::Loop if pf.once_per_move => Some(self.input(Source::StartsBlock)),
                _ => None,
            };
            let hess = match &pf.constant_hessian {
                Some(values) => values
                    .iter()
                    .map(|v| {
                        let c = self.c.graph.constant(*v);
                        match taken {
                            Some(t) => self.c.graph.mul(c, t),
                            None => c,
                        }
                    })
                    .collect(),
                None => (0..pf.hessian_entries())
                    .map(|i| self.input(Source::PenH(stage, j, i)))
                    .collect(),
            };
            let grad = (0..pf.args.len())
                .map(|i| self.input(Source::PenG(stage, j, i)))
                .collect();
            penalties.push((pf.args.clone(), hess, grad));
        }
        penalties
    }
}

/// A penalty at a stage: its arguments, Hessian and gradient ([`StageInputs::penalties`]).
type StagePenalty = (Vec<usize>, Vec<Id>, Vec<Id>);

/// Stores for the Hessian's move block (with `with_h`), the gradient, the soft rows.
fn qp_stores(
    layout: &Layout,
    run: &Running,
    rows: &[(Stage, Vec<SoftRow>)],
    with_h: bool,
) -> Vec<Store> {
    let mut stores = sum_stores(layout, run, with_h, (Place::Hessian, Place::Gradient));
    stores.extend(row_stores(layout, rows, 0..0, with_h));
    stores
}

/// Stores for the rows of bounds on states and outputs, per stage, at the stages each side
/// holds at; the coefficients with `coeffs`. The loop's stage runs over `looped`.
fn row_stores(
    layout: &Layout,
    rows: &[(Stage, Vec<SoftRow>)],
    looped: std::ops::Range<usize>,
    coeffs: bool,
) -> Vec<Store> {
    let mut stores = Vec::new();
    for (stage, stage_rows) in rows {
        for ((s, row), side) in stage_rows.iter().enumerate().zip(layout.sides()) {
            let guard = match *stage {
                Stage::At(k) if !side.holds_at(k) => continue,
                Stage::At(_) => (None, None),
                Stage::Loop => match side.guard(looped.clone()) {
                    Some(guard) => guard,
                    None => continue,
                },
            };
            let r = Row {
                base: layout.side_base(s),
                first: side.first,
                stage: *stage,
                guard,
            };
            if coeffs {
                for (c, id) in row.coeffs.iter().enumerate() {
                    stores.push(Store {
                        id: *id,
                        place: Place::RowCoefficient(r, c),
                    });
                }
            }
            stores.push(Store {
                id: row.offset,
                place: Place::Offset(r),
            });
        }
    }
    stores
}

/// Stores of the sums: the Hessian's lower triangle (with `with_h`) and the gradient, at
/// their places (the QP's, or a loop's running sums).
fn sum_stores(
    layout: &Layout,
    run: &Running,
    with_h: bool,
    (hessian, gradient): SumPlaces,
) -> Vec<Store> {
    let mut stores = Vec::new();
    if with_h {
        for a in 0..layout.nuc {
            for b in 0..=a {
                stores.push(Store {
                    id: run.h[lower_index(a, b)],
                    place: hessian(a, b),
                });
            }
        }
    }
    for (a, id) in run.g.iter().enumerate() {
        stores.push(Store {
            id: *id,
            place: gradient(a),
        });
    }
    stores
}

/// Where the sums go: the Hessian's entry `(a, b)`, the gradient's entry `a`.
type SumPlaces = (fn(usize, usize) -> Place, fn(usize) -> Place);

/// The places of a loop's running sums.
const RUNNING_SUMS: SumPlaces = (Place::HessianSum, Place::GradientSum);

/// All stages chained in one program.
fn unrolled(layout: &Layout, f: &ModelFunctions) -> Program {
    let mut g = Builder::new(layout);
    let mut run = g.start();
    let mut rows = Vec::new();
    for k in 0..layout.np {
        let applies = (0..layout.nc)
            .map(|j| {
                g.c.graph
                    .constant(if layout.move_of(k) == j { 1.0 } else { 0.0 })
            })
            .collect();
        let input = g.stage_inputs(f, Stage::At(k), applies, k + 1 == layout.np);
        let (next, stage_rows) = g.c.stage(&input, &run);
        run = next;
        rows.push((Stage::At(k), stage_rows));
    }
    let stores = qp_stores(layout, &run, &rows, true);
    g.program(stores)
}

/// The sums before the loop's first stage.
fn loop_start(layout: &Layout, qp_mode: bool) -> Program {
    let mut g = Builder::new(layout);
    let run = g.start();
    let stores = sum_stores(layout, &run, !qp_mode, RUNNING_SUMS);
    g.program(stores)
}

/// One stage of the loop: the last one adds the terminal terms.
fn loop_body(layout: &Layout, f: &ModelFunctions, qp_mode: bool, terminal: bool) -> Program {
    let (nuc, ns) = (layout.nuc, layout.ns);
    let pairs = layout.move_pairs();
    let mut g = Builder::new(layout);
    let zero = g.c.graph.constant(0.0);
    let sens = (0..ns * nuc)
        .map(|x| g.input(Source::Sens(x / nuc, x % nuc)))
        .collect();
    let mut h = vec![zero; nuc * (nuc + 1) / 2];
    if !qp_mode {
        for a in 0..nuc {
            for b in 0..=a {
                h[lower_index(a, b)] = g.input(Source::H(a, b));
            }
        }
    }
    let grad = (0..nuc).map(|a| g.input(Source::G(a))).collect();
    let curv = (0..ns * pairs)
        .filter(|_| layout.exact_hessian)
        .map(|x| g.input(Source::Curv(x / pairs, x % pairs)))
        .collect();
    let drift = (0..ns)
        .map(|i| match layout.multiple_shooting {
            true => g.input(Source::Drift(i)),
            false => zero,
        })
        .collect();
    let applies = (0..layout.nc)
        .map(|j| g.input(Source::Applies(j)))
        .collect();
    let input = g.stage_inputs(f, Stage::Loop, applies, terminal);
    let run = Running {
        sens,
        drift,
        h,
        g: grad,
        curv,
    };
    let (next, rows) = g.c.stage(&input, &run);
    let mut stores = Vec::new();
    for (x, id) in next.sens.iter().enumerate() {
        stores.push(Store {
            id: *id,
            place: Place::Sensitivity(x / nuc, x % nuc),
        });
    }
    for (i, id) in next
        .drift
        .iter()
        .enumerate()
        .filter(|_| layout.multiple_shooting)
    {
        stores.push(Store {
            id: *id,
            place: Place::Drift(i),
        });
    }
    for (x, id) in next.curv.iter().enumerate() {
        stores.push(Store {
            id: *id,
            place: Place::Curvature(x / pairs, x % pairs),
        });
    }
    stores.extend(sum_stores(layout, &next, !qp_mode, RUNNING_SUMS));
    let looped = if terminal {
        layout.np - 1..layout.np
    } else {
        0..layout.np - 1
    };
    stores.extend(row_stores(layout, &[(Stage::Loop, rows)], looped, !qp_mode));
    g.program(stores)
}
