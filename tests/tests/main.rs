//! The workspace's integration tests, one binary (links dominate CI time).

mod asr;
mod config;
mod contract;
mod controllers;
mod economic;
mod emit;
mod generated;
mod hard;
mod language;
mod linalg;
mod long_horizon;
mod model;
mod nonlinear;
mod parse;
mod qp;
mod scenario_file;
mod shooting;
mod soft_options;
mod staged;
mod stages;
mod state_input_outputs;
mod symbolic;
mod unstable;
mod vehicles;
mod wild_calls;

/// Every allocation is counted, per thread, for `contract::solves_allocate_nothing`.
#[global_allocator]
static ALLOCATOR: contract::Counting = contract::Counting;
