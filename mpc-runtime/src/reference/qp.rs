//! Dense QPs solved through Clarabel, and a KKT-residual evaluator.

use std::format;
use std::string::{String, ToString};
use std::vec;
use std::vec::Vec;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use crate::qp::QpProblem;

/// A QP of runtime size: `min 1/2 z'Hz + g'z` s.t. `lb <= z <= ub`, `lba <= A z <= uba`.
#[derive(Clone, Debug, PartialEq)]
pub struct DenseQpData {
    /// The full symmetric Hessian, row by row.
    pub h: Vec<Vec<f64>>,
    /// Linear term.
    pub g: Vec<f64>,
    /// Variable bounds.
    pub lb: Vec<f64>,
    /// Variable bounds.
    pub ub: Vec<f64>,
    /// General rows.
    pub a: Vec<Vec<f64>>,
    /// Row bounds.
    pub lba: Vec<f64>,
    /// Row bounds.
    pub uba: Vec<f64>,
}

impl<const N: usize, const M: usize> From<&QpProblem<f64, N, M>> for DenseQpData {
    /// Copies the data, mirroring the lower triangle of `H` (the part the dense solver reads).
    fn from(qp: &QpProblem<f64, N, M>) -> Self {
        let h = (0..N)
            .map(|i| {
                (0..N)
                    .map(|j| if j <= i { qp.h[i][j] } else { qp.h[j][i] })
                    .collect()
            })
            .collect();
        Self {
            h,
            g: qp.g.to_vec(),
            lb: qp.lb.to_vec(),
            ub: qp.ub.to_vec(),
            a: qp.a.iter().map(|r| r.to_vec()).collect(),
            lba: qp.lba.to_vec(),
            uba: qp.uba.to_vec(),
        }
    }
}

impl DenseQpData {
    /// Number of variables.
    pub fn n(&self) -> usize {
        self.g.len()
    }

    /// The value of constraint `c` (bounds first, then rows) at `z`, and its two sides.
    fn constraint(&self, c: usize, z: &[f64]) -> (f64, f64, f64) {
        let n = self.n();
        if c < n {
            (z[c], self.lb[c], self.ub[c])
        } else {
            let row = &self.a[c - n];
            (dot(row, z), self.lba[c - n], self.uba[c - n])
        }
    }

    fn constraints(&self) -> usize {
        self.n() + self.a.len()
    }

    /// `1/2 z'Hz + g'z`.
    pub fn objective(&self, z: &[f64]) -> f64 {
        let hz: Vec<f64> = self.h.iter().map(|r| dot(r, z)).collect();
        0.5 * dot(&hz, z) + dot(&self.g, z)
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The witness's verdict.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ReferenceStatus {
    /// Clarabel solved it.
    Solved,
    /// Clarabel found a primal infeasibility certificate (in every attempt).
    Infeasible,
    /// Clarabel failed in every attempt; the last status is given.
    Failed(String),
}

/// The witness's solution, in the dense solver's conventions (`Hz + g + y = 0`).
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceQpSolution {
    /// Verdict.
    pub status: ReferenceStatus,
    /// Minimiser.
    pub z: Vec<f64>,
    /// Bound multipliers (positive at an upper bound).
    pub y_bounds: Vec<f64>,
    /// Row multipliers.
    pub y_rows: Vec<f64>,
    /// Objective at `z`.
    pub objective: f64,
    /// Clarabel runs made (a retry follows a failure; see [`solve`]).
    pub attempts: usize,
    /// The interior-point answer was replaced by its polished form (see [`solve`]).
    pub polished: bool,
}

/// Solves the QP with Clarabel, in the form [`ClarabelForm`] builds.
///
/// Clarabel's equilibration can report a false `InsufficientProgress` or infeasibility on
/// small QPs, so a run that does not end `Solved` is retried without equilibration, then with
/// looser tolerances, then with Clarabel's defaults. The verdict is `Solved` if any run solved it, else
/// `Infeasible` if a run found a primal infeasibility certificate (a `DualInfeasible` from a
/// strictly convex QP is one of the false reports), `Failed` otherwise.
///
/// An interior-point iterate meets a weakly active constraint (one with a zero multiplier)
/// only to about the square root of its gap, far from the 1e-6 a check needs. So the solution
/// is polished as OSQP does: the constraints Clarabel's answer holds active (slack below the
/// multiplier's magnitude) become equalities, the KKT system of that equality-constrained
/// problem is solved directly (LU of the regularised system, then refinement), and the result
/// is kept when its KKT residual is smaller than Clarabel's or below 1e-11; a guess that proves
/// inconsistent is corrected a few times first (see `polish`).
pub fn solve(data: &DenseQpData) -> ReferenceQpSolution {
    let n = data.n();
    let form = ClarabelForm::new(data);
    // Interior-point iterates approach a weakly active constraint (zero multiplier) only as
    // the square root of the gap, so the first attempts ask for gaps near rounding.
    let attempts: [DefaultSettings<f64>; 4] = [
        tight(1e-14)
            .equilibrate_enable(true)
            .build()
            .expect("valid settings"),
        tight(1e-14)
            .equilibrate_enable(false)
            .build()
            .expect("valid settings"),
        tight(1e-11)
            .equilibrate_enable(false)
            .build()
            .expect("valid settings"),
        DefaultSettingsBuilder::default()
            .verbose(false)
            .equilibrate_enable(false)
            .max_iter(400)
            .build()
            .expect("valid settings"),
    ];
    let mut said_infeasible = false;
    let mut last = String::new();
    for (k, settings) in attempts.into_iter().enumerate() {
        let mut solver = match form.solver(settings) {
            Ok(s) => s,
            Err(e) => {
                last = e.to_string();
                continue;
            }
        };
        solver.solve();
        let status = solver.solution.status;
        match status {
            SolverStatus::Solved => {
                let mut y = vec![0.0; data.constraints()];
                for ((c, sign), dual) in form.duals.iter().zip(&solver.solution.z) {
                    y[*c] += sign * dual;
                }
                let mut z = solver.solution.x.clone();
                let polished = polish(data, &z, &y);
                // Both may be at rounding level; the direct solve is then still the more
                // accurate along flat directions of H, where the KKT residual is blind.
                let improves = polished.as_ref().is_some_and(|(pz, py)| {
                    kkt_of(data, pz, py).max() < kkt_of(data, &z, &y).max().max(1e-11)
                });
                if let (true, Some((pz, py))) = (improves, polished) {
                    z = pz;
                    y = py;
                }
                return ReferenceQpSolution {
                    status: ReferenceStatus::Solved,
                    objective: data.objective(&z),
                    z,
                    y_rows: y.split_off(n),
                    y_bounds: y,
                    attempts: k + 1,
                    polished: improves,
                };
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                said_infeasible = true
            }
            _ => {}
        }
        last = format!("{status:?}");
    }
    let status = if said_infeasible {
        ReferenceStatus::Infeasible
    } else {
        ReferenceStatus::Failed(last)
    };
    ReferenceQpSolution {
        status,
        z: vec![f64::NAN; n],
        y_bounds: vec![f64::NAN; n],
        y_rows: vec![f64::NAN; data.a.len()],
        objective: f64::NAN,
        attempts: 4,
        polished: false,
    }
}

fn kkt_of(data: &DenseQpData, z: &[f64], y: &[f64]) -> KktResidual {
    let n = data.n();
    kkt_residual(data, z, &y[..n], &y[n..])
}

/// Polishes `(z, y)`: guesses the active constraints (slack below the multiplier's size),
/// solves the problem with them as equalities, then corrects the guess a few times as a
/// primal active-set method would (release a held constraint whose multiplier has the wrong
/// sign, hold the most violated one) until the guess is consistent. `None` when a KKT system
/// cannot be solved.
fn polish(data: &DenseQpData, z: &[f64], y: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
    // (constraint, value the constraint is held at)
    let mut held = Vec::new();
    for (c, &yc) in y.iter().enumerate() {
        let (v, lo, hi) = data.constraint(c, z);
        if lo == hi || (lo.is_finite() && v - lo < -yc) {
            held.push((c, lo));
        } else if hi.is_finite() && hi - v < yc {
            held.push((c, hi));
        }
    }
    let mut result = solve_held(data, &held, y.len())?;
    for _ in 0..2 * y.len().min(16) {
        let (pz, py) = &result;
        let y_scale = py.iter().fold(1f64, |m, x| m.max(x.abs()));
        // The held constraint whose multiplier most clearly has the wrong sign.
        let wrong = held
            .iter()
            .enumerate()
            .filter_map(|(r, &(c, b))| {
                let (_, lo, hi) = data.constraint(c, pz);
                let bad = if lo == hi {
                    0.0
                } else if b == lo {
                    py[c]
                } else {
                    -py[c]
                };
                (bad > 1e-12 * y_scale).then_some((r, bad))
            })
            .max_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((r, _)) = wrong {
            held.remove(r);
        } else {
            // The constraint outside the guess that is most violated.
            let violated = (0..y.len())
                .filter(|c| !held.iter().any(|h| h.0 == *c))
                .filter_map(|c| {
                    let (v, lo, hi) = data.constraint(c, pz);
                    let scale = 1f64.max(v.abs());
                    if lo - v > 1e-12 * scale {
                        Some((c, lo, lo - v))
                    } else if v - hi > 1e-12 * scale {
                        Some((c, hi, v - hi))
                    } else {
                        None
                    }
                })
                .max_by(|a, b| a.2.total_cmp(&b.2));
            match violated {
                Some((c, b, _)) => held.push((c, b)),
                None => break,
            }
        }
        result = solve_held(data, &held, y.len())?;
    }
    Some(result)
}

/// The minimiser and multipliers of the problem with the `held` constraints as equalities
/// (at the given values) and the others ignored.
fn solve_held(
    data: &DenseQpData,
    held: &[(usize, f64)],
    constraints: usize,
) -> Option<(Vec<f64>, Vec<f64>)> {
    use nalgebra::{DMatrix, DVector};
    let n = data.n();
    let k = held.len();
    let mut kkt = DMatrix::<f64>::zeros(n + k, n + k);
    let mut rhs = DVector::<f64>::zeros(n + k);
    for i in 0..n {
        for j in 0..n {
            kkt[(i, j)] = data.h[i][j];
        }
        rhs[i] = -data.g[i];
    }
    for (r, &(c, b)) in held.iter().enumerate() {
        let row = constraint_row(data, c);
        for j in 0..n {
            kkt[(n + r, j)] = row[j];
            kkt[(j, n + r)] = row[j];
        }
        rhs[n + r] = b;
    }
    // Duplicated or dependent held rows make the system singular: regularise the
    // multiplier block and refine against the exact system.
    let delta = 1e-9;
    let mut reg = kkt.clone();
    for r in 0..k {
        reg[(n + r, n + r)] = -delta;
    }
    let lu = reg.lu();
    let mut x = lu.solve(&rhs)?;
    for _ in 0..10 {
        let residual = &rhs - &kkt * &x;
        x += lu.solve(&residual)?;
    }
    if !x.iter().all(|v| v.is_finite()) {
        return None;
    }
    let pz: Vec<f64> = x.rows(0, n).iter().copied().collect();
    // Hz + g + N'w = 0 in the system above, so w is the multiplier in our convention.
    let mut py = vec![0.0; constraints];
    for (r, &(c, _)) in held.iter().enumerate() {
        py[c] += x[n + r];
    }
    Some((pz, py))
}

/// The QP in Clarabel's form `min 1/2 x'Px + q'x`, `Ax + s = b`, `s` in the cones: `P` the
/// upper triangle of `H`; an equality (`lo == hi`) as a zero-cone row; each finite side of an
/// inequality as a non-negative-cone row.
pub struct ClarabelForm {
    /// Upper triangle of `H`.
    pub p: CscMatrix<f64>,
    /// Linear term.
    pub q: Vec<f64>,
    /// Constraint matrix: zero-cone rows first.
    pub a: CscMatrix<f64>,
    /// Right-hand side.
    pub b: Vec<f64>,
    /// Zero cone, then non-negative cone.
    pub cones: [SupportedConeT<f64>; 2],
    /// For each row: the constraint it comes from (bounds first) and the sign of its dual in
    /// the multiplier `y` of `Hz + g + y = 0`.
    pub duals: Vec<(usize, f64)>,
}

impl ClarabelForm {
    /// Builds the form of `data`.
    pub fn new(data: &DenseQpData) -> Self {
        let n = data.n();
        let zero = vec![0.0; n];
        let (mut eq, mut ineq) = (Vec::new(), Vec::new());
        for c in 0..data.constraints() {
            let coeffs = constraint_row(data, c);
            let (_, lo, hi) = data.constraint(c, &zero);
            if lo == hi {
                eq.push((coeffs, hi, c, 1.0));
                continue;
            }
            if hi.is_finite() {
                ineq.push((coeffs.clone(), hi, c, 1.0));
            }
            if lo.is_finite() {
                let neg: Vec<f64> = coeffs.iter().map(|x| -x).collect();
                ineq.push((neg, -lo, c, -1.0));
            }
        }
        let cones = [
            SupportedConeT::ZeroConeT(eq.len()),
            SupportedConeT::NonnegativeConeT(ineq.len()),
        ];
        let rows: Vec<_> = eq.into_iter().chain(ineq).collect();
        Self {
            p: upper_triangle(&data.h),
            q: data.g.clone(),
            a: csc_from_rows(n, rows.iter().map(|r| r.0.as_slice())),
            b: rows.iter().map(|r| r.1).collect(),
            cones,
            duals: rows.iter().map(|r| (r.2, r.3)).collect(),
        }
    }

    /// A Clarabel solver for this form.
    pub fn solver(
        &self,
        settings: DefaultSettings<f64>,
    ) -> Result<DefaultSolver<f64>, clarabel::solver::SolverError> {
        DefaultSolver::new(&self.p, &self.q, &self.a, &self.b, &self.cones, settings)
    }
}

fn tight(tol: f64) -> DefaultSettingsBuilder<f64> {
    let mut b = DefaultSettingsBuilder::default();
    b.verbose(false)
        .max_iter(300)
        .tol_gap_abs(tol)
        .tol_gap_rel(tol)
        .tol_feas(tol)
        .tol_ktratio(1e-9);
    b
}

fn constraint_row(data: &DenseQpData, c: usize) -> Vec<f64> {
    let n = data.n();
    if c < n {
        let mut e = vec![0.0; n];
        e[c] = 1.0;
        e
    } else {
        data.a[c - n].clone()
    }
}

fn upper_triangle(h: &[Vec<f64>]) -> CscMatrix<f64> {
    let n = h.len();
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..n {
        for (i, row) in h.iter().enumerate().take(j + 1) {
            if row[j] != 0.0 {
                rowval.push(i);
                nzval.push(row[j]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(n, n, colptr, rowval, nzval)
}

fn csc_from_rows<'a>(n: usize, rows: impl Iterator<Item = &'a [f64]> + Clone) -> CscMatrix<f64> {
    let m = rows.clone().count();
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..n {
        for (i, row) in rows.clone().enumerate() {
            if row[j] != 0.0 {
                rowval.push(i);
                nzval.push(row[j]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}

/// Scaled KKT residuals of a candidate primal-dual pair, in the convention `Hz + g + y = 0`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct KktResidual {
    /// `|Hz + g + y_bounds + A'y_rows|_inf / max(1, |Hz|, |g|, |y_bounds|, |A'y_rows|)`.
    pub stationarity: f64,
    /// Largest bound violation, relative to `max(1, |value|, |bound|)`.
    pub primal: f64,
    /// Largest multiplier on a side that is absent, relative to `max(1, |y|_inf)`.
    pub dual: f64,
    /// Largest `min(|y_i| / max(1, |y|_inf), gap_i / max(1, |value|, |bound|))`: a constraint
    /// with a multiplier must be at its bound. The minimum, not the product: a product of two
    /// 1e-6 numbers would pass a point 1e-6 from the minimiser that holds a weakly active
    /// constraint off its bound with a small multiplier.
    pub complementarity: f64,
}

impl KktResidual {
    /// The largest of the four.
    pub fn max(&self) -> f64 {
        self.stationarity
            .max(self.primal)
            .max(self.dual)
            .max(self.complementarity)
    }
}

/// Evaluates the optimality conditions of `data` at `(z, y_bounds, y_rows)`.
pub fn kkt_residual(
    data: &DenseQpData,
    z: &[f64],
    y_bounds: &[f64],
    y_rows: &[f64],
) -> KktResidual {
    let n = data.n();
    let hz: Vec<f64> = data.h.iter().map(|r| dot(r, z)).collect();
    let mut aty = vec![0.0; n];
    for (row, y) in data.a.iter().zip(y_rows) {
        for (o, a) in aty.iter_mut().zip(row) {
            *o += a * y;
        }
    }
    let inf = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let scale = 1f64
        .max(inf(&hz))
        .max(inf(&data.g))
        .max(inf(y_bounds))
        .max(inf(&aty));
    let stationarity = (0..n)
        .map(|i| (hz[i] + data.g[i] + y_bounds[i] + aty[i]).abs())
        .fold(0.0, f64::max)
        / scale;
    let y_all: Vec<f64> = y_bounds.iter().chain(y_rows).copied().collect();
    let y_scale = 1f64.max(inf(&y_all));
    let mut r = KktResidual {
        stationarity,
        ..Default::default()
    };
    for (c, &y) in y_all.iter().enumerate() {
        let (v, lo, hi) = data.constraint(c, z);
        let size = |b: f64| {
            1f64.max(v.abs())
                .max(if b.is_finite() { b.abs() } else { 0.0 })
        };
        r.primal = r.primal.max((lo - v) / size(lo)).max((v - hi) / size(hi));
        if y > 0.0 {
            if hi.is_finite() {
                r.complementarity = r
                    .complementarity
                    .max(y * (hi - v).abs() / (y_scale * size(hi)));
            } else {
                r.dual = r.dual.max(y / y_scale);
            }
        } else if y < 0.0 {
            if lo.is_finite() {
                r.complementarity = r
                    .complementarity
                    .max(-y * (v - lo).abs() / (y_scale * size(lo)));
            } else {
                r.dual = r.dual.max(-y / y_scale);
            }
        }
    }
    r
}
