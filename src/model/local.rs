//! The local skeletal subspace encoding (paper §2.5).
//!
//! **Encode.** Embed the instance skeleton (frames `F_j` = bone → world,
//! `M_j = F_j⁻¹`), then for every (vertex i, bone j) with `w_ij > 0`, in the
//! order of the skin weights (vertex by vertex, heaviest bone first), the
//! *bone vertex* `x_ij = w_ij · (M_j v_i)` (3 values, m × weight).
//!
//! **Decode** into target frames `T_j`: `ṽ_i = Σ_j T_j x_ij` with the
//! homogeneous coordinate `w_ij`, i.e. `Σ_j (T_j.rot · x_ij + w_ij ·
//! T_j.t)`. With the input's own frames this is exact (`Σ_j w_ij v_i =
//! v_i`). For the canonical pose or a pose given as local rotations, the
//! skeleton is rebuilt by FK ([`SkeletonEmbedding::forward`]) from bone
//! offsets derived from the features themselves:
//!
//! **Bone offsets from bone vertices** ([`OffsetRegressor`]). The head of
//! bone c in its parent p's frame, `o_c = M_p h_c`, is regressed as a fixed
//! affine combination of the parent's bone vertices in the parent's frame,
//! `y_kp = x_kp / w_kp = M_p v_k`: `o_c = Σ_k a_ck y_kp`, `Σ_k a_ck = 1`.
//! Since `M_p` is rigid and `Σ a = 1`, `Σ a M_p v = M_p Σ a v`, so this is a
//! joint regressor evaluated in the parent's frame, restricted to vertices
//! that the parent carries (weight ≥ [`OffsetFitOptions::min_weight`]). The
//! support is the `⌈K/8⌉` such vertices nearest to the head in each octant
//! around it on the template; `a` minimises `Σ_b ‖Σ_k a_k y_bk − o_b‖² + λ‖a‖²` over training
//! meshes (rest and LBS-posed bodies, [`training_bodies`]) with `o_b` the
//! offset of the instance skeleton embedded in mesh b; KKT solution `a =
//! (H + λI)⁻¹1 / 1ᵀ(H + λI)⁻¹1`, `H = Σ_b D_bᵀ D_b`, `D_b` the 3 × K offsets
//! `y_bk − o_b`. For a bone whose head is its parent's tail the offset is the
//! parent's bone length `(0, L_p, 0)`; this is the paper's "bone lengths
//! inferred from the locally encoded vertices". With a regressor nothing
//! beyond the bone vertices is stored; without one ([`LocalEncoding::new`]
//! with `None`, what the tests use: the regressed offsets are still ~11 mm
//! off, `docs/model.md`) the encoder's own offsets are carried as 3 × bones
//! extra features.

use super::encoding::{
    Encoded, EncodedPose, Encoding, EncodingError, PoseTarget, check_finite_features, check_len,
};
use super::instance::SkeletonEmbedding;
use crate::body::population::{PopulationOptions, generate_population};
use crate::body::pose::{PoseError, PoseVariation, Poser, Skinning};
use crate::body::shape::Shaper;
use crate::body::weights::SkinWeights;
use crate::geom::RigidTransform;
use glam::{DVec3, Vec3};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// How to fit an [`OffsetRegressor`].
#[derive(Debug, Clone, PartialEq)]
pub struct OffsetFitOptions {
    /// Support size per bone: the `⌈K/8⌉` parent vertices nearest to the
    /// head on the template in each octant around it.
    pub support_k: usize,
    /// Minimum skin weight on the parent for a support vertex (lowered to
    /// half the parent's largest weight for a parent that carries no vertex
    /// that much).
    pub min_weight: f64,
    /// Ridge λ (m²), > 0.
    pub ridge: f64,
}

impl Default for OffsetFitOptions {
    /// K = 48, weight ≥ 0.5, λ = 1e-7 m² (measured: `docs/model.md`).
    fn default() -> Self {
        OffsetFitOptions {
            support_k: 48,
            min_weight: 0.5,
            ridge: 1e-7,
        }
    }
}

/// Bone offsets (each bone's head in its parent's frame) as affine
/// combinations of the parent's bone vertices (module docs). Serialisable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OffsetRegressor {
    /// Per bone: `(body vertex k, a_k)` over the parent's bone vertices
    /// `y_kp`; the `a` sum to 1. Empty for the root.
    pub bones: Vec<Vec<(u32, f64)>>,
}

impl OffsetRegressor {
    /// Fits the regressor (module docs) on `training` meshes (body vertices,
    /// world m, any pose), with the support chosen on `template_body`.
    pub fn fit(
        embedding: &SkeletonEmbedding,
        weights: &SkinWeights,
        template_body: &[Vec3],
        training: &[Vec<Vec3>],
        options: &OffsetFitOptions,
    ) -> Result<OffsetRegressor, EncodingError> {
        if training.is_empty()
            || options.support_k == 0
            || !(options.ridge > 0.0 && options.ridge.is_finite())
        {
            return Err(EncodingError::Fit {
                what: "bone offset regressor".into(),
                reason: format!(
                    "{} training meshes, support_k {}, ridge {}: expected ≥ 1, ≥ 1, > 0",
                    training.len(),
                    options.support_k,
                    options.ridge
                ),
            });
        }
        let n = embedding.bone_count();
        check_len("skin weight bones", n, weights.bone_count())?;
        let sk0 = embedding.embed(template_body)?;
        let supports: Vec<Vec<u32>> = (0..n)
            .map(|c| match embedding.parent(c) {
                None => Ok(Vec::new()),
                Some(p) => {
                    // Bones carried only partly by their parent (cmu_mb's
                    // `Neck1` under `Neck`) get half the parent's largest
                    // weight as the threshold instead.
                    let max_w = (0..template_body.len())
                        .map(|k| weights.weight(k, p))
                        .fold(0.0, f64::max);
                    let threshold = options.min_weight.min(0.5 * max_w);
                    // ⌈K/8⌉ nearest per octant around the head (an interior
                    // joint is surrounded, not extrapolated from one side).
                    let head = sk0.heads[c];
                    let mut bins: [Vec<(f64, u32)>; 8] = Default::default();
                    for (k, v) in template_body.iter().enumerate() {
                        if threshold > 0.0 && weights.weight(k, p) >= threshold {
                            let d = v.as_dvec3() - head;
                            let o = usize::from(d.x >= 0.0)
                                | usize::from(d.y >= 0.0) << 1
                                | usize::from(d.z >= 0.0) << 2;
                            bins[o].push((d.length_squared(), k as u32));
                        }
                    }
                    let per = options.support_k.div_ceil(8);
                    let mut cand: Vec<(f64, u32)> = Vec::new();
                    for mut bin in bins {
                        bin.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                        cand.extend(bin.into_iter().take(per));
                    }
                    if cand.is_empty() {
                        return Err(EncodingError::Fit {
                            what: format!("offset of bone `{}`", embedding.bone_names[c]),
                            reason: format!("its parent has no vertex of weight ≥ {threshold}"),
                        });
                    }
                    Ok(cand.into_iter().map(|(_, k)| k).collect())
                }
            })
            .collect::<Result<_, _>>()?;
        let mut grams: Vec<DMatrix<f64>> = supports
            .iter()
            .map(|s| DMatrix::zeros(s.len(), s.len()))
            .collect();
        for mesh in training {
            let sk = embedding.embed(mesh)?;
            let offsets = embedding.offsets_of(&sk);
            for (c, (sup, h)) in supports.iter().zip(grams.iter_mut()).enumerate() {
                let Some(p) = embedding.parent(c) else {
                    continue;
                };
                let m_p = sk.bone_to_world[p].inverse();
                let mut d = DMatrix::<f64>::zeros(3, sup.len());
                for (col, &k) in sup.iter().enumerate() {
                    let y = m_p.apply_point_f64(mesh[k as usize].as_dvec3()) - offsets[c];
                    d[(0, col)] = y.x;
                    d[(1, col)] = y.y;
                    d[(2, col)] = y.z;
                }
                h.gemm_tr(1.0, &d, &d, 1.0);
            }
        }
        let scale = 1.0 / training.len() as f64;
        let mut bones = Vec::with_capacity(n);
        for (c, (sup, h)) in supports.iter().zip(&grams).enumerate() {
            if sup.is_empty() {
                bones.push(Vec::new());
                continue;
            }
            let k = sup.len();
            let m = DMatrix::from_fn(k, k, |r, col| {
                h[(r, col)] * scale + if r == col { options.ridge } else { 0.0 }
            });
            let singular = || EncodingError::Fit {
                what: format!("offset of bone `{}`", embedding.bone_names[c]),
                reason: "the least-squares system is singular".into(),
            };
            let x = m
                .cholesky()
                .ok_or_else(singular)?
                .solve(&DVector::from_element(k, 1.0));
            let s = x.sum();
            if !(s.is_finite() && s.abs() > 0.0) {
                return Err(singular());
            }
            bones.push(
                sup.iter()
                    .zip(x.iter())
                    .map(|(&v, &a)| (v, a / s))
                    .collect(),
            );
        }
        Ok(OffsetRegressor { bones })
    }
}

/// Fitting data for the offset regressor: `count` bodies of a seeded
/// population (`seed`), each at rest and LBS-posed by `poser` (the model's
/// rig) in a relaxed pose drawn from `seed` ([`PoseVariation::default`]);
/// `2 · count` body meshes (world, m).
pub fn training_bodies(
    shaper: &Shaper,
    poser: &Poser,
    count: usize,
    seed: u64,
) -> Result<Vec<Vec<Vec3>>, PoseError> {
    let template = shaper.template();
    let people = generate_population(
        shaper,
        &PopulationOptions {
            seed,
            ..Default::default()
        },
        count,
    )?;
    let variation = PoseVariation::default();
    let mut out = Vec::with_capacity(2 * count);
    for (i, p) in people.iter().enumerate() {
        let full = shaper.shape(&p.shape)?;
        out.push(template.body_mesh(&full)?.positions);
        let params = variation.sample(seed.wrapping_mul(1000).wrapping_add(i as u64));
        out.push(
            poser
                .pose_body(template, &full, &params, Skinning::Lbs)?
                .mesh
                .positions,
        );
    }
    Ok(out)
}

/// The local skeletal subspace encoding (module docs).
#[derive(Debug, Clone)]
pub struct LocalEncoding {
    embedding: SkeletonEmbedding,
    weights: SkinWeights,
    offsets: Option<OffsetRegressor>,
    /// First influence slot of each vertex (prefix sums of influence counts).
    starts: Vec<usize>,
    /// Per bone: (feature index of x_kp, a_k / w_kp).
    offset_terms: Vec<Vec<(usize, f64)>>,
}

impl LocalEncoding {
    /// The encoding over `weights` (the model rig's, on the body vertices)
    /// with the skeleton `embedding`. Bone offsets: `Some(regressor)` derives
    /// them from the bone vertices (module docs); `None` carries them as 3 ×
    /// bones extra features after the bone vertices (the encoder's own
    /// offsets; see `docs/model.md` for why this is the default the tests
    /// use). Errors when counts disagree or the offset regressor names a
    /// vertex the parent does not weigh.
    pub fn new(
        embedding: SkeletonEmbedding,
        weights: SkinWeights,
        offsets: Option<OffsetRegressor>,
    ) -> Result<LocalEncoding, EncodingError> {
        let n = embedding.bone_count();
        check_len("skin weight bones", n, weights.bone_count())?;
        check_len(
            "skin weight vertices",
            embedding.body_vertex_count(),
            weights.vertex_count(),
        )?;
        let empty = OffsetRegressor {
            bones: vec![Vec::new(); n],
        };
        let regressor = offsets.as_ref().unwrap_or(&empty);
        check_len("offset regressor bones", n, regressor.bones.len())?;
        let mut starts = Vec::with_capacity(weights.vertex_count() + 1);
        let mut slot = 0;
        for i in 0..weights.vertex_count() {
            starts.push(slot);
            slot += weights.vertex(i).len();
        }
        starts.push(slot);
        let mut offset_terms = Vec::with_capacity(n);
        for (c, terms) in regressor.bones.iter().enumerate() {
            let Some(p) = embedding.parent(c).filter(|_| offsets.is_some()) else {
                offset_terms.push(Vec::new());
                continue;
            };
            let bad = |reason: String| EncodingError::BadData {
                source_name: "offset regressor".into(),
                field: format!("bones[{c}]"),
                reason,
            };
            if terms.is_empty() {
                return Err(bad("empty for a non-root bone".into()));
            }
            let mut out = Vec::with_capacity(terms.len());
            for &(k, a) in terms {
                let k = k as usize;
                if k >= weights.vertex_count() || !a.is_finite() {
                    return Err(bad(format!(
                        "entry ({k}, {a}): vertex out of range or weight not finite"
                    )));
                }
                let s = weights
                    .vertex(k)
                    .iter()
                    .position(|inf| inf.bone as usize == p)
                    .ok_or_else(|| {
                        bad(format!("vertex {k} has no weight on the parent bone {p}"))
                    })?;
                let w = weights.vertex(k)[s].weight;
                out.push((3 * (starts[k] + s), a / w));
            }
            offset_terms.push(out);
        }
        Ok(LocalEncoding {
            embedding,
            weights,
            offsets,
            starts,
            offset_terms,
        })
    }

    /// The skeleton embedding.
    pub fn embedding(&self) -> &SkeletonEmbedding {
        &self.embedding
    }

    /// The skin weights (their order is the feature layout).
    pub fn weights(&self) -> &SkinWeights {
        &self.weights
    }

    /// The bone offset regressor (`None`: offsets carried as features).
    pub fn offset_regressor(&self) -> Option<&OffsetRegressor> {
        self.offsets.as_ref()
    }

    /// Number of bone-vertex features (`3 · Σ_i influences(i)`); carried
    /// offsets, if any, follow them.
    pub fn bone_vertex_dim(&self) -> usize {
        3 * self.starts.last().copied().unwrap_or(0)
    }

    /// Feature index of bone vertex `(vertex, slot)`, `slot` the position of
    /// the bone in the vertex's influences (heaviest first): `3 ·
    /// (starts[vertex] + slot)`.
    pub fn feature_index(&self, vertex: usize, slot: usize) -> Option<usize> {
        let start = *self.starts.get(vertex)?;
        let end = *self.starts.get(vertex + 1)?;
        (start + slot < end).then_some(3 * (start + slot))
    }

    /// The bone offsets (each head in its parent's frame, m) derived from
    /// the features (module docs).
    pub fn offsets_from_features(&self, features: &[f64]) -> Result<Vec<DVec3>, EncodingError> {
        check_len("features", self.dim(), features.len())?;
        if self.offsets.is_none() {
            let tail = &features[self.bone_vertex_dim()..];
            return Ok(tail
                .chunks_exact(3)
                .map(|c| DVec3::new(c[0], c[1], c[2]))
                .collect());
        }
        Ok(self
            .offset_terms
            .iter()
            .map(|terms| {
                terms
                    .iter()
                    .map(|&(f, c)| c * DVec3::new(features[f], features[f + 1], features[f + 2]))
                    .sum()
            })
            .collect())
    }

    fn target_frames(
        &self,
        features: &[f64],
        target: PoseTarget<'_>,
    ) -> Result<Vec<RigidTransform>, EncodingError> {
        match target {
            PoseTarget::Frames(f) => {
                check_len("target frames", self.embedding.bone_count(), f.len())?;
                Ok(f.to_vec())
            }
            PoseTarget::Canonical => self.embedding.forward(
                &self.offsets_from_features(features)?,
                &self.embedding.canonical_pose(),
            ),
            PoseTarget::Pose(p) => self
                .embedding
                .forward(&self.offsets_from_features(features)?, p),
        }
    }
}

impl Encoding for LocalEncoding {
    fn name(&self) -> &'static str {
        "local"
    }

    fn dim(&self) -> usize {
        let carried = if self.offsets.is_none() {
            3 * self.embedding.bone_count()
        } else {
            0
        };
        self.bone_vertex_dim() + carried
    }

    fn encode(&self, body_positions: &[Vec3]) -> Result<Encoded, EncodingError> {
        let sk = self.embedding.embed(body_positions)?;
        let world_to_bone: Vec<RigidTransform> = sk
            .bone_to_world
            .iter()
            .map(RigidTransform::inverse)
            .collect();
        let mut features = Vec::with_capacity(self.dim());
        for (i, p) in body_positions.iter().enumerate() {
            let v = p.as_dvec3();
            for inf in self.weights.vertex(i) {
                let x = inf.weight * world_to_bone[inf.bone as usize].apply_point_f64(v);
                features.extend_from_slice(&[x.x, x.y, x.z]);
            }
        }
        if self.offsets.is_none() {
            for o in self.embedding.offsets_of(&sk) {
                features.extend_from_slice(&[o.x, o.y, o.z]);
            }
        }
        let pose = self.embedding.pose_of(&sk);
        Ok(Encoded {
            features,
            pose: Some(EncodedPose {
                bone_to_world: sk.bone_to_world,
                pose,
            }),
        })
    }

    fn decode(&self, features: &[f64], target: PoseTarget<'_>) -> Result<Vec<Vec3>, EncodingError> {
        check_len("features", self.dim(), features.len())?;
        check_finite_features(features)?;
        let frames = self.target_frames(features, target)?;
        Ok((0..self.weights.vertex_count())
            .map(|i| {
                let mut v = DVec3::ZERO;
                for (s, inf) in self.weights.vertex(i).iter().enumerate() {
                    let f = 3 * (self.starts[i] + s);
                    let x = DVec3::new(features[f], features[f + 1], features[f + 2]);
                    let t = &frames[inf.bone as usize];
                    v += t.rotation * x + inf.weight * t.translation;
                }
                v.as_vec3()
            })
            .collect())
    }
}
