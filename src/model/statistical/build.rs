//! Building a statistical model ([`Model::build`]): every training instance
//! (body vertices of the template's topology, world m, any pose) encoded in
//! parallel, the PCA fitted (Gram up to 2,000 instances, randomised above),
//! the components the options ask for kept (a count, or the fewest that
//! explain the variance target) and rounded to f32, and the model returned
//! exactly as it reads back from its own bytes. Also the models derived
//! from a built one: fewer components, components rounded to f16.

use super::codec::Encoder;
use super::metadata::ATTRIBUTION;
use super::{EncodingKind, Model, ModelEncoder, ModelError, ModelMetadata, utc_date_today};
use crate::model::encoding::{weights_from_triplets, weights_to_triplets};
use crate::model::pca::{InMemorySource, Pca, PcaMethod};
use crate::model::storage::ComponentStorage;
use glam::Vec3;
use rayon::prelude::*;
use std::path::Path;
use std::sync::Arc;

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
}
