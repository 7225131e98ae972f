//! `scanbooth calib list [--json]`, `scanbooth calib show RIG [--json]`,
//! `scanbooth calib check FILE [--json]` and `scanbooth calib refine
//! SESSION… --rig IN --out OUT [--fixed ID] [--json]`.

use super::{CliError, print_json};
use scanbooth::ErrorClass;
use scanbooth::calib::builtin::{BUILTIN_RIGS, DEFAULT_RIG, builtin, resolve_rig};
use scanbooth::inspect::{Inspection, camera_summaries, inspect_rig};
use scanbooth::register::rig_refine::{
    RefineOptions, RefineReport, Verdict, refine_from_sessions, write_refined,
};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Lists the built-in rigs: name, cameras, resolution and what each is.
pub fn list(json: bool) -> Result<ExitCode, CliError> {
    if json {
        let rigs: Vec<serde_json::Value> = BUILTIN_RIGS
            .iter()
            .map(|b| {
                serde_json::json!({
                    "name": b.name,
                    "default": b.name == DEFAULT_RIG,
                    "cameras": b.rig().cameras.len(),
                    "width": b.width,
                    "height": b.height,
                    "summary": b.summary,
                })
            })
            .collect();
        print_json(&rigs)?;
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "built-in rigs (--rig NAME anywhere a rig is asked for; `scanbooth calib show NAME` shows one):"
    );
    println!(
        "  {:<16} {:>7}  {:>10}  what",
        "name", "cameras", "resolution"
    );
    for b in &BUILTIN_RIGS {
        println!(
            "  {:<16} {:>7}  {:>10}  {}",
            b.name,
            b.rig().cameras.len(),
            format!("{}×{}", b.width, b.height),
            b.summary
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Shows a rig (a built-in name or a rig file): the camera table and the
/// booth volume, or with `json` the rig as a rig file.
pub fn show(spec: &Path, json: bool) -> Result<ExitCode, CliError> {
    let rig = resolve_rig(spec)?;
    if json {
        let text = rig.to_json_pretty()?;
        print!("{text}");
        return Ok(ExitCode::SUCCESS);
    }
    let what = match spec.to_str().and_then(builtin) {
        Some(b) => format!("built-in rig `{}`: {}", b.name, b.summary),
        None => format!("rig `{}` from the file {}", rig.name, spec.display()),
    };
    println!("{}: {what}, {} cameras", spec.display(), rig.cameras.len());
    let (lo, hi) = (rig.volume.min, rig.volume.max);
    println!(
        "booth volume x {:.0} … {:.0} mm, y {:.0} … {:.0} mm, z {:.0} … {:.0} mm; floor at y = {:.0} mm (± {:.0} mm)",
        lo[0] * 1e3,
        hi[0] * 1e3,
        lo[1] * 1e3,
        hi[1] * 1e3,
        lo[2] * 1e3,
        hi[2] * 1e3,
        rig.floor.height * 1e3,
        rig.floor.tolerance * 1e3
    );
    super::info::print_camera_table(&camera_summaries(&rig));
    Ok(ExitCode::SUCCESS)
}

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
    let rig = resolve_rig(rig_file)?;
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
