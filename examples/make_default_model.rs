//! Regenerates the committed default model `models/default.sbmodel` with the
//! project's own pipeline (models/README.md has the figures of the last run):
//!
//! 1. `--count` synthetic adults (default 100) of population seed `--seed`
//!    (default 20_270_101, disjoint from the fixtures' 20_261_213 and the
//!    regressors' 1 and 5), posed in their relaxed pose by the 163-bone
//!    ground-truth rig with DQS (`synth::people`);
//! 2. a synthetic scan of each: 50,000 points sampled uniformly on the posed
//!    skin with 1.5 mm Gaussian noise and the triangles' normals
//!    (`register::larap::eval::sample_surface`, seed = person index) — not the
//!    booth's simulated session (six depth renders + merge), which costs
//!    several seconds more per person on this machine;
//! 3. every scan registered with LARAP (`register_batch`, articulated start,
//!    `registration_options()`), per-vertex error against the ground truth;
//!    with `--landmarks`, also landmark pairs at the template's anatomical
//!    landmarks (`register::larap::landmarks`: finger tips, wrists, elbows,
//!    knees, heels, head top…), written as `NAME.landmarks.json` beside each
//!    scan — on a synthetic scan the operator's click is emulated as the
//!    scan point nearest the truth's landmark vertex (`pairs_on_scan`);
//! 4. `Model::build` with the local encoding (offsets carried), the component
//!    count chosen as the largest that keeps the file ≤ 9.5 MB (`--components`
//!    overrides), written atomically to `--out` (default
//!    `models/default.sbmodel`).
//!
//! ```text
//! cargo run --release --example make_default_model -- [--count N] [--seed S]
//!     [--components M] [--work DIR] [--out FILE]
//!     [--landmarks] [--landmark-weight W] [--cell H] [--split-components]
//!     [--from-truth] [--register-only] [--floor-of MODEL] [--evaluate MODEL]
//! ```
//!
//! The diagnostic options: `--landmarks` (measured, not adopted for the
//! committed file: models/README.md),
//! `--landmark-weight` / `--cell` / `--split-components` (LARAP options
//! beside `registration_options()`), `--from-truth` (build from the
//! generated meshes themselves, no scan or registration: the comparison
//! model of docs/model.md), `--register-only` (stop after the registration
//! figures), `--floor-of MODEL` (only the floor below, of a model file),
//! `--evaluate MODEL` (only the replay figures of a model file on the three
//! person fixtures: per-vertex error vs truth and ISO 20685-1 counts, see
//! `evaluate`; written to `WORK/evaluate.json`). The report also gives the model's floor on the
//! demo session's ground truth (`fixtures/sessions/demo/ground_truth`:
//! encoded, projected on the kept and on the 20 fitted components, decoded
//! in its own frames) and the registration error of the hand vertices.
//!
//! Needs the MakeHuman cache (`fixtures/makehuman/fetch`). Prints the figures
//! as JSON on stdout (also written to `WORK/report.json`).
use glam::Vec3;
use rayon::prelude::*;
use scanbooth::body::assets::Assets;
use scanbooth::body::population::PopulationOptions;
use scanbooth::body::pose::Poser;
use scanbooth::body::shape::Shaper;
use scanbooth::body::template::Template;
use scanbooth::io::ply::{PlyEncoding, read_ply, write_cloud_ply};
use scanbooth::measure::accuracy::{against_truth, canonical_truth};
use scanbooth::model::encoding::PoseTarget;
use scanbooth::model::statistical::{
    BuildOptions, EncodingKind, Model, ModelEncoder, utc_date_today,
};
use scanbooth::register::larap::batch::{
    BodyRegistrar, StartMethod, folder_jobs, register_batch, registration_options,
};
use scanbooth::register::larap::eval::{sample_surface, vertex_errors};
use scanbooth::register::larap::landmarks::{anatomical_landmarks, landmarks_json, pairs_on_scan};
use scanbooth::replay::{ReplayOptions, replay_session};
use scanbooth::synth::fixtures::PERSON_FIXTURES;
use scanbooth::synth::people::PeopleGenerator;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

/// Largest default model file (bytes): the issue's 10 MB with a margin.
const SIZE_BUDGET: usize = 9_500_000;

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

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let count: usize = arg(&args, "--count")?.unwrap_or(100);
    let seed: u64 = arg(&args, "--seed")?.unwrap_or(20_270_101);
    let components: Option<usize> = arg(&args, "--components")?;
    let work: PathBuf =
        arg(&args, "--work")?.unwrap_or_else(|| PathBuf::from("target/default-model"));
    let out: PathBuf =
        arg(&args, "--out")?.unwrap_or_else(|| PathBuf::from("models/default.sbmodel"));
    if let Some(file) = arg::<PathBuf>(&args, "--floor-of")? {
        let model = Model::read(&file)?;
        let floor = demo_floor(&model, &[20, model.pca().n_components()])?;
        println!("{}", serde_json::to_string_pretty(&floor)?);
        return Ok(());
    }
    if let Some(file) = arg::<PathBuf>(&args, "--evaluate")? {
        let model = Model::read(&file)?;
        std::fs::create_dir_all(&work)?;
        let figures = evaluate(&model, &work)?;
        let text = serde_json::to_string_pretty(&figures)?;
        std::fs::write(work.join("evaluate.json"), &text)?;
        println!("{text}");
        return Ok(());
    }
    let flag = |name: &str| args.iter().any(|a| a == name);
    let use_landmarks = flag("--landmarks");
    let from_truth = flag("--from-truth");
    let mut larap_options = registration_options();
    if let Some(w) = arg::<f64>(&args, "--landmark-weight")? {
        larap_options.landmark_weight = w;
    }
    if let Some(h) = arg::<f32>(&args, "--cell")? {
        larap_options.lattice.cell_size_m = h;
    }
    if flag("--split-components") {
        larap_options.lattice.split_components = true;
    }
    if seed == 20_261_213 {
        return Err("seed 20_261_213 is the fixtures' population: the test bodies must not be in the training set".into());
    }
    let t_all = Instant::now();
    let assets = Assets::locate()?;
    let scans = work.join("scans");
    let registered = work.join("registered");
    for d in [&scans, &registered] {
        std::fs::create_dir_all(d)?;
    }

    // 1-2. People and their scans.
    let t = Instant::now();
    let people = PeopleGenerator::new(
        &assets,
        PopulationOptions {
            seed,
            ..Default::default()
        },
    )?;
    let template = Template::load(&assets)?;
    let landmarks = anatomical_landmarks(&template)?;
    let truths: Vec<(Vec<Vec3>, f32)> = (0..count)
        .into_par_iter()
        .map(|i| -> Result<(Vec<Vec3>, f32), String> {
            let p = people.person(i, None).map_err(|e| e.to_string())?;
            let sample = sample_surface(&p.mesh, 50_000, 0.0015, i as u64);
            write_cloud_ply(
                &scans.join(format!("body_{i:04}.ply")),
                &sample.cloud,
                PlyEncoding::BinaryLittleEndian,
            )
            .map_err(|e| e.to_string())?;
            let lm_file = scans.join(format!("body_{i:04}.landmarks.json"));
            if use_landmarks {
                let pairs = pairs_on_scan(&landmarks, &p.mesh.positions, &sample.cloud);
                std::fs::write(&lm_file, landmarks_json(&pairs)).map_err(|e| e.to_string())?;
            } else if lm_file.exists() {
                std::fs::remove_file(&lm_file).map_err(|e| e.to_string())?;
            }
            Ok((p.mesh.positions, p.person.stature))
        })
        .collect::<Result<_, _>>()?;
    let synth_s = t.elapsed().as_secs_f64();
    eprintln!("{count} people and scans in {synth_s:.1} s");

    // 3. LARAP registration of every scan.
    let t = Instant::now();
    let mut instances = Vec::with_capacity(count);
    let mut errors_mm = Vec::with_capacity(count);
    let mut p95_mm = Vec::with_capacity(count);
    if from_truth {
        instances = truths.iter().map(|t| t.0.clone()).collect();
        errors_mm = vec![0.0; count];
        p95_mm = vec![0.0; count];
    } else {
        let registrar = BodyRegistrar::from_assets(&assets, larap_options.clone())?;
        let jobs = folder_jobs(&scans, &registered)?;
        let jobs: Vec<_> = jobs.into_iter().take(count).collect();
        let done = std::sync::atomic::AtomicUsize::new(0);
        let outcomes = register_batch(&registrar, &jobs, StartMethod::Articulated, &|_| {
            let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            eprint!("\rregistered {n}/{count}");
        });
        eprintln!();
        for (i, o) in outcomes.iter().enumerate() {
            if let Err(e) = &o.result {
                return Err(
                    format!("registration of {} failed: {e}", o.job.target.display()).into(),
                );
            }
            let mesh = read_ply(&o.job.out)?.into_mesh();
            let e = vertex_errors(&mesh.positions, &truths[i].0);
            errors_mm.push(e.mean * 1e3);
            p95_mm.push(e.p95 * 1e3);
            instances.push(mesh.positions);
        }
    }
    let register_s = t.elapsed().as_secs_f64();
    // Registration error of the hand vertices (dominant cmu_mb bone a hand,
    // finger or thumb bone).
    let poser = Poser::load(&assets, &template, "cmu_mb")?;
    let hand_vertices: Vec<usize> = (0..poser.weights().vertex_count())
        .filter(|&i| {
            poser.weights().vertex(i).first().is_some_and(|inf| {
                poser.rig().bones.get(inf.bone as usize).is_some_and(|b| {
                    b.name.contains("Hand") || b.name.contains("Finger") || b.name.contains("Thumb")
                })
            })
        })
        .collect();
    let hand_mm: Vec<f64> = instances
        .iter()
        .zip(&truths)
        .map(|(reg, truth)| {
            let a: Vec<Vec3> = hand_vertices.iter().map(|&i| reg[i]).collect();
            let b: Vec<Vec3> = hand_vertices.iter().map(|&i| truth.0[i]).collect();
            vertex_errors(&a, &b).mean * 1e3
        })
        .collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    eprintln!(
        "registered in {register_s:.1} s: per-vertex error vs truth mean {:.2} mm (worst person {:.2} mm), p95 mean {:.2} mm",
        mean(&errors_mm),
        max(&errors_mm),
        mean(&p95_mm)
    );

    if flag("--register-only") {
        let report = serde_json::json!({
            "count": count,
            "landmarks": if use_landmarks { landmarks.len() } else { 0 },
            "larap": { "cell_size_m": larap_options.lattice.cell_size_m, "split_components": larap_options.lattice.split_components, "landmark_weight": larap_options.landmark_weight },
            "registration_vertex_error_mm": {
                "mean": mean(&errors_mm), "worst_person_mean": max(&errors_mm), "mean_p95": mean(&p95_mm),
                "per_person": errors_mm, "per_person_p95": p95_mm,
                "hands_mean": mean(&hand_mm), "hands_per_person": hand_mm, "hand_vertices": hand_vertices.len(),
            },
            "seconds": { "registration": register_s },
        });
        let text = serde_json::to_string_pretty(&report)?;
        std::fs::write(work.join("report.json"), &text)?;
        println!("{text}");
        return Ok(());
    }

    // 4. The model.
    let t = Instant::now();
    let encoder = ModelEncoder::from_assets(&assets, EncodingKind::Local)?;
    let encoder_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let options = BuildOptions {
        components: Some(components.unwrap_or(count - 1)),
        seed,
        source: if from_truth {
            format!(
                "{count} synthetic adults of population seed {seed} (ground truth: MakeHuman default rig, DQS), \
                 the generated meshes themselves (diagnostic: no scan, no registration)"
            )
        } else {
            format!(
                "{count} synthetic adults of population seed {seed} (ground truth: MakeHuman default rig, DQS), \
                 scanned as 50k noisy surface samples (1.5 mm), registered with LARAP (articulated start{})",
                if use_landmarks {
                    format!(", {} emulated anatomical landmark pairs", landmarks.len())
                } else {
                    String::new()
                }
            )
        },
        build_date: Some(utc_date_today()),
        progress: Some(Arc::new(|p| {
            if p.stage == "encode" && p.done % 20 == 0 {
                eprintln!("encode {}/{}", p.done, p.total);
            }
        })),
        ..BuildOptions::default()
    };
    let full = Model::build(&instances, encoder, &options)?;
    let build_s = t.elapsed().as_secs_f64();
    let ratios = full.pca().explained_variance_ratio();
    let cumulative: Vec<f64> = ratios
        .iter()
        .scan(0.0, |s, r| {
            *s += r;
            Some(*s)
        })
        .collect();
    let fixed_bytes = full.to_bytes()?.len() - full.pca().n_components() * full.pca().dim() * 4;
    let per_component = full.pca().dim() * 4;
    let fit = (SIZE_BUDGET.saturating_sub(fixed_bytes)) / per_component;
    let m = components
        .unwrap_or(fit)
        .min(full.pca().n_components())
        .max(1);
    // Reconstruction cost in each instance's own frames, with m and with all components.
    let recon = |model: &Model, comps: usize| -> Result<f64, Box<dyn std::error::Error>> {
        let errs: Vec<f64> = instances
            .par_iter()
            .map(|mesh| -> Result<f64, String> {
                let (beta, pose) = model.project(mesh).map_err(|e| e.to_string())?;
                let pose = pose.ok_or("the local encoding gives a pose")?;
                let back = model
                    .synthesize(&beta[..comps], PoseTarget::Frames(&pose.bone_to_world))
                    .map_err(|e| e.to_string())?;
                Ok(vertex_errors(&back.positions, mesh).mean * 1e3)
            })
            .collect::<Result<_, _>>()?;
        Ok(mean(&errs))
    };
    let recon_all = recon(&full, full.pca().n_components())?;
    let recon_m = recon(&full, m)?;
    // The model's floor on the demo session's ground truth (not in the
    // training set): encoded, projected, decoded in its own frames.
    let floor = demo_floor(&full, &[20, m, full.pca().n_components()])?;
    let model = full.with_components(m)?;
    model.write(&out)?;
    let bytes = std::fs::metadata(&out)?.len();
    let stature: Vec<f64> = truths.iter().map(|t| f64::from(t.1)).collect();
    let thresholds: Vec<Option<usize>> = [0.90, 0.95, 0.99]
        .iter()
        .map(|t| cumulative.iter().position(|c| c >= t).map(|i| i + 1))
        .collect();
    let report = serde_json::json!({
        "count": count,
        "population_seed": seed,
        "out": out.display().to_string(),
        "file_bytes": bytes,
        "components": m,
        "feature_dim": model.pca().dim(),
        "explained_variance": cumulative.get(m - 1),
        "components_for_90_95_99_percent": thresholds,
        "cumulative_variance_first_20": cumulative.iter().take(20).collect::<Vec<_>>(),
        "reconstruction_own_pose_mm": { "kept_components": recon_m, "all_components": recon_all },
        "registration_vertex_error_mm": {
            "mean": mean(&errors_mm), "worst_person_mean": max(&errors_mm), "mean_p95": mean(&p95_mm),
            "per_person": errors_mm, "per_person_p95": p95_mm,
            "hands_mean": mean(&hand_mm), "hands_per_person": hand_mm, "hand_vertices": hand_vertices.len(),
        },
        "landmarks": if use_landmarks && !from_truth { landmarks.len() } else { 0 },
        "larap": { "cell_size_m": larap_options.lattice.cell_size_m, "split_components": larap_options.lattice.split_components, "landmark_weight": larap_options.landmark_weight },
        "from_truth": from_truth,
        "demo_truth_floor_mm": floor,
        "stature_m": { "min": stature.iter().copied().fold(f64::INFINITY, f64::min), "max": max(&stature) },
        "seconds": { "synth_and_scans": synth_s, "registration": register_s, "encoder_fit": encoder_s, "build": build_s, "total": t_all.elapsed().as_secs_f64() },
    });
    let text = serde_json::to_string_pretty(&report)?;
    std::fs::write(work.join("report.json"), &text)?;
    println!("{text}");
    Ok(())
}

/// The model's floor on the demo session's ground truth (not in any
/// training set): the truth encoded, projected on the first `comps`
/// components and decoded in its own frames; per-vertex mean and p95 (mm).
fn demo_floor(
    model: &Model,
    comps: &[usize],
) -> Result<serde_json::Map<String, serde_json::Value>, Box<dyn std::error::Error>> {
    let demo_truth = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/sessions/demo/ground_truth/body.ply");
    let truth = read_ply(&demo_truth)?.into_mesh();
    let (beta, pose) = model.project(&truth.positions)?;
    let pose = pose.ok_or("the local encoding gives a pose")?;
    let mut floor = serde_json::Map::new();
    for &c in comps {
        let back = model.synthesize(
            &beta[..c.min(beta.len())],
            PoseTarget::Frames(&pose.bone_to_world),
        )?;
        let e = vertex_errors(&back.positions, &truth.positions);
        floor.insert(
            format!("{c}_components"),
            serde_json::json!({ "mean": e.mean * 1e3, "p95": e.p95 * 1e3 }),
        );
    }
    Ok(floor)
}

/// `--evaluate MODEL`: replays the three committed person fixtures
/// (`fixtures/sessions/{demo,lowres-320,lowres-160}`, shot 0, every
/// default) with `model`, as `scanbooth replay SESSION --model MODEL` does,
/// and reports per fixture the per-vertex distance of the fitted body to
/// `ground_truth/body.ply` (mean / p95, mm, the figure tests/replay.rs
/// asserts) and its 15 measurements against the canonical ground truth's
/// (ISO 20685-1 allowable errors, `measure::accuracy`, the figure
/// tests/measure_accuracy.rs asserts). Replays are written under `work`.
fn evaluate(
    model: &Model,
    work: &std::path::Path,
) -> Result<serde_json::Value, Box<dyn std::error::Error>> {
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
            "{name}: per-vertex {:.2} / {:.2} mm, {} of 15 within ({:.0} s)\n{}",
            e.mean * 1e3,
            e.p95 * 1e3,
            acc.within_count(),
            t.elapsed().as_secs_f64(),
            acc.table_mm("truth", "fitted")
        );
        let diffs: serde_json::Map<String, serde_json::Value> = acc
            .rows
            .iter()
            .map(|r| (r.id.to_string(), serde_json::json!(r.diff_m * 1e3)))
            .collect();
        out.insert(
            name.to_string(),
            serde_json::json!({
                "per_vertex_mm": { "mean": e.mean * 1e3, "p95": e.p95 * 1e3 },
                "iso_within": acc.within_count(),
                "measurement_diff_mm": diffs,
            }),
        );
    }
    Ok(serde_json::Value::Object(out))
}
