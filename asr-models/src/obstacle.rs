//! The obstacles a course holds: points, circles and axis-aligned rectangles, with the
//! distances the planners keep and the runs are judged by.

use crate::params::ROBOT_RADIUS;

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
