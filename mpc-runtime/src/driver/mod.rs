//! The algorithms every controller shares, written once over the [`Kernels`] an expansion
//! emits for its problem: one QP at the linearisation of the warm start (modes `qp`, `ltv`,
//! `rti`: [`Solver::solve_once`]) and the SQP with its line search, stopping test,
//! gradient-first check and Gauss-Newton fallback ([`Solver::solve_sqp`]); the warm start,
//! the KKT residual, the projection onto the hard bounds and the answer ([`step`]).
//!
//! Sizes are const generic parameters named by the expansion: `NU` inputs, `NC` moves,
//! `NUC = NU * NC` move variables, and the condensed QP's `N` variables and `M` rows.

mod answer;
mod exact_penalty;
mod kernels;
mod once;
mod sqp;
mod sqp_shooting;
#[cfg(test)]
mod tests;

pub use answer::{Answer, step};
pub use kernels::{Kernels, QpBackend};
pub use sqp::SqpSettings;

use crate::mpc::{SolveError, WarmStart};
use crate::qp::QpProblem;
use crate::real::Real;
use answer::Run;

/// The scale below which the stopping test's stationarity is absolute (`tol` times this):
/// where every term's gradient is smaller, the point is at or next to a trivial optimum (the
/// reference met with zero moves), and a relative test would divide rounding by rounding.
pub const STATIONARITY_FLOOR: f64 = 1e-6;

/// A controller's solver: its kernels `K`, the condensed QP and its solver `Q`, the moves
/// and the QP's last answer. It lives inside the controller, so a solve allocates nothing.
#[derive(Clone, Debug)]
pub struct Solver<
    T,
    K,
    Q,
    const NU: usize,
    const NC: usize,
    const NUC: usize,
    const N: usize,
    const M: usize,
> {
    /// The problem's kernels and their workspace.
    pub kernels: K,
    qp: QpProblem<T, N, M>,
    backend: Q,
    /// The moves of the last successful solve.
    moves: [[T; NU]; NC],
    /// The input it applies now ([`Kernels::applied_input`]).
    input: [T; NU],
    /// The moves the next solve starts from.
    start: [[T; NU]; NC],
    /// The moves the current QP is linearised at.
    ubar: [[T; NU]; NC],
    z: [T; N],
    y_bounds: [T; N],
    y_rows: [T; M],
    /// Whether [`Solver::prepare`] has set the QP's constant entries.
    prepared: bool,
}

impl<T, K, Q, const NU: usize, const NC: usize, const NUC: usize, const N: usize, const M: usize>
    Solver<T, K, Q, NU, NC, NUC, N, M>
where
    T: Real,
    K: Kernels<T, NU, NC, N, M>,
    Q: QpBackend<T, N, M>,
{
    const SIZES: () = assert!(NUC == NU * NC && NUC <= N && NC >= 1);

    /// The solver of the kernels' problem with every entry zero, not yet prepared: a
    /// constant, so that a controller is built where it is kept (a `static`, or a `Box` in an
    /// optimised build) without its workspace passing through the stack, and, all its bits
    /// zero, such a `static` takes no space in the binary. Its first solve prepares it
    /// ([`Solver::prepare`]).
    pub const BLANK: Self = {
        let () = Self::SIZES;
        Self {
            kernels: K::BLANK,
            qp: QpProblem::BLANK,
            backend: Q::BLANK,
            moves: [[T::ZERO; NU]; NC],
            input: [T::ZERO; NU],
            start: [[T::ZERO; NU]; NC],
            ubar: [[T::ZERO; NU]; NC],
            z: [T::ZERO; N],
            y_bounds: [T::ZERO; N],
            y_rows: [T::ZERO; M],
            prepared: false,
        }
    };

    /// Prepares a [`Solver::BLANK`] in place: the QP's bounds absent, then its constant
    /// entries and any constant factor ([`Kernels::init`]), the QP solver's settings. Does
    /// nothing once done; each solve (and [`Solver::qp_at`], [`Solver::answer_residual`]) calls
    /// it first, so calling it is only to take that work out of the first solve.
    #[inline]
    pub fn prepare(&mut self) {
        if !self.prepared {
            self.prepare_now();
        }
    }

    /// [`Solver::prepare`]'s work, out of line: once in a controller's life, it stays out of
    /// the linearisation's code.
    #[cold]
    #[inline(never)]
    fn prepare_now(&mut self) {
        self.qp.remove_bounds();
        self.kernels.init(&mut self.qp);
        self.backend.prepare();
        self.prepared = true;
    }

    /// The QP of the last linearisation; after an SQP step on a reused Hessian, that
    /// Hessian with the gradient where it ended (before the first solve, all zero).
    pub fn qp(&self) -> &QpProblem<T, N, M> {
        &self.qp
    }

    /// The moves of the last successful solve.
    pub fn moves(&self) -> &[[T; NU]; NC] {
        &self.moves
    }

    /// The input the last successful solve applies now: its first move, or under `feedback`
    /// the feedback's input with it (zeros before any solve).
    pub fn input(&self) -> &[T; NU] {
        &self.input
    }

    /// The moves the next solve starts from.
    pub fn start_moves(&self) -> &[[T; NU]; NC] {
        &self.start
    }

    /// Sets exactly the moves the next solve starts from; with multiple shooting, its
    /// states become their simulation.
    pub fn set_start(&mut self, moves: [[T; NU]; NC]) {
        self.start = moves;
        self.kernels.set_nodes(None);
    }

    /// Multiple shooting: the states the next solve linearises at (`None` when it
    /// simulates them, and always in single shooting).
    pub fn start_states(&self) -> Option<K::States> {
        self.kernels.nodes()
    }

    /// Multiple shooting: sets the states the next solve linearises at (`x_1 .. x_Np`), to
    /// be called after the moves are set; `None` simulates them. Single shooting keeps no
    /// states and ignores them.
    pub fn set_start_states(&mut self, states: Option<K::States>) {
        self.kernels.set_nodes(states);
    }

    /// Forgets the previous solution: the next solve starts cold, from zero moves (and their
    /// simulation).
    pub fn reset(&mut self) {
        self.moves = [[T::ZERO; NU]; NC];
        self.input = [T::ZERO; NU];
        self.start = [[T::ZERO; NU]; NC];
        self.kernels.set_nodes(None);
        self.backend.forget();
    }

    /// The QP a solve would build at `moves` (the model linearised and condensed along
    /// them, in the moves themselves). Changes the linearisation, not the moves or the
    /// warm start.
    pub fn qp_at(
        &mut self,
        moves: &[[T; NU]; NC],
        state: &K::State,
        reference: &K::Reference,
        params: &K::Params,
    ) -> Result<&QpProblem<T, N, M>, SolveError> {
        K::check(state, reference, params)?;
        self.prepare();
        self.ubar = *moves;
        self.linearize_at(true, state, reference, params)?;
        Ok(&self.qp)
    }

    /// Linearises and condenses at `ubar` and sets the QP's bounds; returns the objective
    /// of `ubar`. With the exact Hessian, a move block the condensing finds indefinite is
    /// condensed again on the Gauss-Newton terms and floored: a floored indefinite block
    /// gives steps the line search cuts to little progress.
    fn linearize_at(
        &mut self,
        at_nodes: bool,
        state: &K::State,
        reference: &K::Reference,
        params: &K::Params,
    ) -> Result<T, SolveError> {
        let cost = self
            .kernels
            .linearize(&self.ubar, at_nodes, state, reference, params)?;
        self.kernels.condense(&mut self.qp, &self.ubar, reference);
        if K::EXACT_HESSIAN && crate::psd::indefinite_block::<T, N, NUC>(&self.qp.h) {
            self.kernels.gauss_newton();
            self.kernels.condense(&mut self.qp, &self.ubar, reference);
            // Only the Gauss-Newton terms can still have an eigenvalue below the floor.
            crate::psd::convexify_block::<T, N, NUC>(&mut self.qp.h);
        }
        // The QP's linear term: the objective's gradient at ubar minus H ubar.
        let ubar = self.ubar.as_flattened();
        for a in 0..NUC {
            let mut s = T::ZERO;
            for b in 0..NUC {
                s += self.qp.h[a][b] * ubar[b];
            }
            self.qp.g[a] -= s;
        }
        self.kernels.bounds(&mut self.qp, reference, params);
        Ok(cost)
    }

    /// The violation of the hard bounds on states and outputs at `ubar`, from the current
    /// linearisation's rows (exact at its own point): the sum over them of how far each lies
    /// outside its limits.
    fn hard_violation(&self) -> T {
        if K::HARD_ROWS == 0 {
            return T::ZERO;
        }
        let values = self.qp.rows_times(&self.nominal_point());
        let first = K::SOFT_ROWS;
        (first..first + K::HARD_ROWS).fold(T::ZERO, |sum, r| {
            let v = values[r];
            sum + (self.qp.lba[r] - v).max(v - self.qp.uba[r]).max(T::ZERO)
        })
    }

    /// The QP's point for the moves `ubar`: the moves and the smallest slacks that hold the
    /// soft rows (their violations; a shared slack its rows' worst).
    fn nominal_point(&self) -> [T; N] {
        let mut z = [T::ZERO; N];
        z[..NUC].copy_from_slice(self.ubar.as_flattened());
        let violation = |z: &[T; N], r: usize| {
            let mut v = T::ZERO;
            for c in 0..NUC {
                v += self.qp.a[r][c] * z[c];
            }
            let s = if self.qp.uba[r].is_finite() {
                v - self.qp.uba[r]
            } else {
                self.qp.lba[r] - v
            };
            s.max(T::ZERO)
        };
        for &(first, rows, slack, shared) in K::SOFT_SIDES {
            for k in 0..rows {
                let s = violation(&z, first + k);
                if shared {
                    z[slack] = z[slack].max(s);
                } else {
                    z[slack + k] = s;
                }
            }
        }
        z
    }

    /// The residual of the current linearisation's own point (the moves `ubar`) with the QP's
    /// last multipliers: its scaled KKT residual, and with multiple shooting at least its
    /// largest defect.
    fn point_residual(&self, reference: &K::Reference) -> T {
        (self.kkt_residual(&self.nominal_point(), reference)).max(self.kernels.max_defect())
    }

    /// The scaled KKT residual of the current linearisation's point `z` with the QP's last
    /// multipliers (convention `Hz + g + y_b + A'y_r = 0`).
    fn kkt_residual(&self, z: &[T; N], reference: &K::Reference) -> T {
        let hz = self.qp.hessian_times(z);
        let grad: [T; N] = core::array::from_fn(|i| hz[i] + self.qp.g[i]);
        self.kkt_residual_with(&grad, &hz, z, reference)
    }

    /// The scaled KKT residual at `z` given the objective's gradient `grad` there:
    /// stationarity and complementarity relative to what does not vanish at an optimum, and
    /// the violation of the bounds and the increment rows (the soft rows hold by the slacks'
    /// choice). The QP models the objective exactly to first order, so this is the problem's
    /// own residual.
    ///
    /// In the moves, the scale is the largest of the gradients of the cost's two parts, the
    /// stage terms (tracking, terminal, soft bounds, penalties) and the move terms (input and
    /// increment weights), which balance at an unconstrained optimum; of the constraints'
    /// force `y_b + A'y_r`, which balances the gradient at a constrained one; and of the
    /// curvature's share `H z` (`hz`), the size of the QP's model of the gradient, `H z + g`,
    /// whose rounding the residual carries (it is all that remains where every term
    /// vanishes at the optimum, a zero-residual problem). The slacks (whose gradient is at
    /// least their weight) have a scale of their own, so that a heavy soft bound does not
    /// loosen the test in the moves. Neither scale is below [`STATIONARITY_FLOOR`]. A scale
    /// of one, the test before, made a problem whose gradients are all small stop far from
    /// its optimum.
    fn kkt_residual_with(
        &self,
        grad: &[T; N],
        hz: &[T; N],
        z: &[T; N],
        reference: &K::Reference,
    ) -> T {
        let (y_bounds, y_rows) = (&self.y_bounds, &self.y_rows);
        let mut force: [T; N] = *y_bounds;
        self.qp.add_rows_transpose_times(y_rows, &mut force);
        let moves: [[T; NU]; NC] =
            core::array::from_fn(|j| core::array::from_fn(|i| z[j * NU + i]));
        let move_terms = K::move_terms_gradient(&moves, reference);
        let move_terms = move_terms.as_flattened();
        // Per block (the moves, the slacks): the scale, and the stationarity and
        // complementarity found.
        let floor = T::from_f64(STATIONARITY_FLOOR);
        let (mut scale, mut dual) = ([floor; 2], [T::ZERO; 2]);
        let mut primal = T::ZERO;
        for i in 0..N {
            let (block, moved) = if i < NUC {
                (0, move_terms[i])
            } else {
                (1, T::ZERO)
            };
            scale[block] = scale[block]
                .max((grad[i] - moved).abs())
                .max(moved.abs())
                .max(force[i].abs())
                .max(hz[i].abs());
            let (lb, ub, y) = (self.qp.lb[i], self.qp.ub[i], y_bounds[i]);
            dual[block] = dual[block]
                .max((grad[i] + force[i]).abs())
                .max(complementarity(y, z[i], lb, ub));
            primal = primal.max((lb - z[i]).max(z[i] - ub));
        }
        let values = self.qp.rows_times(z);
        for r in 0..M {
            let (lo, hi, v) = (self.qp.lba[r], self.qp.uba[r], values[r]);
            // The soft rows (first) belong to the slacks' block, the increment rows to the
            // moves'.
            let block = if r < N - NUC { 1 } else { 0 };
            dual[block] = dual[block].max(complementarity(y_rows[r], v, lo, hi));
            if r >= N - NUC {
                primal = primal.max((lo - v).max(v - hi));
            }
        }
        let one = T::ONE;
        (dual[0] / scale[0].min(one))
            .max(dual[1] / scale[1].min(one))
            .max(primal)
    }

    /// The scaled KKT residual of the last answer's moves with the last QP's multipliers,
    /// at the cost of one linearisation and condensing (`GENERATED_OPERATIONS`): at the
    /// moves and the states they simulate, so with multiple shooting at a point without
    /// defects. Changes the linearisation, not the moves or the warm start.
    pub fn answer_residual(
        &mut self,
        state: &K::State,
        reference: &K::Reference,
        params: &K::Params,
    ) -> Result<T, SolveError> {
        K::check(state, reference, params)?;
        self.prepare();
        self.ubar = self.moves;
        self.linearize_at(false, state, reference, params)?;
        Ok(self.kkt_residual(&self.nominal_point(), reference))
    }

    /// The start of every solve: the arguments checked, the QP linearised at the moves the
    /// solve starts from; the run so far and the working set a failed solve puts back.
    fn begin(
        &mut self,
        state: &K::State,
        reference: &K::Reference,
        params: &K::Params,
    ) -> Result<(Run<T>, Q::WorkingSet), SolveError> {
        K::check(state, reference, params)?;
        self.prepare();
        self.ubar = self.start;
        let set = self.backend.working_set();
        match self.linearize_at(true, state, reference, params) {
            Ok(objective) => {
                let violation = self.hard_violation();
                Ok((
                    Run::new(objective, violation, K::LINEARIZATION_OPERATIONS),
                    set,
                ))
            }
            Err(e) => self.fail(&set, e),
        }
    }

    /// `Err(error)`, the working set the solve started from put back.
    fn fail<R>(&mut self, set: &Q::WorkingSet, error: SolveError) -> Result<R, SolveError> {
        self.backend.restore_working_set(set);
        Err(error)
    }

    /// The next solve's start from this one's answer.
    fn keep_start(&mut self, warm_start: WarmStart) {
        self.start = self.moves;
        warm_start.apply(&mut self.start, K::BLOCKS);
        // Where each stage has a move of its own the shifted problem is the last one moved
        // on, and so, mostly, is its working set; a blocked plan is blocked again, its
        // bounds' activity set by the blocks rather than moved on, and there the last
        // working set as it was measured the better start.
        if warm_start == WarmStart::Shift && K::BLOCKS.iter().all(|b| *b == 1) {
            self.backend.shift_working_set(NU, K::BLOCKS, K::STAGE_RUNS);
        }
    }
}

/// How far multiplier `y` of a bound `lo <= v <= hi` misses complementarity.
#[inline]
fn complementarity<T: Real>(y: T, v: T, lo: T, hi: T) -> T {
    if y > T::ZERO && hi.is_finite() {
        y * (hi - v).max(T::ZERO)
    } else if y < T::ZERO && lo.is_finite() {
        -y * (v - lo).max(T::ZERO)
    } else {
        T::ZERO
    }
}
