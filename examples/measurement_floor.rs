//! Where the fitted measurements' error comes from (docs/measurements.md,
//! "Decomposition"): for each committed person fixture, the 15
//! measurements against the canonical ground truth of
//! - the fit (replay's canonical body),
//! - the fit's shape β in the truth's own rest posture (the truth's rest
//!   body projected on the model gives that posture as local rotations),
//! - the truth projected on the model, in its rest posture (the model's
//!   floor: what a perfect fit could measure without the posture change),
//! - the truth projected on the model, in the model's canonical pose,
//!
//! and the truth's rest posture relative to the model's canonical pose
//! (bones turned more than 5°).
//!
//! ```text
//! fixtures/makehuman/fetch
//! cargo run --profile test --example measurement_floor -- [--work DIR]
//! ```
//! `--work DIR` keeps the replays (`DIR/NAME/`) and reuses them when run
//! again. Needs the MakeHuman assets.
use scanbooth::body::assets::Assets;
use scanbooth::body::shape::Shaper;
use scanbooth::geom::TriMesh;
use scanbooth::io::ply::read_ply;
use scanbooth::measure::accuracy::{against_truth, canonical_truth};
use scanbooth::measure::measure_body;
use scanbooth::model::Model;
use scanbooth::model::encoding::PoseTarget;
use scanbooth::replay::{ReplayOptions, replay_session};
use scanbooth::synth::fixtures::PERSON_FIXTURES;
use std::path::{Path, PathBuf};

fn row(label: &str, mesh: &TriMesh, truth: &TriMesh) -> anyhow::Result<()> {
    let acc = against_truth(&measure_body(mesh)?, truth)?;
    let outside: Vec<String> = acc
        .rows
        .iter()
        .filter(|r| !r.within)
        .map(|r| format!("{} {:+.1}", r.id, r.diff_m * 1e3))
        .collect();
    println!(
        "  {label:44} {:2} of 15 within; outside (mm): {}",
        acc.within_count(),
        outside.join(", ")
    );
    Ok(())
}

fn beta_of(fit_json: &Path) -> anyhow::Result<Vec<f64>> {
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(fit_json)?)?;
    v["beta_std"]
        .as_array()
        .ok_or_else(|| anyhow::anyhow!("{}: no `beta_std` array", fit_json.display()))?
        .iter()
        .map(|b| {
            b.as_f64()
                .ok_or_else(|| anyhow::anyhow!("{}: `beta_std` not numbers", fit_json.display()))
        })
        .collect()
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let work = match args.as_slice() {
        [] => tempfile::tempdir()?.keep(),
        [flag, dir] if flag == "--work" => PathBuf::from(dir),
        _ => anyhow::bail!("usage: measurement_floor [--work DIR]"),
    };
    let assets = Assets::locate()?;
    let shaper = Shaper::new(&assets)?;
    let model = Model::embedded_default()?;
    let (embedding, _) = model
        .rig()
        .ok_or_else(|| anyhow::anyhow!("the default model has no rig"))?;
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    for fixture in PERSON_FIXTURES {
        let name = fixture.0;
        let dir = root.join("fixtures/sessions").join(name);
        let out = work.join(name);
        if !out.join("fit.json").exists() {
            eprintln!("replaying {name} into {}", out.display());
            replay_session(&dir, model, &out, &ReplayOptions::default())?;
        }
        let fit = read_ply(&out.join("body_canonical.ply"))?.into_mesh();
        let truth = canonical_truth(&shaper, &dir.join("ground_truth/body.json"))?;
        let (beta_truth, pose) = model.project(&truth.positions)?;
        let pose = pose.ok_or_else(|| anyhow::anyhow!("the default model has no pose"))?;
        println!("{name}:");
        row("fit (canonical pose)", &fit, &truth)?;
        let m = model.synthesize(
            &beta_of(&out.join("fit.json"))?,
            PoseTarget::Pose(&pose.pose),
        )?;
        row("fit's β in the truth's rest posture", &m, &truth)?;
        let m = model.synthesize(&beta_truth, PoseTarget::Pose(&pose.pose))?;
        row("truth projected, its rest posture (floor)", &m, &truth)?;
        let m = model.synthesize(&beta_truth, PoseTarget::Canonical)?;
        row("truth projected, canonical pose", &m, &truth)?;
        let turned: Vec<String> = pose
            .pose
            .local_rotations
            .iter()
            .zip(&embedding.bone_names)
            .skip(1)
            .filter_map(|(q, n)| {
                let deg = q.to_axis_angle().1.to_degrees();
                (deg > 5.0).then(|| format!("{n} {deg:.0}°"))
            })
            .collect();
        println!("  truth's rest posture vs canonical: {}", turned.join(", "));
    }
    Ok(())
}
