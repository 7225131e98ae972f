//! The booth's main job end to end: a recorded session (or a
//! merged cloud from elsewhere) → multi-view merge → model fit → detail
//! layer → body measurements → the output folder an operator and a
//! customer use.
//!
//! ```text
//! OUT/                       0700 (customer data)
//!   merged.ply               the merged cloud (world m, normals, camera ids)   [replay only]
//!   body.ply, body.obj       the fitted body with its detail layer in the scan pose (world m)
//!   body_canonical.ply/.obj  the same body in the canonical pose (measurements are taken here)
//!   body_model.ply           the model fit alone, scan pose (the detail layer's base)
//!   body_model_canonical.ply … and in the canonical pose
//!   body.glb                 glTF 2.0: canonical body, skeleton, inverse bind matrices, skin weights
//!   fit.json                 coefficients β (σ), pose, residuals of the model fit (mm), the detail layer, stages, timings, versions
//!   measurements.json/.csv   the measurement set (mm), docs/measurements.md
//!   preview.png              front / side / back of the detailed body, scan points coloured by distance
//!   body_refined.ply/.obj    with `--refine`: the fit refined by LARAP (scan pose, world m)
//!   body_refined_canonical.ply  … and in the canonical pose (unprojected features)
//!   report.html              the operator's / customer's page (crate::report), self-contained
//! ```
//!
//! `merged.ply` is written on its own thread while the fit runs, and the
//! preview is rendered on its own thread beside the measurements and the
//! mesh / GLB files (the preview's distances of every scan point are the
//! slowest output).
//!
//! Every file is written atomically (temporary name, fsync, rename). Units:
//! metres in the library and in the meshes; millimetres in `fit.json`'s
//! residuals and in the measurement files. Frames: the booth world (+Y up,
//! floor y = 0), the customer facing +Z nominally.

use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::{Value, json};

use crate::depth::ProcessOptions;
use crate::fit::detail::{Detail, DetailOptions, detail};
use crate::fit::refine::{RefineOptions, Refined, refine};
use crate::fit::{AttemptCause, FitModel, FitOptions, FitResult, fit_body_inspect};
use crate::geom::PointCloud;
use crate::io::obj::encode_obj;
use crate::io::ply::{PlyEncoding, encode_cloud_ply, encode_mesh_ply};
use crate::io::session::Session;
use crate::measure::Measurements;
use crate::model::Model;
use crate::quality::{QualityOptions, QualityReport, check_session_shot};
use crate::register::multiview::{MissingView, PartialMerge, merge_session_available};
use crate::register::{MergeReport, MultiviewOptions};
use crate::render::preview::{PreviewOptions, render_preview, write_preview_png};
use crate::report::CaptureSummary;

mod error;
mod files;
mod outputs;
mod rejected;
pub use error::ReplayError;
use files::{ensure_out, ms, write_file};
use outputs::measure_and_write;

/// Settings of a replay (default: shot 0, the rig's first camera fixed,
/// every stage's defaults, the detail layer on).
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// Which shot of the session.
    pub shot: usize,
    /// The camera held still by the merge (default: the rig's first).
    pub fixed: Option<u16>,
    /// Depth processing.
    pub process: ProcessOptions,
    /// Multi-view merge.
    pub merge: MultiviewOptions,
    /// The fit.
    pub fit: FitOptions,
    /// The preview image.
    pub preview: PreviewOptions,
    /// The capture quality gate's thresholds (replay only).
    pub quality: QualityOptions,
    /// The optional non-rigid refinement after the fit (`--refine`,
    /// [`crate::fit::refine`]): `Some` writes `body_refined.ply` / `.obj`
    /// and `body_refined_canonical.ply` beside the fitted body; the
    /// measurements are not taken on it (docs/fit.md "Refinement").
    pub refine: Option<RefineOptions>,
    /// The detail layer after the fit ([`crate::fit::detail`]): `Some`
    /// (the default) makes the body files and the measurements the
    /// customer's own surface and writes the model-only body beside them as
    /// `body_model.ply` / `body_model_canonical.ply`; `None` measures the
    /// model fit.
    pub detail: Option<DetailOptions>,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions {
            shot: 0,
            fixed: None,
            process: ProcessOptions::default(),
            merge: MultiviewOptions::default(),
            fit: FitOptions::default(),
            preview: PreviewOptions::default(),
            quality: QualityOptions::default(),
            refine: None,
            detail: Some(DetailOptions::default()),
        }
    }
}

/// Wall-clock time of each stage (ms).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Timings {
    /// Reading the session and merging the views (0 for a given cloud).
    pub merge_ms: f64,
    /// The model fit.
    pub fit_ms: f64,
    /// The optional refinement (0 without `--refine`).
    pub refine_ms: f64,
    /// The detail layer (0 without it).
    pub detail_ms: f64,
    /// The measurements (they run beside the preview).
    pub measure_ms: f64,
    /// Writing every output file (preview and GLB included): the wall time
    /// from the end of the fit (and the detail layer) to the last file, less
    /// `measure_ms`.
    pub outputs_ms: f64,
    /// Everything.
    pub total_ms: f64,
}

/// What a run produced.
#[derive(Debug, Clone)]
pub struct BodyReport {
    /// The fit (meshes, β, pose, residuals, stages).
    pub fit: FitResult,
    /// The refined body (`ReplayOptions::refine`).
    pub refined: Option<Refined>,
    /// The detailed body (`ReplayOptions::detail`); when present, the body
    /// files and the measurements are its.
    pub detail: Option<Detail>,
    /// The measurements on the canonical body.
    pub measurements: Measurements,
    /// The merge report (replay only).
    pub merge: Option<MergeReport>,
    /// Files written, in order.
    pub files: Vec<PathBuf>,
    /// Per-stage timings.
    pub timings: Timings,
    /// What the operator should look at (empty when all is well): missing
    /// cameras, the quality gate's `RETAKE:` lines, then the fit's warnings.
    pub warnings: Vec<String>,
    /// The capture quality gate's verdicts on the replayed shot (replay only;
    /// `None` for a given cloud or when the gate could not run).
    pub quality: Option<QualityReport>,
}

/// What replay learnt before the fit and passes on to the outputs: warnings
/// about the capture and the quality gate's report (module `quality`).
#[derive(Debug, Clone, Default)]
struct CaptureNotes {
    warnings: Vec<String>,
    quality: Option<QualityReport>,
    missing_cameras: Vec<MissingView>,
}

/// The model view the fit needs; errors unless `model` is a local-encoding
/// model.
pub fn fit_model(model: &Model) -> Result<FitModel<'_>, ReplayError> {
    let encoding = model.local().ok_or_else(|| ReplayError::Argument {
        field: "model",
        reason: format!(
            "the fit needs a local-encoding model, this one is `{}`",
            model.kind().name()
        ),
    })?;
    Ok(FitModel {
        encoding,
        pca: model.pca(),
        triangles: model.triangles(),
    })
}

/// Fits `model` to `cloud` (world m, with normals) and writes the outputs
/// into `out` (module docs). `source` describes the input in `fit.json`.
pub fn fit_to_outputs(
    model: &Model,
    cloud: &PointCloud,
    out: &Path,
    options: &ReplayOptions,
    source: Value,
) -> Result<BodyReport, ReplayError> {
    run(
        model,
        cloud,
        out,
        options,
        source,
        None,
        Instant::now(),
        0.0,
        None,
        CaptureNotes::default(),
    )
}

/// Replays shot `options.shot` of the session in `session_dir`: merge, fit,
/// measurements and every output (module docs) into `out`.
pub fn replay_session(
    session_dir: &Path,
    model: &Model,
    out: &Path,
    options: &ReplayOptions,
) -> Result<BodyReport, ReplayError> {
    let started = Instant::now();
    // The model first: a wrong model is reported before minutes of work.
    fit_model(model)?;
    let session = Session::open(session_dir)?;
    if options.shot >= session.shot_count() {
        return Err(ReplayError::Argument {
            field: "shot",
            reason: format!(
                "{}: shot {}: the session has {} shot(s)",
                session_dir.display(),
                options.shot,
                session.shot_count()
            ),
        });
    }
    let rig = &session.manifest().rig;
    // The fit centres its facings on the booth's front of the session's rig.
    let options = &ReplayOptions {
        fit: FitOptions {
            front_deg: rig.front_yaw_deg(),
            ..options.fit.clone()
        },
        ..options.clone()
    };
    let fixed = options
        .fixed
        .unwrap_or_else(|| rig.cameras.first().map_or(0, |c| c.id));
    let partial = merge_session_available(
        &session,
        options.shot,
        &options.process,
        &options.merge,
        fixed,
    )?;
    let mut notes = missing_camera_notes(&session, options.shot, &partial);
    quality_notes(&session, options, &partial, &mut notes);
    let merged = partial.output;
    let fixed = merged.report.fixed_camera;
    let merge_ms = ms(started);
    let source = json!({
        "session": session_dir.display().to_string(),
        "session_id": session.manifest().id,
        "shot": options.shot,
        "fixed_camera": fixed,
        "merged_points": merged.cloud.positions.len(),
    });
    ensure_out(out)?;
    let merged_file = out.join("merged.ply");
    // merged.ply is encoded and written (fsync included) on its own thread
    // while the fit runs; its error, if any, is reported first.
    let (merged_written, report) = std::thread::scope(|scope| {
        let merged_job = scope.spawn(|| -> Result<(), ReplayError> {
            write_file(
                &merged_file,
                &encode_cloud_ply(&merged.cloud, PlyEncoding::BinaryLittleEndian)?,
            )
        });
        let report = run(
            model,
            &merged.cloud,
            out,
            options,
            source,
            Some(merged.report.clone()),
            started,
            merge_ms,
            Some(CaptureSummary::from_manifest(
                session.manifest(),
                options.shot,
            )),
            notes,
        );
        let merged_written = merged_job.join().unwrap_or_else(|_| {
            Err(ReplayError::Argument {
                field: "merged.ply",
                reason: "the writing thread panicked".into(),
            })
        });
        (merged_written, report)
    });
    merged_written?;
    let mut report = report?;
    report.files.insert(0, merged_file);
    Ok(report)
}

/// The warnings of a shot merged without some cameras: one per camera left
/// out (no usable frame, or screened out with its likely cause), and one
/// when the fixed camera had to be replaced.
fn missing_camera_notes(session: &Session, shot: usize, partial: &PartialMerge) -> CaptureNotes {
    let total = session.manifest().rig.cameras.len();
    let used = total - partial.missing.len();
    let mut notes = CaptureNotes::default();
    for m in &partial.missing {
        notes.warnings.push(match &m.unusable {
            None => format!(
                "camera {} missing from shot {shot}: the fit uses {used} of {total} views; the region it sees is estimated ({})",
                m.camera, m.reason
            ),
            Some(_) => format!(
                "camera {}: {}; it was left out of shot {shot} and the fit uses {used} of {total} views (the region it sees is estimated)",
                m.camera, m.reason
            ),
        });
        notes.missing_cameras.push(m.clone());
    }
    if let Some(asked) = partial.fixed_replaced {
        notes.warnings.push(format!(
            "fixed camera {asked} missing from shot {shot}: camera {} was held still instead",
            partial.output.report.fixed_camera
        ));
    }
    notes
}

/// Runs the capture quality gate on the replayed shot (with the next shot,
/// or else the previous one, for "standing still") and adds its `RETAKE:`
/// lines to the warnings. A gate that cannot run is a warning, not an error.
fn quality_notes(
    session: &Session,
    options: &ReplayOptions,
    partial: &PartialMerge,
    notes: &mut CaptureNotes,
) {
    let shot = options.shot;
    let other = if shot + 1 < session.shot_count() {
        Some(shot + 1)
    } else {
        shot.checked_sub(1)
    };
    match check_session_shot(
        session,
        shot,
        other,
        &partial.output.cloud,
        &options.quality,
    ) {
        Ok(report) => {
            notes.warnings.extend(report.retake_lines());
            notes.quality = Some(report);
        }
        Err(e) => notes
            .warnings
            .push(format!("quality gate not run on shot {shot}: {e}")),
    }
}

#[allow(clippy::too_many_arguments)]
fn run(
    model: &Model,
    cloud: &PointCloud,
    out: &Path,
    options: &ReplayOptions,
    source: Value,
    merge: Option<MergeReport>,
    started: Instant,
    merge_ms: f64,
    capture: Option<CaptureSummary>,
    notes: CaptureNotes,
) -> Result<BodyReport, ReplayError> {
    let fm = fit_model(model)?;
    let t = Instant::now();
    // Start from (and hold the frozen bones at) the training data's mean
    // pose when the model carries one and the options name no other.
    let fit_options = match (&options.fit.start_rotations, model.mean_pose()) {
        (None, Some(mean)) => Cow::Owned(FitOptions {
            start_rotations: Some(mean),
            ..options.fit.clone()
        }),
        _ => Cow::Borrowed(&options.fit),
    };
    let fit = fit_body_inspect(&fm, cloud, &fit_options)?;
    if !fit.checks.passed {
        // A refused fit still shows what it found (rejected.rs).
        return Err(rejected::write_rejected(
            model,
            &fit,
            cloud,
            out,
            options,
            &source,
            &notes.warnings,
        ));
    }
    let fit_ms = ms(t);
    let t = Instant::now();
    let refined = match &options.refine {
        Some(o) => Some(refine(&fm, &fit.scan_mesh, cloud, o)?),
        None => None,
    };
    let refine_ms = if refined.is_some() { ms(t) } else { 0.0 };
    let t = Instant::now();
    // A detail layer that cannot run is no reason to lose the fit: the body
    // files and measurements fall back to the model fit, with a warning.
    let mut detail_warning = None;
    let detailed = match &options.detail {
        Some(o) => match detail(&fit.scan_mesh, &fit.canonical_mesh, cloud, o) {
            Ok(d) => Some(d),
            Err(e) => {
                detail_warning = Some(format!(
                    "the detail layer could not run ({e}): the body files and measurements are the model fit's"
                ));
                None
            }
        },
        None => None,
    };
    let detail_ms = if detailed.is_some() { ms(t) } else { 0.0 };
    // The body the files and the measurements are of: the detailed one when
    // the layer ran, else the model fit.
    let (body_scan, body_canonical) = match &detailed {
        Some(d) => (&d.scan_mesh, &d.canonical_mesh),
        None => (&fit.scan_mesh, &fit.canonical_mesh),
    };
    let t = Instant::now();
    ensure_out(out)?;
    // The preview (the slowest output: every scan point's distance to the
    // body) is rendered on its own thread beside the measurements and the
    // mesh files; `files` keeps the sequential order.
    let preview = out.join("preview.png");
    let (written, preview_written) = std::thread::scope(|scope| {
        let preview_job = scope.spawn(|| -> Result<(), ReplayError> {
            let image = render_preview(body_scan, Some(cloud), &options.preview)?;
            write_preview_png(&preview, &image)?;
            Ok(())
        });
        let written = measure_and_write(model, body_scan, body_canonical, out);
        let preview_written = preview_job.join().unwrap_or_else(|_| {
            Err(ReplayError::Argument {
                field: "preview",
                reason: "the preview thread panicked".into(),
            })
        });
        (written, preview_written)
    });
    let (measurements, mut files, measure_ms) = written?;
    preview_written?;
    files.push(preview);
    if detailed.is_some() {
        for (name, mesh) in [
            ("body_model.ply", &fit.scan_mesh),
            ("body_model_canonical.ply", &fit.canonical_mesh),
        ] {
            let path = out.join(name);
            write_file(
                &path,
                &encode_mesh_ply(mesh, PlyEncoding::BinaryLittleEndian)?,
            )?;
            files.push(path);
        }
    }
    if let Some(r) = &refined {
        for (name, bytes) in [
            (
                "body_refined.ply",
                encode_mesh_ply(&r.scan_mesh, PlyEncoding::BinaryLittleEndian)?,
            ),
            ("body_refined.obj", encode_obj(&r.scan_mesh).into_bytes()),
            (
                "body_refined_canonical.ply",
                encode_mesh_ply(&r.canonical_mesh, PlyEncoding::BinaryLittleEndian)?,
            ),
        ] {
            let path = out.join(name);
            write_file(&path, &bytes)?;
            files.push(path);
        }
    }
    let mut warnings = notes.warnings;
    warnings.extend(self::warnings(&fit, options.fit.front_deg));
    warnings.extend(detail_warning);
    let mut timings = Timings {
        merge_ms,
        fit_ms,
        refine_ms,
        detail_ms,
        measure_ms,
        outputs_ms: (ms(t) - measure_ms).max(0.0),
        total_ms: 0.0,
    };
    timings.total_ms = ms(started);
    let mut fit_json = fit_json(model, &fit, &source, &timings, &warnings);
    if let (Value::Object(map), Some(r)) = (&mut fit_json, &refined) {
        map.insert(
            "refinement".into(),
            json!({
                "method": "LARAP with the fitted body as the template (docs/fit.md, Refinement)",
                "moved_mean_mm": r.moved_mean * 1e3,
                "moved_max_mm": r.moved_max * 1e3,
                "iterations": r.iterations,
                "termination": r.termination,
                "time_ms": r.time_ms,
            }),
        );
    }
    if let Value::Object(map) = &mut fit_json {
        map.insert(
            "detail".into(),
            match &detailed {
                Some(d) => json!({
                    "method": "normal displacement solved against the scan both ways, membrane + bending smoothness (docs/fit.md, The detail layer)",
                    "body_files": "body.ply/.obj/.glb and body_canonical.* are the detailed body; body_model*.ply the model fit",
                    "stats": d.stats,
                }),
                None => Value::Null,
            },
        );
    }
    add_capture_notes(
        &mut fit_json,
        notes.quality.as_ref(),
        &notes.missing_cameras,
    );
    let path = out.join("fit.json");
    let text = serde_json::to_vec_pretty(&fit_json).map_err(|e| ReplayError::Io {
        path: path.clone(),
        source: std::io::Error::other(e),
    })?;
    write_file(&path, &text)?;
    files.push(path);
    let report = ReportParts {
        model,
        fit: &fit,
        measurements: &measurements,
        merge: merge.as_ref(),
        timings: &timings,
        warnings: &warnings,
        source: &source,
        capture,
        quality: notes.quality.as_ref(),
    };
    let preview = out.join("preview.png");
    files.push(write_report(out, &preview, &options.preview, report)?);
    Ok(BodyReport {
        fit,
        refined,
        detail: detailed,
        measurements,
        merge,
        files,
        timings,
        warnings,
        quality: notes.quality,
    })
}

/// fit.json's `quality` block (the gate's report, `null` for a given cloud)
/// `missing_cameras` (ids of the cameras the merge went without) and
/// `cameras_left_out` (each of them with the reason, and the screen's cause
/// for a camera found implausible).
fn add_capture_notes(
    fit_json: &mut Value,
    quality: Option<&QualityReport>,
    missing: &[MissingView],
) {
    if let Value::Object(map) = fit_json {
        map.insert(
            "quality".into(),
            quality
                .and_then(|q| serde_json::to_value(q).ok())
                .unwrap_or(Value::Null),
        );
        let ids: Vec<u16> = missing.iter().map(|m| m.camera).collect();
        map.insert("missing_cameras".into(), json!(ids));
        map.insert("cameras_left_out".into(), json!(missing));
    }
}

/// Thresholds of the operator warnings: fewer than this fraction of the
/// scan within the inlier distance of the fit.
pub const WARN_INLIER_FRACTION: f64 = 0.85;
/// 95th percentile of model → scan distance above this (m): part of the
/// body has no data or the fit missed it.
pub const WARN_MODEL_TO_SCAN_P95: f64 = 0.025;

/// A kept facing further than this from the booth's front (degrees) is a
/// customer standing the wrong way round, and said so.
pub const WARN_FACING_DEG: f64 = 90.0;

fn warnings(fit: &FitResult, front_deg: f64) -> Vec<String> {
    let mut w = Vec::new();
    let r = &fit.residuals;
    if r.inlier_fraction < WARN_INLIER_FRACTION {
        w.push(format!(
            "only {:.0} % of the scan lies within {:.0} mm of the fitted body: check the capture (arms, loose clothing, a second person)",
            100.0 * r.inlier_fraction,
            1e3 * r.inlier_threshold
        ));
    }
    let facing = crate::fit::wrap_deg(fit.facing_deg - front_deg);
    if facing.abs() > WARN_FACING_DEG {
        w.push(format!(
            "the customer stood with the back to the booth's front (the fit kept the facing {facing:.0}° from it): the body was fitted that way round; ask them to face the front next time"
        ));
    }
    if let Some(kept) = fit.attempts.iter().find(|a| a.kept) {
        let first = fit.attempts.first();
        match kept.cause {
            AttemptCause::First => {}
            AttemptCause::FailedCheck => w.push(format!(
                "the first fit failed its self-check ({}): the fit from facing {:.0}° passed and was kept",
                first.map_or(String::new(), |a| a.failed.join(", ")),
                crate::fit::wrap_deg(kept.facing_deg)
            )),
            AttemptCause::RivalFacing => w.push(format!(
                "the scan's feet did not show which way the customer faced: fits facing {:.0}° and {:.0}° were compared and the closer kept ({:.0}°)",
                first.map_or(f64::NAN, |a| crate::fit::wrap_deg(a.facing_deg)),
                crate::fit::wrap_deg(kept.facing_deg),
                crate::fit::wrap_deg(kept.facing_deg)
            )),
        }
    }
    if r.model_to_scan_p95 > WARN_MODEL_TO_SCAN_P95 {
        w.push(format!(
            "5 % of the body is more than {:.0} mm from any scan point: a region was not seen (a camera blocked or missing?)",
            1e3 * r.model_to_scan_p95
        ));
    }
    w
}

fn fit_json(
    model: &Model,
    fit: &FitResult,
    source: &Value,
    timings: &Timings,
    warnings: &[String],
) -> Value {
    let r = &fit.residuals;
    let meta = model.metadata();
    json!({
        "format": "scanbooth-fit",
        "format_version": 1,
        "software_version": env!("CARGO_PKG_VERSION"),
        "model": {
            "encoding": model.kind().name(),
            "instances": meta.instances,
            "components": model.pca().n_components(),
            "build_date": meta.build_date,
            "source": meta.source,
        },
        "input": source,
        "verdict": if fit.checks.passed { "accepted" } else { "rejected" },
        "checks": fit.checks,
        "attempts": fit.attempts,
        "facing_deg": fit.facing_deg,
        "facing": {
            "trials_deg_score": fit.facing_scores,
            "feet": fit.facing_evidence,
        },
        "start_beta_std": fit.start_beta,
        "limb_search": fit.limb_search,
        "limb_second_look": fit.limb_second_look,
        "runs": fit.runs,
        "beta_std": fit.beta,
        "pose": {
            "root_head_m": [fit.pose.root_head.x, fit.pose.root_head.y, fit.pose.root_head.z],
            "local_rotations_xyzw": fit.pose.local_rotations.iter()
                .map(|q| [q.x, q.y, q.z, q.w]).collect::<Vec<_>>(),
        },
        "residuals_mm": {
            "scan_points": r.scan_points,
            "scan_to_model_mean": 1e3 * r.scan_to_model_mean,
            "scan_to_model_median": 1e3 * r.scan_to_model_median,
            "scan_to_model_p95": 1e3 * r.scan_to_model_p95,
            "inlier_fraction": r.inlier_fraction,
            "inlier_threshold": 1e3 * r.inlier_threshold,
            "model_to_scan_mean": 1e3 * r.model_to_scan_mean,
            "model_to_scan_median": 1e3 * r.model_to_scan_median,
            "model_to_scan_p95": 1e3 * r.model_to_scan_p95,
        },
        "stages": fit.stages,
        "termination": fit.termination,
        "timings_ms": timings,
        "warnings": warnings,
    })
}

/// The fit's self-check as report.html lists it.
fn fit_report_checks(checks: &crate::fit::check::FitChecks) -> Vec<crate::report::ReportCheck> {
    use crate::fit::check::CheckVerdict;
    use crate::report::{CheckState, ReportCheck};
    checks
        .checks
        .iter()
        .map(|c| ReportCheck {
            name: c.id.replace('_', " "),
            state: match c.verdict {
                CheckVerdict::Pass => CheckState::Passed,
                CheckVerdict::Fail => CheckState::Failed,
                CheckVerdict::NotChecked => CheckState::NotChecked,
            },
            message: c.message.clone(),
        })
        .collect()
}

/// The quality gate's verdicts as report.html lists them: passed, failed
/// (the message carries the retake advice) or not checked (the message is
/// the reason); a check that did not run is never listed as passed.
fn report_checks(quality: Option<&QualityReport>) -> Vec<crate::report::ReportCheck> {
    use crate::quality::Verdict;
    use crate::report::{CheckState, ReportCheck};
    quality
        .map(|q| {
            q.checks
                .iter()
                .map(|c| ReportCheck {
                    name: c.id.title().to_string(),
                    state: match c.verdict {
                        Verdict::Pass => CheckState::Passed,
                        Verdict::Fail => CheckState::Failed,
                        Verdict::NotChecked => CheckState::NotChecked,
                    },
                    message: match (&c.verdict, &c.retake) {
                        (Verdict::Fail, Some(retake)) => format!("{} — {retake}", c.message),
                        _ => c.message.clone(),
                    },
                })
                .collect()
        })
        .unwrap_or_default()
}

/// What `report.html` is made of, gathered at the end of [`run`].
struct ReportParts<'a> {
    model: &'a Model,
    fit: &'a FitResult,
    measurements: &'a Measurements,
    merge: Option<&'a MergeReport>,
    timings: &'a Timings,
    warnings: &'a [String],
    source: &'a Value,
    capture: Option<CaptureSummary>,
    quality: Option<&'a QualityReport>,
}

/// Writes `report.html` into `out` (atomically), the preview PNG at
/// `preview` inlined; returns its path.
fn write_report(
    out: &Path,
    preview: &Path,
    preview_options: &PreviewOptions,
    parts: ReportParts<'_>,
) -> Result<PathBuf, ReplayError> {
    use crate::report::{ModelSummary, REPORT_FILE, ReportInput, StageTime, render_report_html};
    let png = std::fs::read(preview).map_err(|source| ReplayError::Io {
        path: preview.to_path_buf(),
        source,
    })?;
    let field = |k: &str| parts.source.get(k).and_then(Value::as_str);
    let input = match (field("session"), field("cloud")) {
        (Some(dir), _) => format!(
            "session {dir}, shot {}",
            parts.capture.as_ref().map_or(0, |c| c.shot)
        ),
        (None, Some(cloud)) => format!("cloud {cloud}"),
        (None, None) => parts.source.to_string(),
    };
    let t = parts.timings;
    let mut processing = Vec::new();
    if parts.merge.is_some() {
        processing.push(("reading and merging the views", t.merge_ms));
    }
    processing.push(("model fit", t.fit_ms));
    if t.detail_ms > 0.0 {
        processing.push(("detail layer", t.detail_ms));
    }
    processing.extend([
        ("measurements", t.measure_ms),
        ("writing the outputs", t.outputs_ms),
        ("total", t.total_ms),
    ]);
    let html = render_report_html(&ReportInput {
        session_id: parts
            .capture
            .as_ref()
            .map(|c| c.session_id.clone())
            .or_else(|| field("session_id").map(str::to_string)),
        input,
        generated_utc: crate::io::session::now_rfc3339_utc(),
        software_version: env!("CARGO_PKG_VERSION").to_string(),
        model: ModelSummary::of(parts.model),
        measurements: parts.measurements,
        residuals: &parts.fit.residuals,
        preview_png: Some(&png),
        distance_range_m: preview_options.max_distance_m,
        processing: processing
            .into_iter()
            .map(|(stage, ms)| StageTime {
                stage: stage.to_string(),
                ms,
            })
            .collect(),
        capture: parts.capture,
        merge: parts.merge,
        warnings: parts.warnings.to_vec(),
        checks: report_checks(parts.quality),
        fit_checks: fit_report_checks(&parts.fit.checks),
    });
    let path = out.join(REPORT_FILE);
    write_file(&path, html.as_bytes())?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quality::{Check, CheckId, Verdict};
    use crate::report::CheckState;

    /// A gate report with one check in each state.
    fn every_state() -> QualityReport {
        let check = |id, verdict, message: &str, retake: Option<&str>| Check {
            id,
            verdict,
            message: message.into(),
            retake: retake.map(str::to_string),
            figures: Vec::new(),
        };
        QualityReport::from_checks(
            vec![
                check(
                    CheckId::BodyInView,
                    Verdict::Pass,
                    "head and feet seen",
                    None,
                ),
                check(
                    CheckId::ArmsAway,
                    Verdict::Fail,
                    "the left arm touches the torso",
                    Some("ask the customer to hold the arms away"),
                ),
                check(
                    CheckId::StandingStill,
                    Verdict::NotChecked,
                    "only one shot: stillness needs two consecutive shots",
                    None,
                ),
            ],
            Vec::new(),
        )
    }

    #[test]
    fn fit_json_says_passed_failed_and_not_checked_per_check() {
        let mut fit_json = json!({});
        let lens_cap = MissingView {
            camera: 3,
            reason: "its image holds no depth".into(),
            unusable: Some(crate::register::multiview::Unusable::NoDepth { depth_share: 0.0 }),
        };
        add_capture_notes(&mut fit_json, Some(&every_state()), &[lens_cap]);
        let q = &fit_json["quality"];
        let verdicts: Vec<&str> = q["checks"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["verdict"].as_str().unwrap())
            .collect();
        assert_eq!(verdicts, ["pass", "fail", "not_checked"]);
        assert_eq!(
            q["checks"][2]["message"],
            "only one shot: stillness needs two consecutive shots"
        );
        assert_eq!(q["checks"][2]["retake"], Value::Null);
        assert_eq!(q["passed"], false);
        assert_eq!(q["not_checked"], json!(["standing_still"]));
        assert_eq!(fit_json["missing_cameras"], json!([3]));
        assert_eq!(
            fit_json["cameras_left_out"],
            json!([{"camera": 3, "reason": "its image holds no depth",
                    "unusable": {"cause": "no_depth", "depth_share": 0.0}}])
        );
        // A cloud from elsewhere: no gate, `null`.
        let mut cloud = json!({});
        add_capture_notes(&mut cloud, None, &[]);
        assert_eq!(cloud["quality"], Value::Null);
    }

    #[test]
    fn report_html_checks_keep_each_state_and_say_why() {
        let checks = report_checks(Some(&every_state()));
        let states: Vec<CheckState> = checks.iter().map(|c| c.state).collect();
        assert_eq!(
            states,
            [
                CheckState::Passed,
                CheckState::Failed,
                CheckState::NotChecked
            ]
        );
        assert_eq!(checks[0].name, "whole body in view");
        assert_eq!(
            checks[1].message,
            "the left arm touches the torso — ask the customer to hold the arms away"
        );
        assert_eq!(
            checks[2].message,
            "only one shot: stillness needs two consecutive shots"
        );
        assert!(report_checks(None).is_empty());
    }
}
