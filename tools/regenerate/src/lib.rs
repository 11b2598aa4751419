//! The expansions under `generated/src`: every `mpc!` instance of `generated/specs`, expanded
//! by the code generator and formatted with prettyplease, so a reader sees exactly the code
//! a specification becomes, and the `generated` crate compiles that very code.
//!
//! A spec file holds one `mpc_macros::mpc! { ... }` invocation. An instance may also get
//! variants, the same specification under another name with one more section (the other
//! form of the condensing, for the test that both forms agree).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use mpc_codegen::parse::Spec;
use proc_macro2::TokenStream;

/// Explicit blocks, input weights per stage, increments between moves only.
macro_rules! BLOCKED_SECTIONS {
    () => {
        "horizon { prediction = 15, control = [1, 2, 4, 8] }
         cost {
             track [px, py, theta] weight diag(10, 10, 0.5);
             input weight diag(0.1, 0.1) per stage;
             input_rate weight 0.05 between moves;
         }
         constraints {
             0 <= v <= 1;
             -1.5 <= w <= 1.5;
             -0.6 <= rate(v, w) <= 0.6 between moves;
         }"
    };
}
const BLOCKED: &str = BLOCKED_SECTIONS!();

/// Variants: (spec file stem, controller name, the sections that replace the spec's of
/// their kind).
pub const VARIANTS: &[(&str, &str, &str)] = &[
    ("unicycle", "UnicycleLooped", "unroll never;"),
    ("unicycle", "UnicycleBlocked", BLOCKED),
    (
        "unicycle",
        "UnicycleBlockedLooped",
        concat!(BLOCKED_SECTIONS!(), "unroll never;"),
    ),
    ("asr_tracker", "AsrTrackerUnrolled", "unroll always;"),
    (
        "asr_tracker_rti",
        "AsrTrackerHard",
        "constraints { -3.0 <= f1, f2, f3, f4 <= 3.0; -u_max <= u <= u_max hard; \
         -r_max <= r <= r_max hard; }",
    ),
    (
        "asr_tracker_rti",
        "AsrTrackerBlocked",
        "constraints { -3.0 <= f1, f2, f3, f4 <= 3.0; }",
    ),
    (
        "asr_tracker_rti",
        "AsrTrackerUnblocked",
        "horizon { prediction = 20, control = 20 } \
         constraints { -3.0 <= f1, f2, f3, f4 <= 3.0; }",
    ),
    (
        "asr_tracker_rti",
        "AsrTrackerSoft20",
        "horizon { prediction = 20, control = 20 }",
    ),
    (
        "asr_tracker_rti",
        "AsrTrackerPerHorizon20",
        "horizon { prediction = 20, control = 20 } \
         constraints { -3.0 <= f1, f2, f3, f4 <= 3.0; -u_max <= u <= u_max soft(0.5, per_horizon); \
         -r_max <= r <= r_max soft(0.5); }",
    ),
    (
        "asr_tracker_rti",
        "AsrTrackerHard20",
        "horizon { prediction = 20, control = 20 } \
         constraints { -3.0 <= f1, f2, f3, f4 <= 3.0; -u_max <= u <= u_max hard; \
         -r_max <= r <= r_max hard; }",
    ),
    (
        "asr_tracker_rti",
        "AsrTrackerUnblockedDense",
        "horizon { prediction = 20, control = 20 } \
         constraints { -3.0 <= f1, f2, f3, f4 <= 3.0; } condensing dense;",
    ),
    (
        "economic_unicycle",
        "EconomicUnicycleLooped",
        "unroll never;",
    ),
    (
        "economic_unicycle",
        "EconomicUnicycleSqp",
        "solver sqp(max_iter = 100, tol = 1e-9, hessian = exact);",
    ),
    ("docking_cart", "DockingCartLooped", "unroll never;"),
    ("heating", "HeatingLooped", "unroll never;"),
    ("windy_cart", "WindyCartLooped", "unroll never;"),
    (
        "mass_spring",
        "MassSpringExact",
        "constraints { -f_max <= f <= f_max; -v_max <= v <= v_max soft(5, l2 = 0); \
         spring <= 1.5 soft(50, l2 = 5); }",
    ),
    (
        "mass_spring",
        "MassSpringRegularised",
        "constraints { -f_max <= f <= f_max; -v_max <= v <= v_max soft(5); \
         spring <= 1.5 soft(50, l2 = 5); }",
    ),
    (
        "mass_spring",
        "MassSpringPerHorizon",
        "constraints { -f_max <= f <= f_max; -v_max <= v <= v_max soft(5, per_horizon); \
         spring <= 1.5 soft(50, l2 = 5); }",
    ),
    (
        "soft_circle",
        "SoftCirclePerHorizon",
        "constraints { -1 <= vx, vy <= 1; r2 <= d2 soft(20, l2 = 0.2, per_horizon); }",
    ),
    (
        "soft_circle",
        "SoftCircleExact",
        "constraints { -1 <= vx, vy <= 1; r2 <= d2 soft(20, l2 = 0); }",
    ),
    ("parking_unicycle", "ParkingUnicycleLooped", "unroll never;"),
    (
        "fenced_unicycle",
        "FencedUnicycleSqp",
        "solver sqp(max_iter = 50, tol = 1e-8);",
    ),
    (
        "powered_cart",
        "PoweredCartSqp",
        "solver sqp(max_iter = 50, tol = 1e-9);",
    ),
    (
        "powered_cart",
        "PoweredCartSoft",
        "constraints { -4 <= f <= 4; -1.5 <= power <= 1.5 soft(20); } \
         solver sqp(max_iter = 50, tol = 1e-9);",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulumPrevious",
        "solver rti(warm_start = previous);",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulumUnblocked",
        "horizon { prediction = 30, control = 30 }",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulum50",
        "horizon { prediction = 50, control = 5 }",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulum100",
        "horizon { prediction = 100, control = 5 }",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulumSqp",
        "solver sqp(max_iter = 50, tol = 1e-8);",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulumSqp50",
        "horizon { prediction = 50, control = 5 } solver sqp(max_iter = 50, tol = 1e-10);",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulumSqp100",
        "horizon { prediction = 100, control = 5 } solver sqp(max_iter = 50, tol = 1e-8);",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulumMultiple",
        "solver rti(shooting = multiple);",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulumMultiple50",
        "horizon { prediction = 50, control = 5 } solver rti(shooting = multiple);",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulumMultiple100",
        "horizon { prediction = 100, control = 5 } solver rti(shooting = multiple);",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulumMultipleGrowing50",
        "horizon { prediction = 50, control = [1, 2, 4, 8, 35] } solver rti(shooting = multiple);",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulumSqpGrowing50",
        "horizon { prediction = 50, control = [1, 2, 4, 8, 35] } solver sqp(max_iter = 50, tol = 1e-10);",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulumFeedback",
        "feedback lqr(theta = 0, f = 0);",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulumFeedback50",
        "horizon { prediction = 50, control = 5 } feedback lqr(theta = 0, f = 0);",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulumFeedback100",
        "horizon { prediction = 100, control = 5 } feedback lqr(theta = 0, f = 0);",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulumFeedbackSqp100",
        "horizon { prediction = 100, control = 5 } feedback lqr(theta = 0, f = 0); solver sqp(max_iter = 50, tol = 1e-8);",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulumSwingUp",
        "horizon { prediction = 30, control = 30 } solver sqp(max_iter = 100, tol = 1e-6);",
    ),
    (
        "double_pendulum",
        "DoublePendulumFeedback",
        "feedback lqr(theta1 = 0, theta2 = 0, f = 0);",
    ),
    (
        "parking_unicycle",
        "ParkingUnicycleMultiple",
        "solver rti(shooting = multiple);",
    ),
    (
        "parking_unicycle",
        "ParkingUnicycleMultipleLooped",
        "solver rti(shooting = multiple); unroll never;",
    ),
    (
        "economic_unicycle",
        "EconomicUnicycleMultiple",
        "solver ltv(shooting = multiple);",
    ),
    (
        "economic_unicycle",
        "EconomicUnicycleMultipleLooped",
        "solver ltv(shooting = multiple); unroll never;",
    ),
    (
        "fenced_unicycle",
        "FencedUnicycleSqpMultiple",
        "solver sqp(max_iter = 50, tol = 1e-8, shooting = multiple);",
    ),
    (
        "obstacle_unicycle",
        "ObstacleUnicycleMultiple",
        "solver sqp(max_iter = 200, tol = 1e-9, shooting = multiple);",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulumSqpMultiple",
        "solver sqp(max_iter = 50, tol = 1e-8, shooting = multiple);",
    ),
    (
        "inverted_pendulum",
        "InvertedPendulumSqpMultiple100",
        "horizon { prediction = 100, control = 5 } solver sqp(max_iter = 50, tol = 1e-8, shooting = multiple);",
    ),
    (
        "hover_quadrotor",
        "HoverQuadrotor100",
        "horizon { prediction = 100, control = 5 }",
    ),
    (
        "hover_quadrotor",
        "HoverQuadrotor100x50",
        "horizon { prediction = 100, control = 50 }",
    ),
    (
        "obstacle_unicycle",
        "ObstacleUnicycleExact",
        "unroll never; solver sqp(max_iter = 200, tol = 1e-9, hessian = exact);",
    ),
];

/// The `generated` crate's directory.
pub fn generated_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../generated")
}

/// The folders holding spec files: the test instances, the ASR's controllers and the other
/// vehicles (which `asr-models` and `mpc-vehicles` declare by including their spec files).
pub fn spec_dirs() -> [PathBuf; 3] {
    [
        generated_dir().join("specs"),
        generated_dir().join("../asr-models/specs"),
        generated_dir().join("../vehicles/specs"),
    ]
}

/// The spec files, sorted by name (each file's stem names its module in `generated`).
pub fn specs() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = spec_dirs()
        .iter()
        .flat_map(|dir| {
            std::fs::read_dir(dir)
                .map(|d| {
                    d.filter_map(|e| e.ok())
                        .map(|e| e.path())
                        .collect::<Vec<_>>()
                })
                .unwrap_or_default()
        })
        .collect();
    v.retain(|p| p.extension().is_some_and(|e| e == "rs"));
    v.sort_by_key(|p| p.file_name().map(|n| n.to_os_string()));
    v
}

/// One controller's expansion.
pub struct Controller {
    /// Its name.
    pub name: String,
    /// Its formatted code.
    pub code: String,
    /// Time spent in the code generator (model, symbolic work, emission).
    pub expand_time: Duration,
    /// Lines of the formatted code.
    pub lines: usize,
}

/// The expansion of one spec file: its text, and each controller's.
pub struct Expansion {
    /// The spec file's stem (the module name).
    pub module: String,
    /// The file's text: a header, then the controllers' code.
    pub text: String,
    /// The controllers (the spec's, then its variants).
    pub controllers: Vec<Controller>,
}

/// Every top-level `mpc! { ... }` invocation's tokens in a source file, in order.
pub fn invocations(source: &str) -> Result<Vec<TokenStream>, String> {
    let file = syn::parse_file(source).map_err(|e| located("not Rust", &e))?;
    let found: Vec<TokenStream> = file
        .items
        .into_iter()
        .filter_map(|item| match item {
            syn::Item::Macro(m) if m.mac.path.segments.last().is_some_and(|s| s.ident == "mpc") => {
                Some(m.mac.tokens)
            }
            _ => None,
        })
        .collect();
    if found.is_empty() {
        return Err("no `mpc! { ... }` invocation at the top level".to_string());
    }
    Ok(found)
}

/// The first `mpc!` invocation's tokens in a spec file.
pub fn invocation(source: &str) -> Result<TokenStream, String> {
    invocations(source).map(|mut v| v.remove(0))
}

/// `line:column: what: message` for an error in a spec's source.
fn located(what: &str, e: &syn::Error) -> String {
    let at = e.span().start();
    format!("{}:{}: {what}: {e}", at.line, at.column + 1)
}

/// One spec's controller, formatted; `parse_time` is what parsing it took.
fn controller(spec: Spec, parse_time: Duration) -> Result<Controller, String> {
    let name = spec.name.to_string();
    let start = Instant::now();
    let tokens = mpc_codegen::expand_spec(spec).map_err(|e| located("error", &e))?;
    let expand_time = start.elapsed() + parse_time;
    let file: syn::File =
        syn::parse2(tokens).map_err(|e| format!("the expansion does not parse: {e}"))?;
    let code = prettyplease::unparse(&file);
    Ok(Controller {
        name,
        lines: code.lines().count(),
        code,
        expand_time,
    })
}

/// The controllers of every `mpc!` invocation in a source file (a user's spec, outside the
/// repository's: no variants).
pub fn expand_file(path: &Path) -> Result<Vec<Controller>, String> {
    let source = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let at = |e: String| format!("{}:{e}", path.display());
    let mut out = Vec::new();
    for tokens in invocations(&source).map_err(at)? {
        let start = Instant::now();
        let spec: Spec = syn::parse2(tokens).map_err(|e| at(located("error", &e)))?;
        out.push(controller(spec, start.elapsed()).map_err(at)?);
    }
    Ok(out)
}

/// The sizes and operation counts an expansion declares (`pub const NAME: usize = N`), the
/// first of each name, in the order of `names`.
pub fn declared_sizes<'a>(code: &str, names: &[&'a str]) -> Vec<(&'a str, String)> {
    names
        .iter()
        .filter_map(|name| {
            let key = format!("pub const {name}: usize = ");
            let line = code.lines().find(|l| l.trim_start().starts_with(&key))?;
            let value = line.trim_start()[key.len()..].trim_end_matches(';');
            Some((*name, value.trim_end_matches("usize").to_string()))
        })
        .collect()
}

/// The expansion of one spec file, with its variants.
pub fn expansion(path: &Path) -> Result<Expansion, String> {
    let module = path
        .file_stem()
        .and_then(|s| s.to_str())
        .ok_or("bad file name")?
        .to_string();
    let source = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    let tokens = invocation(&source)?;
    let parse_start = Instant::now();
    let spec: Spec = syn::parse2(tokens).map_err(|e| e.to_string())?;
    let parse_time = parse_start.elapsed();
    let mut specs = vec![spec.clone()];
    for (stem, name, section) in VARIANTS {
        if *stem == module {
            let mut variant = spec.clone();
            variant.name = syn::Ident::new(name, variant.name.span());
            let extra: Spec = syn::parse_str(&format!("controller X {{ {section} }}"))
                .map_err(|e| e.to_string())?;
            // The variant's sections replace the spec's of the same kind.
            variant.sections.retain(|s| {
                !extra
                    .sections
                    .iter()
                    .any(|e| std::mem::discriminant(e) == std::mem::discriminant(s))
            });
            variant.sections.extend(extra.sections);
            specs.push(variant);
        }
    }
    let controllers = specs
        .into_iter()
        .map(|s| controller(s, parse_time))
        .collect::<Result<Vec<_>, _>>()?;
    let mut text = format!(
        "//! The expansion of the spec file `{module}.rs`.\n//!\n//! @generated by \
         `cargo run -p mpc-regenerate`: do not edit; a test fails when it is stale.\n"
    );
    for c in &controllers {
        text.push('\n');
        text.push_str(&c.code);
    }
    Ok(Expansion {
        module,
        text,
        controllers,
    })
}

/// The `mpc!` tokens of spec file `generated/specs/{module}.rs`.
pub fn spec_tokens(module: &str) -> Result<TokenStream, String> {
    let path = generated_dir().join("specs").join(format!("{module}.rs"));
    invocation(&std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?)
}

/// Where the expansion of `module` is committed.
pub fn expansion_path(module: &str) -> PathBuf {
    generated_dir().join("src").join(format!("{module}.rs"))
}

/// Where the `mpc!` macro's rustdoc finds the language reference: a copy of README's
/// section, written here so that the one text serves both (README is the one to edit).
pub fn language_reference_path() -> PathBuf {
    generated_dir().join("../mpc-macros/src/language.md")
}

/// README's "Language reference" section, from its heading to the next heading of its level,
/// as the macro's rustdoc holds it (the heading one level up, a note on where it comes from).
pub fn language_reference() -> Result<String, String> {
    let path = generated_dir().join("../README.md");
    let readme = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let heading = "### Language reference\n";
    let start = (readme.find(&format!("\n{heading}")))
        .ok_or_else(|| format!("{}: no `{}` section", path.display(), heading.trim()))?
        + 1;
    let body = &readme[start + heading.len()..];
    let end = body.find("\n### ").map_or(body.len(), |e| e + 1);
    Ok(format!(
        "<!-- Written by `cargo run -p mpc-regenerate` from README.md's \"Language reference\": edit it there. -->\n\n# Language reference\n{}",
        &body[..end]
    ))
}
