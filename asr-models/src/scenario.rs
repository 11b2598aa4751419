//! Scenarios: a course, a start and a duration; the paper's scenarios A and B with the
//! geometry `docs/paper.md` reads from its figures, and the fast and far-off runs.

use crate::course::Course;
use crate::obstacle::Obstacle;
use crate::params::T;
use crate::path::Path;

/// The fast runs' reference speed [m/s]: above the 1.16 m/s that the four thrusters at
/// 3 N sustain against the damping, so that the thrust limits bind for the whole run (at
/// 0.6 m/s the steady thrust is 1.2 N per thruster and the limits bind only in
/// transients).
pub const FAST_SPEED: f64 = 1.2;
/// The fast runs' soft surge limit [m/s].
pub const FAST_U_MAX: f64 = 1.5;

/// A scenario: a course, where the robot starts on it, and how long the run may last.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Its name.
    pub name: String,
    /// What the controller follows.
    pub course: Course,
    /// `(x, y, theta, u, r)` at the start.
    pub start: [f64; 5],
    /// The longest run \[s\].
    pub duration: f64,
}

impl Scenario {
    /// A: the line `y = 10` for `x` in `[0, 12]`, a 0.5 x 0.3 m rectangle centred at
    /// (6.0, 10.05), start at (3, 9.5) heading along the path at 0.15 m/s.
    pub fn a() -> Scenario {
        let obstacle = Obstacle::Rectangle {
            centre: [6.0, 10.05],
            size: [0.5, 0.3],
        };
        Scenario::new(
            "A",
            Course::new(
                Path::polyline(vec![[0.0, 10.0], [12.0, 10.0]]),
                vec![obstacle],
            ),
            [3.0, 9.5, 0.0, 0.15, 0.0],
        )
    }

    /// B: the path `y = 1 - cos(2 pi x / 8)` for `x` in `[0, 12]`, rectangles 0.4 x 0.4 at
    /// (4.0, 2.05) and 0.3 x 0.5 at (8.0, -0.05), start at the origin.
    pub fn b() -> Scenario {
        let path = Path::graph(
            |x| 1.0 - (std::f64::consts::TAU * x / 8.0).cos(),
            0.0,
            12.0,
            0.01,
        );
        let obstacles = vec![
            Obstacle::Rectangle {
                centre: [4.0, 2.05],
                size: [0.4, 0.4],
            },
            Obstacle::Rectangle {
                centre: [8.0, -0.05],
                size: [0.3, 0.5],
            },
        ];
        Scenario::new(
            "B",
            Course::new(path, obstacles),
            [0.0, 0.0, 0.0, 0.15, 0.0],
        )
    }

    /// Fast: A at [`FAST_SPEED`], above the top speed at full thrust, so that every
    /// thruster works at its limit; the tracker's soft surge limit is raised to
    /// [`FAST_U_MAX`] so that it does not hold the robot below the thrust limits.
    pub fn fast() -> Scenario {
        let a = Scenario::a();
        Scenario {
            name: "fast".into(),
            course: Course {
                speed: FAST_SPEED,
                u_max: FAST_U_MAX,
                ..a.course
            },
            ..a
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

    /// `course` from `start`, named `name`, for at most [`DURATION`] seconds.
    pub fn new(name: &str, course: Course, start: [f64; 5]) -> Scenario {
        Scenario {
            name: name.into(),
            course,
            start,
            duration: DURATION,
        }
    }

    /// The most control periods a run takes.
    pub fn periods(&self) -> usize {
        (self.duration / T).ceil() as usize
    }
}

/// The longest run unless a scenario says otherwise \[s\].
pub const DURATION: f64 = 150.0;
