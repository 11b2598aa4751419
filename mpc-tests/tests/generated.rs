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
