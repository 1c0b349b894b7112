//! Zone geometry in the world frame (right-handed, Z up, metres): axis-aligned boxes and vertical
//! cylinders, the closest point of a zone to a joint, and the distance between them.
//!
//! The robot's reach envelope is a vertical cylinder too (see `config.rs`), so every zone shares
//! one distance routine.

/// A zone's shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// Axis-aligned box between two corners.
    Box {
        /// Lower corner (x, y, z), m.
        min_m: [f64; 3],
        /// Upper corner, m; each coordinate above `min_m`'s.
        max_m: [f64; 3],
    },
    /// Vertical cylinder.
    Cylinder {
        /// Axis position (x, y), m.
        center_m: [f64; 2],
        /// Radius, m.
        radius_m: f64,
        /// Bottom height, m.
        z_min_m: f64,
        /// Top height, m.
        z_max_m: f64,
    },
}

/// What a zone does to a person in it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ZoneKind {
    /// Something that moves: the protective separation distance S_p is kept from it.
    Hazard,
    /// Keep-out: any joint inside stops the robot.
    Stop,
    /// Approach zone: any joint inside slows the robot (WARN).
    Warn,
}

impl ZoneKind {
    /// Name used in the config.
    pub const fn name(self) -> &'static str {
        match self {
            ZoneKind::Hazard => "hazard",
            ZoneKind::Stop => "stop",
            ZoneKind::Warn => "warn",
        }
    }
}

/// One configured zone.
#[derive(Debug, Clone, PartialEq)]
pub struct Zone {
    /// Name from the config, for reasons and logs.
    pub name: String,
    /// Its role.
    pub kind: ZoneKind,
    /// Its geometry.
    pub shape: Shape,
}

impl Shape {
    /// The point of the zone closest to `p` (`p` itself when inside).
    #[inline]
    pub fn closest_point(&self, p: [f64; 3]) -> [f64; 3] {
        match *self {
            Shape::Box { min_m, max_m } => {
                [p[0].clamp(min_m[0], max_m[0]), p[1].clamp(min_m[1], max_m[1]), p[2].clamp(min_m[2], max_m[2])]
            }
            Shape::Cylinder { center_m, radius_m, z_min_m, z_max_m } => {
                let (dx, dy) = (p[0] - center_m[0], p[1] - center_m[1]);
                let r = (dx * dx + dy * dy).sqrt();
                let s = if r > radius_m { radius_m / r } else { 1.0 };
                [center_m[0] + dx * s, center_m[1] + dy * s, p[2].clamp(z_min_m, z_max_m)]
            }
        }
    }

    /// Euclidean distance from `p` to the zone, m (0 inside), and the unit direction from `p`
    /// towards the zone (`None` inside, where there is no direction).
    #[inline]
    pub fn distance(&self, p: [f64; 3]) -> (f64, Option<[f64; 3]>) {
        let q = self.closest_point(p);
        let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        // Below a micrometre the direction is numerical noise: treat it as inside.
        if n > 1e-6 { (n, Some([d[0] / n, d[1] / n, d[2] / n])) } else { (0.0, None) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_distance_inside_face_and_corner() {
        let b = Shape::Box { min_m: [0.0, 0.0, 0.0], max_m: [1.0, 1.0, 1.0] };
        assert_eq!(b.distance([0.5, 0.5, 0.5]).0, 0.0);
        let (d, u) = b.distance([2.0, 0.5, 0.5]);
        assert!((d - 1.0).abs() < 1e-12);
        assert_eq!(u, Some([-1.0, 0.0, 0.0]));
        let (d, _) = b.distance([2.0, 2.0, 0.5]);
        assert!((d - 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn cylinder_distance_side_top_and_inside() {
        let c = Shape::Cylinder { center_m: [1.0, 1.0], radius_m: 0.5, z_min_m: 0.0, z_max_m: 2.0 };
        assert!((c.distance([3.0, 1.0, 1.0]).0 - 1.5).abs() < 1e-12);
        assert!((c.distance([1.0, 1.0, 3.0]).0 - 1.0).abs() < 1e-12);
        let (d, u) = c.distance([1.2, 1.1, 1.0]);
        assert_eq!((d, u), (0.0, None));
        // Diagonal above the rim: the 3D distance to the rim circle.
        assert!((c.distance([2.5, 1.0, 3.0]).0 - 2f64.sqrt()).abs() < 1e-12);
    }
}
