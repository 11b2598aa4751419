//! The artificial potential field (APF) planner, the paper's baseline of Fig. 8: in place of
//! the re-planner, a point moving at the surge speed is steered along the negative gradient
//! of an attractive potential towards a goal moving along the global path and of Khatib's
//! repulsive potential around each obstacle; its trajectory is handed to the same tracker
//! the same way.

use crate::obstacle::Obstacle;
use crate::params::T;
use crate::path::{Path, unwrap_near};

/// The APF planner's gains.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Apf {
    /// Gain of the attractive (conic) potential `k |p - goal|`.
    pub attraction: f64,
    /// Gain `eta` of the repulsive potential `eta/2 (1/d - 1/d0)^2` for clearance `d < d0`.
    pub repulsion: f64,
    /// Its influence distance `d0` \[m\].
    pub influence: f64,
    /// How far ahead of the start point the goal runs \[m\].
    pub lookahead: f64,
}

impl Default for Apf {
    /// Gains for which the APF run on A and B avoids the obstacles with the body's
    /// clearance positive.
    fn default() -> Self {
        Self {
            attraction: 1.0,
            repulsion: 0.05,
            influence: 0.8,
            lookahead: 1.0,
        }
    }
}

/// The clearance of `p` to the obstacle's planning circle (the same clearance the
/// re-planner keeps), floored so that the force stays finite inside the circle, and its
/// outward unit gradient.
fn clearance(o: &Obstacle, p: [f64; 2]) -> (f64, [f64; 2]) {
    let c = o.centre();
    let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
    let r = (dx * dx + dy * dy).sqrt().max(1e-9);
    ((r - o.planning_radius()).max(1e-3), [dx / r, dy / r])
}

impl Apf {
    /// The force (negative gradient of the total potential) at `p` with the goal at `goal`.
    pub fn force(&self, obstacles: &[Obstacle], p: [f64; 2], goal: [f64; 2]) -> [f64; 2] {
        let (gx, gy) = (goal[0] - p[0], goal[1] - p[1]);
        let g = (gx * gx + gy * gy).sqrt().max(1e-9);
        let mut f = [self.attraction * gx / g, self.attraction * gy / g];
        for o in obstacles {
            let (d, n) = clearance(o, p);
            if d < self.influence {
                let push = self.repulsion * (1.0 / d - 1.0 / self.influence) / (d * d);
                f = [f[0] + push * n[0], f[1] + push * n[1]];
            }
        }
        f
    }

    /// The local plan: `steps + 1` poses from `pose`, one control period
    /// [`T`] apart at `speed` along the force, the goal starting
    /// `lookahead` ahead of arc length `s0` on `path` and moving along it at the same speed;
    /// headings continuous from the robot's.
    pub fn rollout(
        &self,
        path: &Path,
        obstacles: &[Obstacle],
        speed: f64,
        s0: f64,
        pose: [f64; 3],
        steps: usize,
    ) -> Vec<[f64; 3]> {
        let step = speed * T;
        let mut plan = vec![pose];
        for k in 0..steps {
            let [x, y, theta] = plan[k];
            let goal = path.point(s0 + self.lookahead + step * (k + 1) as f64);
            let f = self.force(obstacles, [x, y], goal);
            let heading = unwrap_near(f[1].atan2(f[0]), theta);
            plan.push([x + step * heading.cos(), y + step * heading.sin(), heading]);
        }
        plan
    }
}
