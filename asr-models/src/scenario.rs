//! Obstacles, scenarios, and DESIGN.md's geometry for the paper's scenarios A and B.

use crate::path::Path;

/// An axis-aligned rectangular obstacle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rectangle {
    /// Centre.
    pub centre: [f64; 2],
    /// Width (along x) and height (along y).
    pub size: [f64; 2],
}

impl Rectangle {
    /// The circumscribed circle's radius: what the re-planner's penalty keeps clear of.
    pub fn circumradius(&self) -> f64 {
        0.5 * (self.size[0].powi(2) + self.size[1].powi(2)).sqrt()
    }

    /// The distance from `p` to the rectangle (0 inside).
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        let dx = ((p[0] - self.centre[0]).abs() - self.size[0] / 2.0).max(0.0);
        let dy = ((p[1] - self.centre[1]).abs() - self.size[1] / 2.0).max(0.0);
        (dx * dx + dy * dy).sqrt()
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
    pub obstacles: Vec<Rectangle>,
    /// `(x, y, theta, u, r)` at the start.
    pub start: [f64; 5],
    /// The re-planner's surge speed (the reference speed along the path) [m/s].
    pub speed: f64,
    /// The re-planner's obstacle weight `S_obs`.
    pub s_obs: f64,
    /// How far ahead of the previous start point the next may be found [m].
    pub window: f64,
    /// The longest run [s].
    pub duration: f64,
}

impl Scenario {
    /// A: the line `y = 10` for `x` in `[0, 12]`, a 0.5 x 0.3 m rectangle centred at
    /// (6.0, 10.05), start at (3, 9.5) heading along the path at 0.15 m/s.
    pub fn a() -> Scenario {
        Scenario {
            name: "A".into(),
            path: Path::polyline(vec![[0.0, 10.0], [12.0, 10.0]]),
            obstacles: vec![Rectangle {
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
                Rectangle {
                    centre: [4.0, 2.05],
                    size: [0.4, 0.4],
                },
                Rectangle {
                    centre: [8.0, -0.05],
                    size: [0.3, 0.5],
                },
            ],
            start: [0.0, 0.0, 0.0, 0.15, 0.0],
            ..Scenario::defaults()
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
        }
    }
}
