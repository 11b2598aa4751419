//! Straight-line code from graph nodes: one `let` per needed node, in id order (a
//! topological and deterministic order), each graph input replaced by a Rust expression; a
//! denominator shared by several divisions gets its reciprocal once.

use proc_macro2::{Literal, TokenStream};
use quote::{format_ident, quote};

use crate::condense::StageGuard;
use crate::symbolic::{Binary, Graph, Id, Node, Schedule, Unary};

/// Code computing some nodes of a graph.
pub struct StraightLine {
    /// The `let` statements.
    pub body: TokenStream,
    /// One expression per requested node: its temporary, or a literal for a constant.
    pub values: Vec<TokenStream>,
    /// Arithmetic operations in `body` (each function call counts one).
    pub operations: usize,
}

/// A literal of type `ty` (a `Scalar`, by its bound: `ty` is a type parameter).
pub fn constant(ty: &TokenStream, x: f64) -> TokenStream {
    let lit = Literal::f64_unsuffixed(x);
    quote!(#ty::constant(#lit))
}

/// An index, unsuffixed.
pub fn index(k: usize) -> Literal {
    Literal::usize_unsuffixed(k)
}

/// The code for `outputs`, in scalar type `ty`; `input(k)` is the expression for graph
/// input `k`. Temporaries are named `{prefix}{id}`; a node used once (and not requested)
/// is written where it is used instead, so the code has one statement per shared value.
/// Every operation is the same either way, on the same operands.
pub fn straight_line(
    g: &Graph,
    outputs: &[Id],
    ty: &TokenStream,
    prefix: &str,
    input: &dyn Fn(u32) -> TokenStream,
) -> StraightLine {
    let Schedule {
        needed,
        uses,
        reciprocal,
        operations,
    } = Schedule::new(g, outputs);
    let last = needed.len();
    let reciprocal = |id: Id| reciprocal[id.index()];
    let r = |id: Id| format_ident!("{}{}_inv", prefix, id.index());
    let t = |id: Id| format_ident!("{}{}", prefix, id.index());
    let mut inlined: Vec<Option<(TokenStream, Class)>> = vec![None; last];
    let mut body = TokenStream::new();
    for (i, need) in needed.iter().enumerate() {
        let id = g.id(i);
        let node = g.node(id);
        // Constants are written where they are used.
        if !need || matches!(node, Node::Const(_)) {
            continue;
        }
        let arg = |a: Id, at: Position| match (g.as_constant(a), &inlined[a.index()]) {
            (Some(x), _) => constant(ty, x),
            (None, Some((code, class))) if class.needs_parentheses(at) => quote!((#code)),
            (None, Some((code, _))) => code.clone(),
            (None, None) => t(a).into_token_stream(),
        };
        let recip = |b: Id| reciprocal(b).then(|| r(b));
        let (value, class) = node_code(g, node, &arg, &recip, input);
        if uses[i] == 1 && !reciprocal(id) {
            inlined[i] = Some((value, class));
            continue;
        }
        let name = t(id);
        body.extend(quote!(let #name: #ty = #value;));
        if reciprocal(id) {
            let inv = r(id);
            let one = constant(ty, 1.0);
            body.extend(quote!(let #inv: #ty = #one / #name;));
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

/// How an expression binds, for the parentheses it needs where it is written.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Class {
    /// A name, an index, a call or a literal.
    Atom,
    /// `-a`.
    Neg,
    /// `a * b`, `a / b`.
    Product,
    /// `a + b`, `a - b`.
    Sum,
    /// `if .. { .. } else { .. }`.
    Select,
}

/// Where an operand is written.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Position {
    /// A function's argument, a branch: nothing binds it.
    Free,
    /// Of `-`.
    Negated,
    /// Left of `+` or `-`.
    LeftOfSum,
    /// Right of `+` or `-`.
    RightOfSum,
    /// Left of `*` or `/`.
    LeftOfProduct,
    /// Right of `*` or `/`.
    RightOfProduct,
}

impl Class {
    /// Whether an expression of this class needs parentheses at `at` to keep its own
    /// operations and their order (floating point does not reassociate).
    fn needs_parentheses(self, at: Position) -> bool {
        use Class::*;
        match at {
            Position::Free => false,
            Position::Negated | Position::RightOfProduct => matches!(self, Sum | Product | Select),
            Position::LeftOfSum => self == Select,
            Position::RightOfSum | Position::LeftOfProduct => matches!(self, Sum | Select),
        }
    }
}

/// The expression of one node from its operands' (`arg`, by where they are written), and
/// how it binds; `reciprocal(b)` names the shared reciprocal of a denominator that has one.
fn node_code(
    g: &Graph,
    node: Node,
    arg: &dyn Fn(Id, Position) -> TokenStream,
    reciprocal: &dyn Fn(Id) -> Option<syn::Ident>,
    input: &dyn Fn(u32) -> TokenStream,
) -> (TokenStream, Class) {
    let scalar = quote!(::mpc_runtime::Scalar);
    let call = |f: &str, a: Id| {
        let f = format_ident!("{}", f);
        let a = arg(a, Position::Free);
        (quote!(#scalar::#f(#a)), Class::Atom)
    };
    let pair = |f: &str, a: Id, b: Id| {
        let f = format_ident!("{}", f);
        let (a, b) = (arg(a, Position::Free), arg(b, Position::Free));
        (quote!(#scalar::#f(#a, #b)), Class::Atom)
    };
    match node {
        Node::Const(_) => unreachable!("constants are written where they are used"),
        Node::Input(k) => (input(k), Class::Atom),
        Node::Unary(op, a) => match op {
            Unary::Neg => {
                let a = arg(a, Position::Negated);
                (quote!(-#a), Class::Neg)
            }
            Unary::Sqrt => call("sqrt", a),
            Unary::Exp => call("exp", a),
            Unary::Ln => call("ln", a),
            Unary::Sin => call("sin", a),
            Unary::Cos => call("cos", a),
            Unary::Tan => call("tan", a),
            Unary::Tanh => call("tanh", a),
            Unary::Abs => call("abs", a),
        },
        Node::Binary(op @ (Binary::Add | Binary::Sub), na, nb) => {
            let (a, b) = (arg(na, Position::LeftOfSum), arg(nb, Position::RightOfSum));
            let code = if op == Binary::Add {
                quote!(#a + #b)
            } else {
                quote!(#a - #b)
            };
            (code, Class::Sum)
        }
        Node::Binary(op @ (Binary::Mul | Binary::Div), na, nb) => {
            let a = arg(na, Position::LeftOfProduct);
            match (op, reciprocal(nb)) {
                (Binary::Div, Some(rb)) if g.as_constant(na) == Some(1.0) => {
                    (quote!(#rb), Class::Atom)
                }
                (Binary::Div, Some(rb)) => (quote!(#a * #rb), Class::Product),
                (Binary::Div, None) => {
                    let b = arg(nb, Position::RightOfProduct);
                    (quote!(#a / #b), Class::Product)
                }
                _ => {
                    let b = arg(nb, Position::RightOfProduct);
                    (quote!(#a * #b), Class::Product)
                }
            }
        }
        Node::Binary(Binary::Atan2, a, b) => pair("atan2", a, b),
        Node::Binary(Binary::Min, a, b) => pair("min", a, b),
        Node::Binary(_, a, b) => pair("max", a, b),
        // A square as the product itself (what the general power reduces to).
        Node::Powi(a, 2) => {
            let (l, r) = (
                arg(a, Position::LeftOfProduct),
                arg(a, Position::RightOfProduct),
            );
            (quote!(#l * #r), Class::Product)
        }
        Node::Powi(a, n) => {
            let a = arg(a, Position::Free);
            (quote!(#scalar::powi(#a, #n)), Class::Atom)
        }
        Node::Select { a, b, then, other } => {
            let [a, b, then, other] = [a, b, then, other].map(|x| arg(x, Position::Free));
            (
                quote!(if #scalar::value(#a) >= #scalar::value(#b) { #then } else { #other }),
                Class::Select,
            )
        }
    }
}

use quote::ToTokens;

/// `code` where the loop's `k` passes `guard` (at least, at most; as it is without either).
pub(super) fn guarded(guard: StageGuard, code: TokenStream) -> TokenStream {
    let test = match (guard.0.map(index), guard.1.map(index)) {
        (None, None) => return code,
        (Some(a), None) => quote!(k >= #a),
        (None, Some(b)) => quote!(k <= #b),
        (Some(a), Some(_)) if guard.0 == guard.1 => quote!(k == #a),
        (Some(a), Some(b)) => quote!(k >= #a && k <= #b),
    };
    quote!(if #test { #code })
}
