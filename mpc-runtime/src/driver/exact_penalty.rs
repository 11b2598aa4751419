//! The pure exact penalty of soft bounds declared `soft(w, l2 = 0)`: `w s` per slack with no
//! quadratic term. Its QP Hessian is singular in those slacks, which the dual active-set
//! solver cannot take, so the QP is first solved with the default quadratic weight on them
//! (a regularisation, [`SOFT_L2_PER_L1`] times `w`). Where that answer leaves every such
//! slack at zero it is already exact (the quadratic term has no gradient there). Otherwise,
//! as a primal active set over those soft rows, each row either pays (its row dropped, `w`
//! times the row's gradient added to the moves' linear term) or holds (its slack fixed at
//! zero, the row hard), and the QP is solved again until the answer agrees with the split:
//! every paying row violated, every holding row's multiplier within its weight. Those are the
//! KKT conditions of the pure penalty, so the answer is its exact minimiser.

use super::{Kernels, QpBackend, Solver};
use crate::mpc::SOFT_L2_PER_L1;
use crate::qp::{QpSolution, QpStatus, Side};
use crate::real::Real;

/// The most re-solves of the split before the answer is given up as not exact.
const MAX_PASSES: usize = 50;

impl<T, K, Q, const NU: usize, const NC: usize, const NUC: usize, const N: usize, const M: usize>
    Solver<T, K, Q, NU, NC, NUC, N, M>
where
    T: Real,
    K: Kernels<T, NU, NC, N, M>,
    Q: QpBackend<T, N, M>,
{
    /// The current QP's answer and the solver's estimated arithmetic: the backend's, exact
    /// for the pure exact penalty where the kernels declare one ([`Kernels::EXACT_PENALTY`]).
    /// An answer the split could not settle is the regularised one, `MaxIterations`.
    pub(super) fn solve_qp(&mut self) -> (QpSolution<T, N, M>, usize) {
        if K::EXACT_PENALTY.is_empty() {
            let solution = *self.backend.solve_qp(&self.qp, self.kernels.factor());
            return (solution, self.backend.qp_operations());
        }
        for v in Self::pure_slacks() {
            self.qp.h[v][v] = T::from_f64(2.0 * SOFT_L2_PER_L1) * self.qp.g[v];
        }
        let regularised = *self.backend.solve_qp(&self.qp, self.kernels.factor());
        let mut operations = self.backend.qp_operations();
        let mut pays = [false; N];
        for v in Self::pure_slacks() {
            pays[v] = regularised.z[v] > T::ZERO;
        }
        let answer = if !regularised.status.is_usable() || !pays.contains(&true) {
            regularised
        } else {
            self.settle_split(&mut pays, &mut operations)
                .unwrap_or(QpSolution {
                    status: QpStatus::MaxIterations,
                    ..regularised
                })
        };
        for v in Self::pure_slacks() {
            self.qp.h[v][v] = T::ZERO;
        }
        let mut answer = answer;
        if answer.status.is_usable() {
            answer.objective = self.qp.objective(&answer.z);
        }
        (answer, operations)
    }

    /// The pure-penalty slacks' variables.
    fn pure_slacks() -> impl Iterator<Item = usize> {
        K::EXACT_PENALTY
            .iter()
            .flat_map(|(first, count)| *first..*first + *count)
    }

    /// Re-solves the split `pays` until it agrees with its answer; the answer in the full
    /// problem's terms (the slacks at the violations, the paying rows' multipliers at their
    /// weights), or `None` when a solve fails or the passes run out. The QP is as it was
    /// either way.
    fn settle_split(
        &mut self,
        pays: &mut [bool; N],
        operations: &mut usize,
    ) -> Option<QpSolution<T, N, M>> {
        let (g, lba, uba) = (self.qp.g, self.qp.lba, self.qp.uba);
        let mut settled = None;
        for _ in 0..MAX_PASSES {
            self.split(pays);
            let solution = *self.backend.solve_qp(&self.qp, self.kernels.factor());
            *operations += self.backend.qp_operations();
            (self.qp.g, self.qp.lba, self.qp.uba) = (g, lba, uba);
            if !solution.status.is_usable() {
                break;
            }
            if !self.flip(pays, &solution) {
                settled = Some(self.unsplit(pays, solution));
                break;
            }
        }
        for v in Self::pure_slacks() {
            (self.qp.lb[v], self.qp.ub[v]) = (T::ZERO, T::INFINITY);
        }
        settled
    }

    /// Slack `v`'s row, the row's coefficient of it (`-1` on an upper side, `1` on a lower),
    /// its limit, and the slack's weight.
    fn soft_row(&self, v: usize) -> (usize, T, T, T) {
        // The macro gives a pure penalty's slack a row of its own (no `per_horizon`), so
        // its run is found.
        let r = K::SOFT_SIDES
            .iter()
            .find(|(_, rows, slack, shared)| !shared && (*slack..*slack + *rows).contains(&v))
            .map_or(v - NUC, |(first, _, slack, _)| first + (v - slack));
        let sign = self.qp.a[r][v];
        let limit = if sign < T::ZERO {
            self.qp.uba[r]
        } else {
            self.qp.lba[r]
        };
        (r, sign, limit, self.qp.g[v])
    }

    /// Each pure slack fixed at zero; a paying one's row dropped and its penalty's gradient
    /// in the moves added to `g`.
    fn split(&mut self, pays: &[bool; N]) {
        for v in Self::pure_slacks() {
            let (r, sign, _, w) = self.soft_row(v);
            (self.qp.lb[v], self.qp.ub[v]) = (T::ZERO, T::ZERO);
            if pays[v] {
                for c in 0..NUC {
                    self.qp.g[c] -= w * sign * self.qp.a[r][c];
                }
                (self.qp.lba[r], self.qp.uba[r]) = (-T::INFINITY, T::INFINITY);
            }
        }
    }

    /// The slack `v` makes at the moves of `z`: how far its row lies beyond its limit.
    fn violation_at(&self, v: usize, z: &[T; N]) -> T {
        let (r, sign, limit, _) = self.soft_row(v);
        let mut value = T::ZERO;
        for c in 0..NUC {
            value += self.qp.a[r][c] * z[c];
        }
        sign * (limit - value)
    }

    /// The reduced cost of a holding slack at zero, `w + sign y_r`: negative when its row's
    /// multiplier exceeds the weight.
    fn reduced_cost(&self, v: usize, solution: &QpSolution<T, N, M>) -> T {
        let (r, sign, _, w) = self.soft_row(v);
        w + sign * solution.y_rows[r]
    }

    /// Moves each row the answer disagrees with to the other side of the split: a paying row
    /// the answer keeps, a holding row whose multiplier exceeds its weight. Whether any moved.
    fn flip(&self, pays: &mut [bool; N], solution: &QpSolution<T, N, M>) -> bool {
        let mut moved = false;
        for v in Self::pure_slacks() {
            let (_, _, limit, w) = self.soft_row(v);
            let wrong = if pays[v] {
                self.violation_at(v, &solution.z) < -T::from_f64(1e-9) * (T::ONE + limit.abs())
            } else {
                self.reduced_cost(v, solution) < -T::from_f64(1e-9) * (T::ONE + w)
            };
            if wrong {
                pays[v] = !pays[v];
                moved = true;
            }
        }
        moved
    }

    /// The split's answer as the full problem's: a paying slack at its row's violation, its
    /// row active with the multiplier `-sign w` and the slack's bound free; a holding slack
    /// at zero, its bound's multiplier closing its stationarity.
    fn unsplit(&self, pays: &[bool; N], mut solution: QpSolution<T, N, M>) -> QpSolution<T, N, M> {
        for v in Self::pure_slacks() {
            let (r, sign, _, w) = self.soft_row(v);
            if pays[v] {
                solution.z[v] = self.violation_at(v, &solution.z).max(T::ZERO);
                solution.y_rows[r] = -sign * w;
                solution.y_bounds[v] = T::ZERO;
                solution.active.bounds[v] = Side::Inactive;
                solution.active.rows[r] = if sign < T::ZERO {
                    Side::Upper
                } else {
                    Side::Lower
                };
            } else {
                solution.z[v] = T::ZERO;
                solution.y_bounds[v] = -self.reduced_cost(v, &solution).max(T::ZERO);
                solution.active.bounds[v] = Side::Lower;
            }
        }
        solution.max_row_violation = self.qp.max_row_violation(&solution.z);
        solution
    }
}
