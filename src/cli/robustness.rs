//! `scanbooth eval robustness`: the robustness sweep
//! (`scanbooth::eval::robustness`): flips, refusals and warnings over every
//! rig, whole-body turns, the extreme band and broken cameras.

use super::CliError;
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use scanbooth::body::assets::Assets;
use scanbooth::body::population::PopulationOptions;
use scanbooth::eval::robustness::{RobustnessOptions, run_robustness, write_robustness};
use scanbooth::replay::ReplayOptions;
use scanbooth::synth::evaluation::EvalGenerator;
use scanbooth::synth::people::PeopleGenerator;
use std::path::PathBuf;
use std::process::ExitCode;

/// `scanbooth eval robustness`.
#[derive(Debug, Args)]
pub struct RobustnessArgs {
    /// Cases (each a person on one of the six built-in rigs, turned, maybe
    /// with a broken camera; docs/quality.md "The robustness sweep").
    #[arg(long, default_value_t = 300)]
    count: usize,
    /// Population seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Index of the first case (runs can be split and continued).
    #[arg(long, default_value_t = 0)]
    first: usize,
    /// Model file (`default`: the embedded default model).
    #[arg(long, default_value = "default")]
    model: PathBuf,
    /// Output folder (created).
    #[arg(long)]
    out: PathBuf,
    /// Keep every session and replay folder (OUT/cases).
    #[arg(long)]
    keep: bool,
}

/// Runs the sweep and prints its totals.
pub fn robustness(a: &RobustnessArgs) -> Result<ExitCode, CliError> {
    let model = super::model::load(&a.model)?;
    let assets = Assets::locate()?;
    let people = PeopleGenerator::new(&assets, PopulationOptions::default())?;
    let generator = EvalGenerator::new(&people);
    let options = RobustnessOptions {
        count: a.count,
        seed: a.seed,
        first: a.first,
        replay: ReplayOptions::default(),
        keep: a.keep,
    };
    eprintln!(
        "eval robustness: {} cases from {} (seed {}) → {}",
        a.count,
        a.first,
        a.seed,
        a.out.display()
    );
    let bar = ProgressBar::with_draw_target(Some(a.count as u64), ProgressDrawTarget::stderr());
    if let Ok(style) =
        ProgressStyle::with_template("robustness {bar:30} {pos}/{len} {elapsed} (eta {eta}) {msg}")
    {
        bar.set_style(style);
    }
    let run = run_robustness(&model, &generator, &options, &a.out, &|_, _, last| {
        bar.set_message(format!(
            "case {} ({}): {}",
            last.case.index,
            last.case.rig,
            match (last.exit_code, last.silent_flip) {
                (0, true) => "FLIP".to_string(),
                (0, false) => format!("{:.1} mm", last.vertex_mean_mm.unwrap_or(f64::NAN)),
                (code, _) => format!("exit {code}"),
            }
        ));
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    let files = write_robustness(&run, &a.out)?;
    let t = &run.total;
    println!(
        "{} cases: {} fitted, {} refused or failed, {} silent flips, {} retried, {} with warnings; broken camera named in {} of {}",
        t.cases,
        t.fitted,
        t.failed,
        t.silent_flips,
        t.retried,
        t.warned,
        t.fault_named.0,
        t.fault_named.1
    );
    for (rig, c) in &run.per_rig {
        println!(
            "  {rig:<15} {:>3} cases, {:>3} fitted, {:>2} refused, {:>2} silent flips, {:.2} mm",
            c.cases, c.fitted, c.failed, c.silent_flips, c.vertex_mean_mm
        );
    }
    println!(
        "  wrote {} files in {} ({:.0} s)",
        files.len(),
        a.out.display(),
        run.seconds
    );
    Ok(ExitCode::SUCCESS)
}
