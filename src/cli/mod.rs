//! Command-line interface: clap structs and dispatch. Each subcommand lives in
//! its own file and only parses, calls the library and prints.

use clap::{Parser, Subcommand};
use scanbooth::ErrorClass;
use scanbooth::calib::builtin::DEFAULT_RIG;
use scanbooth::error::Classify;
use std::path::PathBuf;
use std::process::ExitCode;

mod calib;
mod capture;
mod eval;
mod generate;
mod info;
mod merge;
mod model;
mod register;
mod replay;
mod rig;
mod robustness;
mod session;
mod synth;
mod target;

/// scanbooth: capture, merge and body-model fitting for an RGB-D scanning booth.
#[derive(Debug, Parser)]
#[command(name = "scanbooth", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Show what a session folder, PLY, OBJ, depth PNG or rig file holds, and every problem found.
    Info {
        /// Session folder, .ply, .obj, .png (16-bit depth) or rig .json.
        path: PathBuf,
        /// Machine-readable JSON on stdout instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Record a session: every frame persisted (fsynced) before it is
    /// processed; then the quality gate and the fit of the last shot into
    /// SESSION/outputs/ (as `replay`). Simulated rig with --simulate BODY.ply
    /// or --seed S. With --target ball: the calibration ball, shot by shot,
    /// telling the operator where to hold it (then `calib target`).
    Capture {
        /// The rig: a built-in rig's name (`scanbooth calib list`) or a rig file.
        #[arg(long, default_value = DEFAULT_RIG)]
        rig: PathBuf,
        /// Record the calibration target instead of a customer: the ball
        /// (the rig's `target`, default 0.20 m), at planned positions,
        /// each shot re-asked when fewer than 3 cameras see it. With
        /// --seed: the simulated booth and operator.
        #[arg(long, value_enum, conflicts_with_all = ["simulate", "seconds", "shots", "faults", "process", "no_fit"])]
        target: Option<TargetArg>,
        /// Output session folder (created owner-only; must not exist or be empty).
        #[arg(long)]
        out: PathBuf,
        /// Simulated rig looking at this body mesh (PLY, booth frame, metres).
        #[arg(long, conflicts_with = "seed")]
        simulate: Option<PathBuf>,
        /// Simulated rig looking at a person of the seeded population (needs
        /// the MakeHuman assets: fixtures/makehuman/fetch); with --target
        /// ball, the seed of the simulated booth and operator.
        #[arg(long)]
        seed: Option<u64>,
        /// Which person of the population (with --seed).
        #[arg(long, default_value_t = 0, requires = "seed")]
        person: usize,
        /// Frames per second of every camera (simulated rig).
        #[arg(long, default_value_t = 30.0)]
        fps: f64,
        /// Stop after this many seconds of capture time, by frame timestamps
        /// (default: 5 s unless --shots is given).
        #[arg(long)]
        seconds: Option<f64>,
        /// Stop after this many persisted shots.
        #[arg(long)]
        shots: Option<usize>,
        /// Inject a fault into the simulated rig (repeatable):
        /// disconnect:CAM@FRAME, stall:CAM@FRAME+MS, drop:CAM/N.
        #[arg(long = "fault")]
        faults: Vec<String>,
        /// Also process and merge shots while capturing (at the calibrated
        /// poses). Off by default: on two cores processing competes with
        /// persistence; `scanbooth merge` processes a shot afterwards.
        #[arg(long)]
        process: bool,
        /// Exact depth (no sensor model) in the simulated rig.
        #[arg(long)]
        exact: bool,
        /// Only record (and gate) the session: no fit of its last shot into
        /// SESSION/outputs/ (e.g. the empty booth for `rig check`).
        #[arg(long)]
        no_fit: bool,
        /// Model file of the fit (`default`: the embedded default model).
        #[arg(long, default_value = "default", conflicts_with = "no_fit")]
        model: PathBuf,
        /// Print the capture report as JSON on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Merge one shot of a session: process every camera's frame, refine the
    /// recorded extrinsics jointly (multi-view ICP), write the cloud (PLY with
    /// normals and camera ids) and OUT.json (the report).
    Merge {
        /// Session folder.
        session: PathBuf,
        /// Output cloud (.ply); the report goes beside it with extension .json.
        #[arg(long)]
        out: PathBuf,
        /// Which shot.
        #[arg(long, default_value_t = 0)]
        shot: usize,
        /// The camera whose pose is kept (default: the rig's first camera).
        #[arg(long)]
        fixed: Option<u16>,
        /// Print the report as JSON on stdout instead of the summary.
        #[arg(long)]
        json: bool,
    },
    /// The booth's main job: merge a recorded shot, fit the body model, and
    /// write the fitted body (PLY, OBJ, GLB), fit.json, measurements
    /// (JSON, CSV, mm) and preview.png into --out.
    Replay {
        /// Session folder.
        session: PathBuf,
        /// Output folder (created owner-only; files in it are replaced).
        #[arg(long)]
        out: PathBuf,
        /// Which shot.
        #[arg(long, default_value_t = 0)]
        shot: usize,
        /// Model file (`default`: the embedded default model).
        #[arg(long, default_value = "default")]
        model: PathBuf,
        /// Also refine the fitted body non-rigidly (LARAP, the fit as the
        /// template): body_refined.ply/.obj and body_refined_canonical.ply.
        #[arg(long)]
        refine: bool,
        /// Print fit.json on stdout instead of the summary.
        #[arg(long)]
        json: bool,
    },
    /// Fit the body model to a merged cloud from elsewhere (PLY, booth
    /// world: metres, +Y up, floor at y = 0) and write the same outputs as
    /// replay. Its units, frame and normals are checked first, each problem
    /// with the option that fixes it; missing or inward normals are fixed.
    Fit {
        /// The cloud (.ply).
        cloud: PathBuf,
        /// The cloud's unit: m, cm or mm.
        #[arg(long, default_value = "m")]
        units: scanbooth::intake::Units,
        /// Which axis points up: y, -y, x, -x, z, -z, or auto (the body's
        /// long axis, head end up).
        #[arg(long, default_value = "y", allow_hyphen_values = true)]
        up: scanbooth::intake::Up,
        /// Where the floor is: 0 (at y = 0) or auto (under the soles).
        #[arg(long, default_value = "0")]
        floor: scanbooth::intake::FloorAt,
        /// Output folder (created owner-only; files in it are replaced).
        #[arg(long)]
        out: PathBuf,
        /// Model file (`default`: the embedded default model).
        #[arg(long, default_value = "default")]
        model: PathBuf,
        /// Also refine the fitted body non-rigidly (LARAP, the fit as the
        /// template): body_refined.ply/.obj and body_refined_canonical.ply.
        #[arg(long)]
        refine: bool,
        /// Print fit.json on stdout instead of the summary.
        #[arg(long)]
        json: bool,
    },
    /// A customer's data on request: purge a session, or anonymise a copy for sharing.
    Session {
        #[command(subcommand)]
        command: session::SessionCommand,
    },
    /// The booth's daily health check of its cameras (run on the empty booth).
    Rig {
        #[command(subcommand)]
        command: RigCommand,
    },
    /// Register the MakeHuman template to a scan (articulated or rigid
    /// start, then LARAP non-rigid ICP) and write it with the template's
    /// topology; --batch registers every *.ply of a folder in parallel.
    Register {
        /// The scan: a cloud with normals or a mesh (PLY, booth world, m, upright).
        #[arg(long, required_unless_present = "batch", conflicts_with = "batch")]
        target: Option<PathBuf>,
        /// Register every *.ply of this folder (NAME.landmarks.json beside a
        /// scan is used as its landmarks).
        #[arg(long)]
        batch: Option<PathBuf>,
        /// Output mesh (.ply); with --batch the output folder (created).
        #[arg(long)]
        out: PathBuf,
        /// Landmarks: JSON list of {"vertex": V, "point": [x, y, z]} (m).
        #[arg(long, conflicts_with = "batch")]
        landmarks: Option<PathBuf>,
        /// The start before LARAP.
        #[arg(long, value_enum, default_value_t = InitArg::Articulated)]
        init: InitArg,
        /// Print the report as JSON on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Rig calibration tools.
    Calib {
        #[command(subcommand)]
        command: CalibCommand,
    },
    /// Synthetic bodies and recorded sessions with ground truth (needs the
    /// MakeHuman assets: fixtures/makehuman/fetch).
    Synth {
        #[command(subcommand)]
        command: SynthCommand,
    },
    /// Evaluation (needs the MakeHuman assets): the booth's accuracy on
    /// people outside the model's span (`eval accuracy`), and the paper's
    /// model evaluation (generalization, variance, pose invariance,
    /// clustering). CSV + JSON + PNG in --out; progress on stderr.
    Eval {
        #[command(subcommand)]
        command: eval::EvalCommand,
    },
    /// Statistical body models: build one from registered meshes, show a
    /// model file, synthesise a body.
    Model {
        #[command(subcommand)]
        command: ModelCommand,
    },
    /// Print the shell completion script (e.g. `scanbooth completions bash
    /// > ~/.local/share/bash-completion/completions/scanbooth`).
    Completions {
        /// The shell.
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
    /// Print the manual page scanbooth(1); with --out, write it and one
    /// page per command into a folder (e.g. ~/.local/share/man/man1).
    Man {
        /// Folder to write scanbooth.1, scanbooth-capture.1, … into.
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

#[derive(Debug, Subcommand)]
enum ModelCommand {
    /// Build a model from a folder of template-topology meshes (*.ply, *.obj:
    /// `scanbooth register --batch` or `scanbooth synth population` output;
    /// *.canonical.ply are skipped).
    Build {
        /// The folder of meshes.
        dir: PathBuf,
        /// The encoding: local, global, vertex or scape.
        #[arg(long, default_value = "local")]
        encoding: String,
        /// The model file to write.
        #[arg(long)]
        out: PathBuf,
        /// Components to keep (default: enough for 95 % of the variance).
        #[arg(long)]
        components: Option<usize>,
        /// Print the model's summary as JSON on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Show a model file: encoding, components, variance explained, sizes, metadata.
    Info {
        /// The model file.
        model: PathBuf,
        /// Machine-readable JSON on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Synthesise a body from shape coefficients (standard deviations) in a pose.
    Sample {
        /// The model file.
        model: PathBuf,
        /// Shape coefficients β1,β2,… in standard deviations (missing = 0).
        #[arg(long, allow_hyphen_values = true)]
        coeffs: Option<String>,
        /// `canonical` or a pose file (JSON, docs/cli.md).
        #[arg(long, default_value = "canonical")]
        pose: String,
        /// Output mesh (.ply or .obj).
        #[arg(long)]
        out: PathBuf,
        /// Print a JSON summary on stdout.
        #[arg(long)]
        json: bool,
    },
}

/// `--target` of `scanbooth capture`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum TargetArg {
    /// A ball of known diameter on a stick.
    Ball,
}

/// `--init` of `scanbooth register`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum InitArg {
    /// Skeleton + skin posed to the scan (per-bone scales), three stages.
    Articulated,
    /// One rigid motion and a uniform scale of the template.
    Rigid,
}

#[derive(Debug, Subcommand)]
enum SynthCommand {
    /// Generate a seeded population of posed adults (PLY meshes + JSON parameters).
    Population {
        /// Number of bodies.
        #[arg(long, default_value_t = 10)]
        count: usize,
        /// Seed of the population (person i depends only on seed and i).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output folder (created; must not exist or be empty).
        #[arg(long)]
        out: PathBuf,
        /// Machine-readable JSON summary on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Record a synthetic calibration-ball session: the ball on its stick
    /// at the capture plan's positions through every camera's sensor model,
    /// recorded with a perturbed rig; the true rig and ball centres in
    /// ground_truth/ (no MakeHuman assets needed).
    Target {
        /// Rig: a built-in name (booth6, ring6-320x288, …) or a rig file.
        #[arg(long, default_value = "booth6")]
        rig: PathBuf,
        /// Seed of the sensor noise, the perturbation and the hand.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Calibration error to record: σ of each camera's rotation (degrees).
        #[arg(long, default_value_t = 0.0)]
        perturb_deg: f64,
        /// Calibration error to record: σ of each camera's centre per axis (mm).
        #[arg(long, default_value_t = 0.0)]
        perturb_mm: f64,
        /// Fraction of pixels replaced by random depths.
        #[arg(long, default_value_t = 0.0)]
        outliers: f64,
        /// Fraction of pixels missing.
        #[arg(long, default_value_t = 0.0)]
        missing: f64,
        /// Exact depth (no sensor model).
        #[arg(long)]
        exact: bool,
        /// Output session folder (created; must not exist or be empty).
        #[arg(long)]
        out: PathBuf,
    },
    /// Record a synthetic session: a body seen by every camera of a rig, with sensor noise.
    Session {
        /// The rig: a built-in rig's name (`scanbooth calib list`) or a rig file.
        #[arg(long, default_value = DEFAULT_RIG)]
        rig: PathBuf,
        /// A body mesh (PLY, booth world, metres) instead of a generated person.
        #[arg(long, conflicts_with = "person")]
        body: Option<PathBuf>,
        /// The empty booth (the floor alone), for `scanbooth rig check`; no
        /// MakeHuman assets needed.
        #[arg(long, conflicts_with_all = ["body", "person"])]
        empty: bool,
        /// With --empty: record a rig with one camera broken (operator
        /// training): missing:CAM, scale:CAM*FACTOR, scale:CAM/FACTOR
        /// (its depth_scale multiplied/divided) or rotate:CAM@DEGREES.
        #[arg(long = "break", requires = "empty")]
        break_spec: Option<String>,
        /// Seed of the population and of the sensor noise.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Which person of the population (index).
        #[arg(long, default_value_t = 0)]
        person: usize,
        /// Seed of the relaxed pose (default: the population's pose of the
        /// person, drawn from --seed and --person): the same person in
        /// another pose.
        #[arg(long, conflicts_with_all = ["body", "empty"])]
        pose_seed: Option<u64>,
        /// Number of shots (default 1; 10 with --empty, so that the frame
        /// rate is measurable).
        #[arg(long)]
        shots: Option<usize>,
        /// Exact depth (no sensor model).
        #[arg(long)]
        exact: bool,
        /// Output session folder (created; must not exist or be empty).
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Debug, Subcommand)]
enum RigCommand {
    /// Check every camera on the empty booth: streaming, frame rate, depth
    /// units and pose from the floor, overlap with its neighbours; a verdict
    /// per camera and what to do (docs/rig-check.md). Exit 0 when no camera
    /// fails (warnings included), 1 when one does.
    Check {
        /// The rig: a built-in rig's name (`scanbooth calib list`) or a rig
        /// file (default: the rig recorded in --session; for live cameras
        /// booth6).
        #[arg(long)]
        rig: Option<PathBuf>,
        /// A recording of the empty booth (`scanbooth capture` or `synth
        /// session --empty`). Without it: the rig's live cameras (feature `live`).
        #[arg(long, required = cfg!(not(feature = "live")))]
        session: Option<PathBuf>,
        /// The frame rate every camera should stream at (frames/s).
        #[arg(long, default_value_t = 30.0)]
        fps: f64,
        /// Seed of the floor search (RANSAC).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Machine-readable JSON on stdout instead of the table.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Debug, Subcommand)]
enum CalibCommand {
    /// List the built-in rigs: every --rig takes one of these names (or a
    /// rig file).
    List {
        /// Machine-readable JSON on stdout instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Show a rig: its cameras (id, size, focal lengths, depth scale, where
    /// each stands and looks) and booth volume.
    Show {
        /// A built-in rig's name (`calib list`) or a rig file.
        rig: PathBuf,
        /// Print the rig as a rig file (JSON) instead: a starting point for
        /// the booth's own calibration.
        #[arg(long)]
        json: bool,
    },
    /// Validate a rig file: every problem, naming camera and field.
    Check {
        /// The rig file (JSON).
        file: PathBuf,
        /// Machine-readable JSON on stdout instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Refine the rig's extrinsics from recorded sessions (one joint
    /// multi-view ICP over all of them); writes OUT only when every camera's
    /// evidence suffices, else says why per camera and exits 1.
    Refine {
        /// Session folders (recorded with the same cameras as --rig).
        #[arg(required = true)]
        sessions: Vec<PathBuf>,
        /// The rig to refine: a built-in rig's name or a rig file.
        #[arg(long)]
        rig: PathBuf,
        /// The refined rig file to write.
        #[arg(long)]
        out: PathBuf,
        /// The camera held still (default: the rig's first camera).
        #[arg(long)]
        fixed: Option<u16>,
        /// Print the report as JSON on stdout instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Calibrate every camera's pose from a ball session (`capture --target
    /// ball`): the ball found in every view, one joint least squares over
    /// all cameras and positions, the gauge fixed by the floor (or by
    /// --fixed); per camera the correction, residual, positions and
    /// verdict. Writes OUT (marked: calibrated by the target) only when the
    /// positions constrain every camera, else names what is missing, exit 1.
    Target {
        /// The ball session.
        session: PathBuf,
        /// The rig: a built-in name or a rig file (its intrinsics and
        /// poses; the session's cameras must be its cameras).
        #[arg(long)]
        rig: PathBuf,
        /// The calibrated rig file to write.
        #[arg(long)]
        out: PathBuf,
        /// Hold this camera still instead of fixing the gauge by the floor.
        #[arg(long)]
        fixed: Option<u16>,
        /// Print the report as JSON on stdout instead of the table.
        #[arg(long)]
        json: bool,
    },
}

/// A failed command: the error to print and its class (the exit code).
pub struct CliError {
    pub error: anyhow::Error,
    pub class: ErrorClass,
}

impl CliError {
    /// 2 for bad input, 1 for a failure while running.
    pub fn exit_code(&self) -> u8 {
        match self.class {
            ErrorClass::BadInput => 2,
            ErrorClass::Runtime => 1,
        }
    }
}

impl<E: Classify + std::error::Error + Send + Sync + 'static> From<E> for CliError {
    fn from(e: E) -> Self {
        CliError {
            class: e.class(),
            error: anyhow::Error::new(e),
        }
    }
}

/// Parses `std::env::args`.
pub fn parse() -> Result<Cli, clap::Error> {
    Cli::try_parse()
}

/// Runs a parsed command. `Ok` carries the exit code (a report with
/// validation problems prints fully and still exits 2).
pub fn run(cli: Cli) -> Result<ExitCode, CliError> {
    match cli.command {
        Command::Info { path, json } => info::run(&path, json),
        Command::Calib {
            command: CalibCommand::List { json },
        } => calib::list(json),
        Command::Calib {
            command: CalibCommand::Show { rig, json },
        } => calib::show(&rig, json),
        Command::Calib {
            command: CalibCommand::Check { file, json },
        } => calib::check(&file, json),
        Command::Calib {
            command:
                CalibCommand::Refine {
                    sessions,
                    rig,
                    out,
                    fixed,
                    json,
                },
        } => calib::refine(&sessions, &rig, &out, fixed, json),
        Command::Calib {
            command:
                CalibCommand::Target {
                    session,
                    rig,
                    out,
                    fixed,
                    json,
                },
        } => target::calibrate(&session, &rig, &out, fixed, json),
        Command::Merge {
            session,
            out,
            shot,
            fixed,
            json,
        } => merge::run(&session, &out, shot, fixed, json),
        Command::Register {
            target,
            batch,
            out,
            landmarks,
            init,
            json,
        } => {
            use scanbooth::register::larap::batch::StartMethod;
            let method = match init {
                InitArg::Articulated => StartMethod::Articulated,
                InitArg::Rigid => StartMethod::Rigid,
            };
            match (batch, target) {
                (Some(dir), _) => register::batch(&dir, &out, method, json),
                (None, Some(target)) => {
                    register::single(&target, &out, landmarks.as_deref(), method, json)
                }
                (None, None) => Err(CliError {
                    error: anyhow::anyhow!("register: give --target SCAN.ply or --batch DIR"),
                    class: ErrorClass::BadInput,
                }),
            }
        }
        Command::Capture {
            rig,
            target: Some(TargetArg::Ball),
            out,
            seed,
            fps,
            exact,
            json,
            ..
        } => target::capture(&rig, &out, seed, fps, exact, json),
        Command::Capture {
            rig,
            target: None,
            out,
            simulate,
            seed,
            person,
            fps,
            seconds,
            shots,
            faults,
            process,
            exact,
            no_fit,
            model,
            json,
        } => {
            let source = match (simulate, seed) {
                (Some(body), _) => capture::CaptureSource::SimulateBody(body),
                (None, Some(seed)) => capture::CaptureSource::SimulateSeed { seed, person },
                #[cfg(feature = "live")]
                (None, None) => capture::CaptureSource::Live,
                #[cfg(not(feature = "live"))]
                (None, None) => {
                    return Err(CliError {
                        error: anyhow::anyhow!(
                            "capture: give --simulate BODY.ply or --seed S (live cameras need the `live` feature)"
                        ),
                        class: ErrorClass::BadInput,
                    });
                }
            };
            let seconds = seconds.or(if shots.is_none() { Some(5.0) } else { None });
            capture::run(capture::CaptureArgs {
                rig: &rig,
                out: &out,
                source,
                fps,
                seconds,
                shots,
                faults: &faults,
                process,
                exact,
                fit_model: (!no_fit).then_some(model.as_path()),
                json,
            })
        }
        Command::Session { command } => session::run(command),
        Command::Rig {
            command:
                RigCommand::Check {
                    rig: rig_file,
                    session,
                    fps,
                    seed,
                    json,
                },
        } => rig::check(rig_file.as_deref(), session.as_deref(), fps, seed, json),
        Command::Replay {
            session,
            out,
            shot,
            model,
            refine,
            json,
        } => replay::replay(&session, &out, shot, &model, refine, json),
        Command::Fit {
            cloud,
            units,
            up,
            floor,
            out,
            model,
            refine,
            json,
        } => replay::fit(
            &cloud,
            &scanbooth::intake::IntakeOptions { units, up, floor },
            &out,
            &model,
            refine,
            json,
        ),
        Command::Eval { command } => eval::run(command),
        Command::Completions { shell } => generate::completions(shell),
        Command::Man { out } => generate::man(out.as_deref()),
        Command::Synth { command } => match command {
            SynthCommand::Target {
                rig,
                seed,
                perturb_deg,
                perturb_mm,
                outliers,
                missing,
                exact,
                out,
            } => target::synth_session(
                &rig,
                seed,
                perturb_deg,
                perturb_mm,
                outliers,
                missing,
                exact,
                &out,
            ),
            SynthCommand::Population {
                count,
                seed,
                out,
                json,
            } => synth::population(count, seed, &out, json),
            SynthCommand::Session {
                rig,
                body,
                empty,
                break_spec,
                seed,
                person,
                pose_seed,
                shots,
                exact,
                out,
            } => {
                if empty {
                    synth::empty_session(
                        &rig,
                        break_spec.as_deref(),
                        seed,
                        shots.unwrap_or(10),
                        exact,
                        &out,
                    )
                } else {
                    synth::session(
                        &rig,
                        body.as_deref(),
                        seed,
                        person,
                        pose_seed,
                        shots.unwrap_or(1),
                        exact,
                        &out,
                    )
                }
            }
        },
        Command::Model { command } => match command {
            ModelCommand::Build {
                dir,
                encoding,
                out,
                components,
                json,
            } => model::build(&dir, &encoding, &out, components, json),
            ModelCommand::Info { model, json } => model::info(&model, json),
            ModelCommand::Sample {
                model,
                coeffs,
                pose,
                out,
                json,
            } => model::sample(&model, coeffs.as_deref(), &pose, &out, json),
        },
    }
}

/// Prints a serialisable value as pretty JSON on stdout.
fn print_json<T: serde::Serialize>(value: &T) -> Result<(), CliError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| CliError {
        error: e.into(),
        class: ErrorClass::Runtime,
    })?;
    println!("{text}");
    Ok(())
}
