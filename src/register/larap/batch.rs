//! Registering scans from files, one or a folder at a time: the template and
//! its articulated model loaded once ([`BodyRegistrar`]), one
//! [`LarapSolver`] per worker thread reused across the batch (lattice and
//! symbolic factorisation built once per thread), PLY targets read, landmark
//! files parsed, results written as template-topology meshes.
//!
//! Frames and units: scans, landmarks and results in one frame (the booth
//! world, m, +Y up, the customer facing +Z — the articulated start assumes an
//! upright scan).
//!
//! Landmark files are JSON lists of `{"vertex": V, "point": [x, y, z]}`:
//! template vertex index V (0-based, body vertices of the 13,380-vertex
//! template) and the target position in metres.
use super::{LarapError, LarapOptions, LarapSolver, Registration, Termination};
use crate::body::assets::{Assets, BodyError};
use crate::body::pose::{PoseError, Poser};
use crate::body::template::Template;
use crate::error::{Classify, ErrorClass, classify_io};
use crate::geom::{PointCloud, TriMesh};
use crate::io::atomic::write_atomic;
use crate::io::ply::{PlyData, PlyEncoding, PlyError, encode_mesh_ply, read_ply};
use crate::register::articulated::{
    ArticulatedError, ArticulatedFit, ArticulatedIcp, ArticulatedOptions,
};
use glam::Vec3;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

/// Errors of registering files.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// The MakeHuman template could not be loaded.
    #[error("template: {0} (run fixtures/makehuman/fetch to get the MakeHuman assets)")]
    Assets(#[from] BodyError),
    /// The template's rig or skin weights could not be loaded.
    #[error("template rig: {0}")]
    Rig(#[from] PoseError),
    /// A target PLY could not be read.
    #[error(transparent)]
    Ply(#[from] PlyError),
    /// A target has no usable points or normals.
    #[error("{file}: `{field}`: {problem}")]
    Target {
        /// The target file.
        file: String,
        /// `normals`, `vertices`.
        field: String,
        /// What is wrong and what is expected.
        problem: String,
    },
    /// A landmark file is malformed.
    #[error("{file}: `{field}`: {problem}")]
    Landmarks {
        /// The landmark file.
        file: String,
        /// `[2].point`, `[0].vertex`…
        field: String,
        /// What is wrong and what is expected.
        problem: String,
    },
    /// The articulated start failed.
    #[error("{file}: articulated start: {source}")]
    Articulated {
        /// The target file.
        file: String,
        /// The cause.
        source: ArticulatedError,
    },
    /// The LARAP registration failed.
    #[error("{file}: {source}")]
    Larap {
        /// The target file.
        file: String,
        /// The cause.
        source: LarapError,
    },
    /// A file or folder could not be read or written.
    #[error("{file}: {source}")]
    Io {
        /// The path.
        file: String,
        /// The cause.
        source: std::io::Error,
    },
}

impl Classify for BatchError {
    fn class(&self) -> ErrorClass {
        match self {
            BatchError::Assets(e) => e.class(),
            BatchError::Rig(e) => e.class(),
            BatchError::Ply(e) => e.class(),
            BatchError::Target { .. } | BatchError::Landmarks { .. } => ErrorClass::BadInput,
            BatchError::Articulated { source, .. } => source.class(),
            BatchError::Larap { source, .. } => source.class(),
            BatchError::Io { source, .. } => classify_io(source),
        }
    }
}

/// How the template is placed on the scan before LARAP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum StartMethod {
    /// The articulated ICP (skeleton + skin + per-bone scales, three stages).
    Articulated,
    /// Only the articulated ICP's first stage: one rigid motion and one
    /// uniform scale of the whole template (from the height and box-centre
    /// start).
    Rigid,
}

/// The LARAP options of the scan pipeline (after an articulated start):
/// [`LarapOptions::default`] plus reverse (target → template)
/// correspondences from every 8th target point. Measured on the population
/// (docs/larap.md): they pull the parts no vertex reaches (p95 28.0 → 25.3 mm
/// on rest person 2, 25.8 → 24.6 mm on posed person 1, surface distance
/// 1.5 → 0.8 mm) for about 30 % more LARAP time.
pub fn registration_options() -> LarapOptions {
    LarapOptions {
        reverse_correspondences: true,
        reverse_stride: 8,
        ..LarapOptions::default()
    }
}

/// The template, its articulated models and the LARAP options: everything a
/// registration needs except the per-thread [`LarapSolver`].
pub struct BodyRegistrar {
    template: TriMesh,
    articulated: ArticulatedIcp,
    rigid: ArticulatedIcp,
    larap: LarapOptions,
}

/// One registration's figures (serialisable; for `--json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RegistrationReport {
    /// The start used.
    pub start: StartMethod,
    /// Target points used.
    pub target_points: usize,
    /// Landmarks used.
    pub landmarks: usize,
    /// Outer iterations of the start.
    pub start_iterations: usize,
    /// Mean distance of the start's forward pairs in its last iteration (mm).
    pub start_mean_distance_mm: f64,
    /// One entry per LARAP outer iteration.
    pub iterations: Vec<IterationFigures>,
    /// Why LARAP stopped (`Converged`, `MaxIterations`, `NoCorrespondences`).
    pub termination: String,
    /// Time of the start (ms).
    pub start_ms: f64,
    /// Time of LARAP (ms).
    pub larap_ms: f64,
}

/// One LARAP outer iteration (serialisable form of
/// [`super::IterationReport`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct IterationFigures {
    /// Stage index.
    pub stage: usize,
    /// γ of the stage.
    pub gamma: f64,
    /// E_reg after the iteration (m²).
    pub e_reg: f64,
    /// E_cons after the iteration (m²).
    pub e_cons: f64,
    /// Correspondences kept.
    pub kept: usize,
    /// Mean distance of the kept forward pairs before the solve (mm).
    pub mean_distance_mm: f64,
    /// Nearest neighbours and pruning (ms).
    pub nn_ms: f64,
    /// Factorisation and global steps (ms).
    pub solve_ms: f64,
    /// Local steps (ms).
    pub rotation_ms: f64,
}

/// A registration: the result and its figures.
#[derive(Debug, Clone)]
pub struct BodyRegistration {
    /// The starting pose LARAP began from (m).
    pub start: Vec<Vec3>,
    /// The LARAP result (template topology, m).
    pub larap: Registration,
    /// The figures.
    pub report: RegistrationReport,
}

impl BodyRegistrar {
    /// The MakeHuman template (body vertices, rest pose, m) with its cmu_mb
    /// skeleton and skin, default articulated options, and `larap`.
    pub fn from_assets(assets: &Assets, larap: LarapOptions) -> Result<BodyRegistrar, BatchError> {
        BodyRegistrar::from_assets_with(assets, ArticulatedOptions::default(), larap)
    }

    /// As [`BodyRegistrar::from_assets`] with other articulated options
    /// (their first stage alone is the rigid start).
    pub fn from_assets_with(
        assets: &Assets,
        articulated: ArticulatedOptions,
        larap: LarapOptions,
    ) -> Result<BodyRegistrar, BatchError> {
        let template = Template::load(assets)?;
        let poser = Poser::load(assets, &template, "cmu_mb")?;
        let skeleton = poser.skeleton(&template, template.full_positions())?;
        let body = template.base_body_mesh();
        let normals = body.vertex_normals();
        let model = |options| {
            ArticulatedIcp::new(
                &body.positions,
                &normals,
                &skeleton,
                poser.weights(),
                options,
            )
            .map_err(|source| BatchError::Articulated {
                file: assets.root().display().to_string(),
                source,
            })
        };
        let mut rigid_options = articulated.clone();
        let articulated = model(articulated)?;
        rigid_options.stages.truncate(1);
        let rigid = model(rigid_options)?;
        Ok(BodyRegistrar {
            template: body,
            articulated,
            rigid,
            larap,
        })
    }

    /// From parts: `template` (m) and its articulated model (whose first
    /// stage serves as the rigid start).
    pub fn new(
        template: TriMesh,
        articulated: ArticulatedIcp,
        larap: LarapOptions,
    ) -> Result<BodyRegistrar, BatchError> {
        let mut rigid_options = articulated.options().clone();
        rigid_options.stages.truncate(1);
        let rigid =
            articulated
                .with_options(rigid_options)
                .map_err(|source| BatchError::Articulated {
                    file: "options".into(),
                    source,
                })?;
        Ok(BodyRegistrar {
            template,
            articulated,
            rigid,
            larap,
        })
    }

    /// The template mesh (rest pose, m).
    pub fn template(&self) -> &TriMesh {
        &self.template
    }

    /// A new LARAP solver of the template (one per worker thread).
    pub fn solver(&self) -> Result<LarapSolver, LarapError> {
        LarapSolver::new(&self.template, self.larap.clone())
    }

    /// The articulated (or rigid) start alone.
    pub fn start(
        &self,
        target: &PointCloud,
        method: StartMethod,
    ) -> Result<ArticulatedFit, ArticulatedError> {
        match method {
            StartMethod::Articulated => self.articulated.align(target, None),
            StartMethod::Rigid => self.rigid.align(target, None),
        }
    }

    /// Registers the template to `target` (m, with normals): the start, then
    /// LARAP with `solver` (from [`BodyRegistrar::solver`]) and `landmarks`
    /// (template vertex, target point in m). `name` labels errors.
    pub fn register(
        &self,
        solver: &mut LarapSolver,
        target: &PointCloud,
        method: StartMethod,
        landmarks: &[(u32, Vec3)],
        name: &str,
    ) -> Result<BodyRegistration, BatchError> {
        let t0 = Instant::now();
        let fit = self
            .start(target, method)
            .map_err(|source| BatchError::Articulated {
                file: name.into(),
                source,
            })?;
        let start_ms = t0.elapsed().as_secs_f64() * 1e3;
        let t1 = Instant::now();
        let larap = solver
            .register(target, Some(&fit.vertices), landmarks)
            .map_err(|source| BatchError::Larap {
                file: name.into(),
                source,
            })?;
        let larap_ms = t1.elapsed().as_secs_f64() * 1e3;
        let report = RegistrationReport {
            start: method,
            target_points: target.positions.len(),
            landmarks: landmarks.len(),
            start_iterations: fit.iterations.len(),
            start_mean_distance_mm: fit
                .iterations
                .last()
                .map_or(0.0, |it| it.mean_distance_m * 1e3),
            iterations: larap
                .iterations
                .iter()
                .map(|it| IterationFigures {
                    stage: it.stage,
                    gamma: it.gamma,
                    e_reg: it.e_reg,
                    e_cons: it.e_cons,
                    kept: it.kept,
                    mean_distance_mm: it.mean_distance_m * 1e3,
                    nn_ms: it.nn_time.as_secs_f64() * 1e3,
                    solve_ms: it.solve_time.as_secs_f64() * 1e3,
                    rotation_ms: it.rotation_time.as_secs_f64() * 1e3,
                })
                .collect(),
            termination: match larap.termination {
                Termination::Converged => "Converged",
                Termination::MaxIterations => "MaxIterations",
                Termination::NoCorrespondences => "NoCorrespondences",
            }
            .into(),
            start_ms,
            larap_ms,
        };
        Ok(BodyRegistration {
            start: fit.vertices,
            larap,
            report,
        })
    }
}

/// The target cloud of a PLY: a mesh gives its vertices with area-weighted
/// vertex normals (the file's normals when it has them); a cloud must carry
/// `nx ny nz`. `file` labels errors.
pub fn target_from_ply(data: PlyData, file: &str) -> Result<PointCloud, BatchError> {
    let bad = |field: &str, problem: String| BatchError::Target {
        file: file.into(),
        field: field.into(),
        problem,
    };
    if data.cloud.positions.is_empty() {
        return Err(bad("vertex", "the file has no vertices".into()));
    }
    if data.cloud.normals.is_some() {
        return Ok(PointCloud {
            normals: data.cloud.normals,
            ..PointCloud::from_positions(data.cloud.positions)
        });
    }
    if data.triangles.is_empty() {
        return Err(bad(
            "nx ny nz",
            "a point cloud without normals: give a cloud with vertex normals (nx ny nz, \
             outward) or a triangle mesh"
                .into(),
        ));
    }
    let mesh = data.into_mesh();
    let normals = mesh.vertex_normals();
    Ok(PointCloud {
        normals: Some(normals),
        ..PointCloud::from_positions(mesh.positions)
    })
}

/// Reads a target PLY (see [`target_from_ply`]).
pub fn read_target(path: &Path) -> Result<PointCloud, BatchError> {
    let data = read_ply(path)?;
    target_from_ply(data, &path.display().to_string())
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct LandmarkEntry {
    vertex: u32,
    point: [f32; 3],
}

/// Parses a landmark file's text: a JSON list of
/// `{"vertex": V, "point": [x, y, z]}` (template vertex index, target
/// position in m). Errors name `file` and the entry's field; a vertex index
/// is checked against `template_vertices`.
pub fn parse_landmarks(
    text: &str,
    file: &str,
    template_vertices: usize,
) -> Result<Vec<(u32, Vec3)>, BatchError> {
    let mut de = serde_json::Deserializer::from_str(text);
    let entries: Vec<LandmarkEntry> =
        serde_path_to_error::deserialize(&mut de).map_err(|e| BatchError::Landmarks {
            file: file.into(),
            field: e.path().to_string(),
            problem: format!(
                "{} (expected a list of {{\"vertex\": index, \"point\": [x, y, z]}} in metres)",
                e.inner()
            ),
        })?;
    let mut out = Vec::with_capacity(entries.len());
    for (k, e) in entries.iter().enumerate() {
        if e.vertex as usize >= template_vertices {
            return Err(BatchError::Landmarks {
                file: file.into(),
                field: format!("[{k}].vertex"),
                problem: format!(
                    "vertex {} does not exist (the template has {template_vertices} vertices)",
                    e.vertex
                ),
            });
        }
        let p = Vec3::from_array(e.point);
        if !p.is_finite() {
            return Err(BatchError::Landmarks {
                file: file.into(),
                field: format!("[{k}].point"),
                problem: "expected three finite coordinates in metres".into(),
            });
        }
        out.push((e.vertex, p));
    }
    Ok(out)
}

/// Reads a landmark file (see [`parse_landmarks`]).
pub fn read_landmarks(
    path: &Path,
    template_vertices: usize,
) -> Result<Vec<(u32, Vec3)>, BatchError> {
    let text = std::fs::read_to_string(path).map_err(|source| BatchError::Io {
        file: path.display().to_string(),
        source,
    })?;
    parse_landmarks(&text, &path.display().to_string(), template_vertices)
}

/// One file to register.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BatchJob {
    /// The target PLY.
    pub target: PathBuf,
    /// Its landmark file, if any.
    pub landmarks: Option<PathBuf>,
    /// Where the registered mesh goes.
    pub out: PathBuf,
}

/// The jobs of a folder: every `*.ply` directly in `dir` (sorted by name),
/// each with `NAME.landmarks.json` beside it when that exists, written to
/// `out_dir/NAME.ply`.
pub fn folder_jobs(dir: &Path, out_dir: &Path) -> Result<Vec<BatchJob>, BatchError> {
    let io = |source| BatchError::Io {
        file: dir.display().to_string(),
        source,
    };
    let mut jobs = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        let is_ply = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("ply"));
        let (Some(stem), Some(name)) = (path.file_stem(), path.file_name()) else {
            continue;
        };
        if !is_ply || !path.is_file() {
            continue;
        }
        let lm = dir.join(format!("{}.landmarks.json", stem.to_string_lossy()));
        jobs.push(BatchJob {
            landmarks: lm.is_file().then_some(lm),
            out: out_dir.join(name),
            target: path,
        });
    }
    jobs.sort_by(|a, b| a.target.cmp(&b.target));
    Ok(jobs)
}

/// What became of one job.
#[derive(Debug)]
pub struct BatchOutcome {
    /// The job.
    pub job: BatchJob,
    /// Its figures, or why it failed.
    pub result: Result<RegistrationReport, BatchError>,
}

/// Reads `target` (and `landmarks`), registers and writes the result to
/// `out` (binary PLY mesh, template topology, atomic write).
pub fn register_file(
    registrar: &BodyRegistrar,
    solver: &mut LarapSolver,
    job: &BatchJob,
    method: StartMethod,
) -> Result<RegistrationReport, BatchError> {
    let target = read_target(&job.target)?;
    let landmarks = match &job.landmarks {
        Some(p) => read_landmarks(p, registrar.template.positions.len())?,
        None => Vec::new(),
    };
    let name = job.target.display().to_string();
    let r = registrar.register(solver, &target, method, &landmarks, &name)?;
    let mesh = TriMesh::new(r.larap.vertices, registrar.template.triangles.clone());
    let bytes = encode_mesh_ply(&mesh, PlyEncoding::BinaryLittleEndian)?;
    write_atomic(&job.out, &bytes).map_err(|source| BatchError::Io {
        file: job.out.display().to_string(),
        source,
    })?;
    Ok(r.report)
}

/// Registers every job in parallel (rayon), one [`LarapSolver`] per worker
/// thread kept in a pool and reused. A failing job does not stop the
/// others; `done` is called after each job (from a worker thread) and the
/// outcomes come back in the jobs' order.
pub fn register_batch(
    registrar: &BodyRegistrar,
    jobs: &[BatchJob],
    method: StartMethod,
    done: &(dyn Fn(&BatchOutcome) + Sync),
) -> Vec<BatchOutcome> {
    let pool: Mutex<Vec<LarapSolver>> = Mutex::new(Vec::new());
    jobs.par_iter()
        .with_max_len(1)
        .map(|job| {
            let taken = pool.lock().ok().and_then(|mut p| p.pop());
            let solver = match taken {
                Some(s) => Ok(s),
                None => registrar.solver().map_err(|source| BatchError::Larap {
                    file: job.target.display().to_string(),
                    source,
                }),
            };
            let result = solver.and_then(|mut solver| {
                let r = register_file(registrar, &mut solver, job, method);
                if let Ok(mut p) = pool.lock() {
                    p.push(solver);
                }
                r
            });
            let outcome = BatchOutcome {
                job: job.clone(),
                result,
            };
            done(&outcome);
            outcome
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn landmark_errors_name_the_file_and_field() {
        let ok = parse_landmarks(
            r#"[{"vertex": 3, "point": [0.1, 1.2, -0.05]}]"#,
            "lm.json",
            10,
        )
        .unwrap();
        assert_eq!(ok, vec![(3, Vec3::new(0.1, 1.2, -0.05))]);
        let e = parse_landmarks(r#"[{"vertex": 3, "point": [0.1, 1.2]}]"#, "lm.json", 10)
            .unwrap_err()
            .to_string();
        assert!(e.contains("lm.json") && e.contains("[0].point"), "{e}");
        let e = parse_landmarks(
            r#"[{"vertex": 1, "point": [0, 0, 0]}, {"vertx": 3, "point": [0, 0, 0]}]"#,
            "lm.json",
            10,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("[1]") && e.contains("vertx"), "{e}");
        let e = parse_landmarks(r#"[{"vertex": 10, "point": [0, 0, 0]}]"#, "lm.json", 10)
            .unwrap_err()
            .to_string();
        assert!(e.contains("[0].vertex") && e.contains("10 vertices"), "{e}");
    }

    #[test]
    fn a_cloud_without_normals_is_refused_and_a_mesh_gets_vertex_normals() {
        let cloud = PointCloud::from_positions(vec![Vec3::ZERO, Vec3::X, Vec3::Y]);
        let data = PlyData {
            cloud: cloud.clone(),
            triangles: Vec::new(),
            encoding: PlyEncoding::Ascii,
            polygons_triangulated: 0,
        };
        let e = target_from_ply(data.clone(), "scan.ply")
            .unwrap_err()
            .to_string();
        assert!(e.contains("scan.ply") && e.contains("nx ny nz"), "{e}");
        let mesh = PlyData {
            triangles: vec![[0, 1, 2]],
            ..data
        };
        let t = target_from_ply(mesh, "scan.ply").unwrap();
        assert_eq!(t.normals.unwrap(), vec![Vec3::Z; 3]);
    }
}
