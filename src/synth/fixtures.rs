//! The committed session fixtures: what they are and how they are made, in
//! one place for the generator (`cargo run --release --example
//! make_fixtures`) and the test that checks the committed files still equal
//! what this code makes.
//!
//! - `fixtures/sessions/tiny`: the 160×120 booth rig looking at the analytic
//!   standing-person proxy ([`Scene::person_proxy`]), two shots, exact depth.
//!   Needs no assets.
//! - `fixtures/sessions/demo` (640×480, `calib/booth6.json`),
//!   `lowres-320` (320×240) and `lowres-160` (160×120): persons of the
//!   population with seed [`FIXTURE_POPULATION_SEED`] (see [`PERSON_FIXTURES`]),
//!   in the relaxed default pose posed by the 163-bone rig, one shot through
//!   the Kinect-v1 sensor model, with the ground truth in `ground_truth/`.
//!   The body model must be trained on other seeds, so these bodies stay out
//!   of its training set.

use super::analytic::{Scene, render_depth};
use super::people::PeopleGenerator;
use super::scan::{ScanError, ScanOptions, write_synthetic_session};
use crate::calib::Rig;
use crate::io::session::{Manifest, SessionStatus, SessionWriter, ShotFrame};
use std::path::Path;

/// Population seed of the fixture bodies (keep it out of model training).
pub const FIXTURE_POPULATION_SEED: u64 = 20_261_213;

/// The synthetic-person fixtures: (folder under `fixtures/sessions`, rig
/// file under the repository root, person index). Demo and 160×120 are
/// women, 320×240 a man.
pub const PERSON_FIXTURES: [(&str, &str, usize); 3] = [
    ("demo", "calib/booth6.json", 7),
    ("lowres-320", "calib/booth6-320x240.json", 0),
    ("lowres-160", "calib/booth6-160x120.json", 9),
];

/// Writes the `tiny` analytic session into `out` (a new folder) with `rig`
/// (the 160×120 booth).
pub fn write_tiny(out: &Path, rig: &Rig) -> Result<Manifest, ScanError> {
    let scene = Scene::person_proxy();
    let frames: Vec<_> = rig
        .cameras
        .iter()
        .map(|c| render_depth(c, &scene).map(|img| (c.id, img)))
        .collect::<Result<_, _>>()?;
    let mut writer = SessionWriter::create(out, rig, "tiny")?;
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
    Ok(writer.finish(SessionStatus::Complete)?)
}

/// Writes person fixture `index` of `people` (made with
/// [`FIXTURE_POPULATION_SEED`]) seen by `rig` into `out` (a new folder).
pub fn write_person(
    out: &Path,
    name: &str,
    rig: &Rig,
    people: &PeopleGenerator,
    index: usize,
) -> Result<Manifest, FixtureError> {
    let person = people.person(index, None)?;
    let truth = serde_json::to_value(person.truth_record())
        .map_err(|e| FixtureError::Json(e.to_string()))?;
    let options = ScanOptions {
        seed: FIXTURE_POPULATION_SEED + index as u64,
        ..Default::default()
    };
    Ok(write_synthetic_session(
        out,
        name,
        rig,
        &person.mesh,
        Some(&truth),
        &options,
    )?)
}

/// Why a fixture could not be made.
#[derive(Debug, thiserror::Error)]
pub enum FixtureError {
    /// Making the person failed.
    #[error(transparent)]
    Pose(#[from] crate::body::pose::PoseError),
    /// Recording failed.
    #[error(transparent)]
    Scan(#[from] ScanError),
    /// The truth record did not serialise.
    #[error("ground-truth record: {0}")]
    Json(String),
}
