//! Regenerates the committed session fixtures (what they are:
//! `scanbooth::synth::fixtures`).
//!
//! ```sh
//! fixtures/makehuman/fetch                      # the MakeHuman assets (once)
//! cargo run --release --example make_fixtures
//! ```

use scanbooth::body::assets::Assets;
use scanbooth::body::population::PopulationOptions;
use scanbooth::calib::Rig;
use scanbooth::synth::fixtures::{
    FIXTURE_POPULATION_SEED, PERSON_FIXTURES, write_person, write_tiny,
};
use scanbooth::synth::people::PeopleGenerator;
use std::path::Path;

fn fresh(dir: &Path) -> std::io::Result<()> {
    if dir.exists() {
        std::fs::remove_dir_all(dir)?;
    }
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let sessions = root.join("fixtures/sessions");
    std::fs::create_dir_all(&sessions)?;

    let out = sessions.join("tiny");
    fresh(&out)?;
    write_tiny(&out, &Rig::load(&root.join("calib/booth6-160x120.json"))?)?;
    println!("wrote {}", out.display());

    let people = PeopleGenerator::new(
        &Assets::locate()?,
        PopulationOptions {
            seed: FIXTURE_POPULATION_SEED,
            ..Default::default()
        },
    )?;
    for (name, rig_file, index) in PERSON_FIXTURES {
        let out = sessions.join(name);
        fresh(&out)?;
        write_person(
            &out,
            name,
            &Rig::load(&root.join(rig_file))?,
            &people,
            index,
        )?;
        println!("wrote {} (person {index})", out.display());
    }
    Ok(())
}
