//! The statistical model's file (docs/model-format.md, "Statistical
//! model"): writing it, reading and checking it (every error names the file
//! and field), and the committed default model embedded in the binary.
//!
//! **Storage** (docs/model-format.md, "Statistical model"): the PCA mean,
//! variances and total variance as f64, the components as **f32** (the
//! in-memory model holds exactly the f32-rounded values, so a model read
//! back is bit-identical to the one built), the skeleton embedding and
//! offset regressor as JSON metadata, skin weights, template positions and
//! triangles as arrays. [`Model::build`] returns the model as it reads back
//! from its own bytes, so build → write → read is exact.

use super::codec::Encoder;
use super::{Model, ModelError, ModelMetadata, ModelRig};
use crate::geom::TriMesh;
use crate::model::encoding::{weights_from_triplets, weights_to_triplets};
use crate::model::file::{ModelFile, ModelFileWriter};
use crate::model::global::Unpose;
use crate::model::instance::SkeletonEmbedding;
use crate::model::local::{LocalEncoding, OffsetRegressor};
use crate::model::pca::Pca;
use crate::model::storage::{ComponentStorage, read_components, write_components};
use glam::Vec3;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The committed default model (`models/default.sbmodel`, local encoding).
static DEFAULT_MODEL_BYTES: &[u8] = include_bytes!("../../../models/default.sbmodel");

fn data_err(file: &Path, field: impl Into<String>, reason: impl Into<String>) -> ModelError {
    ModelError::Data {
        file: file.to_path_buf(),
        field: field.into(),
        reason: reason.into(),
    }
}

impl Model {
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
