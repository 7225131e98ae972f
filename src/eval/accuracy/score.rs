//! One replayed person scored against its ground truth.
//!
//! Every figure compares the replay's fitted body with the truth the session
//! was rendered from (same template topology, so vertex `i` of one is vertex
//! `i` of the other):
//!
//! - **per vertex, scan pose**: `|v_i − t_i|` between the fitted body in the
//!   scan pose (`body.ply`) and the posed truth, world frame; mean, p95, max;
//! - **surface, both ways**: the distance of every fitted vertex to the
//!   truth's surface (closest point on its triangles) and of every truth vertex
//!   to the fitted surface; mean and p95 each. Unlike the per-vertex figure it
//!   does not count sliding along the surface;
//! - **canonical shape**: the fitted canonical body (`body_canonical.ply`)
//!   against the truth brought into the same canonical pose by the model's
//!   own skeleton (the truth encoded with the model's local encoding and
//!   decoded canonical: the shape a perfect fit would give), after the best
//!   rigid alignment of the two (closed-form, [`crate::geom::align`]); mean,
//!   p95. Against the truth's MakeHuman rest body too (`canonical_vs_rest`),
//!   which adds the difference between that rest posture and the model's
//!   canonical posture;
//! - **measurements**: the replay's measurement set against the same
//!   definitions taken on the truth's canonical body
//!   ([`crate::measure::accuracy`]), each against its ISO 20685-1 allowance;
//! - **stature** error (the `stature` measurement's difference);
//! - **facing** error: the turn about the vertical of the best rigid motion
//!   taking the truth's trunk vertices onto the fitted body's (scan pose), in
//!   degrees (−180…180]; a fit back to front reads about 180;
//! - a **flip**: facing error above [`FLIP_FACING_DEG`] or per-vertex mean above
//!   [`FLIP_VERTEX_MM`];
//! - the **detail layer** against its base: the figures above are of the
//!   replay's body files (the detailed body when the layer ran); the model fit
//!   alone is scored too (`model_vertex`, `model_canonical`,
//!   `model_measurements`), with the covered vertices' distance to the
//!   truth's surface and the share of vertices more than 1 mm worse than the
//!   model fit's.
//!
//! Units: millimetres and degrees in the score (the field names say so).

use crate::fit::Attempt;
use crate::fit::check::FitChecks;
use crate::geom::TriMesh;
use crate::geom::align::rigid_fit;
use crate::measure::accuracy::compare;
use crate::measure::{Measurements, measure_body};
use crate::model::encoding::{Encoding, PoseTarget};
use crate::model::local::LocalEncoding;
use crate::render::distance::SurfaceDistance;
use crate::replay::{BodyReport, Timings};
use crate::synth::evaluation::EvalPerson;
use glam::{DVec3, Vec3};
use serde::Serialize;

/// A facing error above this (degrees) is a flip.
pub const FLIP_FACING_DEG: f64 = 45.0;
/// A per-vertex mean above this (mm) is a flip.
pub const FLIP_VERTEX_MM: f64 = 100.0;
/// A vertex of the detailed body within this distance of a scan point (m)
/// counts as covered by the scan (`covered_to_truth_surface`): the detail
/// layer's own default.
pub fn covered_m() -> f32 {
    crate::fit::detail::DetailOptions::default().covered_m
}

/// Mean, 95th percentile and maximum of a set of distances (mm).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Spread {
    /// Mean (mm).
    pub mean_mm: f64,
    /// 95th percentile (mm, nearest rank).
    pub p95_mm: f64,
    /// Largest (mm).
    pub max_mm: f64,
}

impl Spread {
    /// The spread of `distances_m` (metres in, millimetres out); zeros for an
    /// empty set.
    pub fn of(distances_m: &[f64]) -> Spread {
        if distances_m.is_empty() {
            return Spread::default();
        }
        let mut d: Vec<f64> = distances_m.iter().map(|x| x * 1e3).collect();
        d.sort_by(f64::total_cmp);
        let mean_mm = d.iter().sum::<f64>() / d.len() as f64;
        Spread {
            mean_mm,
            p95_mm: percentile_sorted(&d, 0.95),
            max_mm: d[d.len() - 1],
        }
    }
}

/// The `q` quantile of sorted values by nearest rank (`q` in [0, 1]).
pub fn percentile_sorted(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let k = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[k - 1]
}

/// One measurement of one person against the truth.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MeasurementScore {
    /// Measurement id (`waist_girth`).
    pub id: &'static str,
    /// On the truth's canonical body (mm).
    pub truth_mm: f64,
    /// On the fitted canonical body (mm).
    pub fitted_mm: f64,
    /// fitted − truth (mm).
    pub error_mm: f64,
    /// ISO 20685-1 maximum allowable error (mm).
    pub allowance_mm: f64,
    /// |error| ≤ allowance.
    pub within: bool,
}

/// What the fit achieved on one person (absent when the replay failed).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitScore {
    /// Fitted body vs truth, vertex by vertex, scan pose.
    pub vertex: Spread,
    /// Fitted vertices to the truth's surface.
    pub fit_to_truth_surface: Spread,
    /// Truth vertices to the fitted surface.
    pub truth_to_fit_surface: Spread,
    /// The fitted canonical body against the truth brought into the same
    /// canonical pose by the model's skeleton (encoded with the model's local
    /// encoding, decoded canonical), after rigid alignment: the shape error
    /// alone.
    pub canonical: Spread,
    /// The fitted canonical body against the truth's own rest body
    /// (MakeHuman's rest pose), after rigid alignment: shape plus the
    /// difference between the person's rest posture and the model's
    /// canonical posture.
    pub canonical_vs_rest: Spread,
    /// Fitted − true stature (mm).
    pub stature_error_mm: f64,
    /// Turn about the vertical of the fit against the truth (degrees).
    pub facing_error_deg: f64,
    /// The facing the fit kept (degrees, of its trial facings).
    pub fit_facing_deg: f64,
    /// A flip ([`FLIP_FACING_DEG`], [`FLIP_VERTEX_MM`]).
    pub flip: bool,
    /// Every measurement, against the truth's rest body.
    pub measurements: Vec<MeasurementScore>,
    /// How many measurements are within their allowance.
    pub within: usize,
    /// Every measurement against the truth in the model's canonical pose
    /// (the reference of [`FitScore::canonical`]).
    pub measurements_model_canonical: Vec<MeasurementScore>,
    /// The model fit alone (the detail layer's base), vertex by vertex,
    /// scan pose; the same as `vertex` when the replay ran no detail layer.
    pub model_vertex: Spread,
    /// The model fit's canonical body against the truth in the model's
    /// canonical pose (as `canonical`).
    pub model_canonical: Spread,
    /// The model fit's measurements against the truth's rest body.
    pub model_measurements: Vec<MeasurementScore>,
    /// The detailed vertices the scan covers (within [`covered_m`] of a scan
    /// point) to the truth's surface; zeros without a detail layer.
    pub covered_to_truth_surface: Spread,
    /// Share of vertices where the body is more than 1 mm further from the
    /// truth than the model fit's vertex (0 without a detail layer).
    pub worse_than_model_share: f64,
    /// The replay's stage timings (ms).
    pub timings: Timings,
    /// The replay's warnings.
    pub warnings: Vec<String>,
    /// The kept fit's self-check.
    pub checks: FitChecks,
    /// Every fit the replay ran (the first, the retries), the kept one
    /// marked.
    pub attempts: Vec<Attempt>,
}

/// How one replay ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Outcome {
    /// The replay wrote its outputs; the score.
    Fitted(Box<FitScore>),
    /// The replay failed: the exit code `scanbooth replay` would give (2 bad
    /// input, 1 runtime failure) and its message.
    Failed {
        /// 1 or 2.
        exit_code: u8,
        /// The error, as `scanbooth replay` prints it.
        message: String,
    },
}

/// One person of the benchmark.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PersonScore {
    /// Who (shape, free-form field, pose, stature, BMI).
    pub person: EvalPerson,
    /// Time to make the body and record its session (ms).
    pub synth_ms: f64,
    /// The replay's outcome and score.
    pub outcome: Outcome,
}

impl PersonScore {
    /// The fit's score, if the replay succeeded.
    pub fn fit(&self) -> Option<&FitScore> {
        match &self.outcome {
            Outcome::Fitted(f) => Some(f),
            Outcome::Failed { .. } => None,
        }
    }
}

/// Vertex-by-vertex distances (m) of two position lists of equal length.
fn vertex_distances(a: &[Vec3], b: &[Vec3]) -> Vec<f64> {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p.as_dvec3() - q.as_dvec3()).length())
        .collect()
}

/// Distances (m) of `points` to the surface of `mesh` (empty when the mesh
/// cannot be indexed).
fn surface_distances(mesh: &TriMesh, points: &[Vec3]) -> Vec<f64> {
    SurfaceDistance::new(mesh)
        .map(|s| s.distances(points).into_iter().map(f64::from).collect())
        .unwrap_or_default()
}

/// The turn about +Y (degrees, (−180, 180]) of the best rigid motion taking
/// `truth[i]` onto `fitted[i]` over the vertices `trunk`; NaN when no motion
/// can be fitted.
pub fn facing_error_deg(truth: &[Vec3], fitted: &[Vec3], trunk: &[usize]) -> f64 {
    let pick =
        |p: &[Vec3]| -> Vec<Vec3> { trunk.iter().filter_map(|&i| p.get(i).copied()).collect() };
    let Some(t) = rigid_fit(&pick(truth), &pick(fitted)) else {
        return f64::NAN;
    };
    let forward = t.rotation * DVec3::Z;
    forward.x.atan2(forward.z).to_degrees()
}

/// The truth's references of one person: its posed body, its rest body, its
/// body in the model's canonical pose, and the measurements of the last two.
#[derive(Debug, Clone)]
pub struct Truth<'t> {
    /// The posed body (the scan's truth).
    pub posed: &'t TriMesh,
    /// The rest body (MakeHuman's rest pose).
    pub rest: &'t TriMesh,
    /// The body in the model's canonical pose.
    pub model_canonical: TriMesh,
    /// Measurements of the rest body.
    pub rest_measurements: Measurements,
    /// Measurements of the model-canonical body.
    pub model_canonical_measurements: Measurements,
}

/// Vertex distances after the best rigid alignment of `fitted` onto `truth`.
fn aligned(fitted: &TriMesh, truth: &TriMesh) -> Spread {
    match rigid_fit(&fitted.positions, &truth.positions) {
        Some(t) => {
            let moved: Vec<Vec3> = fitted.positions.iter().map(|&p| t.apply_point(p)).collect();
            Spread::of(&vertex_distances(&moved, &truth.positions))
        }
        None => Spread::of(&vertex_distances(&fitted.positions, &truth.positions)),
    }
}

/// Every measurement of `measured` against `reference`.
fn measurement_scores(reference: &Measurements, measured: &Measurements) -> Vec<MeasurementScore> {
    compare(reference, measured)
        .map(|acc| {
            acc.rows
                .iter()
                .map(|r| MeasurementScore {
                    id: r.id,
                    truth_mm: r.reference_m * 1e3,
                    fitted_mm: r.measured_m * 1e3,
                    error_mm: r.diff_m * 1e3,
                    allowance_mm: r.max_allowable_error_m * 1e3,
                    within: r.within,
                })
                .collect()
        })
        .unwrap_or_default()
}

/// Scores a replay that produced `report` against `truth` (module docs).
/// `trunk` are the body vertices of the trunk (for the facing).
pub fn score_fit(report: &BodyReport, truth: &Truth<'_>, trunk: &[usize]) -> FitScore {
    let truth_posed = truth.posed;
    // The body of the replay's files: the detailed one when the layer ran.
    let (fitted, canonical_fit) = match &report.detail {
        Some(d) => (&d.scan_mesh, &d.canonical_mesh),
        None => (&report.fit.scan_mesh, &report.fit.canonical_mesh),
    };
    let vertex_errors = vertex_distances(&fitted.positions, &truth_posed.positions);
    let vertex = Spread::of(&vertex_errors);
    let to_truth = surface_distances(truth_posed, &fitted.positions);
    let fit_to_truth_surface = Spread::of(&to_truth);
    let truth_to_fit_surface = Spread::of(&surface_distances(fitted, &truth_posed.positions));
    let model_errors = vertex_distances(&report.fit.scan_mesh.positions, &truth_posed.positions);
    let model_vertex = Spread::of(&model_errors);
    let model_canonical = aligned(&report.fit.canonical_mesh, &truth.model_canonical);
    let model_measurements = match &report.detail {
        Some(_) => measure_body(&report.fit.canonical_mesh)
            .map(|m| measurement_scores(&truth.rest_measurements, &m))
            .unwrap_or_default(),
        None => measurement_scores(&truth.rest_measurements, &report.measurements),
    };
    let covered = covered_m();
    let covered: Vec<f64> = match &report.detail {
        Some(d) => to_truth
            .iter()
            .enumerate()
            .filter(|(i, _)| d.coverage_m.get(*i).is_some_and(|c| *c <= covered))
            .map(|(_, e)| *e)
            .collect(),
        None => Vec::new(),
    };
    let covered_to_truth_surface = Spread::of(&covered);
    let worse = vertex_errors
        .iter()
        .zip(&model_errors)
        .filter(|(d, m)| **d > **m + 1e-3)
        .count();
    let worse_than_model_share = worse as f64 / vertex_errors.len().max(1) as f64;
    let canonical = aligned(canonical_fit, &truth.model_canonical);
    let canonical_vs_rest = aligned(canonical_fit, truth.rest);
    let measurements = measurement_scores(&truth.rest_measurements, &report.measurements);
    let measurements_model_canonical =
        measurement_scores(&truth.model_canonical_measurements, &report.measurements);
    let stature_error_mm = measurements
        .iter()
        .find(|m| m.id == "stature")
        .map_or(f64::NAN, |m| m.error_mm);
    let facing = facing_error_deg(&truth_posed.positions, &fitted.positions, trunk);
    let flip = facing.is_nan() || facing.abs() > FLIP_FACING_DEG || vertex.mean_mm > FLIP_VERTEX_MM;
    FitScore {
        vertex,
        fit_to_truth_surface,
        truth_to_fit_surface,
        canonical,
        canonical_vs_rest,
        stature_error_mm,
        facing_error_deg: facing,
        fit_facing_deg: report.fit.facing_deg,
        flip,
        within: measurements.iter().filter(|m| m.within).count(),
        measurements,
        measurements_model_canonical,
        model_vertex,
        model_canonical,
        model_measurements,
        covered_to_truth_surface,
        worse_than_model_share,
        timings: report.timings.clone(),
        warnings: report.warnings.clone(),
        checks: report.fit.checks.clone(),
        attempts: report.fit.attempts.clone(),
    }
}

impl<'t> Truth<'t> {
    /// The references of a person whose posed body is `posed` and rest body
    /// `rest`, with `encoding` the model's local encoding (the skeleton that
    /// brings the truth into the model's canonical pose). Errors name what
    /// failed.
    pub fn new(
        posed: &'t TriMesh,
        rest: &'t TriMesh,
        encoding: &LocalEncoding,
    ) -> Result<Truth<'t>, String> {
        let encoded = encoding
            .encode(&posed.positions)
            .map_err(|e| e.to_string())?;
        let canonical = encoding
            .decode(&encoded.features, PoseTarget::Canonical)
            .map_err(|e| e.to_string())?;
        let model_canonical = TriMesh::new(canonical, rest.triangles.clone());
        Ok(Truth {
            posed,
            rest,
            rest_measurements: measure_body(rest).map_err(|e| format!("rest body: {e}"))?,
            model_canonical_measurements: measure_body(&model_canonical)
                .map_err(|e| format!("model-canonical body: {e}"))?,
            model_canonical,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::RigidTransform;

    #[test]
    fn spread_in_millimetres_with_nearest_rank_p95() {
        let d: Vec<f64> = (1..=100).map(|i| f64::from(i) * 1e-3).collect();
        let s = Spread::of(&d);
        assert!((s.mean_mm - 50.5).abs() < 1e-9);
        assert_eq!(s.p95_mm, 95.0);
        assert_eq!(s.max_mm, 100.0);
        assert_eq!(Spread::of(&[]), Spread::default());
    }

    #[test]
    fn facing_error_is_the_turn_about_the_vertical() {
        let trunk: Vec<Vec3> = (0..40)
            .map(|i| {
                let t = i as f32 * 0.7;
                Vec3::new(0.2 * t.sin(), 1.0 + 0.01 * i as f32, 0.12 * (1.7 * t).cos())
            })
            .collect();
        let idx: Vec<usize> = (0..trunk.len()).collect();
        for deg in [0.0f64, 30.0, -75.0, 180.0] {
            let t = RigidTransform::from_axis_angle(
                DVec3::Y,
                deg.to_radians(),
                DVec3::new(0.05, 0.0, -0.02),
            );
            let turned: Vec<Vec3> = trunk.iter().map(|&p| t.apply_point(p)).collect();
            let e = facing_error_deg(&trunk, &turned, &idx);
            let diff = (e - deg + 540.0).rem_euclid(360.0) - 180.0;
            assert!(diff.abs() < 1e-3, "{deg}: {e}");
        }
    }
}
