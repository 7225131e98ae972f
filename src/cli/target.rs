//! The calibration ball: `scanbooth capture --target ball`, `scanbooth
//! calib target SESSION --rig IN --out OUT` and `scanbooth synth target`.
//! Parsing and printing only; the work is in `scanbooth::calib::target`
//! and `scanbooth::synth::target`.

use super::{CliError, print_json};
use scanbooth::ErrorClass;
use scanbooth::acquire::ball::{BallHandle, BallRigOptions, SimulatedBallRig};
use scanbooth::acquire::operator::SimulatedOperator;
use scanbooth::acquire::{CameraStream, FrameSource, SystemClock};
use scanbooth::calib::builtin::resolve_rig;
use scanbooth::calib::target::capture::{
    BallCaptureOptions, BallCaptureReport, BallSession, HoldRequest, Operator, Progress,
    ShotOutcome, capture_ball,
};
use scanbooth::calib::target::{
    CalibrateOptions, Gauge, PlanOptions, TargetError, TargetReport, calibrate_session,
    plan_positions, write_target_rig,
};
use scanbooth::calib::{ExtrinsicError, Rig};
use scanbooth::synth::sensor::perturb_rig;
use scanbooth::synth::target::{
    Corruption, TargetSessionOptions, held_at, write_target_session, write_target_truth,
};
use std::io::BufRead;
use std::path::Path;
use std::process::ExitCode;
use std::time::Duration;

/// σ of where the simulated operator holds the ball around the asked
/// position (m, per axis).
const SIMULATED_HOLD_SIGMA_M: f64 = 0.03;
/// Chance that the simulated operator has not brought the ball in at a
/// first ask (the capture then re-asks).
const SIMULATED_MISS_PROBABILITY: f64 = 0.1;

fn bad_input(message: String) -> CliError {
    CliError {
        error: anyhow::anyhow!(message),
        class: ErrorClass::BadInput,
    }
}

fn check_out_parent(out: &Path) -> Result<(), CliError> {
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty())
        && !parent.is_dir()
    {
        return Err(bad_input(format!(
            "--out {}: the folder {} does not exist",
            out.display(),
            parent.display()
        )));
    }
    Ok(())
}

/// `calib target`: solves the rig from the ball session; writes OUT only
/// when no camera is refused (else exit 1, naming each camera and what is
/// missing).
pub fn calibrate(
    session: &Path,
    rig_spec: &Path,
    out: &Path,
    fixed: Option<u16>,
    json: bool,
) -> Result<ExitCode, CliError> {
    check_out_parent(out)?;
    let rig = resolve_rig(rig_spec)?;
    let mut options = CalibrateOptions::default();
    options.solve.gauge = fixed.map_or(Gauge::Floor, Gauge::Camera);
    eprintln!(
        "calib target: {} with rig {} ({} cameras, ball {:.0} mm) …",
        session.display(),
        rig_spec.display(),
        rig.cameras.len(),
        rig.calibration_target().ball_diameter * 1e3
    );
    let output = calibrate_session(session, &rig, &options)?;
    if json {
        print_json(&output.report)?;
    } else {
        print_table(&output.report);
    }
    write_target_rig(&output, out)?;
    if !json {
        println!(
            "wrote the calibrated rig to {} (marked: calibrated with the ball, {:.2} mm RMS)",
            out.display(),
            output.report.residual_mm
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn print_table(r: &TargetReport) {
    println!(
        "calibrated with the {:.0} mm ball from {} shots: {} positions used, gauge {} ({} floors), residual {:.2} mm RMS, {} iterations",
        r.ball_diameter_mm,
        r.shots,
        r.positions,
        r.gauge,
        r.floors_used,
        r.residual_mm,
        r.iterations
    );
    println!(
        "  camera  verdict     seen  used  residual    correction           1σ                 floor height  tilt"
    );
    for c in &r.cameras {
        let floor = match (c.floor_height_mm, c.floor_tilt_deg) {
            (Some(h), Some(t)) => format!("{h:+9.1} mm  {t:5.2}°"),
            _ => "        —".to_string(),
        };
        if c.verdict == "refused" {
            println!(
                "  {:>6}  {:<10}  {:>4}  {:>4}  {:>9}  {:>17}  {:>16}  {}",
                c.camera, c.verdict, c.detections, c.positions, "—", "—", "—", floor
            );
            continue;
        }
        println!(
            "  {:>6}  {:<10}  {:>4}  {:>4}  {:>6.2} mm  {:>6.2}° {:>6.1} mm  {:>6.3}° {:>5.2} mm  {}",
            c.camera,
            c.verdict,
            c.detections,
            c.positions,
            c.residual_mm,
            c.correction_deg,
            c.correction_mm,
            c.sigma_deg,
            c.sigma_mm,
            floor
        );
    }
    for c in &r.cameras {
        for w in &c.warnings {
            println!("warning: {w}");
        }
    }
    for why in &r.refusals {
        println!("REFUSED: {why}");
    }
}

/// The operator at the console: prints each instruction and the progress
/// on stderr; with `wait`, waits for Enter before each shot; with a
/// simulated operator inside, that one moves the simulated ball.
struct ConsoleOperator {
    wait: bool,
    simulated: Option<SimulatedOperator>,
}

impl Operator for ConsoleOperator {
    fn hold(&mut self, request: &HoldRequest<'_>) -> Result<(), TargetError> {
        let again = if request.attempt > 0 {
            format!(" (again: {})", request.reason)
        } else {
            String::new()
        };
        eprintln!(
            "[{:>2}/{}] {}{again}",
            request.position.index + 1,
            request.of,
            request.position.instruction
        );
        if self.wait {
            eprint!("        press Enter when the ball is there and still … ");
            let mut line = String::new();
            std::io::stdin()
                .lock()
                .read_line(&mut line)
                .map_err(|source| TargetError::Write {
                    path: "<stdin>".into(),
                    source,
                })?;
        }
        match &mut self.simulated {
            Some(op) => op.hold(request),
            None => Ok(()),
        }
    }

    fn shot_done(&mut self, outcome: &ShotOutcome, progress: &Progress) {
        let seen: Vec<String> = outcome.seen_by.iter().map(u16::to_string).collect();
        let off = outcome
            .offset_m
            .map(|m| format!(", {:.0} mm from the asked place", m * 1e3))
            .unwrap_or_default();
        eprintln!(
            "        shot {}: seen by camera(s) [{}]{off} — {}; {}/{} positions, {}/{} camera pairs covered",
            outcome.shot,
            seen.join(" "),
            if outcome.accepted { "ok" } else { "too few" },
            progress.done,
            progress.total,
            progress.pairs_covered,
            progress.pairs_total
        );
    }
}

/// `capture --target ball`: the ball session, the simulated booth with
/// `seed` (live cameras without it, feature `live`).
pub fn capture(
    rig_spec: &Path,
    out: &Path,
    seed: Option<u64>,
    fps: f64,
    exact: bool,
    json: bool,
) -> Result<ExitCode, CliError> {
    let rig = resolve_rig(rig_spec)?;
    let radius = rig.calibration_target().radius();
    let mut options = BallCaptureOptions::default();
    let (recorded, streams, operator, simulated_truth) = match seed {
        Some(seed) => {
            // The booth's true poses are the rig; it believes the rig with
            // each camera's `extrinsic_error` drawn (synth session's rule).
            let recorded = perturb_rig(&rig, seed)?;
            let handle = BallHandle::default();
            let source = SimulatedBallRig::new(
                &rig,
                handle.clone(),
                BallRigOptions {
                    fps,
                    seed,
                    sensor: !exact,
                    corruption: Corruption::default(),
                },
            )?;
            let streams = Box::new(source).into_streams()?;
            options.settle = Duration::ZERO;
            let operator = ConsoleOperator {
                wait: false,
                simulated: Some(SimulatedOperator::new(
                    handle,
                    radius,
                    SIMULATED_HOLD_SIGMA_M,
                    SIMULATED_MISS_PROBABILITY,
                    seed,
                )),
            };
            let truth = (recorded != rig).then(|| rig.clone());
            (recorded, streams, operator, truth)
        }
        None => {
            let streams = live_streams(&rig)?;
            let operator = ConsoleOperator {
                wait: true,
                simulated: None,
            };
            (rig.clone(), streams, operator, None)
        }
    };
    let plan = plan_positions(&recorded, radius, &PlanOptions::default());
    for s in &plan.shortfalls {
        eprintln!("capture: plan: {s}");
    }
    eprintln!(
        "capture: {} positions for the {:.0} mm ball, each to be seen by at least {} cameras; recording into {}",
        plan.positions.len(),
        2e3 * radius,
        options.min_cameras,
        out.display()
    );
    let mut operator = operator;
    let id = out
        .file_name()
        .map_or_else(|| "ball".to_string(), |n| n.to_string_lossy().into_owned());
    let report = capture_ball(
        streams,
        BallSession {
            rig: &recorded,
            plan: &plan,
            dir: out,
            id: &id,
        },
        &mut operator,
        &SystemClock,
        &options,
    )?;
    if let (Some(truth), Some(op)) = (&simulated_truth, &operator.simulated) {
        write_target_truth(out, truth, op.held())?;
    }
    if json {
        print_json(&report)?;
    } else {
        print_capture_summary(&report, out, rig_spec);
    }
    Ok(ExitCode::SUCCESS)
}

fn print_capture_summary(r: &BallCaptureReport, out: &Path, rig_spec: &Path) {
    let reasked = r.shots.iter().filter(|s| s.attempt > 0).count();
    println!(
        "recorded {} shots for {} positions into {} ({} re-asked, {} given up: {:?})",
        r.shots.len(),
        r.plan.positions.len(),
        out.display(),
        reasked,
        r.given_up.len(),
        r.given_up
    );
    let per: Vec<String> = r
        .progress
        .per_camera
        .iter()
        .map(|(c, n)| format!("{c}: {n}"))
        .collect();
    println!("positions seen per camera: {}", per.join(", "));
    println!(
        "camera pairs with at least 3 shared positions: {}/{}",
        r.progress.pairs_covered, r.progress.pairs_total
    );
    for f in &r.failed_cameras {
        println!("camera failed: {f}");
    }
    println!(
        "next: scanbooth calib target {} --rig {} --out CALIBRATED.json",
        out.display(),
        rig_spec.display()
    );
}

#[cfg(feature = "live")]
fn live_streams(rig: &Rig) -> Result<Vec<Box<dyn CameraStream>>, CliError> {
    let source = scanbooth::acquire::live::device::LiveSource::new(rig)?;
    Ok(Box::new(source).into_streams()?)
}

#[cfg(not(feature = "live"))]
fn live_streams(_rig: &Rig) -> Result<Vec<Box<dyn CameraStream>>, CliError> {
    Err(bad_input(
        "capture --target ball: give --seed S for the simulated booth (live cameras need the `live` feature)".to_string(),
    ))
}

/// `synth target`: a ball session at the plan's positions, rendered with
/// the rig, recorded with the rig perturbed by `perturb` (σ degrees, σ mm
/// per camera; `perturb_rig`), with the ground truth beside it.
#[allow(clippy::too_many_arguments)]
pub fn synth_session(
    rig_spec: &Path,
    seed: u64,
    perturb_deg: f64,
    perturb_mm: f64,
    outliers: f64,
    missing: f64,
    exact: bool,
    out: &Path,
) -> Result<ExitCode, CliError> {
    for (name, v) in [("--perturb-deg", perturb_deg), ("--perturb-mm", perturb_mm)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(bad_input(format!("{name} {v}: expected a number ≥ 0")));
        }
    }
    let mut rig: Rig = resolve_rig(rig_spec)?;
    if perturb_deg > 0.0 || perturb_mm > 0.0 {
        for c in &mut rig.cameras {
            c.sensor.extrinsic_error = Some(ExtrinsicError {
                rotation_deg: perturb_deg,
                translation: perturb_mm * 1e-3,
            });
        }
    }
    let recorded = perturb_rig(&rig, seed)?;
    let radius = rig.calibration_target().radius();
    let plan = plan_positions(&recorded, radius, &PlanOptions::default());
    let balls: Vec<_> = plan
        .positions
        .iter()
        .map(|p| {
            held_at(
                p.centre,
                radius,
                SIMULATED_HOLD_SIGMA_M,
                seed ^ ((p.index as u64) << 20),
            )
        })
        .collect();
    let id = out
        .file_name()
        .map_or_else(|| "ball".to_string(), |n| n.to_string_lossy().into_owned());
    eprintln!(
        "synth target: {} positions of the {:.0} mm ball through {} ({} cameras) into {} …",
        balls.len(),
        2e3 * radius,
        rig.name,
        rig.cameras.len(),
        out.display()
    );
    write_target_session(
        out,
        &id,
        &rig,
        &recorded,
        &balls,
        &TargetSessionOptions {
            seed,
            sensor: !exact,
            corruption: Corruption { outliers, missing },
        },
    )?;
    println!(
        "wrote {} ({} shots; the true rig and ball centres in {}/ground_truth/)",
        out.display(),
        balls.len(),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}
