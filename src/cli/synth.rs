//! `scanbooth synth population …` and `scanbooth synth session …`.

use super::{CliError, print_json};
use anyhow::Context;
use rayon::prelude::*;
use scanbooth::ErrorClass;
use scanbooth::body::assets::Assets;
use scanbooth::body::population::PopulationOptions;
use scanbooth::calib::builtin::resolve_rig;
use scanbooth::geom::TriMesh;
use scanbooth::io::atomic::{create_private_dir, write_atomic};
use scanbooth::io::ply::{PlyEncoding, encode_mesh_ply, read_ply};
use scanbooth::synth::people::PeopleGenerator;
use scanbooth::synth::scan::{ScanOptions, write_synthetic_session};
use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};

fn runtime(e: impl Into<anyhow::Error>) -> CliError {
    CliError {
        error: e.into(),
        class: ErrorClass::Runtime,
    }
}

pub(super) fn generator(seed: u64) -> Result<PeopleGenerator, CliError> {
    let assets = Assets::locate()?;
    Ok(PeopleGenerator::new(
        &assets,
        PopulationOptions {
            seed,
            ..Default::default()
        },
    )?)
}

/// Writes `count` posed adults as `body_NNNN.ply` (posed skin),
/// `body_NNNN.canonical.ply` (rest pose) and `body_NNNN.json` (parameters,
/// pose, joints) into `out`.
pub fn population(count: usize, seed: u64, out: &Path, json: bool) -> Result<ExitCode, CliError> {
    let generator = generator(seed)?;
    create_private_dir(out)
        .with_context(|| {
            format!(
                "{}: cannot create the output folder (it must not exist or be empty)",
                out.display()
            )
        })
        .map_err(runtime)?;
    let done = AtomicUsize::new(0);
    let statures: Vec<f32> = (0..count)
        .into_par_iter()
        .map(|i| -> Result<f32, CliError> {
            let p = generator.person(i, None)?;
            let stem = out.join(format!("body_{i:04}"));
            let write = |suffix: &str, bytes: &[u8]| -> Result<(), CliError> {
                let path = stem.with_file_name(format!("body_{i:04}{suffix}"));
                write_atomic(&path, bytes)
                    .with_context(|| format!("{}: write failed", path.display()))
                    .map_err(runtime)
            };
            write(
                ".ply",
                &encode_mesh_ply(&p.mesh, PlyEncoding::BinaryLittleEndian)?,
            )?;
            write(
                ".canonical.ply",
                &encode_mesh_ply(&p.canonical, PlyEncoding::BinaryLittleEndian)?,
            )?;
            let record = serde_json::to_vec_pretty(&p.truth_record()).map_err(runtime)?;
            write(".json", &record)?;
            let n = done.fetch_add(1, Ordering::Relaxed) + 1;
            if !json {
                eprint!("\rsynth population: {n}/{count} bodies");
            }
            Ok(p.person.stature)
        })
        .collect::<Result<_, _>>()?;
    if json {
        print_json(
            &serde_json::json!({ "out": out, "count": count, "seed": seed, "statures_m": statures }),
        )?;
    } else {
        eprintln!();
        let mean = statures.iter().sum::<f32>() / count.max(1) as f32;
        println!(
            "wrote {count} bodies to {} (seed {seed}); mean stature {:.0} mm",
            out.display(),
            mean * 1000.0
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Records a synthetic session of person `person` of population `seed`, or
/// of the mesh `body` (booth world, metres), seen by `rig`. `pose_seed`
/// draws the person's relaxed pose from that seed instead of the
/// population's pose of the person (the same body in another pose).
#[allow(clippy::too_many_arguments)]
pub fn session(
    rig: &Path,
    body: Option<&Path>,
    seed: u64,
    person: usize,
    pose_seed: Option<u64>,
    shots: usize,
    exact: bool,
    out: &Path,
) -> Result<ExitCode, CliError> {
    let rig = resolve_rig(rig)?;
    let (mesh, truth): (TriMesh, Option<serde_json::Value>) = match body {
        Some(path) => (read_ply(path)?.into_mesh(), None),
        None => {
            let people = generator(seed)?;
            let pose = pose_seed.map(|s| people.pose_from_seed(s));
            let p = people.person(person, pose)?;
            let record = serde_json::to_value(p.truth_record()).map_err(runtime)?;
            (p.mesh, Some(record))
        }
    };
    let id = out.file_name().map_or_else(
        || "session".to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let options = ScanOptions {
        seed,
        shots: shots.max(1),
        sensor: !exact,
        ..Default::default()
    };
    eprintln!(
        "synth session: rendering {} cameras × {} shot(s) of a {}-vertex body …",
        rig.cameras.len(),
        options.shots,
        mesh.vertex_count()
    );
    let manifest = write_synthetic_session(out, &id, &rig, &mesh, truth.as_ref(), &options)?;
    println!(
        "wrote session {} ({} cameras, {} shots) with its ground truth in {}/ground_truth",
        out.display(),
        manifest.cameras.len(),
        manifest.shots.len(),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// Records the empty booth (the floor alone) seen by `rig`, with the camera
/// of `break_spec` broken in the recorded rig when given (docs/rig-check.md).
pub fn empty_session(
    rig: &Path,
    break_spec: Option<&str>,
    seed: u64,
    shots: usize,
    exact: bool,
    out: &Path,
) -> Result<ExitCode, CliError> {
    let brk = break_spec.map(scanbooth::health::parse_break).transpose()?;
    let rig = resolve_rig(rig)?;
    if let Some(brk) = &brk {
        // Names a camera that is not in the rig before anything is written.
        scanbooth::health::break_rig(&rig, brk)?;
    }
    let id = out.file_name().map_or_else(
        || "session".to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let options = ScanOptions {
        seed,
        shots: shots.max(1),
        sensor: !exact,
        ..Default::default()
    };
    eprintln!(
        "synth session: rendering the empty booth: {} cameras × {} shot(s) …",
        rig.cameras.len(),
        options.shots
    );
    let manifest =
        scanbooth::health::write_empty_booth_session(out, &id, &rig, brk.as_ref(), &options)?;
    let broken = match &brk {
        Some(b) => format!(", camera {} broken in the recorded rig", b.camera()),
        None => String::new(),
    };
    println!(
        "wrote empty-booth session {} ({} cameras, {} shots{broken}); check it with: scanbooth rig check --session {}",
        out.display(),
        manifest.cameras.len(),
        manifest.shots.len(),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}
