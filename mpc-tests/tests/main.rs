//! The workspace's integration tests, one binary (links dominate CI time).

mod config;
mod controllers;
mod emit;
mod generated;
mod model;
mod parse;
mod qp;
mod symbolic;
mod ui;
