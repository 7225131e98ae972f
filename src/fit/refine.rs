//! Optional non-rigid refinement after the model fit (`--refine`).
//!
//! The fitted body is the template of a LARAP registration
//! ([`crate::register::larap`], paper §2.1) onto the same scan: the
//! lattice-based as-rigid-as-possible energy `γ E_reg` measures the
//! deformation *relative to the fitted body*, so the fitted model acts as
//! the prior, while the point-to-plane data term `E_cons` pulls the surface
//! onto detail the model's components cannot express (clothing folds, a
//! belly's exact contour). The schedule starts at a moderate stiffness and
//! short correspondence distances, because the fit has already aligned the
//! body (see [`RefineOptions::default`]).
//!
//! The refined scan-pose body goes back through the local encoding
//! *without* the PCA projection (encode → decode, an exact round trip for
//! the local encoding, `tests/encodings.rs`), so its canonical-pose body
//! keeps the detail too.
//!
//! Frames and units: booth world, metres, like the fit ([`super`]).

use super::FitModel;
use crate::error::{Classify, ErrorClass};
use crate::geom::{PointCloud, TriMesh};
use crate::model::encoding::{Encoding, EncodingError, PoseTarget};
use crate::register::larap::{LarapError, LarapOptions, LarapSolver, Stage};
use std::time::Instant;

/// Why a refinement failed.
#[derive(Debug, thiserror::Error)]
pub enum RefineError {
    /// The LARAP registration failed (options, template, target or solve).
    #[error("refinement: {0}")]
    Larap(#[from] LarapError),
    /// The refined body could not be brought into the canonical pose.
    #[error("refinement, canonical pose: {0}")]
    Encoding(#[from] EncodingError),
    /// The fitted mesh does not have the model's topology.
    #[error(
        "refinement input `fitted.positions`: {found} vertices, expected the model's {expected}"
    )]
    Topology {
        /// The model's body vertex count.
        expected: usize,
        /// What the fitted mesh has.
        found: usize,
    },
}

impl Classify for RefineError {
    fn class(&self) -> ErrorClass {
        match self {
            RefineError::Larap(e) => e.class(),
            RefineError::Encoding(e) => e.class(),
            RefineError::Topology { .. } => ErrorClass::BadInput,
        }
    }
}

/// Options of [`refine`].
#[derive(Debug, Clone, PartialEq)]
pub struct RefineOptions {
    /// The LARAP registration of the fitted body onto the scan.
    pub larap: LarapOptions,
}

impl Default for RefineOptions {
    /// LARAP's defaults (lattice, point-to-plane, normal pruning) with a
    /// stiff schedule for an already aligned start: γ 100 → 25 → 5 with
    /// correspondences within 2 cm → 1.5 cm → 1 cm, five outer iterations
    /// each, and the scan → template correspondences on (so that where the
    /// scan has data the template has to reach it). Measured on the three
    /// person fixtures (docs/fit.md, "Refinement"): registration's own
    /// schedule (γ 10 → 0.1) and γ 2 → 0.1 move the surface 2-5 mm and make
    /// the low-resolution bodies worse; from γ 40 → 2 on, every fixture's
    /// per-vertex error drops.
    fn default() -> Self {
        let stage = |gamma: f64, d: f32| Stage {
            gamma,
            max_iterations: 5,
            max_distance_m: d,
        };
        RefineOptions {
            larap: LarapOptions {
                stages: vec![stage(100.0, 0.02), stage(25.0, 0.015), stage(5.0, 0.01)],
                reverse_correspondences: true,
                max_reverse_points: 20_000,
                ..LarapOptions::default()
            },
        }
    }
}

/// A refined body.
#[derive(Debug, Clone)]
pub struct Refined {
    /// The refined body in the scan pose (world m, model triangles).
    pub scan_mesh: TriMesh,
    /// The refined body in the canonical pose (its own features decoded at
    /// the canonical pose, no projection).
    pub canonical_mesh: TriMesh,
    /// How far the refinement moved the vertices from the fit (m): mean.
    pub moved_mean: f64,
    /// … and the largest move (m).
    pub moved_max: f64,
    /// Outer LARAP iterations run.
    pub iterations: usize,
    /// Why the registration stopped (LARAP's termination, as text).
    pub termination: String,
    /// Wall time (ms).
    pub time_ms: f64,
}

/// Refines the fitted scan-pose body `fitted` (the model's topology) onto
/// `scan` (world m, with normals) with LARAP, the fitted body as the
/// template (module docs), and brings the result into the canonical pose
/// through `model`'s local encoding.
pub fn refine(
    model: &FitModel<'_>,
    fitted: &TriMesh,
    scan: &PointCloud,
    options: &RefineOptions,
) -> Result<Refined, RefineError> {
    let t0 = Instant::now();
    let expected = model.encoding.embedding().body_vertex_count();
    if fitted.positions.len() != expected {
        return Err(RefineError::Topology {
            expected,
            found: fitted.positions.len(),
        });
    }
    let mut solver = LarapSolver::new(fitted, options.larap.clone())?;
    let reg = solver.register(scan, None, &[])?;
    let (mut sum, mut max) = (0.0f64, 0.0f64);
    for (a, b) in reg.vertices.iter().zip(&fitted.positions) {
        let d = f64::from(a.distance(*b));
        sum += d;
        max = max.max(d);
    }
    let moved_mean = sum / reg.vertices.len().max(1) as f64;
    let encoded = model.encoding.encode(&reg.vertices)?;
    let canonical = model
        .encoding
        .decode(&encoded.features, PoseTarget::Canonical)?;
    Ok(Refined {
        scan_mesh: TriMesh::new(reg.vertices, fitted.triangles.clone()),
        canonical_mesh: TriMesh::new(canonical, fitted.triangles.clone()),
        moved_mean,
        moved_max: max,
        iterations: reg.iterations.len(),
        termination: format!("{:?}", reg.termination),
        time_ms: t0.elapsed().as_secs_f64() * 1e3,
    })
}
