//! The committed expansions under `generated/src` are what the macro makes of the specs
//! today: a stale one fails here, with the command that regenerates it.

#[test]
fn committed_expansions_are_fresh() {
    let specs = mpc_regenerate::specs();
    assert!(specs.len() >= 4, "the spec files are missing: {specs:?}");
    let mut stale = Vec::new();
    for spec in &specs {
        let e = mpc_regenerate::expansion(spec)
            .unwrap_or_else(|err| panic!("{}: {err}", spec.display()));
        let committed =
            std::fs::read_to_string(mpc_regenerate::expansion_path(&e.module)).unwrap_or_default();
        if committed != e.text {
            stale.push(e.module);
        }
    }
    assert!(
        stale.is_empty(),
        "stale expansions {stale:?}: run `cargo run -p mpc-regenerate` and commit generated/src"
    );
}

/// The `mpc!` macro's rustdoc holds README's language reference as it stands.
#[test]
fn the_macros_language_reference_is_readmes() {
    let reference = mpc_regenerate::language_reference().expect("README has the section");
    assert!(reference.contains("| `states { x, v }`, `inputs { f }` |"));
    let committed =
        std::fs::read_to_string(mpc_regenerate::language_reference_path()).unwrap_or_default();
    assert!(
        committed == reference,
        "mpc-macros/src/language.md is stale: run `cargo run -p mpc-regenerate` and commit it"
    );
}

/// `mpc-regenerate expand` on a user's file: each top-level spec's expansion with its sizes
/// as the expansion declares them, and a mistake located at its token.
#[test]
fn any_spec_file_expands() {
    let dir = std::env::temp_dir().join(format!("mpc-expand-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let spec = |name: &str, dynamics: &str| {
        format!(
            "mpc_macros::mpc! {{\n    controller {name} {{\n        states {{ x }}\n        inputs {{ u }}\n        \
             dynamics continuous {{ {dynamics} }}\n        discretize euler(dt = 0.1);\n        \
             horizon {{ prediction = 5, control = 2 }}\n        cost {{ track [x] weight 1; input weight 0.1; }}\n        \
             constraints {{ -1 <= u <= 1; }}\n        solver qp;\n    }}\n}}\n"
        )
    };
    let good = dir.join("two.rs");
    let text = format!(
        "{}\nfn main() {{}}\n{}",
        spec("First", "x = u"),
        spec("Second", "x = -x + u")
    );
    std::fs::write(&good, text).unwrap();
    let controllers = mpc_regenerate::expand_file(&good).expect("both expand");
    let names: Vec<&str> = controllers.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["First", "Second"]);
    let sizes =
        mpc_regenerate::declared_sizes(&controllers[0].code, &["HORIZON", "MOVES", "QP_VARIABLES"]);
    assert_eq!(
        sizes,
        [
            ("HORIZON", "5".to_string()),
            ("MOVES", "2".to_string()),
            ("QP_VARIABLES", "2".to_string())
        ]
    );
    assert!(controllers[1].code.contains("struct Second<"));
    let bad = dir.join("bad.rs");
    std::fs::write(&bad, spec("Bad", "x = u ** 2")).unwrap();
    let err = mpc_regenerate::expand_file(&bad).err().expect("a mistake");
    assert!(
        err.starts_with(&format!("{}:5:", bad.display())) && err.contains("write powers as `x^2`"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
