//! The benchmark's files (module docs of [`super`]): JSON, two CSV tables, a
//! Markdown summary and three plots.

use super::AccuracyRun;
use super::score::FitScore;
use super::summary::{OverPeople, Summary};
use crate::eval::EvalError;
use crate::eval::output::{Csv, cell, text, write_csv, write_json, write_markdown};
use crate::eval::plot::{Chart, Mark, PlotOutcome, Series, save_png};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One row per person.
pub fn people_csv(run: &AccuracyRun) -> Csv {
    let mut csv = Csv::new(&[
        "index",
        "band",
        "sex",
        "age_years",
        "stature_mm",
        "bmi",
        "body_turn_deg",
        "pose_tags",
        "freeform_bumps",
        "status",
        "exit_code",
        "message",
        "vertex_mean_mm",
        "vertex_p95_mm",
        "vertex_max_mm",
        "fit_to_truth_mean_mm",
        "fit_to_truth_p95_mm",
        "truth_to_fit_mean_mm",
        "truth_to_fit_p95_mm",
        "canonical_mean_mm",
        "canonical_p95_mm",
        "stature_error_mm",
        "facing_error_deg",
        "fit_facing_deg",
        "flip",
        "measurements_within",
        "measurements",
        "synth_ms",
        "merge_ms",
        "fit_ms",
        "replay_ms",
        "warnings",
        "attempts",
        "first_failed_checks",
        "check_stature_mm",
        "check_floor_mm",
        "check_left_right_mm",
        "check_limbs_mm",
        "check_unexplained_pct",
    ]);
    for s in &run.people {
        let p = &s.person;
        let mut row = vec![
            p.index.to_string(),
            p.band.name().to_string(),
            format!("{:?}", p.sex).to_lowercase(),
            format!("{:.1}", p.age_years),
            cell(f64::from(p.stature) * 1e3),
            cell(p.bmi),
            cell(p.pose.body_turn),
            p.pose_tags.join(" "),
            p.freeform.bumps.len().to_string(),
        ];
        match &s.outcome {
            super::score::Outcome::Failed { exit_code, message } => {
                row.extend(["failed".to_string(), exit_code.to_string(), text(message)]);
                row.extend(std::iter::repeat_n(String::new(), 15));
                row.push(cell(s.synth_ms));
                // merge, fit, replay times; warnings, attempts, first failed; the
                // five checks' measured values.
                row.extend(std::iter::repeat_n(String::new(), 3 + 3 + 5));
            }
            super::score::Outcome::Fitted(f) => {
                let f: &FitScore = f;
                row.extend([
                    "fitted".to_string(),
                    "0".to_string(),
                    String::new(),
                    cell(f.vertex.mean_mm),
                    cell(f.vertex.p95_mm),
                    cell(f.vertex.max_mm),
                    cell(f.fit_to_truth_surface.mean_mm),
                    cell(f.fit_to_truth_surface.p95_mm),
                    cell(f.truth_to_fit_surface.mean_mm),
                    cell(f.truth_to_fit_surface.p95_mm),
                    cell(f.canonical.mean_mm),
                    cell(f.canonical.p95_mm),
                    cell(f.stature_error_mm),
                    cell(f.facing_error_deg),
                    cell(f.fit_facing_deg),
                    f.flip.to_string(),
                    f.within.to_string(),
                    f.measurements.len().to_string(),
                    cell(s.synth_ms),
                    cell(f.timings.merge_ms),
                    cell(f.timings.fit_ms),
                    cell(f.timings.total_ms),
                    f.warnings.len().to_string(),
                    f.attempts.len().to_string(),
                    f.attempts
                        .first()
                        .map_or(String::new(), |a| a.failed.join(" ")),
                ]);
                for id in [
                    "stature",
                    "floor",
                    "left_right",
                    "limbs_on_scan",
                    "scan_explained",
                ] {
                    row.push(
                        f.checks
                            .checks
                            .iter()
                            .find(|c| c.id == id)
                            .and_then(|c| c.measured)
                            .map_or(String::new(), cell),
                    );
                }
            }
        }
        csv.push(row);
    }
    csv
}

/// One row per (person, measurement).
pub fn measurements_csv(run: &AccuracyRun) -> Csv {
    let mut csv = Csv::new(&[
        "index",
        "measurement",
        "truth_mm",
        "fitted_mm",
        "error_mm",
        "allowance_mm",
        "within",
    ]);
    for s in &run.people {
        let Some(f) = s.fit() else { continue };
        for m in &f.measurements {
            csv.push(vec![
                s.person.index.to_string(),
                m.id.to_string(),
                cell(m.truth_mm),
                cell(m.fitted_mm),
                cell(m.error_mm),
                cell(m.allowance_mm),
                m.within.to_string(),
            ]);
        }
    }
    csv
}

fn over(o: &OverPeople) -> String {
    format!(
        "{:.2} (median {:.2}, worst {:.2})",
        o.mean, o.median, o.worst
    )
}

/// The summary as Markdown: the headline table and the per-measurement
/// table, each naming the rig, band, seed, people and model.
pub fn summary_markdown(run: &AccuracyRun) -> String {
    let s: &Summary = &run.summary;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "Evaluation population, band `{}`, seed {}, people {}-{} ({} people) on rig `{}` ({}×{}); model: {} ({} components, built {}); {}, {}, {:.0} s.\n",
        run.band.name(),
        run.seed,
        run.first,
        run.first + s.people.saturating_sub(1),
        s.people,
        run.rig,
        run.resolution.0,
        run.resolution.1,
        run.model.source,
        run.model.components,
        run.model.build_date,
        run.software,
        run.date,
        run.seconds
    );
    let _ = writeln!(md, "| figure | value |\n|---|---|");
    let rows = [
        (
            "fitted / failed",
            format!("{} / {}", s.fitted, s.failures.len()),
        ),
        ("flips", format!("{} {:?}", s.flips.len(), s.flips)),
        ("per-vertex mean, scan pose (mm)", over(&s.vertex_mean_mm)),
        ("per-vertex p95, scan pose (mm)", over(&s.vertex_p95_mm)),
        (
            "fitted → truth surface, mean (mm)",
            over(&s.fit_to_truth_mean_mm),
        ),
        (
            "truth → fitted surface, mean (mm)",
            over(&s.truth_to_fit_mean_mm),
        ),
        (
            "canonical shape after rigid alignment, mean (mm)",
            over(&s.canonical_mean_mm),
        ),
        ("|stature error| (mm)", over(&s.stature_abs_error_mm)),
        (
            "stature within 10 mm / 4 mm",
            format!(
                "{:.0} % / {:.0} %",
                100.0 * s.stature_within_10mm,
                100.0 * s.stature_within_4mm
            ),
        ),
        ("|facing error| (°)", over(&s.facing_abs_error_deg)),
        (
            "measurements within ISO 20685-1",
            format!("{:.1} %", 100.0 * s.share_within),
        ),
        (
            "covered vertices → truth surface, mean (mm)",
            over(&s.covered_to_truth_mean_mm),
        ),
        (
            "share of vertices > 1 mm worse than the model fit (%)",
            over(&OverPeople {
                mean: 100.0 * s.worse_than_model_share.mean,
                median: 100.0 * s.worse_than_model_share.median,
                worst: 100.0 * s.worse_than_model_share.worst,
                n: s.worse_than_model_share.n,
            }),
        ),
        (
            "model fit alone: per-vertex mean (mm)",
            over(&s.model_vertex_mean_mm),
        ),
        (
            "model fit alone: canonical shape (mm)",
            over(&s.model_canonical_mean_mm),
        ),
        (
            "model fit alone: measurements within ISO 20685-1",
            format!("{:.1} %", 100.0 * s.model_share_within),
        ),
        (
            "median times: synth / merge / fit / replay (ms)",
            format!(
                "{:.0} / {:.0} / {:.0} / {:.0}",
                s.timings.synth_ms, s.timings.merge_ms, s.timings.fit_ms, s.timings.total_ms
            ),
        ),
    ];
    for (k, v) in rows {
        let _ = writeln!(md, "| {k} | {v} |");
    }
    let _ = writeln!(
        md,
        "\n| measurement | allowance (mm) | within | bias (mm) | mean abs (mm) | p95 abs (mm) |\n|---|---|---|---|---|---|"
    );
    for m in &s.measurements {
        let _ = writeln!(
            md,
            "| {} | {:.0} | {:.0} % | {:+.1} | {:.1} | {:.1} |",
            m.id,
            m.allowance_mm,
            100.0 * m.share_within,
            m.bias_mm,
            m.mean_abs_mm,
            m.p95_abs_mm
        );
    }
    if !s.failures.is_empty() {
        let _ = writeln!(md, "\nFailures:\n");
        for f in &s.failures {
            let _ = writeln!(
                md,
                "- person {} (exit {}): {}",
                f.index, f.exit_code, f.message
            );
        }
    }
    md
}

/// Every measurement's errors (one column of points per measurement, numbered
/// in definition order) between its ±allowance band.
pub fn measurement_chart(run: &AccuracyRun) -> Chart {
    let ids: Vec<&str> = run.summary.measurements.iter().map(|m| m.id).collect();
    let mut points = Vec::new();
    for s in &run.people {
        let Some(f) = s.fit() else { continue };
        for m in &f.measurements {
            if let Some(k) = ids.iter().position(|&id| id == m.id) {
                // A deterministic spread within the column so points do not
                // hide each other.
                let jitter = ((s.person.index * 37 % 21) as f64 - 10.0) * 0.025;
                points.push((k as f64 + 1.0 + jitter, m.error_mm));
            }
        }
    }
    let mut series = vec![Series {
        name: "fitted − truth".into(),
        points,
        mark: Mark::Points,
        color: 0,
        radius: 2,
    }];
    for (k, m) in run.summary.measurements.iter().enumerate() {
        let x = k as f64 + 1.0;
        for sign in [1.0, -1.0] {
            series.push(Series {
                name: if k == 0 && sign > 0.0 {
                    "± ISO 20685-1 allowance".into()
                } else {
                    String::new()
                },
                points: vec![
                    (x - 0.4, sign * m.allowance_mm),
                    (x + 0.4, sign * m.allowance_mm),
                ],
                mark: Mark::Line,
                color: 1,
                radius: 1,
            });
        }
    }
    Chart {
        title: format!(
            "Measurement errors, {} ({} people, band {})",
            run.rig,
            run.summary.fitted,
            run.band.name()
        ),
        x_label: format!("measurement ({})", numbered(&ids)),
        y_label: "error (mm)".into(),
        series,
    }
}

/// "1 = stature … 15 = back_length": the numbering of the columns (the full
/// list is in summary.md's table, in the same order).
fn numbered(ids: &[&str]) -> String {
    match (ids.first(), ids.last()) {
        (Some(a), Some(b)) if ids.len() > 1 => {
            format!("1 = {a} … {} = {b}, as in summary.md", ids.len())
        }
        (Some(a), _) => format!("1 = {a}"),
        _ => String::new(),
    }
}

/// Per-person mean per-vertex error against a descriptor of the person.
fn vertex_chart(run: &AccuracyRun, what: &str, x: &dyn Fn(&super::PersonScore) -> f64) -> Chart {
    let points = run
        .people
        .iter()
        .filter_map(|s| s.fit().map(|f| (x(s), f.vertex.mean_mm)))
        .collect();
    let p95 = run
        .people
        .iter()
        .filter_map(|s| s.fit().map(|f| (x(s), f.vertex.p95_mm)))
        .collect();
    Chart {
        title: format!("Per-vertex error against {what}, {}", run.rig),
        x_label: what.into(),
        y_label: "per-vertex error, scan pose (mm)".into(),
        series: vec![
            Series {
                name: "mean".into(),
                points,
                mark: Mark::Points,
                color: 0,
                radius: 4,
            },
            Series {
                name: "p95".into(),
                points: p95,
                mark: Mark::Points,
                color: 3,
                radius: 3,
            },
        ],
    }
}

/// Writes every file of the run into `dir`; returns the paths and whether
/// the plots have text.
pub fn write_run(run: &AccuracyRun, dir: &Path) -> Result<(Vec<PathBuf>, bool), EvalError> {
    let mut files = vec![
        write_json(dir, "accuracy", run)?,
        write_csv(dir, "people", &people_csv(run))?,
        write_csv(dir, "measurements", &measurements_csv(run))?,
        write_markdown(dir, "summary", &summary_markdown(run))?,
    ];
    let plots: [(&str, Chart); 3] = [
        ("measurement_errors", measurement_chart(run)),
        (
            "vertex_error_vs_stature",
            vertex_chart(run, "stature (mm)", &|s| f64::from(s.person.stature) * 1e3),
        ),
        (
            "vertex_error_vs_bmi",
            vertex_chart(run, "BMI (kg/m²)", &|s| s.person.bmi),
        ),
    ];
    let mut labelled = true;
    for (name, chart) in plots {
        let PlotOutcome { path, labelled: l } = save_png(dir, name, &chart)?;
        labelled &= l;
        files.push(path);
    }
    Ok((files, labelled))
}
