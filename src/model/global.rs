//! The global skeletal encoding (paper §2.4): every instance un-posed into
//! the canonical pose keeping its own bone lengths, then stacked like the
//! vertex encoding.
//!
//! With the instance's frames `F_j` (bone → world, `M_j = F_j⁻¹`), its bone
//! offsets `o` and its canonical frames `C_j = FK(o, canonical)` (`M̃_j⁻¹ =
//! C_j`), the per-bone maps posed → canonical are `A_j = C_j F_j⁻¹`.
//!
//! - [`Unpose::BlendOfInverses`] (the paper's formula): `ṽ_i = Σ_j w_ij
//!   A_j v_i`.
//! - [`Unpose::InverseOfBlend`]: `ṽ_i = (Σ_j w_ij A_j⁻¹)⁻¹ v_i`, the exact
//!   inverse of the decode below (the two agree to first order in the
//!   rotation differences between the bones of one vertex).
//!
//! **Decode** into target frames `T_j`: re-embed the skeleton in the
//! canonical mesh `ṽ` (its bone offsets `o'`, canonical frames `C'_j =
//! FK(o', canonical)`), then LBS: `v_i = Σ_j w_ij T_j C'_j⁻¹ ṽ_i`. A pose
//! given as local rotations is turned into frames by FK with `o'`: "the
//! mesh in its pose while maintaining the bone lengths of the instance".
//! The canonical target returns `ṽ` itself.

use super::encoding::{
    Encoded, EncodedPose, Encoding, EncodingError, PoseTarget, check_finite_features, check_len,
};
use super::instance::SkeletonEmbedding;
use crate::body::weights::SkinWeights;
use crate::geom::RigidTransform;
use glam::{DMat3, DVec3, Vec3};

/// How the global encoding un-poses (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unpose {
    /// `ṽ = Σ w A v` (paper §2.4).
    BlendOfInverses,
    /// `ṽ = (Σ w A⁻¹)⁻¹ v`, the exact inverse of the LBS decode.
    InverseOfBlend,
}

/// The global skeletal encoding (module docs).
#[derive(Debug, Clone)]
pub struct GlobalEncoding {
    embedding: SkeletonEmbedding,
    weights: SkinWeights,
    /// How encode un-poses.
    pub unpose: Unpose,
}

/// Smallest |det| of a blended 3 × 3 map that [`Unpose::InverseOfBlend`]
/// inverts (a blend of rotations has det ≈ 1; below this the vertex's bones
/// point in nearly opposite directions).
const MIN_BLEND_DET: f64 = 1e-6;

impl GlobalEncoding {
    /// The encoding over `weights` (the model rig's, on the body vertices).
    pub fn new(
        embedding: SkeletonEmbedding,
        weights: SkinWeights,
        unpose: Unpose,
    ) -> Result<GlobalEncoding, EncodingError> {
        check_len(
            "skin weight bones",
            embedding.bone_count(),
            weights.bone_count(),
        )?;
        check_len(
            "skin weight vertices",
            embedding.body_vertex_count(),
            weights.vertex_count(),
        )?;
        Ok(GlobalEncoding {
            embedding,
            weights,
            unpose,
        })
    }

    /// The skeleton embedding.
    pub fn embedding(&self) -> &SkeletonEmbedding {
        &self.embedding
    }

    /// The skin weights.
    pub fn weights(&self) -> &SkinWeights {
        &self.weights
    }

    /// The canonical frames `C'` of a canonical mesh (its re-embedded bone
    /// offsets, canonical rotations) and its offsets.
    fn canonical_frames(
        &self,
        canonical: &[Vec3],
    ) -> Result<(Vec<RigidTransform>, Vec<DVec3>), EncodingError> {
        let sk = self.embedding.embed(canonical)?;
        let offsets = self.embedding.offsets_of(&sk);
        let frames = self
            .embedding
            .forward(&offsets, &self.embedding.canonical_pose())?;
        Ok((frames, offsets))
    }

    /// LBS of `positions` by the per-bone maps `maps` (one per bone).
    fn blend(&self, positions: &[Vec3], maps: &[RigidTransform]) -> Vec<Vec3> {
        positions
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let (m, t) = self.blended(maps, i);
                (m * p.as_dvec3() + t).as_vec3()
            })
            .collect()
    }

    fn blended(&self, maps: &[RigidTransform], i: usize) -> (DMat3, DVec3) {
        let mut m = DMat3::ZERO;
        let mut t = DVec3::ZERO;
        for inf in self.weights.vertex(i) {
            let a = &maps[inf.bone as usize];
            m += a.rotation * inf.weight;
            t += a.translation * inf.weight;
        }
        (m, t)
    }
}

impl Encoding for GlobalEncoding {
    fn name(&self) -> &'static str {
        "global"
    }

    fn dim(&self) -> usize {
        3 * self.weights.vertex_count()
    }

    fn encode(&self, body_positions: &[Vec3]) -> Result<Encoded, EncodingError> {
        let sk = self.embedding.embed(body_positions)?;
        let offsets = self.embedding.offsets_of(&sk);
        let canonical = self
            .embedding
            .forward(&offsets, &self.embedding.canonical_pose())?;
        let canonical_mesh = match self.unpose {
            Unpose::BlendOfInverses => {
                let a: Vec<RigidTransform> = canonical
                    .iter()
                    .zip(&sk.bone_to_world)
                    .map(|(c, f)| c.compose(&f.inverse()))
                    .collect();
                self.blend(body_positions, &a)
            }
            Unpose::InverseOfBlend => {
                let a_inv: Vec<RigidTransform> = canonical
                    .iter()
                    .zip(&sk.bone_to_world)
                    .map(|(c, f)| f.compose(&c.inverse()))
                    .collect();
                let mut out = Vec::with_capacity(body_positions.len());
                for (i, p) in body_positions.iter().enumerate() {
                    let (m, t) = self.blended(&a_inv, i);
                    let det = m.determinant();
                    if det.is_nan() || det.abs() <= MIN_BLEND_DET {
                        return Err(EncodingError::DegenerateFrame {
                            bone: self.embedding.bone_names[self
                                .weights
                                .vertex(i)
                                .first()
                                .map_or(0, |f| f.bone as usize)]
                            .clone(),
                            reason: format!(
                                "vertex {i}: the blended skinning map is singular (det {det:.2e})"
                            ),
                        });
                    }
                    out.push((m.inverse() * (p.as_dvec3() - t)).as_vec3());
                }
                out
            }
        };
        let pose = self.embedding.pose_of(&sk);
        Ok(Encoded {
            features: canonical_mesh
                .iter()
                .flat_map(|p| [f64::from(p.x), f64::from(p.y), f64::from(p.z)])
                .collect(),
            pose: Some(EncodedPose {
                bone_to_world: sk.bone_to_world,
                pose,
            }),
        })
    }

    fn decode(&self, features: &[f64], target: PoseTarget<'_>) -> Result<Vec<Vec3>, EncodingError> {
        check_len("features", self.dim(), features.len())?;
        check_finite_features(features)?;
        let canonical: Vec<Vec3> = features
            .chunks_exact(3)
            .map(|c| Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32))
            .collect();
        let (rest, offsets) = match target {
            PoseTarget::Canonical => return Ok(canonical),
            _ => self.canonical_frames(&canonical)?,
        };
        let frames = match target {
            PoseTarget::Frames(f) => {
                check_len("target frames", self.embedding.bone_count(), f.len())?;
                f.to_vec()
            }
            PoseTarget::Pose(p) => self.embedding.forward(&offsets, p)?,
            PoseTarget::Canonical => rest.clone(),
        };
        let maps: Vec<RigidTransform> = frames
            .iter()
            .zip(&rest)
            .map(|(t, c)| t.compose(&c.inverse()))
            .collect();
        Ok(self.blend(&canonical, &maps))
    }
}
