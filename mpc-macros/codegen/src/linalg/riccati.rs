//! The discrete algebraic Riccati equation, for the LQR terminal weight.

use super::{Matrix, is_schur_stable};

/// Iterations of the Riccati recursion before it is declared not to converge: it converges
/// linearly, at the square of the closed loop's spectral radius per step.
const MAX_ITERATIONS: usize = 100_000;

/// Why the Riccati equation has no stabilising solution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RiccatiError {
    /// `R + B'PB` is singular: an input without weight that the cost does not see.
    SingularInputWeight,
    /// The recursion diverges or does not settle: a mode the cost sees and the inputs cannot
    /// steer, unstable or on the unit circle.
    NotStabilisable,
    /// The recursion settles but its feedback leaves a mode unstable: a mode the cost does
    /// not see (or the inputs cannot steer) grows.
    NotDetectable,
}

/// The feedback `K = (R + B'PB)^-1 B'PA` of `P` (`u = -K x`), if `R + B'PB` is invertible.
pub fn gain(a: &Matrix, b: &Matrix, r: &Matrix, p: &Matrix) -> Option<Matrix> {
    let pb = p.mul(b);
    let s = r.add_scaled(1.0, &b.transpose().mul(&pb));
    s.solve(&pb.transpose().mul(a))
}

/// The stabilising solution `P` of `P = Q + A'PA - A'PB (R + B'PB)^-1 B'PA`, by the
/// recursion from `P = Q` to a fixed point (a relative change below 1e-13), then checked: the
/// feedback `K = (R + B'PB)^-1 B'PA` makes `A - BK` stable. `Q` and `R` symmetric, `Q`
/// positive semidefinite.
pub fn dare(a: &Matrix, b: &Matrix, q: &Matrix, r: &Matrix) -> Result<Matrix, RiccatiError> {
    let at = a.transpose();
    let mut p = q.clone();
    for _ in 0..MAX_ITERATIONS {
        let k = gain(a, b, r, &p).ok_or(RiccatiError::SingularInputWeight)?;
        let closed = a.add_scaled(-1.0, &b.mul(&k));
        let next = q.add_scaled(1.0, &at.mul(&p).mul(&closed)).symmetric_part();
        if !next.is_finite() || next.max_abs() > 1e12 * (1.0 + q.max_abs() + r.max_abs()) {
            return Err(RiccatiError::NotStabilisable);
        }
        let change = next.add_scaled(-1.0, &p).max_abs();
        p = next;
        if change <= 1e-13 * p.max_abs() {
            return if is_schur_stable(&closed) {
                Ok(p)
            } else {
                Err(RiccatiError::NotDetectable)
            };
        }
    }
    Err(RiccatiError::NotStabilisable)
}
