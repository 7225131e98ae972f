//! `scanbooth eval accuracy`: the booth's accuracy on the evaluation
//! population (`scanbooth::eval::accuracy`), `scanbooth eval robustness`
//! (`super::robustness`), and `scanbooth eval
//! generalization|variance|pose-invariance|clustering|all`: the paper's model
//! evaluation (`scanbooth::eval`). Results as CSV, JSON and PNG in `--out`,
//! progress on stderr, a summary on stdout.

use super::CliError;
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use scanbooth::body::assets::Assets;
use scanbooth::body::population::PopulationOptions;
use scanbooth::calib::builtin::{DEFAULT_RIG, resolve_rig};
use scanbooth::eval::accuracy::output::write_run;
use scanbooth::eval::accuracy::{AccuracyOptions, run_accuracy};
use scanbooth::eval::context::{EncodingKind, EvalContext};
use scanbooth::eval::data::{Dataset, generate, load_dir};
use scanbooth::eval::generalization::{GeneralizationOptions, curve_name, generalization};
use scanbooth::eval::output::{Written, write_all};
use scanbooth::eval::pose_invariance::{PoseInvarianceOptions, pose_invariance};
use scanbooth::eval::{clustering, variance};
use scanbooth::replay::ReplayOptions;
use scanbooth::synth::evaluation::{EvalBand, EvalGenerator};
use scanbooth::synth::people::PeopleGenerator;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// The evaluations.
#[derive(Debug, Subcommand)]
pub enum EvalCommand {
    /// The booth's accuracy on people the model has never seen: N synthetic
    /// sessions of the evaluation population recorded with --rig, replayed
    /// as `scanbooth replay` does and scored against their ground truth
    /// (per vertex, surface, canonical shape, ISO 20685-1 measurements,
    /// stature, facing, failures, times).
    Accuracy(AccuracyArgs),
    /// Where the fit breaks: N cases over every built-in rig, whole-body
    /// turns from −90° to 180°, the extreme band and one camera dropped or
    /// broken, replayed as `scanbooth replay` does; counts flips, refusals
    /// and warnings.
    Robustness(super::robustness::RobustnessArgs),
    /// k-fold generalization curves of vertex, global, local and SCAPE.
    Generalization(PaperArgs),
    /// Total variance, posed vs pose-normalised.
    Variance(PaperArgs),
    /// One person in several poses, local encoding, decoded to one pose.
    PoseInvariance(PaperArgs),
    /// Sizes along the first eigenvector.
    Clustering(PaperArgs),
    /// The paper's four evaluations.
    All(PaperArgs),
}

/// `scanbooth eval accuracy`.
#[derive(Debug, Args)]
pub struct AccuracyArgs {
    /// The rig: a built-in name (booth6, booth6-320x240, booth6-160x120,
    /// ring6, ring6-320x288, ring6-160x144) or a rig file.
    #[arg(long, default_value = DEFAULT_RIG)]
    rig: PathBuf,
    /// The booth as it really is, when --rig is only what it believes (a
    /// rig calibrated by the ball): renders the views, while the sessions
    /// record and replay --rig (a built-in name or a rig file).
    #[arg(long)]
    true_rig: Option<PathBuf>,
    /// People.
    #[arg(long, default_value_t = 60)]
    count: usize,
    /// Population seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Index of the first person (runs can be split and continued).
    #[arg(long, default_value_t = 0)]
    first: usize,
    /// Which band of the population: `standard` (statures over ANSUR II
    /// ±3 SD, BMI 16-45) or `extreme` (statures 1.40-2.10 m beyond ±3 SD
    /// and / or BMI 40-50).
    #[arg(long, value_enum, default_value_t = BandArg::Standard)]
    band: BandArg,
    /// Model file (`default`: the embedded default model).
    #[arg(long, default_value = "default")]
    model: PathBuf,
    /// Output folder (created).
    #[arg(long)]
    out: PathBuf,
    /// Keep every session and replay folder (OUT/sessions, OUT/replays).
    #[arg(long)]
    keep: bool,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// The band of the evaluation population.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BandArg {
    /// Statures over ANSUR II ±3 SD, BMI 16-45.
    Standard,
    /// Statures 1.40-2.10 m beyond ±3 SD and / or BMI 40-50.
    Extreme,
}

/// The paper's evaluations' arguments.
#[derive(Debug, Args)]
pub struct PaperArgs {
    /// A folder of instance meshes (PLY, template topology: the output
    /// of `register --batch` or `synth population`) instead of a
    /// generated population.
    #[arg(long, conflicts_with = "count")]
    data: Option<PathBuf>,
    /// Population seed (generated data, pose invariance) and fold seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Size of the generated population.
    #[arg(long, default_value_t = 100)]
    count: usize,
    /// Output folder (created).
    #[arg(long)]
    out: PathBuf,
    /// Cross-validation folds.
    #[arg(long, default_value_t = 3)]
    folds: usize,
    /// Largest number of eigenvectors of the generalization curves.
    #[arg(long, default_value_t = 60)]
    max_components: usize,
    /// Clusters (sizes) along the first eigenvector.
    #[arg(long, default_value_t = 5)]
    clusters: usize,
    /// The person of the pose-invariance experiment.
    #[arg(long, default_value_t = 0)]
    person: usize,
}

/// Which of the paper's evaluations runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum EvalWhat {
    Generalization,
    Variance,
    PoseInvariance,
    Clustering,
    All,
}

/// Runs `scanbooth eval …`.
pub fn run(command: EvalCommand) -> Result<ExitCode, CliError> {
    let (what, args) = match command {
        EvalCommand::Accuracy(a) => return accuracy(&a),
        EvalCommand::Robustness(a) => return super::robustness::robustness(&a),
        EvalCommand::Generalization(a) => (EvalWhat::Generalization, a),
        EvalCommand::Variance(a) => (EvalWhat::Variance, a),
        EvalCommand::PoseInvariance(a) => (EvalWhat::PoseInvariance, a),
        EvalCommand::Clustering(a) => (EvalWhat::Clustering, a),
        EvalCommand::All(a) => (EvalWhat::All, a),
    };
    paper(what, &args)
}

/// `scanbooth eval accuracy` (module docs).
fn accuracy(a: &AccuracyArgs) -> Result<ExitCode, CliError> {
    let t0 = Instant::now();
    let rig = resolve_rig(&a.rig)?;
    let true_rig = a.true_rig.as_deref().map(resolve_rig).transpose()?;
    let model = super::model::load(&a.model)?;
    let assets = Assets::locate()?;
    let people = PeopleGenerator::new(&assets, PopulationOptions::default())?;
    let generator = EvalGenerator::new(&people);
    let band = match a.band {
        BandArg::Standard => EvalBand::Standard,
        BandArg::Extreme => EvalBand::Extreme,
    };
    let options = AccuracyOptions {
        rig,
        true_rig,
        count: a.count,
        seed: a.seed,
        first: a.first,
        band,
        replay: ReplayOptions::default(),
        keep: a.keep,
    };
    eprintln!(
        "eval accuracy: {} people of band {} (seed {}) on rig {}{} → {}",
        a.count,
        band.name(),
        a.seed,
        options.rig.name,
        options.true_rig.as_ref().map_or(String::new(), |t| format!(
            " (views rendered by {})",
            t.name
        )),
        a.out.display()
    );
    let bar = ProgressBar::with_draw_target(Some(a.count as u64), ProgressDrawTarget::stderr());
    if let Ok(style) =
        ProgressStyle::with_template("accuracy {bar:30} {pos}/{len} {elapsed} (eta {eta}) {msg}")
    {
        bar.set_style(style);
    }
    let run = run_accuracy(&model, &generator, &options, &a.out, &|_, _, last| {
        bar.set_message(match last.fit() {
            Some(f) => format!(
                "person {}: {:.1} mm{}",
                last.person.index,
                f.vertex.mean_mm,
                if f.flip { " FLIP" } else { "" }
            ),
            None => format!("person {}: FAILED", last.person.index),
        });
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    let (files, labelled) = write_run(&run, &a.out)?;
    if a.json {
        super::print_json(&serde_json::to_value(&run.summary).map_err(|e| CliError {
            error: anyhow::anyhow!("summary JSON: {e}"),
            class: scanbooth::ErrorClass::Runtime,
        })?)?;
    } else {
        let s = &run.summary;
        println!(
            "{} people of band {} on {}: {} fitted, {} failed, {} flips",
            s.people,
            run.band.name(),
            run.rig,
            s.fitted,
            s.failures.len(),
            s.flips.len()
        );
        println!(
            "  per vertex (scan pose): mean {:.2} mm, p95 {:.2} mm (worst person {:.2} / {:.2} mm)",
            s.vertex_mean_mm.mean,
            s.vertex_p95_mm.mean,
            s.vertex_mean_mm.worst,
            s.vertex_p95_mm.worst
        );
        println!(
            "  surface: fitted → truth {:.2} mm, truth → fitted {:.2} mm; canonical {:.2} mm",
            s.fit_to_truth_mean_mm.mean, s.truth_to_fit_mean_mm.mean, s.canonical_mean_mm.mean
        );
        println!(
            "  stature: |error| {:.1} mm, within 10 mm {:.0} %; facing |error| {:.1}°",
            s.stature_abs_error_mm.mean,
            100.0 * s.stature_within_10mm,
            s.facing_abs_error_deg.mean
        );
        println!(
            "  measurements within ISO 20685-1: {:.1} %",
            100.0 * s.share_within
        );
        for f in &s.failures {
            println!(
                "  failed: person {} (exit {}): {}",
                f.index, f.exit_code, f.message
            );
        }
        println!(
            "  wrote {} files in {}{}",
            files.len(),
            a.out.display(),
            if labelled {
                ""
            } else {
                " (no font found: plots without labels; install fonts-dejavu-core or set SCANBOOTH_FONT)"
            }
        );
    }
    eprintln!("eval accuracy: done in {:.0} s", t0.elapsed().as_secs_f64());
    Ok(ExitCode::SUCCESS)
}

/// The arguments of the paper's evaluations.
#[derive(Debug)]
struct EvalArgs {
    what: EvalWhat,
    data: Option<PathBuf>,
    seed: u64,
    count: usize,
    out: PathBuf,
    folds: usize,
    max_components: usize,
    clusters: usize,
    person: usize,
}

fn progress(msg: &str) {
    eprintln!("{msg}");
}

fn print_written(w: &Written) {
    println!(
        "  wrote {}, {}, {}{}",
        w.csv.display(),
        w.json.display(),
        w.png.path.display(),
        if w.png.labelled {
            ""
        } else {
            " (no font found: plot without labels; install fonts-dejavu-core or set SCANBOOTH_FONT)"
        }
    );
}

fn dataset(ctx: &EvalContext, args: &EvalArgs) -> Result<Dataset, CliError> {
    Ok(match &args.data {
        Some(dir) => load_dir(dir, ctx.body_vertex_count())?,
        None => generate(ctx, args.count, &progress)?,
    })
}

/// Runs one of the paper's evaluations (module docs).
fn paper(what: EvalWhat, a: &PaperArgs) -> Result<ExitCode, CliError> {
    let args = &EvalArgs {
        what,
        data: a.data.clone(),
        seed: a.seed,
        count: a.count,
        out: a.out.clone(),
        folds: a.folds,
        max_components: a.max_components,
        clusters: a.clusters,
        person: a.person,
    };
    let t0 = Instant::now();
    let assets = Assets::locate()?;
    let ctx = EvalContext::new(&assets, args.seed, &progress)?;
    let out: &Path = &args.out;
    let all = args.what == EvalWhat::All;
    let needs_data = all || args.what != EvalWhat::PoseInvariance;
    let data = if needs_data {
        let d = dataset(&ctx, args)?;
        progress(&format!(
            "eval: {} instances from {} ({:.1} s)",
            d.len(),
            d.source,
            t0.elapsed().as_secs_f64()
        ));
        Some(d)
    } else {
        None
    };
    if let (true, Some(data)) = (all || args.what == EvalWhat::Generalization, &data) {
        let options = GeneralizationOptions {
            folds: args.folds,
            max_components: args.max_components,
            seed: args.seed,
            encodings: EncodingKind::ALL.to_vec(),
        };
        let r = generalization(&ctx, data, &options, &progress)?;
        println!(
            "generalization ({} instances, {} folds, M = 1..{}, {:.0} s):",
            r.instances,
            r.folds.len(),
            r.max_components,
            r.seconds
        );
        for c in &r.curves {
            println!(
                "  {:<11} at M = {}: {:.2} mm",
                c.label(),
                r.reference_components,
                c.errors_mm
                    .get(r.reference_components.saturating_sub(1))
                    .copied()
                    .unwrap_or(f64::NAN)
            );
        }
        for reach in &r.reach {
            println!(
                "  {} reaches {}'s {:.2} mm at M = {}",
                curve_name(reach.encoding, reach.scape_features),
                reach.reference.name(),
                reach.reference_mm,
                reach
                    .components
                    .map_or(format!("> {}", r.max_components), |m| m.to_string())
            );
        }
        print_written(&write_all(
            out,
            "generalization",
            &r,
            &r.to_csv(),
            &r.chart(),
        )?);
    }
    if let (true, Some(data)) = (all || args.what == EvalWhat::Variance, &data) {
        let r = variance::variance(&ctx, data, &progress)?;
        println!(
            "variance ({} instances, m², common basis R^3N):",
            r.instances
        );
        for s in &r.sets {
            println!(
                "  {:<18} total {:.6} m² ({:.1} mm² per vertex; centred {:.6} m²)",
                s.name, s.total_m2, s.per_vertex_mm2, s.centred_total_m2
            );
        }
        println!(
            "  ratio normalised/posed {:.3} (local {:.3}, centred {:.3})",
            r.ratio, r.ratio_local, r.ratio_centred
        );
        print_written(&write_all(out, "variance", &r, &r.to_csv(), &r.chart())?);
    }
    if all || args.what == EvalWhat::PoseInvariance {
        let options = PoseInvarianceOptions {
            person: args.person,
            ..Default::default()
        };
        let r = pose_invariance(&ctx, &options, &progress)?;
        println!(
            "pose invariance (person {}, {} poses): mean {:.3} mm, max {:.2} mm, {:.0} % of vertices < 1 mm; into the first pose {:.3} mm",
            r.person,
            r.poses.len(),
            r.mean_mm,
            r.max_mm,
            r.fraction_below_1mm * 100.0,
            r.mean_mm_first_pose
        );
        for g in r.regions.iter().take(5) {
            println!(
                "  {:<18} {:>5} vertices: mean {:.2} mm, max {:.2} mm ({:.0} % of the error)",
                g.bone,
                g.vertices,
                g.mean_mm,
                g.max_mm,
                g.share * 100.0
            );
        }
        print_written(&write_all(
            out,
            "pose_invariance",
            &r,
            &r.to_csv(),
            &r.chart(),
        )?);
    }
    if let (true, Some(data)) = (all || args.what == EvalWhat::Clustering, &data) {
        let r = clustering::clustering(&ctx, data, args.clusters, &progress)?;
        println!(
            "clustering ({} instances, {} clusters; first component {:.0} % of the variance):",
            r.instances,
            r.clusters.len(),
            r.first_component_share * 100.0
        );
        for c in &r.clusters {
            println!(
                "  cluster {} at {:+.2} SD: {} people; representative stature {:.0} mm, waist {:.0} mm, buttock {:.0} mm",
                c.index,
                c.coefficient_sd,
                c.size,
                c.representative.stature_mm,
                c.representative.waist_mm,
                c.representative.buttock_mm
            );
        }
        print_written(&write_all(out, "clustering", &r, &r.to_csv(), &r.chart())?);
    }
    println!("eval: done in {:.0} s", t0.elapsed().as_secs_f64());
    Ok(ExitCode::SUCCESS)
}
