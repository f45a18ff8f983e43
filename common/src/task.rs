//! Point navigation (docs/science.md section 5): the targets, when one is reached, the closed-loop
//! steering, and the fitness of a trajectory of 5 Hz samples.

use crate::config::TaskConfig;
use std::f64::consts::PI;

/// A point in the ground plane (m).
pub type Point = [f64; 2];

fn dist(a: Point, b: Point) -> f64 {
    libm::hypot(a[0] - b[0], a[1] - b[1])
}

/// Which targets have been reached, updated at each sample: at most one new target per sample.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetTracker {
    targets: Vec<Point>,
    radius: f64,
    reached: usize,
}

impl TargetTracker {
    /// A tracker for the task's targets.
    pub fn new(task: &TaskConfig) -> TargetTracker {
        TargetTracker {
            targets: task.targets.clone(),
            radius: task.reach_radius,
            reached: 0,
        }
    }

    /// Takes the sample `p`.
    pub fn sample(&mut self, p: Point) {
        if let Some(&t) = self.targets.get(self.reached)
            && dist(p, t) <= self.radius
        {
            self.reached += 1;
        }
    }

    /// Targets reached so far.
    pub fn reached(&self) -> usize {
        self.reached
    }

    /// The last target reached (the origin at first).
    pub fn waypoint(&self) -> Point {
        if self.reached == 0 {
            [0.0, 0.0]
        } else {
            self.targets[self.reached - 1]
        }
    }

    /// The current target, if one remains.
    pub fn current(&self) -> Option<Point> {
        self.targets.get(self.reached).copied()
    }
}

/// The side of the body a hinge is on, by its lateral coordinate at the start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    /// Lateral coordinate > 0.
    Left,
    /// Lateral coordinate < 0.
    Right,
    /// On the midline.
    Middle,
}

impl Side {
    /// The side of lateral coordinate `y` (m); within 1 micrometre of 0 is the midline.
    pub fn of(y: f64) -> Side {
        if y > 1e-6 {
            Side::Left
        } else if y < -1e-6 {
            Side::Right
        } else {
            Side::Middle
        }
    }
}

/// Wraps an angle to [-pi, pi).
pub fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w >= PI { w - 2.0 * PI } else { w }
}

/// The steering decision at position `p` heading from waypoint `w` to target `t`: the side
/// whose hinge targets are damped and the factor ((pi - |theta|) / pi)^power, or None when
/// there is no direction yet (|p - w| < 1 mm) or the robot heads straight at the target.
pub fn steering(p: Point, w: Point, t: Point, power: f64) -> Option<(Side, f64)> {
    if dist(p, w) < 1e-3 {
        return None;
    }
    let heading = libm::atan2(p[1] - w[1], p[0] - w[0]);
    let wanted = libm::atan2(t[1] - w[1], t[0] - w[0]);
    let theta = wrap_angle(heading - wanted);
    let g = libm::pow((PI - theta.abs()) / PI, power);
    if theta > 0.0 {
        // The target is to the right: slow the right side.
        Some((Side::Right, g))
    } else if theta < 0.0 {
        Some((Side::Left, g))
    } else {
        None
    }
}

/// The fitness of a trajectory of samples (t = 0 first, the final instant last):
/// `sum_{i<=k} |P_i - P_{i-1}| + (|P_{k+1} - P_k| - |P_{k+1} - P_T|) - omega L`, the middle
/// term only while a target remains.
pub fn fitness(samples: &[Point], task: &TaskConfig) -> f64 {
    let mut tracker = TargetTracker::new(task);
    let mut path = 0.0;
    for (i, &p) in samples.iter().enumerate() {
        if i > 0 {
            path += dist(p, samples[i - 1]);
        }
        tracker.sample(p);
    }
    let end = samples.last().copied().unwrap_or([0.0, 0.0]);
    let k = tracker.reached();
    let mut f = 0.0;
    let mut previous = [0.0, 0.0];
    for &t in &task.targets[..k] {
        f += dist(t, previous);
        previous = t;
    }
    if let Some(next) = tracker.current() {
        f += dist(next, previous) - dist(next, end);
    }
    f - task.omega * path
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task() -> TaskConfig {
        TaskConfig::default()
    }

    /// Samples along straight segments through `points`, `n` per segment.
    fn along(points: &[Point], n: usize) -> Vec<Point> {
        let mut out = vec![points[0]];
        for w in points.windows(2) {
            for i in 1..=n {
                let s = i as f64 / n as f64;
                out.push([
                    w[0][0] + s * (w[1][0] - w[0][0]),
                    w[0][1] + s * (w[1][1] - w[0][1]),
                ]);
            }
        }
        out
    }

    #[test]
    fn the_papers_example_is_2_55() {
        // Both targets along the shortest path: sqrt 2 + sqrt 2 - 0.1 * 2 sqrt 2.
        let s = along(&[[0.0, 0.0], [1.0, -1.0], [0.0, -2.0]], 50);
        let f = fitness(&s, &task());
        let expected = 2.0 * 2f64.sqrt() - 0.1 * 2.0 * 2f64.sqrt();
        assert!((f - expected).abs() < 1e-12, "{f}");
        assert!((f - 2.55).abs() < 0.005);
    }

    #[test]
    fn no_target_reached() {
        // Standing still: 0. Half-way to P1: half the distance, minus the path.
        assert_eq!(fitness(&[[0.0, 0.0]; 10], &task()), 0.0);
        let s = along(&[[0.0, 0.0], [0.5, -0.5]], 10);
        let f = fitness(&s, &task());
        let half = 0.5 * 2f64.sqrt();
        assert!((f - (half - 0.1 * half)).abs() < 1e-12);
    }

    #[test]
    fn one_target_reached() {
        let s = along(&[[0.0, 0.0], [1.0, -1.0], [1.0, -1.5]], 20);
        let f = fitness(&s, &task());
        let to_p2 = |p: Point| dist([0.0, -2.0], p);
        let expected =
            2f64.sqrt() + (to_p2([1.0, -1.0]) - to_p2([1.0, -1.5])) - 0.1 * (2f64.sqrt() + 0.5);
        assert!((f - expected).abs() < 1e-12, "{f} vs {expected}");
    }

    #[test]
    fn backwards_motion_is_negative() {
        let s = along(&[[0.0, 0.0], [-0.5, 0.5]], 10);
        let f = fitness(&s, &task());
        let back = 0.5 * 2f64.sqrt();
        assert!((f - (-back - 0.1 * back)).abs() < 1e-12);
        assert!(f < 0.0);
    }

    #[test]
    fn at_most_one_new_target_per_sample() {
        // Two targets within reach of one sample: only the first counts at that sample.
        let mut t = task();
        t.targets = vec![[0.05, 0.0], [0.1, 0.0]];
        let mut tracker = TargetTracker::new(&t);
        tracker.sample([0.08, 0.0]);
        assert_eq!(tracker.reached(), 1);
        tracker.sample([0.08, 0.0]);
        assert_eq!(tracker.reached(), 2);
        assert_eq!(tracker.current(), None);
    }

    #[test]
    fn steering_damps_the_side_towards_the_target() {
        // Heading along +x from the origin, target at (1, -1) (to the right): damp the right.
        let (side, g) = steering([0.5, 0.0], [0.0, 0.0], [1.0, -1.0], 7.0).unwrap();
        assert_eq!(side, Side::Right);
        assert!((g - 0.75f64.powi(7)).abs() < 1e-12);
        let (side, _) = steering([0.0, -0.5], [0.0, 0.0], [1.0, -1.0], 7.0).unwrap();
        assert_eq!(side, Side::Left);
        assert_eq!(steering([0.0005, 0.0], [0.0, 0.0], [1.0, -1.0], 7.0), None);
        assert!((wrap_angle(PI) + PI).abs() < 1e-15);
        assert!((wrap_angle(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
    }
}
