//! The encoder inside a model: one of the vertex, global, local or SCAPE
//! encodings, built from the kind, template and rig, with the feature
//! dimension, encoding (a mesh of the template's topology, world m, any
//! pose → features and pose) and decoding (features → mesh in a pose
//! target). SCAPE's part rotations come from the rig's bone frames relative
//! to the template's at rest, its centroid moved with the root bone.

use super::{EncodingKind, ModelError, ModelRig};
use crate::body::weights::SkinWeights;
use crate::geom::{RigidTransform, TriMesh};
use crate::model::encoding::{EncodedPose, Encoding, EncodingError, PoseTarget};
use crate::model::global::{GlobalEncoding, Unpose};
use crate::model::instance::SkeletonEmbedding;
use crate::model::local::{LocalEncoding, OffsetRegressor};
use crate::model::scape::{ScapeEncoder, centroid, triangle_parts};
use crate::model::vertex::VertexEncoding;
use glam::{DQuat, DVec3, Vec3};

/// The encoder inside a model.
#[derive(Debug)]
pub(super) enum Encoder {
    Vertex(VertexEncoding),
    Global(GlobalEncoding),
    Local(LocalEncoding),
    Scape(Box<ScapeParts>),
}

/// SCAPE with the rig that gives its part rotations.
#[derive(Debug)]
pub(super) struct ScapeParts {
    pub(super) encoder: ScapeEncoder,
    pub(super) embedding: SkeletonEmbedding,
    pub(super) weights: SkinWeights,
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

impl Encoder {
    pub(super) fn from_parts(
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

    pub(super) fn dim(&self) -> usize {
        match self {
            Encoder::Vertex(e) => e.dim(),
            Encoder::Global(e) => e.dim(),
            Encoder::Local(e) => e.dim(),
            Encoder::Scape(s) => s.encoder.feature_len(),
        }
    }

    pub(super) fn encode(
        &self,
        mesh: &[Vec3],
    ) -> Result<(Vec<f64>, Option<EncodedPose>), ModelError> {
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

    pub(super) fn decode(
        &self,
        features: &[f64],
        target: PoseTarget<'_>,
    ) -> Result<Vec<Vec3>, ModelError> {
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
