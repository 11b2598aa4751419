//! Expressions of the model language, parsed with their spans.
//!
//! Precedence climbs from `+ -` through `* /` and unary minus to `^` (integer powers, right
//! associative), so `(x - xo)^2 + (y - yo)^2` means what it says: Rust's own `^` is XOR and
//! binds more loosely than `+`, which is why expressions are not parsed as Rust.

use proc_macro2::Span;
use syn::parse::ParseStream;
use syn::{Ident, LitFloat, LitInt, Token, parenthesized};

/// A binary operator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BinOp {
    /// `+`
    Add,
    /// `-`
    Sub,
    /// `*`
    Mul,
    /// `/`
    Div,
}

/// An expression.
#[derive(Clone, Debug)]
pub enum Expr {
    /// A number literal.
    Number(f64, Span),
    /// A name: a state, input, parameter or `let`.
    Name(Ident),
    /// `-e`
    Neg(Box<Expr>, Span),
    /// `a op b`
    Binary(BinOp, Box<Expr>, Box<Expr>, Span),
    /// `e ^ n` for an integer `n`.
    Pow(Box<Expr>, i32, Span),
    /// `f(args)`
    Call(Ident, Vec<Expr>),
    /// `o.x`: field `x` of the entry `o` of a run-time array, in a penalty over it.
    Field(Ident, Ident),
}

impl Expr {
    /// The span to point at for a mistake in this expression.
    pub fn span(&self) -> Span {
        match self {
            Expr::Number(_, s)
            | Expr::Neg(_, s)
            | Expr::Binary(_, _, _, s)
            | Expr::Pow(_, _, s) => *s,
            Expr::Name(i) | Expr::Call(i, _) | Expr::Field(i, _) => i.span(),
        }
    }

    /// Parses an expression; it must end at a `,`, a `;`, a penalty's scope (`per stage`) or the
    /// end of its group.
    pub fn parse(input: ParseStream) -> syn::Result<Expr> {
        let e = parse_sum(input)?;
        let at_scope = input.peek2(Ident)
            && (input.fork().parse::<Ident>()).is_ok_and(|i| i == "per" || i == "between");
        if !input.is_empty() && !input.peek(Token![,]) && !input.peek(Token![;]) && !at_scope {
            return Err(input.error(
                "unsupported expression: use numbers, names, `+ - * /`, integer powers `^` and function calls",
            ));
        }
        Ok(e)
    }
}

fn parse_sum(input: ParseStream) -> syn::Result<Expr> {
    let mut lhs = parse_product(input)?;
    loop {
        let (op, span) = if input.peek(Token![+]) {
            (BinOp::Add, input.parse::<Token![+]>()?.span)
        } else if input.peek(Token![-]) {
            (BinOp::Sub, input.parse::<Token![-]>()?.span)
        } else {
            return Ok(lhs);
        };
        let rhs = parse_product(input)?;
        lhs = Expr::Binary(op, Box::new(lhs), Box::new(rhs), span);
    }
}

fn parse_product(input: ParseStream) -> syn::Result<Expr> {
    let mut lhs = parse_unary(input)?;
    loop {
        let (op, span) = if input.peek(Token![*]) {
            (BinOp::Mul, input.parse::<Token![*]>()?.span)
        } else if input.peek(Token![/]) {
            (BinOp::Div, input.parse::<Token![/]>()?.span)
        } else {
            return Ok(lhs);
        };
        let rhs = parse_unary(input)?;
        lhs = Expr::Binary(op, Box::new(lhs), Box::new(rhs), span);
    }
}

fn parse_unary(input: ParseStream) -> syn::Result<Expr> {
    if input.peek(Token![-]) {
        let minus = input.parse::<Token![-]>()?;
        let inner = parse_unary(input)?;
        return Ok(match inner {
            Expr::Number(x, _) => Expr::Number(-x, minus.span),
            e => Expr::Neg(Box::new(e), minus.span),
        });
    }
    parse_power(input)
}

fn parse_power(input: ParseStream) -> syn::Result<Expr> {
    let base = parse_primary(input)?;
    if !input.peek(Token![^]) {
        return Ok(base);
    }
    let caret = input.parse::<Token![^]>()?;
    let exponent = parse_integer_exponent(input)?;
    Ok(Expr::Pow(Box::new(base), exponent, caret.span))
}

/// `2`, `-1` or `(-2)`: powers are integers (use `exp` and `ln` for others).
fn parse_integer_exponent(input: ParseStream) -> syn::Result<i32> {
    if input.peek(syn::token::Paren) {
        let content;
        parenthesized!(content in input);
        let n = parse_integer_exponent(&content)?;
        if !content.is_empty() {
            return Err(content.error("expected an integer exponent, such as `^2` or `^(-1)`"));
        }
        return Ok(n);
    }
    let negative = input.peek(Token![-]);
    if negative {
        input.parse::<Token![-]>()?;
    }
    if input.peek(LitFloat) {
        let lit: LitFloat = input.parse()?;
        return Err(syn::Error::new(
            lit.span(),
            "powers must be integers: write `x^2`, or `exp(p * ln(x))` for a real power",
        ));
    }
    let lit: LitInt = input.parse().map_err(|e| {
        syn::Error::new(
            e.span(),
            "expected an integer exponent, such as `^2` or `^(-1)`",
        )
    })?;
    let n: i32 = lit.base10_parse()?;
    Ok(if negative { -n } else { n })
}

fn parse_primary(input: ParseStream) -> syn::Result<Expr> {
    if input.peek(syn::token::Paren) {
        let content;
        parenthesized!(content in input);
        let e = Expr::parse(&content)?;
        if !content.is_empty() {
            return Err(content.error("unsupported expression: one expression per parenthesis"));
        }
        return Ok(e);
    }
    if input.peek(LitFloat) || input.peek(LitInt) {
        let (x, span) = parse_number_literal(input)?;
        return Ok(Expr::Number(x, span));
    }
    if input.peek(Ident) {
        let name: Ident = input.parse()?;
        if input.peek(syn::token::Paren) {
            let content;
            parenthesized!(content in input);
            let args = content.parse_terminated(Expr::parse, Token![,])?;
            return Ok(Expr::Call(name, args.into_iter().collect()));
        }
        if input.peek(Token![.]) {
            input.parse::<Token![.]>()?;
            let field: Ident = input.parse()?;
            return Ok(Expr::Field(name, field));
        }
        return Ok(Expr::Name(name));
    }
    if input.peek(Token![*]) {
        return Err(input.error("`**` is not an operator: write powers as `x^2`"));
    }
    Err(input.error("expected a number, a name, a function call or `(`"))
}

/// A float or integer literal, as `f64`.
pub(crate) fn parse_number_literal(input: ParseStream) -> syn::Result<(f64, Span)> {
    if input.peek(LitFloat) {
        let lit: LitFloat = input.parse()?;
        return Ok((lit.base10_parse()?, lit.span()));
    }
    let lit: LitInt = input.parse()?;
    Ok((lit.base10_parse::<f64>()?, lit.span()))
}
