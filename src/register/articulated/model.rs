//! Building an [`ArticulatedIcp`] from the template: rest vertices and
//! normals (m, world), the rest skeleton's heads, parents and bone frames,
//! each bone's chain to the root, rest axis (head → tail) and axial offset
//! along its parent's axis, the skin weights; and the options checked
//! against the skeleton (the per-bone scale kinds derived from them).

use super::{ArticulatedError, ArticulatedIcp, ArticulatedOptions, BoneScale};
use crate::body::skeleton::Skeleton;
use crate::body::weights::SkinWeights;
use glam::{DVec3, Vec3};

impl ArticulatedIcp {
    /// The model from the template's rest vertices and normals (m, world),
    /// its skeleton at rest (cmu_mb, embedded in the same vertices) and its
    /// skin weights restricted to those vertices.
    pub fn new(
        rest_positions: &[Vec3],
        rest_normals: &[Vec3],
        skeleton: &Skeleton,
        weights: &SkinWeights,
        options: ArticulatedOptions,
    ) -> Result<ArticulatedIcp, ArticulatedError> {
        let count = |what, expected, found| {
            if expected == found {
                Ok(())
            } else {
                Err(ArticulatedError::Count {
                    what,
                    expected,
                    found,
                })
            }
        };
        count(
            "rest normals (one per vertex)",
            rest_positions.len(),
            rest_normals.len(),
        )?;
        count(
            "skin weights' vertices",
            rest_positions.len(),
            weights.vertex_count(),
        )?;
        count("skin weights' bones", skeleton.len(), weights.bone_count())?;
        if skeleton.is_empty() {
            return Err(ArticulatedError::Count {
                what: "skeleton bones (at least one)",
                expected: 1,
                found: 0,
            });
        }
        let parents: Vec<Option<usize>> = skeleton.bones.iter().map(|b| b.parent).collect();
        let mut chains = Vec::with_capacity(parents.len());
        for k in 0..parents.len() {
            let mut chain = vec![k];
            let mut at = parents[k];
            while let Some(p) = at {
                if p >= k || chain.len() > parents.len() {
                    return Err(ArticulatedError::Option {
                        field: format!("skeleton.bones[{k}].parent"),
                        expected: "a parent listed before its child",
                        got: p.to_string(),
                    });
                }
                chain.push(p);
                at = parents[p];
            }
            chains.push(chain);
        }
        let axes: Vec<DVec3> = skeleton
            .bones
            .iter()
            .map(|b| {
                let a = (b.tail - b.head).normalize_or_zero();
                if a == DVec3::ZERO {
                    b.bone_to_world.rotation * DVec3::Y
                } else {
                    a
                }
            })
            .collect();
        let axial_offsets = skeleton
            .bones
            .iter()
            .map(|b| {
                b.parent
                    .map_or(0.0, |p| axes[p].dot(b.head - skeleton.bones[p].head))
            })
            .collect();
        let model = ArticulatedIcp {
            rest: rest_positions.iter().map(|p| p.as_dvec3()).collect(),
            rest_normals: rest_normals.iter().map(|n| n.as_dvec3()).collect(),
            heads: skeleton.bones.iter().map(|b| b.head).collect(),
            parents,
            names: skeleton.bones.iter().map(|b| b.name.clone()).collect(),
            bone_rotations: skeleton
                .bones
                .iter()
                .map(|b| b.bone_to_world.rotation)
                .collect(),
            axes,
            axial_offsets,
            chains,
            length_bones: Vec::new(),
            weights: weights.clone(),
            options,
        };
        model.resolve()
    }

    /// The options.
    pub fn options(&self) -> &ArticulatedOptions {
        &self.options
    }

    /// The same model with other options (checked as in [`ArticulatedIcp::new`]).
    pub fn with_options(
        &self,
        options: ArticulatedOptions,
    ) -> Result<ArticulatedIcp, ArticulatedError> {
        ArticulatedIcp {
            options,
            ..self.clone()
        }
        .resolve()
    }

    /// Checks the options and derives the per-bone scale kinds.
    fn resolve(mut self) -> Result<ArticulatedIcp, ArticulatedError> {
        self.check_options()?;
        self.length_bones = (0..self.names.len())
            .map(|k| {
                self.parents[k].is_some()
                    && match &self.options.scale_mode {
                        BoneScale::Uniform => false,
                        BoneScale::Length => true,
                        BoneScale::LengthOf(list) => list.iter().any(|b| *b == self.names[k]),
                    }
            })
            .collect();
        Ok(self)
    }

    pub(super) fn check_options(&self) -> Result<(), ArticulatedError> {
        let o = &self.options;
        let bad = |field: String, expected: &'static str, got: String| {
            Err(ArticulatedError::Option {
                field,
                expected,
                got,
            })
        };
        for (field, v) in [
            ("max_normal_angle_deg", o.max_normal_angle_deg),
            ("point_to_point_weight", o.point_to_point_weight),
            ("reverse_weight", o.reverse_weight),
            ("prior_rotation", o.prior_rotation),
            ("prior_scale", o.prior_scale),
            ("tolerance", o.tolerance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field.into(), "a finite value ≥ 0", v.to_string());
            }
        }
        if o.reverse_stride == 0 {
            return bad("reverse_stride".into(), "at least 1", "0".into());
        }
        for (s, stage) in o.stages.iter().enumerate() {
            if stage.vertex_stride == 0 {
                return bad(
                    format!("stages[{s}].vertex_stride"),
                    "at least 1",
                    "0".into(),
                );
            }
            if !(stage.max_distance_m.is_finite() && stage.max_distance_m > 0.0) {
                return bad(
                    format!("stages[{s}].max_distance_m"),
                    "a finite distance > 0 (m)",
                    stage.max_distance_m.to_string(),
                );
            }
            for name in stage.free_bones.iter().flatten() {
                if !self.names.iter().any(|n| n == name) {
                    return bad(
                        format!("stages[{s}].free_bones"),
                        "bone names of the skeleton",
                        name.clone(),
                    );
                }
            }
        }
        if let BoneScale::LengthOf(list) = &o.scale_mode {
            for name in list {
                if !self.names.iter().any(|n| n == name) {
                    return bad(
                        "scale_mode".into(),
                        "bone names of the skeleton",
                        name.clone(),
                    );
                }
            }
        }
        Ok(())
    }

    /// Number of unknowns: translation (3), then per bone rotation (3) and
    /// log-scale (1).
    pub(super) fn unknowns(&self) -> usize {
        3 + 4 * self.heads.len()
    }
}
