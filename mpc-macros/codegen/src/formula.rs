//! Formulas read at run time in the model language: `1 - cos(2 * pi * x / 8)`, with the
//! same operators, integer powers `^` and functions as `mpc!`'s equations, parsed by the
//! same parser and lowered by the same code, so that a scenario file's path is written the
//! way a controller's dynamics are.

use syn::parse::{ParseStream, Parser};

use crate::model::{check_call, lower_expr};
use crate::parse::Expr;
use crate::symbolic::{Graph, Id};

/// A formula in named variables, ready to evaluate.
#[derive(Clone, Debug)]
pub struct Formula {
    graph: Graph,
    output: Id,
    variables: usize,
}

impl Formula {
    /// Parses `text` in `variables` (and the constant `pi`). A mistake is an error that
    /// names the token and what to write instead.
    pub fn parse(text: &str, variables: &[&str]) -> Result<Formula, String> {
        let parser = |input: ParseStream| {
            let e = Expr::parse(input)?;
            if input.is_empty() {
                Ok(e)
            } else {
                Err(input.error("unexpected text after the formula"))
            }
        };
        if let Some(m) = unbalanced(text) {
            return Err(format!("`{text}`: {m}"));
        }
        let e = parser
            .parse_str(text)
            .map_err(|e| format!("`{text}`: {e}"))?;
        check(&e, variables).map_err(|m| format!("`{text}`: {m}"))?;
        let mut graph = Graph::new();
        let inputs: Vec<Id> = variables.iter().map(|_| graph.input()).collect();
        let leaf = |g: &mut Graph, e: &Expr| match e {
            Expr::Name(n) if n == "pi" && !variables.contains(&"pi") => {
                g.constant(std::f64::consts::PI)
            }
            Expr::Name(n) => {
                let k = variables.iter().position(|v| n == v).expect("checked name");
                inputs[k]
            }
            _ => unreachable!("fields are rejected by `check`"),
        };
        let output = lower_expr(&mut graph, &e, &leaf);
        Ok(Formula {
            graph,
            output,
            variables: variables.len(),
        })
    }

    /// The formula's value at `values` (one per variable, in their order).
    pub fn eval(&self, values: &[f64]) -> f64 {
        assert_eq!(values.len(), self.variables, "one value per variable");
        self.graph.eval(values, &[self.output])[0]
    }
}

/// Every name a variable or `pi`, every function known with its number of arguments.
fn check(e: &Expr, variables: &[&str]) -> Result<(), String> {
    match e {
        Expr::Number(..) => Ok(()),
        Expr::Name(n) if n == "pi" || variables.iter().any(|v| n == v) => Ok(()),
        Expr::Name(n) => Err(format!(
            "unknown name `{n}`: use {} or `pi`",
            variables
                .iter()
                .map(|v| format!("`{v}`"))
                .collect::<Vec<_>>()
                .join(", ")
        )),
        Expr::Field(o, f) => Err(format!("`{o}.{f}`: a formula has no fields")),
        Expr::Neg(a, _) | Expr::Pow(a, _, _) => check(a, variables),
        Expr::Binary(_, a, b, _) => check(a, variables).and_then(|_| check(b, variables)),
        Expr::Call(f, args) => {
            check_call(f, args.len())?;
            args.iter().try_for_each(|a| check(a, variables))
        }
    }
}

/// Where the brackets of `text` do not pair up, said plainly: the tokeniser refuses such a
/// text with only "cannot parse string into token stream".
fn unbalanced(text: &str) -> Option<String> {
    let mut open: Vec<(usize, char)> = Vec::new();
    for (i, ch) in text.chars().enumerate() {
        let opener = match ch {
            '(' | '[' | '{' => {
                open.push((i + 1, ch));
                continue;
            }
            ')' => '(',
            ']' => '[',
            '}' => '{',
            _ => continue,
        };
        match open.pop() {
            Some((_, o)) if o == opener => {}
            Some((at, o)) => {
                return Some(format!(
                    "`{ch}` at character {} does not close the `{o}` at character {at}",
                    i + 1
                ));
            }
            None => return Some(format!("`{ch}` at character {} closes nothing", i + 1)),
        }
    }
    open.pop()
        .map(|(at, o)| format!("the `{o}` at character {at} is never closed"))
}
