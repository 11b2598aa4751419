//! Global paths as dense polylines: arc length, points and headings along them, distance to
//! them, and the crossings the start-point rule needs.

/// A path: its vertices and the arc length at each.
#[derive(Clone, Debug, PartialEq)]
pub struct Path {
    points: Vec<[f64; 2]>,
    arc: Vec<f64>,
}

impl Path {
    /// A polyline through `points` (at least two).
    pub fn polyline(points: Vec<[f64; 2]>) -> Path {
        assert!(points.len() >= 2, "a path needs two points");
        let mut arc = vec![0.0];
        for w in points.windows(2) {
            let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
            arc.push(arc.last().copied().unwrap_or(0.0) + d);
        }
        Path { points, arc }
    }

    /// `y = f(x)` for `x` in `[x0, x1]`, sampled every `step` in `x`.
    pub fn graph(f: impl Fn(f64) -> f64, x0: f64, x1: f64, step: f64) -> Path {
        let n = ((x1 - x0) / step).ceil().max(1.0) as usize;
        Path::polyline(
            (0..=n)
                .map(|k| {
                    let x = x0 + (x1 - x0) * k as f64 / n as f64;
                    [x, f(x)]
                })
                .collect(),
        )
    }

    /// The vertices.
    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }

    /// Total length.
    pub fn length(&self) -> f64 {
        self.arc.last().copied().unwrap_or(0.0)
    }

    /// The end point.
    pub fn end(&self) -> [f64; 2] {
        self.points[self.points.len() - 1]
    }

    /// The segment holding arc length `s` (clamped to the path) and the fraction along it.
    fn locate(&self, s: f64) -> (usize, f64) {
        let s = s.clamp(0.0, self.length());
        let k = match self.arc.binary_search_by(|a| a.total_cmp(&s)) {
            Ok(k) => k.min(self.points.len() - 2),
            Err(k) => k.saturating_sub(1).min(self.points.len() - 2),
        };
        let len = self.arc[k + 1] - self.arc[k];
        (
            k,
            if len > 0.0 {
                (s - self.arc[k]) / len
            } else {
                0.0
            },
        )
    }

    /// The point at arc length `s` (clamped to the path).
    pub fn point(&self, s: f64) -> [f64; 2] {
        let (k, t) = self.locate(s);
        let (a, b) = (self.points[k], self.points[k + 1]);
        [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
    }

    /// The heading of the path at arc length `s`.
    pub fn heading(&self, s: f64) -> f64 {
        let (k, _) = self.locate(s);
        let (a, b) = (self.points[k], self.points[k + 1]);
        (b[1] - a[1]).atan2(b[0] - a[0])
    }

    /// The distance from `p` to the path and the arc length of the closest point.
    pub fn closest(&self, p: [f64; 2]) -> (f64, f64) {
        let mut best = (f64::INFINITY, 0.0);
        for k in 0..self.points.len() - 1 {
            let (a, b) = (self.points[k], self.points[k + 1]);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let len2 = dx * dx + dy * dy;
            let t = if len2 > 0.0 {
                (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let q = [a[0] + t * dx, a[1] + t * dy];
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
            if d < best.0 {
                best = (d, self.arc[k] + t * (self.arc[k + 1] - self.arc[k]));
            }
        }
        best
    }

    /// Arc lengths where the path crosses the vertical line `x = p.x` or the horizontal
    /// line `y = p.y` (the lines of the paper's Fig. 4).
    pub fn crossings(&self, p: [f64; 2]) -> Vec<f64> {
        let mut out = Vec::new();
        for k in 0..self.points.len() - 1 {
            let (a, b) = (self.points[k], self.points[k + 1]);
            for axis in 0..2 {
                let (u, v) = (a[axis] - p[axis], b[axis] - p[axis]);
                if (u <= 0.0 && v >= 0.0 || u >= 0.0 && v <= 0.0) && u != v {
                    let t = u / (u - v);
                    out.push(self.arc[k] + t * (self.arc[k + 1] - self.arc[k]));
                }
            }
        }
        out
    }
}

/// The angle `a` plus a multiple of `2 pi`, nearest to `near`.
pub fn unwrap_near(a: f64, near: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    a + two_pi * ((near - a) / two_pi).round()
}
