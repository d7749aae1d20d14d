//! Random gesteme sets: lines, circles or both, in 2D (the xy plane) or 3D, drawn from a
//! seed in the paper's synthetic units; and the tasks made of them.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shm_types::task::{
    add, cross, dot, norm, normalized, scale, sub, Gesteme, Primitive, SubTask, TaskDescription,
    TaskPath, Vec3, TASK_FORMAT_VERSION,
};
use std::f64::consts::{PI, TAU};

use super::SynthError;

/// Which primitives a random gesteme set holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GestemeKind {
    /// Straight lines only.
    Line,
    /// Circle arcs only.
    Circle,
    /// Each gesteme a line or an arc with probability ½.
    Mixed,
}

/// The ranges random gestemes are drawn from (uniformly), in synthetic units (δ = 0.05).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GestemeRanges {
    /// Line length: 1.0 to 2.5 (20–50 nominal steps). Direction: uniform on the unit circle
    /// (2D, in the xy plane) or the unit sphere (3D).
    pub line_length: (f64, f64),
    /// Arc radius: 0.4 to 1.0.
    pub arc_radius: (f64, f64),
    /// Start angle of the arc on its circle, measured in the circle's plane from its first
    /// in-plane axis: 0 to 2π.
    pub arc_start_angle: (f64, f64),
    /// Swept angle (end angle − start angle): π/2 to 3π/2, so an arc is never mistaken for a
    /// line nor closes on itself. Orientation: in 2D counter-clockwise or clockwise (normal
    /// ±z) with probability ½; in 3D the circle's normal is uniform on the sphere.
    pub arc_sweep: (f64, f64),
}

impl Default for GestemeRanges {
    fn default() -> Self {
        GestemeRanges {
            line_length: (1.0, 2.5),
            arc_radius: (0.4, 1.0),
            arc_start_angle: (0.0, TAU),
            arc_sweep: (PI / 2.0, 1.5 * PI),
        }
    }
}

/// Name of gesteme `i` in a random set: `g00`, `g01`, …
pub fn gesteme_name(i: usize) -> String {
    format!("g{i:02}")
}

/// A random set of `count` gestemes of `kind` in `dim` (2 or 3) dimensions, drawn from
/// `set_seed` with the default [`GestemeRanges`]. Every shape starts at the origin.
/// Train and test data made with the same `set_seed` share the same gestemes.
pub fn random_gestemes(
    kind: GestemeKind,
    dim: usize,
    count: usize,
    set_seed: u64,
) -> Result<Vec<Gesteme>, SynthError> {
    if dim != 2 && dim != 3 {
        return Err(SynthError::Dimension(dim));
    }
    if count == 0 || count > 100 {
        return Err(SynthError::GestemeCount(count));
    }
    let ranges = GestemeRanges::default();
    let mut rng = ChaCha8Rng::seed_from_u64(set_seed);
    let uniform = |rng: &mut ChaCha8Rng, (lo, hi): (f64, f64)| lo + (hi - lo) * rng.random::<f64>();
    let mut out = Vec::with_capacity(count);
    for i in 0..count {
        let is_line = match kind {
            GestemeKind::Line => true,
            GestemeKind::Circle => false,
            GestemeKind::Mixed => rng.random::<bool>(),
        };
        let shape = if is_line {
            let dir = random_unit(&mut rng, dim);
            let len = uniform(&mut rng, ranges.line_length);
            Primitive::Line {
                start: [0.0; 3],
                end: scale(dir, len),
            }
        } else {
            let r = uniform(&mut rng, ranges.arc_radius);
            let a = uniform(&mut rng, ranges.arc_start_angle);
            let sweep = uniform(&mut rng, ranges.arc_sweep);
            let normal = if dim == 2 {
                if rng.random::<bool>() {
                    [0.0, 0.0, 1.0]
                } else {
                    [0.0, 0.0, -1.0]
                }
            } else {
                random_unit(&mut rng, 3)
            };
            let (e1, e2) = plane_basis(normal);
            let radial = add(scale(e1, a.cos()), scale(e2, a.sin()));
            Primitive::Arc {
                center: scale(radial, -r),
                start: [0.0; 3],
                normal,
                sweep,
            }
        };
        out.push(Gesteme {
            name: gesteme_name(i),
            shape,
        });
    }
    Ok(out)
}

/// A uniformly random unit vector in the xy plane (dim 2) or in space (dim 3).
fn random_unit(rng: &mut ChaCha8Rng, dim: usize) -> Vec3 {
    if dim == 2 {
        let a = TAU * rng.random::<f64>();
        [a.cos(), a.sin(), 0.0]
    } else {
        // Uniform on the sphere: z uniform in [−1, 1], azimuth uniform.
        let z = 2.0 * rng.random::<f64>() - 1.0;
        let a = TAU * rng.random::<f64>();
        let r = (1.0 - z * z).max(0.0).sqrt();
        [r * a.cos(), r * a.sin(), z]
    }
}

/// Two unit vectors spanning the plane orthogonal to `normal`; for ±z they are x and ±y,
/// so 2D arcs measure their start angle from the x axis.
fn plane_basis(normal: Vec3) -> (Vec3, Vec3) {
    let n = normalized(normal);
    let helper = if n[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let e1 = normalized(sub(helper, scale(n, dot(helper, n))));
    let e2 = cross(n, e1);
    (e1, e2)
}

/// A gesteme set as a task file (one state per gesteme, named like it; origin at zero), so
/// it can be saved, inspected and loaded with [`TaskDescription::load`].
pub fn gesteme_set_task(name: &str, gestemes: Vec<Gesteme>) -> TaskDescription {
    let states = gestemes
        .iter()
        .map(|g| SubTask {
            name: g.name.clone(),
            gesteme: g.name.clone(),
        })
        .collect();
    TaskDescription {
        version: TASK_FORMAT_VERSION,
        name: name.to_string(),
        origin: [0.0; 3],
        gestemes,
        states,
        obstacle: None,
    }
}

/// The common normal of a path whose primitives all lie in one plane, if they do: arcs
/// share their normal (up to sign) and lines and chords are orthogonal to it.
pub fn planar_normal(path: &TaskPath) -> Option<Vec3> {
    let mut normal: Option<Vec3> = None;
    let mut directions: Vec<Vec3> = Vec::new();
    for seg in path.segments() {
        match seg.primitive {
            Primitive::Arc { normal: n, .. } => {
                let n = normalized(n);
                match normal {
                    None => normal = Some(n),
                    Some(m) if norm(cross(m, n)) > 1e-6 => return None,
                    _ => {}
                }
            }
            Primitive::Line { start, end } => directions.push(normalized(sub(end, start))),
        }
    }
    let normal = match normal {
        Some(n) => n,
        None => {
            // Lines only: two non-parallel directions define the plane.
            let a = *directions.first()?;
            let b = directions.iter().find(|b| norm(cross(a, **b)) > 1e-6)?;
            normalized(cross(a, *b))
        }
    };
    if directions.iter().all(|d| dot(*d, normal).abs() < 1e-6) {
        Some(normal)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_sets_respect_their_ranges_and_seed() {
        let r = GestemeRanges::default();
        for dim in [2, 3] {
            let set = random_gestemes(GestemeKind::Mixed, dim, 40, 9).unwrap();
            assert_eq!(
                set,
                random_gestemes(GestemeKind::Mixed, dim, 40, 9).unwrap()
            );
            assert_ne!(
                set,
                random_gestemes(GestemeKind::Mixed, dim, 40, 10).unwrap()
            );
            let (mut lines, mut arcs) = (0, 0);
            for g in &set {
                // Every shape is a valid primitive of the task format.
                let task = gesteme_set_task("t", vec![g.clone()]);
                TaskDescription::from_json_str(&task.to_json(), "t").unwrap();
                match g.shape {
                    Primitive::Line { start, end } => {
                        lines += 1;
                        let len = norm(sub(end, start));
                        assert!(len >= r.line_length.0 && len <= r.line_length.1);
                        if dim == 2 {
                            assert_eq!(end[2], 0.0);
                        }
                    }
                    Primitive::Arc {
                        center,
                        start,
                        sweep,
                        normal,
                    } => {
                        arcs += 1;
                        let rad = norm(sub(start, center));
                        assert!(rad >= r.arc_radius.0 - 1e-12 && rad <= r.arc_radius.1 + 1e-12);
                        assert!(sweep >= r.arc_sweep.0 && sweep <= r.arc_sweep.1);
                        if dim == 2 {
                            assert_eq!(normal[2].abs(), 1.0);
                        }
                    }
                }
            }
            assert!(lines > 5 && arcs > 5, "{lines} lines, {arcs} arcs");
        }
        assert_eq!(set_names(), ["g00", "g01", "g02"]);
    }

    fn set_names() -> Vec<String> {
        random_gestemes(GestemeKind::Circle, 2, 3, 1)
            .unwrap()
            .into_iter()
            .map(|g| g.name)
            .collect()
    }

    #[test]
    fn planar_normal_of_the_builtin_planar_tasks() {
        for name in ["planar", "five_state"] {
            let task = TaskDescription::builtin(name).unwrap();
            assert!(planar_normal(&task.trained_path()).is_some(), "{name}");
        }
        let task = TaskDescription::builtin("object3d").unwrap();
        assert!(planar_normal(&task.trained_path()).is_none());
    }
}
