//! Builds the committed default model `models/default.sbmodel` with the
//! project's own pipeline (models/README.md has the figures of the last run):
//!
//! 1. `--count` bodies (default 3,000) of the training population of `--seed`
//!    (default 20,270,101; `scanbooth::synth::training`): survey statures and
//!    BMIs, symmetric MakeHuman detail modifiers, relaxed and upright booth
//!    poses, posed by the 163-bone ground-truth rig with DQS;
//! 2. `Model::build` with the local encoding (bone offsets carried), keeping
//!    `--max-components` components (default 150; randomised PCA above 2,000
//!    bodies);
//! 3. the generalization of the model on the evaluation population
//!    (`scanbooth::synth::evaluation`, band standard, seed 1, the first
//!    `--eval-count` people, default 60, and band extreme, the first
//!    `--eval-count / 3`): each truth encoded, projected on the first M
//!    components and decoded in its own frames, mean per-vertex error, for M
//!    from 5 to the maximum — the best any fit can do with M components —
//!    beside the same curve of `--compare MODEL` (default: the model embedded
//!    in this build, i.e. the one being replaced);
//! 4. M chosen from that curve: the smallest M after which 10 more components
//!    gain less than `--knee-mm` (default 0.03 mm) on the standard band
//!    (`--components M` overrides); the model cut to M components, stored as
//!    `--storage` (default `f16`: half the bytes; bodies within ±3 SD move by
//!    0.009 mm mean, 0.05 mm at most;
//!    `scanbooth::model::storage`) is written atomically to `--out` (default `models/default.sbmodel`), the curve as
//!    `WORK/generalization.{json,csv,png}`.
//!
//! ```text
//! cargo run --release --example make_default_model -- [--count N] [--seed S]
//!     [--max-components K] [--components M] [--knee-mm X] [--eval-count E]
//!     [--storage f16|f32] [--compare MODEL] [--work DIR] [--out FILE]
//! cargo run --release --example make_default_model -- --evaluate MODEL [--work DIR]
//! ```
//!
//! `--evaluate MODEL` only replays the three committed person fixtures with
//! MODEL (per-vertex error vs truth and ISO 20685-1 counts, as
//! tests/replay.rs and tests/measure_accuracy.rs assert them).
//!
//! Needs the MakeHuman cache (`fixtures/makehuman/fetch`). Prints the figures
//! as JSON on stdout (also written to `WORK/report.json`).

use glam::Vec3;
use rayon::prelude::*;
use scanbooth::body::assets::Assets;
use scanbooth::body::population::PopulationOptions;
use scanbooth::body::shape::Shaper;
use scanbooth::eval::output::{Csv, cell, write_csv, write_json};
use scanbooth::eval::plot::{Chart, Mark, Series, save_png};
use scanbooth::io::ply::read_ply;
use scanbooth::measure::accuracy::{against_truth, canonical_truth};
use scanbooth::model::encoding::PoseTarget;
use scanbooth::model::statistical::{
    BuildOptions, EncodingKind, Model, ModelEncoder, utc_date_today,
};
use scanbooth::model::storage::ComponentStorage;
use scanbooth::register::larap::eval::vertex_errors;
use scanbooth::replay::{ReplayOptions, replay_session};
use scanbooth::synth::evaluation::{EvalBand, EvalGenerator};
use scanbooth::synth::fixtures::{FIXTURE_POPULATION_SEED, PERSON_FIXTURES};
use scanbooth::synth::people::PeopleGenerator;
use scanbooth::synth::training::{DEFAULT_TRAINING_SEED, TrainingGenerator, TrainingPose};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// The evaluation population's seed used to choose the component count.
const EVAL_SEED: u64 = 1;

fn arg<T: std::str::FromStr>(args: &[String], name: &str) -> Result<Option<T>, String> {
    match args.iter().position(|a| a == name) {
        None => Ok(None),
        Some(k) => {
            let v = args.get(k + 1).ok_or(format!("{name} needs a value"))?;
            // Numbers may be written 20_270_101; paths keep their underscores.
            v.parse()
                .or_else(|_| v.replace('_', "").parse())
                .map(Some)
                .map_err(|_| format!("{name}: not a valid value"))
        }
    }
}

type Error = Box<dyn std::error::Error>;

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let work: PathBuf =
        arg(&args, "--work")?.unwrap_or_else(|| PathBuf::from("target/default-model"));
    std::fs::create_dir_all(&work)?;
    if let Some(file) = arg::<PathBuf>(&args, "--evaluate")? {
        let model = Model::read(&file)?;
        let figures = evaluate_fixtures(&model, &work)?;
        let text = serde_json::to_string_pretty(&figures)?;
        std::fs::write(work.join("evaluate.json"), &text)?;
        println!("{text}");
        return Ok(());
    }
    let count: usize = arg(&args, "--count")?.unwrap_or(3000);
    let seed: u64 = arg(&args, "--seed")?.unwrap_or(DEFAULT_TRAINING_SEED);
    let max_components: usize = arg(&args, "--max-components")?.unwrap_or(150);
    let fixed_components: Option<usize> = arg(&args, "--components")?;
    let knee_mm: f64 = arg(&args, "--knee-mm")?.unwrap_or(0.03);
    let storage_name: String = arg(&args, "--storage")?.unwrap_or_else(|| "f16".into());
    let storage = ComponentStorage::parse(&storage_name)
        .ok_or(format!("--storage: `{storage_name}`, expected f16 or f32"))?;
    let eval_count: usize = arg(&args, "--eval-count")?.unwrap_or(60);
    let out: PathBuf =
        arg(&args, "--out")?.unwrap_or_else(|| PathBuf::from("models/default.sbmodel"));
    if seed == FIXTURE_POPULATION_SEED {
        return Err("that seed is the fixtures' population: the test bodies must not be in the training set".into());
    }
    let compare_file;
    let compare: &Model = match arg::<PathBuf>(&args, "--compare")? {
        Some(p) => {
            compare_file = Model::read(&p)?;
            &compare_file
        }
        None => Model::embedded_default()?,
    };
    let t_all = Instant::now();
    let assets = Assets::locate()?;
    let people = PeopleGenerator::new(&assets, PopulationOptions::default())?;

    // 1. The training bodies.
    let t = Instant::now();
    let training = TrainingGenerator::new(&people);
    let done = AtomicUsize::new(0);
    let subjects: Vec<_> = (0..count)
        .into_par_iter()
        .map(|i| {
            let s = training.subject(seed, i).map_err(|e| e.to_string());
            let n = done.fetch_add(1, Ordering::Relaxed) + 1;
            if n.is_multiple_of(100) {
                eprintln!(
                    "training bodies {n}/{count} ({:.0} s)",
                    t.elapsed().as_secs_f64()
                );
            }
            s
        })
        .collect::<Result<_, _>>()?;
    let synth_s = t.elapsed().as_secs_f64();
    let stats = |f: &dyn Fn(&scanbooth::synth::training::TrainingSubject) -> f64| {
        let v: Vec<f64> = subjects.iter().map(f).collect();
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        serde_json::json!({ "min": lo, "mean": mean, "max": hi })
    };
    let statures = stats(&|s| f64::from(s.person.stature));
    let bmis = stats(&|s| s.person.bmi);
    let heavy = subjects.iter().filter(|s| s.person.bmi >= 40.0).count();
    let upright = subjects
        .iter()
        .filter(|s| s.person.pose_kind == TrainingPose::Upright)
        .count();
    eprintln!("{count} training bodies in {synth_s:.0} s; statures {statures}, BMI {bmis}");
    let instances: Vec<Vec<Vec3>> = subjects.into_iter().map(|s| s.mesh.positions).collect();

    // 2. The model.
    let t = Instant::now();
    let encoder = ModelEncoder::from_assets(&assets, EncodingKind::Local)?;
    let source = format!(
        "{count} synthetic adults of the training population (seed {seed}): ANSUR II statures \
         ±3 SD ({:.2}-{:.2} m), NHANES BMIs ({:.1}-{:.1} kg/m², {heavy} at 40 or more), symmetric \
         MakeHuman detail modifiers, {} relaxed and {upright} upright booth poses; posed by the \
         163-bone rig with DQS",
        statures["min"].as_f64().unwrap_or(0.0),
        statures["max"].as_f64().unwrap_or(0.0),
        bmis["min"].as_f64().unwrap_or(0.0),
        bmis["max"].as_f64().unwrap_or(0.0),
        count - upright,
    );
    let options = BuildOptions {
        components: Some(max_components.min(count - 1)),
        seed,
        source,
        build_date: Some(utc_date_today()),
        progress: Some(Arc::new(|p| {
            if p.stage != "encode" || p.done % 500 == 0 {
                eprintln!("build: {} {}/{}", p.stage, p.done, p.total);
            }
        })),
        ..BuildOptions::default()
    };
    let full = Model::build(&instances, encoder, &options)?;
    drop(instances);
    let build_s = t.elapsed().as_secs_f64();
    eprintln!(
        "model built in {build_s:.0} s ({} components, {})",
        full.pca().n_components(),
        full.metadata().pca_method
    );

    // 3. Generalization on the evaluation population.
    let t = Instant::now();
    let evaluation = EvalGenerator::new(&people);
    let truths = |band: EvalBand, n: usize| -> Result<Vec<Vec<Vec3>>, Error> {
        Ok((0..n)
            .into_par_iter()
            .map(|i| {
                evaluation
                    .subject(EVAL_SEED, band, i)
                    .map(|s| s.mesh.positions)
                    .map_err(|e| e.to_string())
            })
            .collect::<Result<_, _>>()?)
    };
    let standard = truths(EvalBand::Standard, eval_count)?;
    let extreme = truths(EvalBand::Extreme, eval_count.div_ceil(3))?;
    let grid: Vec<usize> = (1..=full.pca().n_components())
        .filter(|m| *m == 1 || m % 5 == 0 || *m == full.pca().n_components())
        .collect();
    let old_grid: Vec<usize> = grid
        .iter()
        .copied()
        .filter(|&m| m <= compare.pca().n_components())
        .chain(std::iter::once(compare.pca().n_components()))
        .collect();
    let new_standard = floor_curve(&full, &standard, &grid)?;
    let new_extreme = floor_curve(&full, &extreme, &grid)?;
    let old_standard = floor_curve(compare, &standard, &old_grid)?;
    let old_extreme = floor_curve(compare, &extreme, &old_grid)?;
    let generalization_s = t.elapsed().as_secs_f64();

    // 4. The component count.
    let knee = new_standard
        .windows(3)
        .find(|w| w[0].1 - w[2].1 < knee_mm)
        .map_or(grid[grid.len() - 1], |w| w[0].0);
    let m = fixed_components
        .unwrap_or(knee)
        .clamp(1, full.pca().n_components());
    let model = full.with_components(m)?.with_component_storage(storage)?;
    model.write(&out)?;
    let bytes = std::fs::metadata(&out)?.len();
    let mut csv = Csv::new(&["model", "band", "components", "floor_mean_mm"]);
    for (name, band, curve) in [
        ("new", "standard", &new_standard),
        ("new", "extreme", &new_extreme),
        ("previous", "standard", &old_standard),
        ("previous", "extreme", &old_extreme),
    ] {
        for &(k, e) in curve.iter() {
            csv.push(vec![name.into(), band.into(), k.to_string(), cell(e)]);
        }
    }
    write_csv(&work, "generalization", &csv)?;
    let series = |name: &str, curve: &[(usize, f64)], color: usize| Series {
        name: name.into(),
        points: curve.iter().map(|&(k, e)| (k as f64, e)).collect(),
        mark: Mark::LinePoints,
        color,
        radius: 3,
    };
    let chart = Chart {
        title: format!(
            "Generalization on the evaluation population ({eval_count} standard, {} extreme)",
            extreme.len()
        ),
        x_label: "components M".into(),
        y_label: "mean per-vertex error, truth projected (mm)".into(),
        series: vec![
            series("new model, standard band", &new_standard, 0),
            series("new model, extreme band", &new_extreme, 2),
            series("previous model, standard band", &old_standard, 1),
            series("previous model, extreme band", &old_extreme, 3),
        ],
    };
    let png = save_png(&work, "generalization", &chart)?;
    let at = |curve: &[(usize, f64)], k: usize| curve.iter().find(|c| c.0 == k).map(|c| c.1);
    let report = serde_json::json!({
        "count": count,
        "seed": seed,
        "out": out.display().to_string(),
        "file_bytes": bytes,
        "components": m,
        "components_by_knee": knee,
        "knee_mm": knee_mm,
        "component_storage": storage.name(),
        "explained_variance": model.metadata().explained_variance,
        "pca_method": model.metadata().pca_method,
        "training_statures_m": statures,
        "training_bmi": bmis,
        "training_heavy_bmi_40": heavy,
        "training_upright_poses": upright,
        "evaluation": { "seed": EVAL_SEED, "standard": standard.len(), "extreme": extreme.len() },
        "floor_mean_mm": {
            "new_at_chosen": { "standard": at(&new_standard, m), "extreme": at(&new_extreme, m) },
            "previous_at_its_size": {
                "components": compare.pca().n_components(),
                "standard": old_standard.last().map(|c| c.1),
                "extreme": old_extreme.last().map(|c| c.1),
            },
            "new_standard": new_standard, "new_extreme": new_extreme,
            "previous_standard": old_standard, "previous_extreme": old_extreme,
        },
        "plot": png.path.display().to_string(),
        "seconds": {
            "training_bodies": synth_s, "build": build_s, "generalization": generalization_s,
            "total": t_all.elapsed().as_secs_f64(),
        },
    });
    write_json(&work, "report", &report)?;
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}

/// The model's floor on `truths` (posed meshes): each encoded, projected,
/// decoded with the first M components in its own frames; mean per-vertex
/// error over the truths (mm) for each M of `grid`.
fn floor_curve(
    model: &Model,
    truths: &[Vec<Vec3>],
    grid: &[usize],
) -> Result<Vec<(usize, f64)>, Error> {
    let per_truth: Vec<Vec<f64>> = truths
        .par_iter()
        .map(|mesh| -> Result<Vec<f64>, String> {
            let (beta, pose) = model.project(mesh).map_err(|e| e.to_string())?;
            let pose = pose.ok_or("the local encoding gives a pose")?;
            grid.iter()
                .map(|&k| {
                    let back = model
                        .synthesize(
                            &beta[..k.min(beta.len())],
                            PoseTarget::Frames(&pose.bone_to_world),
                        )
                        .map_err(|e| e.to_string())?;
                    Ok(vertex_errors(&back.positions, mesh).mean * 1e3)
                })
                .collect()
        })
        .collect::<Result<_, _>>()?;
    Ok(grid
        .iter()
        .enumerate()
        .map(|(j, &k)| {
            let mean = per_truth.iter().map(|e| e[j]).sum::<f64>() / per_truth.len().max(1) as f64;
            (k, mean)
        })
        .collect())
}

/// `--evaluate MODEL`: replays the three committed person fixtures
/// (`fixtures/sessions/{demo,lowres-320,lowres-160}`, shot 0, every default)
/// with `model`, as `scanbooth replay SESSION --model MODEL` does, and
/// reports per fixture the per-vertex distance of the fitted body to
/// `ground_truth/body.ply` (mean / p95, mm) and its measurements against the
/// canonical ground truth's (ISO 20685-1 allowable errors).
fn evaluate_fixtures(model: &Model, work: &Path) -> Result<serde_json::Value, Error> {
    let assets = Assets::locate()?;
    let shaper = Shaper::new(&assets)?;
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/sessions");
    let mut out = serde_json::Map::new();
    for (name, _, _) in PERSON_FIXTURES {
        let t = Instant::now();
        let dir = root.join(name);
        let replay_out = work.join(format!("replay-{name}"));
        let report = replay_session(&dir, model, &replay_out, &ReplayOptions::default())?;
        let fitted = read_ply(&replay_out.join("body.ply"))?.into_mesh();
        let truth = read_ply(&dir.join("ground_truth/body.ply"))?.into_mesh();
        let e = vertex_errors(&fitted.positions, &truth.positions);
        let truth_canonical = canonical_truth(&shaper, &dir.join("ground_truth/body.json"))?;
        let acc = against_truth(&report.measurements, &truth_canonical)?;
        eprintln!(
            "{name}: per-vertex {:.2} / {:.2} mm, {} of {} within ({:.0} s)",
            e.mean * 1e3,
            e.p95 * 1e3,
            acc.within_count(),
            acc.rows.len(),
            t.elapsed().as_secs_f64(),
        );
        out.insert(
            name.to_string(),
            serde_json::json!({
                "per_vertex_mm": { "mean": e.mean * 1e3, "p95": e.p95 * 1e3 },
                "iso_within": acc.within_count(),
            }),
        );
    }
    Ok(serde_json::Value::Object(out))
}
