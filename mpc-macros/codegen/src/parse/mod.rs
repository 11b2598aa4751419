//! Tokens to a spanned syntax tree, nothing else: which names exist, which sections are
//! missing or repeated, and what the numbers mean is the model stage's business, so that
//! every such mistake can point at its token with a message of our own.
//!
//! The grammar (`{ }` repeat, `[ ]` optional, quoted tokens literal):
//!
//! ```text
//! spec        = { attribute } [ vis ] "controller" Ident "{" { section } "}"
//!               (attributes pass to the controller struct, but for `#[mpc(crate = path)]`,
//!               the path the expansion reaches the runtime by, `::mpc_runtime` by default)
//! section     = "states" "{" names "}"
//!             | "inputs" "{" names "}"
//!             | "params" "{" Ident "=" number { "," Ident "=" number } [ "," ] "}"
//!             | "runtime" "{" runtime { "," runtime } [ "," ] "}"
//!             | "outputs" "{" Ident "=" expr { "," Ident "=" expr } [ "," ] "}"
//!             | "let" Ident "=" expr ";"
//!             | "dynamics" ( "continuous" | "discrete" ) "{" Ident "=" expr { "," ... } "}"
//!             | "discretize" Ident "(" option { "," option } ")" ";"
//!             | "horizon" "{" option { "," option } "}"
//!             | "cost" "{" { term } "}"
//!             | "constraints" "{" { constraint } "}"
//!             | "solver" Ident [ "(" option { "," option } ")" ] ";"
//!             | "feedback" "lqr" [ "(" Ident "=" number { "," Ident "=" number } ")" ] ";"
//!                           (a pre-stabilising feedback u = K (x - x*) + v, at a point)
//!             | "unroll" ( "always" | "never" ) ";"   (default: by the instance's size)
//!             | "condensing" ( "stagewise" | "dense" ) ";"   (default: by size, where it can)
//! runtime     = Ident [ "[" int "]" "{" names "}" ] [ scope ]
//!                           (a value, an array of records, or `per stage` a value per stage)
//! option      = Ident "=" number | "hessian" "=" ( "exact" | "gauss_newton" )   (sqp only)
//!             | "control" "=" "[" int { "," int } "]"   (block lengths, summing to prediction)
//!             | "warm_start" "=" ( "shift" | "previous" )                     (ltv, rti, sqp)
//! term        = Ident [ "[" names "]" ] "weight" weights [ scope ] ";"   (track, input, ...)
//!             | "terminal" "lqr" [ "(" Ident "=" number { "," Ident "=" number } ")" ] ";"
//!                           (the LQR cost beyond the horizon, at an operating point)
//!             | "penalty" [ "for" Ident "in" Ident ] ":" expr [ scope ] ";"
//!                           (a stage penalty at (x_{k+1}, u_k), summed over an array's
//!                           entries; of the inputs alone, once per move unless per stage)
//! weights     = "diag" "(" number { "," number } ")" | number
//!             | "[" row { "," row } "]"      (a full symmetric matrix, row by row)
//! row         = "[" number { "," number } "]"
//! constraint  = operands { "<=" operands } [ scope ] [ stages ]
//!               [ "soft" "(" number [ "," "l2" "=" number ] [ "," "per_horizon" ] ")"
//!               | "hard" ] ";"
//! stages      = "stages" int ( ".." [ int ] | "..=" int ) | "terminal"
//!                           (the predicted states a bound on states or outputs holds at,
//!                           as a Rust range; `terminal` is x_Np alone)
//! scope       = "per" "stage"        (input weights and penalties of the inputs alone: at
//!                                     every stage, not once per move; a run-time value:
//!                                     one per stage)
//!             | "between" "moves"    (increments: not the first, against the previous input)
//! operands    = operand { "," operand }
//! operand     = number | [ "-" ] Ident | Ident "(" names ")"    (e.g. rate(f1, f2))
//! names       = Ident { "," Ident } [ "," ]
//! expr        = sum; sum = product { ("+" | "-") product }; product = unary { ("*" | "/") unary }
//! unary       = "-" unary | power; power = primary [ "^" int ]
//! primary     = number | Ident | Ident "." Ident | Ident "(" expr { "," expr } ")" | "(" expr ")"
//! ```

mod expr;

pub use expr::{BinOp, Expr};

use proc_macro2::Span;
use syn::parse::{Parse, ParseStream};
use syn::punctuated::Punctuated;
use syn::{Attribute, Ident, LitInt, Token, Visibility, braced, bracketed, parenthesized};

use expr::parse_number_literal;

/// A whole `mpc!` specification.
#[derive(Clone, Debug)]
pub struct Spec {
    /// Attributes, doc comments among them, carried to the controller struct.
    pub attrs: Vec<Attribute>,
    /// `#[mpc(crate = path)]`: the path the expansion reaches the runtime by (default
    /// `::mpc_runtime`), for a crate that depends on it through a re-export.
    pub krate: Option<syn::Path>,
    /// Visibility of the generated items.
    pub vis: Visibility,
    /// The `controller` keyword.
    pub keyword: Ident,
    /// The controller's name.
    pub name: Ident,
    /// The sections, in the order written.
    pub sections: Vec<Section>,
}

/// A number with the span of its literal.
#[derive(Clone, Copy, Debug)]
pub struct Number {
    /// Value.
    pub value: f64,
    /// Where it was written.
    pub span: Span,
}

/// `name = number`.
#[derive(Clone, Debug)]
pub struct Setting {
    /// The name.
    pub name: Ident,
    /// The number (NaN, where it was written, for a word).
    pub value: Number,
    /// A word instead of a number (`hessian = exact`); only `hessian` and `warm_start` take
    /// one.
    pub word: Option<Ident>,
    /// A list of numbers instead of one (`control = [1, 1, 2, 4, 12]`, the block lengths);
    /// `value` is then NaN at the list's span.
    pub list: Option<Vec<Number>>,
}

/// A run-time parameter: a value, or a fixed-capacity array of records.
#[derive(Clone, Debug)]
pub struct RuntimeParam {
    /// Its name.
    pub name: Ident,
    /// Capacity and field names, for an array.
    pub array: Option<(LitInt, Vec<Ident>)>,
    /// `per stage` after a value's name: one value per stage.
    pub scope: Option<(Ident, Ident)>,
}

/// `name = expr`.
#[derive(Clone, Debug)]
pub struct Equation {
    /// Left-hand side.
    pub name: Ident,
    /// Right-hand side.
    pub expr: Expr,
}

/// A cost term: `track [x, y] weight diag(1, 2);`, `input weight 0.01;`, `terminal lqr;`
#[derive(Clone, Debug)]
pub struct CostTerm {
    /// What kind of term (`track`, `terminal`, `input`, `input_rate`, ...).
    pub kind: Ident,
    /// The quantities it applies to, if listed.
    pub targets: Option<Vec<Ident>>,
    /// The `weight` keyword, or `lqr`.
    pub weight_keyword: Ident,
    /// The weights.
    pub weights: Weights,
    /// `per stage` or `between moves` after the weights: the words, as written.
    pub scope: Option<(Ident, Ident)>,
}

/// `penalty [for o in array:] expr;`
#[derive(Clone, Debug)]
pub struct Penalty {
    /// The `penalty` keyword.
    pub keyword: Ident,
    /// `o` and `array` of `for o in array:`.
    pub over: Option<(Ident, Ident)>,
    /// The penalty's value at a stage.
    pub expr: Expr,
    /// `per stage` after the expression: the words, as written.
    pub scope: Option<(Ident, Ident)>,
}

/// Weights: a diagonal, one number for all, a full matrix, or the LQR cost.
#[derive(Clone, Debug)]
pub enum Weights {
    /// `diag(w1, w2, ...)`, with the span of `diag`.
    Diagonal(Vec<Number>, Span),
    /// `w`.
    Uniform(Number),
    /// `[[w11, w12], [w21, w22]]`, row by row, with the span of the outer brackets.
    Matrix(Vec<Vec<Number>>, Span),
    /// `lqr` or `lqr(x = 0, u = 0)`: the solution of the Riccati equation, linearised at the
    /// operating point given (names not given are 0).
    Lqr(Vec<Setting>),
}

/// One operand of a constraint chain.
#[derive(Clone, Debug)]
pub enum Operand {
    /// A number.
    Number(Number),
    /// A name (a state, input, output, or a run-time bound), possibly negated.
    Name {
        /// The name.
        name: Ident,
        /// Written with a leading minus.
        negated: bool,
    },
    /// `f(names)`, e.g. `rate(f1, f2)` for input increments.
    Call(Ident, Vec<Ident>),
}

/// `a <= b <= c [soft(w)];` with each of `a`, `b`, `c` a comma-separated list of operands.
#[derive(Clone, Debug)]
pub struct Constraint {
    /// The operand lists between `<=`.
    pub chain: Vec<Vec<Operand>>,
    /// `soft(w)`, `soft(w, l2 = v)`, `soft(w, per_horizon)`: the `soft` keyword, the l1
    /// weight and the options.
    pub soft: Option<(Ident, Number, SoftOptions)>,
    /// `hard`: the keyword (a state or output bound held in the prediction as a QP row).
    pub hard: Option<Ident>,
    /// `between moves` (increment bounds only): the words, as written.
    pub scope: Option<(Ident, Ident)>,
    /// `stages a..b` or `terminal` (bounds on states and outputs only).
    pub stages: Option<StageScope>,
    /// Where the constraint starts.
    pub span: Span,
}

/// The options of `soft(w, ..)`, as written.
#[derive(Clone, Debug, Default)]
pub struct SoftOptions {
    /// `l2 = v`: the slacks' l2 weight.
    pub l2: Option<Number>,
    /// `per_horizon`: one slack per side for all stages.
    pub per_horizon: Option<Ident>,
}

/// The predicted states a bound holds at, as written.
#[derive(Clone, Debug)]
pub enum StageScope {
    /// `stages a..b` (to `b - 1`), `stages a..=b`, or `stages a..` (to the horizon's end).
    Range {
        /// The `stages` keyword.
        keyword: Ident,
        /// The first stage.
        first: LitInt,
        /// The end, and whether it is included (`..=`); none for `a..`.
        end: Option<(LitInt, bool)>,
    },
    /// `terminal`: the last predicted state only.
    Terminal(Ident),
}

impl StageScope {
    /// The span of its keyword.
    pub fn span(&self) -> Span {
        match self {
            StageScope::Range { keyword, .. } | StageScope::Terminal(keyword) => keyword.span(),
        }
    }
}

/// A section of the specification, with the span of its keyword.
#[derive(Clone, Debug)]
pub enum Section {
    /// `states { ... }`
    States(Ident, Vec<Ident>),
    /// `inputs { ... }`
    Inputs(Ident, Vec<Ident>),
    /// `params { name = number, ... }`: compile-time constants.
    Params(Ident, Vec<Setting>),
    /// `runtime { ... }`: values given at each solve.
    Runtime(Ident, Vec<RuntimeParam>),
    /// `outputs { name = expr, ... }`: tracked expressions of the states.
    Outputs(Ident, Vec<Equation>),
    /// `let name = expr;`
    Let(Ident, Equation),
    /// `dynamics continuous { ... }` or `dynamics discrete { ... }`.
    Dynamics {
        /// `dynamics`.
        keyword: Ident,
        /// `continuous` or `discrete`.
        kind: Ident,
        /// One equation per state.
        equations: Vec<Equation>,
    },
    /// `discretize method(options);`
    Discretize {
        /// `discretize`.
        keyword: Ident,
        /// `euler` or `rk4`.
        method: Ident,
        /// `dt = ..`, `substeps = ..`.
        options: Vec<Setting>,
    },
    /// `horizon { prediction = .., control = .. }`
    Horizon(Ident, Vec<Setting>),
    /// `cost { ... }`: weighted terms and penalties.
    Cost(Ident, Vec<CostTerm>, Vec<Penalty>),
    /// `constraints { ... }`
    Constraints(Ident, Vec<Constraint>),
    /// `unroll always;` or `unroll never;`: forces the condensing code's form.
    Unroll(Ident, Ident),
    /// `condensing stagewise;` or `condensing dense;`: forces the condensing's method.
    Condensing(Ident, Ident),
    /// `feedback lqr(point);`: a pre-stabilising feedback, linearised at an operating point.
    Feedback {
        /// `feedback`.
        keyword: Ident,
        /// `lqr`.
        law: Ident,
        /// The operating point, states and inputs by name.
        point: Vec<Setting>,
    },
    /// `solver mode(options);`
    Solver {
        /// `solver`.
        keyword: Ident,
        /// `qp`, `ltv`, `rti`, `sqp`.
        mode: Ident,
        /// Options such as `max_iter = 10, tol = 1e-6`.
        options: Vec<Setting>,
    },
}

const SECTIONS: &str = "`states`, `inputs`, `params`, `runtime`, `outputs`, `let`, `dynamics`, \
                        `discretize`, `horizon`, `cost`, `constraints`, `feedback`, `solver`, \
                        `unroll` or `condensing`";

impl Parse for Spec {
    fn parse(input: ParseStream) -> syn::Result<Self> {
        let mut attrs = input.call(Attribute::parse_outer)?;
        let krate = take_crate_path(&mut attrs)?;
        let vis: Visibility = input.parse()?;
        let keyword: Ident = input
            .parse()
            .map_err(|e| syn::Error::new(e.span(), "expected `controller Name { ... }`"))?;
        if keyword != "controller" {
            return Err(syn::Error::new(
                keyword.span(),
                "expected `controller Name { ... }`",
            ));
        }
        let name: Ident = input.parse()?;
        let body;
        braced!(body in input);
        let mut sections = Vec::new();
        while !body.is_empty() {
            sections.push(parse_section(&body)?);
        }
        if !input.is_empty() {
            return Err(input.error("one controller per `mpc!`: unexpected tokens after its `}`"));
        }
        Ok(Spec {
            attrs,
            krate,
            vis,
            keyword,
            name,
            sections,
        })
    }
}

/// Removes the `#[mpc(...)]` attributes and returns the runtime path one of them gives:
/// `#[mpc(crate = path)]`, the path also accepted as a string (as serde's).
fn take_crate_path(attrs: &mut Vec<Attribute>) -> syn::Result<Option<syn::Path>> {
    let mut krate = None;
    for attr in attrs.iter().filter(|a| a.path().is_ident("mpc")) {
        attr.parse_nested_meta(|meta| {
            if !meta.path.is_ident("crate") {
                return Err(meta.error("expected `crate = path::to::mpc_runtime`"));
            }
            let value = meta.value()?;
            krate = Some(if value.peek(syn::LitStr) {
                value.parse::<syn::LitStr>()?.parse()?
            } else {
                value.parse()?
            });
            Ok(())
        })?;
    }
    attrs.retain(|a| !a.path().is_ident("mpc"));
    Ok(krate)
}

fn parse_section(input: ParseStream) -> syn::Result<Section> {
    if input.peek(Token![let]) {
        let kw: Token![let] = input.parse()?;
        let keyword = Ident::new("let", kw.span);
        let eq = parse_equation(input)?;
        input.parse::<Token![;]>()?;
        return Ok(Section::Let(keyword, eq));
    }
    let keyword: Ident = input
        .parse()
        .map_err(|e| syn::Error::new(e.span(), format!("expected a section: {SECTIONS}")))?;
    let section = match keyword.to_string().as_str() {
        "states" => Section::States(keyword, braced_names(input)?),
        "inputs" => Section::Inputs(keyword, braced_names(input)?),
        "params" => {
            let content;
            braced!(content in input);
            Section::Params(keyword, terminated(&content, parse_setting)?)
        }
        "runtime" => {
            let content;
            braced!(content in input);
            Section::Runtime(keyword, terminated(&content, parse_runtime)?)
        }
        "outputs" => {
            let content;
            braced!(content in input);
            Section::Outputs(keyword, terminated(&content, parse_equation)?)
        }
        "dynamics" => {
            let kind: Ident = input.parse().map_err(|e| {
                syn::Error::new(
                    e.span(),
                    "expected `continuous` or `discrete` after `dynamics`",
                )
            })?;
            let content;
            braced!(content in input);
            let equations = terminated(&content, parse_equation)?;
            Section::Dynamics {
                keyword,
                kind,
                equations,
            }
        }
        "discretize" => {
            let method: Ident = input.parse()?;
            let content;
            parenthesized!(content in input);
            let options = terminated(&content, parse_setting)?;
            input.parse::<Token![;]>()?;
            Section::Discretize {
                keyword,
                method,
                options,
            }
        }
        "horizon" => {
            let content;
            braced!(content in input);
            Section::Horizon(keyword, terminated(&content, parse_setting)?)
        }
        "cost" => {
            let content;
            braced!(content in input);
            let mut terms = Vec::new();
            let mut penalties = Vec::new();
            while !content.is_empty() {
                if content.peek(Ident) && content.fork().parse::<Ident>()? == "penalty" {
                    penalties.push(parse_penalty(&content)?);
                } else {
                    terms.push(parse_cost_term(&content)?);
                }
            }
            Section::Cost(keyword, terms, penalties)
        }
        "constraints" => {
            let content;
            braced!(content in input);
            let mut items = Vec::new();
            while !content.is_empty() {
                items.push(parse_constraint(&content)?);
            }
            Section::Constraints(keyword, items)
        }
        "unroll" => {
            let choice: Ident = input.parse()?;
            input.parse::<Token![;]>()?;
            Section::Unroll(keyword, choice)
        }
        "condensing" => {
            let choice: Ident = input.parse()?;
            input.parse::<Token![;]>()?;
            Section::Condensing(keyword, choice)
        }
        "feedback" => {
            let law: Ident = input.parse()?;
            let point = optional_settings(input)?;
            input.parse::<Token![;]>()?;
            Section::Feedback {
                keyword,
                law,
                point,
            }
        }
        "solver" => {
            let mode: Ident = input.parse()?;
            let options = optional_settings(input)?;
            input.parse::<Token![;]>()?;
            Section::Solver {
                keyword,
                mode,
                options,
            }
        }
        other => {
            return Err(syn::Error::new(
                keyword.span(),
                format!("unknown section `{other}`: expected {SECTIONS}"),
            ));
        }
    };
    Ok(section)
}

/// Items separated by commas, a trailing comma allowed.
fn terminated<T>(
    input: ParseStream,
    item: fn(ParseStream) -> syn::Result<T>,
) -> syn::Result<Vec<T>> {
    let list: Punctuated<T, Token![,]> = Punctuated::parse_terminated_with(input, item)?;
    Ok(list.into_iter().collect())
}

fn braced_names(input: ParseStream) -> syn::Result<Vec<Ident>> {
    let content;
    braced!(content in input);
    terminated(&content, |s| s.parse::<Ident>())
}

fn parse_setting(input: ParseStream) -> syn::Result<Setting> {
    let name: Ident = input.parse()?;
    input.parse::<Token![=]>()?;
    if (name == "hessian" || name == "warm_start" || name == "shooting") && input.peek(Ident) {
        let word: Ident = input.parse()?;
        return Ok(Setting {
            name,
            value: Number {
                value: f64::NAN,
                span: word.span(),
            },
            word: Some(word),
            list: None,
        });
    }
    if name == "control" && input.peek(syn::token::Bracket) {
        let content;
        let brackets = bracketed!(content in input);
        let list = terminated(&content, parse_number).map_err(|e| {
            syn::Error::new(
                e.span(),
                "block lengths are numbers: `control = [1, 1, 2, 4]`",
            )
        })?;
        return Ok(Setting {
            name,
            value: Number {
                value: f64::NAN,
                span: brackets.span.join(),
            },
            word: None,
            list: Some(list),
        });
    }
    let negative = input.peek(Token![-]);
    if negative {
        input.parse::<Token![-]>()?;
    }
    let (value, span) = parse_number_literal(input)
        .map_err(|e| syn::Error::new(e.span(), format!("expected a number for `{name}`")))?;
    Ok(Setting {
        name,
        value: Number {
            value: if negative { -value } else { value },
            span,
        },
        word: None,
        list: None,
    })
}

/// `(name = value, ...)` if present, else no settings.
fn optional_settings(input: ParseStream) -> syn::Result<Vec<Setting>> {
    if !input.peek(syn::token::Paren) {
        return Ok(Vec::new());
    }
    let content;
    parenthesized!(content in input);
    terminated(&content, parse_setting)
}

fn parse_runtime(input: ParseStream) -> syn::Result<RuntimeParam> {
    let name: Ident = input.parse()?;
    let array = if input.peek(syn::token::Bracket) {
        let content;
        bracketed!(content in input);
        let capacity: LitInt = content.parse()?;
        Some((capacity, braced_names(input)?))
    } else {
        None
    };
    let scope = parse_scope(input)?;
    Ok(RuntimeParam { name, array, scope })
}

fn parse_equation(input: ParseStream) -> syn::Result<Equation> {
    let name: Ident = input.parse()?;
    input.parse::<Token![=]>()?;
    let expr = Expr::parse(input)?;
    Ok(Equation { name, expr })
}

fn parse_number(input: ParseStream) -> syn::Result<Number> {
    let negative = input.peek(Token![-]);
    if negative {
        input.parse::<Token![-]>()?;
    }
    let (value, span) =
        parse_number_literal(input).map_err(|e| syn::Error::new(e.span(), "expected a number"))?;
    Ok(Number {
        value: if negative { -value } else { value },
        span,
    })
}

fn parse_penalty(input: ParseStream) -> syn::Result<Penalty> {
    let keyword: Ident = input.parse()?;
    let over = if input.peek(Token![for]) {
        input.parse::<Token![for]>()?;
        let entry: Ident = input.parse()?;
        input.parse::<Token![in]>().map_err(|e| {
            syn::Error::new(e.span(), "expected `in`: `penalty for o in obstacles: ...`")
        })?;
        let array: Ident = input.parse()?;
        input.parse::<Token![:]>().map_err(|e| {
            syn::Error::new(e.span(), "expected `:` before the penalty's expression")
        })?;
        Some((entry, array))
    } else {
        if input.peek(Token![:]) {
            input.parse::<Token![:]>()?;
        }
        None
    };
    let expr = Expr::parse(input)?;
    let scope = parse_scope(input)?;
    input.parse::<Token![;]>()?;
    Ok(Penalty {
        keyword,
        over,
        expr,
        scope,
    })
}

fn parse_cost_term(input: ParseStream) -> syn::Result<CostTerm> {
    let kind: Ident = input.parse()?;
    let targets = if input.peek(syn::token::Bracket) {
        let content;
        bracketed!(content in input);
        Some(terminated(&content, |s| s.parse::<Ident>())?)
    } else {
        None
    };
    let weight_keyword: Ident = input
        .parse()
        .map_err(|e| syn::Error::new(e.span(), "expected `weight` and the weights"))?;
    if weight_keyword == "lqr" {
        let point = optional_settings(input)?;
        input.parse::<Token![;]>()?;
        return Ok(CostTerm {
            kind,
            targets,
            weight_keyword,
            weights: Weights::Lqr(point),
            scope: None,
        });
    }
    if weight_keyword != "weight" {
        return Err(syn::Error::new(
            weight_keyword.span(),
            "expected `weight` and the weights, or `lqr` after `terminal`",
        ));
    }
    let weights = if input.peek(syn::token::Bracket) {
        parse_weight_matrix(input)?
    } else if input.peek(Ident) {
        let diag: Ident = input.parse()?;
        if diag != "diag" {
            return Err(syn::Error::new(diag.span(), MATRIX_FORMS));
        }
        let content;
        parenthesized!(content in input);
        let weights = terminated(&content, parse_number)
            .map_err(|e| syn::Error::new(e.span(), "weights must be numbers"))?;
        Weights::Diagonal(weights, diag.span())
    } else {
        Weights::Uniform(parse_number(input).map_err(|e| syn::Error::new(e.span(), MATRIX_FORMS))?)
    };
    let scope = parse_scope(input)?;
    input.parse::<Token![;]>()?;
    Ok(CostTerm {
        kind,
        targets,
        weight_keyword,
        weights,
        scope,
    })
}

/// `per stage` or `between moves`, if written: which stages or moves a term or bound covers.
fn parse_scope(input: ParseStream) -> syn::Result<Option<(Ident, Ident)>> {
    if !(input.peek(Ident) && input.peek2(Ident)) {
        return Ok(None);
    }
    let fork = input.fork();
    let first: Ident = fork.parse()?;
    if first != "per" && first != "between" {
        return Ok(None);
    }
    let (first, second): (Ident, Ident) = (input.parse()?, input.parse()?);
    let expected = if first == "per" { "stage" } else { "moves" };
    if second != expected {
        return Err(syn::Error::new(
            second.span(),
            format!("expected `{first} {expected}`"),
        ));
    }
    Ok(Some((first, second)))
}

/// What may follow a bound's quantities, for the messages.
const BOUND_TAIL: &str = "expected `;`, or before it `between moves` (increments), `stages a..b` \
     or `terminal` (the predicted states x_a..x_(b-1) or x_Np; by default every one, x_1..x_Np), \
     then `soft(w)` or `hard` (states and outputs)";

/// After `soft(w`: `, l2 = v` and `, per_horizon` if there, then the end.
fn parse_soft_options(content: ParseStream) -> syn::Result<SoftOptions> {
    const SOFT: &str = "`soft` takes the l1 weight of a slack per side and stage, `soft(w)` \
                        (its l2 weight 0.01 w), then optionally its l2 weight, `l2 = 0` the \
                        exact penalty, and `per_horizon`, one slack per side for all stages: \
                        `soft(w, l2 = 0, per_horizon)`";
    let error = |e: syn::Error| syn::Error::new(e.span(), SOFT);
    let mut options = SoftOptions::default();
    while !content.is_empty() {
        content.parse::<Token![,]>().map_err(error)?;
        let name: Ident = content.parse().map_err(error)?;
        if name == "l2" && options.l2.is_none() {
            content.parse::<Token![=]>().map_err(error)?;
            options.l2 = Some(parse_number(content)?);
        } else if name == "per_horizon" && options.per_horizon.is_none() {
            options.per_horizon = Some(name);
        } else {
            return Err(syn::Error::new(name.span(), SOFT));
        }
    }
    Ok(options)
}

/// `stages a..b`, `stages a..=b`, `stages a..` or `terminal`, if there.
fn parse_stage_scope(input: ParseStream) -> syn::Result<Option<StageScope>> {
    if !input.peek(Ident) {
        return Ok(None);
    }
    let fork = input.fork();
    let keyword: Ident = fork.parse()?;
    if keyword == "terminal" {
        input.parse::<Ident>()?;
        return Ok(Some(StageScope::Terminal(keyword)));
    }
    if keyword != "stages" {
        return Ok(None);
    }
    input.parse::<Ident>()?;
    const RANGE: &str = "expected a range of predicted states: `stages 1..10` (x_1 to x_9), \
                         `stages 1..=10`, or `stages 5..` (to the horizon's end)";
    let first: LitInt = input
        .parse()
        .map_err(|e| syn::Error::new(e.span(), RANGE))?;
    let inclusive = if input.peek(Token![..=]) {
        input.parse::<Token![..=]>()?;
        true
    } else if input.peek(Token![..]) {
        input.parse::<Token![..]>()?;
        false
    } else {
        return Err(input.error(RANGE));
    };
    let end = if input.peek(LitInt) {
        Some((input.parse::<LitInt>()?, inclusive))
    } else if inclusive {
        return Err(input.error(RANGE));
    } else {
        None
    };
    Ok(Some(StageScope::Range {
        keyword,
        first,
        end,
    }))
}

const MATRIX_FORMS: &str =
    "expected a number, `diag(w1, w2, ...)` or a full matrix `[[w11, w12], [w21, w22]]`";

/// `[[w11, w12], [w21, w22]]`: rows of numbers.
fn parse_weight_matrix(input: ParseStream) -> syn::Result<Weights> {
    let content;
    let brackets = bracketed!(content in input);
    let rows = terminated(&content, |row| {
        if !row.peek(syn::token::Bracket) {
            return Err(row.error("expected a row `[w1, w2, ...]`: a matrix is a list of rows"));
        }
        let numbers;
        bracketed!(numbers in row);
        terminated(&numbers, parse_number)
            .map_err(|e| syn::Error::new(e.span(), "weights must be numbers"))
    })?;
    Ok(Weights::Matrix(rows, brackets.span.join()))
}

fn parse_operand(input: ParseStream) -> syn::Result<Operand> {
    if input.peek(Token![-]) && input.peek2(Ident) {
        input.parse::<Token![-]>()?;
        return Ok(Operand::Name {
            name: input.parse()?,
            negated: true,
        });
    }
    if input.peek(Ident) {
        let name: Ident = input.parse()?;
        if input.peek(syn::token::Paren) {
            let content;
            parenthesized!(content in input);
            return Ok(Operand::Call(
                name,
                terminated(&content, |s| s.parse::<Ident>())?,
            ));
        }
        return Ok(Operand::Name {
            name,
            negated: false,
        });
    }
    Ok(Operand::Number(parse_number(input)?))
}

fn parse_constraint(input: ParseStream) -> syn::Result<Constraint> {
    let span = input.span();
    let mut chain = Vec::new();
    loop {
        let mut group = vec![parse_operand(input)?];
        while input.peek(Token![,]) {
            input.parse::<Token![,]>()?;
            group.push(parse_operand(input)?);
        }
        chain.push(group);
        if input.peek(Token![<=]) {
            input.parse::<Token![<=]>()?;
            continue;
        }
        if input.peek(Token![>=])
            || input.peek(Token![==])
            || input.peek(Token![<])
            || input.peek(Token![>])
        {
            return Err(input.error(
                "bounds are written with `<=` only: `lo <= q <= hi`, `lo <= q` (for `q >= lo`) \
                 or `q <= hi`",
            ));
        }
        break;
    }
    let scope = parse_scope(input)?;
    let stages = parse_stage_scope(input)?;
    let (mut soft, mut hard) = (None, None);
    if input.peek(Ident) {
        let kw: Ident = input.parse()?;
        if kw == "hard" {
            hard = Some(kw);
        } else if kw == "soft" {
            let content;
            parenthesized!(content in input);
            let w = parse_number(&content)?;
            let options = parse_soft_options(&content)?;
            soft = Some((kw, w, options));
        } else {
            return Err(syn::Error::new(kw.span(), BOUND_TAIL));
        }
    }
    input
        .parse::<Token![;]>()
        .map_err(|e| syn::Error::new(e.span(), BOUND_TAIL))?;
    Ok(Constraint {
        chain,
        soft,
        hard,
        scope,
        stages,
        span,
    })
}
