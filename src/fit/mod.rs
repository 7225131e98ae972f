//! Model-based fitting (paper §4.2, DESIGN.md §5 "Model fit"): the
//! statistical body model fitted to a merged booth cloud, jointly in pose and
//! shape. `docs/fit.md` has the math and the measured figures.
//!
//! Unknowns γ = [global rigid (root head + root rotation), per-bone local
//! rotations α, shape coefficients β (standard deviations)]. Minimised:
//! robust point-to-plane (+ a little point-to-point) residuals of
//! correspondences refreshed ICP-style in both directions
//! ([`correspond`]), `λ_β Σ β²`, and a pose prior with joint limits
//! ([`prior`]); Levenberg-Marquardt ([`lm`]) with analytic Jacobians
//! ([`jacobian`]); a schedule rigid → pose → pose + shape with annealed
//! prior weights and distances, started from the booth frame in the four
//! facings about +Y ([`schedule`]); residual statistics of the result
//! ([`stats`]).
//!
//! Frames and units: the scan, the fitted scan-pose mesh and the pose are in
//! the booth world (m, +Y up, floor y = 0, the customer nominally facing
//! +Z); the canonical mesh is the model's canonical pose (root head at the
//! template's). Angles in radians unless a name says `_deg`.

pub mod check;
pub mod correspond;
pub mod detail;
pub mod error;
pub mod evidence;
pub mod jacobian;
pub mod lm;
pub mod prior;
pub mod refine;
pub mod schedule;
pub mod stats;

pub use error::FitError;
pub use prior::{JointLimits, PriorWeights};
pub use schedule::{
    Attempt, AttemptCause, FitOptions, FitResult, LimbChoice, StageKind, StageOptions, StageReport,
    Termination, fit_body, fit_body_from, fit_body_inspect, fit_score, wrap_deg,
};
pub use stats::ResidualStats;

use crate::model::local::LocalEncoding;
use crate::model::pca::Pca;

/// The model the fit uses: a view of a local encoding, the PCA over its
/// features (β in standard deviations) and the body triangles (indices into
/// the body vertices).
#[derive(Debug, Clone, Copy)]
pub struct FitModel<'a> {
    /// The local skeletal encoding (skeleton embedding, skin weights, bone
    /// offsets carried or regressed).
    pub encoding: &'a LocalEncoding,
    /// PCA over the encoding's features.
    pub pca: &'a Pca,
    /// Body triangles (template topology).
    pub triangles: &'a [[u32; 3]],
}
