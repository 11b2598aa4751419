//! Obstacles, scenarios, and DESIGN.md's geometry for the paper's scenarios A and B.

use crate::apf::Apf;
use crate::params::ROBOT_RADIUS;
use crate::path::Path;

/// What bends the path around the obstacles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Planner {
    /// The re-planner, `AsrReplanner` (the paper's upper layer).
    Mpc,
    /// The artificial potential field baseline (the paper's Fig. 8).
    Apf(Apf),
}

/// The fast runs' reference speed [m/s]: above the 1.16 m/s that the four thrusters at
/// 3 N sustain against the damping, so that the thrust limits bind for the whole run (at
/// 0.6 m/s the steady thrust is 1.2 N per thruster and the limits bind only in
/// transients).
pub const FAST_SPEED: f64 = 1.2;
/// The fast runs' soft surge limit [m/s].
pub const FAST_U_MAX: f64 = 1.5;

/// An obstacle: a point, a circle or an axis-aligned rectangle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Obstacle {
    /// A point.
    Point {
        /// Where.
        at: [f64; 2],
    },
    /// A circle.
    Circle {
        /// Centre.
        centre: [f64; 2],
        /// Radius \[m\].
        radius: f64,
    },
    /// An axis-aligned rectangle.
    Rectangle {
        /// Centre.
        centre: [f64; 2],
        /// Width (along x) and height (along y).
        size: [f64; 2],
    },
}

impl Obstacle {
    /// The centre.
    pub fn centre(&self) -> [f64; 2] {
        match *self {
            Obstacle::Point { at } => at,
            Obstacle::Circle { centre, .. } | Obstacle::Rectangle { centre, .. } => centre,
        }
    }

    /// The circumscribed circle's radius.
    pub fn circumradius(&self) -> f64 {
        match *self {
            Obstacle::Point { .. } => 0.0,
            Obstacle::Circle { radius, .. } => radius,
            Obstacle::Rectangle { size, .. } => 0.5 * (size[0].powi(2) + size[1].powi(2)).sqrt(),
        }
    }

    /// The radius of the circle the planners keep the robot's centre out of: the
    /// circumscribed circle grown by the robot's radius, so that it is the body that keeps
    /// clear. On the circle alone the penalty's push peaks with the body already over the
    /// obstacle, and a current of a third of the speed pressed it in (6 collisions in 500
    /// disturbed runs of B; none with the body's radius).
    pub fn planning_radius(&self) -> f64 {
        self.circumradius() + ROBOT_RADIUS
    }

    /// The distance from `p` to the obstacle (0 inside).
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        let c = self.centre();
        match *self {
            Obstacle::Rectangle { size, .. } => {
                let dx = ((p[0] - c[0]).abs() - size[0] / 2.0).max(0.0);
                let dy = ((p[1] - c[1]).abs() - size[1] / 2.0).max(0.0);
                (dx * dx + dy * dy).sqrt()
            }
            _ => ((p[0] - c[0]).hypot(p[1] - c[1]) - self.circumradius()).max(0.0),
        }
    }
}

/// A scenario: a global path, obstacles, the start state and the settings that vary.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Its name.
    pub name: String,
    /// The global path.
    pub path: Path,
    /// The obstacles.
    pub obstacles: Vec<Obstacle>,
    /// `(x, y, theta, u, r)` at the start.
    pub start: [f64; 5],
    /// The re-planner's surge speed (the reference speed along the path) [m/s].
    pub speed: f64,
    /// The re-planner's obstacle weight `S_obs`.
    pub s_obs: f64,
    /// How far ahead of the previous start point the next may be found \[m\].
    pub window: f64,
    /// The longest run \[s\].
    pub duration: f64,
    /// The local planner.
    pub planner: Planner,
    /// The tracker's soft surge-speed limit [m/s].
    pub u_max: f64,
    /// The tracker's soft yaw-rate limit [rad/s].
    pub r_max: f64,
}

impl Scenario {
    /// A: the line `y = 10` for `x` in `[0, 12]`, a 0.5 x 0.3 m rectangle centred at
    /// (6.0, 10.05), start at (3, 9.5) heading along the path at 0.15 m/s.
    pub fn a() -> Scenario {
        Scenario {
            name: "A".into(),
            path: Path::polyline(vec![[0.0, 10.0], [12.0, 10.0]]),
            obstacles: vec![Obstacle::Rectangle {
                centre: [6.0, 10.05],
                size: [0.5, 0.3],
            }],
            start: [3.0, 9.5, 0.0, 0.15, 0.0],
            ..Scenario::defaults()
        }
    }

    /// B: the path `y = 1 - cos(2 pi x / 8)` for `x` in `[0, 12]`, rectangles 0.4 x 0.4 at
    /// (4.0, 2.05) and 0.3 x 0.5 at (8.0, -0.05), start at the origin.
    pub fn b() -> Scenario {
        Scenario {
            name: "B".into(),
            path: Path::graph(
                |x| 1.0 - (std::f64::consts::TAU * x / 8.0).cos(),
                0.0,
                12.0,
                0.01,
            ),
            obstacles: vec![
                Obstacle::Rectangle {
                    centre: [4.0, 2.05],
                    size: [0.4, 0.4],
                },
                Obstacle::Rectangle {
                    centre: [8.0, -0.05],
                    size: [0.3, 0.5],
                },
            ],
            start: [0.0, 0.0, 0.0, 0.15, 0.0],
            ..Scenario::defaults()
        }
    }

    /// Fast: A at [`FAST_SPEED`], above the top speed at full thrust, so that every
    /// thruster works at its limit; the tracker's soft surge limit is raised to
    /// [`FAST_U_MAX`] so that it does not hold the robot below the thrust limits.
    pub fn fast() -> Scenario {
        Scenario {
            name: "fast".into(),
            speed: FAST_SPEED,
            u_max: FAST_U_MAX,
            ..Scenario::a()
        }
    }

    /// Far off: A's path with the robot at rest 3 m off it, facing away, at the fast
    /// settings (at the nominal speed a far-off start never loads the thrusters: the
    /// re-planner plans from the robot's pose at `u0`).
    pub fn far_off() -> Scenario {
        Scenario {
            name: "far".into(),
            start: [3.0, 7.0, -std::f64::consts::FRAC_PI_2, 0.0, 0.0],
            ..Scenario::fast()
        }
    }

    /// The built-in scenario called `name` (`A`, `B`, `fast`, `far`; any case).
    pub fn named(name: &str) -> Option<Scenario> {
        match name.to_ascii_lowercase().as_str() {
            "a" => Some(Scenario::a()),
            "b" => Some(Scenario::b()),
            "fast" => Some(Scenario::fast()),
            "far" => Some(Scenario::far_off()),
            _ => None,
        }
    }

    fn defaults() -> Scenario {
        Scenario {
            name: String::new(),
            path: Path::polyline(vec![[0.0, 0.0], [1.0, 0.0]]),
            obstacles: Vec::new(),
            start: [0.0; 5],
            speed: crate::params::U0,
            s_obs: crate::params::S_OBS,
            window: 0.25,
            duration: 150.0,
            planner: Planner::Mpc,
            u_max: crate::params::U_MAX,
            r_max: crate::params::R_MAX,
        }
    }
}
