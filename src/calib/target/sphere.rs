//! Geometry of a sphere of known radius seen by a depth camera: the
//! minimal three-point sphere of the RANSAC and the range of a ray's first
//! hit, with its derivative, for the least squares.
//!
//! Frame: the camera frame (OpenCV), origin at the optical centre. Units:
//! metres.

use glam::DVec3;

/// The sphere of radius `radius` through `a`, `b`, `c` whose centre is the
/// farther from the camera (origin) of the two: a camera sees the near cap
/// of a ball, so the centre lies behind the points it measured.
///
/// The centre is the triangle's circumcentre `m` moved along the triangle's
/// normal `n` by `h = √(R² − ρ²)`, `ρ` the circumradius; of `m ± h·n` the
/// one with the larger `|·|` is returned. `None` when the points are
/// (nearly) collinear or the circumradius exceeds the radius by more than
/// 1 % (no sphere of that radius passes through them).
pub fn sphere_through(a: DVec3, b: DVec3, c: DVec3, radius: f64) -> Option<DVec3> {
    let ab = b - a;
    let ac = c - a;
    let n = ab.cross(ac);
    let n2 = n.length_squared();
    // Collinear (or coincident) points: the triangle's area vanishes
    // against its sides.
    if !(n2.is_finite() && n2 > 1e-12 * ab.length_squared() * ac.length_squared()) || n2 == 0.0 {
        return None;
    }
    // Circumcentre: a + (|ac|²(n × ab) + |ab|²(ac × n)) / (2|n|²).
    let m =
        a + (n.cross(ab) * ac.length_squared() + ac.cross(n) * ab.length_squared()) / (2.0 * n2);
    let rho2 = (m - a).length_squared();
    let r2 = radius * radius;
    if rho2 > r2 * 1.0201 {
        return None;
    }
    let h = (r2 - rho2).max(0.0).sqrt();
    let n = n / n2.sqrt();
    let (c1, c2) = (m + n * h, m - n * h);
    Some(if c1.length_squared() >= c2.length_squared() {
        c1
    } else {
        c2
    })
}

/// The first hit of the unit ray `dir` from the origin with the sphere
/// (`centre`, `radius`): the range `s` (m) and `∂s/∂centre`, or `None` when
/// the ray misses or meets the sphere at an incidence whose cosine is below
/// `min_cos` (a grazing ray, where `s` is not differentiable).
///
/// With `b = dir·c` and `q = R² − |c|² + b²` the range is `s = b − √q`;
/// `√q = R·cos θ` with θ the incidence angle, and
/// `∂s/∂c = dir + (c − b·dir)/√q`, whose part across the ray has length
/// `tan θ`.
pub fn ray_range(dir: DVec3, centre: DVec3, radius: f64, min_cos: f64) -> Option<(f64, DVec3)> {
    let b = dir.dot(centre);
    let q = radius * radius - centre.length_squared() + b * b;
    if !(q.is_finite() && q > 0.0) {
        return None;
    }
    let root = q.sqrt();
    if root < radius * min_cos {
        return None;
    }
    let s = b - root;
    if s <= 0.0 {
        return None;
    }
    Some((s, dir + (centre - dir * b) / root))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_points_of_a_sphere_give_its_centre() {
        let c = DVec3::new(0.1, -0.2, 1.8);
        let r = 0.1;
        let on = |v: DVec3| c + v.normalize() * r;
        // Three points of the near cap (facing the origin).
        let (a, b, d) = (
            on(DVec3::new(0.3, 0.1, -1.0)),
            on(DVec3::new(-0.4, 0.2, -1.0)),
            on(DVec3::new(0.1, -0.5, -1.0)),
        );
        let got = sphere_through(a, b, d, r).unwrap();
        assert!((got - c).length() < 1e-12, "{got} vs {c}");
        // Collinear points and a too-wide triangle have no sphere.
        assert_eq!(
            sphere_through(DVec3::ZERO, DVec3::X, DVec3::X * 2.0, 1.0),
            None
        );
        assert_eq!(sphere_through(DVec3::ZERO, DVec3::X, DVec3::Y, 0.1), None);
    }

    #[test]
    fn ray_range_and_its_derivative_match_finite_differences() {
        let c = DVec3::new(0.05, 0.02, 2.0);
        let dir = DVec3::new(0.02, 0.04, 1.0).normalize();
        let (s, ds) = ray_range(dir, c, 0.1, 0.1).unwrap();
        // The hit lies on the sphere.
        assert!(((dir * s - c).length() - 0.1).abs() < 1e-12);
        for axis in [DVec3::X, DVec3::Y, DVec3::Z] {
            let h = 1e-7;
            let (sp, _) = ray_range(dir, c + axis * h, 0.1, 0.1).unwrap();
            let (sm, _) = ray_range(dir, c - axis * h, 0.1, 0.1).unwrap();
            let fd = (sp - sm) / (2.0 * h);
            assert!((fd - ds.dot(axis)).abs() < 1e-6, "{fd} vs {}", ds.dot(axis));
        }
        // A ray past the sphere misses; a grazing one is refused.
        assert_eq!(ray_range(DVec3::X, c, 0.1, 0.0), None);
        let graze = (c + DVec3::X * 0.0999).normalize();
        assert!(ray_range(graze, c, 0.1, 0.5).is_none());
    }
}
