//! The side paths of the scripted operator (detours, the way back to the start): short
//! polylines parametrised by arc length, followed by the same rule as the task's path.

use crate::synthetic::ReferencePath;
use shm_types::task::{add, norm, scale, sub, Vec3};

/// A polyline of up to four points, parametrised by arc length (detours, returns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Polyline {
    points: [Vec3; 4],
    cumulative: [f64; 4],
    count: usize,
}

impl Polyline {
    pub(super) fn new(points: &[Vec3]) -> Polyline {
        let mut p = Polyline {
            points: [[0.0; 3]; 4],
            cumulative: [0.0; 4],
            count: points.len().clamp(1, 4),
        };
        for (i, pt) in points.iter().take(4).enumerate() {
            p.points[i] = *pt;
            if i > 0 {
                p.cumulative[i] = p.cumulative[i - 1] + norm(sub(*pt, p.points[i - 1]));
            }
        }
        p
    }
}

impl ReferencePath for Polyline {
    fn length(&self) -> f64 {
        self.cumulative[self.count - 1]
    }
    fn point_at(&self, s: f64) -> Vec3 {
        let s = s.clamp(0.0, self.length());
        for i in 1..self.count {
            if s <= self.cumulative[i] || i == self.count - 1 {
                let len = self.cumulative[i] - self.cumulative[i - 1];
                let t = if len > 0.0 {
                    (s - self.cumulative[i - 1]) / len
                } else {
                    1.0
                };
                return add(
                    self.points[i - 1],
                    scale(sub(self.points[i], self.points[i - 1]), t.clamp(0.0, 1.0)),
                );
            }
        }
        self.points[0]
    }
}
