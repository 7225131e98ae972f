//! `scanbooth merge SESSION --out merged.ply`: process every camera's frame
//! of one shot and refine the recorded extrinsics jointly (multi-view
//! point-to-plane ICP), then write the merged cloud and a JSON report.

use super::{CliError, print_json};
use scanbooth::ErrorClass;
use scanbooth::depth::ProcessOptions;
use scanbooth::io::atomic::write_atomic;
use scanbooth::io::ply::{PlyEncoding, encode_cloud_ply};
use scanbooth::io::session::Session;
use scanbooth::register::{MergeReport, MultiviewOptions, merge_session};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

fn runtime(path: &Path, e: impl std::fmt::Display) -> CliError {
    CliError {
        error: anyhow::anyhow!("{}: {e}", path.display()),
        class: ErrorClass::Runtime,
    }
}

/// The report file written beside the cloud: `OUT` with extension `.json`.
fn report_path(out: &Path) -> PathBuf {
    out.with_extension("json")
}

pub fn run(
    session_dir: &Path,
    out: &Path,
    shot: usize,
    fixed: Option<u16>,
    json: bool,
) -> Result<ExitCode, CliError> {
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty())
        && !parent.is_dir()
    {
        return Err(CliError {
            error: anyhow::anyhow!(
                "--out {}: the folder {} does not exist",
                out.display(),
                parent.display()
            ),
            class: ErrorClass::BadInput,
        });
    }
    let session = Session::open(session_dir)?;
    let rig = &session.manifest().rig;
    let fixed = match fixed {
        Some(f) => f,
        None => rig.cameras.first().map_or(0, |c| c.id),
    };
    if shot >= session.shot_count() {
        return Err(CliError {
            error: anyhow::anyhow!(
                "{}: --shot {shot}: the session has {} shot(s)",
                session_dir.display(),
                session.shot_count()
            ),
            class: ErrorClass::BadInput,
        });
    }
    eprintln!(
        "merge: shot {shot} of {} ({} cameras, camera {fixed} fixed) …",
        session_dir.display(),
        rig.cameras.len()
    );
    let output = merge_session(
        &session,
        shot,
        &ProcessOptions::default(),
        &MultiviewOptions::default(),
        fixed,
    )?;
    let bytes = encode_cloud_ply(&output.cloud, PlyEncoding::BinaryLittleEndian)?;
    write_atomic(out, &bytes).map_err(|e| runtime(out, e))?;
    let report_file = report_path(out);
    let text =
        serde_json::to_string_pretty(&output.report).map_err(|e| runtime(&report_file, e))?;
    write_atomic(&report_file, text.as_bytes()).map_err(|e| runtime(&report_file, e))?;
    if json {
        print_json(&output.report)?;
    } else {
        print_summary(&output.report, out, &report_file);
    }
    Ok(ExitCode::SUCCESS)
}

/// What a booth operator reads: which cameras, how many points, how well
/// they agree before and after, and how much each camera was corrected.
fn print_summary(report: &MergeReport, out: &Path, report_file: &Path) {
    println!(
        "merged {} points from {} cameras into {} (report: {})",
        report.merged_points,
        report.cameras.len(),
        out.display(),
        report_file.display()
    );
    println!(
        "  residual between views: {:.1} mm RMS before, {:.1} mm after (fitness {:.2} → {:.2} at {:.0} mm)",
        report.before.inlier_rmse_mm,
        report.after.inlier_rmse_mm,
        report.before.fitness,
        report.after.fitness,
        report.after.max_distance_mm
    );
    println!(
        "  {} iterations, {:?}",
        report.iterations, report.termination
    );
    if report.kept_recorded {
        println!(
            "  kept the recorded calibration: the refinement reached {:.1} mm, not {:.0} % below {:.1} mm",
            report.refined_rmse_mm,
            100.0 * report.options.min_rmse_gain,
            report.before.inlier_rmse_mm
        );
    }
    println!("  camera  points  correction        overlap  residual");
    for c in &report.cameras {
        let correction = if c.fixed {
            "fixed (reference)".to_string()
        } else {
            format!("{:5.1} mm {:5.2}°", c.correction_mm, c.correction_deg)
        };
        println!(
            "  {:>6}  {:>6}  {:<17} {:>6.0} %  {:>5.1} mm",
            c.camera,
            c.points,
            correction,
            100.0 * c.overlap_fraction,
            c.inlier_rmse_mm
        );
    }
}
