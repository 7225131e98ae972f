//! Every camera's pose from the ball centres seen by several cameras: one
//! joint least squares over all cameras and positions.
//!
//! **Unknowns.** Each camera's `camera_to_world` `(R_k, t_k)` but the gauge
//! camera's, and each position's centre `X_j` (world, m).
//!
//! **Residuals.** A detection of position j by camera k measured the centre
//! `c_kj` in the camera frame, with covariance `Σ_kj` (the detector's, plus
//! `model_sigma_m²·I` for what the detector's formal covariance does not
//! know: the sensor's structured errors, the stick touching the ball):
//! `r_kj = R_kᵀ(X_j − t_k) − c_kj`, whitened `e = L⁻¹r` with `Σ = LLᵀ`.
//!
//! **Linearisation.** Pose updates are applied as `R ← exp([ω]×)·R`,
//! `t ← t + τ` (a rotation about the camera centre, then a shift of it), so
//! `∂r/∂ω = R_kᵀ[X_j − t_k]×`, `∂r/∂τ = −R_kᵀ`, `∂r/∂X_j = R_kᵀ`. The
//! normal equations `Σ ψ·JᵀWJ δ = −Σ ψ·JᵀWr` (W = Σ⁻¹, ψ Huber's weight on
//! ‖e‖ with k = `huber_k`) are dense (6 per camera, 3 per position: a few
//! hundred unknowns) and solved by Cholesky with Levenberg-Marquardt
//! damping (λ·diag, λ halved after a step that lowers the cost, multiplied
//! by 10 otherwise). After convergence, detections whose ‖e‖ exceeds
//! `reject_sigmas` are dropped (a hand taken for the ball, a ball that moved
//! during the shot) and the solve is repeated, at most three times.
//!
//! **Gauge.** Centres seen by cameras fix the cameras' relative poses only:
//! a common rigid motion of all poses and centres leaves every residual
//! unchanged. The solve holds one camera still (the gauge camera: the one
//! asked for, else the camera with most detections), then:
//! - [`Gauge::Camera`]: that camera keeps its pose from the input rig;
//! - [`Gauge::Floor`] (default): the floor fixes what it can, the input rig
//!   the rest. Each camera's floor plane (its frame, [`FloorObservation`])
//!   placed by its solved pose gives a world normal; the rig is turned by
//!   the smallest rotation taking their weighted mean to +Y, then shifted
//!   vertically so that the weighted mean floor height below the cameras is
//!   the rig's `floor.height`. A camera's weight is one over the depth
//!   variance of its sensor at the median depth where it sees the floor: a
//!   structured-light camera high on a tower sees the floor from 2.3 m at a
//!   grazing angle, where its disparity steps are 3× coarser and its floor
//!   was measured 0.5 mm / 0.01° off at 640×480 and 1.7 mm / 0.04° at
//!   320×240 (docs/calibration.md), against ±0.05 mm for the low cameras. The floor cannot fix the turn about the vertical and
//!   the horizontal position: those are chosen to fit the input rig's
//!   camera centres best (least squares over the yaw about +Y and the shift
//!   in x, z), so the calibrated rig stays the booth the input rig
//!   described.
//!
//! **Uncertainty.** The formal covariance of each camera's pose is the
//! inverse normal matrix's block (every other unknown marginalised) scaled by
//! the residual variance `Σψ‖e‖²/(m − n)`; reported as the worst
//! direction's 1σ in degrees and in mm at the camera centre. The gauge
//! camera's is zero by construction.
//!
//! **Consensus.** Before the solve, each position's detections are placed by
//! the input rig and those farther than `consensus_m` from their largest
//! group are dropped ([`consensus`]): the robust solve would reject them
//! too, but they would first pull the centres' starting points.
//!
//! **What refuses a camera** (each reason names it and what is missing): no
//! position shared with another camera; fewer than `min_positions`; its
//! positions on a line (the standard deviation of its centres across their
//! main direction below `min_spread_m`: it could turn about that line);
//! not linked to the gauge camera through shared positions; a correction
//! above `max_correction_deg` / `max_correction_m` (another booth's rig file
//! or a camera remounted: place it roughly first).

use super::TargetError;
use super::floor::FloorObservation;
use super::points::RangeNoise;
use crate::calib::Rig;
use crate::geom::RigidTransform;
use glam::{DMat3, DVec3};
use nalgebra::{DMatrix, DVector, SymmetricEigen};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// One detection of the ball: camera, position, centre (camera frame, m)
/// and its covariance (m²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Camera id.
    pub camera: u16,
    /// Position index (the shot).
    pub position: usize,
    /// Centre in the camera frame (m).
    pub centre: DVec3,
    /// Covariance of the centre (camera frame, m²).
    pub covariance: DMat3,
}

/// What fixes the gauge (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Gauge {
    /// The floor (height and tilt), the input rig (yaw and horizontal position).
    #[default]
    Floor,
    /// This camera keeps its input pose.
    Camera(u16),
}

/// Settings of the solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOptions {
    /// The gauge.
    pub gauge: Gauge,
    /// Added to every detection's covariance, isotropic (m, default 0.0003).
    pub model_sigma_m: f64,
    /// Huber threshold on the whitened residual norm (default 3).
    pub huber_k: f64,
    /// Detections beyond this whitened norm are dropped (default 6).
    pub reject_sigmas: f64,
    /// Gauss-Newton iterations per solve at most (default 50).
    pub max_iterations: usize,
    /// Fewest positions of a camera (default 4).
    pub min_positions: usize,
    /// Smallest spread of a camera's positions across their main direction
    /// (standard deviation, m, default 0.05).
    pub min_spread_m: f64,
    /// Largest rotation correction (degrees, default 10).
    pub max_correction_deg: f64,
    /// Largest camera-centre correction (m, default 0.15).
    pub max_correction_m: f64,
    /// Detections of one position placed by the input rig farther than this
    /// from the largest group of them are dropped before the solve (m,
    /// default 0.35: a rig off by 3° and 3 cm places one ball up to 0.27 m
    /// apart in two cameras; a sphere fitted to the hand and forearm at the
    /// stick's end lies 0.7-0.9 m from the ball).
    pub consensus_m: f64,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            gauge: Gauge::Floor,
            model_sigma_m: 0.0003,
            huber_k: 3.0,
            reject_sigmas: 6.0,
            max_iterations: 50,
            min_positions: 4,
            min_spread_m: 0.05,
            max_correction_deg: 10.0,
            max_correction_m: 0.15,
            consensus_m: 0.35,
        }
    }
}

/// One camera's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraSolution {
    /// Camera id.
    pub camera: u16,
    /// The solved pose (the input pose when refused).
    pub camera_to_world: RigidTransform,
    /// Whether the solve held it still (camera gauge).
    pub gauge: bool,
    /// Why it is refused (naming it and what is missing); `None`: solved.
    pub refusal: Option<String>,
    /// Positions it saw with another camera, used in the solve.
    pub positions: usize,
    /// Its detections dropped as outliers.
    pub rejected: usize,
    /// RMS distance of its detected centres from the solved ones (m).
    pub residual_m: f64,
    /// Formal 1σ of its rotation, worst direction (degrees).
    pub sigma_deg: f64,
    /// Formal 1σ of its centre, worst direction (m).
    pub sigma_m: f64,
    /// Its floor under the solved pose; `None` when it saw no floor.
    pub floor: Option<SolvedFloor>,
}

/// A camera's floor placed by its solved pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolvedFloor {
    /// Height of the floor below the camera centre (m, world y).
    pub height: f64,
    /// Its tilt from +Y (degrees).
    pub tilt_deg: f64,
    /// Its unit normal (world).
    pub normal: DVec3,
}

/// The outcome of [`solve_rig`].
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// Per rig camera, in rig order.
    pub cameras: Vec<CameraSolution>,
    /// Solved centre of every position used (world, m).
    pub centres: BTreeMap<usize, DVec3>,
    /// Gauss-Newton iterations over all solves.
    pub iterations: usize,
    /// RMS over every detection used of the distance between the detected
    /// and the solved centre (m).
    pub residual_m: f64,
    /// The gauge used; with the floor, how many cameras' floors set it.
    pub gauge: Gauge,
    /// Floors that set the floor gauge.
    pub floors_used: usize,
}

impl Solution {
    /// The refusal reasons, one per refused camera.
    pub fn refusals(&self) -> Vec<String> {
        self.cameras
            .iter()
            .filter_map(|c| c.refusal.clone())
            .collect()
    }
}

struct Whitened {
    obs: Observation,
    /// Σ⁻¹.
    info: DMat3,
    /// L⁻¹ of Σ = LLᵀ.
    l_inv: DMat3,
}

fn whiten(obs: &Observation, model_sigma: f64) -> Option<Whitened> {
    let s = obs.covariance + DMat3::IDENTITY * (model_sigma * model_sigma);
    // Cholesky of the 3×3 SPD matrix (column-major glam, symmetric).
    let a = s.to_cols_array_2d();
    let l00 = a[0][0].sqrt();
    if !(l00.is_finite() && l00 > 0.0) {
        return None;
    }
    let l10 = a[0][1] / l00;
    let l20 = a[0][2] / l00;
    let d11 = a[1][1] - l10 * l10;
    if !(d11.is_finite() && d11 > 0.0) {
        return None;
    }
    let l11 = d11.sqrt();
    let l21 = (a[1][2] - l20 * l10) / l11;
    let d22 = a[2][2] - l20 * l20 - l21 * l21;
    if !(d22.is_finite() && d22 > 0.0) {
        return None;
    }
    let l22 = d22.sqrt();
    let l = DMat3::from_cols(
        DVec3::new(l00, l10, l20),
        DVec3::new(0.0, l11, l21),
        DVec3::new(0.0, 0.0, l22),
    );
    let l_inv = l.inverse();
    Some(Whitened {
        obs: *obs,
        info: l_inv.transpose() * l_inv,
        l_inv,
    })
}

fn skew(v: DVec3) -> DMat3 {
    DMat3::from_cols(
        DVec3::new(0.0, v.z, -v.y),
        DVec3::new(-v.z, 0.0, v.x),
        DVec3::new(v.y, -v.x, 0.0),
    )
}

fn exp_so3(w: DVec3) -> DMat3 {
    let angle = w.length();
    if angle < 1e-15 {
        DMat3::IDENTITY + skew(w)
    } else {
        DMat3::from_axis_angle(w / angle, angle)
    }
}

/// Re-orthonormalises a rotation (polar decomposition by a few Newton steps).
fn orthonormal(r: DMat3) -> DMat3 {
    let mut r = r;
    for _ in 0..3 {
        r = (r + r.inverse().transpose()) * 0.5;
    }
    r
}

/// The state the Gauss-Newton iterates on.
struct State {
    poses: Vec<RigidTransform>,
    centres: BTreeMap<usize, DVec3>,
}

/// Solves every camera's pose (module docs). `rig` gives the cameras (in its
/// order), the input poses and the floor height; `floors` the floor each
/// camera found. Refused cameras keep their input pose and are listed with
/// their reason. Errors only on an impossible gauge (a gauge camera that is
/// not in the rig, or the floor gauge when no solved camera saw the floor).
pub fn solve_rig(
    rig: &Rig,
    observations: &[Observation],
    floors: &BTreeMap<u16, FloorObservation>,
    options: &SolveOptions,
) -> Result<Solution, TargetError> {
    let ids = rig.camera_ids();
    let inputs: Vec<RigidTransform> = rig
        .cameras
        .iter()
        .map(|c| c.camera_to_world())
        .collect::<Result<_, _>>()?;
    if let Gauge::Camera(g) = options.gauge
        && !ids.contains(&g)
    {
        return Err(TargetError::BadOption {
            field: "--fixed",
            value: g.to_string(),
            expected: "a camera id of the rig",
        });
    }
    let index_of: BTreeMap<u16, usize> = ids.iter().enumerate().map(|(i, &id)| (id, i)).collect();
    let mut refusal: Vec<Option<String>> = vec![None; ids.len()];
    let mut rejected = vec![0usize; ids.len()];
    let mut active: Vec<Whitened> = observations
        .iter()
        .filter(|o| index_of.contains_key(&o.camera))
        .filter_map(|o| whiten(o, options.model_sigma_m))
        .collect();
    // Per position, the detections that agree (input rig).
    let mut by_position: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for (i, w) in active.iter().enumerate() {
        by_position.entry(w.obs.position).or_default().push(i);
    }
    let mut keep = vec![true; active.len()];
    for members in by_position.values() {
        let placed: Vec<DVec3> = members
            .iter()
            .map(|&i| inputs[index_of[&active[i].obs.camera]].apply_point_f64(active[i].obs.centre))
            .collect();
        for (&i, agrees) in members.iter().zip(consensus(&placed, options.consensus_m)) {
            if !agrees {
                keep[i] = false;
                rejected[index_of[&active[i].obs.camera]] += 1;
            }
        }
    }
    let mut flags = keep.into_iter();
    active.retain(|_| flags.next().unwrap_or(false));

    // Cameras are refused until the set is stable: refusing one can leave a
    // position seen by a single camera, which then counts for nobody.
    loop {
        let usable = |k: usize, r: &[Option<String>]| r[k].is_none();
        let mut seen: BTreeMap<usize, BTreeSet<usize>> = BTreeMap::new();
        for w in &active {
            let k = index_of[&w.obs.camera];
            if usable(k, &refusal) {
                seen.entry(w.obs.position).or_default().insert(k);
            }
        }
        let shared: BTreeSet<usize> = seen
            .iter()
            .filter(|(_, cams)| cams.len() >= 2)
            .map(|(&j, _)| j)
            .collect();
        let mut changed = false;
        for (k, &id) in ids.iter().enumerate() {
            if !usable(k, &refusal) {
                continue;
            }
            let mine: Vec<DVec3> = active
                .iter()
                .filter(|w| w.obs.camera == id && shared.contains(&w.obs.position))
                .map(|w| w.obs.centre)
                .collect();
            let why = if mine.is_empty() {
                Some(format!(
                    "camera {id}: saw the ball at no position another camera saw too; hold the ball where camera {id} and its neighbours both see it"
                ))
            } else if mine.len() < options.min_positions {
                Some(format!(
                    "camera {id}: saw the ball together with another camera at {} position(s); need at least {}, spread over its view",
                    mine.len(),
                    options.min_positions
                ))
            } else {
                let spread = second_spread(&mine);
                (spread < options.min_spread_m).then(|| {
                    format!(
                        "camera {id}: its {} positions lie along a line (spread {:.0} mm across it, need {:.0} mm): it could turn about that line; add positions at other heights and sides of its view",
                        mine.len(),
                        spread * 1e3,
                        options.min_spread_m * 1e3
                    )
                })
            };
            if let Some(why) = why {
                refusal[k] = Some(why);
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    // Connectivity to the gauge camera through shared positions.
    let counts = |refusal: &[Option<String>]| {
        let mut n = vec![0usize; ids.len()];
        for w in &active {
            let k = index_of[&w.obs.camera];
            if refusal[k].is_none() {
                n[k] += 1;
            }
        }
        n
    };
    let gauge_index = match options.gauge {
        Gauge::Camera(g) => index_of[&g],
        Gauge::Floor => {
            let n = counts(&refusal);
            (0..ids.len())
                .max_by_key(|&k| (n[k], std::cmp::Reverse(k)))
                .unwrap_or(0)
        }
    };
    if let Some(why) = &refusal[gauge_index]
        && matches!(options.gauge, Gauge::Camera(_))
    {
        let why = why.clone();
        for (k, r) in refusal.iter_mut().enumerate() {
            if r.is_none() && k != gauge_index {
                *r = Some(format!(
                    "camera {}: not solved: the gauge camera {} is refused",
                    ids[k], ids[gauge_index]
                ));
            }
        }
        refusal[gauge_index] = Some(why);
    }
    let linked = linked_to(gauge_index, &active, &index_of, &refusal, ids.len());
    for (k, r) in refusal.iter_mut().enumerate() {
        if r.is_none() && !linked[k] {
            *r = Some(format!(
                "camera {}: shares no chain of positions with camera {} (the others' group): hold the ball where camera {} and a camera of the other group both see it",
                ids[k], ids[gauge_index], ids[k]
            ));
        }
    }
    active.retain(|w| refusal[index_of[&w.obs.camera]].is_none());
    // Positions seen by ≥ 2 solved cameras.
    let mut per_position: BTreeMap<usize, usize> = BTreeMap::new();
    for w in &active {
        *per_position.entry(w.obs.position).or_default() += 1;
    }
    active.retain(|w| per_position[&w.obs.position] >= 2);

    let mut state = State {
        poses: inputs.clone(),
        centres: BTreeMap::new(),
    };
    let mut iterations = 0;
    let mut sigma = vec![(0.0, 0.0); ids.len()];
    let solvable = refusal[gauge_index].is_none() && !active.is_empty();
    if solvable {
        init_centres(&mut state, &active, &index_of);
        for _round in 0..4 {
            let (its, cov) = gauss_newton(&mut state, &active, &index_of, gauge_index, options);
            iterations += its;
            sigma = cov;
            let before = active.len();
            let mut dropped = Vec::new();
            active.retain(|w| {
                let k = index_of[&w.obs.camera];
                let keep = whitened_norm(&state, w, k) <= options.reject_sigmas;
                if !keep {
                    dropped.push(k);
                }
                keep
            });
            for k in dropped {
                rejected[k] += 1;
            }
            if active.len() == before {
                break;
            }
            let mut per_position: BTreeMap<usize, usize> = BTreeMap::new();
            for w in &active {
                *per_position.entry(w.obs.position).or_default() += 1;
            }
            active.retain(|w| per_position[&w.obs.position] >= 2);
            state
                .centres
                .retain(|j, _| per_position.get(j).is_some_and(|&n| n >= 2));
        }
    }

    // The gauge.
    let mut floors_used = 0;
    if solvable && options.gauge == Gauge::Floor {
        let solved: Vec<usize> = (0..ids.len()).filter(|&k| refusal[k].is_none()).collect();
        // (world normal, weight, camera index): the weight is one over the
        // depth variance where the camera sees its floor.
        let planes: Vec<(DVec3, f64, usize)> = solved
            .iter()
            .filter_map(|&k| floors.get(&ids[k]).map(|f| (k, f)))
            .map(|(k, f)| {
                let (n, _) = f.in_world(&state.poses[k]);
                let noise = RangeNoise::of_camera(&rig.cameras[k]);
                (n, 1.0 / noise.depth_variance(f.median_depth_m, 0.0), k)
            })
            .collect();
        if planes.is_empty() {
            return Err(TargetError::BadOption {
                field: "gauge",
                value: "floor".into(),
                expected: "a camera that sees the floor (none of the solved cameras found it): fix the gauge with one camera instead (--fixed ID)",
            });
        }
        floors_used = planes.len();
        let mean_n = planes
            .iter()
            .fold(DVec3::ZERO, |s, (n, w, _)| s + *n * *w)
            .normalize_or(DVec3::Y);
        let tilt = rotation_between(mean_n, DVec3::Y);
        let g1 = RigidTransform::new(tilt, DVec3::ZERO);
        apply_motion(&mut state, &g1);
        let (sum_wh, sum_w) = planes.iter().fold((0.0, 0.0), |(sh, sw), &(_, w, k)| {
            let h = floors[&ids[k]].height_and_tilt(&state.poses[k]).0;
            (sh + w * h, sw + w)
        });
        let mean_h = sum_wh / sum_w;
        let g2 = RigidTransform::new(DMat3::IDENTITY, DVec3::Y * (rig.floor.height - mean_h));
        apply_motion(&mut state, &g2);
        let pairs: Vec<(DVec3, DVec3)> = solved
            .iter()
            .map(|&k| (state.poses[k].translation, inputs[k].translation))
            .collect();
        let g3 = yaw_and_shift(&pairs);
        apply_motion(&mut state, &g3);
    }

    // Per camera residuals and report.
    let mut sum_sq = vec![0.0; ids.len()];
    let mut n_obs = vec![0usize; ids.len()];
    let mut positions: Vec<BTreeSet<usize>> = vec![BTreeSet::new(); ids.len()];
    for w in &active {
        let k = index_of[&w.obs.camera];
        if let Some(&x) = state.centres.get(&w.obs.position) {
            let predicted = state.poses[k].apply_point_f64(w.obs.centre);
            sum_sq[k] += (predicted - x).length_squared();
            n_obs[k] += 1;
            positions[k].insert(w.obs.position);
        }
    }
    let total_sq: f64 = sum_sq.iter().sum();
    let total_n: usize = n_obs.iter().sum();
    let mut cameras = Vec::with_capacity(ids.len());
    for (k, &id) in ids.iter().enumerate() {
        let mut why = refusal[k].clone();
        let pose = if why.is_none() && solvable {
            state.poses[k]
        } else {
            inputs[k]
        };
        if why.is_none() && !solvable {
            why = Some(format!(
                "camera {id}: not solved: no camera pair saw the ball together"
            ));
        }
        if why.is_none() {
            let (angle, dist) = inputs[k].difference(&pose);
            if angle.to_degrees() > options.max_correction_deg || dist > options.max_correction_m {
                why = Some(format!(
                    "camera {id}: the correction is {:.1}° / {:.0} mm (at most {:.0}° / {:.0} mm): not a drift but another booth's rig file or a remounted camera; put its pose roughly right in the rig file first",
                    angle.to_degrees(),
                    dist * 1e3,
                    options.max_correction_deg,
                    options.max_correction_m * 1e3
                ));
            }
        }
        cameras.push(CameraSolution {
            camera: id,
            camera_to_world: if why.is_none() { pose } else { inputs[k] },
            gauge: why.is_none() && k == gauge_index && matches!(options.gauge, Gauge::Camera(_)),
            positions: positions[k].len(),
            rejected: rejected[k],
            residual_m: if n_obs[k] > 0 {
                (sum_sq[k] / n_obs[k] as f64).sqrt()
            } else {
                0.0
            },
            sigma_deg: sigma[k].0,
            sigma_m: sigma[k].1,
            floor: floors
                .get(&id)
                .map(|f| {
                    let (height, tilt_deg) = f.height_and_tilt(&pose);
                    SolvedFloor {
                        height,
                        tilt_deg,
                        normal: f.in_world(&pose).0,
                    }
                })
                .filter(|f| f.height.is_finite() && f.tilt_deg.is_finite()),
            refusal: why,
        });
    }
    Ok(Solution {
        cameras,
        centres: state.centres,
        iterations,
        residual_m: if total_n > 0 {
            (total_sq / total_n as f64).sqrt()
        } else {
            0.0
        },
        gauge: options.gauge,
        floors_used,
    })
}

/// Which of `points` belong to their largest group: the point with most
/// others within `radius` is the group's seed; its members are the points
/// within `radius` of the members' mean (the first of equal seeds wins).
pub fn consensus(points: &[DVec3], radius: f64) -> Vec<bool> {
    let near = |a: DVec3| {
        points
            .iter()
            .filter(|b| (a - **b).length() <= radius)
            .count()
    };
    let Some(seed) = (0..points.len()).max_by_key(|&i| (near(points[i]), std::cmp::Reverse(i)))
    else {
        return Vec::new();
    };
    let members: Vec<DVec3> = points
        .iter()
        .copied()
        .filter(|p| (*p - points[seed]).length() <= radius)
        .collect();
    let mean = members.iter().fold(DVec3::ZERO, |s, p| s + *p) / members.len().max(1) as f64;
    points
        .iter()
        .map(|p| (*p - mean).length() <= radius)
        .collect()
}

/// Standard deviation of `points` along their second principal direction (m).
fn second_spread(points: &[DVec3]) -> f64 {
    let n = points.len() as f64;
    let mean = points.iter().fold(DVec3::ZERO, |s, p| s + *p) / n;
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    for p in points {
        let d = *p - mean;
        let d = nalgebra::Vector3::new(d.x, d.y, d.z);
        m += d * d.transpose() / n;
    }
    let mut ev: Vec<f64> = SymmetricEigen::new(m).eigenvalues.iter().copied().collect();
    ev.sort_by(|a, b| b.total_cmp(a));
    ev.get(1).copied().unwrap_or(0.0).max(0.0).sqrt()
}

/// Which cameras reach `start` through positions both see.
fn linked_to(
    start: usize,
    active: &[Whitened],
    index_of: &BTreeMap<u16, usize>,
    refusal: &[Option<String>],
    n: usize,
) -> Vec<bool> {
    let mut by_position: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for w in active {
        let k = index_of[&w.obs.camera];
        if refusal[k].is_none() {
            by_position.entry(w.obs.position).or_default().push(k);
        }
    }
    let mut linked = vec![false; n];
    if refusal.get(start).is_some_and(|r| r.is_some()) {
        return linked;
    }
    linked[start] = true;
    loop {
        let mut grew = false;
        for cams in by_position.values() {
            if cams.iter().any(|&k| linked[k]) {
                for &k in cams {
                    if !linked[k] {
                        linked[k] = true;
                        grew = true;
                    }
                }
            }
        }
        if !grew {
            return linked;
        }
    }
}

fn init_centres(state: &mut State, active: &[Whitened], index_of: &BTreeMap<u16, usize>) {
    let mut sums: BTreeMap<usize, (DVec3, f64)> = BTreeMap::new();
    for w in active {
        let k = index_of[&w.obs.camera];
        let x = state.poses[k].apply_point_f64(w.obs.centre);
        let e = sums.entry(w.obs.position).or_insert((DVec3::ZERO, 0.0));
        e.0 += x;
        e.1 += 1.0;
    }
    state.centres = sums.into_iter().map(|(j, (s, n))| (j, s / n)).collect();
}

fn residual(state: &State, w: &Whitened, k: usize) -> Option<DVec3> {
    let x = *state.centres.get(&w.obs.position)?;
    let pose = &state.poses[k];
    Some(pose.rotation.transpose() * (x - pose.translation) - w.obs.centre)
}

fn whitened_norm(state: &State, w: &Whitened, k: usize) -> f64 {
    residual(state, w, k).map_or(f64::INFINITY, |r| (w.l_inv * r).length())
}

fn cost(state: &State, active: &[Whitened], index_of: &BTreeMap<u16, usize>, k_huber: f64) -> f64 {
    active
        .iter()
        .map(|w| {
            let e = whitened_norm(state, w, index_of[&w.obs.camera]);
            if e <= k_huber {
                0.5 * e * e
            } else {
                k_huber * (e - 0.5 * k_huber)
            }
        })
        .sum()
}

/// Levenberg-Marquardt iterations (module docs); returns the iterations and
/// per camera the formal (1σ deg, 1σ m).
fn gauss_newton(
    state: &mut State,
    active: &[Whitened],
    index_of: &BTreeMap<u16, usize>,
    gauge: usize,
    options: &SolveOptions,
) -> (usize, Vec<(f64, f64)>) {
    let n_cams = state.poses.len();
    // Unknown layout: cameras (but the gauge) 6 each, then positions 3 each.
    let mut cam_slot = vec![None; n_cams];
    let mut next = 0;
    for (k, slot) in cam_slot.iter_mut().enumerate() {
        let has = active.iter().any(|w| index_of[&w.obs.camera] == k);
        if k != gauge && has {
            *slot = Some(next);
            next += 6;
        }
    }
    let pos_slot: BTreeMap<usize, usize> = state
        .centres
        .keys()
        .enumerate()
        .map(|(i, &j)| (j, next + 3 * i))
        .collect();
    let n = next + 3 * pos_slot.len();
    let mut lambda = 1e-3;
    let mut its = 0;
    let mut current = cost(state, active, index_of, options.huber_k);
    let mut last_h = None;
    for _ in 0..options.max_iterations {
        its += 1;
        let mut h = DMatrix::<f64>::zeros(n, n);
        let mut g = DVector::<f64>::zeros(n);
        for w in active {
            let k = index_of[&w.obs.camera];
            let Some(r) = residual(state, w, k) else {
                continue;
            };
            let e = (w.l_inv * r).length();
            let psi = if e <= options.huber_k {
                1.0
            } else {
                options.huber_k / e
            };
            let pose = &state.poses[k];
            let rt = pose.rotation.transpose();
            let x = state.centres[&w.obs.position];
            // Jacobian blocks (3×3 each): ω, τ, X.
            let j_w = rt * skew(x - pose.translation);
            let j_t = -rt;
            let j_x = rt;
            let mut blocks: Vec<(usize, DMat3)> = Vec::with_capacity(3);
            if let Some(s) = cam_slot[k] {
                blocks.push((s, j_w));
                blocks.push((s + 3, j_t));
            }
            blocks.push((pos_slot[&w.obs.position], j_x));
            let wr = w.info * r * psi;
            for &(a, ja) in &blocks {
                let ga = ja.transpose() * wr;
                for i in 0..3 {
                    g[a + i] += ga[i];
                }
                for &(b, jb) in &blocks {
                    let hab = ja.transpose() * w.info * jb * psi;
                    for i in 0..3 {
                        for jj in 0..3 {
                            h[(a + i, b + jj)] += hab.col(jj)[i];
                        }
                    }
                }
            }
        }
        last_h = Some(h.clone());
        let mut accepted = false;
        for _ in 0..8 {
            let mut damped = h.clone();
            for i in 0..n {
                damped[(i, i)] += lambda * h[(i, i)].max(1e-12);
            }
            let Some(chol) = damped.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let delta = chol.solve(&(-&g));
            let mut trial = State {
                poses: state.poses.clone(),
                centres: state.centres.clone(),
            };
            for (k, slot) in cam_slot.iter().enumerate() {
                if let Some(s) = *slot {
                    let w = DVec3::new(delta[s], delta[s + 1], delta[s + 2]);
                    let t = DVec3::new(delta[s + 3], delta[s + 4], delta[s + 5]);
                    let p = trial.poses[k];
                    trial.poses[k] = RigidTransform::new(
                        orthonormal(exp_so3(w) * p.rotation),
                        p.translation + t,
                    );
                }
            }
            for (j, &s) in &pos_slot {
                if let Some(x) = trial.centres.get_mut(j) {
                    *x += DVec3::new(delta[s], delta[s + 1], delta[s + 2]);
                }
            }
            let c = cost(&trial, active, index_of, options.huber_k);
            if c <= current {
                let step = delta.amax();
                *state = trial;
                let gain = current - c;
                current = c;
                lambda = (lambda * 0.3).max(1e-9);
                accepted = true;
                if step < 1e-10 || gain <= 1e-14 * (1.0 + current) {
                    return (
                        its,
                        sigmas(last_h.as_ref(), &cam_slot, state, active, index_of),
                    );
                }
                break;
            }
            lambda *= 10.0;
        }
        if !accepted {
            break;
        }
    }
    (
        its,
        sigmas(last_h.as_ref(), &cam_slot, state, active, index_of),
    )
}

/// Per camera the worst-direction 1σ of rotation (deg) and centre (m).
fn sigmas(
    h: Option<&DMatrix<f64>>,
    cam_slot: &[Option<usize>],
    state: &State,
    active: &[Whitened],
    index_of: &BTreeMap<u16, usize>,
) -> Vec<(f64, f64)> {
    let mut out = vec![(0.0, 0.0); cam_slot.len()];
    let Some(h) = h else {
        return out;
    };
    let n = h.nrows();
    let m = 3 * active.len();
    if m <= n {
        return out;
    }
    let chi2: f64 = active
        .iter()
        .map(|w| {
            let e = whitened_norm(state, w, index_of[&w.obs.camera]);
            e * e
        })
        .sum();
    let s2 = chi2 / (m - n) as f64;
    let Some(inv) = h.clone().cholesky().map(|c| c.inverse()) else {
        return out;
    };
    for (k, slot) in cam_slot.iter().enumerate() {
        if let Some(s) = *slot {
            let worst = |off: usize| {
                let b = inv.view((s + off, s + off), (3, 3)).into_owned();
                let b = nalgebra::Matrix3::from_iterator(b.iter().copied());
                SymmetricEigen::new(b)
                    .eigenvalues
                    .iter()
                    .fold(0.0f64, |a, &v| a.max(v))
                    .max(0.0)
                    * s2
            };
            out[k] = (worst(0).sqrt().to_degrees(), worst(3).sqrt());
        }
    }
    out
}

/// The smallest rotation taking unit `a` to unit `b`.
fn rotation_between(a: DVec3, b: DVec3) -> DMat3 {
    let axis = a.cross(b);
    let s = axis.length();
    let c = a.dot(b).clamp(-1.0, 1.0);
    if s < 1e-15 {
        return DMat3::IDENTITY;
    }
    DMat3::from_axis_angle(axis / s, s.atan2(c))
}

/// Applies a world motion `g` to every pose and centre.
fn apply_motion(state: &mut State, g: &RigidTransform) {
    for p in &mut state.poses {
        *p = g.compose(p);
    }
    for x in state.centres.values_mut() {
        *x = g.apply_point_f64(*x);
    }
}

/// The turn about +Y and the shift in x, z that best map the first points of
/// `pairs` onto the second ones (least squares on the x, z components).
pub fn yaw_and_shift(pairs: &[(DVec3, DVec3)]) -> RigidTransform {
    if pairs.is_empty() {
        return RigidTransform::new(DMat3::IDENTITY, DVec3::ZERO);
    }
    let n = pairs.len() as f64;
    let flat = |v: DVec3| (v.x, v.z);
    let (mut ax, mut az, mut bx, mut bz) = (0.0, 0.0, 0.0, 0.0);
    for (a, b) in pairs {
        let (a, b) = (flat(*a), flat(*b));
        ax += a.0;
        az += a.1;
        bx += b.0;
        bz += b.1;
    }
    let (ax, az, bx, bz) = (ax / n, az / n, bx / n, bz / n);
    // Rotation about +Y by ψ maps (x, z) to (x cos ψ + z sin ψ, −x sin ψ + z cos ψ).
    let (mut dot, mut cross) = (0.0, 0.0);
    for (a, b) in pairs {
        let (p, q) = ((a.x - ax, a.z - az), (b.x - bx, b.z - bz));
        dot += p.0 * q.0 + p.1 * q.1;
        // q ≈ R p: the sin ψ coefficient is p.z·q.x − p.x·q.z.
        cross += p.1 * q.0 - p.0 * q.1;
    }
    let psi = cross.atan2(dot);
    let r = DMat3::from_rotation_y(psi);
    let a_mean = r * DVec3::new(ax, 0.0, az);
    RigidTransform::new(r, DVec3::new(bx - a_mean.x, 0.0, bz - a_mean.z))
}

#[cfg(test)]
mod tests;
