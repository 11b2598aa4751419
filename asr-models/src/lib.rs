//! The amphibious spherical robot (ASR) of the paper in `shared/seeds/`, with DESIGN.md's
//! reading of its open points: the parameters ([`params`]), a plant written by hand and
//! independent of the controllers' model ([`plant`]), and the two controllers declared with
//! `mpc!` ([`controllers`]): the tracker in mode `rti` and the re-planner in mode `sqp`;
//! global paths ([`path`]), the scenarios ([`scenario`]) and scenario files
//! ([`scenario_file`]), the loop that runs both layers ([`two_layer`]), the artificial
//! potential field baseline ([`apf`]), what a run is judged and drawn by ([`summary`],
//! [`figures`]), and the closed loop's robustness to model error, current and noise
//! ([`robustness`]).

pub mod apf;
pub mod controllers;
pub mod figures;
pub mod params;
pub mod path;
pub mod plant;
pub mod robustness;
pub mod scenario;
pub mod scenario_file;
pub mod summary;
pub mod two_layer;
