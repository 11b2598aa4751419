//! Straight-line code from graph nodes: one `let` per needed node, in id order (a
//! topological and deterministic order), each graph input replaced by a Rust expression; a
//! denominator shared by several divisions gets its reciprocal once.

use proc_macro2::{Literal, TokenStream};
use quote::{format_ident, quote};

use crate::symbolic::{Binary, Graph, Id, Node, Unary, children};

/// Code computing some nodes of a graph.
pub struct StraightLine {
    /// The `let` statements.
    pub body: TokenStream,
    /// One expression per requested node: its temporary, or a literal for a constant.
    pub values: Vec<TokenStream>,
    /// Arithmetic operations in `body` (each function call counts one).
    pub operations: usize,
}

/// A literal of type `ty` (a `Scalar`).
pub fn constant(ty: &TokenStream, x: f64) -> TokenStream {
    let lit = Literal::f64_unsuffixed(x);
    quote!(<#ty as ::mpc_runtime::Scalar>::constant(#lit))
}

/// The code for `outputs`, in scalar type `ty`; `input(k)` is the expression for graph
/// input `k`. Temporaries are named `{prefix}{id}`.
pub fn straight_line(
    g: &Graph,
    outputs: &[Id],
    ty: &TokenStream,
    prefix: &str,
    input: &dyn Fn(u32) -> TokenStream,
) -> StraightLine {
    let last = outputs.iter().map(|id| id.index() + 1).max().unwrap_or(0);
    let mut needed = vec![false; last];
    for id in outputs {
        needed[id.index()] = true;
    }
    for i in (0..last).rev() {
        if needed[i] {
            for child in children(g.node(g.id(i))) {
                needed[child.index()] = true;
            }
        }
    }
    // Denominators of more than one needed division: their reciprocal is taken once and
    // the divisions become products (a division costs several multiplications).
    let mut divisions = vec![0usize; last];
    for (i, need) in needed.iter().enumerate() {
        if let (true, Node::Binary(Binary::Div, _, b)) = (*need, g.node(g.id(i)))
            && g.as_constant(b).is_none()
        {
            divisions[b.index()] += 1;
        }
    }
    let reciprocal = |id: Id| divisions[id.index()] > 1;
    let r = |id: Id| format_ident!("{}{}_inv", prefix, id.index());
    let t = |id: Id| format_ident!("{}{}", prefix, id.index());
    let scalar = quote!(::mpc_runtime::Scalar);
    let mut body = TokenStream::new();
    let mut operations = 0;
    for (i, need) in needed.iter().enumerate() {
        let id = g.id(i);
        let node = g.node(id);
        // Constants are written where they are used.
        if !need || matches!(node, Node::Const(_)) {
            continue;
        }
        let arg = |a: Id| match g.as_constant(a) {
            Some(x) => constant(ty, x),
            None => t(a).into_token_stream(),
        };
        let value = match node {
            Node::Const(_) => unreachable!("skipped above"),
            Node::Input(k) => input(k),
            Node::Unary(op, a) => {
                let a = arg(a);
                match op {
                    Unary::Neg => quote!(-#a),
                    Unary::Sqrt => quote!(#scalar::sqrt(#a)),
                    Unary::Exp => quote!(#scalar::exp(#a)),
                    Unary::Ln => quote!(#scalar::ln(#a)),
                    Unary::Sin => quote!(#scalar::sin(#a)),
                    Unary::Cos => quote!(#scalar::cos(#a)),
                    Unary::Tan => quote!(#scalar::tan(#a)),
                    Unary::Tanh => quote!(#scalar::tanh(#a)),
                    Unary::Abs => quote!(#scalar::abs(#a)),
                }
            }
            Node::Binary(op, a, b) => {
                let (na, nb) = (a, b);
                let (a, b) = (arg(a), arg(b));
                match op {
                    Binary::Add => quote!(#a + #b),
                    Binary::Sub => quote!(#a - #b),
                    Binary::Mul => quote!(#a * #b),
                    Binary::Div if reciprocal(nb) => {
                        let rb = r(nb);
                        if g.as_constant(na) == Some(1.0) {
                            quote!(#rb)
                        } else {
                            quote!(#a * #rb)
                        }
                    }
                    Binary::Div => quote!(#a / #b),
                    Binary::Atan2 => quote!(#scalar::atan2(#a, #b)),
                    Binary::Min => quote!(#scalar::min(#a, #b)),
                    Binary::Max => quote!(#scalar::max(#a, #b)),
                }
            }
            // A square as the product itself (what the general power reduces to).
            Node::Powi(a, 2) => {
                let a = arg(a);
                quote!(#a * #a)
            }
            Node::Powi(a, n) => {
                let a = arg(a);
                quote!(#scalar::powi(#a, #n))
            }
            Node::Select { a, b, then, other } => {
                let (a, b, then, other) = (arg(a), arg(b), arg(then), arg(other));
                quote!(if #scalar::value(#a) >= #scalar::value(#b) { #then } else { #other })
            }
        };
        if !matches!(node, Node::Input(_)) {
            operations += 1;
        }
        let name = t(id);
        body.extend(quote!(let #name: #ty = #value;));
        if reciprocal(id) {
            let inv = r(id);
            let one = constant(ty, 1.0);
            body.extend(quote!(let #inv: #ty = #one / #name;));
            operations += 1;
        }
    }
    let values = outputs
        .iter()
        .map(|id| match g.as_constant(*id) {
            Some(x) => constant(ty, x),
            None => t(*id).into_token_stream(),
        })
        .collect();
    StraightLine {
        body,
        values,
        operations,
    }
}

use quote::ToTokens;
