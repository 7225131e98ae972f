//! The [`Encoding`] abstraction shared by the vertex, global and local
//! skeletal encodings (paper §2.2-§2.5), its pose targets and its error.
//!
//! An encoding turns a mesh of the template's topology (body vertices, world
//! m) into a feature vector of fixed length [`Encoding::dim`] (f64, the same
//! layout for every instance, so PCA can stack them) plus the input's pose
//! ([`EncodedPose`]: its bone → world frames and its local rotations), and
//! decodes features back into a mesh in a [`PoseTarget`].

pub use super::encoding_error::EncodingError;
pub(crate) use super::encoding_error::{check_finite_features, check_len};
use super::instance::InstancePose;
use crate::body::weights::SkinWeights;
use crate::geom::RigidTransform;
use glam::Vec3;

/// The pose of an encoded input.
#[derive(Debug, Clone, PartialEq)]
pub struct EncodedPose {
    /// The input's bone → world frames (its instance skeleton), indexed like
    /// the rig's bones (world, m).
    pub bone_to_world: Vec<RigidTransform>,
    /// The same pose as local rotations relative to the canonical structure
    /// plus the root head ([`InstancePose`]); FK of it with the input's own
    /// bone offsets gives `bone_to_world` back.
    pub pose: InstancePose,
}

/// An encoded instance: features plus the input's pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Encoded {
    /// The feature vector, length [`Encoding::dim`] (metres, or metres ×
    /// skin weight for the local encoding).
    pub features: Vec<f64>,
    /// The input's pose (`None` for the vertex encoding, which has no
    /// skeleton).
    pub pose: Option<EncodedPose>,
}

/// Into which pose a decode puts the mesh.
#[derive(Debug, Clone, Copy)]
pub enum PoseTarget<'a> {
    /// The canonical pose: every local rotation the identity (the template's
    /// rest directions), the root head at the template's, the instance's own
    /// bone offsets.
    Canonical,
    /// These bone → world frames, used as they are (e.g. the input's own,
    /// [`EncodedPose::bone_to_world`]: decoding there gives the error "in
    /// the input's own pose").
    Frames(&'a [RigidTransform]),
    /// Local rotations and root head ([`InstancePose`], what a fitter
    /// varies); the skeleton is rebuilt by FK with the bone offsets derived
    /// from the features.
    Pose(&'a InstancePose),
}

/// A mesh encoding (paper §2.2-§2.5).
pub trait Encoding {
    /// Short name (`vertex`, `global`, `local`).
    fn name(&self) -> &'static str;

    /// Feature vector length (the same for every instance).
    fn dim(&self) -> usize;

    /// Encodes the body vertices of a mesh of the template's topology
    /// (world, m, any pose).
    fn encode(&self, body_positions: &[Vec3]) -> Result<Encoded, EncodingError>;

    /// Decodes features (length [`Encoding::dim`]) into body vertex
    /// positions (world, m) in `target`.
    fn decode(&self, features: &[f64], target: PoseTarget<'_>) -> Result<Vec<Vec3>, EncodingError>;
}

/// Skin weights as serialisable `(vertex, bone, weight)` triplets, vertex
/// by vertex, heaviest influence first (the order of the local encoding's
/// features).
pub fn weights_to_triplets(weights: &SkinWeights) -> Vec<(u32, u32, f64)> {
    (0..weights.vertex_count())
        .flat_map(|i| {
            weights
                .vertex(i)
                .iter()
                .map(move |inf| (i as u32, inf.bone, inf.weight))
        })
        .collect()
}

/// Skin weights from `(vertex, bone, weight)` triplets (any order) for
/// `vertex_count` vertices and `bone_count` bones; `source` names the data
/// in errors. Vertex indices out of range are an error; the weights are
/// normalised per vertex like [`SkinWeights::from_lists`].
pub fn weights_from_triplets(
    triplets: &[(u32, u32, f64)],
    vertex_count: usize,
    bone_count: usize,
    source: &str,
) -> Result<SkinWeights, EncodingError> {
    let mut lists = vec![Vec::new(); vertex_count];
    for (n, &(v, b, w)) in triplets.iter().enumerate() {
        let list = lists
            .get_mut(v as usize)
            .ok_or_else(|| EncodingError::BadData {
                source_name: source.to_string(),
                field: format!("weights[{n}]"),
                reason: format!("vertex {v} out of range ({vertex_count} vertices)"),
            })?;
        list.push((b, w));
    }
    Ok(SkinWeights::from_lists(lists, bone_count)?)
}
