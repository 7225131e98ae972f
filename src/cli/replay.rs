//! `scanbooth replay SESSION --out DIR` and `scanbooth fit CLOUD.ply --out
//! DIR`: the booth's main job, and the operator summary on the terminal.

use super::CliError;
use scanbooth::fit::refine::RefineOptions;
use scanbooth::intake::{CloudProblem, IntakeOptions, condition};
use scanbooth::io::ply::read_ply;
use scanbooth::replay::{BodyReport, ReplayOptions, fit_to_outputs, replay_session};
use std::path::Path;
use std::process::ExitCode;

/// The model named by `--model` (a file, or `default`: the embedded one).
fn model(path: &Path) -> Result<super::model::Loaded, CliError> {
    super::model::load(path)
}

/// `scanbooth replay`.
pub fn replay(
    session: &Path,
    out: &Path,
    shot: usize,
    model_file: &Path,
    refine: bool,
    json: bool,
) -> Result<ExitCode, CliError> {
    let model = model(model_file)?;
    eprintln!(
        "replay: shot {shot} of {} → {} …",
        session.display(),
        out.display()
    );
    let options = ReplayOptions {
        shot,
        refine: refine.then(RefineOptions::default),
        ..ReplayOptions::default()
    };
    let report = replay_session(session, &model, out, &options)?;
    finish(&report, out, json)
}

/// `scanbooth fit`: the cloud's units, frame and normals made ready
/// ([`scanbooth::intake`]; a problem left is exit 2 naming the fix), then the
/// fit and the outputs. What was fixed is said on stderr and in fit.json.
pub fn fit(
    cloud: &Path,
    intake: &IntakeOptions,
    out: &Path,
    model_file: &Path,
    refine: bool,
    json: bool,
) -> Result<ExitCode, CliError> {
    let model = model(model_file)?;
    let data = read_ply(cloud)?;
    let (conditioned, fixed) = condition(data.cloud, intake).map_err(|e| CliError {
        error: anyhow::anyhow!("{}: {e}", cloud.display()),
        class: scanbooth::ErrorClass::BadInput,
    })?;
    for p in &fixed {
        eprintln!("{}: {}", cloud.display(), p.message());
    }
    let source = serde_json::json!({
        "cloud": cloud.display().to_string(),
        "intake": {
            "options": intake,
            "problems_fixed": fixed.iter().map(CloudProblem::message).collect::<Vec<_>>(),
        },
    });
    let options = ReplayOptions {
        refine: refine.then(RefineOptions::default),
        ..ReplayOptions::default()
    };
    let report = fit_to_outputs(&model, &conditioned, out, &options, source).map_err(|e| {
        // Name the cloud: the fit's own errors speak of `scan.normals`.
        let e = CliError::from(e);
        CliError {
            error: e.error.context(cloud.display().to_string()),
            class: e.class,
        }
    })?;
    finish(&report, out, json)
}

fn finish(report: &BodyReport, out: &Path, json: bool) -> Result<ExitCode, CliError> {
    if json {
        let text = std::fs::read_to_string(out.join("fit.json")).map_err(|e| CliError {
            error: anyhow::anyhow!("{}: {e}", out.join("fit.json").display()),
            class: scanbooth::ErrorClass::Runtime,
        })?;
        println!("{text}");
    } else {
        print_summary(report, out);
    }
    Ok(ExitCode::SUCCESS)
}

pub(super) fn print_summary(report: &BodyReport, out: &Path) {
    let r = &report.fit.residuals;
    println!(
        "measurements (canonical pose, mm; docs/measurements.md v{})",
        report.measurements.definitions_version
    );
    for m in &report.measurements.measurements {
        println!("  {:<28} {:>8.1}", m.name, m.value_m * 1e3);
    }
    println!(
        "fit: scan → body mean {:.1} mm, p95 {:.1} mm, {:.0} % within {:.0} mm; facing {:.0}°; {:?}",
        r.scan_to_model_mean * 1e3,
        r.scan_to_model_p95 * 1e3,
        100.0 * r.inlier_fraction,
        r.inlier_threshold * 1e3,
        report.fit.facing_deg,
        report.fit.termination
    );
    if let Some(r) = &report.refined {
        println!(
            "refined: surface moved {:.1} mm on average (at most {:.1} mm), {} iterations → body_refined.ply (not measured)",
            r.moved_mean * 1e3,
            r.moved_max * 1e3,
            r.iterations
        );
    }
    let t = &report.timings;
    let mut refine_time = if report.refined.is_some() {
        format!(", refine {:.0} ms", t.refine_ms)
    } else {
        String::new()
    };
    if report.detail.is_some() {
        refine_time.push_str(&format!(", detail layer {:.0} ms", t.detail_ms));
    }
    println!(
        "time: merge {:.0} ms, fit {:.0} ms{refine_time}, measurements {:.0} ms, outputs {:.0} ms, total {:.0} ms",
        t.merge_ms, t.fit_ms, t.measure_ms, t.outputs_ms, t.total_ms
    );
    print_quality(report);
    for w in report.warnings.iter().filter(|w| !w.starts_with("RETAKE:")) {
        println!("warning: {w}");
    }
    println!("outputs in {}: {} files", out.display(), report.files.len());
}

/// The quality gate's verdicts (docs/quality.md): one line per check, the
/// retake message under each failure, and the verdict line.
fn print_quality(report: &BodyReport) {
    if let Some(q) = &report.quality {
        print_quality_report(q);
    }
}

/// Prints a quality report for the operator (replay and capture), in
/// colour when stdout is a terminal and `NO_COLOR` is not set.
pub(super) fn print_quality_report(q: &scanbooth::quality::QualityReport) {
    use std::io::IsTerminal;
    let color = std::io::stdout().is_terminal() && std::env::var_os("NO_COLOR").is_none();
    for line in scanbooth::quality::text::terminal_lines(q, color) {
        println!("{line}");
    }
}
