//! The accuracy benchmark (`scanbooth eval accuracy`): how close the booth
//! gets to people it has never seen.
//!
//! For person `i = first … first + count − 1` of band `band` of the evaluation
//! population of `seed` ([`crate::synth::evaluation`], outside the model's span
//! by construction) it
//!
//! 1. makes the body and records one shot of it through the rig's sensor
//!    models into `OUT/sessions/NNNN` ([`write_subject_session`]), with the
//!    posed and the canonical ground truth beside it;
//! 2. replays the session through [`crate::replay::replay_session`], the code
//!    path of `scanbooth replay`, into `OUT/replays/NNNN`;
//! 3. scores the replay against the truth ([`score`]): per-vertex error in the
//!    scan pose, surface distance both ways, canonical shape after rigid
//!    alignment, every measurement against the ISO 20685-1 allowance, stature,
//!    facing, and a failed replay's exit code and message;
//! 4. deletes the session and the replay unless asked to keep them.
//!
//! and then summarises the population ([`summary`]) and writes
//!
//! ```text
//! OUT/accuracy.json          options, model, summary and every person's score
//! OUT/people.csv             one row per person
//! OUT/measurements.csv       one row per (person, measurement)
//! OUT/summary.md             the summary as Markdown tables (docs/accuracy.md quotes them)
//! OUT/measurement_errors.png every measurement's errors against its allowance band
//! OUT/vertex_error_vs_stature.png, OUT/vertex_error_vs_bmi.png
//! ```
//!
//! Units: millimetres and degrees in the outputs, metres inside.

pub mod output;
pub mod score;
pub mod summary;

use super::EvalError;
use crate::calib::Rig;
use crate::error::{Classify, ErrorClass};
use crate::model::Model;
use crate::replay::{ReplayOptions, replay_session};
use crate::synth::evaluation::{EVALUATION_SALT, EvalBand, EvalGenerator, write_subject_session};
pub use score::PersonScore;
use score::{Outcome, Truth, score_fit};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;
use summary::{Summary, summarise};

/// What to run.
#[derive(Debug, Clone)]
pub struct AccuracyOptions {
    /// The rig the sessions are recorded with (and replayed from).
    pub rig: Rig,
    /// The booth as it really is, when `rig` is only what it believes (a
    /// rig calibrated by the ball): it renders the views and is
    /// `ground_truth/rig.json`, while the sessions record `rig`. Same
    /// cameras (ids, images) as `rig`. `None`: `rig` itself.
    pub true_rig: Option<Rig>,
    /// People.
    pub count: usize,
    /// Population seed.
    pub seed: u64,
    /// Index of the first person.
    pub first: usize,
    /// Which band of the population.
    pub band: EvalBand,
    /// The replay's settings (the defaults are `scanbooth replay`'s).
    pub replay: ReplayOptions,
    /// Keep every session and replay folder instead of deleting it after
    /// scoring.
    pub keep: bool,
}

/// The model a run used, in its own words.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelSummary {
    /// What it was built from (`scanbooth model info`'s `source`).
    pub source: String,
    /// Training instances.
    pub instances: usize,
    /// Components stored.
    pub components: usize,
    /// Build date.
    pub build_date: String,
}

/// A whole run: what was asked, who was scored, and the figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AccuracyRun {
    /// The rig's name.
    pub rig: String,
    /// The true rig's name, when the views were rendered with another rig
    /// than the one recorded ([`AccuracyOptions::true_rig`]).
    pub true_rig: Option<String>,
    /// Image size of the rig's first camera (px).
    pub resolution: (u32, u32),
    /// The band.
    pub band: EvalBand,
    /// Population seed.
    pub seed: u64,
    /// First person index.
    pub first: usize,
    /// The model.
    pub model: ModelSummary,
    /// The software that ran it.
    pub software: String,
    /// The date it ran (UTC).
    pub date: String,
    /// Wall time of the whole run (s).
    pub seconds: f64,
    /// The figures.
    pub summary: Summary,
    /// Every person, in index order.
    pub people: Vec<PersonScore>,
}

/// The sensor-noise seed of person `index` of population `seed`.
fn sensor_seed(seed: u64, index: usize) -> u64 {
    (seed ^ EVALUATION_SALT)
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(index as u64)
}

/// `truth` and `rig` have the same cameras in the same order (id and image
/// size): else an error naming the first difference.
fn check_same_cameras(truth: &Rig, rig: &Rig) -> Result<(), EvalError> {
    let what = format!("true rig {} against rig {}", truth.name, rig.name);
    if truth.cameras.len() != rig.cameras.len() {
        return Err(super::bad(
            what,
            "cameras",
            format!(
                "{} camera(s) against {}: expected the same cameras",
                truth.cameras.len(),
                rig.cameras.len()
            ),
        ));
    }
    for (k, (t, r)) in truth.cameras.iter().zip(&rig.cameras).enumerate() {
        if (t.id, t.width, t.height) != (r.id, r.width, r.height) {
            return Err(super::bad(
                what,
                format!("cameras[{k}]"),
                format!(
                    "camera {} {}×{} against camera {} {}×{}: expected the same cameras",
                    t.id, t.width, t.height, r.id, r.width, r.height
                ),
            ));
        }
    }
    Ok(())
}

/// Runs the benchmark (module docs) with `model`, people from `generator`,
/// working in `out` (created). `progress(done, total, last)` is called after
/// each person. Errors only when the benchmark itself cannot go on (a body
/// that cannot be made, a folder that cannot be written); a replay that fails
/// is scored as a failure.
pub fn run_accuracy(
    model: &Model,
    generator: &EvalGenerator<'_>,
    options: &AccuracyOptions,
    out: &Path,
    progress: &dyn Fn(usize, usize, &PersonScore),
) -> Result<AccuracyRun, EvalError> {
    let started = Instant::now();
    if options.count == 0 {
        return Err(super::bad(
            "options",
            "count",
            "expected at least one person",
        ));
    }
    for rig in std::iter::once(&options.rig).chain(options.true_rig.as_ref()) {
        if let Some(p) = rig.validate().first() {
            return Err(super::bad(
                format!("rig {}", rig.name),
                p.field.clone(),
                p.message.clone(),
            ));
        }
    }
    if let Some(truth) = &options.true_rig {
        check_same_cameras(truth, &options.rig)?;
    }
    let encoding = super::local_encoding(model)?;
    let sessions = out.join("sessions");
    let replays = out.join("replays");
    for dir in [out, &sessions, &replays] {
        std::fs::create_dir_all(dir).map_err(|source| EvalError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    let mut people = Vec::with_capacity(options.count);
    for k in 0..options.count {
        let index = options.first + k;
        let t = Instant::now();
        let subject = generator.subject(options.seed, options.band, index)?;
        let session_dir = sessions.join(format!("{index:04}"));
        let replay_dir = replays.join(format!("{index:04}"));
        for dir in [&session_dir, &replay_dir] {
            if dir.exists() {
                std::fs::remove_dir_all(dir).map_err(|source| EvalError::Io {
                    path: dir.clone(),
                    source,
                })?;
            }
        }
        write_subject_session(
            &session_dir,
            options.true_rig.as_ref().unwrap_or(&options.rig),
            options.true_rig.as_ref().map(|_| &options.rig),
            &subject,
            sensor_seed(options.seed, index),
        )?;
        let synth_ms = t.elapsed().as_secs_f64() * 1e3;
        let outcome = match replay_session(&session_dir, model, &replay_dir, &options.replay) {
            Ok(report) => {
                let truth = Truth::new(&subject.mesh, &subject.canonical, encoding)
                    .map_err(|reason| super::bad(format!("person {index}"), "truth", reason))?;
                Outcome::Fitted(Box::new(score_fit(
                    &report,
                    &truth,
                    generator.trunk_vertices(),
                )))
            }
            Err(e) => Outcome::Failed {
                exit_code: match e.class() {
                    ErrorClass::BadInput => 2,
                    ErrorClass::Runtime => 1,
                },
                message: e.to_string(),
            },
        };
        if !options.keep {
            for dir in [&session_dir, &replay_dir] {
                // Best effort: a folder left behind costs disk, not figures.
                let _ = std::fs::remove_dir_all(dir);
            }
        }
        let score = PersonScore {
            person: subject.person,
            synth_ms,
            outcome,
        };
        progress(k + 1, options.count, &score);
        people.push(score);
    }
    if !options.keep {
        let _ = std::fs::remove_dir(&sessions);
        let _ = std::fs::remove_dir(&replays);
    }
    let metadata = model.metadata();
    let resolution = options
        .rig
        .cameras
        .first()
        .map_or((0, 0), |c| (c.width, c.height));
    Ok(AccuracyRun {
        rig: options.rig.name.clone(),
        true_rig: options.true_rig.as_ref().map(|r| r.name.clone()),
        resolution,
        band: options.band,
        seed: options.seed,
        first: options.first,
        model: ModelSummary {
            source: metadata.source.clone(),
            instances: metadata.instances,
            components: metadata.components,
            build_date: metadata.build_date.clone(),
        },
        software: format!("scanbooth {}", env!("CARGO_PKG_VERSION")),
        date: crate::model::statistical::utc_date_today(),
        seconds: started.elapsed().as_secs_f64(),
        summary: summarise(&people),
        people,
    })
}
