//! What the fit returns: the result, the reports of its stages, runs, limb
//! search and tries.

use super::options::StageKind;
use crate::fit::check::FitChecks;
use crate::fit::evidence::FeetEvidence;
use crate::fit::stats::ResidualStats;
use crate::geom::TriMesh;
use crate::model::instance::InstancePose;
use serde::Serialize;

/// One of the fit's concurrent runs after the first stage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RunReport {
    /// The pose stage's Tukey scale.
    pub kernel_scale: f64,
    /// Whether it started from the limb search's result.
    pub limb_searched: bool,
    /// Its score ([`FitOptions::run_score`]).
    pub score: f64,
}

/// Why a stage (or the fit) stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The step fell below the tolerance: the result is a local minimum.
    Converged,
    /// No damping reduced the energy with the current pairs: a local
    /// minimum for them; the result is usable.
    Stalled,
    /// The iteration budget ran out; the result is the last accepted state
    /// (usable, maybe not fully converged).
    MaxIterations,
    /// Too few pairs to continue (fewer than the unknowns); the state is the
    /// last one with enough.
    TooFewPairs,
}

/// What one stage did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageReport {
    /// What it freed.
    pub kind: StageKind,
    /// Outer iterations run.
    pub iterations: usize,
    /// Why it stopped.
    pub termination: Termination,
    /// Total energy after its last accepted step (data + priors).
    pub energy: f64,
    /// Pairs of its last iteration (model → scan, scan → model).
    pub pairs: (usize, usize),
    /// The factor its shape weights were multiplied by
    /// ([`FitOptions::shape_prior_points_ref`]; 1 when not scaled).
    pub shape_prior_scale: f64,
    /// Wall time (ms).
    pub time_ms: f64,
}

/// The fit's result.
#[derive(Debug, Clone)]
pub struct FitResult {
    /// Shape coefficients (standard deviations), [`FitOptions::components`].
    pub beta: Vec<f64>,
    /// The pose (local rotations, root head world m).
    pub pose: InstancePose,
    /// The facing the start kept (degrees about +Y).
    pub facing_deg: f64,
    /// Facing scores tried `(degrees, score)`.
    pub facing_scores: Vec<(f64, f64)>,
    /// What the feet said about the facing (with [`FitOptions::facing_evidence`]).
    pub facing_evidence: Option<FeetEvidence>,
    /// The shape the fit started from (β, standard deviations).
    pub start_beta: Vec<f64>,
    /// What the limb search chose ([`FitOptions::limb_search`]).
    pub limb_search: Vec<LimbChoice>,
    /// What the second look chose, when it moved a limb and the last stage
    /// ran again ([`FitOptions::limb_second_look`]); empty otherwise.
    pub limb_second_look: Vec<LimbChoice>,
    /// Fitted body in the scan pose (world m, model triangles).
    pub scan_mesh: TriMesh,
    /// Fitted body in the canonical pose (body positions, m).
    pub canonical_mesh: TriMesh,
    /// Residual statistics of the scan-pose mesh against the scan.
    pub residuals: ResidualStats,
    /// The plausibility self-check of this fit ([`crate::fit::check`]).
    pub checks: FitChecks,
    /// Every fit run for this result, the kept one marked (the first, and
    /// the retries from other facings: [`facing`]); empty from
    /// [`fit_body_from`].
    pub attempts: Vec<Attempt>,
    /// Per stage of the kept facing (and kept pose-stage kernel).
    pub stages: Vec<StageReport>,
    /// Pose-stage kernel scales tried `(scale, model → scan mean m)`, the
    /// kept one lowest ([`FitOptions::pose_kernel_alternatives`]).
    pub pose_kernel_scores: Vec<(f64, f64)>,
    /// Every concurrent run, in the order tried: its kernel scale, its start
    /// and its score ([`FitOptions::run_score`]); the kept one scores lowest.
    pub runs: Vec<RunReport>,
    /// Why the last stage stopped.
    pub termination: Termination,
    /// Initialisation and facing trials (ms).
    pub init_ms: f64,
    /// Residual statistics (ms).
    pub stats_ms: f64,
    /// Everything (ms).
    pub total_ms: f64,
}

/// What the search chose for one limb.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LimbChoice {
    /// `left arm`, `right arm`, `left leg`, `right leg`.
    pub limb: &'static str,
    /// Abduction added at the root bone (degrees).
    pub abduction_deg: f64,
    /// Flexion added at the root bone (degrees).
    pub flexion_deg: f64,
    /// Hinge bend added at the middle bone (degrees).
    pub bend_deg: f64,
    /// The whole limb's restricted score before the search (m²).
    pub score_before: f64,
    /// After.
    pub score_after: f64,
    /// Candidates scored.
    pub candidates: usize,
}

/// Why a fit was run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AttemptCause {
    /// The first fit, from the facing trials.
    First,
    /// Every fit before it failed a check.
    FailedCheck,
    /// The feet gave no facing and this start scored as well as the kept.
    RivalFacing,
}

/// One fit [`crate::fit::fit_body`] ran.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Attempt {
    /// Where it started (degrees about +Y from the booth's front).
    pub facing_deg: f64,
    /// Why it ran.
    pub cause: AttemptCause,
    /// Its [`fit_score`] (m).
    pub score: f64,
    /// The checks it failed (ids).
    pub failed: Vec<&'static str>,
    /// Whether it is the fit returned.
    pub kept: bool,
    /// Its wall time (ms).
    pub time_ms: f64,
    /// Its facing trial's score at its start facing (the short first stage:
    /// the quantity of [`FitResult::facing_scores`]).
    pub trial_score: Option<f64>,
}

/// How well a fit matches its scan, both ways: scan → model mean plus
/// model → scan mean (m). Compares fits of one scan from different starts.
pub fn fit_score(fit: &FitResult) -> f64 {
    fit.residuals.scan_to_model_mean + fit.residuals.model_to_scan_mean
}
