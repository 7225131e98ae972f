//! The model pieces every evaluation shares, built once from the MakeHuman
//! assets the way `tests/encodings.rs` builds them: the body template, the
//! 31-bone `cmu_mb` rig and skin weights (the model's skeleton, LBS), the
//! joint regressor and skeleton embedding, and the four encodings of the
//! paper's Fig. 5 — vertex, global (`Unpose::BlendOfInverses`, the paper's
//! Σ w A), local (bone offsets carried in the features) and SCAPE, the last
//! in both feature variants ([`ScapeFeatures`]: ours, part-relative
//! gradients, and the paper's polar stretch).
//!
//! Ground-truth bodies come from [`PeopleGenerator`] (posed by the finer
//! 163-bone `default` rig with dual-quaternion skinning, DESIGN.md §4.2), so
//! the model's LBS skeleton never inverts their pose exactly.
//!
//! Frames: world metres, +Y up, the body facing +Z.

use super::{EvalError, Progress};
use crate::body::assets::Assets;
use crate::body::population::PopulationOptions;
use crate::body::pose::Poser;
use crate::body::regressor::{FitOptions, JointRegressor};
use crate::body::skeleton::Skeleton;
use crate::body::template::Template;
use crate::body::weights::SkinWeights;
use crate::geom::{KdTree, RigidTransform, TriMesh};
use crate::model::encoding::{Encoding, PoseTarget};
use crate::model::global::{GlobalEncoding, Unpose};
use crate::model::instance::SkeletonEmbedding;
use crate::model::local::LocalEncoding;
use crate::model::scape::{ScapeEncoder, ScapeFeatures, centroid, triangle_parts};
use crate::model::vertex::VertexEncoding;
use crate::synth::people::PeopleGenerator;
use glam::{DQuat, DVec3, Vec3};
use std::time::Instant;

/// Population seed of the 8 rest bodies that calibrate the embedding's roll
/// references (as in `tests/encodings.rs`; not an evaluation seed).
const ROLL_CALIBRATION_SEED: u64 = 5;
/// How many rest bodies calibrate the roll references.
const ROLL_CALIBRATION_BODIES: usize = 8;

/// One of the four encodings compared in the paper's Fig. 5 (the model's).
pub use crate::model::statistical::EncodingKind;

/// An encoded instance with what decoding it "in its own pose" needs.
#[derive(Debug, Clone)]
pub struct EncodedInstance {
    /// The feature vector (encoding-specific units, see `model`).
    pub features: Vec<f64>,
    /// The input's bone → world frames (global and local; world, m).
    pub frames: Option<Vec<RigidTransform>>,
    /// The input's part rotations relative to the template rest (SCAPE).
    pub part_rotations: Option<Vec<DQuat>>,
    /// The SCAPE feature variant the features are in (`None`: not SCAPE).
    pub scape_features: Option<ScapeFeatures>,
    /// The input's centroid (world, m): SCAPE's translation anchor.
    pub centroid: DVec3,
}

/// The shared model pieces (module docs).
pub struct EvalContext {
    /// Generator of ground-truth people (population seed of the evaluation).
    pub people: PeopleGenerator,
    /// The template's body mesh at rest (13,380 vertices, m).
    pub template_body: TriMesh,
    /// The cmu_mb rig's bone names, indexed like the skeleton's bones.
    pub bone_names: Vec<String>,
    /// The cmu_mb skin weights on the body vertices.
    pub weights: SkinWeights,
    /// The skeleton embedding (joint regressor + mesh-based frames).
    pub embedding: SkeletonEmbedding,
    /// Vertex encoding.
    pub vertex: VertexEncoding,
    /// Global encoding (`Unpose::BlendOfInverses`).
    pub global: GlobalEncoding,
    /// Local encoding (bone offsets carried).
    pub local: LocalEncoding,
    /// SCAPE encoder (triangle parts = the cmu_mb bone of largest weight),
    /// [`ScapeFeatures::PartRelative`].
    pub scape: ScapeEncoder,
    /// The same SCAPE encoder with [`ScapeFeatures::PolarStretch`] (the
    /// paper's ref [15]).
    pub scape_polar: ScapeEncoder,
    /// Rotations of the template's own instance frames (world), the rest
    /// that SCAPE's part rotations are relative to.
    template_frames: Vec<DQuat>,
    /// For each full-mesh vertex, the body vertex it follows and its offset
    /// on the template (m), for [`EvalContext::full_from_body`].
    full_follow: Vec<(u32, Vec3)>,
}

impl std::fmt::Debug for EvalContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EvalContext")
            .field("body_vertices", &self.template_body.positions.len())
            .field("bones", &self.bone_names.len())
            .finish_non_exhaustive()
    }
}

impl EvalContext {
    /// Builds everything from `assets`; `population_seed` seeds the people
    /// [`EvalContext::people`] generates. Takes seconds (the joint
    /// regressor fit dominates).
    pub fn new(
        assets: &Assets,
        population_seed: u64,
        progress: Progress<'_>,
    ) -> Result<EvalContext, EvalError> {
        let t0 = Instant::now();
        let people = PeopleGenerator::new(
            assets,
            PopulationOptions {
                seed: population_seed,
                ..Default::default()
            },
        )?;
        let template: &Template = people.shaper().template();
        let poser = Poser::load(assets, template, "cmu_mb")?;
        let template_skeleton = poser.skeleton(template, template.full_positions())?;
        let template_body = template.base_body_mesh();
        progress(&format!(
            "eval: assets loaded ({:.1} s)",
            t0.elapsed().as_secs_f64()
        ));
        let regressor = JointRegressor::fit_with_weights(
            people.shaper(),
            poser.rig(),
            Some(poser.weights()),
            &FitOptions::default(),
        )?;
        progress(&format!(
            "eval: joint regressor fitted ({:.1} s)",
            t0.elapsed().as_secs_f64()
        ));
        let calib = poser.rest_bodies(
            people.shaper(),
            ROLL_CALIBRATION_SEED,
            ROLL_CALIBRATION_BODIES,
        )?;
        let calib_refs: Vec<(&[Vec3], &Skeleton)> =
            calib.iter().map(|(b, s)| (b.as_slice(), s)).collect();
        let embedding = SkeletonEmbedding::new(
            poser.rig(),
            regressor,
            poser.weights(),
            &template_skeleton,
            &template_body.positions,
            &calib_refs,
        )?;
        let weights = poser.weights().clone();
        let vertex = VertexEncoding {
            vertex_count: template_body.positions.len(),
        };
        let global =
            GlobalEncoding::new(embedding.clone(), weights.clone(), Unpose::BlendOfInverses)?;
        let local = LocalEncoding::new(embedding.clone(), weights.clone(), None)?;
        let parts = triangle_parts(&weights, &template_body.triangles)?;
        let scape = ScapeEncoder::new(&template_body, parts.clone())?;
        let scape_polar =
            ScapeEncoder::new(&template_body, parts)?.with_features(ScapeFeatures::PolarStretch);
        let template_frames = embedding
            .embed(&template_body.positions)?
            .bone_to_world
            .iter()
            .map(|f| DQuat::from_mat3(&f.rotation))
            .collect();
        let full_follow = follow_map(template, &template_body.positions);
        let bone_names = poser.rig().bones.iter().map(|b| b.name.clone()).collect();
        progress(&format!(
            "eval: model pieces ready ({:.1} s)",
            t0.elapsed().as_secs_f64()
        ));
        Ok(EvalContext {
            people,
            template_body,
            bone_names,
            weights,
            embedding,
            vertex,
            global,
            local,
            scape,
            scape_polar,
            template_frames,
            full_follow,
        })
    }

    /// Body vertices per instance.
    pub fn body_vertex_count(&self) -> usize {
        self.template_body.positions.len()
    }

    /// The template (topology, groups).
    pub fn template(&self) -> &Template {
        self.people.shaper().template()
    }

    /// The encoding trait object of `kind` (`None` for SCAPE, which is not
    /// an [`Encoding`]: it needs part rotations).
    pub fn encoding(&self, kind: EncodingKind) -> Option<&dyn Encoding> {
        match kind {
            EncodingKind::Vertex => Some(&self.vertex),
            EncodingKind::Global => Some(&self.global),
            EncodingKind::Local => Some(&self.local),
            EncodingKind::Scape => None,
        }
    }

    /// Feature length of `kind`.
    pub fn dim(&self, kind: EncodingKind) -> usize {
        match self.encoding(kind) {
            Some(e) => e.dim(),
            None => self.scape.feature_len(),
        }
    }

    /// The part rotations of a mesh for SCAPE: bone j's frame rotation on
    /// the mesh (its instance skeleton) times the inverse of bone j's frame
    /// rotation on the template (world frame).
    pub fn part_rotations(&self, body: &[Vec3]) -> Result<Vec<DQuat>, EvalError> {
        let sk = self.embedding.embed(body)?;
        Ok(sk
            .bone_to_world
            .iter()
            .zip(&self.template_frames)
            .map(|(f, r0)| (DQuat::from_mat3(&f.rotation) * r0.inverse()).normalize())
            .collect())
    }

    /// The SCAPE encoder of feature variant `features`.
    pub fn scape_encoder(&self, features: ScapeFeatures) -> &ScapeEncoder {
        match features {
            ScapeFeatures::PartRelative => &self.scape,
            ScapeFeatures::PolarStretch => &self.scape_polar,
        }
    }

    /// Encodes body vertices (world, m) with `kind` (SCAPE: the default
    /// [`ScapeFeatures::PartRelative`]).
    pub fn encode(&self, kind: EncodingKind, body: &[Vec3]) -> Result<EncodedInstance, EvalError> {
        let c = centroid(body);
        match self.encoding(kind) {
            Some(enc) => {
                let e = enc.encode(body)?;
                Ok(EncodedInstance {
                    features: e.features,
                    frames: e.pose.map(|p| p.bone_to_world),
                    part_rotations: None,
                    scape_features: None,
                    centroid: c,
                })
            }
            None => self.encode_scape(ScapeFeatures::PartRelative, body),
        }
    }

    /// Encodes body vertices (world, m) with SCAPE in feature variant
    /// `features`, the part rotations from the mesh's embedded skeleton
    /// ([`EvalContext::part_rotations`]).
    pub fn encode_scape(
        &self,
        features: ScapeFeatures,
        body: &[Vec3],
    ) -> Result<EncodedInstance, EvalError> {
        let rot = self.part_rotations(body)?;
        let encoded = self.scape_encoder(features).encode(body, &rot)?;
        Ok(EncodedInstance {
            features: encoded,
            frames: None,
            part_rotations: Some(rot),
            scape_features: Some(features),
            centroid: centroid(body),
        })
    }

    /// Decodes `features` (e.g. a PCA reconstruction) of `kind` into the
    /// pose of the encoded input `own`: its bone frames (global, local),
    /// its part rotations and centroid (SCAPE); vertex features are
    /// positions already. World, m.
    pub fn decode_own_pose(
        &self,
        kind: EncodingKind,
        features: &[f64],
        own: &EncodedInstance,
    ) -> Result<Vec<Vec3>, EvalError> {
        match self.encoding(kind) {
            Some(enc) => {
                let target = match &own.frames {
                    Some(f) => PoseTarget::Frames(f),
                    None => PoseTarget::Canonical,
                };
                Ok(enc.decode(features, target)?)
            }
            None => {
                let rot = own.part_rotations.as_deref().ok_or_else(|| {
                    super::bad(
                        "SCAPE decode",
                        "part_rotations",
                        "the instance was not encoded with SCAPE",
                    )
                })?;
                let variant = own.scape_features.unwrap_or_default();
                Ok(self
                    .scape_encoder(variant)
                    .decode(features, rot, own.centroid)?)
            }
        }
    }

    /// Full-mesh positions (the template's 19,158 vertices, helpers
    /// included) for body vertices `body`: body vertices are copied, every
    /// helper vertex (joint cubes, eyes…) follows its nearest template body
    /// vertex with its template offset. What `measure::girth` needs (it
    /// reads the joint cubes) for a body known only by its skin; the
    /// helpers are approximate (translated, not deformed).
    pub fn full_from_body(&self, body: &[Vec3]) -> Result<Vec<Vec3>, EvalError> {
        if body.len() != self.body_vertex_count() {
            return Err(super::bad(
                "full mesh",
                "body positions",
                format!(
                    "expected {} body vertices, found {}",
                    self.body_vertex_count(),
                    body.len()
                ),
            ));
        }
        Ok(self
            .full_follow
            .iter()
            .map(|&(b, off)| body[b as usize] + off)
            .collect())
    }
}

/// For each full vertex: the body vertex it is (offset 0), or the nearest
/// template body vertex and the offset to it.
fn follow_map(template: &Template, body: &[Vec3]) -> Vec<(u32, Vec3)> {
    let tree = KdTree::build(body);
    let full_to_body = template.full_to_body();
    template
        .full_positions()
        .iter()
        .enumerate()
        .map(|(i, &p)| match full_to_body.get(i).copied().flatten() {
            Some(b) => (b, Vec3::ZERO),
            None => match tree.nearest(p) {
                Some(hit) => (hit.index as u32, p - body[hit.index]),
                None => (0, p),
            },
        })
        .collect()
}
