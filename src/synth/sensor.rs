//! Depth sensor models (DESIGN.md §4.3): turn an ideal [`RenderedView`] into
//! the depth image a real camera would store, with the camera's
//! [`SensorModel`] and a seed.
//!
//! Per output pixel `(u, v)`, in this order (each step off when its
//! parameter is 0 / `None`):
//! 1. **lateral jitter** (`lateral_jitter_px` = σ, px): the pixel samples the
//!    rendered view at the nearest pixel to `(u + δu, v + δv)`,
//!    `δu, δv ~ N(0, σ²)`; a sample outside the image is missing. Every later
//!    step uses that *source* pixel's depth, triangle and ray;
//! 2. **grazing-angle dropout** (`grazing_dropout_deg`): the pixel is
//!    dropped when the angle between the source pixel's view ray and the
//!    normal of the triangle it sees exceeds the limit (either side of the
//!    face: `cos θ = |n·r| / (|n|·|r|)`);
//! 3. **flying pixels** (`flying_pixel_prob`): a source pixel is at a depth
//!    edge when one of its 4-neighbours in the rendered view differs in depth
//!    by more than [`FLYING_EDGE_RELATIVE`]` · z` (a neighbour that sees
//!    nothing counts as a surface at the camera's `depth_max`); with the
//!    given probability its depth becomes `z + t·(z_far − z)`, `t ~ U(0, 1)`,
//!    with `z_far` the depth of the neighbour with the largest jump (a mixed
//!    return of the two sides);
//! 4. **axial noise** (`axial_noise`): `z ← z + σ(z)·n`, `n ~ N(0, 1)`,
//!    `σ(z) = a + b·(z − z0)²` (m), z after step 3;
//! 5. **disparity quantisation** (`disparity`, structured light):
//!    `d = fx·B/z` is rounded to a multiple of `1/subpixel` px and
//!    `z ← fx·B/d_q`; a disparity that rounds to 0 is missing;
//! 6. **random missing pixels** (`missing_fraction`): each pixel is dropped
//!    with this probability (independent of the scene);
//! 7. storage ([`apply_sensor`]): `round(z·depth_scale)`, 0 outside
//!    `[depth_min, depth_max]` ([`depth_to_raw`]).
//!
//! **Reproducibility**: each step draws from its own ChaCha8 stream
//! ([`sensor_rng`]: key = the session seed and the camera id, stream = the
//! step), pixels in row-major order. Jitter and missing draw for every pixel,
//! flying pixels only at edge pixels, noise only at pixels that still have a
//! depth. The same seed, view and camera give the same bytes on every
//! platform; cameras of a rig get independent noise.
//!
//! **Frames of a static scene** ([`SensorView`]): the simulated rig renders
//! each camera's view once and draws fresh noise for every frame
//! ([`SensorView::frame_image`], keyed by the seed, the camera and the
//! frame): steps 2 and 3 depend only on the scene and are prepared once per
//! view, and the frame's draws come from the faster sampler of
//! [`super::frames`] (the same model; the jitter offsets, missing pixels
//! and normals from tables, see there), so a frame costs a fraction of a
//! session's draw.
//!
//! **Extrinsic error**: [`perturb_rig`] returns the rig the booth *believes*
//! it has: images are simulated with the true rig, the session records the
//! perturbed one, so calibration error shows up downstream as misaligned
//! views, as it does in a real booth.

use super::analytic::AnalyticView;
use super::frame_tables::FrameTables;
use super::raster::{
    NO_TRIANGLE, RenderedView, SynthError, check_intrinsics, depth_to_raw, render_depth,
};
use crate::calib::{Camera, Rig, SensorModel};
use crate::geom::{RigidTransform, TriMesh};
use crate::io::depth_png::DepthImage;
use glam::{DMat3, DVec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal, UnitSphere};
use rayon::prelude::*;

/// Relative depth jump to a 4-neighbour that makes a pixel a depth edge for
/// flying pixels (0.03: 6 cm at 2 m). A plane seen at 80° from its normal
/// jumps about 1 % per pixel at 525 px focal length, so only real
/// discontinuities qualify.
pub const FLYING_EDGE_RELATIVE: f64 = 0.03;

/// The independent random streams of the simulator ([`sensor_rng`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorStream {
    /// Lateral jitter offsets.
    Jitter = 1,
    /// Flying-pixel decisions and blend factors.
    Flying = 2,
    /// Axial noise.
    Noise = 3,
    /// Random missing pixels.
    Missing = 4,
    /// Extrinsic error of [`perturb_rig`].
    Extrinsic = 5,
}

/// The generator of one step for one camera: ChaCha8 keyed by `seed`
/// (bytes 0-7, little endian) and `camera_id` (bytes 8-9), on the stream of
/// `stream`.
pub fn sensor_rng(seed: u64, camera_id: u16, stream: SensorStream) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..10].copy_from_slice(&camera_id.to_le_bytes());
    let mut rng = ChaCha8Rng::from_seed(key);
    rng.set_stream(stream as u64);
    rng
}

/// σ(z) = a + b·(z − z0)² of the camera's axial noise (m).
pub fn axial_sigma_m(sensor: &SensorModel, z_m: f64) -> f64 {
    let n = &sensor.axial_noise;
    n.a + n.b * (z_m - n.z0) * (z_m - n.z0)
}

/// Checks every sensor parameter of `camera` (non-negative and finite;
/// probabilities in [0, 1]; grazing limit in [0, 90]°; baseline and subpixel
/// positive).
pub fn check_sensor(camera: &Camera) -> Result<(), SynthError> {
    let s = &camera.sensor;
    let bad = |field, value: f64, expected| SynthError::SensorParameter {
        camera: camera.id,
        field,
        value,
        expected,
    };
    let non_negative = [
        ("axial_noise.a", s.axial_noise.a),
        ("axial_noise.b", s.axial_noise.b),
        ("lateral_jitter_px", s.lateral_jitter_px),
    ];
    for (field, value) in non_negative {
        if !(value.is_finite() && value >= 0.0) {
            return Err(bad(field, value, "a finite value >= 0"));
        }
    }
    if !s.axial_noise.z0.is_finite() {
        return Err(bad(
            "axial_noise.z0",
            s.axial_noise.z0,
            "a finite depth (m)",
        ));
    }
    for (field, value) in [
        ("flying_pixel_prob", s.flying_pixel_prob),
        ("missing_fraction", s.missing_fraction),
    ] {
        if !(0.0..=1.0).contains(&value) {
            return Err(bad(field, value, "a probability in [0, 1]"));
        }
    }
    if !(0.0..=90.0).contains(&s.grazing_dropout_deg) {
        return Err(bad(
            "grazing_dropout_deg",
            s.grazing_dropout_deg,
            "an angle in [0, 90] degrees (0 disables)",
        ));
    }
    if let Some(d) = &s.disparity {
        for (field, value) in [
            ("disparity.baseline", d.baseline),
            ("disparity.subpixel", d.subpixel),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(bad(field, value, "a positive finite value"));
            }
        }
    }
    if let Some(e) = &s.extrinsic_error {
        for (field, value) in [
            ("extrinsic_error.rotation_deg", e.rotation_deg),
            ("extrinsic_error.translation", e.translation),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(bad(field, value, "a finite value >= 0"));
            }
        }
    }
    Ok(())
}

/// The sensor's measured depth per pixel (m, row-major, 0 = no measurement)
/// before storage rounding: steps 1-6 of the module docs. `mesh` must be the
/// mesh `view` was rendered from (for the face normals), `camera` the camera
/// it was rendered for. The same as [`SensorView::new`] then
/// [`SensorView::session_m`].
pub fn simulate_depth_m(
    view: &RenderedView,
    mesh: &TriMesh,
    camera: &Camera,
    seed: u64,
) -> Result<Vec<f32>, SynthError> {
    Ok(SensorView::new(view, mesh, camera)?.session_m(seed))
}

/// What the sensor model needs of one source pixel, fixed by the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct SourcePixel {
    /// The rendered depth (m); 0 when the pixel sees nothing or is dropped
    /// at a grazing angle (step 2).
    pub(super) z: f32,
    /// The far side of a depth edge (m, step 3); 0 when the pixel is not at
    /// an edge or flying pixels are off.
    pub(super) far: f32,
    /// σ(z) of the axial noise at `z` (m; step 4 of a pixel that does not fly).
    pub(super) sigma: f32,
}

/// A rendered view prepared for the sensor model: validated once, with the
/// scene-dependent parts of steps 2 and 3 (the grazing-angle test and the
/// far side of a depth edge, per source pixel) computed once, so that a new
/// noise draw (a new frame of a static scene, [`SensorView::frame_image`])
/// costs only the random steps. About 12 bytes per pixel.
#[derive(Debug, Clone)]
pub struct SensorView {
    pub(super) camera: Camera,
    pub(super) width: u32,
    pub(super) height: u32,
    pub(super) source: Vec<SourcePixel>,
    pub(super) frames: FrameTables,
}

impl SensorView {
    /// Checks `view` against `camera` (size, intrinsics, sensor parameters,
    /// pose) and `mesh` (the mesh it was rendered from: triangle indices in
    /// range, valid mesh), and prepares it.
    pub fn new(
        view: &RenderedView,
        mesh: &TriMesh,
        camera: &Camera,
    ) -> Result<SensorView, SynthError> {
        check_intrinsics(camera)?;
        check_sensor(camera)?;
        if (view.width, view.height) != (camera.width, camera.height)
            || view.depth_m.len() != view.width as usize * view.height as usize
            || view.triangle.len() != view.depth_m.len()
        {
            return Err(SynthError::ViewSize {
                camera: camera.id,
                view_width: view.width,
                view_height: view.height,
                camera_width: camera.width,
                camera_height: camera.height,
            });
        }
        if let Some(&triangle) = view
            .triangle
            .iter()
            .find(|&&t| t != NO_TRIANGLE && t as usize >= mesh.triangles.len())
        {
            return Err(SynthError::TriangleOutOfRange {
                triangle,
                triangle_count: mesh.triangles.len(),
            });
        }
        mesh.validate().map_err(SynthError::Mesh)?;
        let world_to_camera = camera
            .camera_to_world()
            .map_err(|source| SynthError::NotRigid {
                camera: camera.id,
                source,
            })?
            .inverse();
        let normal_at = |k: usize| {
            mesh.triangles.get(view.triangle[k] as usize).map(|tri| {
                let [a, b, c] = tri.map(|i| mesh.positions[i as usize].as_dvec3());
                world_to_camera.rotation * (b - a).cross(c - a)
            })
        };
        Ok(SensorView::prepare(
            &view.depth_m,
            view.width,
            view.height,
            camera,
            normal_at,
        ))
    }

    /// Checks an exact analytic view
    /// ([`crate::synth::analytic::render_view`]) against `camera` (size,
    /// intrinsics, sensor parameters) and prepares it: the same steps, the
    /// grazing angle taken from the exact surface normal of the shape seen.
    /// `view` must have been rendered for `camera`.
    pub fn from_analytic(view: &AnalyticView, camera: &Camera) -> Result<SensorView, SynthError> {
        check_intrinsics(camera)?;
        check_sensor(camera)?;
        let n = view.width as usize * view.height as usize;
        if (view.width, view.height) != (camera.width, camera.height)
            || view.depth_m.len() != n
            || view.normal_camera.len() != n
        {
            return Err(SynthError::ViewSize {
                camera: camera.id,
                view_width: view.width,
                view_height: view.height,
                camera_width: camera.width,
                camera_height: camera.height,
            });
        }
        let normal_at = |k: usize| {
            let [x, y, z] = view.normal_camera[k];
            let n = DVec3::new(f64::from(x), f64::from(y), f64::from(z));
            (n != DVec3::ZERO).then_some(n)
        };
        Ok(SensorView::prepare(
            &view.depth_m,
            view.width,
            view.height,
            camera,
            normal_at,
        ))
    }

    /// The scene-dependent parts of steps 2 and 3 for an ideal depth image
    /// (`depth_m`, row-major, 0 = nothing) whose surface normal at a pixel
    /// is `normal_at(pixel)` (camera frame, any length; `None`: no grazing
    /// dropout there). The caller has checked sizes, intrinsics and sensor.
    fn prepare(
        depth_m: &[f32],
        width: u32,
        height: u32,
        camera: &Camera,
        normal_at: impl Fn(usize) -> Option<DVec3>,
    ) -> SensorView {
        let s = &camera.sensor;
        let w = width as usize;
        let far_side = if s.flying_pixel_prob > 0.0 {
            flying_far_side(depth_m, width, height, camera.depth_max)
        } else {
            Vec::new()
        };
        let cos_limit =
            (s.grazing_dropout_deg > 0.0).then(|| s.grazing_dropout_deg.to_radians().cos());
        let source: Vec<SourcePixel> = (0..depth_m.len())
            .map(|k| {
                let z = depth_m[k];
                let far = far_side.get(k).copied().flatten().unwrap_or(0.0);
                let dropped = SourcePixel {
                    z: 0.0,
                    far,
                    sigma: 0.0,
                };
                if z <= 0.0 {
                    return dropped;
                }
                // 2. grazing-angle dropout, at the source pixel's own ray.
                if let Some(cos_limit) = cos_limit
                    && let Some(n_cam) = normal_at(k)
                {
                    let (su, sv) = ((k % w) as f64, (k / w) as f64);
                    let ray = DVec3::new(
                        (su - camera.cx) / camera.fx,
                        (sv - camera.cy) / camera.fy,
                        1.0,
                    );
                    let denom = n_cam.length() * ray.length();
                    if denom > 0.0 && n_cam.dot(ray).abs() / denom < cos_limit {
                        return dropped;
                    }
                }
                SourcePixel {
                    z,
                    far,
                    sigma: axial_sigma_m(s, f64::from(z)) as f32,
                }
            })
            .collect();
        let has_depth: Vec<bool> = source.iter().map(|p| p.z > 0.0).collect();
        SensorView {
            camera: camera.clone(),
            width,
            height,
            source,
            frames: FrameTables::new(camera, &has_depth, w),
        }
    }

    /// The camera this view is for.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The session's draw: steps 1-6 of the module docs with the sequential
    /// streams of [`sensor_rng`] keyed by `seed` and the camera; depth per
    /// pixel (m, row-major, 0 = no measurement) before storage rounding,
    /// what [`simulate_depth_m`] gives.
    pub fn session_m(&self, seed: u64) -> Vec<f32> {
        let camera = &self.camera;
        let s = &camera.sensor;
        let (w, h) = (self.width as usize, self.height as usize);
        let mut jitter_rng = sensor_rng(seed, camera.id, SensorStream::Jitter);
        let mut flying_rng = sensor_rng(seed, camera.id, SensorStream::Flying);
        let mut noise_rng = sensor_rng(seed, camera.id, SensorStream::Noise);
        let mut missing_rng = sensor_rng(seed, camera.id, SensorStream::Missing);

        let mut out = vec![0f32; w * h];
        for v in 0..h {
            for u in 0..w {
                // 1. lateral jitter: the source pixel.
                let (su, sv) = if s.lateral_jitter_px > 0.0 {
                    let du: f64 = jitter_rng.sample(StandardNormal);
                    let dv: f64 = jitter_rng.sample(StandardNormal);
                    let su = (u as f64 + du * s.lateral_jitter_px).round();
                    let sv = (v as f64 + dv * s.lateral_jitter_px).round();
                    (su, sv)
                } else {
                    (u as f64, v as f64)
                };
                // 6 is drawn for every pixel so the missing pattern ignores the scene.
                let missing =
                    s.missing_fraction > 0.0 && missing_rng.random::<f64>() < s.missing_fraction;
                if su < 0.0 || sv < 0.0 || su >= w as f64 || sv >= h as f64 {
                    continue;
                }
                // 2. (grazing-angle dropout) is in the source pixel's z.
                let src = self.source[sv as usize * w + su as usize];
                let mut z = f64::from(src.z);
                if z <= 0.0 {
                    continue;
                }
                // 3. flying pixels.
                if src.far > 0.0 && flying_rng.random::<f64>() < s.flying_pixel_prob {
                    let t: f64 = flying_rng.random();
                    z += t * (f64::from(src.far) - z);
                }
                // 4. axial noise.
                let sigma = axial_sigma_m(s, z);
                if sigma > 0.0 {
                    let n: f64 = noise_rng.sample(StandardNormal);
                    z += sigma * n;
                }
                // 5. disparity quantisation.
                if let Some(d) = &s.disparity {
                    if z <= 0.0 {
                        continue;
                    }
                    let fb = camera.fx * d.baseline;
                    let q = (fb / z * d.subpixel).round() / d.subpixel;
                    if q <= 0.0 {
                        continue;
                    }
                    z = fb / q;
                }
                // 6. random missing.
                if missing || z.is_nan() || z <= 0.0 {
                    continue;
                }
                out[v * w + u] = z as f32;
            }
        }
        out
    }

    /// The stored image of depths `depth_m` (m): `round(z·depth_scale)`, 0
    /// outside `[depth_min, depth_max]`.
    fn stored(&self, depth_m: &[f32]) -> DepthImage {
        DepthImage {
            width: self.width,
            height: self.height,
            data: depth_m
                .iter()
                .map(|&z| depth_to_raw(f64::from(z), &self.camera))
                .collect(),
        }
    }
}

/// Per pixel of `depth_m`, the far-side depth (m) if the pixel is a depth edge
/// (module docs, step 3), else `None`; empty neighbours count as
/// `depth_max`.
fn flying_far_side(depth_m: &[f32], width: u32, height: u32, depth_max: f64) -> Vec<Option<f32>> {
    let (w, h) = (width as usize, height as usize);
    let mut out = vec![None; w * h];
    for v in 0..h {
        for u in 0..w {
            let z = f64::from(depth_m[v * w + u]);
            if z <= 0.0 {
                continue;
            }
            let mut best: Option<(f64, f64)> = None;
            let neighbours = [
                (u > 0).then(|| v * w + u - 1),
                (u + 1 < w).then(|| v * w + u + 1),
                (v > 0).then(|| (v - 1) * w + u),
                (v + 1 < h).then(|| (v + 1) * w + u),
            ];
            for k in neighbours.into_iter().flatten() {
                let zn = f64::from(depth_m[k]);
                let zn = if zn > 0.0 { zn } else { depth_max };
                let jump = (zn - z).abs();
                if jump > FLYING_EDGE_RELATIVE * z && best.is_none_or(|(j, _)| jump > j) {
                    best = Some((jump, zn));
                }
            }
            out[v * w + u] = best.map(|(_, zn)| zn as f32);
        }
    }
    out
}

/// [`simulate_depth_m`] for an exact analytic view
/// ([`crate::synth::analytic::render_view`]): the same steps 1-6, the
/// grazing angle taken from the exact surface normal of the shape seen.
/// `view` must have been rendered for `camera`. The same as
/// [`SensorView::from_analytic`] then [`SensorView::session_m`].
pub fn simulate_analytic_depth_m(
    view: &AnalyticView,
    camera: &Camera,
    seed: u64,
) -> Result<Vec<f32>, SynthError> {
    Ok(SensorView::from_analytic(view, camera)?.session_m(seed))
}

/// [`simulate_analytic_depth_m`] stored as the camera stores it
/// (`round(z·depth_scale)`, 0 outside `[depth_min, depth_max]`).
pub fn apply_sensor_analytic(
    view: &AnalyticView,
    camera: &Camera,
    seed: u64,
) -> Result<DepthImage, SynthError> {
    let view = SensorView::from_analytic(view, camera)?;
    Ok(view.stored(&view.session_m(seed)))
}

/// The depth image the camera stores: [`simulate_depth_m`] then
/// `round(z·depth_scale)`, 0 outside `[depth_min, depth_max]`.
pub fn apply_sensor(
    view: &RenderedView,
    mesh: &TriMesh,
    camera: &Camera,
    seed: u64,
) -> Result<DepthImage, SynthError> {
    let view = SensorView::new(view, mesh, camera)?;
    Ok(view.stored(&view.session_m(seed)))
}

/// Renders `mesh` for every camera of `rig` and applies each camera's sensor
/// model with `seed`, in parallel over cameras; images in rig order.
pub fn simulate_rig(mesh: &TriMesh, rig: &Rig, seed: u64) -> Result<Vec<DepthImage>, SynthError> {
    rig.cameras
        .par_iter()
        .map(|camera| {
            let view = render_depth(mesh, camera)?;
            apply_sensor(&view, mesh, camera, seed)
        })
        .collect()
}

/// The rig the booth believes it has: every camera with an
/// `extrinsic_error` gets `camera_to_world ← camera_to_world ∘ Δ`, Δ a
/// rotation about a uniformly random axis by an angle `~ N(0, rotation_deg²)`
/// about the camera centre, followed by a translation whose camera-frame axes
/// are each `~ N(0, translation²)` (m). So the camera centre moves by the
/// translation error alone, and the rotation between true and perturbed
/// frames is the drawn angle. Cameras without `extrinsic_error` are copied
/// unchanged; everything else in the rig is kept, including the sensor
/// models. Draws come from [`sensor_rng`] (`seed`, camera id,
/// [`SensorStream::Extrinsic`]).
pub fn perturb_rig(rig: &Rig, seed: u64) -> Result<Rig, SynthError> {
    let mut out = rig.clone();
    for camera in &mut out.cameras {
        check_sensor(camera)?;
        let Some(error) = camera.sensor.extrinsic_error else {
            continue;
        };
        let camera_to_world = camera
            .camera_to_world()
            .map_err(|source| SynthError::NotRigid {
                camera: camera.id,
                source,
            })?;
        let mut rng = sensor_rng(seed, camera.id, SensorStream::Extrinsic);
        let axis: [f64; 3] = UnitSphere.sample(&mut rng);
        let n: f64 = rng.sample(StandardNormal);
        let angle = n * error.rotation_deg.to_radians();
        let dt: [f64; 3] = [
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
        ];
        let delta = RigidTransform::new(
            DMat3::from_axis_angle(DVec3::from_array(axis).normalize(), angle),
            DVec3::from_array(dt) * error.translation,
        );
        camera.camera_to_world = camera_to_world.compose(&delta).to_rows();
    }
    Ok(out)
}
