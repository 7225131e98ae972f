//! The statistical body model: an encoding (vertex, global, local skeletal
//! or SCAPE) with everything it needs to encode and decode, the PCA over
//! encoded instances, the template's body triangles and metadata, in one
//! model file that needs nothing else (no MakeHuman assets) to be used.
//!
//! Frames and units: meshes are body vertices of the template's topology in
//! world metres (+Y up, facing +Z); features are in the encoding's units
//! (metres, metres × skin weight for the local encoding, dimensionless for
//! SCAPE); shape coefficients β are in standard deviations of the PCA.
//!
//! **Storage** (docs/model-format.md, "Statistical model"): the PCA mean,
//! variances and total variance as f64, the components as **f32** (the
//! in-memory model holds exactly the f32-rounded values, so a model read
//! back is bit-identical to the one built), the skeleton embedding and
//! offset regressor as JSON metadata, skin weights, template positions and
//! triangles as arrays. [`Model::build`] returns the model as it reads back
//! from its own bytes, so build → write → read is exact.

use super::encoding::{
    EncodedPose, Encoding, EncodingError, PoseTarget, weights_from_triplets, weights_to_triplets,
};
use super::file::{ModelFile, ModelFileError, ModelFileWriter};
use super::global::{GlobalEncoding, Unpose};
use super::instance::SkeletonEmbedding;
use super::local::{LocalEncoding, OffsetRegressor};
use super::pca::{InMemorySource, Pca, PcaError, PcaMethod};
use super::scape::{ScapeEncoder, ScapeError, centroid, triangle_parts};
use super::storage::{ComponentStorage, read_components, write_components};
use super::vertex::VertexEncoding;
use crate::body::assets::{Assets, BodyError};
use crate::body::pose::{PoseError, Poser};
use crate::body::regressor::{FitOptions, JointRegressor};
use crate::body::shape::Shaper;
use crate::body::skeleton::Skeleton;
use crate::body::weights::SkinWeights;
use crate::error::{Classify, ErrorClass};
use crate::geom::{RigidTransform, TriMesh};
use glam::{DQuat, DVec3, Vec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

/// The attribution every model carries (the template, rig and weights come
/// from MakeHuman's CC0 assets).
pub const ATTRIBUTION: &str = "derived from MakeHuman CC0 assets via anny 0.6.2";

/// The committed default model (`models/default.sbmodel`, local encoding).
static DEFAULT_MODEL_BYTES: &[u8] = include_bytes!("../../models/default.sbmodel");

/// Errors of building, reading and using a [`Model`].
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The container could not be read or written.
    #[error(transparent)]
    File(#[from] ModelFileError),
    /// The PCA failed.
    #[error("PCA: {0}")]
    Pca(#[from] PcaError),
    /// Encoding or decoding failed.
    #[error(transparent)]
    Encoding(#[from] EncodingError),
    /// The SCAPE encoder failed.
    #[error("SCAPE: {0}")]
    Scape(#[from] ScapeError),
    /// The MakeHuman assets could not be loaded (only when building an
    /// encoder from them).
    #[error("MakeHuman assets: {0} (run fixtures/makehuman/fetch)")]
    Body(#[from] BodyError),
    /// The rig could not be loaded (only when building from the assets).
    #[error("MakeHuman rig: {0}")]
    Pose(#[from] PoseError),
    /// One training instance could not be used.
    #[error("instance {index}: {reason}")]
    Instance {
        /// Index of the instance in the input.
        index: usize,
        /// What is wrong and what was expected.
        reason: String,
    },
    /// The model file is a valid container but its model data is not.
    #[error("{file}: field `{field}`: {reason}")]
    Data {
        /// The file (or `embedded default model`).
        file: PathBuf,
        /// The field (`metadata.model.kind`, `skin_weight_bone`).
        field: String,
        /// What was expected and found.
        reason: String,
    },
    /// A caller argument is wrong (options, coefficients, pose).
    #[error("{what}: {reason}")]
    Argument {
        /// Which argument.
        what: String,
        /// What was expected.
        reason: String,
    },
}

impl Classify for ModelError {
    fn class(&self) -> ErrorClass {
        match self {
            ModelError::File(e) => e.class(),
            ModelError::Pca(e) => e.class(),
            ModelError::Encoding(e) => e.class(),
            ModelError::Scape(e) => e.class(),
            ModelError::Body(e) => e.class(),
            ModelError::Pose(e) => e.class(),
            ModelError::Instance { .. } | ModelError::Data { .. } | ModelError::Argument { .. } => {
                ErrorClass::BadInput
            }
        }
    }
}

/// Which encoding a model is built in (also the columns of the paper's
/// Fig. 5 in `eval`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EncodingKind {
    /// Stacked positions (Allen et al., paper §2.2).
    Vertex,
    /// Un-posed into the canonical pose (paper §2.4).
    Global,
    /// Bone vertices (paper §2.5).
    Local,
    /// Per-triangle deformation gradients (the SCAPE baseline).
    Scape,
}

impl EncodingKind {
    /// All four, in the order of the evaluation report's columns.
    pub const ALL: [EncodingKind; 4] = [
        EncodingKind::Vertex,
        EncodingKind::Global,
        EncodingKind::Local,
        EncodingKind::Scape,
    ];

    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            EncodingKind::Vertex => "vertex",
            EncodingKind::Global => "global",
            EncodingKind::Local => "local",
            EncodingKind::Scape => "scape",
        }
    }

    /// Parses [`EncodingKind::name`].
    pub fn parse(name: &str) -> Option<EncodingKind> {
        EncodingKind::ALL.into_iter().find(|k| k.name() == name)
    }

    /// Whether the encoding needs the skeleton embedding and skin weights.
    pub fn needs_rig(self) -> bool {
        self != EncodingKind::Vertex
    }
}

/// The rig of the skeletal encodings (and of SCAPE's part rotations): the
/// skeleton embedding and the skin weights on the body vertices.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelRig {
    /// Joint regressor, roll references, canonical structure.
    pub embedding: SkeletonEmbedding,
    /// Skin weights of the rig on the body vertices.
    pub weights: SkinWeights,
}

/// What [`Model::build`] encodes with: the kind, the template (body
/// vertices at rest, world m, and its triangles: the model's topology) and,
/// for every kind but the vertex encoding, the rig.
#[derive(Debug, Clone)]
pub struct ModelEncoder {
    /// The encoding.
    pub kind: EncodingKind,
    /// The template body mesh at rest (world, m): its triangles are the
    /// model's, its positions SCAPE's rest template.
    pub template: TriMesh,
    /// Skeleton embedding and skin weights (required except for `Vertex`).
    pub rig: Option<ModelRig>,
    /// Local encoding only: derive the bone offsets from the bone vertices
    /// with this regressor; `None` carries them as features (the default,
    /// `docs/model.md`).
    pub offsets: Option<OffsetRegressor>,
}

impl ModelEncoder {
    /// The encoder of `kind` from the MakeHuman assets: the template, the
    /// `cmu_mb` rig and its skin weights, the joint regressor fitted on the
    /// shape space (`FitOptions::default()`, seconds) and the roll offsets
    /// calibrated on 8 rest bodies of population seed 5 (as
    /// `tests/encodings.rs`). Offsets carried.
    pub fn from_assets(assets: &Assets, kind: EncodingKind) -> Result<ModelEncoder, ModelError> {
        let shaper = Shaper::new(assets)?;
        let template = shaper.template();
        let poser = Poser::load(assets, template, "cmu_mb")?;
        let template_skeleton = poser.skeleton(template, template.full_positions())?;
        let body = template.base_body_mesh();
        let regressor = JointRegressor::fit_with_weights(
            &shaper,
            poser.rig(),
            Some(poser.weights()),
            &FitOptions::default(),
        )?;
        let calib = poser.rest_bodies(&shaper, 5, 8)?;
        let refs: Vec<(&[Vec3], &Skeleton)> =
            calib.iter().map(|(b, s)| (b.as_slice(), s)).collect();
        let embedding = SkeletonEmbedding::new(
            poser.rig(),
            regressor,
            poser.weights(),
            &template_skeleton,
            &body.positions,
            &refs,
        )?;
        Ok(ModelEncoder {
            kind,
            template: body,
            rig: Some(ModelRig {
                embedding,
                weights: poser.weights().clone(),
            }),
            offsets: None,
        })
    }

    /// The encoder of `kind` reusing the template and rig stored in `model`
    /// (e.g. [`Model::embedded_default`]): no MakeHuman assets needed.
    /// Errors when `kind` needs a rig and `model` (a vertex model) has none.
    pub fn from_model(model: &Model, kind: EncodingKind) -> Result<ModelEncoder, ModelError> {
        let rig = model.rig().map(|(embedding, weights)| ModelRig {
            embedding: embedding.clone(),
            weights: weights.clone(),
        });
        if kind.needs_rig() && rig.is_none() {
            return Err(ModelError::Argument {
                what: "encoder".into(),
                reason: format!(
                    "the {} encoding needs a skeleton; the {} model has none",
                    kind.name(),
                    model.kind().name()
                ),
            });
        }
        Ok(ModelEncoder {
            kind,
            template: model.template().clone(),
            rig,
            offsets: model.local().and_then(|l| l.offset_regressor().cloned()),
        })
    }
}

/// A step of a long build, for progress reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BuildProgress {
    /// `encode`, `pca` or `write`.
    pub stage: &'static str,
    /// Items done in this stage.
    pub done: usize,
    /// Items in this stage.
    pub total: usize,
}

/// Progress callback of [`Model::build`] (called from worker threads).
pub type ProgressFn = Arc<dyn Fn(BuildProgress) + Send + Sync>;

/// Options of [`Model::build`].
#[derive(Clone)]
pub struct BuildOptions {
    /// Number of components kept (capped at what the data gives, K − 1 at
    /// most). `None`: the smallest count that explains `variance_target`.
    pub components: Option<usize>,
    /// Fraction of the total variance to keep when `components` is `None`
    /// (0 < t ≤ 1).
    pub variance_target: f64,
    /// Seed of the randomised PCA (used above 2,000 instances).
    pub seed: u64,
    /// Where the instances came from (free text, stored in the metadata).
    pub source: String,
    /// Build date stored in the metadata (`None`: today, UTC, `YYYY-MM-DD`).
    pub build_date: Option<String>,
    /// Progress callback.
    pub progress: Option<ProgressFn>,
}

impl Default for BuildOptions {
    /// 95 % of the variance, seed 0, no source text, today's date.
    fn default() -> Self {
        BuildOptions {
            components: None,
            variance_target: 0.95,
            seed: 0,
            source: String::new(),
            build_date: None,
            progress: None,
        }
    }
}

impl std::fmt::Debug for BuildOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BuildOptions")
            .field("components", &self.components)
            .field("variance_target", &self.variance_target)
            .field("seed", &self.seed)
            .field("source", &self.source)
            .field("build_date", &self.build_date)
            .field("progress", &self.progress.is_some())
            .finish()
    }
}

/// Metadata of a model (`metadata.model` of the file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelMetadata {
    /// The software that built it (`scanbooth 0.1.0`).
    pub software: String,
    /// The encoding.
    pub encoding: EncodingKind,
    /// Instances the PCA was fitted on.
    pub instances: usize,
    /// Where the instances came from.
    pub source: String,
    /// Build date (UTC, `YYYY-MM-DD`).
    pub build_date: String,
    /// Components kept.
    pub components: usize,
    /// Fraction of the total variance the kept components explain.
    pub explained_variance: f64,
    /// Feature dimension D.
    pub feature_dim: usize,
    /// `gram` or `randomized`.
    pub pca_method: String,
    /// How the components are stored (`f32` or `f16`, [`ComponentStorage`]).
    pub component_storage: String,
    /// Attribution ([`ATTRIBUTION`]).
    pub attribution: String,
    /// Skeletal encodings: every bone's mean local rotation (relative to
    /// the canonical structure, quaternion `[x, y, z, w]`) over the
    /// training instances in their own poses (chordal mean), the typical
    /// pose of the data. The fit starts from it and holds its frozen bones
    /// at it. Absent in files built before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_pose: Option<Vec<[f64; 4]>>,
}

/// The encoder inside a model.
#[derive(Debug)]
enum Encoder {
    Vertex(VertexEncoding),
    Global(GlobalEncoding),
    Local(LocalEncoding),
    Scape(Box<ScapeParts>),
}

/// SCAPE with the rig that gives its part rotations.
#[derive(Debug)]
struct ScapeParts {
    encoder: ScapeEncoder,
    embedding: SkeletonEmbedding,
    weights: SkinWeights,
    /// Bone → world frames embedded in the template at rest.
    template_frames: Vec<RigidTransform>,
    /// Bone offsets of the template's skeleton (m), for pose targets.
    template_offsets: Vec<DVec3>,
    /// Centroid of the template at rest (world, m).
    template_centroid: DVec3,
}

impl ScapeParts {
    fn rotations(&self, frames: &[RigidTransform]) -> Vec<DQuat> {
        frames
            .iter()
            .zip(&self.template_frames)
            .map(|(f, f0)| DQuat::from_mat3(&(f.rotation * f0.rotation.transpose())).normalize())
            .collect()
    }
}

/// A statistical body model (module docs).
#[derive(Debug)]
pub struct Model {
    encoder: Encoder,
    pca: Pca,
    template: TriMesh,
    metadata: ModelMetadata,
}

fn data_err(file: &Path, field: impl Into<String>, reason: impl Into<String>) -> ModelError {
    ModelError::Data {
        file: file.to_path_buf(),
        field: field.into(),
        reason: reason.into(),
    }
}

/// Today's date (UTC) as `YYYY-MM-DD`, from the system clock.
pub fn utc_date_today() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    utc_date_of_unix_days((secs / 86_400) as i64)
}

/// The civil date (proleptic Gregorian, `YYYY-MM-DD`) of `days` since
/// 1970-01-01.
pub fn utc_date_of_unix_days(days: i64) -> String {
    // Shift the epoch to 0000-03-01 so that leap days end a 400-year era.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}")
}

impl Model {
    /// Builds a model: encodes every instance (body vertices of the
    /// template's topology, world m, any pose) with `encoder`, fits the PCA
    /// (`Pca::fit_auto`: Gram up to 2,000 instances, randomised above),
    /// keeps the components `options` asks for, rounds them to f32 (their
    /// storage) and returns the model exactly as it reads back from its
    /// file. Needs at least 2 instances.
    pub fn build(
        instances: &[Vec<Vec3>],
        encoder: ModelEncoder,
        options: &BuildOptions,
    ) -> Result<Model, ModelError> {
        let progress = |stage, done, total| {
            if let Some(p) = &options.progress {
                p(BuildProgress { stage, done, total });
            }
        };
        if instances.len() < 2 {
            return Err(ModelError::Argument {
                what: "instances".into(),
                reason: format!("{} given, expected at least 2", instances.len()),
            });
        }
        if !(options.variance_target > 0.0 && options.variance_target <= 1.0) {
            return Err(ModelError::Argument {
                what: "variance_target".into(),
                reason: format!("{} (expected 0 < t ≤ 1)", options.variance_target),
            });
        }
        if options.components == Some(0) {
            return Err(ModelError::Argument {
                what: "components".into(),
                reason: "0 (expected at least 1)".into(),
            });
        }
        let kind = encoder.kind;
        let n = encoder.template.vertex_count();
        // Reading renormalises the stored weights: start from weights that
        // are a fixed point of that (a few rounds; each changes ≤ 1 ulp).
        let rig = match encoder.rig {
            Some(mut r) => {
                for _ in 0..32 {
                    let trip = weights_to_triplets(&r.weights);
                    let again = weights_from_triplets(
                        &trip,
                        r.weights.vertex_count(),
                        r.weights.bone_count(),
                        "weights",
                    )?;
                    if weights_to_triplets(&again) == trip {
                        break;
                    }
                    r.weights = again;
                }
                Some(r)
            }
            None => None,
        };
        for (index, mesh) in instances.iter().enumerate() {
            if mesh.len() != n {
                return Err(ModelError::Instance {
                    index,
                    reason: format!(
                        "{} vertices, expected the template's {n} (template topology)",
                        mesh.len()
                    ),
                });
            }
        }
        let mean_pose = match (&rig, kind) {
            (Some(r), EncodingKind::Local | EncodingKind::Global) => Some(
                r.embedding
                    .mean_pose(instances)
                    .map_err(|(index, e)| ModelError::Instance {
                        index,
                        reason: e.to_string(),
                    })?
                    .into_iter()
                    .map(|q| [q.x, q.y, q.z, q.w])
                    .collect(),
            ),
            _ => None,
        };
        let enc = Encoder::from_parts(encoder.kind, &encoder.template, rig, encoder.offsets)?;
        let dim = enc.dim();
        let k = instances.len();
        let done = std::sync::atomic::AtomicUsize::new(0);
        let mut data = vec![0f32; k * dim];
        data.par_chunks_mut(dim)
            .zip(instances.par_iter())
            .enumerate()
            .try_for_each(|(index, (row, mesh))| -> Result<(), ModelError> {
                let (features, _) = enc.encode(mesh).map_err(|e| ModelError::Instance {
                    index,
                    reason: e.to_string(),
                })?;
                for (r, f) in row.iter_mut().zip(&features) {
                    *r = *f as f32;
                }
                let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                progress("encode", d, k);
                Ok(())
            })?;
        progress("pca", 0, 1);
        let mut source = InMemorySource::new(dim, data)?;
        let max_components = options.components.unwrap_or(k).min(k - 1).max(1);
        let (full, method) = Pca::fit_auto(&mut source, max_components, options.seed)?;
        drop(source);
        progress("pca", 1, 1);
        let ratios = full.explained_variance_ratio();
        let keep = match options.components {
            Some(m) => m.min(full.n_components()),
            None => {
                let mut sum = 0.0;
                let mut m = ratios.len();
                for (i, r) in ratios.iter().enumerate() {
                    sum += r;
                    if sum >= options.variance_target - 1e-12 {
                        m = i + 1;
                        break;
                    }
                }
                m
            }
        }
        .max(1)
        .min(full.n_components());
        let d = full.dim();
        let components: Vec<f64> = full.components()[..keep * d]
            .iter()
            .map(|&x| f64::from(x as f32))
            .collect();
        let pca = Pca::from_parts(
            full.mean().to_vec(),
            components,
            full.variances()[..keep].to_vec(),
            full.total_variance(),
            full.instances(),
        )?;
        let explained = ratios[..keep].iter().sum();
        let metadata = ModelMetadata {
            software: format!("scanbooth {}", env!("CARGO_PKG_VERSION")),
            encoding: kind,
            instances: k,
            source: options.source.clone(),
            build_date: options.build_date.clone().unwrap_or_else(utc_date_today),
            components: keep,
            explained_variance: explained,
            feature_dim: d,
            pca_method: match method {
                PcaMethod::Gram => "gram".into(),
                PcaMethod::Randomized(_) => "randomized".into(),
            },
            component_storage: "f32".into(),
            attribution: ATTRIBUTION.into(),
            mean_pose,
        };
        let raw = Model {
            encoder: enc,
            pca,
            template: encoder.template,
            metadata,
        };
        // Return the model as it reads back: stored weights are normalised
        // again and JSON numbers parsed again on reading, so serialise and
        // parse until the bytes no longer change (one or two rounds).
        progress("write", 0, 1);
        let source = Path::new("built model");
        let mut bytes = raw.to_bytes()?;
        let mut model = Model::from_bytes(bytes.clone(), source)?;
        for _ in 0..8 {
            let again = model.to_bytes()?;
            if again == bytes {
                break;
            }
            model = Model::from_bytes(again.clone(), source)?;
            bytes = again;
        }
        progress("write", 1, 1);
        Ok(model)
    }

    /// The training data's mean pose ([`ModelMetadata::mean_pose`]): one
    /// local rotation per bone, `None` for models without it.
    pub fn mean_pose(&self) -> Option<Vec<DQuat>> {
        self.metadata.mean_pose.as_ref().map(|p| {
            p.iter()
                .map(|q| DQuat::from_xyzw(q[0], q[1], q[2], q[3]).normalize())
                .collect()
        })
    }

    /// The same model with only its first `m` components (1 ≤ m ≤ the
    /// component count); metadata updated (components, explained variance).
    pub fn with_components(mut self, m: usize) -> Result<Model, ModelError> {
        let have = self.pca.n_components();
        if m == 0 || m > have {
            return Err(ModelError::Argument {
                what: "components".into(),
                reason: format!("{m}, expected 1 to {have}"),
            });
        }
        let d = self.pca.dim();
        let pca = Pca::from_parts(
            self.pca.mean().to_vec(),
            self.pca.components()[..m * d].to_vec(),
            self.pca.variances()[..m].to_vec(),
            self.pca.total_variance(),
            self.pca.instances(),
        )?;
        self.metadata.components = m;
        self.metadata.explained_variance = pca.explained_variance_ratio().iter().sum();
        self.pca = pca;
        Ok(self)
    }

    /// The same model with its components rounded to `storage` (and
    /// written so): [`ComponentStorage::F16`] halves the file.
    pub fn with_component_storage(
        mut self,
        storage: ComponentStorage,
    ) -> Result<Model, ModelError> {
        let comps: Vec<f64> = self
            .pca
            .components()
            .iter()
            .map(|&x| storage.round(x))
            .collect();
        self.pca = Pca::from_parts(
            self.pca.mean().to_vec(),
            comps,
            self.pca.variances().to_vec(),
            self.pca.total_variance(),
            self.pca.instances(),
        )?;
        self.metadata.component_storage = storage.name().into();
        Ok(self)
    }

    /// Reads a model file (docs/model-format.md); every error names the file.
    pub fn read(path: &Path) -> Result<Model, ModelError> {
        let file = ModelFile::read(path)?;
        Model::from_file(&file)
    }

    /// Parses a model from its bytes; `source` names it in errors.
    pub fn from_bytes(bytes: Vec<u8>, source: &Path) -> Result<Model, ModelError> {
        let file = ModelFile::parse(bytes, source)?;
        Model::from_file(&file)
    }

    /// The committed default model (`models/default.sbmodel`, local
    /// encoding, `models/README.md`), embedded in the binary and parsed once.
    pub fn embedded_default() -> Result<&'static Model, ModelError> {
        static DEFAULT: OnceLock<Result<Model, String>> = OnceLock::new();
        let parsed = DEFAULT.get_or_init(|| {
            Model::from_bytes(
                DEFAULT_MODEL_BYTES.to_vec(),
                Path::new("embedded default model (models/default.sbmodel)"),
            )
            .map_err(|e| e.to_string())
        });
        parsed.as_ref().map_err(|reason| ModelError::Data {
            file: PathBuf::from("embedded default model (models/default.sbmodel)"),
            field: "(whole file)".into(),
            reason: reason.clone(),
        })
    }

    /// Writes the model atomically (temporary file, fsync, rename).
    pub fn write(&self, path: &Path) -> Result<(), ModelError> {
        Ok(self.writer()?.write(path)?)
    }

    /// The model file's bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>, ModelError> {
        Ok(self.writer()?.to_bytes()?)
    }

    fn writer(&self) -> Result<ModelFileWriter, ModelError> {
        let mut w = ModelFileWriter::new(self.kind().name());
        let json = |v: &dyn erased::ToJson| v.to_json();
        w.set_metadata("model", json(&self.metadata)?);
        let n = self.template.vertex_count();
        let positions: Vec<f32> = self
            .template
            .positions
            .iter()
            .flat_map(|p| p.to_array())
            .collect();
        w.add_array("template_positions", &[n, 3], &positions)?;
        let tris: Vec<u32> = self.template.triangles.iter().flatten().copied().collect();
        w.add_array(
            "template_triangles",
            &[self.template.triangles.len(), 3],
            &tris,
        )?;
        if let Some((embedding, weights)) = self.rig() {
            w.set_metadata("skeleton", json(embedding)?);
            let trip = weights_to_triplets(weights);
            let v: Vec<u32> = trip.iter().map(|t| t.0).collect();
            let b: Vec<u32> = trip.iter().map(|t| t.1).collect();
            let x: Vec<f64> = trip.iter().map(|t| t.2).collect();
            w.add_array("skin_weight_vertex", &[trip.len()], &v)?;
            w.add_array("skin_weight_bone", &[trip.len()], &b)?;
            w.add_array("skin_weight_value", &[trip.len()], &x)?;
        }
        if let Some(reg) = self.local().and_then(LocalEncoding::offset_regressor) {
            w.set_metadata("offset_regressor", json(reg)?);
        }
        if let Encoder::Global(g) = &self.encoder {
            w.set_metadata(
                "global_unpose",
                serde_json::Value::String(
                    match g.unpose {
                        Unpose::BlendOfInverses => "blend_of_inverses",
                        Unpose::InverseOfBlend => "inverse_of_blend",
                    }
                    .into(),
                ),
            );
        }
        let (d, m) = (self.pca.dim(), self.pca.n_components());
        w.add_array("pca_mean", &[d], self.pca.mean())?;
        let storage = ComponentStorage::parse(&self.metadata.component_storage)
            .unwrap_or(ComponentStorage::F32);
        write_components(&mut w, &self.pca, storage)?;
        w.add_array("pca_variances", &[m], self.pca.variances())?;
        w.add_array("pca_total_variance", &[], &[self.pca.total_variance()])?;
        w.set_metadata(
            "pca",
            serde_json::json!({ "components": m, "instances": self.pca.instances() }),
        );
        Ok(w)
    }

    fn from_file(file: &ModelFile) -> Result<Model, ModelError> {
        let path = file.path();
        let meta_value = file
            .metadata()
            .get("model")
            .ok_or_else(|| data_err(path, "metadata.model", "missing (not a statistical model)"))?;
        let metadata: ModelMetadata = serde_json::from_value(meta_value.clone())
            .map_err(|e| data_err(path, "metadata.model", e.to_string()))?;
        if file.encoding() != metadata.encoding.name() {
            return Err(data_err(
                path,
                "encoding",
                format!(
                    "`{}` in the header but `{}` in metadata.model.encoding",
                    file.encoding(),
                    metadata.encoding.name()
                ),
            ));
        }
        let pos = file.array_f32("template_positions")?;
        if pos.shape.len() != 2 || pos.shape[1] != 3 {
            return Err(data_err(
                path,
                "template_positions.shape",
                format!("{:?}, expected [N, 3]", pos.shape),
            ));
        }
        let n = pos.shape[0];
        let tri = file.array_u32("template_triangles")?;
        if tri.shape.len() != 2 || tri.shape[1] != 3 {
            return Err(data_err(
                path,
                "template_triangles.shape",
                format!("{:?}, expected [T, 3]", tri.shape),
            ));
        }
        if let Some(i) = tri.data.iter().position(|&v| v as usize >= n) {
            return Err(data_err(
                path,
                format!("template_triangles[{}]", i / 3),
                format!("vertex {} out of range ({n} vertices)", tri.data[i]),
            ));
        }
        let template = TriMesh::new(
            pos.data
                .chunks_exact(3)
                .map(|c| Vec3::new(c[0], c[1], c[2]))
                .collect(),
            tri.data
                .chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect(),
        );
        let kind = metadata.encoding;
        let rig = if kind.needs_rig() {
            let skeleton = file
                .metadata()
                .get("skeleton")
                .ok_or_else(|| data_err(path, "metadata.skeleton", "missing"))?;
            let embedding: SkeletonEmbedding = serde_json::from_value(skeleton.clone())
                .map_err(|e| data_err(path, "metadata.skeleton", e.to_string()))?;
            let source = path.display().to_string();
            embedding.validate(&format!("{source}: metadata.skeleton"))?;
            if embedding.body_vertex_count() != n {
                return Err(data_err(
                    path,
                    "metadata.skeleton.regressor.body_vertex_count",
                    format!(
                        "{}, expected the template's {n}",
                        embedding.body_vertex_count()
                    ),
                ));
            }
            if let Some(pose) = &metadata.mean_pose {
                let bad = pose.iter().position(|q| {
                    !q.iter().all(|x| x.is_finite()) || q.iter().map(|x| x * x).sum::<f64>() < 0.25
                });
                if pose.len() != embedding.bone_count() || bad.is_some() {
                    return Err(data_err(
                        path,
                        "metadata.model.mean_pose",
                        format!(
                            "{} entries (entry {bad:?} not a unit quaternion), expected one unit quaternion per bone ({})",
                            pose.len(),
                            embedding.bone_count()
                        ),
                    ));
                }
            }
            let v = file.array_u32("skin_weight_vertex")?.data;
            let b = file.array_u32("skin_weight_bone")?.data;
            let x = file.array_f64("skin_weight_value")?.data;
            if v.len() != b.len() || v.len() != x.len() {
                return Err(data_err(
                    path,
                    "skin_weight_*",
                    format!(
                        "{} vertices, {} bones, {} values: expected equal lengths",
                        v.len(),
                        b.len(),
                        x.len()
                    ),
                ));
            }
            let trip: Vec<(u32, u32, f64)> = v
                .into_iter()
                .zip(b)
                .zip(x)
                .map(|((v, b), x)| (v, b, x))
                .collect();
            let weights = weights_from_triplets(
                &trip,
                n,
                embedding.bone_count(),
                &format!("{source}: skin weights"),
            )?;
            Some(ModelRig { embedding, weights })
        } else {
            None
        };
        let offsets = match file.metadata().get("offset_regressor") {
            Some(v) => Some(
                serde_json::from_value::<OffsetRegressor>(v.clone())
                    .map_err(|e| data_err(path, "metadata.offset_regressor", e.to_string()))?,
            ),
            None => None,
        };
        let mut encoder = Encoder::from_parts(kind, &template, rig, offsets)?;
        if let (Encoder::Global(g), Some(u)) = (&mut encoder, file.metadata().get("global_unpose"))
        {
            g.unpose = match u.as_str() {
                Some("blend_of_inverses") => Unpose::BlendOfInverses,
                Some("inverse_of_blend") => Unpose::InverseOfBlend,
                _ => {
                    return Err(data_err(
                        path,
                        "metadata.global_unpose",
                        format!("{u}, expected \"blend_of_inverses\" or \"inverse_of_blend\""),
                    ));
                }
            };
        }
        let pca = read_pca(file, &metadata.component_storage)?;
        if pca.dim() != encoder.dim() {
            return Err(data_err(
                path,
                "pca_mean.shape",
                format!(
                    "[{}], expected the {} encoding's dimension [{}]",
                    pca.dim(),
                    kind.name(),
                    encoder.dim()
                ),
            ));
        }
        Ok(Model {
            encoder,
            pca,
            template,
            metadata,
        })
    }

    /// The encoding kind.
    pub fn kind(&self) -> EncodingKind {
        self.metadata.encoding
    }

    /// The PCA (mean, components, variances) over the features.
    pub fn pca(&self) -> &Pca {
        &self.pca
    }

    /// The local encoding (`Some` for a local model).
    pub fn local(&self) -> Option<&LocalEncoding> {
        match &self.encoder {
            Encoder::Local(l) => Some(l),
            _ => None,
        }
    }

    /// The SCAPE encoder (`Some` for a SCAPE model).
    pub fn scape(&self) -> Option<&ScapeEncoder> {
        match &self.encoder {
            Encoder::Scape(s) => Some(&s.encoder),
            _ => None,
        }
    }

    /// The encoding as the [`Encoding`] trait (`None` for SCAPE, which has
    /// its own API: [`Model::scape`]).
    pub fn encoding(&self) -> Option<&dyn Encoding> {
        match &self.encoder {
            Encoder::Vertex(e) => Some(e),
            Encoder::Global(e) => Some(e),
            Encoder::Local(e) => Some(e),
            Encoder::Scape(_) => None,
        }
    }

    /// The skeleton embedding and skin weights (`None` for a vertex model).
    pub fn rig(&self) -> Option<(&SkeletonEmbedding, &SkinWeights)> {
        match &self.encoder {
            Encoder::Vertex(_) => None,
            Encoder::Global(e) => Some((e.embedding(), e.weights())),
            Encoder::Local(e) => Some((e.embedding(), e.weights())),
            Encoder::Scape(s) => Some((&s.embedding, &s.weights)),
        }
    }

    /// The template body mesh at rest (world, m) the model was built with.
    pub fn template(&self) -> &TriMesh {
        &self.template
    }

    /// The body-mesh triangles (template topology).
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.template.triangles
    }

    /// The metadata.
    pub fn metadata(&self) -> &ModelMetadata {
        &self.metadata
    }

    /// A body from shape coefficients β (standard deviations; shorter than
    /// the component count = zeros for the rest) in `target` (world, m;
    /// the vertex encoding ignores the target, SCAPE puts its part rotations
    /// from the target's frames relative to the template's, the centroid
    /// moved with the root bone).
    pub fn synthesize(
        &self,
        beta_std: &[f64],
        target: PoseTarget<'_>,
    ) -> Result<TriMesh, ModelError> {
        if let Some(i) = beta_std.iter().position(|b| !b.is_finite()) {
            return Err(ModelError::Argument {
                what: format!("beta[{i}]"),
                reason: format!(
                    "{} (expected a finite number of standard deviations)",
                    beta_std[i]
                ),
            });
        }
        let features = self.pca.synthesize_std(beta_std)?;
        let positions = self.encoder.decode(&features, target)?;
        Ok(TriMesh::new(positions, self.template.triangles.clone()))
    }

    /// Projects a mesh (body vertices of the template's topology, world m,
    /// any pose) onto the model: β in standard deviations (one per
    /// component) and the mesh's pose (`None` for the vertex encoding).
    pub fn project(
        &self,
        mesh_positions: &[Vec3],
    ) -> Result<(Vec<f64>, Option<EncodedPose>), ModelError> {
        let (features, pose) = self.encoder.encode(mesh_positions)?;
        Ok((self.pca.project_std(&features)?, pose))
    }
}

fn read_pca(file: &ModelFile, storage: &str) -> Result<Pca, ModelError> {
    let path = file.path();
    let instances = file
        .metadata()
        .get("pca")
        .and_then(|p| p.get("instances"))
        .and_then(serde_json::Value::as_u64)
        .ok_or_else(|| data_err(path, "metadata.pca.instances", "expected an integer"))?;
    let total = file.array_f64("pca_total_variance")?.data;
    let [total] = total[..] else {
        return Err(data_err(
            path,
            "pca_total_variance.shape",
            format!("{} values, expected a scalar", total.len()),
        ));
    };
    let mean = file.array_f64("pca_mean")?.data;
    let (shape, comps) = read_components(file, storage)?;
    let vars = file.array_f64("pca_variances")?.data;
    let (d, m) = (mean.len(), vars.len());
    if shape != [m, d] {
        return Err(data_err(
            path,
            "pca_components.shape",
            format!("{shape:?}, expected [{m}, {d}] (variances × mean)"),
        ));
    }
    Pca::from_parts(mean, comps, vars, total, instances as usize)
        .map_err(|e| data_err(path, "pca arrays", e.to_string()))
}

impl Encoder {
    fn from_parts(
        kind: EncodingKind,
        template: &TriMesh,
        rig: Option<ModelRig>,
        offsets: Option<OffsetRegressor>,
    ) -> Result<Encoder, ModelError> {
        let n = template.vertex_count();
        let need_rig = || ModelError::Argument {
            what: "encoder.rig".into(),
            reason: format!(
                "the {} encoding needs a skeleton and skin weights",
                kind.name()
            ),
        };
        if let Some(r) = &rig
            && (r.embedding.body_vertex_count() != n || r.weights.vertex_count() != n)
        {
            return Err(ModelError::Argument {
                what: "encoder.rig".into(),
                reason: format!(
                    "skeleton for {} and weights for {} vertices, the template has {n}",
                    r.embedding.body_vertex_count(),
                    r.weights.vertex_count()
                ),
            });
        }
        Ok(match kind {
            EncodingKind::Vertex => Encoder::Vertex(VertexEncoding { vertex_count: n }),
            EncodingKind::Global => {
                let r = rig.ok_or_else(need_rig)?;
                Encoder::Global(GlobalEncoding::new(
                    r.embedding,
                    r.weights,
                    Unpose::BlendOfInverses,
                )?)
            }
            EncodingKind::Local => {
                let r = rig.ok_or_else(need_rig)?;
                Encoder::Local(LocalEncoding::new(r.embedding, r.weights, offsets)?)
            }
            EncodingKind::Scape => {
                let r = rig.ok_or_else(need_rig)?;
                let parts = triangle_parts(&r.weights, &template.triangles)?;
                let encoder = ScapeEncoder::new(template, parts)?;
                let sk0 = r.embedding.embed(&template.positions)?;
                let template_offsets = r.embedding.offsets_of(&sk0);
                let template_frames = sk0.bone_to_world;
                Encoder::Scape(Box::new(ScapeParts {
                    encoder,
                    template_offsets,
                    embedding: r.embedding,
                    weights: r.weights,
                    template_frames,
                    template_centroid: centroid(&template.positions),
                }))
            }
        })
    }

    fn dim(&self) -> usize {
        match self {
            Encoder::Vertex(e) => e.dim(),
            Encoder::Global(e) => e.dim(),
            Encoder::Local(e) => e.dim(),
            Encoder::Scape(s) => s.encoder.feature_len(),
        }
    }

    fn encode(&self, mesh: &[Vec3]) -> Result<(Vec<f64>, Option<EncodedPose>), ModelError> {
        let e = match self {
            Encoder::Vertex(e) => e.encode(mesh)?,
            Encoder::Global(e) => e.encode(mesh)?,
            Encoder::Local(e) => e.encode(mesh)?,
            Encoder::Scape(s) => {
                let sk = s.embedding.embed(mesh)?;
                let features = s.encoder.encode(mesh, &s.rotations(&sk.bone_to_world))?;
                let pose = s.embedding.pose_of(&sk);
                return Ok((
                    features,
                    Some(EncodedPose {
                        bone_to_world: sk.bone_to_world,
                        pose,
                    }),
                ));
            }
        };
        Ok((e.features, e.pose))
    }

    fn decode(&self, features: &[f64], target: PoseTarget<'_>) -> Result<Vec<Vec3>, ModelError> {
        Ok(match self {
            Encoder::Vertex(e) => e.decode(features, target)?,
            Encoder::Global(e) => e.decode(features, target)?,
            Encoder::Local(e) => e.decode(features, target)?,
            Encoder::Scape(s) => {
                let frames = match target {
                    PoseTarget::Canonical => None,
                    PoseTarget::Frames(f) => {
                        if f.len() != s.template_frames.len() {
                            return Err(EncodingError::CountMismatch {
                                what: "target frames",
                                expected: s.template_frames.len(),
                                found: f.len(),
                            }
                            .into());
                        }
                        Some(f.to_vec())
                    }
                    PoseTarget::Pose(p) => Some(s.embedding.forward(&s.template_offsets, p)?),
                };
                match frames {
                    None => {
                        let identity = vec![DQuat::IDENTITY; s.template_frames.len()];
                        s.encoder.decode(features, &identity, s.template_centroid)?
                    }
                    Some(f) => {
                        let root = f[0].compose(&s.template_frames[0].inverse());
                        let anchor = root.apply_point_f64(s.template_centroid);
                        s.encoder.decode(features, &s.rotations(&f), anchor)?
                    }
                }
            }
        })
    }
}

mod erased {
    use super::ModelError;

    /// Serialises metadata to JSON (errors as [`ModelError::Argument`]).
    pub trait ToJson {
        fn to_json(&self) -> Result<serde_json::Value, ModelError>;
    }

    impl<T: serde::Serialize> ToJson for T {
        fn to_json(&self) -> Result<serde_json::Value, ModelError> {
            serde_json::to_value(self).map_err(|e| ModelError::Argument {
                what: "metadata".into(),
                reason: e.to_string(),
            })
        }
    }
}
