//! Products of the small fixed-size matrices a stage holds (states by states, states by
//! inputs), row-major `[[T; columns]; rows]`. The sizes are constants, so each product
//! compiles to straight-line code.

use crate::real::Real;

/// `a b`.
#[inline(always)]
pub(super) fn mul<T: Real, const R: usize, const K: usize, const C: usize>(
    a: &[[T; K]; R],
    b: &[[T; C]; K],
) -> [[T; C]; R] {
    let mut out = [[T::ZERO; C]; R];
    for (o, ar) in out.iter_mut().zip(a) {
        for (x, br) in ar.iter().zip(b) {
            for (oc, bc) in o.iter_mut().zip(br) {
                *oc += *x * *bc;
            }
        }
    }
    out
}

/// `a' b`.
#[inline(always)]
pub(super) fn mul_tn<T: Real, const K: usize, const R: usize, const C: usize>(
    a: &[[T; R]; K],
    b: &[[T; C]; K],
) -> [[T; C]; R] {
    let mut out = [[T::ZERO; C]; R];
    for (ar, br) in a.iter().zip(b) {
        for (o, x) in out.iter_mut().zip(ar) {
            for (oc, bc) in o.iter_mut().zip(br) {
                *oc += *x * *bc;
            }
        }
    }
    out
}

/// `a' v`.
#[inline(always)]
pub(super) fn mul_tv<T: Real, const K: usize, const R: usize>(
    a: &[[T; R]; K],
    v: &[T; K],
) -> [T; R] {
    let mut out = [T::ZERO; R];
    for (ar, x) in a.iter().zip(v) {
        for (o, y) in out.iter_mut().zip(ar) {
            *o += *x * *y;
        }
    }
    out
}

/// `a + b`, in place in `a`.
#[inline(always)]
pub(super) fn add<T: Real, const R: usize, const C: usize>(a: &mut [[T; C]; R], b: &[[T; C]; R]) {
    for (ar, br) in a.iter_mut().zip(b) {
        for (x, y) in ar.iter_mut().zip(br) {
            *x += *y;
        }
    }
}

/// `a - b`, in place in `a`.
#[inline(always)]
pub(super) fn sub<T: Real, const R: usize, const C: usize>(a: &mut [[T; C]; R], b: &[[T; C]; R]) {
    for (ar, br) in a.iter_mut().zip(b) {
        for (x, y) in ar.iter_mut().zip(br) {
            *x -= *y;
        }
    }
}

/// `a'`.
#[inline(always)]
pub(super) fn transpose<T: Real, const R: usize, const C: usize>(a: &[[T; C]; R]) -> [[T; R]; C] {
    let mut out = [[T::ZERO; R]; C];
    for (i, ar) in a.iter().enumerate() {
        for (j, x) in ar.iter().enumerate() {
            out[j][i] = *x;
        }
    }
    out
}

/// `L^-1` of the Cholesky factor `L` of the symmetric `h` (`h = L L'`, its lower triangle
/// read), lower triangular; `None` when a pivot is not above `floor` times the largest
/// diagonal entry (or is not a number).
pub(super) fn cholesky_inverse<T: Real, const K: usize>(
    h: &[[T; K]; K],
    floor: T,
) -> Option<[[T; K]; K]> {
    let max_diag = (0..K).fold(T::ZERO, |m, i| m.max(h[i][i].abs()));
    let mut l = [[T::ZERO; K]; K];
    let mut inv_diag = [T::ZERO; K];
    for j in 0..K {
        let mut d = h[j][j];
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        if d.is_nan() || !d.is_finite() || d <= floor * max_diag {
            return None;
        }
        let root = d.sqrt();
        l[j][j] = root;
        inv_diag[j] = T::ONE / root;
        for i in j + 1..K {
            let mut s = h[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            l[i][j] = s * inv_diag[j];
        }
    }
    // Forward substitution, column by column of the inverse.
    let mut inv = [[T::ZERO; K]; K];
    for c in 0..K {
        inv[c][c] = inv_diag[c];
        for i in c + 1..K {
            let mut s = T::ZERO;
            for k in c..i {
                s += l[i][k] * inv[k][c];
            }
            inv[i][c] = -s * inv_diag[i];
        }
    }
    Some(inv)
}
