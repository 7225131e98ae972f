//! `scanbooth eval generalization|variance|pose-invariance|clustering|all`:
//! the paper's evaluation (`scanbooth::eval`), results as CSV, JSON and PNG
//! in `--out`, progress on stderr, a summary on stdout.

use super::CliError;
use scanbooth::body::assets::Assets;
use scanbooth::eval::context::{EncodingKind, EvalContext};
use scanbooth::eval::data::{Dataset, generate, load_dir};
use scanbooth::eval::generalization::{GeneralizationOptions, curve_name, generalization};
use scanbooth::eval::output::{Written, write_all};
use scanbooth::eval::pose_invariance::{PoseInvarianceOptions, pose_invariance};
use scanbooth::eval::{clustering, variance};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Which evaluation `scanbooth eval` runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum EvalWhat {
    /// k-fold generalization curves of vertex, global, local and SCAPE.
    Generalization,
    /// Total variance, posed vs pose-normalised.
    Variance,
    /// One person in several poses, local encoding, decoded to one pose.
    PoseInvariance,
    /// Sizes along the first eigenvector.
    Clustering,
    /// All four.
    All,
}

/// The arguments of `scanbooth eval`.
#[derive(Debug)]
pub struct EvalArgs {
    /// Which evaluation.
    pub what: EvalWhat,
    /// A folder of instance meshes instead of a generated population.
    pub data: Option<PathBuf>,
    /// Population seed (also the fold split's).
    pub seed: u64,
    /// Generated population size.
    pub count: usize,
    /// Output folder.
    pub out: PathBuf,
    /// Cross-validation folds.
    pub folds: usize,
    /// Largest eigenvector count.
    pub max_components: usize,
    /// Clusters.
    pub clusters: usize,
    /// Person of the pose-invariance experiment.
    pub person: usize,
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

/// Runs `scanbooth eval` (module docs).
pub fn run(args: &EvalArgs) -> Result<ExitCode, CliError> {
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
