//! Property-test settings shared by every module: a fixed seed (CI runs are reproducible),
//! no failure files written into the tree. `MPC_TEST_SEED=<u64>` picks another seed and
//! `MPC_TEST_SCALE=<k>` multiplies every case count, for longer exploratory runs.

use proptest::test_runner::{Config, RngSeed};

fn env<T: std::str::FromStr>(name: &str) -> Option<T> {
    std::env::var(name).ok()?.parse().ok()
}

/// `cases` cases (times `MPC_TEST_SCALE`) from the fixed seed (or `MPC_TEST_SEED`).
pub fn cases(cases: u32) -> Config {
    Config {
        cases: cases * env::<u32>("MPC_TEST_SCALE").unwrap_or(1),
        failure_persistence: None,
        rng_seed: RngSeed::Fixed(env("MPC_TEST_SEED").unwrap_or(0x5eed_0fa5)),
        max_shrink_iters: 200,
        ..Config::default()
    }
}
