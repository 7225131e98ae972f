//! Lengths along a body: a polyline through landmarks, and the "tape"
//! length of a profile curve (a tape laid along a convex side bridges the
//! hollows).
//!
//! Units: metres; positions in the mesh's own frame.

use super::slice::Plane;
use glam::{DVec2, DVec3};

/// Length of the open polyline through `points` in order (m): the sum of
/// the straight segments. 0 for fewer than two points.
pub fn polyline_length(points: &[DVec3]) -> f64 {
    points.windows(2).map(|w| w[0].distance(w[1])).sum()
}

/// Tape length of an open profile curve seen from one side: the curve's
/// points projected into `plane` (2D coordinates of [`Plane::project`]),
/// and the length of the convex chain from the first to the last point
/// that keeps every point on the side opposite to `outward` (a unit-ish
/// direction in the plane pointing away from the body: where the tape
/// is). A convex bulge toward `outward` is followed; a hollow is bridged
/// by a straight segment. Equals the polyline length for a profile that
/// is convex toward `outward`, the chord for one that is concave.
pub fn profile_tape_length(points: &[DVec3], plane: &Plane, outward: DVec3) -> f64 {
    if points.len() < 2 {
        return 0.0;
    }
    let p: Vec<DVec2> = points.iter().map(|&q| plane.project(q)).collect();
    let first = p[0];
    let last = p[p.len() - 1];
    let chord = last - first;
    let len = chord.length();
    if len < 1e-12 {
        return 0.0;
    }
    // Local frame: s along the chord, h = height toward `outward`.
    let along = chord / len;
    let (u, v) = plane.basis();
    let out2 = DVec2::new(outward.dot(u), outward.dot(v));
    let mut normal = DVec2::new(-along.y, along.x);
    if normal.dot(out2) < 0.0 {
        normal = -normal;
    }
    let mut local: Vec<DVec2> = p
        .iter()
        .map(|&q| DVec2::new((q - first).dot(along), (q - first).dot(normal)))
        .collect();
    local.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    // Upper hull (largest h) by the monotone chain.
    let mut hull: Vec<DVec2> = Vec::with_capacity(local.len());
    for q in local {
        while hull.len() >= 2 {
            let a = hull[hull.len() - 2];
            let b = hull[hull.len() - 1];
            // Keep b only if a → b → q turns clockwise (a right turn).
            if (b - a).perp_dot(q - a) >= 0.0 {
                hull.pop();
            } else {
                break;
            }
        }
        hull.push(q);
    }
    hull.windows(2).map(|w| w[0].distance(w[1])).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn polyline_of_a_right_angle_and_of_a_sampled_arc() {
        let p = [
            DVec3::ZERO,
            DVec3::new(3.0, 0.0, 0.0),
            DVec3::new(3.0, 4.0, 0.0),
        ];
        assert_eq!(polyline_length(&p), 7.0);
        assert_eq!(polyline_length(&p[..1]), 0.0);
        // 64 chords of a half circle of radius 0.2: 2 n r sin(π / 2n).
        let n = 64;
        let arc: Vec<DVec3> = (0..=n)
            .map(|i| {
                let t = PI * i as f64 / n as f64;
                DVec3::new(0.2 * t.cos(), 0.2 * t.sin(), 1.0)
            })
            .collect();
        let exact = 2.0 * n as f64 * 0.2 * (PI / (2.0 * n as f64)).sin();
        assert!((polyline_length(&arc) - exact).abs() < 1e-12);
    }

    #[test]
    fn tape_follows_a_bulge_and_bridges_a_hollow() {
        // Profile in the plane x = 0 (the sagittal plane), running along y.
        let plane = Plane::new(DVec3::ZERO, DVec3::X).unwrap();
        let n = 90;
        let r = 0.1;
        // A half circle bulging toward −z: the tape follows it.
        let bulge: Vec<DVec3> = (0..=n)
            .map(|i| {
                let t = PI * i as f64 / n as f64;
                DVec3::new(0.0, r * t.cos(), -r * t.sin())
            })
            .collect();
        let chords = 2.0 * n as f64 * r * (PI / (2.0 * n as f64)).sin();
        let got = profile_tape_length(&bulge, &plane, -DVec3::Z);
        assert!((got - chords).abs() < 1e-12, "{got} vs {chords}");
        // The same curve seen from +z is a hollow: the tape is the chord.
        let got = profile_tape_length(&bulge, &plane, DVec3::Z);
        assert!((got - 2.0 * r).abs() < 1e-12, "{got}");
        // A W-shaped profile seen from its open side: the two tips and the
        // ends; a hollow between the two bumps is bridged.
        let w = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(0.0, 0.1, -0.05),
            DVec3::new(0.0, 0.2, -0.01),
            DVec3::new(0.0, 0.3, -0.05),
            DVec3::new(0.0, 0.4, 0.0),
        ];
        let got = profile_tape_length(&w, &plane, -DVec3::Z);
        let expect = 2.0 * (0.1f64.powi(2) + 0.05f64.powi(2)).sqrt() + 0.2;
        assert!((got - expect).abs() < 1e-12, "{got} vs {expect}");
    }
}
