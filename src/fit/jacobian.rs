//! The model as a function of the fit's unknowns, and its analytic Jacobian.
//!
//! **Model.** Features `f(β) = μ + Σ_m β_m σ_m e_m` (PCA over the local
//! encoding, β in standard deviations). Bone vertices `x_ij(β)` are the
//! features of (vertex i, bone j); bone offsets `o_j(β)` are linear in the
//! features ([`LocalEncoding::offsets_from_features`]), so `o_j(β) = o_j(μ) +
//! Σ_m β_m σ_m o_j(e_m)`. Frames by FK: `R_j = R_p Q_j L_j`, `t_j = t_p +
//! R_p o_j` (root: `R = Q_root L_root`, `t = root_head`), `Q_j` the
//! canonical rest rotation in the parent's frame, `L_j` the pose's local
//! rotation. Vertex (world, m): `v_i = Σ_j (R_j x_ij + w_ij t_j)`.
//!
//! **Unknowns** ([`ParamLayout`]): the root head translation `δt` (3), for
//! each free bone k a rotation increment `δω_k` in the **world** frame about
//! its posed head `p_k = t_k` (3), and the first `shape` coefficients β.
//! An increment `δω_k` turns bone k and its whole subtree:
//! `R_j ← exp(δω_k) R_j`, `t_j ← p_k + exp(δω_k)(t_j − p_k)` for j in the
//! subtree, i.e. the local rotation becomes `L_k ← exp(A_kᵀ δω_k) L_k` with
//! `A_k = R_p Q_k`.
//!
//! **Jacobians** (3 × 1 columns of ∂v_i):
//! - `∂v_i/∂δt = (Σ_j w_ij) I` (every frame hangs off the root head);
//! - `∂v_i/∂δω_k = [·]× u_ik`, i.e. `e_a × u_ik` for axis a, with
//!   `u_ik = Σ_{j ∈ subtree(k)} (R_j x_ij + w_ij (t_j − p_k))`;
//! - `∂v_i/∂β_m = Σ_j (R_j σ_m e_m[ij] + w_ij D_jm)` with the FK translation
//!   derivative `D_jm = D_pm + R_p σ_m o_j(e_m)`, `D_root = 0` (rotations do
//!   not depend on β).
//!
//! Frames: the booth world (m, +Y up). Everything in f64.

use super::FitModel;
use super::error::FitError;
use crate::geom::RigidTransform;
use crate::model::encoding::Encoding;
use crate::model::instance::InstancePose;
use glam::{DMat3, DQuat, DVec3};
use rayon::prelude::*;
use std::sync::{Arc, Mutex};

/// The fit's state: a pose of the model's skeleton and shape coefficients.
#[derive(Debug, Clone, PartialEq)]
pub struct FitState {
    /// Local rotations and root head (world m).
    pub pose: InstancePose,
    /// Shape coefficients β in standard deviations (the evaluator's count).
    pub beta: Vec<f64>,
}

/// Which unknowns a step has, in this order: `δt` (3, when `translation`),
/// `δω_k` (3 per bone of `bones`, world frame, rad), `β_0..β_{shape−1}`.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamLayout {
    /// Whether the root head translation is free.
    pub translation: bool,
    /// The free bones (indices into the skeleton), in step order.
    pub bones: Vec<usize>,
    /// Number of free shape coefficients (the first ones).
    pub shape: usize,
    /// Per bone of the skeleton: its slot in `bones`, if free.
    slot_of_bone: Vec<Option<usize>>,
}

impl ParamLayout {
    /// A layout over a skeleton of `bone_count` bones. Bones out of range
    /// or repeated are dropped.
    pub fn new(bone_count: usize, translation: bool, bones: &[usize], shape: usize) -> Self {
        let mut slot_of_bone = vec![None; bone_count];
        let mut kept = Vec::with_capacity(bones.len());
        for &b in bones {
            if b < bone_count && slot_of_bone[b].is_none() {
                slot_of_bone[b] = Some(kept.len());
                kept.push(b);
            }
        }
        ParamLayout {
            translation,
            bones: kept,
            shape,
            slot_of_bone,
        }
    }

    /// Number of unknowns.
    pub fn len(&self) -> usize {
        self.bone_offset() + 3 * self.bones.len() + self.shape
    }

    /// Whether there is no unknown.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn bone_offset(&self) -> usize {
        if self.translation { 3 } else { 0 }
    }

    /// Index of the first of the 3 unknowns of bone `b`, if it is free.
    pub fn bone_index(&self, b: usize) -> Option<usize> {
        self.slot_of_bone
            .get(b)
            .copied()
            .flatten()
            .map(|s| self.bone_offset() + 3 * s)
    }

    /// Index of the first shape coefficient.
    pub fn shape_index(&self) -> usize {
        self.bone_offset() + 3 * self.bones.len()
    }
}

/// The model evaluated at one state: features' offsets, frames and their
/// β derivatives.
#[derive(Debug, Clone)]
pub struct Posed {
    /// β of the state (evaluator's count).
    pub beta: Vec<f64>,
    /// Local rotations of the state (normalised).
    pub local_rotations: Vec<DQuat>,
    /// Bone → world frames (FK).
    pub frames: Vec<RigidTransform>,
    /// `D_jm` = ∂t_j/∂β_m, row-major bone × component.
    dt_dbeta: Vec<DVec3>,
    /// The bone-vertex features `x(β) = μ + Σ_m β_m σ_m e_m` (the first
    /// [`LocalEncoding::bone_vertex_dim`] feature entries, m × weight in
    /// the bone frames), shared by the states of one β.
    features: Arc<Vec<f64>>,
}

impl Posed {
    /// `∂t_j/∂β_m` (m per standard deviation).
    pub fn dt_dbeta(&self, bone: usize, m: usize) -> DVec3 {
        self.dt_dbeta[bone * self.beta.len() + m]
    }
}

/// One vertex's Jacobian: its position and the non-zero 3-vector columns
/// `(unknown index, ∂v/∂unknown)`.
#[derive(Debug, Clone, Default)]
pub struct VertexJacobian {
    /// Vertex position (world m).
    pub position: DVec3,
    /// Non-zero columns.
    pub columns: Vec<(usize, DVec3)>,
}

/// Evaluates the model (module docs) and its Jacobian.
pub struct Evaluator<'a> {
    model: &'a FitModel<'a>,
    /// Components used (β count).
    components: usize,
    /// σ_m.
    std_devs: Vec<f64>,
    /// Offsets of the mean, per bone.
    mean_offsets: Vec<DVec3>,
    /// σ_m o_j(e_m), row-major component × bone.
    offset_basis: Vec<DVec3>,
    /// Ancestors of each bone, itself first, root last.
    ancestors: Vec<Vec<usize>>,
    /// Feature index of each (vertex, slot) influence, per vertex start.
    starts: Vec<usize>,
    /// The last bone-vertex features computed, by β (at most
    /// [`FEATURE_CACHE`]): the rigid and pose stages keep β, and an
    /// accepted step's β is posed again at the next iteration (of each of
    /// the concurrent kernel runs).
    feature_cache: Mutex<Vec<CachedFeatures>>,
}

/// A β and its bone-vertex features.
type CachedFeatures = (Vec<f64>, Arc<Vec<f64>>);

/// β values whose bone-vertex features [`Evaluator`] keeps.
const FEATURE_CACHE: usize = 4;

/// Feature entries per parallel chunk of [`Evaluator::pose`]'s features.
const FEATURE_CHUNK: usize = 8192;

impl<'a> Evaluator<'a> {
    /// Prepares the evaluator with the first `components` PCA components
    /// (fewer when the PCA has fewer). Errors when the PCA's dimension is not
    /// the encoding's or a triangle names a vertex the encoding lacks.
    pub fn new(model: &'a FitModel<'a>, components: usize) -> Result<Self, FitError> {
        let enc = model.encoding;
        let dim = enc.dim();
        if model.pca.dim() != dim {
            return Err(FitError::ModelMismatch {
                what: "PCA dimension vs local encoding dimension",
                expected: dim,
                found: model.pca.dim(),
            });
        }
        let nv = enc.weights().vertex_count();
        if let Some(t) = model
            .triangles
            .iter()
            .find(|t| t.iter().any(|&i| i as usize >= nv))
        {
            return Err(FitError::ModelMismatch {
                what: "triangle vertex index vs body vertex count",
                expected: nv,
                found: t.iter().map(|&i| i as usize).max().unwrap_or(0) + 1,
            });
        }
        let components = components.min(model.pca.n_components());
        let std_devs: Vec<f64> = model.pca.std_devs()[..components].to_vec();
        let mean_offsets = enc.offsets_from_features(model.pca.mean())?;
        let n = enc.embedding().bone_count();
        let mut offset_basis = Vec::with_capacity(components * n);
        for (m, s) in std_devs.iter().enumerate() {
            let o = enc.offsets_from_features(model.pca.component(m))?;
            offset_basis.extend(o.into_iter().map(|x| *s * x));
        }
        let ancestors = (0..n)
            .map(|j| {
                let mut chain = vec![j];
                let mut c = j;
                while let Some(p) = enc.embedding().parent(c) {
                    if chain.len() > n {
                        break;
                    }
                    chain.push(p);
                    c = p;
                }
                chain
            })
            .collect();
        let mut starts = Vec::with_capacity(nv + 1);
        for i in 0..nv {
            starts.push(enc.feature_index(i, 0).unwrap_or(0));
        }
        starts.push(enc.bone_vertex_dim());
        Ok(Evaluator {
            model,
            components,
            std_devs,
            mean_offsets,
            offset_basis,
            ancestors,
            starts,
            feature_cache: Mutex::new(Vec::with_capacity(FEATURE_CACHE)),
        })
    }

    /// The bone-vertex features for `beta` ([`Posed`]'s): `x_f = μ_f + Σ_m
    /// (β_m σ_m) e_m[f]`, summed in component order (the same arithmetic as
    /// one vertex at a time), over the bone-vertex entries, in parallel
    /// chunks; cached by β.
    fn bone_features(&self, beta: &[f64]) -> Arc<Vec<f64>> {
        if let Ok(cache) = self.feature_cache.lock()
            && let Some((_, f)) = cache.iter().find(|(b, _)| b.as_slice() == beta)
        {
            return Arc::clone(f);
        }
        let pca = self.model.pca;
        let dim = self.model.encoding.bone_vertex_dim().min(pca.dim());
        let scales: Vec<f64> = beta
            .iter()
            .zip(&self.std_devs)
            .map(|(b, s)| *b * *s)
            .collect();
        let mut x = pca.mean()[..dim].to_vec();
        x.par_chunks_mut(FEATURE_CHUNK)
            .enumerate()
            .for_each(|(c, out)| {
                let lo = c * FEATURE_CHUNK;
                for (m, s) in scales.iter().enumerate() {
                    let e = &pca.component(m)[lo..lo + out.len()];
                    for (o, v) in out.iter_mut().zip(e) {
                        *o += *s * *v;
                    }
                }
            });
        let x = Arc::new(x);
        if let Ok(mut cache) = self.feature_cache.lock() {
            if cache.len() >= FEATURE_CACHE {
                cache.remove(0);
            }
            cache.push((beta.to_vec(), Arc::clone(&x)));
        }
        x
    }

    /// Number of shape components (β count).
    pub fn components(&self) -> usize {
        self.components
    }

    /// Number of bones.
    pub fn bone_count(&self) -> usize {
        self.ancestors.len()
    }

    /// Number of body vertices.
    pub fn vertex_count(&self) -> usize {
        self.starts.len() - 1
    }

    /// The model this evaluates.
    pub fn model(&self) -> &FitModel<'a> {
        self.model
    }

    /// Ancestors of bone `j` (itself first, root last).
    pub fn ancestors(&self, j: usize) -> &[usize] {
        &self.ancestors[j]
    }

    /// Bone offsets (each head in its parent's frame, m) for `beta`.
    pub fn offsets(&self, beta: &[f64]) -> Vec<DVec3> {
        let n = self.bone_count();
        let mut o = self.mean_offsets.clone();
        for (m, b) in beta.iter().take(self.components).enumerate() {
            for (j, oj) in o.iter_mut().enumerate() {
                *oj += *b * self.offset_basis[m * n + j];
            }
        }
        o
    }

    /// FK of `state` plus the β derivatives of the frame translations.
    pub fn pose(&self, state: &FitState) -> Result<Posed, FitError> {
        let n = self.bone_count();
        let m_count = self.components;
        if state.beta.len() != m_count {
            return Err(FitError::ModelMismatch {
                what: "shape coefficients in the state",
                expected: m_count,
                found: state.beta.len(),
            });
        }
        let offsets = self.offsets(&state.beta);
        let frames = self
            .model
            .encoding
            .embedding()
            .forward(&offsets, &state.pose)?;
        let mut dt = vec![DVec3::ZERO; n * m_count];
        for j in 0..n {
            if let Some(p) = self.model.encoding.embedding().parent(j) {
                let rp = frames[p].rotation;
                for m in 0..m_count {
                    dt[j * m_count + m] = dt[p * m_count + m] + rp * self.offset_basis[m * n + j];
                }
            }
        }
        Ok(Posed {
            beta: state.beta.clone(),
            local_rotations: state
                .pose
                .local_rotations
                .iter()
                .map(|q| q.normalize())
                .collect(),
            frames,
            dt_dbeta: dt,
            features: self.bone_features(&state.beta),
        })
    }

    /// Bone vertex `x_ij` (m × weight, bone frame) of feature index `f`
    /// at the posed state's β.
    fn bone_vertex(posed: &Posed, f: usize) -> DVec3 {
        let x = &posed.features;
        match x.get(f..f + 3) {
            Some(c) => DVec3::new(c[0], c[1], c[2]),
            None => DVec3::NAN,
        }
    }

    /// Position of body vertex `i` (world m).
    pub fn vertex(&self, posed: &Posed, i: usize) -> DVec3 {
        let mut v = DVec3::ZERO;
        for (s, inf) in self.model.encoding.weights().vertex(i).iter().enumerate() {
            let x = Self::bone_vertex(posed, self.starts[i] + 3 * s);
            let t = &posed.frames[inf.bone as usize];
            v += t.rotation * x + inf.weight * t.translation;
        }
        v
    }

    /// All body vertices (world m), in parallel.
    pub fn vertices(&self, posed: &Posed) -> Vec<DVec3> {
        (0..self.vertex_count())
            .into_par_iter()
            .map(|i| self.vertex(posed, i))
            .collect()
    }

    /// Position and Jacobian of vertex `i` over the unknowns of `layout`
    /// (module docs). `scratch` must hold `bone_count` entries (reused).
    pub fn vertex_jacobian(
        &self,
        posed: &Posed,
        i: usize,
        layout: &ParamLayout,
        out: &mut VertexJacobian,
        scratch: &mut [(DVec3, f64)],
    ) {
        out.columns.clear();
        for s in scratch.iter_mut() {
            *s = (DVec3::ZERO, 0.0);
        }
        let shape = layout.shape.min(self.components);
        let mut v = DVec3::ZERO;
        let mut wsum = 0.0;
        let mut dbeta = vec![DVec3::ZERO; shape];
        let pca = self.model.pca;
        for (s, inf) in self.model.encoding.weights().vertex(i).iter().enumerate() {
            let j = inf.bone as usize;
            let f = self.starts[i] + 3 * s;
            let x = Self::bone_vertex(posed, f);
            let t = &posed.frames[j];
            let term = t.rotation * x + inf.weight * t.translation;
            v += term;
            wsum += inf.weight;
            for &k in &self.ancestors[j] {
                if layout.bone_index(k).is_some() {
                    scratch[k].0 += term;
                    scratch[k].1 += inf.weight;
                }
            }
            for (m, d) in dbeta.iter_mut().enumerate() {
                let e = pca.component(m);
                let ex = self.std_devs[m] * DVec3::new(e[f], e[f + 1], e[f + 2]);
                *d += t.rotation * ex + inf.weight * posed.dt_dbeta(j, m);
            }
        }
        out.position = v;
        if layout.translation {
            for (a, axis) in [DVec3::X, DVec3::Y, DVec3::Z].into_iter().enumerate() {
                out.columns.push((a, wsum * axis));
            }
        }
        for &k in &layout.bones {
            let (sum, w) = scratch[k];
            if w == 0.0 {
                continue;
            }
            let u = sum - w * posed.frames[k].translation;
            if let Some(base) = layout.bone_index(k) {
                for (a, axis) in [DVec3::X, DVec3::Y, DVec3::Z].into_iter().enumerate() {
                    out.columns.push((base + a, axis.cross(u)));
                }
            }
        }
        let sb = layout.shape_index();
        for (m, d) in dbeta.into_iter().enumerate() {
            out.columns.push((sb + m, d));
        }
    }

    /// The state after the step `delta` over `layout` (module docs),
    /// linearised at `posed` (the frames of `state`).
    pub fn apply_step(
        &self,
        state: &FitState,
        posed: &Posed,
        layout: &ParamLayout,
        delta: &[f64],
    ) -> FitState {
        let mut next = state.clone();
        let get = |i: usize| delta.get(i).copied().unwrap_or(0.0);
        if layout.translation {
            next.pose.root_head += DVec3::new(get(0), get(1), get(2));
        }
        let emb = self.model.encoding.embedding();
        for &k in &layout.bones {
            let Some(base) = layout.bone_index(k) else {
                continue;
            };
            let w = DVec3::new(get(base), get(base + 1), get(base + 2));
            let rp = emb
                .parent(k)
                .map_or(DMat3::IDENTITY, |p| posed.frames[p].rotation);
            let a = rp * DMat3::from_quat(emb.canonical_bone_to_parent[k]);
            let local = a.transpose() * w;
            if let Some(q) = next.pose.local_rotations.get_mut(k) {
                *q = (quat_from_rotation_vector(local) * *q).normalize();
            }
        }
        let sb = layout.shape_index();
        for m in 0..layout.shape.min(next.beta.len()) {
            next.beta[m] += get(sb + m);
        }
        next
    }

    /// `A_k = R_parent Q_k`: the world rotation of bone k's local frame
    /// before its local rotation (its rest frame as posed by its parents).
    pub fn local_frame(&self, posed: &Posed, k: usize) -> DMat3 {
        let emb = self.model.encoding.embedding();
        let rp = emb
            .parent(k)
            .map_or(DMat3::IDENTITY, |p| posed.frames[p].rotation);
        rp * DMat3::from_quat(emb.canonical_bone_to_parent[k])
    }
}

/// `exp` of a rotation vector (rad) as a unit quaternion.
pub fn quat_from_rotation_vector(w: DVec3) -> DQuat {
    let angle = w.length();
    if angle < 1e-12 {
        DQuat::from_xyzw(0.5 * w.x, 0.5 * w.y, 0.5 * w.z, 1.0).normalize()
    } else {
        DQuat::from_axis_angle(w / angle, angle)
    }
}

/// `log` of a unit quaternion as a rotation vector (rad, angle in [0, π]).
pub fn rotation_vector(q: DQuat) -> DVec3 {
    let q = if q.w < 0.0 { -q } else { q };
    let v = DVec3::new(q.x, q.y, q.z);
    let s = v.length();
    if s < 1e-12 {
        return 2.0 * v;
    }
    let angle = 2.0 * s.atan2(q.w);
    v * (angle / s)
}
