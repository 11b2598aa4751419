//! The Goldfarb–Idnani dual active-set iterations.
//!
//! Notation (Goldfarb & Idnani 1983): each working-set constraint is written `n'z >= b`
//! (a lower side has `n = a`, `b = lo`; an upper side `n = -a`, `b = -hi`), with multiplier
//! `u >= 0` (free for equalities) so that `Hz + g = N_W u`. With `H = L L'` the solver keeps
//! `J = L^-T Q` and the upper-triangular `R` of `L^-1 N_W = Q [R; 0]`; the first `q` columns
//! of `J` span the working set's normals, the rest its null space. Then
//! `H^-1 N_W = J1 R` and `N_W' H^-1 N_W = R'R`, which gives every step below in O(N^2).

use super::factor::factorise_into;
use super::problem::{
    ActiveSet, QpProblem, QpSettings, QpSolution, QpStatus, Side, StageRun, Start,
};
use crate::real::Real;

/// One working-set entry.
#[derive(Clone, Copy, Debug, Default)]
struct Entry {
    /// Constraint index: bounds `0..N`, rows `N..N + M`.
    c: usize,
    side: Side,
    /// Equalities stay in the working set and their multipliers are free.
    equality: bool,
}

/// A dense QP solver for `N` variables and `M` general rows, with its workspace inside.
///
/// Keep one per problem (inside the controller struct): it holds the previous working set for
/// warm starts and allocates nothing.
#[derive(Clone, Debug)]
pub struct DenseQpSolver<T, const N: usize, const M: usize> {
    /// Settings, used from the next solve on.
    pub settings: QpSettings<T>,
    /// `jc[k]` is column `k` of `J`.
    jc: [[T; N]; N],
    /// Whether `J0`, in `jc` at the start of a solve, is upper triangular.
    jc_triangular: bool,
    /// `r[i][j]`, upper triangular, the leading `q x q` block in use.
    r: [[T; N]; N],
    /// `1 / r[k][k]`: the triangular solves multiply by it, so that their recurrences wait
    /// on a multiplication per entry instead of a division.
    r_diag_inv: [T; N],
    /// The working set in the order of `R`'s columns, and its multipliers `u`.
    w: [Entry; N],
    u: [T; N],
    q: usize,
    z: [T; N],
    /// `J' n_p`, the primal step and `R^-1 d1`.
    d: [T; N],
    step: [T; N],
    rd: [T; N],
    iterations: usize,
    /// Membership of the working set; copied into the solution.
    member: ActiveSet<N, M>,
    /// Constraints passed over (degenerate rounding) until the working set next changes.
    passed: ActiveSet<N, M>,
    passed_any: bool,
    solution: QpSolution<T, N, M>,
    /// The estimated arithmetic of the last solve.
    operations: usize,
}

impl<T: Real, const N: usize, const M: usize> Default for DenseQpSolver<T, N, M> {
    fn default() -> Self {
        Self::new(QpSettings::for_size(N, M))
    }
}

impl<T: Real, const N: usize, const M: usize> DenseQpSolver<T, N, M> {
    /// All zero bits, the settings too (a cap of no iterations): a constant, so that a
    /// controller can be built in a `static` or a `Box` without passing through the stack, and
    /// its all-zero image costs no space in the binary. Not a usable solver until
    /// [`DenseQpSolver::prepare`] sets its settings.
    pub(crate) const BLANK: Self = Self {
        settings: QpSettings {
            max_iter: 0,
            primal_tol: T::ZERO,
            coarse_tol: T::ZERO,
            dependency_tol: T::ZERO,
            infeasibility_tol: T::ZERO,
        },
        jc: [[T::ZERO; N]; N],
        jc_triangular: false,
        r: [[T::ZERO; N]; N],
        r_diag_inv: [T::ZERO; N],
        w: [Entry {
            c: 0,
            side: Side::Inactive,
            equality: false,
        }; N],
        u: [T::ZERO; N],
        q: 0,
        z: [T::ZERO; N],
        d: [T::ZERO; N],
        step: [T::ZERO; N],
        rd: [T::ZERO; N],
        iterations: 0,
        member: ActiveSet::EMPTY,
        passed: ActiveSet::EMPTY,
        passed_any: false,
        solution: QpSolution::empty(QpStatus::Solved),
        operations: 0,
    };

    /// A solver with the given settings.
    pub fn new(settings: QpSettings<T>) -> Self {
        Self {
            settings,
            ..Self::BLANK
        }
    }

    /// Makes a [`DenseQpSolver::BLANK`] usable, in place: the settings for its size.
    pub(crate) fn prepare(&mut self) {
        self.settings = QpSettings::for_size(N, M);
    }

    /// The result of the last solve.
    pub fn solution(&self) -> &QpSolution<T, N, M> {
        &self.solution
    }

    /// The estimated arithmetic of the last solve ([`super::operations`], the Hessian
    /// taken as dense).
    pub fn operations(&self) -> usize {
        self.operations
    }

    /// The working set `Start::Previous` starts from, as
    /// [`DenseQpSolver::restore_warm_start`] takes it.
    pub fn warm_start(&self) -> ActiveSet<N, M> {
        self.solution.active
    }

    /// Makes `set` the working set `Start::Previous` starts from (a controller puts back
    /// the one it started a failed step with).
    pub fn restore_warm_start(&mut self, set: &ActiveSet<N, M>) {
        self.solution.active = *set;
    }

    /// Moves the working set `Start::Previous` starts from on by a stage
    /// ([`ActiveSet::shift`]).
    pub fn shift_warm_start(&mut self, nu: usize, blocks: &[usize], runs: &[StageRun]) {
        self.solution.active.shift(nu, blocks, runs);
    }

    /// Forgets the previous working set, so `Start::Previous` starts cold.
    pub fn reset(&mut self) {
        self.solution = QpSolution::empty(QpStatus::Solved);
    }

    /// Solves `qp`, factorising its Hessian first.
    pub fn solve(
        &mut self,
        qp: &QpProblem<T, N, M>,
        start: Start<'_, N, M>,
    ) -> &QpSolution<T, N, M> {
        let warm = self.warm_set(start);
        // A problem refused before the iterations reports none.
        self.iterations = 0;
        let status = match qp.check() {
            Err(status) => status,
            Ok(()) => match factorise_into(&qp.h, &mut self.jc) {
                Err(status) => status,
                Ok(()) => {
                    self.jc_triangular = true;
                    self.run(qp, warm.as_ref())
                }
            },
        };
        self.finish(qp, status);
        self.operations = super::operations(N, N, M, self.iterations, false);
        &self.solution
    }

    /// Solves `qp` with a factor of its Hessian computed earlier (`H` unchanged since).
    pub fn solve_factored(
        &mut self,
        qp: &QpProblem<T, N, M>,
        factor: &super::QpFactor<T, N>,
        start: Start<'_, N, M>,
    ) -> &QpSolution<T, N, M> {
        let warm = self.warm_set(start);
        // A problem refused before the iterations reports none.
        self.iterations = 0;
        let status = match qp.check() {
            Err(status) => status,
            Ok(()) => {
                self.jc = factor.l_inv;
                self.jc_triangular = factor.triangular;
                self.run(qp, warm.as_ref())
            }
        };
        self.finish(qp, status);
        self.operations = super::operations(N, N, M, self.iterations, true);
        &self.solution
    }

    fn warm_set(&self, start: Start<'_, N, M>) -> Option<ActiveSet<N, M>> {
        match start {
            Start::Cold => None,
            Start::Previous => Some(self.solution.active),
            Start::From(set) => Some(*set),
        }
    }

    /// The iterations proper; `self.jc` holds `L^-T` (by columns) on entry.
    ///
    /// Two phases. First, Goldfarb and Idnani's iterations with incremental updates of the
    /// point and multipliers, adding constraints violated by more than `coarse_tol`. Then the
    /// end game: the point is recomputed from the factorisation with refinement (`refresh`),
    /// constraints violated by more than `primal_tol` are added, each addition followed by
    /// another refresh. Verdicts (optimal; a dependent violated constraint that suggests
    /// infeasibility) are only taken on a refreshed point, so incremental rounding does not
    /// decide the outcome, and rounding-level violations do not drive the fast phase into
    /// degenerate cycles.
    fn run(&mut self, qp: &QpProblem<T, N, M>, warm: Option<&ActiveSet<N, M>>) -> QpStatus {
        self.iterations = 0;
        let z_unc = self.initial_point(qp, warm);
        let max_iter = self.settings.max_iter;
        let mut end_game = false;
        // With an empty working set the point is z_unc itself: nothing to refresh.
        let mut fresh = self.q == 0;
        // A restart before an infeasibility verdict happens once per candidate constraint
        // (until one is added), so a genuinely infeasible problem ends.
        let mut restarted_for = None;
        'outer: loop {
            let tol = if end_game {
                self.settings.primal_tol
            } else {
                self.settings.coarse_tol
            };
            let Some((p, side)) = self.most_violated(qp, tol) else {
                if !end_game {
                    if !fresh {
                        self.refresh(qp, &z_unc);
                        fresh = true;
                    }
                    end_game = true;
                    continue;
                }
                return self.verified(qp);
            };
            if self.iterations >= max_iter {
                return QpStatus::MaxIterations;
            }
            let (lo, hi) = qp.sides(p);
            let equality = lo == hi;
            let mut u_p = T::ZERO;
            // Step 2 of Goldfarb–Idnani: move towards satisfying p, dropping blocking
            // constraints, until p can be added.
            loop {
                let independent = self.direction(qp, p, side);
                let (t1, blocking) = self.dual_step_limit();
                let t2 = if independent {
                    // n_p' step = |d2|^2; clamp tiny negative lengths from rounding.
                    let d2 = self.d2_norm2();
                    (-self.slack(qp, p, side) / d2).max(T::ZERO)
                } else {
                    T::INFINITY
                };
                let t = t1.min(t2);
                if t == T::INFINITY {
                    // p depends on the working set and no multiplier can be released: a
                    // proof of infeasibility if p's miss is real. A clear miss decides at
                    // once. A small one may be rounding accumulated on the way: restart
                    // from the optimum of the current working set (without p), solved
                    // afresh, and decide when p comes back (once per p, so that the
                    // iterations end).
                    let bound = if side == Side::Upper { hi } else { lo };
                    let miss = -self.slack(qp, p, side);
                    let tol = self.settings.infeasibility_tol * bound_scale(bound);
                    let clear = miss > tol * T::from_f64(1e3);
                    if !clear && !fresh && restarted_for != Some(p) {
                        restarted_for = Some(p);
                        self.solve_working_set(qp, &z_unc);
                        self.refresh(qp, &z_unc);
                        fresh = true;
                        end_game = true;
                        continue 'outer;
                    }
                    if miss > tol {
                        return QpStatus::Infeasible;
                    }
                    self.passed.set(p, side);
                    self.passed_any = true;
                    continue 'outer;
                }
                self.iterations += 1;
                fresh = false;
                if independent {
                    for i in 0..N {
                        self.z[i] += t * self.step[i];
                    }
                }
                for k in 0..self.q {
                    self.u[k] -= t * self.rd[k];
                }
                u_p += t;
                if t2 <= t1 {
                    self.add(
                        Entry {
                            c: p,
                            side,
                            equality,
                        },
                        u_p,
                    );
                    restarted_for = None;
                    if end_game {
                        self.refresh(qp, &z_unc);
                        fresh = true;
                    }
                    continue 'outer;
                }
                // `t1` finite here, so a blocking constraint exists.
                if let Some(l) = blocking {
                    self.drop(l);
                }
                if self.iterations >= max_iter {
                    return QpStatus::MaxIterations;
                }
            }
        }
    }

    /// Refines point and multipliers of the current working set (at its optimum): one step
    /// on the working-set equations, then stationarity solved afresh. Should that reveal an
    /// inequality multiplier clearly of the wrong sign (the incremental path drifted, which
    /// happens on degenerate ill-conditioned problems), the constraint is dropped and the
    /// smaller working set solved again, as a warm start does; tiny negatives are rounding
    /// and clamped at zero. With an empty working set the point is `z_unc` itself.
    fn refresh(&mut self, qp: &QpProblem<T, N, M>, z_unc: &[T; N]) {
        loop {
            if self.q == 0 {
                self.z = *z_unc;
                return;
            }
            self.correct_working_set(qp);
            self.refine_stationarity(qp);
            let scale = self.u[..self.q].iter().fold(T::ONE, |m, u| m.max(u.abs()));
            let floor = -self.settings.coarse_tol * scale;
            let mut worst = None;
            let mut most_negative = floor;
            for k in 0..self.q {
                if !self.w[k].equality && self.u[k] < most_negative {
                    most_negative = self.u[k];
                    worst = Some(k);
                }
            }
            let Some(k) = worst else { break };
            self.drop(k);
            self.iterations += 1;
            self.solve_working_set(qp, z_unc);
        }
        for k in 0..self.q {
            if !self.w[k].equality {
                self.u[k] = self.u[k].max(T::ZERO);
            }
        }
    }

    /// The unconstrained minimum, then the optimum over the equalities and the warm set, with
    /// inequalities whose multiplier has the wrong sign dropped until the point is dual
    /// feasible (which is all the dual method needs to start from).
    fn initial_point(&mut self, qp: &QpProblem<T, N, M>, warm: Option<&ActiveSet<N, M>>) -> [T; N] {
        // z = -H^-1 g = -J J' g, with J = L^-T: when L is lower triangular, column k of J
        // (row k of L^-1) is zero below entry k, so each product takes half the work.
        let mut jg = [T::ZERO; N];
        let mut z_unc = [T::ZERO; N];
        if self.jc_triangular {
            for (k, col) in self.jc.iter().enumerate() {
                for i in 0..=k {
                    jg[k] += col[i] * qp.g[i];
                }
            }
            for (k, col) in self.jc.iter().enumerate() {
                let c = -jg[k];
                for i in 0..=k {
                    z_unc[i] += col[i] * c;
                }
            }
        } else {
            for (k, col) in self.jc.iter().enumerate() {
                jg[k] = super::problem::dot(col, &qp.g);
                let c = -jg[k];
                for (z, x) in z_unc.iter_mut().zip(col) {
                    *z += *x * c;
                }
            }
        }
        self.z = z_unc;
        self.q = 0;
        self.member = ActiveSet::EMPTY;
        self.passed = ActiveSet::EMPTY;
        self.passed_any = false;
        for c in 0..N + M {
            let (lo, hi) = qp.sides(c);
            if lo == hi {
                self.try_factor_in(
                    qp,
                    Entry {
                        c,
                        side: Side::Lower,
                        equality: true,
                    },
                );
            }
        }
        let Some(warm) = warm else {
            if self.q > 0 {
                self.solve_working_set(qp, &z_unc);
            }
            return z_unc;
        };
        for c in 0..N + M {
            let (lo, hi) = qp.sides(c);
            let side = warm.get(c);
            let usable = match side {
                Side::Inactive => false,
                Side::Lower => lo > -T::INFINITY,
                Side::Upper => hi < T::INFINITY,
            };
            if usable && lo != hi {
                self.try_factor_in(
                    qp,
                    Entry {
                        c,
                        side,
                        equality: false,
                    },
                );
            }
        }
        while self.q > 0 {
            self.solve_working_set(qp, &z_unc);
            let mut worst = None;
            let mut most_negative = T::ZERO;
            for k in 0..self.q {
                if !self.w[k].equality && self.u[k] < most_negative {
                    most_negative = self.u[k];
                    worst = Some(k);
                }
            }
            match worst {
                Some(k) => {
                    self.drop(k);
                    self.iterations += 1;
                }
                None => break,
            }
        }
        if self.q == 0 {
            self.z = z_unc;
        }
        z_unc
    }

    /// Multipliers and point of the equality-constrained problem over the working set:
    /// `R'R u = b_W - N_W' z_unc`, `z = z_unc + J1 R u`.
    fn solve_working_set(&mut self, qp: &QpProblem<T, N, M>, z_unc: &[T; N]) {
        self.z = *z_unc;
        self.u = [T::ZERO; N];
        self.correct_working_set(qp);
    }

    /// Moves `(z, u)` onto the working-set equations: with `v = R^-T (b_W - N_W' z)`,
    /// `z += J1 v`, `u += R^-1 v`. From `z_unc` this solves the working set's problem; from
    /// a nearby point it is a step of iterative refinement. The refinement matters when
    /// `|z_unc|` is much larger than `|z|` (ill-conditioned `H`, large multipliers): the
    /// first formula then cancels digits, and meets the working set only to `eps |z_unc|`.
    fn correct_working_set(&mut self, qp: &QpProblem<T, N, M>) {
        let q = self.q;
        let mut v = [T::ZERO; N];
        for k in 0..q {
            let e = self.w[k];
            let mut s = -slack_at(qp, e.c, e.side, &self.z);
            for i in 0..k {
                s -= self.r[i][k] * v[i];
            }
            v[k] = s * self.r_diag_inv[k];
        }
        let mut du = [T::ZERO; N];
        for k in (0..q).rev() {
            let mut s = v[k];
            for j in k + 1..q {
                s -= self.r[k][j] * du[j];
            }
            du[k] = s * self.r_diag_inv[k];
        }
        let dz = self.j_times(&v, 0, q, T::ONE);
        for i in 0..N {
            self.z[i] += dz[i];
            self.u[i] += du[i];
        }
    }

    /// Stationarity over the working set, recomputed: with `r = Hz + g`, move `z` by
    /// `-J2 J2' r` (within the working set's null space, so the working-set equations keep
    /// holding) and set `u = R^-1 J1' r`, the multipliers that solve `N_W u = Hz + g`. It
    /// removes the error `z` inherits from `z_unc` along the flat directions of `H` (what
    /// limits `f32`), and the error the incremental updates accumulate in `u` on long
    /// degenerate paths. Solving afresh rather than refining the old `u` matters: a
    /// residual `Hz + g - N_W u` with a badly wrong `u` cancels digits.
    fn refine_stationarity(&mut self, qp: &QpProblem<T, N, M>) {
        let mut r = qp.hessian_times(&self.z);
        for (ri, gi) in r.iter_mut().zip(qp.g.iter()) {
            *ri += *gi;
        }
        let mut jr = [T::ZERO; N];
        for (k, col) in self.jc.iter().enumerate() {
            jr[k] = super::problem::dot(col, &r);
        }
        let dz = self.j_times(&jr, self.q, N, -T::ONE);
        for i in 0..N {
            self.z[i] += dz[i];
        }
        for k in (0..self.q).rev() {
            let mut s = jr[k];
            for j in k + 1..self.q {
                s -= self.r[k][j] * self.u[j];
            }
            self.u[k] = s * self.r_diag_inv[k];
        }
    }

    /// `scale * sum_{k in from..to} J[:,k] x[k]`.
    fn j_times(&self, x: &[T; N], from: usize, to: usize, scale: T) -> [T; N] {
        let mut out = [T::ZERO; N];
        for k in from..to {
            let xk = x[k] * scale;
            for (o, j) in out.iter_mut().zip(self.jc[k].iter()) {
                *o += *j * xk;
            }
        }
        out
    }

    /// Adds `e` to the factorisation only (no step), if it is independent of the working set.
    fn try_factor_in(&mut self, qp: &QpProblem<T, N, M>, e: Entry) {
        if self.q < N && self.direction_only(qp, e.c, e.side) {
            self.add(e, T::ZERO);
        }
    }

    /// `Solved` if the point holds every constraint, the working set's included, to
    /// `infeasibility_tol` (rounding of well-scaled data stays far below it), else
    /// `Inaccurate`.
    fn verified(&self, qp: &QpProblem<T, N, M>) -> QpStatus {
        for c in 0..N + M {
            let (lo, hi) = qp.sides(c);
            let v = qp.value(c, &self.z);
            let tol = self.settings.infeasibility_tol;
            let below = lo - v > tol * bound_scale(lo);
            let above = v - hi > tol * bound_scale(hi);
            if below || above || v.is_nan() {
                return QpStatus::Inaccurate;
            }
        }
        QpStatus::Solved
    }

    /// The most violated constraint outside the working set, and the side it violates.
    fn most_violated(&self, qp: &QpProblem<T, N, M>, tol: T) -> Option<(usize, Side)> {
        let mut best = None;
        let mut worst = T::ZERO;
        for c in 0..N + M {
            if self.member.get(c) != Side::Inactive || self.passed.get(c) != Side::Inactive {
                continue;
            }
            let (lo, hi) = qp.sides(c);
            let v = qp.value(c, &self.z);
            let (miss, bound, side) = if v < lo {
                (lo - v, lo, Side::Lower)
            } else {
                (v - hi, hi, Side::Upper)
            };
            if miss > tol * T::ONE.max(bound.abs()) && miss > worst {
                worst = miss;
                best = Some((c, side));
            }
        }
        best
    }

    /// `n'z - b` for constraint `c` held at `side` (negative when violated).
    #[inline]
    fn slack(&self, qp: &QpProblem<T, N, M>, c: usize, side: Side) -> T {
        slack_at(qp, c, side, &self.z)
    }

    /// `d = J' n` for constraint `c` at `side`; true when `n` is independent of the working
    /// set: when the part of `d` outside the working set's span exceeds `dependency_tol`
    /// times `|d|`.
    fn direction_only(&mut self, qp: &QpProblem<T, N, M>, c: usize, side: Side) -> bool {
        let sign = if side == Side::Upper { -T::ONE } else { T::ONE };
        if c < N {
            for k in 0..N {
                self.d[k] = sign * self.jc[k][c];
            }
        } else {
            let a = &qp.a[c - N];
            for k in 0..N {
                self.d[k] = sign * super::problem::dot(&self.jc[k], a);
            }
        }
        let total: T = self.d.iter().fold(T::ZERO, |s, x| s + *x * *x);
        let tol = self.settings.dependency_tol;
        self.d2_norm2() > tol * tol * total
    }

    /// `d`, the primal step `J2 d2` (when independent) and the dual step `R^-1 d1`.
    fn direction(&mut self, qp: &QpProblem<T, N, M>, c: usize, side: Side) -> bool {
        let independent = self.direction_only(qp, c, side);
        self.step = if independent {
            self.j_times(&self.d, self.q, N, T::ONE)
        } else {
            [T::ZERO; N]
        };
        for k in (0..self.q).rev() {
            let mut s = self.d[k];
            for j in k + 1..self.q {
                s -= self.r[k][j] * self.rd[j];
            }
            self.rd[k] = s * self.r_diag_inv[k];
        }
        independent
    }

    fn d2_norm2(&self) -> T {
        self.d[self.q..].iter().fold(T::ZERO, |s, x| s + *x * *x)
    }

    /// The longest dual step keeping inequality multipliers non-negative, and which one blocks.
    fn dual_step_limit(&self) -> (T, Option<usize>) {
        let mut t1 = T::INFINITY;
        let mut blocking = None;
        for k in 0..self.q {
            if !self.w[k].equality && self.rd[k] > T::ZERO {
                let ratio = self.u[k] / self.rd[k];
                if ratio < t1 {
                    t1 = ratio;
                    blocking = Some(k);
                }
            }
        }
        (t1.max(T::ZERO), blocking)
    }

    /// Appends `e` (whose `d = J' n` is current) to the working set with multiplier `u`:
    /// Givens rotations fold `d[q..]` into `d[q]`, turning `J`'s columns alike.
    ///
    /// The rotation of `(d[k-1], d[k])` leaves the norm of the tail `d[k-1..]` in `d[k-1]`,
    /// so every rotation's length is known before the first: the square roots of the tail's
    /// running sums of squares, computed in a loop of their own. No rotation then waits on
    /// another's square root and divisions, which as one chain were most of an addition's
    /// time. A sum of squares that overflowed, or is so small that squares below the
    /// smallest normal number may have dropped out of it (under `1 / (MAX EPSILON^2)`),
    /// leaves its rotation to the scaled formula of its own pair.
    fn add(&mut self, e: Entry, u: T) {
        let q = self.q;
        // Past the last non-zero entry there is nothing to fold (a slack's normal is sparse).
        let end = (q..N)
            .rev()
            .find(|&k| self.d[k] != T::ZERO)
            .map_or(q, |k| k + 1);
        let mut tail = [T::ZERO; N];
        let mut sum = T::ZERO;
        for k in (q..end).rev() {
            sum += self.d[k] * self.d[k];
            tail[k] = sum;
        }
        let smallest = T::ONE / (T::MAX * T::EPSILON * T::EPSILON);
        for k in (q + 1..end).rev() {
            let (a, b) = (self.d[k - 1], self.d[k]);
            if b == T::ZERO {
                continue;
            }
            let squares = tail[k - 1];
            let (h, c, s) = if squares >= smallest && squares <= T::MAX {
                let h = squares.sqrt();
                let inv = T::ONE / h;
                (h, a * inv, b * inv)
            } else {
                givens(a, b)
            };
            self.d[k - 1] = h;
            self.d[k] = T::ZERO;
            rotate_columns(&mut self.jc, k - 1, c, s);
        }
        for i in 0..=q {
            self.r[i][q] = self.d[i];
        }
        self.r_diag_inv[q] = T::ONE / self.d[q];
        self.w[q] = e;
        self.u[q] = u;
        self.q = q + 1;
        self.member.set(e.c, e.side);
        self.clear_passed();
    }

    fn clear_passed(&mut self) {
        if self.passed_any {
            self.passed = ActiveSet::EMPTY;
            self.passed_any = false;
        }
    }

    /// Removes working-set entry `l`: its column leaves `R`, and Givens rotations on the rows
    /// of `R` (and the columns of `J`) restore the triangle.
    fn drop(&mut self, l: usize) {
        let q = self.q;
        self.member.set(self.w[l].c, Side::Inactive);
        self.clear_passed();
        for j in l..q - 1 {
            for i in 0..=j + 1 {
                self.r[i][j] = self.r[i][j + 1];
            }
            self.w[j] = self.w[j + 1];
            self.u[j] = self.u[j + 1];
        }
        for k in l..q - 1 {
            let (a, b) = (self.r[k][k], self.r[k + 1][k]);
            if b == T::ZERO {
                continue;
            }
            let (h, c, s) = givens(a, b);
            self.r[k][k] = h;
            self.r[k + 1][k] = T::ZERO;
            for j in k + 1..q - 1 {
                let (x, y) = (self.r[k][j], self.r[k + 1][j]);
                self.r[k][j] = c * x + s * y;
                self.r[k + 1][j] = c * y - s * x;
            }
            rotate_columns(&mut self.jc, k, c, s);
        }
        for k in l..q - 1 {
            self.r_diag_inv[k] = T::ONE / self.r[k][k];
        }
        self.q = q - 1;
    }

    /// Writes the solution: multipliers in the `Hz + g + y = 0` convention, the projection
    /// onto the simple bounds at the iteration cap, objective and row violation.
    fn finish(&mut self, qp: &QpProblem<T, N, M>, status: QpStatus) -> &QpSolution<T, N, M> {
        let mut sol = QpSolution::empty(status);
        sol.iterations = self.iterations;
        if status.is_usable() || status == QpStatus::Infeasible {
            sol.z = self.z;
            if status == QpStatus::MaxIterations {
                for i in 0..N {
                    sol.z[i] = sol.z[i].max(qp.lb[i]).min(qp.ub[i]);
                }
            }
        }
        if status.is_usable() {
            for k in 0..self.q {
                let e = self.w[k];
                let y = if e.side == Side::Upper {
                    self.u[k]
                } else {
                    -self.u[k]
                };
                if e.c < N {
                    sol.y_bounds[e.c] = y;
                } else {
                    sol.y_rows[e.c - N] = y;
                }
            }
            sol.active = self.member;
            sol.objective = qp.objective(&sol.z);
            sol.max_row_violation = qp.max_row_violation(&sol.z);
        } else {
            // A failed solve leaves the warm start as it was: a bad problem (a NaN, a
            // contradiction) must not change how the next good one starts.
            sol.active = self.solution.active;
        }
        self.solution = sol;
        &self.solution
    }
}

/// `(J[:,k], J[:,k+1]) <- (c J[:,k] + s J[:,k+1], c J[:,k+1] - s J[:,k])`.
#[inline]
fn rotate_columns<T: Real, const N: usize>(jc: &mut [[T; N]; N], k: usize, c: T, s: T) {
    let (left, right) = jc.split_at_mut(k + 1);
    let (a, b) = (&mut left[k], &mut right[0]);
    for i in 0..N {
        let (x, y) = (a[i], b[i]);
        a[i] = c * x + s * y;
        b[i] = c * y - s * x;
    }
}

/// `max(1, |x|)` for a bound `x`, the scale of its tolerance; bounds are never NaN (the
/// problem's check refuses them), so it needs no NaN test of its own. The constraint scan
/// (`most_violated`) keeps `Real::max`: there this select compiled to a branch the data
/// mispredicts, 15% slower for fewer instructions.
#[inline]
fn bound_scale<T: Real>(x: T) -> T {
    let a = x.abs();
    if a > T::ONE { a } else { T::ONE }
}

/// `n'z - b` for constraint `c` held at `side`, at `z` (negative when violated).
#[inline]
fn slack_at<T: Real, const N: usize, const M: usize>(
    qp: &QpProblem<T, N, M>,
    c: usize,
    side: Side,
    z: &[T; N],
) -> T {
    let (lo, hi) = qp.sides(c);
    let v = qp.value(c, z);
    match side {
        Side::Upper => hi - v,
        _ => v - lo,
    }
}

/// The Givens rotation taking `(a, b)`, `b != 0`, to `(h, 0)`: `(h, cos, sin)`, with `h =
/// |(a, b)|` computed scaled, so that it neither underflows (entries of `1e-229`, which a
/// condensed Hessian can hold, square to zero) nor overflows.
fn givens<T: Real>(a: T, b: T) -> (T, T, T) {
    let m = a.abs().max(b.abs());
    let (x, y) = (a / m, b / m);
    let h = m * (x * x + y * y).sqrt();
    (h, a / h, b / h)
}
