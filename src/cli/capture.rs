//! `scanbooth capture`: record a session from the simulated rig (or, with
//! the `live` feature, from the rig's V4L2 depth cameras), persisting every
//! frame before processing it.

use super::{CliError, print_json};
use scanbooth::ErrorClass;
use scanbooth::acquire::{DropFrames, Fault, FrameSource, SimOptions, SimulatedRig};
use scanbooth::calib::Rig;
use scanbooth::calib::builtin::resolve_rig;
use scanbooth::geom::TriMesh;
use scanbooth::io::ply::read_ply;
use scanbooth::io::session::{OUTPUTS_DIR, SessionStatus};
use scanbooth::pipeline::{ConcatMerge, NullSink, PipelineOptions, StopHandle, run_capture};
use scanbooth::synth::scan::{ScanOptions, with_floor};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

/// Where the frames come from.
pub enum CaptureSource {
    /// The simulated rig looking at this body mesh (PLY, booth frame, m).
    SimulateBody(PathBuf),
    /// The simulated rig looking at person `person` of the seeded population.
    SimulateSeed { seed: u64, person: usize },
    /// The rig's live cameras (feature `live`).
    #[cfg(feature = "live")]
    Live,
}

/// Options of one capture run.
pub struct CaptureArgs<'a> {
    pub rig: &'a Path,
    pub out: &'a Path,
    pub source: CaptureSource,
    pub fps: f64,
    pub seconds: Option<f64>,
    pub shots: Option<usize>,
    pub faults: &'a [String],
    pub process: bool,
    pub exact: bool,
    /// Fit the last complete shot into SESSION/outputs/ with this model
    /// (`default`: the embedded one); `None`: record and gate only.
    pub fit_model: Option<&'a Path>,
    pub json: bool,
}

fn bad_input(message: String) -> CliError {
    CliError {
        error: anyhow::anyhow!(message),
        class: ErrorClass::BadInput,
    }
}

/// Parses one `--fault` value: `disconnect:CAM@FRAME`,
/// `stall:CAM@FRAME+MILLISECONDS` or `drop:CAM/N` (every Nth frame).
pub fn parse_fault(text: &str) -> Result<Fault, CliError> {
    let bad = || {
        bad_input(format!(
            "--fault {text:?}: expected disconnect:CAM@FRAME, stall:CAM@FRAME+MS or drop:CAM/N"
        ))
    };
    let (kind, rest) = text.split_once(':').ok_or_else(bad)?;
    let num = |s: &str| s.trim().parse::<u64>().map_err(|_| bad());
    match kind {
        "disconnect" => {
            let (cam, frame) = rest.split_once('@').ok_or_else(bad)?;
            Ok(Fault::Disconnect {
                camera: u16::try_from(num(cam)?).map_err(|_| bad())?,
                at_frame: num(frame)?,
            })
        }
        "stall" => {
            let (cam, at) = rest.split_once('@').ok_or_else(bad)?;
            let (frame, ms) = at.split_once('+').ok_or_else(bad)?;
            Ok(Fault::Stall {
                camera: u16::try_from(num(cam)?).map_err(|_| bad())?,
                at_frame: num(frame)?,
                duration: Duration::from_millis(num(ms)?),
            })
        }
        "drop" => {
            let (cam, n) = rest.split_once('/').ok_or_else(bad)?;
            let n = num(n)?;
            if n == 0 {
                return Err(bad());
            }
            Ok(Fault::Drop {
                camera: u16::try_from(num(cam)?).map_err(|_| bad())?,
                frames: DropFrames::EveryNth(n),
            })
        }
        _ => Err(bad()),
    }
}

fn simulated_body(source: &CaptureSource) -> Result<Option<TriMesh>, CliError> {
    match source {
        CaptureSource::SimulateBody(path) => Ok(Some(read_ply(path)?.into_mesh())),
        CaptureSource::SimulateSeed { seed, person } => {
            let p = super::synth::generator(*seed)?.person(*person, None)?;
            Ok(Some(p.mesh))
        }
        #[cfg(feature = "live")]
        CaptureSource::Live => Ok(None),
    }
}

pub fn run(args: CaptureArgs<'_>) -> Result<ExitCode, CliError> {
    // The options first: a typo is reported before any file is read.
    if args.seconds.is_some_and(|s| !(s.is_finite() && s > 0.0)) {
        return Err(bad_input(format!(
            "--seconds {}: expected a positive number",
            args.seconds.unwrap_or_default()
        )));
    }
    let faults: Vec<Fault> = args
        .faults
        .iter()
        .map(|f| parse_fault(f))
        .collect::<Result<_, _>>()?;
    let rig = resolve_rig(args.rig)?;
    let seed = match args.source {
        CaptureSource::SimulateSeed { seed, .. } => seed,
        _ => 0,
    };
    let source: Box<dyn FrameSource> = match simulated_body(&args.source)? {
        Some(mesh) => {
            let scene = with_floor(&mesh, ScanOptions::default().floor_half_size);
            let options = SimOptions {
                fps: args.fps,
                seed,
                sensor: !args.exact,
                faults,
                // A realistic trigger spread: 0.2 ms σ.
                jitter_ns: 200_000.0,
                ..SimOptions::default()
            };
            Box::new(SimulatedRig::new(&rig, &scene, options)?)
        }
        None => live_source(&rig, &faults)?,
    };

    let stop = StopHandle::new();
    let handler_stop = stop.clone();
    // Ctrl-C (and SIGTERM) stop every stage cleanly; the session is
    // finished `interrupted` and stays replayable. A failure to install
    // the handler only loses that convenience.
    if let Err(e) =
        ctrlc::set_handler(move || handler_stop.request("stopped by the operator (Ctrl-C)"))
    {
        eprintln!(
            "capture: warning: Ctrl-C handler not installed ({e}); stop with --seconds/--shots"
        );
    }
    let options = PipelineOptions {
        process: args.process,
        max_shots: args.shots,
        duration: args.seconds.map(Duration::from_secs_f64),
        stop,
        ..PipelineOptions::default()
    };
    eprintln!(
        "capture: {} cameras from {} into {} ({}) …",
        rig.cameras.len(),
        source.describe(),
        args.out.display(),
        match (args.seconds, args.shots) {
            (Some(s), _) => format!("{s} s"),
            (None, Some(n)) => format!("{n} shots"),
            (None, None) => "until Ctrl-C".to_string(),
        }
    );
    let report = run_capture(
        source,
        &rig,
        args.out,
        &options,
        &mut ConcatMerge,
        &mut NullSink,
    )?;
    // The model before the fit, but after the capture: a customer's frames
    // are never lost to a model file that does not load.
    let captured = matches!(
        report.status,
        SessionStatus::Complete | SessionStatus::Interrupted { .. }
    ) && report.shots_persisted > 0;
    // The gate and the fit run only now: every frame is on disk first.
    let fitted = match args.fit_model {
        Some(model) if captured => Some(fit_last_shot(args.out, model)),
        _ => None,
    };
    let quality = match &fitted {
        Some(Ok((shot, body))) => body
            .quality
            .clone()
            .map(|q| (format!("shot {shot}"), q))
            .ok_or_else(|| "the replay ran no gate".to_string()),
        _ => gate_last_shots(args.out),
    };
    if args.json {
        let mut value = serde_json::to_value(&report).map_err(|e| CliError {
            error: e.into(),
            class: ErrorClass::Runtime,
        })?;
        if let serde_json::Value::Object(map) = &mut value {
            map.insert(
                "quality".into(),
                match &quality {
                    Ok((_, q)) => serde_json::to_value(q).unwrap_or(serde_json::Value::Null),
                    Err(_) => serde_json::Value::Null,
                },
            );
        }
        print_json(&value)?;
    } else {
        println!("{report}");
    }
    // With a fit, the replay summary below prints the gate's verdicts.
    let fit_ok = matches!(fitted, Some(Ok(_)));
    match &quality {
        Ok(_) if fit_ok && !args.json => {}
        Ok((shots, q)) => {
            if !args.json {
                println!("quality gate on {shots}:");
                super::replay::print_quality_report(q);
            } else {
                eprintln!("capture: {}", q.verdict_line());
            }
        }
        Err(e) => eprintln!("capture: quality gate not run: {e}"),
    }
    match &fitted {
        Some(Ok((shot, body))) => {
            let out = args.out.join(OUTPUTS_DIR);
            if args.json {
                eprintln!(
                    "capture: shot {shot} fitted: {} files in {}",
                    body.files.len(),
                    out.display()
                );
            } else {
                println!("fit of shot {shot}:");
                super::replay::print_summary(body, &out);
            }
        }
        // The capture itself worked and is on disk: a fit that fails
        // (nobody in the booth, a model file that does not load) is said,
        // and the session can be replayed later.
        Some(Err(e)) => eprintln!(
            "capture: fit not run: {e:#}; the session is recorded: `scanbooth replay {} --out DIR` later",
            args.out.display()
        ),
        None => {}
    }
    // A failed gate is not an error of the tool (docs/quality.md): the
    // exit code says whether the capture worked, the verdict line whether
    // to retake.
    Ok(match report.status {
        SessionStatus::Complete | SessionStatus::Interrupted { .. } => ExitCode::SUCCESS,
        SessionStatus::Recording | SessionStatus::Failed { .. } => ExitCode::from(1),
    })
}

#[cfg(feature = "live")]
fn live_source(rig: &Rig, faults: &[Fault]) -> Result<Box<dyn FrameSource>, CliError> {
    if !faults.is_empty() {
        return Err(bad_input(
            "--fault applies to the simulated rig only".to_string(),
        ));
    }
    Ok(Box::new(scanbooth::acquire::live::device::LiveSource::new(
        rig,
    )?))
}

#[cfg(not(feature = "live"))]
fn live_source(_rig: &Rig, _faults: &[Fault]) -> Result<Box<dyn FrameSource>, CliError> {
    Err(bad_input(
        "live capture needs the `live` feature; use --simulate BODY or --seed S".to_string(),
    ))
}

/// Replays the session's last complete shot (else its last shot) into
/// SESSION/outputs/ with `model_file`: merge, gate, fit, measurements and
/// every output of `scanbooth replay`, report.html included.
fn fit_last_shot(
    dir: &Path,
    model_file: &Path,
) -> Result<(usize, scanbooth::replay::BodyReport), anyhow::Error> {
    use scanbooth::io::session::Session;
    use scanbooth::replay::{ReplayOptions, replay_session};
    let session = Session::open(dir)?;
    let shots = &session.manifest().shots;
    let shot = shots
        .iter()
        .rev()
        .find(|s| s.complete)
        .or(shots.last())
        .map(|s| s.index)
        .ok_or_else(|| anyhow::anyhow!("no shot was persisted"))?;
    let model = super::model::load(model_file).map_err(|e| e.error)?;
    eprintln!(
        "capture: fitting shot {shot} into {} …",
        dir.join(OUTPUTS_DIR).display()
    );
    let options = ReplayOptions {
        shot,
        ..ReplayOptions::default()
    };
    let body = replay_session(dir, &model, &dir.join(OUTPUTS_DIR), &options)?;
    Ok((shot, body))
}

/// The capture quality gate on the last persisted shot, with the one before
/// it (if any) for "standing still": which shots, and the report.
fn gate_last_shots(dir: &Path) -> Result<(String, scanbooth::quality::QualityReport), String> {
    use scanbooth::io::session::Session;
    use scanbooth::quality::{QualityOptions, check_session_shot};
    use scanbooth::register::multiview::merge_session_available;
    let session = Session::open_unverified(dir).map_err(|e| e.to_string())?;
    let Some(last) = session.shot_count().checked_sub(1) else {
        return Err("no shot was persisted".into());
    };
    let fixed = session.manifest().rig.cameras.first().map_or(0, |c| c.id);
    let merged = merge_session_available(
        &session,
        last,
        &Default::default(),
        &Default::default(),
        fixed,
    )
    .map_err(|e| format!("merging shot {last}: {e}"))?;
    let previous = last.checked_sub(1);
    let report = check_session_shot(
        &session,
        last,
        previous,
        &merged.output.cloud,
        &QualityOptions::default(),
    )
    .map_err(|e| e.to_string())?;
    let shots = match previous {
        Some(p) => format!("shot {last} (still: against shot {p})"),
        None => format!("shot {last}"),
    };
    Ok((shots, report))
}
