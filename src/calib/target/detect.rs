//! The ball in one depth image: its centre in the camera frame, with a
//! covariance.
//!
//! Frame: the camera frame (OpenCV), origin at the optical centre. Units:
//! metres; the ball's radius `R` is known (the rig's `target`).
//!
//! 1. **Points** ([`ViewPoints`]): back-projection, and a point is
//!    *supported* when two of its 8 neighbours lie within
//!    `max_relative_jump·z` of its depth. Random outlier pixels (a depth
//!    anywhere in the range) almost never are; the ball's surface is.
//! 2. **Floor** ([`super::floor::find_floor`]): found and its points left out
//!    of the search (it is most of the image).
//! 3. **RANSAC** over the remaining supported points: a seed point `p₁`, two
//!    more `p₂, p₃` drawn among the supported points within the ball's
//!    projected diameter of `p₁` (`2fR/z₁` px), and the sphere of radius R
//!    through them whose centre lies behind them
//!    ([`super::sphere::sphere_through`]). A hypothesis `c` is scored over
//!    the pixels of its projected disc (radius `f·R/√(|c|² − R²)` plus a
//!    margin): a point is an inlier when `| |p − c| − R | ≤ τ(z)`,
//!    `τ = max(min_shell_m, shell_sigmas·σ(z))`, and contributes
//!    `1 − (dist/τ)²` (MSAC). The draws stop at `max_iterations` or when the
//!    standard RANSAC bound says a better hypothesis is unlikely
//!    (`N = ln(0.001) / ln(1 − ε·κ²)`, ε the best inlier share of the seeds,
//!    κ its share of the disc).
//! 4. **Robust least squares** on the sphere's points: Gauss-Newton on the
//!    *range* residuals `r_i = |p_i| − s_i(c)`, `s_i` the range at which
//!    point i's ray first meets the sphere ([`super::sphere::ray_range`]):
//!    the sensor's noise is along the ray, so this residual is linear in
//!    it, where the distance to the surface `|p − c| − R` would be biased
//!    by `σ²·sin²θ/(2R)` (0.4 mm at 2.5 m for a Kinect-class sensor).
//!    Weights `w_i = ψ(r_i/σ_i)/σ_i²`, Tukey's biweight with c = 4.685,
//!    `σ_i² = |ray|²·(σ_z² + step²/12 + (σ_lat·z·tan θ)²)`
//!    ([`RangeNoise::depth_variance`]); points whose incidence θ exceeds
//!    `max_incidence_deg` are left out (the rim: flying pixels, jitter
//!    across the silhouette, steep slopes). The stick and the hand are not
//!    on the sphere: their points get zero weight (the stick's first
//!    centimetre, which touches the sphere, a small one). The points are
//!    gathered again from the disc at every step.
//! 5. **Covariance** `Σ = s²·(Σ w_i J_iᵀJ_i)⁻¹`, `J_i = ∂s_i/∂c`, `s²` the
//!    weighted residual variance (≈ 1 when the noise model is right).
//!
//! A detection is accepted when it has at least `min_inliers` points, covers
//! at least `min_coverage` of the measured pixels of its disc and has at
//! least `min_fill` inliers per pixel of the disc and inliers all round
//! the outer ring of the disc (`min_sectors` of 12 sectors: a half-seen
//! ball, or a sphere fitted to a hand and forearm, which cover part of it,
//! fail here), its normalised RMS residual is at most `max_normalised_rms`,
//! and at most `max_outside` of its projected disc lies outside the image.

use super::TargetError;
use super::floor::{FloorObservation, FloorSearch, find_floor};
use super::points::{RangeNoise, ViewPoints};
use super::sphere::{ray_range, sphere_through};
use crate::calib::Camera;
use crate::geom::RigidTransform;
use crate::io::depth_png::DepthImage;
use glam::{DMat3, DVec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Settings of the ball search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectOptions {
    /// Neighbour depth agreement of a supported point (relative, default 0.03).
    pub max_relative_jump: f64,
    /// Most RANSAC draws (default 400).
    pub max_iterations: usize,
    /// Inlier shell half-width in depth σ (default 3).
    pub shell_sigmas: f64,
    /// Smallest shell half-width (m, default 0.004).
    pub min_shell_m: f64,
    /// Largest incidence angle of a point used by the least squares
    /// (degrees, default 65).
    pub max_incidence_deg: f64,
    /// Gauss-Newton steps at most (default 20).
    pub max_refine_steps: usize,
    /// Fewest points of an accepted ball (default 30).
    pub min_inliers: usize,
    /// Smallest share of the measured pixels of the ball's disc that are
    /// inliers (default 0.4).
    pub min_coverage: f64,
    /// Smallest number of inliers per pixel of the ball's projected disc
    /// inside the image (default 0.2; a whole ball seen with 30 % missing
    /// and 20 % outlier pixels fills about 0.4, a hand or a forearm that a
    /// sphere grazes a few hundredths).
    pub min_fill: f64,
    /// Largest RMS of the residuals in σ (default 2.5).
    pub max_normalised_rms: f64,
    /// Fewest of the [`SECTORS`] sectors of the outer ring of the ball's
    /// image that must hold a point of the sphere (default 10): a whole
    /// ball fills the ring all round (the stick may hide one sector), a
    /// sphere fitted to a hand and forearm only the part they cover.
    pub min_sectors: usize,
    /// Largest share of the ball's projected disc outside the image
    /// (default 0.15): a ball cut by the border leaves its centre poorly
    /// constrained along the cut (errors of 5 mm measured).
    pub max_outside: f64,
    /// The floor search.
    pub floor: FloorSearch,
    /// Seed of the draws.
    pub seed: u64,
}

impl Default for DetectOptions {
    fn default() -> Self {
        DetectOptions {
            max_relative_jump: 0.03,
            max_iterations: 400,
            shell_sigmas: 3.0,
            min_shell_m: 0.004,
            max_incidence_deg: 65.0,
            max_refine_steps: 20,
            min_inliers: 30,
            min_coverage: 0.4,
            min_fill: 0.2,
            max_normalised_rms: 2.5,
            min_sectors: 10,
            max_outside: 0.15,
            floor: FloorSearch::default(),
            seed: 0,
        }
    }
}

/// The ball found in one view.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BallDetection {
    /// Centre in the camera frame (m).
    pub centre: DVec3,
    /// Its covariance (camera frame, m², row-major 3×3).
    pub covariance: [[f64; 3]; 3],
    /// Points with a non-zero weight in the last least-squares step.
    pub inliers: usize,
    /// Share of the measured pixels of the projected disc that are inliers.
    pub coverage: f64,
    /// Inliers per pixel of the projected disc inside the image.
    pub fill: f64,
    /// Sectors of the disc's outer ring holding an inlier (of [`SECTORS`]).
    pub sectors: u32,
    /// RMS of the range residuals of the inliers (m).
    pub rms_m: f64,
    /// The same in units of the noise model's σ.
    pub normalised_rms: f64,
    /// RANSAC draws made.
    pub iterations: usize,
}

impl BallDetection {
    /// The covariance as a matrix (camera frame, m²).
    pub fn covariance_matrix(&self) -> DMat3 {
        let c = self.covariance;
        DMat3::from_cols_array(&[
            c[0][0], c[1][0], c[2][0], c[0][1], c[1][1], c[2][1], c[0][2], c[1][2], c[2][2],
        ])
    }
}

/// What one camera's image shows: the ball (or why not) and the floor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewObservation {
    /// Camera id.
    pub camera: u16,
    /// The ball, when found and accepted.
    pub ball: Option<BallDetection>,
    /// Why there is no ball (empty when there is one).
    pub note: String,
    /// The floor, when found.
    pub floor: Option<FloorObservation>,
}

/// Looks for the ball of radius `radius` (m) and the floor in `image`, seen
/// by `camera`; `camera_to_world` (the rig's pose) and `floor_height` only
/// guide the floor search. Errors only on an unusable camera or image.
pub fn observe_view(
    image: &DepthImage,
    camera: &Camera,
    camera_to_world: &RigidTransform,
    floor_height: f64,
    radius: f64,
    options: &DetectOptions,
) -> Result<ViewObservation, TargetError> {
    if !(radius.is_finite() && radius > 0.0) {
        return Err(TargetError::BadOption {
            field: "target.ball_diameter",
            value: format!("{}", 2.0 * radius),
            expected: "a positive diameter (m)",
        });
    }
    let view = ViewPoints::new(image, camera, options.max_relative_jump)?;
    let noise = RangeNoise::of_camera(camera);
    let (floor, on_floor) =
        find_floor(&view, &noise, camera_to_world, floor_height, &options.floor);
    let (ball, note) = match find_ball(&view, &on_floor, camera, &noise, radius, options) {
        Ok(b) => (Some(b), String::new()),
        Err(why) => (None, why),
    };
    Ok(ViewObservation {
        camera: camera.id,
        ball,
        note,
        floor,
    })
}

/// The projected disc of a sphere: centre pixel and radius (px), pinhole
/// (distortion ignored, covered by the margin).
fn disc(camera: &Camera, c: DVec3, radius: f64) -> Option<(f64, f64, f64)> {
    let d2 = c.length_squared() - radius * radius;
    if c.z <= radius || d2 <= 0.0 {
        return None;
    }
    let u = camera.fx * c.x / c.z + camera.cx;
    let v = camera.fy * c.y / c.z + camera.cy;
    Some((u, v, camera.fx.max(camera.fy) * radius / d2.sqrt()))
}

/// Indices of the points within the disc of `c` grown by 10 % and 3 px.
fn disc_points(view: &ViewPoints, camera: &Camera, c: DVec3, radius: f64) -> Vec<usize> {
    let Some((uc, vc, r)) = disc(camera, c, radius) else {
        return Vec::new();
    };
    let r = r * 1.1 + 3.0;
    let (u0, u1) = ((uc - r).floor() as i64, (uc + r).ceil() as i64);
    let (v0, v1) = ((vc - r).floor() as i64, (vc + r).ceil() as i64);
    let mut out = Vec::new();
    for v in v0.max(0)..=v1.min(i64::from(view.height) - 1) {
        for u in u0.max(0)..=u1.min(i64::from(view.width) - 1) {
            let (du, dv) = (u as f64 - uc, v as f64 - vc);
            if du * du + dv * dv <= r * r
                && let Some(i) = view.at(u, v)
            {
                out.push(i);
            }
        }
    }
    out
}

/// Pixels of the disc of `c` (its projected radius) inside the image.
fn disc_area(view: &ViewPoints, camera: &Camera, c: DVec3, radius: f64) -> usize {
    let Some((uc, vc, r)) = disc(camera, c, radius) else {
        return 0;
    };
    let mut n = 0;
    let (v0, v1) = ((vc - r).floor().max(0.0) as i64, (vc + r).ceil() as i64);
    for v in v0..=v1.min(i64::from(view.height) - 1) {
        let dv = v as f64 - vc;
        let half = (r * r - dv * dv).max(0.0).sqrt();
        let lo = (uc - half).ceil().max(0.0) as i64;
        let hi = ((uc + half).floor() as i64).min(i64::from(view.width) - 1);
        if hi >= lo {
            n += (hi - lo + 1) as usize;
        }
    }
    n
}

/// MSAC score of hypothesis `c`: (score, inliers, measured points in the
/// disc proper).
fn score(
    view: &ViewPoints,
    camera: &Camera,
    noise: &RangeNoise,
    c: DVec3,
    radius: f64,
    options: &DetectOptions,
) -> (f64, usize, usize) {
    let Some((uc, vc, r_disc)) = disc(camera, c, radius) else {
        return (0.0, 0, 0);
    };
    let (mut s, mut inliers, mut inside) = (0.0, 0, 0);
    let r_in = (r_disc * 0.9).max(1.0);
    for i in disc_points(view, camera, c, radius) {
        let p = view.points[i];
        let tau = options
            .min_shell_m
            .max(options.shell_sigmas * noise.depth_sigma(p.z));
        let d = ((p - c).length() - radius).abs();
        let (u, v) = view.pixels[i];
        let (du, dv) = (f64::from(u) - uc, f64::from(v) - vc);
        if du * du + dv * dv <= r_in * r_in {
            inside += 1;
        }
        if d <= tau {
            inliers += 1;
            s += 1.0 - (d / tau) * (d / tau);
        }
    }
    (s, inliers, inside)
}

/// Sectors of the outer ring of the disc around the ball's projected
/// centre, at [`SECTORS`] equal angles, that hold an inlier of the range
/// residuals (`0.45r ≤ |pixel − centre| ≤ 0.88r`, r the projected radius).
fn sectors_seen(
    view: &ViewPoints,
    camera: &Camera,
    noise: &RangeNoise,
    c: DVec3,
    radius: f64,
    min_cos: f64,
) -> u32 {
    let Some((uc, vc, r_disc)) = disc(camera, c, radius) else {
        return 0;
    };
    let mut seen = [false; SECTORS];
    for i in disc_points(view, camera, c, radius) {
        let p = view.points[i];
        let (u, v) = view.pixels[i];
        let (du, dv) = (f64::from(u) - uc, f64::from(v) - vc);
        let rho = (du * du + dv * dv).sqrt() / r_disc;
        if !(0.45..=0.88).contains(&rho) {
            continue;
        }
        let range = p.length();
        let dir = p / range;
        let Some((s, jac)) = ray_range(dir, c, radius, min_cos) else {
            continue;
        };
        let tan = (jac - dir * jac.dot(dir)).length();
        let sigma = (noise.depth_variance(p.z, tan) * (range / p.z) * (range / p.z)).sqrt();
        if (range - s).abs() < 4.685 * sigma {
            let a = dv.atan2(du).rem_euclid(std::f64::consts::TAU);
            let k = ((a / std::f64::consts::TAU * SECTORS as f64) as usize).min(SECTORS - 1);
            seen[k] = true;
        }
    }
    seen.iter().filter(|&&b| b).count() as u32
}

/// Sectors of the ring test ([`sectors_seen`]).
pub const SECTORS: usize = 12;

/// RANSAC then robust least squares (module docs); `Err` says why no ball.
fn find_ball(
    view: &ViewPoints,
    on_floor: &[bool],
    camera: &Camera,
    noise: &RangeNoise,
    radius: f64,
    options: &DetectOptions,
) -> Result<BallDetection, String> {
    let seeds: Vec<usize> = (0..view.points.len())
        .filter(|&i| view.supported[i] && !on_floor[i])
        .collect();
    if seeds.len() < options.min_inliers {
        return Err(format!(
            "{} points off the floor with neighbours at their depth: nothing the size of the ball",
            seeds.len()
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed ^ u64::from(camera.id) << 32);
    let f = camera.fx.max(camera.fy);
    let mut best: Option<(DVec3, f64, usize, usize)> = None;
    let mut iterations = 0;
    let mut needed = options.max_iterations;
    while iterations < needed.min(options.max_iterations) {
        iterations += 1;
        let i1 = seeds[rng.random_range(0..seeds.len())];
        let p1 = view.points[i1];
        let (u1, v1) = view.pixels[i1];
        let reach = (2.0 * f * radius / p1.z).ceil().max(2.0) as i64;
        let draw = |rng: &mut ChaCha8Rng| {
            for _ in 0..16 {
                let du = rng.random_range(-reach..=reach);
                let dv = rng.random_range(-reach..=reach);
                if let Some(j) = view.at(i64::from(u1) + du, i64::from(v1) + dv)
                    && j != i1
                    && view.supported[j]
                    && !on_floor[j]
                    && (view.points[j].z - p1.z).abs() <= 2.0 * radius
                {
                    return Some(j);
                }
            }
            None
        };
        let (Some(i2), Some(i3)) = (draw(&mut rng), draw(&mut rng)) else {
            continue;
        };
        if i2 == i3 {
            continue;
        }
        let Some(c) = sphere_through(p1, view.points[i2], view.points[i3], radius) else {
            continue;
        };
        let (s, inliers, inside) = score(view, camera, noise, c, radius, options);
        if best.is_none_or(|(_, b, _, _)| s > b) {
            best = Some((c, s, inliers, inside));
            let eps = (inliers as f64 / seeds.len() as f64).min(1.0);
            let kappa = if inside > 0 {
                (inliers as f64 / inside as f64).min(1.0)
            } else {
                0.0
            };
            let p = eps * kappa * kappa;
            if p > 0.0 && p < 1.0 {
                needed = ((0.001f64).ln() / (1.0 - p).ln()).ceil() as usize;
                needed = needed.max(20);
            }
        }
    }
    let Some((mut c, _, _, _)) = best else {
        return Err(format!(
            "no sphere of radius {:.0} mm through three nearby points ({iterations} draws)",
            radius * 1e3
        ));
    };
    // Robust least squares on range residuals.
    let min_cos = options.max_incidence_deg.to_radians().cos();
    let mut result = None;
    for _ in 0..options.max_refine_steps.max(1) {
        let mut h = DMat3::ZERO;
        let mut g = DVec3::ZERO;
        let (mut chi2, mut sq, mut sw, mut count) = (0.0, 0.0, 0.0, 0usize);
        for i in disc_points(view, camera, c, radius) {
            let p = view.points[i];
            let rho = p.length();
            let dir = p / rho;
            let Some((s, jac)) = ray_range(dir, c, radius, min_cos) else {
                continue;
            };
            let r = rho - s;
            // tan θ of the incidence: |∂s/∂c| across the ray.
            let tan = (jac - dir * jac.dot(dir)).length();
            let var = noise.depth_variance(p.z, tan) * (rho / p.z) * (rho / p.z);
            let sigma = var.sqrt();
            let t = r / (4.685 * sigma);
            if t.abs() >= 1.0 {
                continue;
            }
            let w = (1.0 - t * t) * (1.0 - t * t) / var;
            h += DMat3::from_cols(jac * jac.x, jac * jac.y, jac * jac.z) * w;
            // r(c + δ) ≈ r − J·δ: the step solves H δ = Σ w J r.
            g += jac * (w * r);
            chi2 += w * r * r;
            sq += r * r;
            sw += w * var;
            count += 1;
        }
        if count < 4 || h.determinant().abs() < 1e-30 {
            return Err(format!(
                "{count} points of the sphere left after the robust weights"
            ));
        }
        let h_inv = h.inverse();
        let step = h_inv * g;
        c += step;
        let dof = (sw - 3.0).max(1.0);
        let s2 = chi2 / dof;
        result = Some((
            h_inv * s2,
            count,
            (sq / count as f64).sqrt(),
            (chi2 / sw).sqrt(),
        ));
        if step.length() < 1e-7 {
            break;
        }
    }
    let Some((cov, inliers, rms, normalised)) = result else {
        return Err("the least squares did not run".into());
    };
    let (_, _, inside) = score(view, camera, noise, c, radius, options);
    let coverage = if inside > 0 {
        (inliers as f64 / inside as f64).min(1.0)
    } else {
        0.0
    };
    let area = disc_area(view, camera, c, radius);
    let full_area = disc(camera, c, radius).map_or(0.0, |(_, _, r)| std::f64::consts::PI * r * r);
    let outside = if full_area > 0.0 {
        (1.0 - area as f64 / full_area).max(0.0)
    } else {
        1.0
    };
    if outside > options.max_outside {
        return Err(format!(
            "{:.0} % of the ball's image is outside the frame (at most {:.0} %): hold it nearer the middle of this camera's view",
            100.0 * outside,
            100.0 * options.max_outside
        ));
    }
    let fill = if area > 0 {
        inliers as f64 / area as f64
    } else {
        0.0
    };
    if inliers < options.min_inliers {
        return Err(format!(
            "only {inliers} points on the sphere (need {})",
            options.min_inliers
        ));
    }
    if coverage < options.min_coverage {
        return Err(format!(
            "the sphere covers {:.0} % of the measured pixels of its disc (need {:.0} %): partly hidden, or not the ball",
            100.0 * coverage,
            100.0 * options.min_coverage
        ));
    }
    let sectors = sectors_seen(view, camera, noise, c, radius, min_cos);
    if (sectors as usize) < options.min_sectors.min(SECTORS) {
        return Err(format!(
            "the sphere's points fill {sectors} of the {SECTORS} sectors of its image's outer ring (need {}): part of something else, not the whole ball",
            options.min_sectors
        ));
    }
    if fill < options.min_fill {
        return Err(format!(
            "{inliers} points on a sphere whose image is {area} px ({:.2} per px, need {:.2}): a small curved thing, not the whole ball",
            fill, options.min_fill
        ));
    }
    if normalised > options.max_normalised_rms {
        return Err(format!(
            "residuals {normalised:.1} σ RMS (at most {:.1}): not a sphere of radius {:.0} mm",
            options.max_normalised_rms,
            radius * 1e3
        ));
    }
    let m = cov.to_cols_array_2d();
    Ok(BallDetection {
        centre: c,
        // glam is column-major: m[col][row]; the matrix is symmetric.
        covariance: [
            [m[0][0], m[1][0], m[2][0]],
            [m[0][1], m[1][1], m[2][1]],
            [m[0][2], m[1][2], m[2][2]],
        ],
        inliers,
        coverage,
        fill,
        sectors,
        rms_m: rms,
        normalised_rms: normalised,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::Rig;
    use crate::calib::builtin::builtin;
    use crate::synth::target::{Corruption, HeldBall, render_ball_view};

    /// Detection errors (detected − true centre, camera frame, m) of the
    /// ball held at camera-frame `spots` of camera `k` of `rig`, over
    /// `seeds`, through the camera's sensor model (`sensor`) and the
    /// corruption; also the number of balls not found.
    fn errors(
        rig: &Rig,
        k: usize,
        spots: &[DVec3],
        seeds: u64,
        sensor: bool,
        corruption: &Corruption,
    ) -> (Vec<DVec3>, usize) {
        let camera = &rig.cameras[k];
        let pose = camera.camera_to_world().unwrap();
        let radius = 0.1;
        let mut out = Vec::new();
        let mut missed = 0;
        for (i, &spot) in spots.iter().enumerate() {
            let centre = pose.apply_point_f64(spot);
            let ball = HeldBall::new(centre, radius, 40.0 + 70.0 * i as f64);
            for seed in 0..seeds {
                let image = render_ball_view(Some(&ball), camera, seed * 7 + 1, sensor, corruption)
                    .unwrap();
                let o = DetectOptions {
                    seed,
                    ..DetectOptions::default()
                };
                let view = observe_view(&image, camera, &pose, 0.0, radius, &o).unwrap();
                match view.ball {
                    Some(b) => out.push(b.centre - spot),
                    None => missed += 1,
                }
            }
        }
        (out, missed)
    }

    /// Bias (length of the mean error) and scatter (RMS of the errors about
    /// their mean), mm.
    fn bias_and_scatter(e: &[DVec3]) -> (f64, f64) {
        let n = e.len() as f64;
        let mean = e.iter().fold(DVec3::ZERO, |s, v| s + *v) / n;
        let scatter = (e.iter().map(|v| (*v - mean).length_squared()).sum::<f64>() / n).sqrt();
        (mean.length() * 1e3, scatter * 1e3)
    }

    /// Ball positions in a camera's frame: 1.3, 1.8 and 2.3 m ahead, off
    /// the optical axis.
    fn spots() -> [DVec3; 3] {
        [
            DVec3::new(0.15, -0.1, 1.3),
            DVec3::new(-0.25, 0.05, 1.8),
            DVec3::new(0.05, 0.3, 2.3),
        ]
    }

    /// An exact sphere (no sensor model, only the 1 mm storage rounding)
    /// is found to a few hundredths of a millimetre.
    #[test]
    fn an_exact_sphere_is_found_at_its_centre() {
        let rig = builtin("booth6").unwrap().rig();
        let (e, missed) = errors(&rig, 1, &spots(), 1, false, &Corruption::default());
        assert_eq!(missed, 0);
        let worst = e.iter().map(|v| v.length()).fold(0.0f64, f64::max) * 1e3;
        // Measured 0.02 mm.
        assert!(worst < 0.1, "worst {worst} mm");
    }

    /// The centre's bias and scatter under each built-in sensor model
    /// (Kinect-v1 structured light on booth6, time of flight on ring6), at
    /// full and low resolution, clean and with 20 % outlier and 30 %
    /// missing pixels, camera 0, the ball 1.3, 1.8 and 2.3 m away.
    /// Measured with `DETECT_SEEDS=40` (120 detections per case, 2026-12-22;
    /// bias = length of the mean error ± its standard error per axis,
    /// scatter = RMS about the mean, mm):
    ///
    /// | rig | clean bias | clean scatter | corrupted bias | corrupted scatter |
    /// |---|---|---|---|---|
    /// | booth6 (640×480) | 0.044 ± 0.020 | 0.38 | 0.022 ± 0.028 | 0.52 |
    /// | booth6-320x240 | 0.27 ± 0.06 | 1.18 | 0.42 ± 0.10 | 1.83 |
    /// | ring6 (640×576) | 0.024 ± 0.009 | 0.18 | 0.037 ± 0.013 | 0.24 |
    /// | ring6-320x288 | 0.047 ± 0.019 | 0.35 | 0.055 ± 0.027 | 0.51 |
    ///
    /// The one bias above its noise is structured light at 320×240 (up to
    /// +0.47 mm along the view at 1.8 m): its disparity steps are 2× coarser
    /// than the noise can dither. By default 6 seeds (18 detections) run;
    /// the bounds are the 40-seed figures plus three standard errors of a
    /// 6-seed mean, and 1.5× the scatter.
    #[test]
    fn centre_bias_and_scatter_under_each_sensor_model() {
        let corrupt = Corruption {
            outliers: 0.2,
            missing: 0.3,
        };
        let cases: [(&str, Corruption, f64, f64); 8] = [
            ("booth6", Corruption::default(), 0.3, 0.6),
            ("booth6", corrupt, 0.3, 0.8),
            ("booth6-320x240", Corruption::default(), 0.8, 1.8),
            ("booth6-320x240", corrupt, 1.2, 2.8),
            ("ring6", Corruption::default(), 0.15, 0.3),
            ("ring6", corrupt, 0.15, 0.4),
            ("ring6-320x288", Corruption::default(), 0.3, 0.55),
            ("ring6-320x288", corrupt, 0.3, 0.8),
        ];
        for (name, c, max_bias, max_scatter) in cases {
            let rig = builtin(name).unwrap().rig();
            let seeds = std::env::var("DETECT_SEEDS")
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(6);
            let (e, missed) = errors(&rig, 0, &spots(), seeds, true, &c);
            let (bias, scatter) = bias_and_scatter(&e);
            if std::env::var("DETECT_VERBOSE").is_ok() {
                for (i, chunk) in e.chunks(seeds as usize).enumerate() {
                    let m = chunk.iter().fold(DVec3::ZERO, |s, v| s + *v) / chunk.len() as f64;
                    eprintln!("  spot {i}: mean {:.3?} mm", (m * 1e3).to_array());
                }
            }
            let mean = e.iter().fold(DVec3::ZERO, |s, v| s + *v) / e.len() as f64 * 1e3;
            eprintln!(
                "{name} outliers {:.0} % missing {:.0} %: bias {bias:.3} mm (mean {:.3?}, standard error {:.3} mm per axis), scatter {scatter:.3} mm, {missed} missed",
                100.0 * c.outliers,
                100.0 * c.missing,
                mean.to_array(),
                scatter / (3.0 * e.len() as f64).sqrt()
            );
            assert_eq!(missed, 0, "{name}");
            if std::env::var("DETECT_SEEDS").is_err() {
                assert!(
                    bias < max_bias && scatter < max_scatter,
                    "{name}: {bias} {scatter}"
                );
            }
        }
    }

    /// No ball, only the floor (and the floor's outliers): nothing is found,
    /// and the note says why.
    #[test]
    fn the_empty_booth_has_no_ball() {
        let rig = builtin("booth6-320x240").unwrap().rig();
        let camera = &rig.cameras[2];
        let pose = camera.camera_to_world().unwrap();
        let corrupt = Corruption {
            outliers: 0.2,
            missing: 0.3,
        };
        for seed in 0..4 {
            let image = render_ball_view(None, camera, seed, true, &corrupt).unwrap();
            let view =
                observe_view(&image, camera, &pose, 0.0, 0.1, &DetectOptions::default()).unwrap();
            assert!(view.ball.is_none(), "{:?}", view.ball);
            assert!(!view.note.is_empty());
            assert!(view.floor.is_some());
        }
    }
}
