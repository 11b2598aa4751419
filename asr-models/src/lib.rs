//! The amphibious spherical robot (ASR) of the paper on two-layer MPC for that robot, with
//! the reading of its open points that the repository's `docs/paper.md` records: the
//! parameters ([`params`]), a plant written by hand and independent of the controllers'
//! model ([`plant`]), and the two controllers declared with `mpc!` ([`controllers`]): the
//! tracker in mode `rti` and the re-planner in mode `sqp`.
//!
//! In three layers, each on the ones before it:
//! - the controller: global paths ([`path`]), obstacles ([`obstacle`]), the course they make
//!   ([`course`]), the two-layer controller on a course ([`two_layer`]) and the artificial
//!   potential field baseline planner ([`apf`]);
//! - the experiment: scenarios ([`scenario`]) and scenario files ([`scenario_file`]), the
//!   simulation harness that runs the controller against the plant and times it
//!   ([`simulation`]), what a run is judged by ([`summary`]) and the closed loop's
//!   robustness to model error, current and noise ([`robustness`]);
//! - the report: tables, JSON and CSV ([`report`]) and figures ([`figures`]).

pub mod apf;
pub mod controllers;
pub mod course;
pub mod figures;
pub mod obstacle;
pub mod params;
pub mod path;
pub mod plant;
pub mod report;
pub mod robustness;
pub mod scenario;
pub mod scenario_file;
pub mod simulation;
pub mod summary;
pub mod two_layer;
