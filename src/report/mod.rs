//! `report.html`: the one page an operator shows and hands to the customer
//! after a replay or a fit. Self-contained: the images are
//! inlined as base64 `data:` URIs, the CSS is inline, there is no script and
//! no URL to fetch (a Content-Security-Policy of `default-src 'none'` says
//! so to the browser too).
//!
//! Sections, top to bottom: the header (session id, capture and report
//! dates, software and model versions), warnings (highlighted), the quality
//! checks, the measurements table (mm and cm, with ISO 8559-1 names), the
//! front/side/back renders with the fit-quality legend (the preview's own
//! colour map and range, [`legend`]), the fit quality (scan → body distances,
//! inliers), and the capture and processing timings.
//!
//! - [`page`]: [`render_report_html`], the page itself;
//! - [`capture`]: [`CaptureSummary`], what the session manifest says about
//!   the capture;
//! - [`legend`]: the colour legend as a CSS gradient with tick labels;
//! - [`escape`]: HTML escaping of every string that comes from data;
//! - [`base64`]: the `data:` URIs.
//!
//! Units: the library's metres become millimetres (and centimetres for the
//! customer) only here, in the text of the page.

pub mod base64;
pub mod capture;
pub mod escape;
pub mod legend;
pub mod page;

pub use capture::CaptureSummary;
pub use page::render_report_html;

use crate::fit::ResidualStats;
use crate::measure::Measurements;
use crate::model::Model;
use crate::register::MergeReport;

/// File name of the report in an output folder.
pub const REPORT_FILE: &str = "report.html";

/// One quality check of the capture (the quality gate's verdicts are
/// plugged in here): its name, its state, and the message for the operator
/// (the retake instruction when it failed, the reason when it was not run).
#[derive(Debug, Clone, PartialEq)]
pub struct ReportCheck {
    /// Short name of the check (`whole body in view`).
    pub name: String,
    /// Passed, failed, or not checked.
    pub state: CheckState,
    /// What the operator should know or do.
    pub message: String,
}

/// What the page says of a check: the page marks only a check that ran and
/// passed as passed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CheckState {
    /// It ran and passed: a green "✔ passed".
    Passed,
    /// It ran and failed: a red "✘ failed", the row highlighted.
    Failed,
    /// It could not run (e.g. stillness with one shot): a grey "– not
    /// checked", its message the reason.
    NotChecked,
}

/// The model's identity as the report shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelSummary {
    /// The encoding (`local`).
    pub encoding: String,
    /// Principal components kept.
    pub components: usize,
    /// Training instances.
    pub instances: usize,
    /// When the model was built (as stored in the model).
    pub build_date: String,
    /// Where the training data came from (as stored in the model).
    pub source: String,
}

impl ModelSummary {
    /// The summary of `model` (its metadata and PCA size).
    pub fn of(model: &Model) -> ModelSummary {
        let meta = model.metadata();
        ModelSummary {
            encoding: model.kind().name().to_string(),
            components: model.pca().n_components(),
            instances: meta.instances,
            build_date: meta.build_date.clone(),
            source: meta.source.clone(),
        }
    }
}

/// One timed stage (wall clock, ms).
#[derive(Debug, Clone, PartialEq)]
pub struct StageTime {
    /// The stage (`merge`, `fit`, …).
    pub stage: String,
    /// Wall-clock time (ms).
    pub ms: f64,
}

/// Everything the report shows. Strings are plain text: the page escapes
/// them.
#[derive(Debug, Clone)]
pub struct ReportInput<'a> {
    /// The session (customer) id, or `None` for a fit of a cloud.
    pub session_id: Option<String>,
    /// What was processed (`session DIR, shot N` or `cloud FILE`).
    pub input: String,
    /// When the report was made, RFC 3339 UTC.
    pub generated_utc: String,
    /// Version of the scanbooth software that made it.
    pub software_version: String,
    /// The body model used.
    pub model: ModelSummary,
    /// The measurements on the canonical body (m; shown in mm and cm).
    pub measurements: &'a Measurements,
    /// Scan ↔ body distance statistics of the fit (m; shown in mm).
    pub residuals: &'a ResidualStats,
    /// The preview PNG (front, side, back; scan points coloured by distance
    /// to the body), inlined; `None` shows a note instead.
    pub preview_png: Option<&'a [u8]>,
    /// The distance at the red end of the preview's colour map (m): the
    /// legend's range ([`crate::render::PreviewOptions::max_distance_m`]).
    pub distance_range_m: f32,
    /// Processing timings, in order.
    pub processing: Vec<StageTime>,
    /// The capture, when the input was a session.
    pub capture: Option<CaptureSummary>,
    /// The multi-view merge, when the input was a session.
    pub merge: Option<&'a MergeReport>,
    /// What the operator should look at (highlighted; empty when all is
    /// well).
    pub warnings: Vec<String>,
    /// The capture quality checks (empty when none were run).
    pub checks: Vec<ReportCheck>,
    /// The fit's self-check (`crate::fit::check`; empty: none shown).
    pub fit_checks: Vec<ReportCheck>,
}
