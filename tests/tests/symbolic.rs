//! The macro's symbolic derivatives against forward-mode dual numbers (mpc-runtime's
//! `Dual`, evaluated through the same graph, so the two share no derivative code).

use mpc_codegen::symbolic::{self, Binary, Graph, Id, Unary};
use mpc_runtime::Dual;
use proptest::prelude::*;

use crate::config;

/// Symbolic `d outputs / d inputs` and the dual-number one, evaluated at `point`.
fn both_jacobians(
    g: &mut Graph,
    inputs: &[Id],
    outputs: &[Id],
    point: &[f64],
) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let jac = g.jacobian(outputs, inputs);
    let symbolic: Vec<Vec<f64>> = jac.iter().map(|row| g.eval(point, row)).collect();
    let mut dual = vec![vec![0.0; inputs.len()]; outputs.len()];
    for j in 0..inputs.len() {
        let seeded: Vec<Dual<f64>> = point
            .iter()
            .enumerate()
            .map(|(k, x)| {
                if k == j {
                    Dual::variable(*x)
                } else {
                    Dual::constant(*x)
                }
            })
            .collect();
        for (i, v) in g.eval(&seeded, outputs).iter().enumerate() {
            dual[i][j] = v.eps;
        }
    }
    (symbolic, dual)
}

fn max_rel_gap(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    let scale = b.iter().flatten().fold(1f64, |m, x| m.max(x.abs()));
    a.iter()
        .flatten()
        .zip(b.iter().flatten())
        .fold(0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

/// Every supported function applied to nontrivial arguments of two inputs.
fn every_function(g: &mut Graph, x: Id, y: Id) -> Vec<(&'static str, Id)> {
    let xy = g.mul(x, y);
    let c = g.constant(0.3);
    let arg = g.add(xy, c); // x y + 0.3
    let y2 = g.powi(y, 2);
    let one = g.constant(1.0);
    let pos = g.add(y2, one); // y^2 + 1 > 0
    let mut out = Vec::new();
    for (name, op) in [
        ("neg", Unary::Neg),
        ("exp", Unary::Exp),
        ("sin", Unary::Sin),
        ("cos", Unary::Cos),
        ("tan", Unary::Tan),
        ("tanh", Unary::Tanh),
        ("abs", Unary::Abs),
    ] {
        out.push((name, g.unary(op, arg)));
    }
    out.push(("sqrt", g.unary(Unary::Sqrt, pos)));
    out.push(("ln", g.unary(Unary::Ln, pos)));
    for (name, op) in [
        ("add", Binary::Add),
        ("sub", Binary::Sub),
        ("mul", Binary::Mul),
        ("div", Binary::Div),
        ("atan2", Binary::Atan2),
        ("min", Binary::Min),
        ("max", Binary::Max),
    ] {
        let b = if op == Binary::Div { pos } else { y2 };
        out.push((name, g.binary(op, arg, b)));
    }
    for n in [-3, -1, 2, 3, 5] {
        let name = match n {
            -3 => "powi-3",
            -1 => "powi-1",
            2 => "powi2",
            3 => "powi3",
            _ => "powi5",
        };
        let base = if n < 0 { pos } else { arg };
        out.push((name, g.powi(base, n)));
    }
    out
}

proptest! {
    #![proptest_config(config::cases(500))]

    /// Each function's symbolic derivative equals the dual-number derivative to 1e-12.
    #[test]
    fn functions_match_dual_numbers(x in -2.0..2.0f64, y in -2.0..2.0f64) {
        let mut g = Graph::new();
        let (xi, yi) = (g.input(), g.input());
        for (name, f) in every_function(&mut g, xi, yi) {
            let (s, d) = both_jacobians(&mut g, &[xi, yi], &[f], &[x, y]);
            prop_assert!(max_rel_gap(&s, &d) <= 1e-12, "{name} at ({x}, {y}): {s:?} vs {d:?}");
        }
    }
}

/// The ASR's five-state model with the thrust allocation (as docs/paper.md reads it).
fn asr(g: &mut Graph, x: &[Id], u: &[Id]) -> Vec<Id> {
    use mpc_tests::asr::{
        B as b, D11 as d11, D22 as d22, M_R as m_r, M_U as m_u, NR as nr, XU as xu,
    };
    let (theta, su, r) = (x[2], x[3], x[4]);
    let f12 = g.add(u[0], u[1]);
    let f34 = g.add(u[2], u[3]);
    let fu = g.add(f12, f34);
    let diff = g.sub(f34, f12);
    let fr = g.scale(b, diff);
    let c = g.unary(Unary::Cos, theta);
    let s = g.unary(Unary::Sin, theta);
    let dx = g.mul(su, c);
    let dy = g.mul(su, s);
    let damp = |g: &mut Graph, d: f64, k: f64, v: Id| {
        let av = g.unary(Unary::Abs, v);
        let kav = g.scale(k, av);
        let dc = g.constant(d);
        let coeff = g.add(dc, kav);
        g.mul(coeff, v)
    };
    let du_damp = damp(g, d11, xu, su);
    let du_num = g.sub(fu, du_damp);
    let du = g.scale(1.0 / m_u, du_num);
    let dr_damp = damp(g, d22, nr, r);
    let dr_num = g.sub(fr, dr_damp);
    let dr = g.scale(1.0 / m_r, dr_num);
    vec![dx, dy, r, du, dr]
}

proptest! {
    #![proptest_config(config::cases(200))]

    /// Through RK4 with five sub-steps (the tracker's discretisation), and Euler with three,
    /// the Jacobian of the discrete ASR map agrees with dual numbers to 1e-12.
    #[test]
    fn discretised_jacobians_match_dual_numbers(
        state in prop::array::uniform5(-1.0..1.0f64),
        thrust in prop::array::uniform4(-3.0..3.0f64),
    ) {
        type Step = fn(&mut Graph, &symbolic::RightHandSide<'_>, &[Id], &[Id], f64, usize) -> Vec<Id>;
        let steps: [(&str, Step); 2] = [("rk4", symbolic::rk4), ("euler", symbolic::euler)];
        for (name, step) in steps {
            let mut g = Graph::new();
            let x: Vec<Id> = (0..5).map(|_| g.input()).collect();
            let u: Vec<Id> = (0..4).map(|_| g.input()).collect();
            let substeps = if name == "rk4" { 5 } else { 3 };
            let next = step(&mut g, &asr, &x, &u, 0.05, substeps);
            let inputs: Vec<Id> = x.iter().chain(&u).copied().collect();
            let point: Vec<f64> = state.iter().chain(&thrust).copied().collect();
            let (s, d) = both_jacobians(&mut g, &inputs, &next, &point);
            prop_assert!(max_rel_gap(&s, &d) <= 1e-12, "{name}: gap {:e}", max_rel_gap(&s, &d));
        }
    }
}

/// Hash-consing keeps the RK4 graph and its Jacobian linear in the number of sub-steps:
/// tree differentiation would multiply the size by about four per stage.
#[test]
fn rk4_jacobian_grows_linearly() {
    let size = |substeps: usize| {
        let mut g = Graph::new();
        let x: Vec<Id> = (0..5).map(|_| g.input()).collect();
        let u: Vec<Id> = (0..4).map(|_| g.input()).collect();
        let next = symbolic::rk4(&mut g, &asr, &x, &u, 0.05, substeps);
        let inputs: Vec<Id> = x.iter().chain(&u).copied().collect();
        g.jacobian(&next, &inputs);
        g.len()
    };
    let (one, five, ten) = (size(1), size(5), size(10));
    eprintln!("RK4 + Jacobian nodes: 1 sub-step {one}, 5 sub-steps {five}, 10 sub-steps {ten}");
    assert!(
        ten - five <= 2 * (five - one),
        "growth is not linear: {one}, {five}, {ten}"
    );
    assert!(
        five <= 7 * one,
        "five sub-steps take {five} nodes against {one} for one"
    );
}

/// Constants fold, neutral elements vanish, and equal subexpressions are one node.
#[test]
fn simplification_and_sharing() {
    let mut g = Graph::new();
    let x = g.input();
    let y = g.input();
    let two = g.constant(2.0);
    let three = g.constant(3.0);
    let six = g.mul(two, three);
    assert_eq!(g.as_constant(six), Some(6.0));
    let zero = g.constant(0.0);
    let one = g.constant(1.0);
    assert_eq!(g.add(x, zero), x);
    assert_eq!(g.mul(one, x), x);
    assert_eq!(g.mul(x, zero), zero);
    assert_eq!(g.sub(x, x), zero);
    let a = g.mul(x, y);
    let b = g.mul(y, x);
    assert_eq!(a, b, "commutative operands share a node");
    let before = g.len();
    let s1 = g.unary(Unary::Sin, a);
    let s2 = g.unary(Unary::Sin, b);
    assert_eq!(s1, s2);
    assert_eq!(g.len(), before + 1);
    // d/dx of a constant expression is the zero node, and of x itself one.
    assert_eq!(g.derivative(&[s1], x).len(), 1);
    assert_eq!(g.derivative(&[two], x), vec![zero]);
    assert_eq!(g.derivative(&[x], x), vec![one]);
}
