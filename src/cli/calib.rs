//! `scanbooth calib check FILE [--json]` and `scanbooth calib refine
//! SESSION… --rig IN --out OUT [--fixed ID] [--json]`.

use super::{CliError, print_json};
use scanbooth::ErrorClass;
use scanbooth::calib::Rig;
use scanbooth::inspect::{Inspection, inspect_rig};
use scanbooth::register::rig_refine::{
    RefineOptions, RefineReport, Verdict, refine_from_sessions, write_refined,
};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Validates a rig file; exit 0 when valid, 2 with every problem listed otherwise.
pub fn check(file: &Path, json: bool) -> Result<ExitCode, CliError> {
    let report = inspect_rig(file)?;
    if json {
        print_json(&report)?;
    } else if let Inspection::Rig {
        name,
        cameras,
        problems,
        ..
    } = &report
    {
        if problems.is_empty() {
            println!(
                "{}: rig `{name}` is valid ({} cameras)",
                file.display(),
                cameras.len()
            );
        } else {
            println!("{}: rig `{name}` is NOT valid", file.display());
            super::info::print_problems(problems);
        }
    }
    Ok(if report.problems().is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}

/// `scanbooth calib refine SESSION… --rig IN --out OUT [--fixed ID] [--json]`:
/// refines IN's extrinsics from the sessions; writes OUT only when every
/// camera's evidence suffices, else prints why and exits 1 (OUT untouched).
pub fn refine(
    sessions: &[PathBuf],
    rig_file: &Path,
    out: &Path,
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
    let rig = Rig::load(rig_file)?;
    eprintln!(
        "calib refine: {} session(s), rig {} ({} cameras) …",
        sessions.len(),
        rig_file.display(),
        rig.cameras.len()
    );
    let output = refine_from_sessions(
        sessions,
        &rig,
        &rig_file.display().to_string(),
        fixed,
        &RefineOptions::default(),
    )?;
    if json {
        print_json(&output.report)?;
    } else {
        print_refine_table(&output.report);
    }
    write_refined(&output, out)?;
    if !json {
        println!("wrote the refined rig to {}", out.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// The operator's table: per camera the correction, overlap, 1σ and verdict,
/// then the residual before and after.
fn print_refine_table(r: &RefineReport) {
    println!(
        "refined from {} shot(s) of {} session(s), camera {} fixed: {} iterations, {:?}",
        r.shots,
        r.sessions.len(),
        r.fixed_camera,
        r.iterations,
        r.termination
    );
    println!(
        "  camera  correction          overlap  residual before → after   1σ               verdict"
    );
    for c in &r.cameras {
        let correction = format!("{:6.1} mm {:5.2}°", c.correction_mm, c.correction_deg);
        let sigma = match (c.sigma_mm, c.sigma_deg) {
            (Some(mm), Some(deg)) => format!("{mm:5.2} mm {deg:5.3}°"),
            _ => "—".to_string(),
        };
        let verdict = match c.verdict {
            Verdict::Refined => "refined",
            Verdict::Fixed => "fixed (reference)",
            Verdict::Refused => "REFUSED",
        };
        println!(
            "  {:>6}  {:<18} {:>6.0} %  {:>6.1} mm → {:>5.1} mm      {:<16} {}",
            c.camera,
            correction,
            100.0 * c.overlap_fraction,
            c.residual_before_mm,
            c.residual_after_mm,
            sigma,
            verdict
        );
    }
    println!(
        "  residual between views: {:.1} mm RMS before, {:.1} mm after (fitness {:.2} → {:.2} at {:.0} mm)",
        r.before.inlier_rmse_mm,
        r.after.inlier_rmse_mm,
        r.before.fitness,
        r.after.fitness,
        r.after.max_distance_mm
    );
}
