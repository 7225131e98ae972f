//! What [`Model::build`] encodes with ([`ModelEncoder`]): the encoding
//! kind, the template body mesh at rest (world, m; its triangles are the
//! model's topology), the rig for every kind but the vertex encoding, and
//! the local encoding's offset regressor; made from the MakeHuman assets
//! (the `cmu_mb` rig, a fitted joint regressor, calibrated roll offsets) or
//! from the template and rig stored in a model.

use super::{EncodingKind, Model, ModelError, ModelRig};
use crate::body::assets::Assets;
use crate::body::pose::Poser;
use crate::body::regressor::{FitOptions, JointRegressor};
use crate::body::shape::Shaper;
use crate::body::skeleton::Skeleton;
use crate::geom::TriMesh;
use crate::model::instance::SkeletonEmbedding;
use crate::model::local::OffsetRegressor;
use glam::Vec3;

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
