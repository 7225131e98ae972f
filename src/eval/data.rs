//! The instances an evaluation runs on: meshes of the template's topology
//! (body vertices, world m), each in its own pose.
//!
//! - [`load_dir`]: every `*.ply` of a folder in name order, except
//!   `*.canonical.ply` (the rest-pose copies `scanbooth synth population`
//!   writes beside the posed bodies): the output of `scanbooth register
//!   --batch` or of `scanbooth synth population`.
//! - [`generate`]: persons 0..count of the context's seeded population,
//!   each in the relaxed standing pose with the paper's unintended variation
//!   (`PoseVariation::default()`: arms ±15°, elbows 0-25°, legs apart 0-8°,
//!   knees 0-5°, torso SD 4°, head SD 6°; Fig. 1), posed by the 163-bone
//!   rig with dual-quaternion skinning and grounded.

use super::context::EvalContext;
use super::{EvalError, Progress, bad};
use crate::io::ply::read_ply;
use glam::Vec3;
use rayon::prelude::*;
use std::path::Path;

/// A set of instances.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// Where the data came from (a folder, or `population seed S`).
    pub source: String,
    /// One name per instance (file stem, or `person_NNNN`).
    pub names: Vec<String>,
    /// Body vertices of each instance (world, m, template topology).
    pub bodies: Vec<Vec<Vec3>>,
}

impl Dataset {
    /// Number of instances.
    pub fn len(&self) -> usize {
        self.bodies.len()
    }

    /// Whether there are no instances.
    pub fn is_empty(&self) -> bool {
        self.bodies.is_empty()
    }
}

/// Reads every instance mesh of `dir` (module docs); each must have
/// `body_vertex_count` vertices (the error names the file).
pub fn load_dir(dir: &Path, body_vertex_count: usize) -> Result<Dataset, EvalError> {
    let entries = std::fs::read_dir(dir).map_err(|source| EvalError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut paths = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|source| EvalError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.ends_with(".ply") && !name.ends_with(".canonical.ply") && path.is_file() {
            paths.push((name, path));
        }
    }
    paths.sort();
    if paths.is_empty() {
        return Err(bad(
            dir.display().to_string(),
            "*.ply",
            "no instance mesh (expected the PLY meshes of `scanbooth register --batch` or `scanbooth synth population`)",
        ));
    }
    let bodies = paths
        .par_iter()
        .map(|(_, path)| {
            let mesh = read_ply(path)?.into_mesh();
            if mesh.positions.len() != body_vertex_count {
                return Err(bad(
                    path.display().to_string(),
                    "vertex count",
                    format!(
                        "expected {body_vertex_count} vertices (the template's body), found {}",
                        mesh.positions.len()
                    ),
                ));
            }
            if let Some(i) = mesh.positions.iter().position(|p| !p.is_finite()) {
                return Err(bad(
                    path.display().to_string(),
                    format!("vertex {i}"),
                    "expected finite coordinates",
                ));
            }
            Ok(mesh.positions)
        })
        .collect::<Result<Vec<_>, EvalError>>()?;
    Ok(Dataset {
        source: dir.display().to_string(),
        names: paths
            .iter()
            .map(|(n, _)| n.trim_end_matches(".ply").to_string())
            .collect(),
        bodies,
    })
}

/// Persons `0..count` of the context's population in their relaxed poses
/// (module docs). Deterministic for a given population seed.
pub fn generate(
    ctx: &EvalContext,
    count: usize,
    progress: Progress<'_>,
) -> Result<Dataset, EvalError> {
    if count == 0 {
        return Err(bad("options", "count", "expected at least one person"));
    }
    let done = std::sync::atomic::AtomicUsize::new(0);
    let bodies = (0..count)
        .into_par_iter()
        .map(|i| {
            let p = ctx.people.person(i, None)?;
            let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            if n.is_multiple_of(25) || n == count {
                progress(&format!("eval: generated {n}/{count} people"));
            }
            Ok(p.mesh.positions)
        })
        .collect::<Result<Vec<_>, EvalError>>()?;
    Ok(Dataset {
        source: format!(
            "population seed {}, relaxed pose (PoseVariation::default), 163-bone rig, DQS",
            ctx.people.population.seed
        ),
        names: (0..count).map(|i| format!("person_{i:04}")).collect(),
        bodies,
    })
}
