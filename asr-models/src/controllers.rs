//! The two layers, declared with `mpc!` in `specs/` (whose expansions are committed under
//! `generated/src`, like every instance's).
#![allow(missing_docs)]

include!("../specs/asr_tracker_rti.rs");
include!("../specs/asr_replanner.rs");
