//! Discretisation of continuous dynamics `x' = f(x, u)` over one sample time, as graph
//! nodes: the discrete map `x+ = F(x, u)` whose Jacobians the condensing needs.

use super::{Graph, Id};

/// The continuous right-hand side: given the graph, states and inputs, the derivatives.
pub type RightHandSide<'a> = dyn Fn(&mut Graph, &[Id], &[Id]) -> Vec<Id> + 'a;

/// Explicit Euler with `substeps` steps of `dt / substeps`.
pub fn euler(
    g: &mut Graph,
    f: &RightHandSide<'_>,
    x: &[Id],
    u: &[Id],
    dt: f64,
    substeps: usize,
) -> Vec<Id> {
    let h = dt / substeps as f64;
    let mut x = x.to_vec();
    for _ in 0..substeps {
        let k = f(g, &x, u);
        x = axpy(g, h, &k, &x);
    }
    x
}

/// Classical fourth-order Runge–Kutta with `substeps` steps of `dt / substeps`, the input
/// held over the sample.
pub fn rk4(
    g: &mut Graph,
    f: &RightHandSide<'_>,
    x: &[Id],
    u: &[Id],
    dt: f64,
    substeps: usize,
) -> Vec<Id> {
    let h = dt / substeps as f64;
    let mut x = x.to_vec();
    for _ in 0..substeps {
        let k1 = f(g, &x, u);
        let x2 = axpy(g, h / 2.0, &k1, &x);
        let k2 = f(g, &x2, u);
        let x3 = axpy(g, h / 2.0, &k2, &x);
        let k3 = f(g, &x3, u);
        let x4 = axpy(g, h, &k3, &x);
        let k4 = f(g, &x4, u);
        x = x
            .iter()
            .enumerate()
            .map(|(i, xi)| {
                let k23 = g.add(k2[i], k3[i]);
                let k23 = g.scale(2.0, k23);
                let s = g.add(k1[i], k23);
                let s = g.add(s, k4[i]);
                let step = g.scale(h / 6.0, s);
                g.add(*xi, step)
            })
            .collect();
    }
    x
}

/// `x + c k`, element by element.
fn axpy(g: &mut Graph, c: f64, k: &[Id], x: &[Id]) -> Vec<Id> {
    x.iter()
        .zip(k)
        .map(|(xi, ki)| {
            let s = g.scale(c, *ki);
            g.add(*xi, s)
        })
        .collect()
}
