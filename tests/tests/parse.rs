//! The `mpc!` grammar: a full specification parses into the tree it says, expressions keep
//! mathematical precedence, and syntax mistakes are errors with our own messages.

use mpc_codegen::parse::{BinOp, Expr, Operand, Section, Spec, Weights};
use proc_macro2::TokenStream;
use quote::quote;

fn parse(tokens: TokenStream) -> syn::Result<Spec> {
    syn::parse2(tokens)
}

fn tracker() -> TokenStream {
    mpc_regenerate::spec_tokens("asr_tracker").expect("the tracker spec")
}

#[test]
fn full_specification_parses() {
    let spec = parse(tracker()).expect("parses");
    assert_eq!(spec.name, "AsrTracker");
    assert_eq!(spec.attrs.len(), 1, "the doc comment is kept");
    assert_eq!(spec.sections.len(), 14);
    let mut kinds = Vec::new();
    for s in &spec.sections {
        match s {
            Section::States(_, names) => {
                assert_eq!(
                    names.iter().map(|n| n.to_string()).collect::<Vec<_>>(),
                    ["x", "y", "theta", "u", "r"]
                );
                kinds.push("states");
            }
            Section::Inputs(_, names) => {
                assert_eq!(names.len(), 4);
                kinds.push("inputs");
            }
            Section::Params(_, params) => {
                assert_eq!(params.len(), 7);
                assert_eq!(params[5].name, "nr");
                assert_eq!(params[5].value.value, 3.2702e-4);
                kinds.push("params");
            }
            Section::Runtime(_, rt) => {
                assert_eq!(rt[0].name, "u_max");
                let (cap, fields) = rt[1].array.as_ref().expect("an array");
                assert_eq!(cap.base10_parse::<usize>().unwrap(), 8);
                assert_eq!(fields.len(), 3);
                kinds.push("runtime");
            }
            Section::Outputs(_, eqs) => {
                assert_eq!(eqs[0].name, "heading");
                kinds.push("outputs");
            }
            Section::Let(_, eq) => {
                assert!(eq.name == "fu" || eq.name == "fr");
                kinds.push("let");
            }
            Section::Dynamics {
                kind, equations, ..
            } => {
                assert_eq!(kind, "continuous");
                assert_eq!(equations.len(), 5);
                kinds.push("dynamics");
            }
            Section::Discretize {
                method, options, ..
            } => {
                assert_eq!(method, "rk4");
                assert_eq!(options[0].value.value, 0.05);
                assert_eq!(options[1].value.value, 5.0);
                kinds.push("discretize");
            }
            Section::Horizon(_, options) => {
                assert_eq!(
                    (options[0].value.value, options[1].value.value),
                    (20.0, 2.0)
                );
                kinds.push("horizon");
            }
            Section::Cost(_, terms, penalties) => {
                assert!(penalties.is_empty());
                assert_eq!(terms.len(), 3);
                assert_eq!(terms[0].kind, "track");
                assert_eq!(terms[0].targets.as_ref().unwrap().len(), 3);
                assert!(
                    matches!(&terms[0].weights, Weights::Diagonal(w, _) if w.len() == 3 && w[2].value == 10.0)
                );
                assert!(terms[1].targets.is_none());
                assert!(matches!(&terms[2].weights, Weights::Uniform(w) if w.value == 0.1));
                kinds.push("cost");
            }
            Section::Constraints(_, items) => {
                assert_eq!(items.len(), 4);
                let box_ = &items[0];
                assert_eq!(box_.chain.len(), 3);
                assert!(matches!(box_.chain[0][0], Operand::Number(n) if n.value == -3.0));
                assert_eq!(box_.chain[1].len(), 4);
                let soft = &items[1];
                assert!(
                    matches!(&soft.chain[0][0], Operand::Name { name, negated: true } if name == "u_max")
                );
                assert_eq!(soft.soft.as_ref().unwrap().1.value, 1e3);
                assert!(
                    matches!(&items[3].chain[1][0], Operand::Call(f, names) if f == "rate" && names.len() == 2)
                );
                kinds.push("constraints");
            }
            Section::Solver { mode, options, .. } => {
                assert_eq!(mode, "rti");
                assert!(options.is_empty());
                kinds.push("solver");
            }
            Section::Unroll(_, choice) => {
                assert_eq!(choice, "never");
                kinds.push("unroll");
            }
            Section::Feedback { .. } => panic!("the tracker declares no feedback"),
            Section::Condensing(..) => panic!("the tracker leaves the condensing to its size"),
        }
    }
    assert_eq!(kinds.iter().filter(|k| **k == "let").count(), 2);
}

/// `condensing stagewise;` and `condensing dense;` parse into their choice.
#[test]
fn condensing_parses() {
    for choice in ["stagewise", "dense"] {
        let word = syn::Ident::new(choice, proc_macro2::Span::call_site());
        let spec = parse(quote!(controller C { condensing #word; })).expect("parses");
        let Section::Condensing(_, c) = &spec.sections[0] else {
            panic!("not a condensing section: {:?}", spec.sections[0]);
        };
        assert_eq!(c, choice);
    }
}

/// `feedback lqr(point);` parses into its law and operating point, `feedback lqr;` without.
#[test]
fn feedback_parses() {
    for (tokens, point) in [
        (quote!(feedback lqr(theta = 0, f = 0.5);), 2),
        (quote!(feedback lqr;), 0),
    ] {
        let spec = parse(quote!(controller C { #tokens })).expect("parses");
        let Section::Feedback { law, point: p, .. } = &spec.sections[0] else {
            panic!("not a feedback section: {:?}", spec.sections[0]);
        };
        assert_eq!(law, "lqr");
        assert_eq!(p.len(), point);
    }
}

/// Evaluates a parsed expression with `x = 2`, `y = 3`.
fn value(e: &Expr) -> f64 {
    match e {
        Expr::Number(x, _) => *x,
        Expr::Name(n) => match n.to_string().as_str() {
            "x" => 2.0,
            "y" => 3.0,
            other => panic!("unknown {other}"),
        },
        Expr::Neg(a, _) => -value(a),
        Expr::Binary(op, a, b, _) => {
            let (a, b) = (value(a), value(b));
            match op {
                BinOp::Add => a + b,
                BinOp::Sub => a - b,
                BinOp::Mul => a * b,
                BinOp::Div => a / b,
            }
        }
        Expr::Pow(a, n, _) => value(a).powi(*n),
        Expr::Call(f, args) => match f.to_string().as_str() {
            "max" => value(&args[0]).max(value(&args[1])),
            "sqrt" => value(&args[0]).sqrt(),
            other => panic!("unknown {other}"),
        },
        // An array entry's field: `o.r = 0.5`.
        Expr::Field(o, f) => match (o.to_string().as_str(), f.to_string().as_str()) {
            ("o", "r") => 0.5,
            other => panic!("unknown field {other:?}"),
        },
    }
}

#[test]
fn expressions_keep_mathematical_precedence() {
    let cases: [(TokenStream, f64); 9] = [
        (quote!(1 + x * y), 7.0),
        (quote!(x * o.r ^ 2 + 1), 1.5),
        (quote!((x - 1) ^ 2 + (y - 1) ^ 2), 5.0),
        (quote!(-x ^ 2), -4.0),
        (quote!(x ^ -1 * 4), 2.0),
        (quote!(x ^ (-2)), 0.25),
        (quote!(y - x - 1), 0.0),
        (quote!(y / x / 2), 0.75),
        (quote!(max(x, y) * sqrt(x * 8) - -1.5), 13.5),
    ];
    for (tokens, expected) in cases {
        let text = tokens.to_string();
        let e = syn::parse::Parser::parse2(Expr::parse, tokens).expect("parses");
        assert_eq!(value(&e), expected, "{text}");
    }
}

#[test]
fn syntax_mistakes_have_our_messages() {
    let cases: [(TokenStream, &str); 6] = [
        (
            quote!(controller C { states { x } speed { x } }),
            "unknown section `speed`",
        ),
        (
            quote!(controller C { dynamics { x = 1 } }),
            "expected `continuous` or `discrete`",
        ),
        (
            quote!(controller C { let a = x^2.5; }),
            "powers must be integers",
        ),
        (
            quote!(controller C { cost { track [x] 1.0; } }),
            "expected `weight`",
        ),
        (
            quote!(controller C { params { m = heavy } }),
            "expected a number for `m`",
        ),
        (
            quote!(
                struct C {}
            ),
            "expected `controller Name { ... }`",
        ),
    ];
    for (tokens, message) in cases {
        let text = tokens.to_string();
        let err = parse(tokens).expect_err(&text);
        assert!(
            err.to_string().contains(message),
            "{text}: got `{err}`, expected `{message}`"
        );
    }
}
