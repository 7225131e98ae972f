//! Regenerates the small committed session fixtures from analytic scenes.
//!
//! ```sh
//! cargo run --release --example make_fixtures
//! ```
//!
//! `fixtures/sessions/tiny`: the 160×120 booth rig (`calib/booth6-160x120.json`)
//! looking at the standing-person proxy of `synth::analytic::Scene::person_proxy`
//! (floor, a capsule body and a sphere head), two shots 33 ms apart, exact
//! depth (no sensor noise).

use scanbooth::calib::Rig;
use scanbooth::io::session::{SessionStatus, SessionWriter, ShotFrame};
use scanbooth::synth::analytic::{Scene, render_depth};
use std::path::Path;

fn main() -> anyhow::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let rig = Rig::load(&root.join("calib/booth6-160x120.json"))?;
    let out = root.join("fixtures/sessions/tiny");
    if out.exists() {
        std::fs::remove_dir_all(&out)?;
    }
    let scene = Scene::person_proxy();
    let frames: Vec<_> = rig
        .cameras
        .iter()
        .map(|c| render_depth(c, &scene).map(|img| (c.id, img)))
        .collect::<Result<_, _>>()?;
    std::fs::create_dir_all(out.parent().unwrap_or(root))?;
    let mut writer = SessionWriter::create(&out, &rig, "tiny")?;
    for shot in 0..2u64 {
        let t0 = 1_000_000_000 + shot * 33_333_333;
        let shot_frames: Vec<ShotFrame<'_>> = frames
            .iter()
            .map(|(id, img)| ShotFrame {
                camera: *id,
                depth: img,
                color: None,
                timestamp_ns: t0 + u64::from(*id) * 100_000,
            })
            .collect();
        writer.add_shot(&shot_frames)?;
    }
    writer.finish(SessionStatus::Complete)?;
    println!("wrote {}", out.display());
    Ok(())
}
