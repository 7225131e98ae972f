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
//! The pieces, one idea per file:
//! - `error`: [`ModelError`];
//! - `kind`: which encoding a model uses ([`EncodingKind`]) and the rig the
//!   skeletal encodings need ([`ModelRig`]);
//! - `encoder`: what [`Model::build`] encodes with ([`ModelEncoder`]), from
//!   the MakeHuman assets or from a model;
//! - `codec`: the encoder inside a model, dispatching encode and decode to
//!   the vertex, global, local or SCAPE encoding;
//! - `metadata`: [`ModelMetadata`], the attribution and the build date;
//! - `build`: [`Model::build`] (encode, PCA, components kept, rounded to
//!   their storage) and the models derived by dropping or rounding
//!   components;
//! - `model_file`: the model file (docs/model-format.md): writing, reading,
//!   checking, and the embedded default model.
//!
//! This file: [`Model`], its accessors, synthesis and projection.

mod build;
mod codec;
mod encoder;
mod error;
mod kind;
mod metadata;
mod model_file;

pub use build::{BuildOptions, BuildProgress, ProgressFn};
pub use encoder::ModelEncoder;
pub use error::ModelError;
pub use kind::{EncodingKind, ModelRig};
pub use metadata::{ATTRIBUTION, ModelMetadata, utc_date_of_unix_days, utc_date_today};

use super::encoding::{EncodedPose, Encoding, PoseTarget};
use super::instance::SkeletonEmbedding;
use super::local::LocalEncoding;
use super::pca::Pca;
use super::scape::ScapeEncoder;
use crate::body::weights::SkinWeights;
use crate::geom::TriMesh;
use codec::Encoder;
use glam::{DQuat, Vec3};

/// A statistical body model (module docs).
#[derive(Debug)]
pub struct Model {
    encoder: Encoder,
    pca: Pca,
    template: TriMesh,
    metadata: ModelMetadata,
}

impl Model {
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

    /// The training data's mean pose ([`ModelMetadata::mean_pose`]): one
    /// local rotation per bone, `None` for models without it.
    pub fn mean_pose(&self) -> Option<Vec<DQuat>> {
        self.metadata.mean_pose.as_ref().map(|p| {
            p.iter()
                .map(|q| DQuat::from_xyzw(q[0], q[1], q[2], q[3]).normalize())
                .collect()
        })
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
