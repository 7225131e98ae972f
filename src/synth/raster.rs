//! A CPU z-buffer depth renderer of triangle meshes (DESIGN.md §4.3).
//!
//! Conventions (the same as [`super::analytic`], so the two agree pixel by
//! pixel):
//! - the mesh is in the world frame (m); each vertex is taken to the camera
//!   frame (OpenCV: x right, y down, z forward) by `world_to_camera`, the
//!   inverse of [`Camera::camera_to_world`];
//! - a camera-frame point `(x, y, z)` projects to the screen position
//!   `(fx·x/z + cx, fy·y/z + cy)` (px, distortion ignored); pixel `(u, v)` is
//!   sampled at its centre, the integer position `(u, v)`, i.e. its ray is
//!   `((u − cx)/fx, (v − cy)/fy, 1)`;
//! - **fill rule**: a pixel centre strictly inside a triangle is covered; one
//!   exactly on an edge is covered only if that edge is a *top* edge
//!   (horizontal, interior below it, y down) or a *left* edge (interior to its
//!   right). Edge functions are evaluated with the edge's end points in a
//!   canonical (lexicographic) order, so two triangles sharing an edge compute
//!   bit-identical values of opposite sign: a closed mesh is watertight, no
//!   pixel centre on a shared edge is covered twice or missed;
//! - **depth**: `1/z` is affine in screen space, so the depth at a pixel is
//!   `z = 1 / Σ λᵢ/zᵢ` with the screen-space barycentric weights `λᵢ`
//!   (perspective-correct; exact for planes up to rounding);
//! - **z-test**: the nearest surface wins; on an exact tie the triangle drawn
//!   first (lower index) stays;
//! - **clipping**: triangles are clipped against the near plane
//!   `z = NEAR_CLIP_M` (1 mm) in the camera frame (Sutherland-Hodgman: the
//!   part in front is kept, a quad is split into two triangles that keep the
//!   original triangle's index). There is no far plane: the renderer stores
//!   every depth, [`RenderedView::to_depth_image`] applies the camera's
//!   `[depth_min, depth_max]`. Both windings are drawn (no back-face culling).
//!
//! [`render_rig`] renders all cameras of a rig in parallel (rayon, one task
//! per camera).

pub mod meshes;

use crate::calib::{CalibError, Camera, Rig};
use crate::error::{Classify, ErrorClass};
use crate::geom::{GeomError, TriMesh};
use crate::io::depth_png::{DepthImage, MAX_PIXELS};
use glam::DVec3;
use rayon::prelude::*;

/// The near clipping plane (camera-frame z, m).
pub const NEAR_CLIP_M: f64 = 1e-3;

/// Marker in [`RenderedView::triangle`] for a pixel that sees no triangle.
pub const NO_TRIANGLE: u32 = u32::MAX;

/// Errors of the synthetic renderer and sensor simulator.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// The camera's `camera_to_world` is not a rigid transform.
    #[error("camera {camera}: cannot render: {source}")]
    NotRigid {
        /// Camera id.
        camera: u16,
        /// The calibration error.
        #[source]
        source: CalibError,
    },
    /// The mesh has bad indices or non-finite coordinates.
    #[error("mesh cannot be rendered: {0}")]
    Mesh(#[source] GeomError),
    /// A camera intrinsic is unusable (focal length not positive and finite,
    /// principal point not finite, or an empty image or one of more than
    /// [`MAX_PIXELS`] pixels).
    #[error("camera {camera}: field {field} is {value}, expected {expected}")]
    Intrinsics {
        /// Camera id.
        camera: u16,
        /// The field (`fx`, `fy`, `cx`, `cy`, `width`, `height`).
        field: &'static str,
        /// The value found.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// A rendered view does not have the size of the camera it is used with.
    #[error(
        "camera {camera}: rendered view is {view_width}x{view_height} px but the camera is {camera_width}x{camera_height} px"
    )]
    ViewSize {
        /// Camera id.
        camera: u16,
        /// View width (px).
        view_width: u32,
        /// View height (px).
        view_height: u32,
        /// Camera width (px).
        camera_width: u32,
        /// Camera height (px).
        camera_height: u32,
    },
    /// A rendered view refers to a triangle the mesh does not have (the view
    /// was rendered from another mesh).
    #[error("rendered view refers to triangle {triangle} but the mesh has {triangle_count}")]
    TriangleOutOfRange {
        /// The triangle index found in the view.
        triangle: u32,
        /// Number of triangles of the mesh.
        triangle_count: usize,
    },
    /// A sensor-model parameter is out of its range.
    #[error("camera {camera}: sensor.{field} is {value}, expected {expected}")]
    SensorParameter {
        /// Camera id.
        camera: u16,
        /// The field, e.g. `missing_fraction`, `axial_noise.a`.
        field: &'static str,
        /// The value found.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
}

impl Classify for SynthError {
    fn class(&self) -> ErrorClass {
        // Every variant is a property of the rig, mesh or view handed in.
        ErrorClass::BadInput
    }
}

/// What a camera sees of a mesh: per pixel, row-major (`v·width + u`), the
/// camera-frame depth and the triangle hit.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderedView {
    /// Camera-frame z of the nearest surface (m); 0 where nothing is hit.
    pub depth_m: Vec<f32>,
    /// Index of the mesh triangle seen, [`NO_TRIANGLE`] where nothing is hit.
    pub triangle: Vec<u32>,
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
}

impl RenderedView {
    /// Depth at pixel `(u, v)` (m, 0 = nothing), `None` outside the image.
    pub fn depth_at(&self, u: u32, v: u32) -> Option<f32> {
        if u >= self.width || v >= self.height {
            return None;
        }
        self.depth_m
            .get(v as usize * self.width as usize + u as usize)
            .copied()
    }

    /// Number of pixels that see a surface.
    pub fn covered_count(&self) -> usize {
        self.depth_m.iter().filter(|&&z| z > 0.0).count()
    }

    /// The depth image the camera would store without sensor effects:
    /// `round(z · depth_scale)` where `depth_min ≤ z ≤ depth_max` and the
    /// value fits 1..=65535, else 0. The camera is only read for its depth
    /// scale and range.
    pub fn to_depth_image(&self, camera: &Camera) -> DepthImage {
        let data = self
            .depth_m
            .iter()
            .map(|&z| depth_to_raw(f64::from(z), camera))
            .collect();
        DepthImage {
            width: self.width,
            height: self.height,
            data,
        }
    }
}

/// `round(z · depth_scale)` if `depth_min ≤ z ≤ depth_max` and the result is
/// in 1..=65535, else 0 (no measurement).
pub fn depth_to_raw(z_m: f64, camera: &Camera) -> u16 {
    if !(z_m > 0.0 && z_m >= camera.depth_min && z_m <= camera.depth_max) {
        return 0;
    }
    let raw = (z_m * camera.depth_scale).round();
    if (1.0..=f64::from(u16::MAX)).contains(&raw) {
        raw as u16
    } else {
        0
    }
}

/// Checks the intrinsics the renderer divides by or allocates from.
pub(crate) fn check_intrinsics(camera: &Camera) -> Result<(), SynthError> {
    let bad = |field, value: f64, expected| SynthError::Intrinsics {
        camera: camera.id,
        field,
        value,
        expected,
    };
    for (field, value) in [("fx", camera.fx), ("fy", camera.fy)] {
        if !(value.is_finite() && value > 0.0) {
            return Err(bad(field, value, "a positive finite focal length (px)"));
        }
    }
    for (field, value) in [("cx", camera.cx), ("cy", camera.cy)] {
        if !value.is_finite() {
            return Err(bad(field, value, "a finite principal point (px)"));
        }
    }
    for (field, value) in [("width", camera.width), ("height", camera.height)] {
        if value == 0 {
            return Err(bad(field, f64::from(value), "at least 1 px"));
        }
    }
    let pixels = u64::from(camera.width) * u64::from(camera.height);
    if pixels > MAX_PIXELS {
        return Err(bad(
            "width",
            f64::from(camera.width),
            "an image of at most depth_png::MAX_PIXELS pixels",
        ));
    }
    Ok(())
}

/// Renders the depth of `mesh` (world frame, m) seen by `camera` (module
/// docs for the conventions). Fails if the camera is not rigid or has
/// unusable intrinsics, or if the mesh has bad indices or non-finite
/// vertices.
pub fn render_depth(mesh: &TriMesh, camera: &Camera) -> Result<RenderedView, SynthError> {
    mesh.validate().map_err(SynthError::Mesh)?;
    check_intrinsics(camera)?;
    let camera_to_world = camera
        .camera_to_world()
        .map_err(|source| SynthError::NotRigid {
            camera: camera.id,
            source,
        })?;
    let world_to_camera = camera_to_world.inverse();
    let vertices_camera: Vec<DVec3> = mesh
        .positions
        .iter()
        .map(|p| world_to_camera.apply_point_f64(p.as_dvec3()))
        .collect();
    let mut target = Target::new(camera);
    for (index, tri) in mesh.triangles.iter().enumerate() {
        // validate() checked the indices; index < u32::MAX is implied by the
        // triangle count fitting memory, but stay total anyway.
        let Ok(index) = u32::try_from(index) else {
            break;
        };
        if index == NO_TRIANGLE {
            break;
        }
        let [a, b, c] = tri.map(|i| vertices_camera[i as usize]);
        let mut clipped = [DVec3::ZERO; 4];
        let n = clip_near(&[a, b, c], &mut clipped);
        if n >= 3 {
            target.draw(&[clipped[0], clipped[1], clipped[2]], index);
        }
        if n == 4 {
            target.draw(&[clipped[0], clipped[2], clipped[3]], index);
        }
    }
    Ok(target.finish())
}

/// Renders `mesh` for every camera of `rig`, in rig order, one rayon task per
/// camera. Fails on the first camera that cannot be rendered.
pub fn render_rig(mesh: &TriMesh, rig: &Rig) -> Result<Vec<RenderedView>, SynthError> {
    rig.cameras
        .par_iter()
        .map(|camera| render_depth(mesh, camera))
        .collect()
}

/// Clips a camera-frame triangle against `z ≥ NEAR_CLIP_M`; writes the
/// polygon in front (0, 3 or 4 vertices, in order) to `out` and returns its
/// vertex count.
fn clip_near(tri: &[DVec3; 3], out: &mut [DVec3; 4]) -> usize {
    let inside = |p: &DVec3| p.z >= NEAR_CLIP_M;
    if tri.iter().all(inside) {
        out[..3].copy_from_slice(tri);
        return 3;
    }
    let mut n = 0;
    for i in 0..3 {
        let p = tri[i];
        let q = tri[(i + 1) % 3];
        if inside(&p) && n < 4 {
            out[n] = p;
            n += 1;
        }
        if inside(&p) != inside(&q) && n < 4 {
            let t = (NEAR_CLIP_M - p.z) / (q.z - p.z);
            let mut x = p + (q - p) * t;
            x.z = NEAR_CLIP_M;
            out[n] = x;
            n += 1;
        }
    }
    n
}

/// Edge function of the directed edge `a → b`: positive at points to the
/// right of the edge in y-down screen coordinates (`(b − a) × (p − a)`),
/// evaluated with the end points in lexicographic order so that `a → b` and
/// `b → a` give exactly opposite values at every point.
#[derive(Debug, Clone, Copy)]
struct Edge {
    lo: [f64; 2],
    d: [f64; 2],
    flip: bool,
}

impl Edge {
    #[inline]
    fn new(a: [f64; 2], b: [f64; 2]) -> Edge {
        let flip = (a[0], a[1]) > (b[0], b[1]);
        let (lo, hi) = if flip { (b, a) } else { (a, b) };
        Edge {
            lo,
            d: [hi[0] - lo[0], hi[1] - lo[1]],
            flip,
        }
    }

    #[inline]
    fn at(&self, px: f64, py: f64) -> f64 {
        let e = self.d[0] * (py - self.lo[1]) - self.d[1] * (px - self.lo[0]);
        if self.flip { -e } else { e }
    }
}

/// [`Edge`] evaluated once.
#[inline]
fn edge(a: [f64; 2], b: [f64; 2], px: f64, py: f64) -> f64 {
    Edge::new(a, b).at(px, py)
}

/// Whether the directed edge `a → b` of a positively oriented triangle
/// (y down) is a top or left edge: covered when a pixel centre lies on it.
#[inline]
fn is_top_left(a: [f64; 2], b: [f64; 2]) -> bool {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    dy < 0.0 || (dy == 0.0 && dx > 0.0)
}

/// The z-buffer of one camera.
struct Target {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    width: usize,
    height: usize,
    depth_m: Vec<f64>,
    triangle: Vec<u32>,
}

impl Target {
    fn new(camera: &Camera) -> Target {
        let (width, height) = (camera.width as usize, camera.height as usize);
        Target {
            fx: camera.fx,
            fy: camera.fy,
            cx: camera.cx,
            cy: camera.cy,
            width,
            height,
            depth_m: vec![f64::INFINITY; width * height],
            triangle: vec![NO_TRIANGLE; width * height],
        }
    }

    /// Rasterises one camera-frame triangle (all z ≥ NEAR_CLIP_M).
    fn draw(&mut self, tri: &[DVec3; 3], index: u32) {
        let project = |p: &DVec3| [self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy];
        let mut s = [project(&tri[0]), project(&tri[1]), project(&tri[2])];
        let mut inv_z = [1.0 / tri[0].z, 1.0 / tri[1].z, 1.0 / tri[2].z];
        let mut area = edge(s[0], s[1], s[2][0], s[2][1]);
        if !area.is_finite() || area == 0.0 {
            return;
        }
        if area < 0.0 {
            s.swap(1, 2);
            inv_z.swap(1, 2);
            area = -area;
        }
        let min_x = s[0][0].min(s[1][0]).min(s[2][0]);
        let max_x = s[0][0].max(s[1][0]).max(s[2][0]);
        let min_y = s[0][1].min(s[1][1]).min(s[2][1]);
        let max_y = s[0][1].max(s[1][1]).max(s[2][1]);
        let (w, h) = (self.width as f64, self.height as f64);
        if max_x < 0.0 || max_y < 0.0 || min_x > w - 1.0 || min_y > h - 1.0 {
            return;
        }
        // Clamped to the image, so the casts are in range.
        let u0 = min_x.ceil().max(0.0) as usize;
        let u1 = max_x.floor().min(w - 1.0) as usize;
        let v0 = min_y.ceil().max(0.0) as usize;
        let v1 = max_y.floor().min(h - 1.0) as usize;
        // Edge i is opposite vertex i: its function is vertex i's weight.
        let ends = [(s[1], s[2]), (s[2], s[0]), (s[0], s[1])];
        let top_left = ends.map(|(a, b)| is_top_left(a, b));
        let edges = ends.map(|(a, b)| Edge::new(a, b));
        let inv_area = 1.0 / area;
        for v in v0..=v1 {
            let py = v as f64;
            let row = v * self.width;
            for u in u0..=u1 {
                let px = u as f64;
                let mut weights = [0.0; 3];
                let mut covered = true;
                for i in 0..3 {
                    let e = edges[i].at(px, py);
                    if e < 0.0 || (e == 0.0 && !top_left[i]) {
                        covered = false;
                        break;
                    }
                    weights[i] = e;
                }
                if !covered {
                    continue;
                }
                let inv = (weights[0] * inv_z[0] + weights[1] * inv_z[1] + weights[2] * inv_z[2])
                    * inv_area;
                let z = 1.0 / inv;
                let k = row + u;
                if z < self.depth_m[k] {
                    self.depth_m[k] = z;
                    self.triangle[k] = index;
                }
            }
        }
    }

    fn finish(self) -> RenderedView {
        RenderedView {
            depth_m: self
                .depth_m
                .iter()
                .map(|&z| if z.is_finite() { z as f32 } else { 0.0 })
                .collect(),
            triangle: self.triangle,
            width: self.width as u32,
            height: self.height as u32,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shared_edge_values_are_exact_negations() {
        let a = [10.3, 4.7];
        let b = [-3.1, 88.9];
        for (px, py) in [(0.0, 0.0), (5.0, 17.0), (-2.0, 100.0)] {
            assert_eq!(edge(a, b, px, py), -edge(b, a, px, py));
        }
        // Exactly one direction of an edge is top-left.
        assert_ne!(is_top_left(a, b), is_top_left(b, a));
        assert_ne!(
            is_top_left([0.0, 1.0], [5.0, 1.0]),
            is_top_left([5.0, 1.0], [0.0, 1.0])
        );
    }

    #[test]
    fn near_clip_keeps_the_front_part() {
        let tri = [
            DVec3::new(0.0, 0.0, 1.0),
            DVec3::new(1.0, 0.0, -1.0),
            DVec3::new(0.0, 1.0, -1.0),
        ];
        let mut out = [DVec3::ZERO; 4];
        assert_eq!(clip_near(&tri, &mut out), 3);
        assert!(out[..3].iter().all(|p| p.z >= NEAR_CLIP_M));
        let t = (1.0 - NEAR_CLIP_M) / 2.0;
        assert!((out[1] - DVec3::new(t, 0.0, NEAR_CLIP_M)).length() < 1e-12);
        let tri = [tri[1], tri[2], DVec3::new(-1.0, -1.0, -2.0)];
        assert_eq!(clip_near(&tri, &mut out), 0);
        let tri = [
            DVec3::new(0.0, 0.0, 1.0),
            DVec3::new(1.0, 0.0, 1.0),
            DVec3::new(0.0, 1.0, -1.0),
        ];
        assert_eq!(clip_near(&tri, &mut out), 4);
    }
}
