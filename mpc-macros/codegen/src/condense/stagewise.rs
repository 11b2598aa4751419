//! The stage-wise condensing: instead of chaining the sensitivities of every move through
//! the stages, one stage's program writes that stage's linearisation (`A_k`, `B_k`) and
//! the Gauss-Newton model of its terms in `(x_k+1, u_k)` into the runtime's
//! [`LqStages`](mpc_runtime::stagewise::LqStages), which condenses the horizon and factorises
//! the Hessian by a Riccati recursion in O(N^2) (its docs say why this path).
//!
//! It covers what the recursion's structure holds: every stage its own move, one QP per
//! step (`ltv`, `rti`) in single shooting with the Gauss-Newton Hessian, tracking and
//! terminal terms, penalties, input weights the same at every stage, bounds on the inputs,
//! and bounds on states and outputs, hard or soft (their rows' coefficients from the stages
//! too, each row's slack on the Hessian's diagonal beside the Riccati factor). What couples
//! the stages otherwise (held moves, increment weights and bounds, a feedback) and the
//! exact penalty of `soft(w, l2 = 0)` are the dense path's.

use crate::model::{Mode, Model};
use crate::symbolic::Id;

use super::program::{Builder, Place, Program, Source, Stage, Store};
use super::stage::add_tracking;
use super::{Layout, ModelFunctions, StageInputs, lower_index};

/// The moves from which the stage-wise condensing is the default where it applies: the
/// dense path's factorisation grows as their cube.
///
/// Set from the measurements on the ASR tracker without its soft limits (README, long
/// horizons): at 80 moves the dense path's factorisation and condensing are most of a
/// step; below 40 moves no instance takes this path by default, and the dense path's
/// figures there stay as they were measured.
pub const STAGEWISE_THRESHOLD: usize = 40;

/// An entry of a stage's linearisation in [`mpc_runtime::stagewise::LqStages`].
#[derive(Clone, Copy, Debug)]
pub enum StagePlace {
    /// `A_k[i][j]`.
    A(usize, usize),
    /// `B_k[i][j]`.
    B(usize, usize),
    /// `Q_k[i][j]`.
    Q(usize, usize),
    /// `S_k[i][j]` (state `i`, input `j`).
    S(usize, usize),
    /// `R_k[i][j]`.
    R(usize, usize),
    /// `q_k[i]`.
    Qv(usize),
    /// `r_k[i]`.
    Rv(usize),
    /// Observed quantity `o`'s Jacobian in `x_k+1`, entry `i` (for the rows of bounds).
    RowC(usize, usize),
    /// Its Jacobian in `u_k`, entry `j`.
    RowD(usize, usize),
    /// Its value at the nominal point.
    RowY(usize),
}

/// The loop's bodies: stages `0 .. Np - 1`, and the last with the terminal terms.
pub struct Stagewise {
    /// The body for stages `0 .. Np - 1`.
    pub stage: Program,
    /// The body for the last stage.
    pub last: Program,
}

impl Stagewise {
    /// The stage-wise condensing of `layout`.
    pub fn new(layout: &Layout, f: &ModelFunctions) -> Stagewise {
        Stagewise {
            stage: body(layout, f, false),
            last: body(layout, f, true),
        }
    }

    /// The arithmetic of one condensing: the stages' programs and the runtime's condensing
    /// and Riccati factor (per stage pair `nu ns (ns + nu)`, per stage `4 ns^3`).
    pub fn operations(&self, layout: &Layout) -> usize {
        let (ns, nu, np) = (layout.ns, layout.nu, layout.np);
        let pairs = np * (np - 1) / 2;
        self.stage.operations() * (np - 1)
            + self.last.operations()
            + pairs * 2 * nu * ns * (ns + nu)
            + np * 4 * ns * ns * ns
    }
}

/// Why `model` cannot take the stage-wise condensing, if it cannot.
pub fn unsupported(model: &Model, layout: &Layout) -> Option<&'static str> {
    let one_qp = matches!(model.mode, Mode::Ltv { .. } | Mode::Rti { .. });
    let weights = &layout.input_weight_scale;
    [
        (!one_qp, "one QP a step (`solver ltv;` or `solver rti;`)"),
        (
            layout.nc != layout.np,
            "every stage its own move (no blocking)",
        ),
        (layout.multiple_shooting, "single shooting"),
        (layout.feedback.is_some(), "no `feedback`"),
        (layout.exact_hessian, "the Gauss-Newton Hessian"),
        (
            layout.rate_weight.iter().any(|w| *w != 0.0) || !layout.rate.is_empty(),
            "no `input_rate` weights or `rate(..)` bounds (they couple the moves)",
        ),
        (
            layout.soft.iter().any(|side| side.l2 == 0.0),
            "soft bounds with an l2 weight (`soft(w, l2 = 0)`, the exact penalty, is the dense \
             path's)",
        ),
        (
            weights.iter().any(|w| *w != weights[0]),
            "the same input weights at every stage",
        ),
    ]
    .into_iter()
    .find_map(|(fails, needs)| fails.then_some(needs))
}

/// One stage's program: its Jacobians and the Gauss-Newton model of its terms stored.
fn body(layout: &Layout, f: &ModelFunctions, terminal: bool) -> Program {
    let (ns, nu) = (layout.ns, layout.nu);
    let mut g = Builder::new(layout);
    let applies = vec![g.c.graph.constant(1.0)];
    let input = g.stage_inputs(f, Stage::Loop, applies, terminal);
    let moves: Vec<Id> = (0..nu).map(|i| g.input(Source::StageMove(i))).collect();
    let uref: Vec<Id> = (0..nu).map(|i| g.input(Source::Uref(i))).collect();
    let (h, grad) = stage_model(&mut g, &input, &moves, &uref);
    let mut stores = Vec::new();
    let mut put = |id: Id, place: StagePlace| {
        stores.push(Store {
            id,
            place: Place::Stagewise(place),
        });
    };
    let lower = |a: usize, b: usize| h[lower_index(a.max(b), a.min(b))];
    for i in 0..ns {
        for j in 0..ns {
            put(input.dynamics[i * ns + j], StagePlace::A(i, j));
            put(lower(i, j), StagePlace::Q(i, j));
        }
        for j in 0..nu {
            put(input.dynamics[ns * ns + i * nu + j], StagePlace::B(i, j));
            put(lower(i, ns + j), StagePlace::S(i, j));
        }
        put(grad[i], StagePlace::Qv(i));
    }
    for i in 0..nu {
        for j in 0..nu {
            put(lower(ns + i, ns + j), StagePlace::R(i, j));
        }
        put(grad[ns + i], StagePlace::Rv(i));
    }
    let no = layout.observed.len();
    for o in (0..no).filter(|_| layout.predicted_rows() > 0) {
        for i in 0..ns {
            put(input.observed_dz[o * ns + i], StagePlace::RowC(o, i));
        }
        for j in 0..nu {
            put(
                input.observed_dz[no * ns + o * nu + j],
                StagePlace::RowD(o, j),
            );
        }
        put(input.observed[o], StagePlace::RowY(o));
    }
    g.program(stores)
}

/// The Hessian (packed lower triangle) and gradient in `z = [x_k+1; u_k]` of stage `k`'s
/// terms at the nominal point, as the condensing's [`super::Condenser::stage`] takes them:
/// tracking ([`add_tracking`]) with `G = [C D]`, penalties `P` and `q`, and the input
/// weights `2 r` and `2 r (ubar - uref)`.
fn stage_model(
    g: &mut Builder<'_>,
    input: &StageInputs,
    moves: &[Id],
    uref: &[Id],
) -> (Vec<Id>, Vec<Id>) {
    let l = g.c.layout;
    let (ns, nu, no) = (l.ns, l.nu, l.observed.len());
    let nz = ns + nu;
    let graph = &mut g.c.graph;
    let zero = graph.constant(0.0);
    let mut h = vec![zero; nz * (nz + 1) / 2];
    let mut grad = vec![zero; nz];
    let rows: Vec<Vec<Id>> = (0..no)
        .map(|o| {
            (0..ns)
                .map(|i| input.observed_dz[o * ns + i])
                .chain((0..nu).map(|j| input.observed_dz[no * ns + o * nu + j]))
                .collect()
        })
        .collect();
    add_tracking(graph, l, input, &rows, &mut h, &mut grad);
    for (args, hess, q) in &input.penalties {
        for (i, zi) in args.iter().enumerate() {
            grad[*zi] = graph.add(grad[*zi], q[i]);
            for (j, zj) in args.iter().enumerate().filter(|(_, zj)| **zj <= *zi) {
                let e = lower_index(*zi, *zj);
                h[e] = graph.add(h[e], hess[lower_index(i.max(j), i.min(j))]);
            }
        }
    }
    for i in 0..nu {
        let r = 2.0 * l.input_weight[i] * l.input_weight_scale[0];
        let e = lower_index(ns + i, ns + i);
        let c = graph.constant(r);
        h[e] = graph.add(h[e], c);
        let d = graph.sub(moves[i], uref[i]);
        let t = graph.scale(r, d);
        grad[ns + i] = graph.add(grad[ns + i], t);
    }
    (h, grad)
}
