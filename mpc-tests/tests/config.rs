//! Property-test settings shared by every module: fixed seeds (CI runs are reproducible),
//! no failure files written into the tree.

use proptest::test_runner::{Config, RngSeed};

/// `cases` cases from a fixed seed.
pub fn cases(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: None,
        rng_seed: RngSeed::Fixed(0x5eed_0f_a5),
        max_shrink_iters: 200,
        ..Config::default()
    }
}
