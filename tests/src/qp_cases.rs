//! Random QPs with a known answer, for the property tests and the benchmarks.
//!
//! A feasible case is built backwards from its KKT conditions: pick the minimiser `z*`, the
//! active constraints and their multipliers (some zero: weakly active), put every active
//! bound exactly at `z*` and every inactive one at a random distance, then set
//! `g = -H z* - y_bounds - A'y_rows`. `z*` is then the unique minimiser, whatever solver
//! looks at it. Degenerate structure is added on purpose: duplicated rows, equality rows,
//! twin Hessian columns whose bounds go active together (as two thrusters on one side of
//! the ASR). An infeasible case carries a Farkas certificate with a margin.

use mpc_runtime::reference::qp::DenseQpData;
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// How a case is made.
#[derive(Clone, Debug)]
pub struct CaseSpec {
    /// Variables, at least 1.
    pub n: usize,
    /// General rows.
    pub m: usize,
    /// log10 of the Hessian's condition number.
    pub log10_cond: f64,
    /// Fraction of variables with bounds.
    pub bounded: f64,
    /// Probability that a bound or row is active at the optimum.
    pub active: f64,
    /// Probability that an active constraint has a zero multiplier.
    pub weak: f64,
    /// Number of equality rows (at most `min(n, m)` are made).
    pub equalities: usize,
    /// Number of rows that copy an earlier row.
    pub duplicates: usize,
    /// Make variables 0 and 1 twins (identical Hessian columns up to regularisation, identical
    /// bounds, active together).
    pub twins: bool,
    /// Make the case infeasible, and how.
    pub infeasible: Option<Infeasibility>,
    /// Seed of everything random.
    pub seed: u64,
}

/// Kinds of infeasibility certificate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Infeasibility {
    /// Rows `a_1 .. a_k` and `a_{k+1} = -sum y_i a_i / y_{k+1}` with `y > 0` and upper bounds
    /// summing (weighted by `y`) to a negative number: `0 = y'Az <= y'ub < 0`.
    Farkas,
    /// One row whose lower bound exceeds its largest value over the (finite) box.
    RowAgainstBox,
}

/// A generated QP and what is known about it.
#[derive(Clone, Debug)]
pub struct Case {
    /// The data, exactly `n` variables and `m` rows.
    pub data: DenseQpData,
    /// The minimiser, for a feasible case.
    pub solution: Option<Vec<f64>>,
    /// The spec it was made from.
    pub spec: CaseSpec,
}

fn normal(rng: &mut StdRng) -> f64 {
    // Box-Muller; one of the pair is enough here.
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// Uniform in `[lo, hi)`.
pub(crate) fn uniform(rng: &mut StdRng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// A random symmetric positive definite matrix with condition number `10^log10_cond`:
/// eigenvalues spread log-uniformly below the largest, a random power of ten in [0.1, 10].
pub fn random_hessian(rng: &mut StdRng, n: usize, log10_cond: f64) -> DMatrix<f64> {
    let g = DMatrix::from_fn(n, n, |_, _| normal(rng));
    let q = g.qr().q();
    let scale = 10f64.powf(uniform(rng, -1.0, 1.0));
    let eig = DMatrix::from_fn(n, n, |i, j| {
        if i != j {
            0.0
        } else if n == 1 {
            scale
        } else {
            scale * 10f64.powf(-log10_cond * i as f64 / (n - 1) as f64)
        }
    });
    let h = &q * eig * q.transpose();
    (&h + h.transpose()) * 0.5
}

/// `C'C + r I` with columns 0 and 1 of `C` equal, `r` chosen for the condition number.
fn twin_hessian(rng: &mut StdRng, n: usize, log10_cond: f64) -> DMatrix<f64> {
    let mut c = DMatrix::from_fn(n + 2, n, |_, _| normal(rng));
    for i in 0..n + 2 {
        c[(i, 1)] = c[(i, 0)];
    }
    let ctc = c.transpose() * &c;
    let top = ctc.symmetric_eigenvalues().max();
    let cond = 10f64.powf(log10_cond).max(1.0 + 1e-3);
    let r = top / (cond - 1.0);
    let scale = 10f64.powf(uniform(rng, -1.0, 1.0)) / (top + r);
    let h = (ctc + DMatrix::identity(n, n) * r) * scale;
    (&h + h.transpose()) * 0.5
}

impl Case {
    /// Makes the case described by `spec`.
    pub fn generate(spec: &CaseSpec) -> Case {
        let mut rng = StdRng::seed_from_u64(spec.seed);
        let rng = &mut rng;
        let (n, m) = (spec.n, spec.m);
        let twins = spec.twins && n >= 2;
        let h = if twins {
            twin_hessian(rng, n, spec.log10_cond)
        } else {
            random_hessian(rng, n, spec.log10_cond)
        };
        let h_scale = h.diagonal().amax().max(1e-12);
        let mut z: Vec<f64> = (0..n).map(|_| uniform(rng, -2.0, 2.0)).collect();
        if twins {
            z[1] = z[0];
        }
        let multiplier = |rng: &mut StdRng| {
            if rng.random::<f64>() < spec.weak {
                0.0
            } else {
                h_scale * uniform(rng, 0.1, 3.0)
            }
        };

        // Variable bounds.
        let mut lb = vec![f64::NEG_INFINITY; n];
        let mut ub = vec![f64::INFINITY; n];
        let mut yb = vec![0.0; n];
        for i in 0..n {
            if twins && i == 1 {
                lb[1] = lb[0];
                ub[1] = ub[0];
                yb[1] = yb[0];
                continue;
            }
            if rng.random::<f64>() >= spec.bounded {
                continue;
            }
            let far = |rng: &mut StdRng| uniform(rng, 0.05, 2.0);
            if rng.random::<f64>() < spec.active {
                if rng.random::<bool>() {
                    ub[i] = z[i];
                    lb[i] = z[i] - far(rng);
                    yb[i] = multiplier(rng);
                } else {
                    lb[i] = z[i];
                    ub[i] = z[i] + far(rng);
                    yb[i] = -multiplier(rng);
                }
            } else {
                lb[i] = z[i] - far(rng);
                ub[i] = z[i] + far(rng);
            }
            if rng.random::<f64>() < 0.2 && yb[i] <= 0.0 {
                ub[i] = f64::INFINITY;
            } else if rng.random::<f64>() < 0.2 && yb[i] >= 0.0 {
                lb[i] = f64::NEG_INFINITY;
            }
        }

        // General rows.
        let mut a: Vec<Vec<f64>> = Vec::with_capacity(m);
        let mut lba = Vec::with_capacity(m);
        let mut uba = Vec::with_capacity(m);
        let mut yr = Vec::with_capacity(m);
        let equalities = spec.equalities.min(n).min(m);
        for k in 0..m {
            if k >= equalities && k > 0 && k + spec.duplicates >= m {
                // A copy of an earlier row, bounds and all; an active original shares its
                // multiplier with the copy.
                let src = rng.random_range(0..k);
                let share = uniform(rng, 0.0, 1.0);
                a.push(a[src].clone());
                lba.push(lba[src]);
                uba.push(uba[src]);
                let y: f64 = yr[src];
                yr[src] = y * share;
                yr.push(y * (1.0 - share));
                continue;
            }
            let row: Vec<f64> = (0..n).map(|_| normal(rng)).collect();
            let v: f64 = row.iter().zip(&z).map(|(x, y)| x * y).sum();
            let far = |rng: &mut StdRng| uniform(rng, 0.05, 2.0);
            let (lo, hi, y) = if k < equalities {
                (v, v, normal(rng) * h_scale * 0.5)
            } else if rng.random::<f64>() < spec.active {
                if rng.random::<bool>() {
                    let lo = if rng.random::<f64>() < 0.3 {
                        f64::NEG_INFINITY
                    } else {
                        v - far(rng)
                    };
                    (lo, v, multiplier(rng))
                } else {
                    let hi = if rng.random::<f64>() < 0.3 {
                        f64::INFINITY
                    } else {
                        v + far(rng)
                    };
                    (v, hi, -multiplier(rng))
                }
            } else {
                let lo = if rng.random::<f64>() < 0.3 {
                    f64::NEG_INFINITY
                } else {
                    v - far(rng)
                };
                let hi = if rng.random::<f64>() < 0.3 {
                    f64::INFINITY
                } else {
                    v + far(rng)
                };
                (lo, hi, 0.0)
            };
            a.push(row);
            lba.push(lo);
            uba.push(hi);
            yr.push(y);
        }

        // g = -H z - y_bounds - A'y_rows.
        let g: Vec<f64> = (0..n)
            .map(|i| {
                let hz: f64 = (0..n).map(|j| h[(i, j)] * z[j]).sum();
                let aty: f64 = (0..m).map(|k| a[k][i] * yr[k]).sum();
                -hz - yb[i] - aty
            })
            .collect();
        let mut data = DenseQpData {
            h: (0..n)
                .map(|i| (0..n).map(|j| h[(i, j)]).collect())
                .collect(),
            g,
            lb,
            ub,
            a,
            lba,
            uba,
        };
        let mut solution = Some(z);
        if let Some(kind) = spec.infeasible {
            make_infeasible(rng, &mut data, kind);
            solution = None;
        }
        Case {
            data,
            solution,
            spec: spec.clone(),
        }
    }
}

/// Overwrites rows (appending where there are too few) with an infeasibility certificate.
fn make_infeasible(rng: &mut StdRng, data: &mut DenseQpData, kind: Infeasibility) {
    let n = data.n();
    // Rows still free to be overwritten, so certificate rows never overwrite each other.
    let mut free: Vec<usize> = (0..data.a.len()).collect();
    match kind {
        Infeasibility::Farkas => {
            let k = rng.random_range(1..=n.min(3));
            let y: Vec<f64> = (0..=k).map(|_| uniform(rng, 0.2, 2.0)).collect();
            let mut rows: Vec<Vec<f64>> = (0..k)
                .map(|_| (0..n).map(|_| normal(rng)).collect())
                .collect();
            let last: Vec<f64> = (0..n)
                .map(|j| -(0..k).map(|i| y[i] * rows[i][j]).sum::<f64>() / y[k])
                .collect();
            rows.push(last);
            let mut ubs: Vec<f64> = (0..k).map(|_| uniform(rng, -2.0, 2.0)).collect();
            let weighted: f64 = (0..k).map(|i| y[i] * ubs[i]).sum();
            let margin = 0.1 * (1.0 + weighted.abs());
            ubs.push((-margin - weighted) / y[k]);
            for (row, hi) in rows.into_iter().zip(ubs) {
                place_row(rng, data, &mut free, row, f64::NEG_INFINITY, hi);
            }
        }
        Infeasibility::RowAgainstBox => {
            for i in 0..n {
                if !data.lb[i].is_finite() {
                    data.lb[i] = -uniform(rng, 0.5, 3.0);
                }
                if !data.ub[i].is_finite() {
                    data.ub[i] = data.lb[i] + uniform(rng, 0.5, 3.0);
                }
            }
            let row: Vec<f64> = (0..n).map(|_| normal(rng)).collect();
            let top: f64 = (0..n)
                .map(|i| (row[i] * data.lb[i]).max(row[i] * data.ub[i]))
                .sum();
            let lo = top + 0.1 * (1.0 + top.abs());
            place_row(rng, data, &mut free, row, lo, f64::INFINITY);
        }
    }
}

/// Puts a certificate row over a random free row, or appends it (half the time, or when
/// none is free).
fn place_row(
    rng: &mut StdRng,
    data: &mut DenseQpData,
    free: &mut Vec<usize>,
    row: Vec<f64>,
    lo: f64,
    hi: f64,
) {
    if !free.is_empty() && rng.random::<bool>() {
        let at = free.swap_remove(rng.random_range(0..free.len()));
        data.a[at] = row;
        data.lba[at] = lo;
        data.uba[at] = hi;
    } else {
        data.a.push(row);
        data.lba.push(lo);
        data.uba.push(hi);
    }
}
