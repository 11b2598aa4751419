//! The positive semidefinite part of a small symmetric matrix, for the generalised
//! Gauss–Newton terms of penalties: `S' [Hess phi]_+ S` needs `[Hess phi]_+`, the Hessian
//! with its negative eigenvalues set to zero, so the QP stays convex wherever the penalty
//! is not.
//!
//! Cyclic Jacobi rotations (Golub & Van Loan, 8.5): exact for `N = 1`, backward stable,
//! and cheap for the few arguments a penalty has (two for an obstacle: the position).

use crate::real::Real;

/// `[A]_+` for a symmetric `A`, given and returned as its packed lower triangle (`a[i][j]`,
/// `j <= i`, row by row: `L = N (N + 1) / 2` entries). Non-finite input gives non-finite
/// output (the caller checks).
pub fn clip_psd<T: Real, const N: usize, const L: usize>(packed: &[T; L]) -> [T; L] {
    floor_eigenvalues::<T, N, L>(packed, T::ZERO)
}

/// `A` with every eigenvalue below `floor` (`>= 0`) raised to it, given and returned as its
/// packed lower triangle: the exact-Hessian SQP's convexification of its condensed Hessian
/// (acados' `PROJECT`), positive definite for a positive `floor` so the QP's minimiser is
/// unique. As given when already above the floor; non-finite input gives non-finite output.
pub fn floor_eigenvalues<T: Real, const N: usize, const L: usize>(
    packed: &[T; L],
    floor: T,
) -> [T; L] {
    debug_assert_eq!(L, N * (N + 1) / 2, "a packed lower triangle");
    // Already packed for the closed form.
    if N == 2 {
        return floor_2(packed, floor);
    }
    let mut a = [[T::ZERO; N]; N];
    let mut k = 0;
    for i in 0..N {
        for j in 0..=i {
            a[i][j] = packed[k];
            a[j][i] = packed[k];
            k += 1;
        }
    }
    floor_matrix(&mut a, floor);
    let mut out = [T::ZERO; L];
    let mut k = 0;
    for i in 0..N {
        for j in 0..=i {
            out[k] = a[i][j];
            k += 1;
        }
    }
    out
}

/// [`floor_eigenvalues`] on a whole symmetric matrix, in place: in closed form for `N = 2`,
/// else cyclic Jacobi sweeps until the off-diagonal part is at rounding, then
/// `A = V diag(max(d, floor)) V'`.
fn floor_matrix<T: Real, const N: usize>(a: &mut [[T; N]; N], floor: T) {
    if N == 2 {
        let f = floor_2(&[a[0][0], a[1][0], a[1][1]], floor);
        (a[0][0], a[1][0], a[0][1], a[1][1]) = (f[0], f[1], f[1], f[2]);
        return;
    }
    let mut v = [[T::ZERO; N]; N];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = T::ONE;
    }
    let two = T::ONE + T::ONE;
    let mut total = T::ZERO;
    for row in a.iter() {
        for x in row {
            total += *x * *x;
        }
    }
    for _sweep in 0..64 {
        let mut off = T::ZERO;
        for p in 0..N {
            for q in p + 1..N {
                off += a[p][q] * a[p][q];
            }
        }
        // Converged (or NaN, which no rotation cures).
        if off <= T::EPSILON * T::EPSILON * total || off.is_nan() {
            break;
        }
        for p in 0..N {
            for q in p + 1..N {
                if a[p][q] == T::ZERO {
                    continue;
                }
                // The rotation that zeroes a[p][q]: t = tan(angle), the smaller root.
                let theta = (a[q][q] - a[p][p]) / (two * a[p][q]);
                let sign = if theta >= T::ZERO { T::ONE } else { -T::ONE };
                let t = sign / (theta.abs() + (theta * theta + T::ONE).sqrt());
                let c = T::ONE / (t * t + T::ONE).sqrt();
                let s = t * c;
                for r in 0..N {
                    let (arp, arq) = (a[r][p], a[r][q]);
                    a[r][p] = c * arp - s * arq;
                    a[r][q] = s * arp + c * arq;
                }
                for r in 0..N {
                    let (apr, aqr) = (a[p][r], a[q][r]);
                    a[p][r] = c * apr - s * aqr;
                    a[q][r] = s * apr + c * aqr;
                }
                for row in v.iter_mut() {
                    let (vp, vq) = (row[p], row[q]);
                    row[p] = c * vp - s * vq;
                    row[q] = s * vp + c * vq;
                }
            }
        }
    }
    // A = V diag(d) V', the eigenvalues raised to the floor.
    let d: [T; N] = core::array::from_fn(|e| a[e][e].max(floor));
    for i in 0..N {
        for j in 0..=i {
            let mut x = T::ZERO;
            for e in 0..N {
                x += v[i][e] * d[e] * v[j][e];
            }
            a[i][j] = x;
            a[j][i] = x;
        }
    }
}

/// [`floor_eigenvalues`] for `N = 2` (an obstacle's position), in closed form: as given when
/// already above the floor (`A - floor I` with non-negative diagonal and determinant), else
/// the one Jacobi rotation that diagonalises it and its eigenvalues raised to the floor.
fn floor_2<T: Real, const L: usize>(packed: &[T; L], floor: T) -> [T; L] {
    let (a, b, c) = (packed[0], packed[1], packed[2]);
    let (af, cf) = (a - floor, c - floor);
    if af >= T::ZERO && cf >= T::ZERO && af * cf >= b * b {
        return *packed;
    }
    let mut out = [T::ZERO; L];
    if b == T::ZERO {
        (out[0], out[2]) = (a.max(floor), c.max(floor));
        // NaN stays NaN (the caller checks).
        if a.is_nan() || c.is_nan() {
            (out[0], out[2]) = (a, c);
        }
        return out;
    }
    // The rotation that zeroes b: t = tan(angle), the smaller root; eigenvalues
    // a - t b (vector (cs, -sn)) and c + t b (vector (sn, cs)).
    let two = T::ONE + T::ONE;
    let theta = (c - a) / (two * b);
    let sign = if theta >= T::ZERO { T::ONE } else { -T::ONE };
    let t = sign / (theta.abs() + (theta * theta + T::ONE).sqrt());
    let cs = T::ONE / (t * t + T::ONE).sqrt();
    let sn = t * cs;
    let (d0, d1) = ((a - t * b).max(floor), (c + t * b).max(floor));
    out[0] = cs * cs * d0 + sn * sn * d1;
    out[1] = cs * sn * (d1 - d0);
    out[2] = sn * sn * d0 + cs * cs * d1;
    out
}

/// Whether the leading `K x K` block of `h` has an eigenvalue below [`RELATIVE_FLOOR`] times
/// its largest entry, so that [`convexify_block`] would raise it: the Cholesky factorisation
/// of the block minus that floor fails (a NaN counts as indefinite).
pub fn indefinite_block<T: Real, const N: usize, const K: usize>(h: &[[T; N]; N]) -> bool {
    let mut scale = T::ZERO;
    for a in 0..K {
        for b in 0..=a {
            scale = scale.max(h[a][b].abs());
        }
    }
    let floor = T::from_f64(RELATIVE_FLOOR) * scale;
    let mut l = [[T::ZERO; K]; K];
    for j in 0..K {
        let mut d = h[j][j] - floor;
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        // Not positive, or NaN.
        if d <= T::ZERO || d.is_nan() {
            return true;
        }
        let d = d.sqrt();
        l[j][j] = d;
        for i in j + 1..K {
            let mut s = h[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            l[i][j] = s / d;
        }
    }
    false
}

/// The eigenvalue floor of [`convexify_block`], relative to the block's largest entry.
pub const RELATIVE_FLOOR: f64 = 1e-6;

/// Makes the leading `K x K` block of a QP's Hessian `h` positive definite: its eigenvalues
/// below [`RELATIVE_FLOOR`] times its largest entry are raised to that floor
/// ([`floor_eigenvalues`]); a block already above it ([`indefinite_block`] false) is left
/// as it is. The exact-Hessian SQP's convexification: where the exact Hessian is positive
/// definite, the QP is its Newton model; elsewhere, a convex one (the caller
/// forms the QP's linear term from the gradient after this, so the model keeps it).
pub fn convexify_block<T: Real, const N: usize, const K: usize>(h: &mut [[T; N]; N]) {
    // Above the floor already: nothing to raise (and no eigendecomposition to pay for).
    if !indefinite_block::<T, N, K>(h) {
        return;
    }
    let mut block = [[T::ZERO; K]; K];
    let mut scale = T::ZERO;
    for a in 0..K {
        for b in 0..K {
            block[a][b] = h[a][b];
            scale = scale.max(h[a][b].abs());
        }
    }
    floor_matrix(&mut block, T::from_f64(RELATIVE_FLOOR) * scale);
    for a in 0..K {
        for b in 0..K {
            h[a][b] = block[a][b];
        }
    }
}
