//! The QP's data, settings and result types.

use crate::real::Real;

/// The data of one QP: `min 1/2 z'Hz + g'z` s.t. `lb <= z <= ub`, `lba <= A z <= uba`.
///
/// Matrices are stored row by row (`a[i]` is row `i` of `A`). `h` must be symmetric with both
/// triangles filled in: the factorisation reads its lower triangle, products read whole rows.
/// An absent bound is `-INFINITY` (lower) or `INFINITY` (upper).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpProblem<T, const N: usize, const M: usize> {
    /// Hessian, symmetric positive definite, both triangles stored.
    pub h: [[T; N]; N],
    /// Linear term.
    pub g: [T; N],
    /// Lower bounds on the variables.
    pub lb: [T; N],
    /// Upper bounds on the variables.
    pub ub: [T; N],
    /// General constraint rows.
    pub a: [[T; N]; M],
    /// Lower bounds on `A z`.
    pub lba: [T; M],
    /// Upper bounds on `A z`.
    pub uba: [T; M],
}

impl<T: Real, const N: usize, const M: usize> Default for QpProblem<T, N, M> {
    fn default() -> Self {
        Self::unconstrained()
    }
}

impl<T: Real, const N: usize, const M: usize> QpProblem<T, N, M> {
    /// All data zero, the bounds too (every one an equality at zero): a constant, so that a
    /// controller holding a QP can be built where it is kept (a `static`, a `Box`) rather
    /// than on the stack. [`QpProblem::remove_bounds`] makes it [`QpProblem::unconstrained`].
    pub const BLANK: Self = Self {
        h: [[T::ZERO; N]; N],
        g: [T::ZERO; N],
        lb: [T::ZERO; N],
        ub: [T::ZERO; N],
        a: [[T::ZERO; N]; M],
        lba: [T::ZERO; M],
        uba: [T::ZERO; M],
    };

    /// All data zero, every bound absent: fill in what the problem has.
    pub fn unconstrained() -> Self {
        let mut qp = Self::BLANK;
        qp.remove_bounds();
        qp
    }

    /// Makes every bound absent (`-INFINITY` below, `INFINITY` above), in place.
    pub fn remove_bounds(&mut self) {
        self.lb.fill(-T::INFINITY);
        self.ub.fill(T::INFINITY);
        self.lba.fill(-T::INFINITY);
        self.uba.fill(T::INFINITY);
    }

    /// The two sides of constraint `c` (bounds first, then rows).
    #[inline]
    pub(crate) fn sides(&self, c: usize) -> (T, T) {
        if c < N {
            (self.lb[c], self.ub[c])
        } else {
            (self.lba[c - N], self.uba[c - N])
        }
    }

    /// The value of constraint `c`'s expression at `z`.
    #[inline]
    pub(crate) fn value(&self, c: usize, z: &[T; N]) -> T {
        if c < N { z[c] } else { dot(&self.a[c - N], z) }
    }

    /// `H z` (`H` stored whole and symmetric), column by column over the non-zero entries of
    /// `z`: a soft QP's slacks are mostly zero.
    #[inline]
    pub fn hessian_times(&self, z: &[T; N]) -> [T; N] {
        let mut out = [T::ZERO; N];
        for (row, zj) in self.h.iter().zip(z.iter()) {
            if *zj == T::ZERO {
                continue;
            }
            for (o, h) in out.iter_mut().zip(row.iter()) {
                *o += *h * *zj;
            }
        }
        out
    }

    /// `A z`, over the non-zero entries of `z`.
    pub fn rows_times(&self, z: &[T; N]) -> [T; M] {
        let mut nonzero = [0usize; N];
        let mut count = 0;
        for (i, zi) in z.iter().enumerate() {
            if *zi != T::ZERO {
                nonzero[count] = i;
                count += 1;
            }
        }
        let mut out = [T::ZERO; M];
        for (o, row) in out.iter_mut().zip(self.a.iter()) {
            for &i in &nonzero[..count] {
                *o += row[i] * z[i];
            }
        }
        out
    }

    /// `acc + A' y`, row by row over the non-zero entries of `y` (inactive rows have none).
    pub fn add_rows_transpose_times(&self, y: &[T; M], acc: &mut [T; N]) {
        for (row, yr) in self.a.iter().zip(y.iter()) {
            if *yr == T::ZERO {
                continue;
            }
            for (o, a) in acc.iter_mut().zip(row.iter()) {
                *o += *a * *yr;
            }
        }
    }

    /// The objective `1/2 z'Hz + g'z`.
    pub fn objective(&self, z: &[T; N]) -> T {
        let hz = self.hessian_times(z);
        let mut f = T::ZERO;
        for i in 0..N {
            f += z[i] * (T::from_f64(0.5) * hz[i] + self.g[i]);
        }
        f
    }

    /// The largest violation of a general row by `z` (0 when all hold).
    pub fn max_row_violation(&self, z: &[T; N]) -> T {
        self.row_violations(z).fold(T::ZERO, |m, (_, v)| m.max(v))
    }

    /// The general rows `z` violates, with the amount: after `MaxIterations`, the rows that
    /// may still miss their bounds.
    pub fn row_violations<'a>(&'a self, z: &'a [T; N]) -> impl Iterator<Item = (usize, T)> + 'a {
        (0..M).filter_map(move |i| {
            let v = dot(&self.a[i], z);
            let miss = (self.lba[i] - v).max(v - self.uba[i]);
            (miss > T::ZERO).then_some((i, miss))
        })
    }

    /// Checks the data: `Err(NonFinite)` for a NaN or infinity where a finite number is
    /// needed (matrices, linear term, a lower bound of `+inf`, an upper bound of `-inf`, any
    /// NaN bound), `Err(Infeasible)` for a lower bound above its upper bound.
    pub(crate) fn check(&self) -> Result<(), QpStatus> {
        let finite = self.h.iter().all(|row| all_finite(row))
            && self.a.iter().all(|row| all_finite(row))
            && all_finite(&self.g);
        if !finite {
            return Err(QpStatus::NonFinite);
        }
        let (bad, infeasible) = bound_verdicts(&self.lb, &self.ub);
        let (bad_rows, infeasible_rows) = bound_verdicts(&self.lba, &self.uba);
        if bad | bad_rows {
            Err(QpStatus::NonFinite)
        } else if infeasible | infeasible_rows {
            Err(QpStatus::Infeasible)
        } else {
            Ok(())
        }
    }
}

/// Whether any pair of bounds is unusable (a NaN, a lower bound of `+inf`, an upper bound of
/// `-inf`), and whether any lower bound is above its upper bound: verdicts and-ed and or-ed
/// over the pairs, as [`all_finite`] does, rather than a branch per bound.
#[inline]
fn bound_verdicts<T: Real>(lower: &[T], upper: &[T]) -> (bool, bool) {
    lower
        .iter()
        .zip(upper)
        .fold((false, false), |(bad, infeasible), (lo, hi)| {
            let unusable = lo.is_nan() | hi.is_nan() | (*lo == T::INFINITY) | (*hi == -T::INFINITY);
            (bad | unusable, infeasible | (*lo > *hi))
        })
}

/// Whether every value is finite, without a branch per value: the verdicts are and-ed,
/// which (unlike a sum of floats) the compiler may reorder into vector operations instead of
/// one chain of additions.
#[inline]
pub(crate) fn all_finite<T: Real>(values: &[T]) -> bool {
    values.iter().fold(true, |ok, x| ok & x.is_finite())
}

#[inline]
pub(crate) fn dot<T: Real, const N: usize>(a: &[T; N], b: &[T; N]) -> T {
    let mut s = T::ZERO;
    for i in 0..N {
        s += a[i] * b[i];
    }
    s
}

/// How the solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QpStatus {
    /// Optimal: every constraint holds to the primal tolerance, multipliers have the right signs.
    Solved,
    /// The iteration cap was reached. `z` is the last iterate projected onto the simple
    /// bounds, so `lb <= z <= ub` holds; general rows may still be violated by up to
    /// `max_row_violation` (which ones: [`QpProblem::row_violations`]), and the iterate is
    /// the optimum over the current working set only.
    MaxIterations,
    /// No point satisfies the constraints (a lower bound above its upper bound, or a dual
    /// ray found by the iterations).
    Infeasible,
    /// A NaN or infinity where a finite number is needed.
    NonFinite,
    /// `H` is not (numerically) positive definite: its Cholesky factorisation failed.
    NotConvex,
    /// The iterations ended, but the point misses a constraint of its own working set by
    /// more than `infeasibility_tol`: rounding swamped the answer, as it does when the data
    /// are scaled beyond what `T` resolves (say `|g| ~ 1e300` against unit bounds).
    Inaccurate,
}

impl QpStatus {
    /// The solution can be used: `Solved`, or `MaxIterations` with the caveats given there.
    pub fn is_usable(self) -> bool {
        matches!(self, QpStatus::Solved | QpStatus::MaxIterations)
    }
}

/// Which side of a constraint is in the working set.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Side {
    /// Not in the working set.
    #[default]
    Inactive,
    /// Held at its lower bound (an equality is reported as `Lower` or `Upper`).
    Lower,
    /// Held at its upper bound.
    Upper,
}

/// The rows of one bound on a state or output, one per stage in order from `row`, and the
/// variables of their slacks from `slack` (one per row; `None` for a hard bound or one slack
/// for the horizon): what [`ActiveSet::shift`] moves on by a stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StageRun {
    /// The first row.
    pub row: usize,
    /// The rows.
    pub count: usize,
    /// The first row's slack variable, the others' following it.
    pub slack: Option<usize>,
}

/// A working set: the side held active for each bound and each row.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ActiveSet<const N: usize, const M: usize> {
    /// Per variable bound.
    pub bounds: [Side; N],
    /// Per general row.
    pub rows: [Side; M],
}

impl<const N: usize, const M: usize> Default for ActiveSet<N, M> {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl<const N: usize, const M: usize> ActiveSet<N, M> {
    /// No constraint active.
    pub const EMPTY: Self = Self {
        bounds: [Side::Inactive; N],
        rows: [Side::Inactive; M],
    };

    /// The side of constraint `c` (bounds first, then rows).
    #[inline]
    pub fn get(&self, c: usize) -> Side {
        if c < N {
            self.bounds[c]
        } else {
            self.rows[c - N]
        }
    }
    #[inline]
    pub(crate) fn set(&mut self, c: usize, side: Side) {
        if c < N {
            self.bounds[c] = side
        } else {
            self.rows[c - N] = side
        }
    }
    /// Moves the working set on by one stage, as [`crate::mpc::WarmStart::Shift`] moves the
    /// plan: the bounds of the first `nu * blocks.len()` variables (the moves, `nu` each,
    /// held `blocks[j]` stages) as the moves are shifted, and in each of `runs` (a bound's
    /// rows, one per stage in order, and their own slacks) each row's side and its slack's
    /// the next stage's, the last kept. A time-shifted problem's working set is mostly the
    /// last one's moved on: a bound that binds over a range of stages binds one stage
    /// earlier at the next step.
    pub fn shift(&mut self, nu: usize, blocks: &[usize], runs: &[StageRun]) {
        for (j, from) in crate::mpc::shift_sources(blocks, blocks.len()).enumerate() {
            for i in 0..nu {
                if from * nu + i < N {
                    self.bounds[j * nu + i] = self.bounds[from * nu + i];
                }
            }
        }
        for run in runs {
            for k in 0..run.count.saturating_sub(1) {
                if run.row + k + 1 < M {
                    self.rows[run.row + k] = self.rows[run.row + k + 1];
                }
                if let Some(s) = run.slack.filter(|s| s + k + 1 < N) {
                    self.bounds[s + k] = self.bounds[s + k + 1];
                }
            }
        }
    }

    /// How many constraints are active.
    pub fn count(&self) -> usize {
        self.bounds
            .iter()
            .chain(self.rows.iter())
            .filter(|s| **s != Side::Inactive)
            .count()
    }
}

/// Where a solve starts.
#[derive(Clone, Copy, Debug)]
pub enum Start<'a, const N: usize, const M: usize> {
    /// From the unconstrained minimum (with the equalities).
    Cold,
    /// From the working set of this solver's previous solve.
    Previous,
    /// From the given working set (e.g. kept from an earlier solve).
    From(&'a ActiveSet<N, M>),
}

/// Solver settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpSettings<T> {
    /// Iteration cap (additions and removals of working-set constraints).
    pub max_iter: usize,
    /// A constraint is violated when it misses its bound by more than this, relative to
    /// `max(1, |bound|)`: the accuracy of the answer.
    pub primal_tol: T,
    /// The same, during the fast first phase of the iterations (see
    /// [`DenseQpSolver`](super::DenseQpSolver)); at least `primal_tol`.
    pub coarse_tol: T,
    /// A constraint is linearly dependent on the working set when the part of its normal
    /// outside the working set's span (in the `H^-1` metric) is below this fraction of it.
    pub dependency_tol: T,
    /// A violated constraint that depends on the working set, with no multiplier left to
    /// release, proves infeasibility only when it misses by more than this (relative to
    /// `max(1, |bound|)`); a smaller miss is rounding in a degenerate vertex, and the
    /// constraint is passed over until the working set changes.
    pub infeasibility_tol: T,
}

impl<T: Real> QpSettings<T> {
    /// Defaults for `N` variables and `M` rows: a cap of `4 (N + M) + 20`, tolerances
    /// derived from the machine epsilon: primal `100 eps` (2.2e-14 in `f64`), coarse
    /// `sqrt(eps) / 10` (1.5e-9), dependency `sqrt(eps) / 100` (1.5e-10), infeasibility
    /// `10 sqrt(eps)` (1.5e-7).
    pub fn for_size(n: usize, m: usize) -> Self {
        let root = T::EPSILON.sqrt();
        Self {
            max_iter: 4 * (n + m) + 20,
            primal_tol: T::EPSILON * T::from_f64(100.0),
            coarse_tol: root * T::from_f64(1e-1),
            dependency_tol: root * T::from_f64(1e-2),
            infeasibility_tol: root * T::from_f64(10.0),
        }
    }
}

/// The result of a solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpSolution<T, const N: usize, const M: usize> {
    /// How the solve ended; the other fields are meaningful when [`QpStatus::is_usable`].
    pub status: QpStatus,
    /// The minimiser.
    pub z: [T; N],
    /// Multipliers of the variable bounds (positive at an upper bound, negative at a lower).
    pub y_bounds: [T; N],
    /// Multipliers of the general rows (same sign convention).
    pub y_rows: [T; M],
    /// The final working set, for warm-starting the next solve.
    pub active: ActiveSet<N, M>,
    /// `1/2 z'Hz + g'z`.
    pub objective: T,
    /// Working-set changes made (each addition or removal counts one).
    pub iterations: usize,
    /// The largest violation of a general row by `z` (0 up to rounding when `Solved`).
    pub max_row_violation: T,
}

impl<T: Real, const N: usize, const M: usize> QpSolution<T, N, M> {
    pub(crate) const fn empty(status: QpStatus) -> Self {
        Self {
            status,
            z: [T::ZERO; N],
            y_bounds: [T::ZERO; N],
            y_rows: [T::ZERO; M],
            active: ActiveSet::EMPTY,
            objective: T::ZERO,
            iterations: 0,
            max_row_violation: T::ZERO,
        }
    }
}
