//! `scanbooth register --target SCAN.ply --out REG.ply` and
//! `scanbooth register --batch DIR --out OUTDIR`: the MakeHuman template
//! registered to scans (articulated or rigid start, then LARAP); the work is
//! in `scanbooth::register::larap::batch`.

use super::{CliError, print_json};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use scanbooth::ErrorClass;
use scanbooth::body::assets::Assets;
use scanbooth::register::larap::batch::{
    BatchJob, BodyRegistrar, RegistrationReport, StartMethod, folder_jobs, register_batch,
    register_file, registration_options,
};
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

fn bad_input(text: String) -> CliError {
    CliError {
        error: anyhow::anyhow!(text),
        class: ErrorClass::BadInput,
    }
}

fn registrar() -> Result<BodyRegistrar, CliError> {
    let assets = Assets::locate()?;
    Ok(BodyRegistrar::from_assets(&assets, registration_options())?)
}

/// One scan.
pub fn single(
    target: &Path,
    out: &Path,
    landmarks: Option<&Path>,
    method: StartMethod,
    json: bool,
) -> Result<ExitCode, CliError> {
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty())
        && !parent.is_dir()
    {
        return Err(bad_input(format!(
            "--out {}: the folder {} does not exist",
            out.display(),
            parent.display()
        )));
    }
    let registrar = registrar()?;
    let mut solver = registrar.solver()?;
    let job = BatchJob {
        target: target.to_path_buf(),
        landmarks: landmarks.map(Path::to_path_buf),
        out: out.to_path_buf(),
    };
    let report = register_file(&registrar, &mut solver, &job, method)?;
    if json {
        print_json(&report)?;
    } else {
        print_single(&report, target, out, registrar.template().positions.len());
    }
    Ok(ExitCode::SUCCESS)
}

fn print_single(r: &RegistrationReport, target: &Path, out: &Path, vertices: usize) {
    let last = r.iterations.last();
    println!(
        "registered the {vertices}-vertex template to {} ({} points) into {}",
        target.display(),
        r.target_points,
        out.display()
    );
    println!(
        "  start {:?}: {} iterations, {:.1} mm mean distance, {:.0} ms",
        r.start, r.start_iterations, r.start_mean_distance_mm, r.start_ms
    );
    println!(
        "  LARAP: {} iterations, {}, {:.2} mm mean distance, {} correspondences, {:.0} ms",
        r.iterations.len(),
        r.termination,
        last.map_or(0.0, |it| it.mean_distance_mm),
        last.map_or(0, |it| it.kept),
        r.larap_ms
    );
}

/// Every `*.ply` of a folder, in parallel.
pub fn batch(
    dir: &Path,
    out_dir: &Path,
    method: StartMethod,
    json: bool,
) -> Result<ExitCode, CliError> {
    if !dir.is_dir() {
        return Err(bad_input(format!(
            "--batch {}: not a folder",
            dir.display()
        )));
    }
    if !out_dir.is_dir() {
        std::fs::create_dir_all(out_dir).map_err(|e| CliError {
            error: anyhow::anyhow!("--out {}: {e}", out_dir.display()),
            class: ErrorClass::Runtime,
        })?;
    }
    let jobs = folder_jobs(dir, out_dir)?;
    if jobs.is_empty() {
        return Err(bad_input(format!(
            "--batch {}: no *.ply file",
            dir.display()
        )));
    }
    let registrar = registrar()?;
    let bar = ProgressBar::with_draw_target(Some(jobs.len() as u64), ProgressDrawTarget::stderr());
    if let Ok(style) =
        ProgressStyle::with_template("register {bar:30} {pos}/{len} {elapsed} (eta {eta}) {msg}")
    {
        bar.set_style(style);
    }
    let t = Instant::now();
    let outcomes = register_batch(&registrar, &jobs, method, &|o| {
        if let Some(name) = o.job.target.file_name() {
            bar.set_message(name.to_string_lossy().into_owned());
        }
        bar.inc(1);
    });
    bar.finish_and_clear();
    let failed = outcomes.iter().filter(|o| o.result.is_err()).count();
    if json {
        let list: Vec<serde_json::Value> = outcomes
            .iter()
            .map(|o| match &o.result {
                Ok(r) => serde_json::json!({
                    "target": o.job.target.display().to_string(),
                    "out": o.job.out.display().to_string(),
                    "report": r,
                }),
                Err(e) => serde_json::json!({
                    "target": o.job.target.display().to_string(),
                    "error": e.to_string(),
                }),
            })
            .collect();
        print_json(&list)?;
    } else {
        println!(
            "registered {} of {} scans from {} into {} in {:.1} s",
            outcomes.len() - failed,
            outcomes.len(),
            dir.display(),
            out_dir.display(),
            t.elapsed().as_secs_f64()
        );
        println!("  scan                            points  start ms  LARAP ms  distance  result");
        for o in &outcomes {
            let name = o
                .job
                .target
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
            match &o.result {
                Ok(r) => println!(
                    "  {name:<30} {:>7}  {:>8.0}  {:>8.0}  {:>5.2} mm  {}",
                    r.target_points,
                    r.start_ms,
                    r.larap_ms,
                    r.iterations.last().map_or(0.0, |it| it.mean_distance_mm),
                    r.termination
                ),
                Err(_) => println!(
                    "  {name:<30} {:>7}  {:>8}  {:>8}  {:>8}  FAILED",
                    "-", "-", "-", "-"
                ),
            }
        }
    }
    for o in &outcomes {
        if let Err(e) = &o.result {
            eprintln!("error: {e}");
        }
    }
    Ok(if failed > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
