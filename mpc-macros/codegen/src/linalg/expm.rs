//! The matrix exponential by scaling and squaring with a diagonal Padé approximant.

use super::Matrix;

/// The degree of the Padé approximant: with the scaled matrix's norm at most 1/2, the
/// (6, 6) approximant's truncation error is about 2e-17 relative (Moler & Van Loan, method
/// 3), below rounding.
const DEGREE: usize = 6;

/// `exp(a)`: `a` scaled by `2^-s` until its infinity norm is at most 1/2, the (6, 6) Padé
/// approximant `D^-1 N` of the scaled matrix, squared `s` times. `None` when `a` is not
/// finite.
pub fn expm(a: &Matrix) -> Option<Matrix> {
    if !a.is_finite() {
        return None;
    }
    let n = a.rows();
    let norm = a.norm_inf();
    let squarings = if norm > 0.5 {
        (norm / 0.5).log2().ceil() as i32
    } else {
        0
    };
    let x = a.scale(0.5f64.powi(squarings));
    // c_k = (2q - k)! q! / ((2q)! k! (q - k)!), from c_0 = 1 by the ratio of consecutive terms.
    let q = DEGREE as f64;
    let mut c = 1.0;
    let mut power = Matrix::identity(n);
    let mut numerator = Matrix::identity(n);
    let mut denominator = Matrix::identity(n);
    for k in 1..=DEGREE {
        let kf = k as f64;
        c *= (q - kf + 1.0) / (kf * (2.0 * q - kf + 1.0));
        power = power.mul(&x);
        numerator = numerator.add_scaled(c, &power);
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        denominator = denominator.add_scaled(sign * c, &power);
    }
    let mut e = denominator.solve(&numerator)?;
    for _ in 0..squarings {
        e = e.mul(&e);
    }
    e.is_finite().then_some(e)
}
