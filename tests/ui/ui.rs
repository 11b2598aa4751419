//! Specification mistakes are compile errors at the offending token, with our messages
//! (trybuild compares each against its committed `.stderr`; `TRYBUILD=overwrite` rewrites
//! them after a deliberate change of message).

#[test]
fn specification_mistakes_are_compile_errors() {
    trybuild::TestCases::new().compile_fail("cases/*.rs");
}
