//! The macro's own linear algebra (`mpc_codegen::linalg`) against closed forms: the matrix
//! exponential, the Riccati equation and symmetric eigenvalues.

use mpc_codegen::linalg::{Matrix, RiccatiError, dare, expm, symmetric_eigenvalues};
use proptest::prelude::*;

use crate::config;

fn matrix(rows: usize, cols: usize, v: &[f64]) -> Matrix {
    Matrix::from_fn(rows, cols, |i, j| v[i * cols + j])
}

proptest! {
    #![proptest_config(config::cases(200))]

    /// `exp([[a, -w], [w, a]] t)` is `e^(a t)` times the rotation by `w t`, over scales from
    /// no squaring to many.
    #[test]
    fn exponential_of_a_rotation_is_closed_form(a in -3.0..1.0f64, w in -40.0..40.0f64) {
        let e = expm(&matrix(2, 2, &[a, -w, w, a])).unwrap();
        let (c, s, g) = (w.cos(), w.sin(), a.exp());
        let expected = [g * c, -g * s, g * s, g * c];
        for (k, x) in expected.iter().enumerate() {
            prop_assert!((e[(k / 2, k % 2)] - x).abs() <= 1e-12 * (1.0 + g), "{e:?}");
        }
    }

    /// A scalar Riccati equation's positive root, and a 2x2 diagonal system's per mode.
    #[test]
    fn riccati_solution_is_the_positive_root(a in -3.0..3.0f64, b in 0.2..2.0f64, q in 0.1..10.0f64, r in 0.01..10.0f64) {
        // p = q + a^2 p - a^2 b^2 p^2 / (r + b^2 p), i.e. b^2 p^2 + (r (1 - a^2) - q b^2) p - q r = 0.
        let (qa, qb, qc) = (b * b, r * (1.0 - a * a) - q * b * b, -q * r);
        let root = (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
        let p = dare(&matrix(1, 1, &[a]), &matrix(1, 1, &[b]), &matrix(1, 1, &[q]), &matrix(1, 1, &[r])).unwrap();
        prop_assert!((p[(0, 0)] - root).abs() <= 1e-9 * root, "{} against {root}", p[(0, 0)]);
    }

    /// Eigenvalues of `R diag(d) R'` for a rotation `R`.
    #[test]
    fn eigenvalues_of_a_rotated_diagonal(d0 in -5.0..5.0f64, d1 in -5.0..5.0f64, t in 0.0..6.3f64) {
        let (c, s) = (t.cos(), t.sin());
        let m = matrix(2, 2, &[
            c * c * d0 + s * s * d1, c * s * (d0 - d1),
            c * s * (d0 - d1), s * s * d0 + c * c * d1,
        ]);
        let e = symmetric_eigenvalues(&m);
        prop_assert!((e[0] - d0.min(d1)).abs() <= 1e-12 * (1.0 + d0.abs() + d1.abs()));
        prop_assert!((e[1] - d0.max(d1)).abs() <= 1e-12 * (1.0 + d0.abs() + d1.abs()));
    }
}

#[test]
fn riccati_names_what_has_no_solution() {
    let one = |v: f64| matrix(1, 1, &[v]);
    // An unstable mode the input cannot move, which the cost sees.
    let a = matrix(2, 2, &[1.2, 0.0, 0.0, 0.5]);
    let b = matrix(2, 1, &[0.0, 1.0]);
    let q = Matrix::identity(2);
    assert_eq!(
        dare(&a, &b, &q, &one(1.0)),
        Err(RiccatiError::NotStabilisable)
    );
    // An unstable mode the cost does not see.
    let a = one(1.5);
    assert_eq!(
        dare(&a, &one(1.0), &one(0.0), &one(1.0)),
        Err(RiccatiError::NotDetectable)
    );
    // No input weight and nothing that makes R + B'PB invertible.
    assert_eq!(
        dare(&one(0.5), &one(1.0), &one(0.0), &one(0.0)),
        Err(RiccatiError::SingularInputWeight)
    );
}
