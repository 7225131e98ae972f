//! Exact depth images of analytic scenes, by ray casting.
//!
//! For pixel (u, v) of a pinhole camera (distortion ignored) the ray in the
//! camera frame is `d = ((u − cx)/fx, (v − cy)/fy, 1)`; its parameter `s` at a
//! hit is the camera-frame depth `z` itself, because `d.z = 1`. The ray is
//! taken to the world by `camera_to_world` and intersected with every shape;
//! the nearest hit with `depth_min ≤ z ≤ depth_max` is stored as
//! `round(z · depth_scale)`, anything else as 0 (no measurement).
//!
//! [`render_view`] keeps the exact depth (m, before storage rounding) and
//! the surface normal of every hit, so that [`crate::synth::sensor`] can
//! apply a sensor model to an exact sphere
//! ([`crate::synth::sensor::simulate_analytic_depth_m`]) without the
//! tessellation of a mesh.

use crate::calib::Camera;
use crate::geom::{GeomError, RigidTransform};
use crate::io::depth_png::DepthImage;
use glam::DVec3;

/// A primitive in the world frame (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A sphere.
    Sphere {
        /// Centre (m).
        center: DVec3,
        /// Radius (m).
        radius: f64,
    },
    /// An infinite plane through `point` with unit `normal`.
    Plane {
        /// A point on the plane (m).
        point: DVec3,
        /// Unit normal.
        normal: DVec3,
    },
    /// A capsule: all points within `radius` of the segment `a`–`b`.
    Capsule {
        /// Segment start (m).
        a: DVec3,
        /// Segment end (m).
        b: DVec3,
        /// Radius (m).
        radius: f64,
    },
}

impl Shape {
    /// Smallest ray parameter `s > 0` where `origin + s·dir` meets the
    /// surface, if any. `dir` need not be unit.
    pub fn intersect(&self, origin: DVec3, dir: DVec3) -> Option<f64> {
        match *self {
            Shape::Sphere { center, radius } => ray_sphere(origin, dir, center, radius),
            Shape::Plane { point, normal } => {
                let denom = normal.dot(dir);
                if denom.abs() < 1e-12 {
                    return None;
                }
                let s = normal.dot(point - origin) / denom;
                (s > 0.0).then_some(s)
            }
            Shape::Capsule { a, b, radius } => ray_capsule(origin, dir, a, b, radius),
        }
    }
}

fn ray_sphere(o: DVec3, d: DVec3, c: DVec3, r: f64) -> Option<f64> {
    let oc = o - c;
    let qa = d.length_squared();
    let qb = 2.0 * oc.dot(d);
    let qc = oc.length_squared() - r * r;
    let disc = qb * qb - 4.0 * qa * qc;
    if disc < 0.0 {
        return None;
    }
    let sq = disc.sqrt();
    let s0 = (-qb - sq) / (2.0 * qa);
    let s1 = (-qb + sq) / (2.0 * qa);
    [s0, s1].into_iter().find(|&s| s > 0.0)
}

fn ray_capsule(o: DVec3, d: DVec3, a: DVec3, b: DVec3, r: f64) -> Option<f64> {
    // Infinite cylinder around the axis, restricted to the segment, plus the
    // two end spheres; the nearest positive hit wins.
    let axis = b - a;
    let len_sq = axis.length_squared();
    let mut best: Option<f64> = None;
    let mut keep = |s: f64| {
        if s > 0.0 && best.is_none_or(|b| s < b) {
            best = Some(s);
        }
    };
    if len_sq > 0.0 {
        let ao = o - a;
        let d_perp = d - axis * (d.dot(axis) / len_sq);
        let ao_perp = ao - axis * (ao.dot(axis) / len_sq);
        let qa = d_perp.length_squared();
        if qa > 1e-18 {
            let qb = 2.0 * ao_perp.dot(d_perp);
            let qc = ao_perp.length_squared() - r * r;
            let disc = qb * qb - 4.0 * qa * qc;
            if disc >= 0.0 {
                let sq = disc.sqrt();
                for s in [(-qb - sq) / (2.0 * qa), (-qb + sq) / (2.0 * qa)] {
                    let t = (o + d * s - a).dot(axis) / len_sq;
                    if (0.0..=1.0).contains(&t) {
                        keep(s);
                    }
                }
            }
        }
    }
    for c in [a, b] {
        if let Some(s) = ray_sphere(o, d, c, r) {
            keep(s);
        }
    }
    best
}

/// A set of shapes in the world frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scene {
    /// The shapes.
    pub shapes: Vec<Shape>,
}

impl Scene {
    /// A standing-person proxy for tests and fixtures: the floor plane y = 0,
    /// a torso-and-legs capsule from 0.12 m to 1.45 m (radius 0.16 m) and a
    /// head sphere at 1.62 m (radius 0.11 m), centred on the booth axis.
    pub fn person_proxy() -> Scene {
        Scene {
            shapes: vec![
                Shape::Plane {
                    point: DVec3::ZERO,
                    normal: DVec3::Y,
                },
                Shape::Capsule {
                    a: DVec3::new(0.0, 0.16, 0.0),
                    b: DVec3::new(0.0, 1.30, 0.0),
                    radius: 0.16,
                },
                Shape::Sphere {
                    center: DVec3::new(0.0, 1.60, 0.0),
                    radius: 0.11,
                },
            ],
        }
    }

    /// Nearest hit parameter along a world ray.
    pub fn intersect(&self, origin: DVec3, dir: DVec3) -> Option<f64> {
        self.shapes
            .iter()
            .filter_map(|s| s.intersect(origin, dir))
            .min_by(f64::total_cmp)
    }

    /// Nearest hit along a world ray: its parameter and the index of the
    /// shape hit (the first of equal parameters).
    pub fn intersect_shape(&self, origin: DVec3, dir: DVec3) -> Option<(f64, usize)> {
        let mut best: Option<(f64, usize)> = None;
        for (i, shape) in self.shapes.iter().enumerate() {
            if let Some(s) = shape.intersect(origin, dir)
                && best.is_none_or(|(b, _)| s < b)
            {
                best = Some((s, i));
            }
        }
        best
    }
}

impl Shape {
    /// The outward unit normal of the surface at `p` (a point on it), world
    /// frame; a plane's own normal.
    pub fn normal_at(&self, p: DVec3) -> DVec3 {
        match *self {
            Shape::Sphere { center, .. } => (p - center).normalize_or(DVec3::Y),
            Shape::Plane { normal, .. } => normal,
            Shape::Capsule { a, b, .. } => {
                let axis = b - a;
                let len_sq = axis.length_squared();
                let t = if len_sq > 0.0 {
                    ((p - a).dot(axis) / len_sq).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                (p - (a + axis * t)).normalize_or(DVec3::Y)
            }
        }
    }
}

/// An exact view of a [`Scene`]: per pixel the camera-frame depth z (m, 0 =
/// nothing within the camera's depth range), the unit normal of the surface
/// hit (camera frame, zero where nothing) and the index of the shape hit
/// ([`NO_SHAPE`] where nothing).
#[derive(Debug, Clone, PartialEq)]
pub struct AnalyticView {
    /// Camera-frame z (m), row-major; 0 = nothing.
    pub depth_m: Vec<f32>,
    /// Unit surface normal in the camera frame; zero where nothing.
    pub normal_camera: Vec<[f32; 3]>,
    /// Index into [`Scene::shapes`] of the shape seen; [`NO_SHAPE`] = nothing.
    pub shape: Vec<u16>,
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
}

/// [`AnalyticView::shape`] where no shape is seen.
pub const NO_SHAPE: u16 = u16::MAX;

/// Ray-casts `scene` for `camera` (module docs) keeping the exact depth and
/// normals. Fails only when the camera's extrinsics are not rigid.
pub fn render_view(camera: &Camera, scene: &Scene) -> Result<AnalyticView, GeomError> {
    let camera_to_world = RigidTransform::from_rows(&camera.camera_to_world)?;
    let world_to_camera = camera_to_world.rotation.transpose();
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut depth_m = vec![0f32; w * h];
    let mut normal_camera = vec![[0f32; 3]; w * h];
    let mut shape = vec![NO_SHAPE; w * h];
    let origin = camera_to_world.translation;
    for v in 0..h {
        for u in 0..w {
            let d_cam = DVec3::new(
                (u as f64 - camera.cx) / camera.fx,
                (v as f64 - camera.cy) / camera.fy,
                1.0,
            );
            let dir = camera_to_world.rotation * d_cam;
            if let Some((z, i)) = scene.intersect_shape(origin, dir)
                && (camera.depth_min..=camera.depth_max).contains(&z)
            {
                let k = v * w + u;
                let n = world_to_camera * scene.shapes[i].normal_at(origin + dir * z);
                depth_m[k] = z as f32;
                normal_camera[k] = [n.x as f32, n.y as f32, n.z as f32];
                shape[k] = u16::try_from(i).unwrap_or(NO_SHAPE - 1);
            }
        }
    }
    Ok(AnalyticView {
        depth_m,
        normal_camera,
        shape,
        width: camera.width,
        height: camera.height,
    })
}

/// Renders the exact depth image of `scene` seen by `camera` (module docs).
/// Fails only when the camera's extrinsics are not a rigid transform.
pub fn render_depth(camera: &Camera, scene: &Scene) -> Result<DepthImage, GeomError> {
    let camera_to_world = RigidTransform::from_rows(&camera.camera_to_world)?;
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut data = vec![0u16; w * h];
    let origin = camera_to_world.translation;
    for v in 0..h {
        for u in 0..w {
            let d_cam = DVec3::new(
                (u as f64 - camera.cx) / camera.fx,
                (v as f64 - camera.cy) / camera.fy,
                1.0,
            );
            let dir = camera_to_world.rotation * d_cam;
            if let Some(z) = scene.intersect(origin, dir)
                && (camera.depth_min..=camera.depth_max).contains(&z)
            {
                let raw = (z * camera.depth_scale).round();
                if raw >= 1.0 && raw <= u16::MAX as f64 {
                    data[v * w + u] = raw as u16;
                }
            }
        }
    }
    Ok(DepthImage {
        width: camera.width,
        height: camera.height,
        data,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_hits_are_exact() {
        let s = Shape::Sphere {
            center: DVec3::new(0.0, 0.0, 2.0),
            radius: 0.5,
        };
        assert!((s.intersect(DVec3::ZERO, DVec3::Z).unwrap() - 1.5).abs() < 1e-12);
        let p = Shape::Plane {
            point: DVec3::new(0.0, -1.0, 0.0),
            normal: DVec3::Y,
        };
        // Ray going down at 45°: hits y = -1 at s = 1 for dir (0,-1,1).
        assert!(
            (p.intersect(DVec3::ZERO, DVec3::new(0.0, -1.0, 1.0))
                .unwrap()
                - 1.0)
                .abs()
                < 1e-12
        );
        assert_eq!(p.intersect(DVec3::ZERO, DVec3::Y), None);
        let c = Shape::Capsule {
            a: DVec3::new(0.0, -1.0, 3.0),
            b: DVec3::new(0.0, 1.0, 3.0),
            radius: 0.25,
        };
        // Side of the cylinder.
        assert!((c.intersect(DVec3::ZERO, DVec3::Z).unwrap() - 2.75).abs() < 1e-12);
        // Above the segment: the end sphere.
        let top = c.intersect(DVec3::new(0.0, 1.1, 0.0), DVec3::Z).unwrap();
        let expect = 3.0 - (0.25f64 * 0.25 - 0.1 * 0.1).sqrt();
        assert!((top - expect).abs() < 1e-12);
        // Beyond the cap: miss.
        assert_eq!(c.intersect(DVec3::new(0.0, 1.3, 0.0), DVec3::Z), None);
    }
}
