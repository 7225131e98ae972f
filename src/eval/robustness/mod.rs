//! The robustness sweep (`scanbooth eval robustness`): where the fit breaks
//! over the booth's whole envelope, counted as flips, refusals and
//! warnings.
//!
//! Case `k = first … first + count − 1` ([`plan`]) takes
//!
//! - the rig `BUILTIN_RIGS[k mod 6]` (booth6 and ring6 at every resolution);
//! - person `k` of the evaluation population of `seed`
//!   ([`crate::synth::evaluation`]), from the extreme band (statures
//!   1.40-2.10 m, BMI over 40) when `k mod 5 = 4`, else the standard band
//!   (ANSUR II ±3 SD, BMI 16-45), with every pose angle of its own draw
//!   (arms from close to the body to near horizontal, bent elbows, a step,
//!   head and torso turned) except the whole body's turn, which is
//!   [`TURNS_DEG`]`[(k div 6) mod 12]` from the booth's front;
//! - a camera fault [`FAULTS`]`[(k + k div 6) mod 6]` on camera
//!   `(k div 3) mod cameras` (none half the time; else the camera dropped,
//!   its `depth_scale` ×10, or a lens cap: [`fault`]);
//!
//! records the session, breaks it, replays it through
//! [`crate::replay::replay_session`] (the code path of `scanbooth replay`) and
//! scores it against its truth ([`crate::eval::accuracy::score`]). A **flip**
//! is a facing error over 45° or a per-vertex mean over 100 mm; a **silent
//! flip** is one written with exit 0 (a flip the self-check refused is
//! counted as a refusal, not as silent). Outputs:
//!
//! ```text
//! OUT/robustness.json   options, per-rig summary and every case
//! OUT/cases.csv         one row per case
//! OUT/summary.md        the tables docs/quality.md quotes
//! ```

pub mod fault;

use super::EvalError;
use crate::calib::builtin::BUILTIN_RIGS;
use crate::error::{Classify, ErrorClass};
use crate::eval::accuracy::score::{Truth, score_fit};
use crate::eval::output::{Csv, cell, text, write_csv, write_json, write_markdown};
use crate::fit::Attempt;
use crate::fit::check::FitCheck;
use crate::fit::evidence::FeetEvidence;
use crate::model::Model;
use crate::replay::{ReplayOptions, replay_session};
use crate::synth::evaluation::{EVALUATION_SALT, EvalBand, EvalGenerator, write_subject_session};
pub use fault::{CameraFault, apply_fault};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The whole-body turns of the sweep (degrees from the booth's front, to
/// the body's left).
pub const TURNS_DEG: [f64; 12] = [
    0.0, -60.0, 45.0, -30.0, 15.0, 60.0, -45.0, 30.0, -15.0, 90.0, 180.0, -90.0,
];

/// The fault kinds of the sweep, in their cycle (module docs).
pub const FAULTS: [&str; 6] = [
    "none",
    "dropped",
    "none",
    "depth_scale×10",
    "none",
    "lens_cap",
];

/// What to run.
#[derive(Debug, Clone)]
pub struct RobustnessOptions {
    /// Cases.
    pub count: usize,
    /// Population seed.
    pub seed: u64,
    /// Index of the first case.
    pub first: usize,
    /// The replay's settings (the defaults are `scanbooth replay`'s).
    pub replay: ReplayOptions,
    /// Keep every session and replay folder.
    pub keep: bool,
}

/// One case of the sweep (module docs).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Case {
    /// Case index.
    pub index: usize,
    /// Built-in rig name.
    pub rig: &'static str,
    /// Its image size (px).
    pub resolution: (u32, u32),
    /// Population band.
    pub band: EvalBand,
    /// The whole body's turn from the booth's front (degrees).
    pub turn_deg: f64,
    /// The camera fault.
    pub fault: CameraFault,
}

/// Case `k` (module docs).
pub fn plan(k: usize) -> Case {
    let b = &BUILTIN_RIGS[k % BUILTIN_RIGS.len()];
    let cameras = b.rig().cameras;
    let camera = cameras
        .get((k / 3) % cameras.len().max(1))
        .map_or(0, |c| c.id);
    let fault = match FAULTS[(k + k / 6) % FAULTS.len()] {
        "dropped" => CameraFault::Dropped { camera },
        "depth_scale×10" => CameraFault::DepthScale {
            camera,
            factor: 10.0,
        },
        "lens_cap" => CameraFault::LensCap { camera },
        _ => CameraFault::None,
    };
    Case {
        index: k,
        rig: b.name,
        resolution: (b.width, b.height),
        band: if k % 5 == 4 {
            EvalBand::Extreme
        } else {
            EvalBand::Standard
        },
        turn_deg: TURNS_DEG[(k / 6) % TURNS_DEG.len()],
        fault,
    }
}

/// How a case ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseResult {
    /// What was run.
    pub case: Case,
    /// The person's stature (m) and BMI.
    pub stature_m: f32,
    /// BMI (kg/m²).
    pub bmi: f64,
    /// The pose's tags.
    pub pose_tags: Vec<String>,
    /// 0 fitted, 2 refused (bad input), 1 runtime failure.
    pub exit_code: i32,
    /// The error, when the replay failed.
    pub message: Option<String>,
    /// Per-vertex mean against the truth (mm), when fitted.
    pub vertex_mean_mm: Option<f64>,
    /// Facing error (degrees), when fitted.
    pub facing_error_deg: Option<f64>,
    /// A flip written with exit 0.
    pub silent_flip: bool,
    /// Fits the replay ran (1: no retry).
    pub attempts: usize,
    /// The checks the first fit failed.
    pub first_failed: Vec<&'static str>,
    /// Every fit the replay ran: why, from which facing, its score, its
    /// failed checks, whether kept (JSON only; fitted cases, empty when
    /// refused: the replay's diagnostic fit.json holds those).
    pub fits: Vec<Attempt>,
    /// What the feet said about the facing (JSON only).
    pub feet: Option<FeetEvidence>,
    /// The kept fit's self-check, every check with its measured value and
    /// bound (JSON only; fitted cases).
    pub checks: Vec<FitCheck>,
    /// The replay's warnings.
    pub warnings: Vec<String>,
    /// Whether a warning names the broken camera (`None`: no fault).
    pub fault_named: Option<bool>,
    /// Replay wall time (ms).
    pub replay_ms: f64,
}

/// Counts over a set of cases.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Counts {
    /// Cases.
    pub cases: usize,
    /// Fitted (exit 0).
    pub fitted: usize,
    /// Refused or failed (exit ≠ 0).
    pub failed: usize,
    /// Flips written with exit 0.
    pub silent_flips: usize,
    /// Fitted cases that needed a retry (a check failed, or a rival facing).
    pub retried: usize,
    /// Fitted cases with at least one warning.
    pub warned: usize,
    /// Faulty cases whose broken camera a warning names, of the faulty
    /// cases that were fitted.
    pub fault_named: (usize, usize),
    /// Mean per-vertex error of the fitted cases without a flip (mm).
    pub vertex_mean_mm: f64,
    /// Median replay time (ms).
    pub median_replay_ms: f64,
}

fn counts<'a>(cases: impl Iterator<Item = &'a CaseResult>) -> Counts {
    let mut c = Counts::default();
    let mut errors = Vec::new();
    let mut times = Vec::new();
    for r in cases {
        c.cases += 1;
        times.push(r.replay_ms);
        if r.exit_code != 0 {
            c.failed += 1;
            continue;
        }
        c.fitted += 1;
        c.silent_flips += usize::from(r.silent_flip);
        c.retried += usize::from(r.attempts > 1);
        c.warned += usize::from(!r.warnings.is_empty());
        if let Some(named) = r.fault_named {
            c.fault_named.1 += 1;
            c.fault_named.0 += usize::from(named);
        }
        if !r.silent_flip {
            errors.extend(r.vertex_mean_mm);
        }
    }
    c.vertex_mean_mm = if errors.is_empty() {
        f64::NAN
    } else {
        errors.iter().sum::<f64>() / errors.len() as f64
    };
    times.sort_by(f64::total_cmp);
    c.median_replay_ms = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
    c
}

/// A whole sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobustnessRun {
    /// Population seed.
    pub seed: u64,
    /// First case.
    pub first: usize,
    /// The software that ran it.
    pub software: String,
    /// The date it ran (UTC).
    pub date: String,
    /// Wall time (s).
    pub seconds: f64,
    /// Every case.
    pub total: Counts,
    /// Per rig, in [`BUILTIN_RIGS`] order.
    pub per_rig: Vec<(String, Counts)>,
    /// Per turn, in [`TURNS_DEG`] order.
    pub per_turn: Vec<(f64, Counts)>,
    /// Per fault kind.
    pub per_fault: Vec<(String, Counts)>,
    /// Every case, in index order.
    pub cases: Vec<CaseResult>,
}

fn fault_kind(f: &CameraFault) -> &'static str {
    match f {
        CameraFault::None => "none",
        CameraFault::Dropped { .. } => "dropped",
        CameraFault::DepthScale { .. } => "depth_scale",
        CameraFault::LensCap { .. } => "lens_cap",
    }
}

/// The sensor-noise seed of case `k` (its own stream, apart from the
/// accuracy benchmark's).
fn sensor_seed(seed: u64, k: usize) -> u64 {
    (seed ^ EVALUATION_SALT.rotate_left(29))
        .wrapping_mul(0xD1B5_4A32_D192_ED03)
        .wrapping_add(k as u64)
}

/// Runs the sweep (module docs) in `out` (created). `progress(done, total,
/// last)` after each case. Errors only when the sweep itself cannot go on.
pub fn run_robustness(
    model: &Model,
    generator: &EvalGenerator<'_>,
    options: &RobustnessOptions,
    out: &Path,
    progress: &dyn Fn(usize, usize, &CaseResult),
) -> Result<RobustnessRun, EvalError> {
    let started = Instant::now();
    if options.count == 0 {
        return Err(super::bad("options", "count", "expected at least one case"));
    }
    let encoding = super::local_encoding(model)?;
    let work = out.join("cases");
    for dir in [out, &work] {
        std::fs::create_dir_all(dir).map_err(|source| EvalError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    let mut cases = Vec::with_capacity(options.count);
    for n in 0..options.count {
        let case = plan(options.first + n);
        let rig = crate::calib::builtin::builtin(case.rig)
            .map(|b| b.rig())
            .ok_or_else(|| super::bad("plan", "rig", case.rig))?;
        let subject =
            generator.subject_turned(options.seed, case.band, case.index, Some(case.turn_deg))?;
        let session = work.join(format!("{:04}-session", case.index));
        let replay = work.join(format!("{:04}-replay", case.index));
        for dir in [&session, &replay] {
            if dir.exists() {
                std::fs::remove_dir_all(dir).map_err(|source| EvalError::Io {
                    path: dir.clone(),
                    source,
                })?;
            }
        }
        write_subject_session(
            &session,
            &rig,
            None,
            &subject,
            sensor_seed(options.seed, case.index),
        )?;
        apply_fault(&session, case.fault)?;
        let t = Instant::now();
        let replayed = replay_session(&session, model, &replay, &options.replay);
        let replay_ms = t.elapsed().as_secs_f64() * 1e3;
        let mut result = CaseResult {
            case: case.clone(),
            stature_m: subject.person.stature,
            bmi: subject.person.bmi,
            pose_tags: subject.person.pose_tags.clone(),
            exit_code: 0,
            message: None,
            vertex_mean_mm: None,
            facing_error_deg: None,
            silent_flip: false,
            attempts: 0,
            first_failed: Vec::new(),
            fits: Vec::new(),
            feet: None,
            checks: Vec::new(),
            warnings: Vec::new(),
            fault_named: None,
            replay_ms,
        };
        match replayed {
            Ok(report) => {
                let truth =
                    Truth::new(&subject.mesh, &subject.canonical, encoding).map_err(|reason| {
                        super::bad(format!("case {}", case.index), "truth", reason)
                    })?;
                let score = score_fit(&report, &truth, generator.trunk_vertices());
                result.vertex_mean_mm = Some(score.vertex.mean_mm);
                result.facing_error_deg = Some(score.facing_error_deg);
                result.silent_flip = score.flip;
                result.attempts = report.fit.attempts.len();
                result.fits = report.fit.attempts.clone();
                result.feet = report.fit.facing_evidence;
                result.checks = report.fit.checks.checks.clone();
                result.first_failed = report
                    .fit
                    .attempts
                    .first()
                    .map(|a| a.failed.clone())
                    .unwrap_or_default();
                result.fault_named = case.fault.camera().map(|c| {
                    let name = format!("camera {c}");
                    report.warnings.iter().any(|w| w.contains(&name))
                });
                result.warnings = report.warnings;
            }
            Err(e) => {
                result.exit_code = match e.class() {
                    ErrorClass::BadInput => 2,
                    ErrorClass::Runtime => 1,
                };
                result.message = Some(e.to_string());
            }
        }
        if !options.keep {
            for dir in [&session, &replay] {
                let _ = std::fs::remove_dir_all(dir);
            }
        }
        progress(n + 1, options.count, &result);
        cases.push(result);
    }
    if !options.keep {
        let _ = std::fs::remove_dir(&work);
    }
    let per_rig = BUILTIN_RIGS
        .iter()
        .map(|b| {
            (
                b.name.to_string(),
                counts(cases.iter().filter(|c| c.case.rig == b.name)),
            )
        })
        .filter(|(_, c)| c.cases > 0)
        .collect();
    let per_turn = TURNS_DEG
        .iter()
        .map(|&t| (t, counts(cases.iter().filter(|c| c.case.turn_deg == t))))
        .filter(|(_, c)| c.cases > 0)
        .collect();
    let per_fault = ["none", "dropped", "depth_scale", "lens_cap"]
        .iter()
        .map(|&k| {
            (
                k.to_string(),
                counts(cases.iter().filter(|c| fault_kind(&c.case.fault) == k)),
            )
        })
        .filter(|(_, c)| c.cases > 0)
        .collect();
    Ok(RobustnessRun {
        seed: options.seed,
        first: options.first,
        software: format!("scanbooth {}", env!("CARGO_PKG_VERSION")),
        date: crate::model::statistical::utc_date_today(),
        seconds: started.elapsed().as_secs_f64(),
        total: counts(cases.iter()),
        per_rig,
        per_turn,
        per_fault,
        cases,
    })
}

/// One row per case.
pub fn cases_csv(run: &RobustnessRun) -> Csv {
    let mut csv = Csv::new(&[
        "index",
        "rig",
        "band",
        "turn_deg",
        "fault",
        "stature_mm",
        "bmi",
        "pose_tags",
        "exit_code",
        "vertex_mean_mm",
        "facing_error_deg",
        "silent_flip",
        "attempts",
        "first_failed_checks",
        "fault_named",
        "warnings",
        "replay_ms",
        "message",
    ]);
    for r in &run.cases {
        csv.push(vec![
            r.case.index.to_string(),
            r.case.rig.to_string(),
            r.case.band.name().to_string(),
            cell(r.case.turn_deg),
            r.case.fault.label(),
            cell(f64::from(r.stature_m) * 1e3),
            cell(r.bmi),
            r.pose_tags.join(" "),
            r.exit_code.to_string(),
            r.vertex_mean_mm.map_or(String::new(), cell),
            r.facing_error_deg.map_or(String::new(), cell),
            r.silent_flip.to_string(),
            r.attempts.to_string(),
            r.first_failed.join(" "),
            r.fault_named.map_or(String::new(), |b| b.to_string()),
            r.warnings.len().to_string(),
            cell(r.replay_ms),
            text(r.message.as_deref().unwrap_or("")),
        ]);
    }
    csv
}

fn table(out: &mut String, what: &str, rows: &[(String, &Counts)]) {
    let _ = writeln!(
        out,
        "| {what} | cases | fitted | refused | silent flips | retried | warned | faulty camera named | per-vertex mean (mm) | median replay (s) |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|");
    for (name, c) in rows {
        let _ = writeln!(
            out,
            "| {name} | {} | {} | {} | {} | {} | {} | {}/{} | {:.2} | {:.2} |",
            c.cases,
            c.fitted,
            c.failed,
            c.silent_flips,
            c.retried,
            c.warned,
            c.fault_named.0,
            c.fault_named.1,
            c.vertex_mean_mm,
            c.median_replay_ms / 1e3
        );
    }
    let _ = writeln!(out);
}

/// The summary as Markdown (docs/quality.md quotes it).
pub fn summary_markdown(run: &RobustnessRun) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Robustness sweep: {} cases from {} of the evaluation population (seed {}), {}, {}; {:.0} s.\n",
        run.total.cases, run.first, run.seed, run.software, run.date, run.seconds
    );
    let rigs: Vec<(String, &Counts)> = run
        .per_rig
        .iter()
        .map(|(n, c)| (n.clone(), c))
        .chain(std::iter::once(("all".to_string(), &run.total)))
        .collect();
    table(&mut s, "rig", &rigs);
    let turns: Vec<(String, &Counts)> = run
        .per_turn
        .iter()
        .map(|(t, c)| (format!("{t:.0}°"), c))
        .collect();
    table(&mut s, "turn", &turns);
    let faults: Vec<(String, &Counts)> =
        run.per_fault.iter().map(|(n, c)| (n.clone(), c)).collect();
    table(&mut s, "camera fault", &faults);
    let failed: Vec<&CaseResult> = run.cases.iter().filter(|c| c.exit_code != 0).collect();
    if !failed.is_empty() {
        let _ = writeln!(s, "Refused or failed:\n");
        for c in failed {
            let _ = writeln!(
                s,
                "- case {} ({}, {}, turn {:.0}°, {}, stature {:.0} mm, BMI {:.1}; exit {}): {}",
                c.case.index,
                c.case.rig,
                c.case.band.name(),
                c.case.turn_deg,
                c.case.fault.label(),
                f64::from(c.stature_m) * 1e3,
                c.bmi,
                c.exit_code,
                c.message.as_deref().unwrap_or("")
            );
        }
        let _ = writeln!(s);
    }
    let flips: Vec<&CaseResult> = run.cases.iter().filter(|c| c.silent_flip).collect();
    if !flips.is_empty() {
        let _ = writeln!(s, "Silent flips:\n");
        for c in flips {
            let _ = writeln!(
                s,
                "- case {} ({}, turn {:.0}°, {}): facing error {:.0}°, {:.1} mm",
                c.case.index,
                c.case.rig,
                c.case.turn_deg,
                c.case.fault.label(),
                c.facing_error_deg.unwrap_or(f64::NAN),
                c.vertex_mean_mm.unwrap_or(f64::NAN)
            );
        }
    }
    s
}

/// Writes robustness.json, cases.csv and summary.md into `dir`.
pub fn write_robustness(run: &RobustnessRun, dir: &Path) -> Result<Vec<PathBuf>, EvalError> {
    Ok(vec![
        write_json(dir, "robustness", run)?,
        write_csv(dir, "cases", &cases_csv(run))?,
        write_markdown(dir, "summary", &summary_markdown(run))?,
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plan_covers_every_rig_turn_band_and_fault() {
        let cases: Vec<Case> = (0..72).map(plan).collect();
        for b in &BUILTIN_RIGS {
            for t in TURNS_DEG {
                assert!(
                    cases.iter().any(|c| c.rig == b.name && c.turn_deg == t),
                    "{} at {t}°",
                    b.name
                );
            }
        }
        for kind in ["none", "dropped", "depth_scale", "lens_cap"] {
            let n = cases
                .iter()
                .filter(|c| fault_kind(&c.fault) == kind)
                .count();
            assert!(n >= 10, "{kind}: {n}");
        }
        let extreme = cases.iter().filter(|c| c.band == EvalBand::Extreme).count();
        assert_eq!(extreme, 14);
        assert_eq!(plan(7), plan(7));
    }
}
