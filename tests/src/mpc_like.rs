//! Condensed QPs with the size and structure of the ASR controllers, before the `mpc!` macro
//! exists to produce the real ones: the tracker's model linearised about a random nominal
//! motion, condensed over `Np = 20` steps with `Nc = 2` thruster moves (the second held), and
//! the re-planner's kinematic model with its two yaw-rate moves.
//!
//! The thruster columns come in identical pairs (two thrusters per side act alike), so the
//! Hessian has twin columns, regularised only by the input weight; bounds go active in pairs.

use mpc_runtime::reference::qp::DenseQpData;
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

use crate::asr;
use crate::qp_cases::uniform;

/// `exp(M t)` by scaling and squaring of a Taylor series.
fn expm(m: &DMatrix<f64>, t: f64) -> DMatrix<f64> {
    let squarings = 10;
    let a = m * (t / f64::from(1 << squarings));
    let n = m.nrows();
    let mut term = DMatrix::identity(n, n);
    let mut sum = DMatrix::identity(n, n);
    for k in 1..=12 {
        term = &term * &a / k as f64;
        sum += &term;
    }
    for _ in 0..squarings {
        sum = &sum * &sum;
    }
    sum
}

/// Zero-order-hold discretisation `(Ad, Bd)` of `x' = A x + B u` over `t`.
fn discretise(a: &DMatrix<f64>, b: &DMatrix<f64>, t: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let (n, m) = (a.nrows(), b.ncols());
    let mut aug = DMatrix::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(a);
    aug.view_mut((0, n), (n, m)).copy_from(b);
    let e = expm(&aug, t);
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

/// Stacked prediction with move blocking: `x_k = Phi_k x0 + sum_j G_kj v_j`, `k = 1..np`,
/// where move `j < nc - 1` acts at step `j` and the last move from step `nc - 1` on.
/// Returns (`Phi` stacked `np*n x n`, `G` stacked `np*n x nc*m`).
fn predict(
    ad: &DMatrix<f64>,
    bd: &DMatrix<f64>,
    np: usize,
    nc: usize,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let (n, m) = (ad.nrows(), bd.ncols());
    let mut phi = DMatrix::zeros(np * n, n);
    let mut g = DMatrix::zeros(np * n, nc * m);
    let mut ak = DMatrix::identity(n, n);
    let mut gk = DMatrix::<f64>::zeros(n, nc * m);
    for k in 0..np {
        // x_{k+1} = Ad x_k + Bd u_k, u_k = move min(k, nc - 1).
        gk = ad * &gk;
        let mv = k.min(nc - 1);
        let mut block = gk.view_mut((0, mv * m), (n, m));
        block += bd;
        ak = ad * &ak;
        phi.view_mut((k * n, 0), (n, n)).copy_from(&ak);
        g.view_mut((k * n, 0), (n, nc * m)).copy_from(&gk);
    }
    (phi, g)
}

/// What varies between tracker steps: the nominal motion, the measured deviation from it,
/// the reference's offsets, the corridor width.
#[derive(Clone, Copy, Debug)]
pub struct TrackerStep {
    /// Heading of the nominal motion \[rad\].
    pub theta0: f64,
    /// Surge speed of the nominal motion [m/s].
    pub u0: f64,
    /// Heading, surge and yaw-rate deviation of the measured state.
    pub deviation: [f64; 3],
    /// Lateral offset of the reference \[m\].
    pub lateral: f64,
    /// Reference speed above the nominal [m/s]; a large one saturates the thrusters.
    pub speed_gap: f64,
    /// Half-width of the lateral corridor \[m\] (state-constrained variant).
    pub half_width: f64,
}

/// Ranges of [`TrackerStep`]'s fields: (low, high).
const TRACKER_RANGES: [(f64, f64); 8] = [
    (-3.1, 3.1),
    (0.1, 0.6),
    (-0.4, 0.4),
    (-0.1, 0.1),
    (-0.5, 0.5),
    (-0.3, 0.3),
    (-0.1, 0.4),
    (0.05, 0.3),
];

impl TrackerStep {
    fn from_unit(x: [f64; 8]) -> Self {
        let v: Vec<f64> = x
            .iter()
            .zip(TRACKER_RANGES)
            .map(|(t, (lo, hi))| lo + (hi - lo) * t)
            .collect();
        Self {
            theta0: v[0],
            u0: v[1],
            deviation: [v[2], v[3], v[4]],
            lateral: v[5],
            speed_gap: v[6],
            half_width: v[7],
        }
    }
}

/// `count` values in [0, 1]^K that drift smoothly, like the data of consecutive control
/// steps: each coordinate a sinusoid with its own random period (40 to 160 steps) and phase.
fn drifting<const K: usize>(seed: u64, count: usize) -> Vec<[f64; K]> {
    let mut rng = StdRng::seed_from_u64(seed);
    let waves: Vec<(f64, f64)> = (0..K)
        .map(|_| (uniform(&mut rng, 40.0, 160.0), uniform(&mut rng, 0.0, 6.3)))
        .collect();
    (0..count)
        .map(|k| {
            let mut x = [0.0; K];
            for (xi, (period, phase)) in x.iter_mut().zip(&waves) {
                *xi = 0.5 + 0.5 * (std::f64::consts::TAU * k as f64 / period + phase).sin();
            }
            x
        })
        .collect()
}

/// A tracker step with every field drawn at random.
pub fn random_tracker_step(seed: u64) -> TrackerStep {
    let mut rng = StdRng::seed_from_u64(seed);
    TrackerStep::from_unit(std::array::from_fn(|_| rng.random::<f64>()))
}

/// `count` consecutive tracker steps drifting smoothly.
pub fn tracker_steps(seed: u64, count: usize) -> Vec<TrackerStep> {
    drifting::<8>(seed, count)
        .into_iter()
        .map(TrackerStep::from_unit)
        .collect()
}

/// The condensed QP of one ASR tracker step (8 variables: 2 moves of 4 thruster-force
/// deviations), with `state_rows` adding 80 general rows (surge and yaw-rate limits, a lateral
/// corridor and a heading band at each of the 20 steps).
pub fn tracker_qp(step: &TrackerStep, state_rows: bool) -> DenseQpData {
    use asr::*;
    let (np, nc) = (20, 2);
    let TrackerStep {
        theta0,
        u0,
        deviation,
        lateral,
        speed_gap,
        half_width,
    } = *step;
    let (s, c) = theta0.sin_cos();
    let damping_u = D11 + 2.0 * XU * u0;
    #[rustfmt::skip]
    let a = DMatrix::from_row_slice(5, 5, &[
        0.0, 0.0, -u0 * s, c, 0.0,
        0.0, 0.0, u0 * c, s, 0.0,
        0.0, 0.0, 0.0, 0.0, 1.0,
        0.0, 0.0, 0.0, -damping_u / M_U, 0.0,
        0.0, 0.0, 0.0, 0.0, -D22 / M_R,
    ]);
    #[rustfmt::skip]
    let b = DMatrix::from_row_slice(5, 4, &[
        0.0, 0.0, 0.0, 0.0,
        0.0, 0.0, 0.0, 0.0,
        0.0, 0.0, 0.0, 0.0,
        1.0 / M_U, 1.0 / M_U, 1.0 / M_U, 1.0 / M_U,
        -B / M_R, -B / M_R, B / M_R, B / M_R,
    ]);
    let (ad, bd) = discretise(&a, &b, T);
    let (phi, gx) = predict(&ad, &bd, np, nc);
    let x0 = DVector::from_vec(vec![0.0, 0.0, deviation[0], deviation[1], deviation[2]]);
    let weights = [100.0, 100.0, 10.0];
    let mut h = DMatrix::<f64>::zeros(8, 8);
    let mut g = DVector::<f64>::zeros(8);
    for k in 0..np {
        let t = (k + 1) as f64 * T;
        let reference = [
            c * speed_gap * t - s * lateral,
            s * speed_gap * t + c * lateral,
            0.0,
        ];
        let free = phi.view((k * 5, 0), (5, 5)) * &x0;
        for (o, w) in weights.iter().enumerate() {
            let row = gx.row(k * 5 + o);
            h += row.transpose() * row * *w;
            g += row.transpose() * (*w * (free[o] - reference[o]));
        }
    }
    for i in 0..8 {
        h[(i, i)] += 0.01;
    }
    // Thrust that holds the nominal speed; the deviations keep the total within [-3, 3] N.
    let f_nom = (D11 + XU * u0) * u0 / 4.0;
    let mut data = DenseQpData {
        h: (0..8)
            .map(|i| (0..8).map(|j| h[(i, j)]).collect())
            .collect(),
        g: g.iter().copied().collect(),
        lb: vec![-F_MAX - f_nom; 8],
        ub: vec![F_MAX - f_nom; 8],
        a: Vec::new(),
        lba: Vec::new(),
        uba: Vec::new(),
    };
    if state_rows {
        for k in 0..np {
            let free = phi.view((k * 5, 0), (5, 5)) * &x0;
            let row = |i: usize| gx.row(k * 5 + i).iter().copied().collect::<Vec<f64>>();
            let lateral_row: Vec<f64> = row(0)
                .iter()
                .zip(row(1))
                .map(|(x, y)| -s * x + c * y)
                .collect();
            let lateral_free = -s * free[0] + c * free[1];
            let limits = [
                (row(3), free[3], -1.0 - u0, 1.0 - u0),
                (row(4), free[4], -0.4, 0.4),
                (
                    lateral_row,
                    lateral_free,
                    -half_width.max(lateral.abs() + 0.05),
                    half_width.max(lateral.abs() + 0.05),
                ),
                (row(2), free[2], -0.45, 0.45),
            ];
            for (r, f, lo, hi) in limits {
                data.a.push(r);
                data.lba.push(lo - f);
                data.uba.push(hi - f);
            }
        }
    }
    data
}

/// What varies between re-planner iterations: heading, the reference's lateral and heading
/// offsets, and the obstacle term's direction and strength. Values in [0, 1], scaled below.
pub type ReplannerStep = [f64; 6];

/// A re-planner step drawn at random.
pub fn random_replanner_step(seed: u64) -> ReplannerStep {
    let mut rng = StdRng::seed_from_u64(seed);
    std::array::from_fn(|_| rng.random::<f64>())
}

/// `count` consecutive re-planner steps drifting smoothly.
pub fn replanner_steps(seed: u64, count: usize) -> Vec<ReplannerStep> {
    drifting::<6>(seed, count)
}

/// The QP of one re-planner SQP iteration: 2 yaw-rate moves in [-0.5, 0.5] rad/s, the
/// kinematic model at `u0 = 0.15` m/s linearised about a heading (Euler, T = 0.05,
/// Np = 15), tracking weights diag(10, 10, 0.5), move weight 0.1, plus an obstacle
/// penalty's Gauss-Newton term.
pub fn replanner_qp(step: &ReplannerStep) -> DenseQpData {
    let (np, nc, u0, t) = (15, 2, 0.15, 0.05);
    let at = |i: usize, lo: f64, hi: f64| lo + (hi - lo) * step[i];
    let theta0 = at(0, -3.1, 3.1);
    let (s, c) = theta0.sin_cos();
    #[rustfmt::skip]
    let ad = DMatrix::from_row_slice(3, 3, &[
        1.0, 0.0, -t * u0 * s,
        0.0, 1.0, t * u0 * c,
        0.0, 0.0, 1.0,
    ]);
    let bd = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, t]);
    let (_, gx) = predict(&ad, &bd, np, nc);
    let weights = [10.0, 10.0, 0.5];
    let lateral = at(1, -0.2, 0.2);
    let heading = at(2, -1.0, 1.0);
    let mut h = DMatrix::<f64>::zeros(2, 2);
    let mut g = DVector::<f64>::zeros(2);
    for k in 0..np {
        let reference = [-s * lateral, c * lateral, heading];
        for (o, w) in weights.iter().enumerate() {
            let row = gx.row(k * 3 + o);
            h += row.transpose() * row * *w;
            g -= row.transpose() * (*w * reference[o]);
        }
    }
    let obstacle = DVector::from_vec(vec![at(3, -1.0, 1.0), at(4, -1.0, 1.0)]);
    h += &obstacle * obstacle.transpose() * at(5, 0.0, 2.0);
    for i in 0..2 {
        h[(i, i)] += 0.1;
    }
    DenseQpData {
        h: (0..2)
            .map(|i| (0..2).map(|j| h[(i, j)]).collect())
            .collect(),
        g: g.iter().copied().collect(),
        lb: vec![-0.5; 2],
        ub: vec![0.5; 2],
        a: Vec::new(),
        lba: Vec::new(),
        uba: Vec::new(),
    }
}
