//! What the two-layer controller is given to follow: a global path, the obstacles around it,
//! the speed along it, the local planner and its settings, and the tracker's soft limits.

use crate::apf::Apf;
use crate::obstacle::Obstacle;
use crate::params::{R_MAX, S_OBS, U_MAX, U0};
use crate::path::Path;

/// What bends the path around the obstacles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Planner {
    /// The re-planner, `AsrReplanner` (the paper's upper layer).
    Mpc,
    /// The artificial potential field baseline (the paper's Fig. 8).
    Apf(Apf),
}

/// A course: the path, the obstacles and the settings the controller plans and tracks with.
#[derive(Clone, Debug, PartialEq)]
pub struct Course {
    /// The global path.
    pub path: Path,
    /// The obstacles.
    pub obstacles: Vec<Obstacle>,
    /// The re-planner's surge speed (the reference speed along the path) [m/s].
    pub speed: f64,
    /// The re-planner's obstacle weight `S_obs`.
    pub s_obs: f64,
    /// How far ahead of the previous start point the next may be found \[m\].
    pub window: f64,
    /// The local planner.
    pub planner: Planner,
    /// The tracker's soft surge-speed limit [m/s].
    pub u_max: f64,
    /// The tracker's soft yaw-rate limit [rad/s].
    pub r_max: f64,
}

impl Course {
    /// `path` and `obstacles` with the paper's settings: the nominal speed
    /// [`U0`], its `S_obs`, the re-planner, the tracker's soft limits, a
    /// start-point window of 0.25 m.
    pub fn new(path: Path, obstacles: Vec<Obstacle>) -> Course {
        Course {
            path,
            obstacles,
            speed: U0,
            s_obs: S_OBS,
            window: 0.25,
            planner: Planner::Mpc,
            u_max: U_MAX,
            r_max: R_MAX,
        }
    }
}
