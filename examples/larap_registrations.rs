//! LARAP registrations of synthetic adults, the data of the paper's
//! evaluation "On LARAP registrations" (docs/evaluation.md) and of its plot
//! `docs/img/eval-generalization-larap.png` (`tools/docs-images`).
//!
//! `--count` people (default 100) of the relaxed population of seed `--seed`
//! (default 20,270,101), each posed by the 163-bone ground-truth rig with
//! DQS; a synthetic scan of each (50,000 points sampled uniformly on the
//! posed skin with 1.5 mm Gaussian noise, seed = person index,
//! `register::larap::eval::sample_surface`) written to `WORK/scans/`; every
//! scan registered with LARAP (`register_batch`, articulated start,
//! `registration_options()`) into `WORK/registered/body_NNNN.ply`, which
//! `scanbooth eval … --data WORK/registered` reads. The registration error
//! against each person's generated mesh (per-vertex mean, p95) is printed
//! as JSON and written to `WORK/report.json`.
//!
//! ```text
//! cargo run --release --example larap_registrations -- [--count N] [--seed S] [--work DIR]
//! ```
//!
//! Needs the MakeHuman cache (`fixtures/makehuman/fetch`).

use rayon::prelude::*;
use scanbooth::body::assets::Assets;
use scanbooth::body::population::PopulationOptions;
use scanbooth::io::ply::{PlyEncoding, read_ply, write_cloud_ply};
use scanbooth::register::larap::batch::{
    BodyRegistrar, StartMethod, folder_jobs, register_batch, registration_options,
};
use scanbooth::register::larap::eval::{sample_surface, vertex_errors};
use scanbooth::synth::people::PeopleGenerator;
use std::path::PathBuf;
use std::time::Instant;

fn arg<T: std::str::FromStr>(args: &[String], name: &str) -> Result<Option<T>, String> {
    match args.iter().position(|a| a == name) {
        None => Ok(None),
        Some(k) => {
            let v = args.get(k + 1).ok_or(format!("{name} needs a value"))?;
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
    let work: PathBuf =
        arg(&args, "--work")?.unwrap_or_else(|| PathBuf::from("target/larap-registrations"));
    let assets = Assets::locate()?;
    let scans = work.join("scans");
    let registered = work.join("registered");
    for d in [&scans, &registered] {
        std::fs::create_dir_all(d)?;
    }
    let t = Instant::now();
    let people = PeopleGenerator::new(
        &assets,
        PopulationOptions {
            seed,
            ..Default::default()
        },
    )?;
    let truths: Vec<Vec<glam::Vec3>> = (0..count)
        .into_par_iter()
        .map(|i| -> Result<Vec<glam::Vec3>, String> {
            let p = people.person(i, None).map_err(|e| e.to_string())?;
            let sample = sample_surface(&p.mesh, 50_000, 0.0015, i as u64);
            write_cloud_ply(
                &scans.join(format!("body_{i:04}.ply")),
                &sample.cloud,
                PlyEncoding::BinaryLittleEndian,
            )
            .map_err(|e| e.to_string())?;
            Ok(p.mesh.positions)
        })
        .collect::<Result<_, _>>()?;
    let synth_s = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let registrar = BodyRegistrar::from_assets(&assets, registration_options())?;
    let jobs: Vec<_> = folder_jobs(&scans, &registered)?
        .into_iter()
        .take(count)
        .collect();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let outcomes = register_batch(&registrar, &jobs, StartMethod::Articulated, &|_| {
        let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        eprint!("\rregistered {n}/{count}");
    });
    eprintln!();
    let (mut means, mut p95s) = (Vec::new(), Vec::new());
    for (o, truth) in outcomes.iter().zip(&truths) {
        if let Err(e) = &o.result {
            return Err(format!("registration of {} failed: {e}", o.job.target.display()).into());
        }
        let mesh = read_ply(&o.job.out)?.into_mesh();
        let e = vertex_errors(&mesh.positions, truth);
        means.push(e.mean * 1e3);
        p95s.push(e.p95 * 1e3);
    }
    let register_s = t.elapsed().as_secs_f64();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let report = serde_json::json!({
        "count": count,
        "seed": seed,
        "registration_vertex_error_mm": {
            "mean": mean(&means),
            "worst_person_mean": means.iter().copied().fold(0.0, f64::max),
            "mean_p95": mean(&p95s),
            "per_person": means,
        },
        "seconds": { "people_and_scans": synth_s, "registration": register_s },
    });
    let text = serde_json::to_string_pretty(&report)?;
    std::fs::write(work.join("report.json"), &text)?;
    println!("{text}");
    Ok(())
}
