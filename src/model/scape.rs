//! The SCAPE baseline encoding (Anguelov et al. 2005, the paper's ref [15]
//! and the fourth curve of its Fig. 5): per-triangle deformation gradients
//! relative to the template with the part rotation factored out, and
//! reconstruction by a sparse Poisson solve.
//!
//! Frames and units: positions are world metres (template topology); part
//! rotations map the template rest frame to the instance's world frame (the
//! rotation of each bone's skinning transform `G_j`); the features are
//! dimensionless (a stretch/shear matrix per triangle).
//!
//! **Template frame.** Triangle t = (i0, i1, i2) of the template has the
//! edges `e1 = x_i1 − x_i0`, `e2 = x_i2 − x_i0` and the scaled normal
//! `n = (e1 × e2) / √|e1 × e2|` (metres, as Sumner & Popović 2004 add a
//! fourth vertex): `E_t = [e1 e2 n]` (columns), invertible for every
//! non-degenerate triangle.
//!
//! **Encoding.** With the instance's `F_t = [f1 f2 n_f]` built the same way
//! from its positions y, the deformation gradient is `Q_t = F_t E_t⁻¹` (it
//! maps the template edges exactly onto the instance's, `Q_t e_k = f_k`), and
//! the feature is `S_t = R_{p(t)}ᵀ Q_t` with `R_{p(t)}` the rotation of the
//! triangle's part (bone) `p(t)`. A triangle that moves rigidly with its
//! part has `S_t = I`. An instance triangle of zero area gets `n_f = 0`.
//!
//! **Feature layout.** `9 · T` numbers (T triangles), triangle-major, each
//! `S_t` row-major: `features[9t + 3r + c] = S_t[r][c]` (row r, column c).
//!
//! **Feature variants** ([`ScapeFeatures`], chosen with
//! [`ScapeEncoder::with_features`]; the layout and the decode are the same):
//! - [`ScapeFeatures::PartRelative`] (default) is the `S_t = R_{p(t)}ᵀ Q_t`
//!   above: the triangle's residual rotation relative to its part stays in
//!   the features, so an encoded mesh decodes back exactly;
//! - [`ScapeFeatures::PolarStretch`] is the paper's ref [15] (Anguelov et
//!   al.'s per-triangle split): the polar decomposition `Q_t = R_t S_t`
//!   ([`polar_decomposition`]: R_t a rotation, S_t symmetric) keeps the
//!   stretch `S_t` only, a rotation-invariant feature; the decode's
//!   `R_{p(t)} S_t` then puts the *part* rotation where the triangle's own
//!   was, so the residual rotations `R_{p(t)}ᵀ R_t` (skin turning between
//!   two bones, part rotations that do not match their triangles) are lost
//!   and a round trip is not exact. SCAPE models that residual with
//!   pose-dependent deformations regressed from the joint angles; this
//!   variant does not.
//!
//! **Decoding.** Rebuild `Q_t = R_{p(t)} S_t`, the wanted edges
//! `d_tk = Q_t e_tk` (k = 1, 2), and solve for the positions
//!
//! ```text
//! min_y  Σ_t Σ_{k=1,2} ‖(y_ik − y_i0) − d_tk‖²  +  Σ_c w ‖y_a(c)‖²
//! ```
//!
//! whose normal equations are `L Y = B` (all three coordinates as one n × 3
//! block): L is the graph Laplacian of the triangles' two edges (per edge
//! term: `L_aa += 1, L_bb += 1, L_ab −= 1`; an edge shared by two triangles
//! counts twice) and `B_ik += d_tk, B_i0 −= d_tk`. The edge terms do not see a
//! translation of a connected component, so L is singular; the gauge term
//! pulls one anchor vertex a(c) of every connected component c to the origin
//! with weight w = 1, which makes L SPD. It does not bias the shape: the
//! minimiser puts every anchor exactly at the origin and is otherwise the
//! least-squares solution. L does not depend on the instance: the symbolic
//! (AMD) and numeric Cholesky factorisations (faer) are done once in
//! [`ScapeEncoder::new`], each decode is one block solve (`Par::Seq`,
//! DESIGN.md §7). The result is then translated so its centroid (the mean of
//! all vertices) is the given translation anchor.
//!
//! The relative placement of separate connected components is not in the
//! features (gradients do not see it): a template of several components is
//! accepted, [`ScapeEncoder::component_count`] says how many, and each is
//! decoded with its anchor vertex at the origin before the common shift.
//! MakeHuman's body skin is one component.
use crate::body::weights::SkinWeights;
use crate::error::{Classify, ErrorClass};
use crate::geom::{RigidTransform, TriMesh};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{
    LltRef, SymbolicCholesky, SymmetricOrdering, factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};
use glam::{DMat3, DQuat, DVec3, Vec3};
use rayon::prelude::*;

/// Numbers per triangle in the feature vector (the 3 × 3 `S_t`).
pub const FEATURES_PER_TRIANGLE: usize = 9;

/// Weight of the gauge term pulling each component's anchor vertex to the
/// origin (same scale as one edge term; its value does not change the shape).
const ANCHOR_WEIGHT: f64 = 1.0;

/// Errors of the SCAPE encoding.
#[derive(Debug, thiserror::Error)]
pub enum ScapeError {
    /// An argument of encode/decode is wrong (length, NaN, index).
    #[error("SCAPE input `{field}`: {problem}")]
    Input {
        /// The argument or entry (`mesh_positions[17]`, `features`).
        field: String,
        /// What was expected and found.
        problem: String,
    },
    /// The template mesh or its triangle parts cannot be encoded against.
    #[error("SCAPE template: {problem}")]
    Template {
        /// What is wrong.
        problem: String,
    },
    /// The sparse factorisation failed (out of memory, not positive definite).
    #[error("SCAPE Poisson system: {0}")]
    Solve(String),
}

impl Classify for ScapeError {
    fn class(&self) -> ErrorClass {
        match self {
            ScapeError::Input { .. } | ScapeError::Template { .. } => ErrorClass::BadInput,
            ScapeError::Solve(_) => ErrorClass::Runtime,
        }
    }
}

fn input(field: impl Into<String>, problem: impl Into<String>) -> ScapeError {
    ScapeError::Input {
        field: field.into(),
        problem: problem.into(),
    }
}

/// What a SCAPE feature keeps of each triangle's deformation gradient
/// `Q_t` (module docs, "Feature variants").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ScapeFeatures {
    /// `S_t = R_{p(t)}ᵀ Q_t`: the whole gradient with the part rotation
    /// factored out, the triangle's residual rotation kept. A mesh decodes
    /// back exactly with the part rotations it was encoded with.
    #[default]
    PartRelative,
    /// The paper's ref [15]: the polar split `Q_t = R_t S_t` (R_t a
    /// rotation, S_t symmetric) keeps only the stretch `S_t`; decoding uses
    /// the part rotation in place of the triangle's own, `Q_t ≈ R_{p(t)}
    /// S_t`. Rotation-invariant, but not exact: the residual rotation
    /// `R_{p(t)}ᵀ R_t` (skin turning between two bones, a part rotation that
    /// does not match its triangles) is lost.
    PolarStretch,
}

impl ScapeFeatures {
    /// Both variants, [`ScapeFeatures::PartRelative`] first.
    pub const ALL: [ScapeFeatures; 2] = [ScapeFeatures::PartRelative, ScapeFeatures::PolarStretch];

    /// Short name: `part-relative` or `polar-stretch`.
    pub fn name(self) -> &'static str {
        match self {
            ScapeFeatures::PartRelative => "part-relative",
            ScapeFeatures::PolarStretch => "polar-stretch",
        }
    }
}

/// The polar decomposition `q = r s` of a 3 × 3 matrix: `r` a rotation
/// (orthonormal, det +1), `s = rᵀ q` symmetric. Through the SVD
/// `q = U Σ Vᵀ`: `r = U Vᵀ`; when det q < 0 (an inverted triangle) the
/// singular direction of the smallest singular value is flipped so that `r`
/// stays a rotation and `s` gets one negative eigenvalue. `s` is positive
/// semi-definite for det q ≥ 0. A rank-deficient `q` (a zero-area
/// triangle) still gets a rotation (not unique). Non-finite input (or an
/// SVD that does not converge) returns the identity and `q` itself.
pub fn polar_decomposition(q: &DMat3) -> (DMat3, DMat3) {
    if !q.is_finite() {
        return (DMat3::IDENTITY, *q);
    }
    let m = nalgebra::Matrix3::from_column_slice(&q.to_cols_array());
    // A bounded iteration count: `try_svd` returns `None` instead of
    // looping (3 × 3 converges in a handful of sweeps).
    let Some(svd) = m.try_svd(true, true, 4.0 * f64::EPSILON, 1000) else {
        return (DMat3::IDENTITY, *q);
    };
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return (DMat3::IDENTITY, *q);
    };
    let mut u = u;
    if u.determinant() * v_t.determinant() < 0.0 {
        let smallest = svd.singular_values.imin();
        let mut col = u.column_mut(smallest);
        col.neg_mut();
    }
    let r_n = u * v_t;
    let r = DMat3::from_cols_array(&[
        r_n[(0, 0)],
        r_n[(1, 0)],
        r_n[(2, 0)],
        r_n[(0, 1)],
        r_n[(1, 1)],
        r_n[(2, 1)],
        r_n[(0, 2)],
        r_n[(1, 2)],
        r_n[(2, 2)],
    ]);
    if !r.is_finite() {
        return (DMat3::IDENTITY, *q);
    }
    let s = r.transpose() * *q;
    // Symmetric up to rounding: make it exactly so.
    let s = (s + s.transpose()) * 0.5;
    (r, s)
}

/// The part of every triangle: the bone with the largest summed skin weight
/// over its three vertices (ties: the lower bone index). `weights` must cover
/// every vertex the triangles use; more than 65,536 bones is an error.
pub fn triangle_parts(
    weights: &SkinWeights,
    triangles: &[[u32; 3]],
) -> Result<Vec<u16>, ScapeError> {
    let bones = weights.bone_count();
    if bones == 0 || bones > usize::from(u16::MAX) + 1 {
        return Err(input(
            "weights",
            format!("{bones} bones, expected 1 to 65536"),
        ));
    }
    let nv = weights.vertex_count();
    let mut sum = vec![0.0f64; bones];
    triangles
        .iter()
        .enumerate()
        .map(|(t, tri)| {
            sum.iter_mut().for_each(|s| *s = 0.0);
            for &v in tri {
                if v as usize >= nv {
                    return Err(input(
                        format!("triangles[{t}]"),
                        format!("vertex {v} has no skin weights ({nv} weighted vertices)"),
                    ));
                }
                for inf in weights.vertex(v as usize) {
                    if let Some(s) = sum.get_mut(inf.bone as usize) {
                        *s += inf.weight;
                    }
                }
            }
            let mut best = 0usize;
            for (b, &s) in sum.iter().enumerate() {
                if s > sum[best] {
                    best = b;
                }
            }
            // best < bones ≤ 65536.
            Ok(best as u16)
        })
        .collect()
}

/// The rotation of each skinning transform `G_j` (world rest → world posed,
/// [`crate::body::skeleton::PosedSkeleton::skinning`]) as a unit quaternion:
/// the part rotations of a posed instance.
pub fn part_rotations_from_skinning(skinning: &[RigidTransform]) -> Vec<DQuat> {
    skinning
        .iter()
        .map(|g| DQuat::from_mat3(&g.rotation).normalize())
        .collect()
}

/// The centroid (mean of the vertices, m) of `positions`, in f64; the origin
/// for an empty slice.
pub fn centroid(positions: &[Vec3]) -> DVec3 {
    if positions.is_empty() {
        return DVec3::ZERO;
    }
    positions.iter().map(|p| p.as_dvec3()).sum::<DVec3>() / positions.len() as f64
}

/// `[e1 e2 n]` of a triangle (columns, m), `n = (e1 × e2)/√|e1 × e2|`
/// (zero for a degenerate triangle).
fn edge_frame(p0: DVec3, p1: DVec3, p2: DVec3) -> DMat3 {
    let e1 = p1 - p0;
    let e2 = p2 - p0;
    let c = e1.cross(e2);
    let len = c.length();
    let n = if len > 0.0 {
        c / len.sqrt()
    } else {
        DVec3::ZERO
    };
    DMat3::from_cols(e1, e2, n)
}

/// Writes `m` row-major into `out[0..9]`.
fn write_row_major(m: &DMat3, out: &mut [f64]) {
    for r in 0..3 {
        for c in 0..3 {
            out[3 * r + c] = m.col(c)[r];
        }
    }
}

/// Reads a row-major 3 × 3 from `v[0..9]`.
fn read_row_major(v: &[f64]) -> DMat3 {
    DMat3::from_cols(
        DVec3::new(v[0], v[3], v[6]),
        DVec3::new(v[1], v[4], v[7]),
        DVec3::new(v[2], v[5], v[8]),
    )
}

/// The SCAPE encoder of one template: edge frames and the factorised
/// Poisson system (module docs).
pub struct ScapeEncoder {
    triangles: Vec<[u32; 3]>,
    triangle_part: Vec<u16>,
    part_count: usize,
    vertex_count: usize,
    /// Template edges `[e1, e2]` per triangle (m).
    rest_edges: Vec<[DVec3; 2]>,
    /// `E_t⁻¹` per triangle (1/m).
    rest_frame_inv: Vec<DMat3>,
    /// One anchor vertex per connected component.
    anchors: Vec<u32>,
    symbolic: SymbolicCholesky<u32>,
    factor: Vec<f64>,
    nonzeros: usize,
    /// What the features keep of each gradient.
    features: ScapeFeatures,
}

impl std::fmt::Debug for ScapeEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ScapeEncoder")
            .field("vertices", &self.vertex_count)
            .field("triangles", &self.triangles.len())
            .field("parts", &self.part_count)
            .field("components", &self.anchors.len())
            .field("nonzeros", &self.nonzeros)
            .field("features", &self.features)
            .finish()
    }
}

impl ScapeEncoder {
    /// Precomputes the template's edge frames and factorises the Poisson
    /// system. `template_rest`: the template in its rest pose (world, m);
    /// `triangle_part[t]`: the bone triangle t belongs to (see
    /// [`triangle_parts`]). Errors: a part list of the wrong length, an
    /// invalid mesh (indices, NaN), a triangle of (near) zero area, no
    /// triangles.
    pub fn new(template_rest: &TriMesh, triangle_part: Vec<u16>) -> Result<Self, ScapeError> {
        template_rest.validate().map_err(|e| ScapeError::Template {
            problem: e.to_string(),
        })?;
        let n = template_rest.vertex_count();
        let triangles = template_rest.triangles.clone();
        if triangles.is_empty() {
            return Err(ScapeError::Template {
                problem: "the template has no triangles".into(),
            });
        }
        if triangle_part.len() != triangles.len() {
            return Err(input(
                "triangle_part",
                format!(
                    "{} entries for {} triangles",
                    triangle_part.len(),
                    triangles.len()
                ),
            ));
        }
        let part_count = triangle_part
            .iter()
            .map(|&p| usize::from(p) + 1)
            .max()
            .unwrap_or(0);
        let pos: Vec<DVec3> = template_rest
            .positions
            .iter()
            .map(|p| p.as_dvec3())
            .collect();
        let mut rest_edges = Vec::with_capacity(triangles.len());
        let mut rest_frame_inv = Vec::with_capacity(triangles.len());
        for (t, tri) in triangles.iter().enumerate() {
            let [a, b, c] = tri.map(|i| pos[i as usize]);
            let e = edge_frame(a, b, c);
            // Relative to the edge lengths: area / (|e1| |e2|) = sin(angle)/2.
            let scale = e.x_axis.length() * e.y_axis.length();
            let det = e.determinant();
            // det E_t = |e1 × e2|^1.5 = (scale · sin angle)^1.5.
            let regular = scale > 0.0 && det.abs() > 1e-12 * scale.powf(1.5);
            if !regular {
                return Err(ScapeError::Template {
                    problem: format!(
                        "triangle {t} ({} {} {}) has (near) zero area: its edge frame is singular",
                        tri[0], tri[1], tri[2]
                    ),
                });
            }
            rest_edges.push([e.x_axis, e.y_axis]);
            rest_frame_inv.push(e.inverse());
        }
        let anchors = component_anchors(n, &triangles);
        let (pattern, values) = laplacian_pattern(n, &triangles, &anchors)?;
        let symbolic = factorize_symbolic_cholesky(
            pattern.as_ref(),
            Side::Lower,
            SymmetricOrdering::Amd,
            Default::default(),
        )
        .map_err(|e| ScapeError::Solve(format!("symbolic Cholesky: {e:?}")))?;
        let mut factor = vec![0.0; symbolic.len_val()];
        let mut buffer = MemBuffer::try_new(
            symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
        )
        .map_err(|_| ScapeError::Solve("out of memory for the factorisation".into()))?;
        symbolic
            .factorize_numeric_llt::<f64>(
                &mut factor,
                SparseColMatRef::new(pattern.as_ref(), &values),
                Side::Lower,
                Default::default(),
                Par::Seq,
                MemStack::new(&mut buffer),
                Default::default(),
            )
            .map_err(|e| ScapeError::Solve(format!("not positive definite ({e:?})")))?;
        Ok(ScapeEncoder {
            triangles,
            triangle_part,
            part_count,
            vertex_count: n,
            rest_edges,
            rest_frame_inv,
            anchors,
            symbolic,
            factor,
            nonzeros: values.len(),
            features: ScapeFeatures::default(),
        })
    }

    /// The same encoder with the feature variant `features` (module docs,
    /// "Feature variants"); [`ScapeEncoder::new`] gives
    /// [`ScapeFeatures::PartRelative`].
    pub fn with_features(mut self, features: ScapeFeatures) -> Self {
        self.features = features;
        self
    }

    /// The feature variant.
    pub fn features(&self) -> ScapeFeatures {
        self.features
    }

    /// Vertices of the template.
    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }

    /// Triangles of the template.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Length of a feature vector: 9 per triangle.
    pub fn feature_len(&self) -> usize {
        FEATURES_PER_TRIANGLE * self.triangles.len()
    }

    /// How many part rotations encode/decode need at least: the largest
    /// part index + 1 (extra rotations are ignored).
    pub fn part_count(&self) -> usize {
        self.part_count
    }

    /// The part (bone) of every triangle.
    pub fn triangle_part(&self) -> &[u16] {
        &self.triangle_part
    }

    /// Connected components of the template (one gauge anchor each).
    pub fn component_count(&self) -> usize {
        self.anchors.len()
    }

    /// Non-zeros of the lower triangle of the Poisson matrix L.
    pub fn nonzeros(&self) -> usize {
        self.nonzeros
    }

    /// The part rotations as matrices, checked: at least [`Self::part_count`]
    /// finite, non-zero quaternions (normalised here).
    fn rotation_matrices(&self, part_rotations: &[DQuat]) -> Result<Vec<DMat3>, ScapeError> {
        if part_rotations.len() < self.part_count {
            return Err(input(
                "part_rotations",
                format!(
                    "{} rotations, expected one per bone (at least {})",
                    part_rotations.len(),
                    self.part_count
                ),
            ));
        }
        part_rotations
            .iter()
            .enumerate()
            .map(|(j, q)| {
                let len = q.length();
                if q.is_finite() && len > 1e-12 {
                    Ok(DMat3::from_quat(*q / len))
                } else {
                    Err(input(
                        format!("part_rotations[{j}]"),
                        format!("{q:?} is not a finite non-zero quaternion"),
                    ))
                }
            })
            .collect()
    }

    /// Encodes an instance: `mesh_positions` (world, m; template topology),
    /// `part_rotations[j]` = the rotation of bone j of the instance relative
    /// to the template rest (world frame). Returns the `9 T` features
    /// (module docs for the layout and the variants; the
    /// [`ScapeFeatures::PolarStretch`] features do not depend on the
    /// rotations, which are checked all the same).
    pub fn encode(
        &self,
        mesh_positions: &[Vec3],
        part_rotations: &[DQuat],
    ) -> Result<Vec<f64>, ScapeError> {
        if mesh_positions.len() != self.vertex_count {
            return Err(input(
                "mesh_positions",
                format!(
                    "{} vertices, the template has {}",
                    mesh_positions.len(),
                    self.vertex_count
                ),
            ));
        }
        if let Some(i) = mesh_positions.iter().position(|p| !p.is_finite()) {
            return Err(input(
                format!("mesh_positions[{i}]"),
                format!("{} is not finite", mesh_positions[i]),
            ));
        }
        let rotations = self.rotation_matrices(part_rotations)?;
        let variant = self.features;
        let mut features = vec![0.0; self.feature_len()];
        features
            .par_chunks_mut(FEATURES_PER_TRIANGLE)
            .with_min_len(1024)
            .enumerate()
            .for_each(|(t, out)| {
                let [a, b, c] = self.triangles[t].map(|i| mesh_positions[i as usize].as_dvec3());
                let q = edge_frame(a, b, c) * self.rest_frame_inv[t];
                let s = match variant {
                    ScapeFeatures::PartRelative => {
                        rotations[usize::from(self.triangle_part[t])].transpose() * q
                    }
                    ScapeFeatures::PolarStretch => polar_decomposition(&q).1,
                };
                write_row_major(&s, out);
            });
        Ok(features)
    }

    /// Decodes features into positions (world, m): `Q_t = R_{p(t)} S_t`,
    /// the Poisson solve, then the translation that puts the centroid at
    /// `translation_anchor` (world, m; e.g. [`centroid`] of the input).
    pub fn decode(
        &self,
        features: &[f64],
        part_rotations: &[DQuat],
        translation_anchor: DVec3,
    ) -> Result<Vec<Vec3>, ScapeError> {
        if features.len() != self.feature_len() {
            return Err(input(
                "features",
                format!(
                    "{} numbers, expected {} (9 per triangle, {} triangles)",
                    features.len(),
                    self.feature_len(),
                    self.triangles.len()
                ),
            ));
        }
        if let Some(i) = features.iter().position(|f| !f.is_finite()) {
            return Err(input(
                format!("features[{i}]"),
                format!(
                    "{} is not finite (triangle {}, entry {})",
                    features[i],
                    i / FEATURES_PER_TRIANGLE,
                    i % FEATURES_PER_TRIANGLE
                ),
            ));
        }
        if !translation_anchor.is_finite() {
            return Err(input(
                "translation_anchor",
                format!("{translation_anchor} is not finite"),
            ));
        }
        let rotations = self.rotation_matrices(part_rotations)?;
        let wanted = self.wanted_edges(features, &rotations);
        let n = self.vertex_count;
        let mut rhs = vec![0.0; 3 * n];
        for (tri, d) in self.triangles.iter().zip(&wanted) {
            let i0 = tri[0] as usize;
            for (k, dk) in d.iter().enumerate() {
                let ik = tri[k + 1] as usize;
                for axis in 0..3 {
                    rhs[axis * n + ik] += dk[axis];
                    rhs[axis * n + i0] -= dk[axis];
                }
            }
        }
        let mut buffer =
            MemBuffer::try_new(self.symbolic.solve_in_place_scratch::<f64>(3, Par::Seq))
                .map_err(|_| ScapeError::Solve("out of memory for the solve".into()))?;
        LltRef::new(&self.symbolic, &self.factor).solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(&mut rhs, n, 3),
            Par::Seq,
            MemStack::new(&mut buffer),
        );
        let solved: Vec<DVec3> = (0..n)
            .map(|i| DVec3::new(rhs[i], rhs[n + i], rhs[2 * n + i]))
            .collect();
        let shift = translation_anchor - solved.iter().sum::<DVec3>() / n as f64;
        Ok(solved.iter().map(|p| (*p + shift).as_vec3()).collect())
    }

    /// `d_tk = R_{p(t)} S_t e_tk` for k = 1, 2 (m), per triangle.
    fn wanted_edges(&self, features: &[f64], rotations: &[DMat3]) -> Vec<[DVec3; 2]> {
        features
            .par_chunks(FEATURES_PER_TRIANGLE)
            .with_min_len(1024)
            .enumerate()
            .map(|(t, s)| {
                let q = rotations[usize::from(self.triangle_part[t])] * read_row_major(s);
                let [e1, e2] = self.rest_edges[t];
                [q * e1, q * e2]
            })
            .collect()
    }
}

/// The smallest vertex of every connected component of the triangles'
/// vertex graph (isolated vertices are their own components), in
/// ascending order.
fn component_anchors(n: usize, triangles: &[[u32; 3]]) -> Vec<u32> {
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn find(parent: &mut [u32], mut i: u32) -> u32 {
        while parent[i as usize] != i {
            let up = parent[parent[i as usize] as usize];
            parent[i as usize] = up;
            i = up;
        }
        i
    }
    for tri in triangles {
        for &other in &tri[1..] {
            let (ra, rb) = (find(&mut parent, tri[0]), find(&mut parent, other));
            if ra != rb {
                // Keep the smaller index as the root.
                let (lo, hi) = (ra.min(rb), ra.max(rb));
                parent[hi as usize] = lo;
            }
        }
    }
    (0..n as u32)
        .filter(|&i| find(&mut parent, i) == i)
        .collect()
}

/// Lower-triangle CSC pattern and values of L (module docs) with the gauge
/// weight on the anchors' diagonal.
fn laplacian_pattern(
    n: usize,
    triangles: &[[u32; 3]],
    anchors: &[u32],
) -> Result<(SymbolicSparseColMat<u32>, Vec<f64>), ScapeError> {
    let mut cols: Vec<Vec<u32>> = (0..n as u32).map(|c| vec![c]).collect();
    for tri in triangles {
        for &other in &tri[1..] {
            let (r, c) = (tri[0].max(other), tri[0].min(other));
            cols[c as usize].push(r);
        }
    }
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx: Vec<u32> = Vec::new();
    col_ptr.push(0u32);
    for list in &mut cols {
        list.sort_unstable();
        list.dedup();
        row_idx.extend_from_slice(list);
        let len = u32::try_from(row_idx.len()).map_err(|_| ScapeError::Template {
            problem: "the Poisson system has more than 2^32 non-zeros".into(),
        })?;
        col_ptr.push(len);
    }
    let slot = |r: u32, c: u32| -> Option<usize> {
        let (r, c) = (r.max(c), r.min(c));
        let start = col_ptr[c as usize] as usize;
        let end = col_ptr[c as usize + 1] as usize;
        row_idx[start..end]
            .binary_search(&r)
            .ok()
            .map(|k| start + k)
    };
    let missing = || ScapeError::Template {
        problem: "internal: an edge is missing from the Poisson pattern".into(),
    };
    let mut values = vec![0.0; row_idx.len()];
    for tri in triangles {
        for &other in &tri[1..] {
            let (a, b) = (tri[0], other);
            values[slot(a, a).ok_or_else(missing)?] += 1.0;
            values[slot(b, b).ok_or_else(missing)?] += 1.0;
            values[slot(a, b).ok_or_else(missing)?] -= 1.0;
        }
    }
    for &a in anchors {
        values[slot(a, a).ok_or_else(missing)?] += ANCHOR_WEIGHT;
    }
    let pattern = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
    Ok((pattern, values))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_major_round_trip_and_layout() {
        let m = DMat3::from_cols(
            DVec3::new(1.0, 4.0, 7.0),
            DVec3::new(2.0, 5.0, 8.0),
            DVec3::new(3.0, 6.0, 9.0),
        );
        let mut v = [0.0; 9];
        write_row_major(&m, &mut v);
        assert_eq!(v, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
        assert_eq!(read_row_major(&v), m);
    }

    /// A seeded matrix with entries uniform in [−1, 1).
    fn random_matrix(rng: &mut rand_chacha::ChaCha8Rng) -> DMat3 {
        use rand::RngExt;
        let mut v = [0.0; 9];
        v.iter_mut().for_each(|x| *x = rng.random_range(-1.0..1.0));
        DMat3::from_cols_array(&v)
    }

    fn max_abs(m: DMat3) -> f64 {
        m.to_cols_array().iter().fold(0.0f64, |a, x| a.max(x.abs()))
    }

    /// The orthogonal polar factor by Newton's iteration
    /// `X ← (X + X⁻ᵀ) / 2` (an oracle independent of the SVD; converges for
    /// every non-singular matrix, to a rotation when det > 0).
    fn newton_polar(q: DMat3) -> DMat3 {
        let mut x = q;
        for _ in 0..200 {
            x = (x + x.inverse().transpose()) * 0.5;
        }
        x
    }

    #[test]
    fn polar_decomposition_reassembles_and_matches_newton() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        let (mut positive, mut negative) = (0, 0);
        for _ in 0..300 {
            let q = random_matrix(&mut rng);
            let det = q.determinant();
            if det.abs() < 1e-3 {
                continue;
            }
            let (r, s) = polar_decomposition(&q);
            assert!(max_abs(r * s - q) < 1e-12, "{q:?}");
            assert!(max_abs(r.transpose() * r - DMat3::IDENTITY) < 1e-12);
            assert!((r.determinant() - 1.0).abs() < 1e-12);
            assert_eq!(s, s.transpose());
            if det > 0.0 {
                positive += 1;
                assert!(max_abs(r - newton_polar(q)) < 1e-9, "{q:?}");
                // Positive definite: every principal minor > 0.
                let m2 = s.x_axis.x * s.y_axis.y - s.y_axis.x * s.x_axis.y;
                assert!(s.x_axis.x > 0.0 && m2 > 0.0 && s.determinant() > 0.0);
            } else {
                negative += 1;
                // An inverted triangle: r stays a rotation, s carries the flip.
                assert!(s.determinant() < 0.0);
            }
        }
        assert!(positive > 100 && negative > 100, "{positive} / {negative}");
    }

    #[test]
    fn polar_decomposition_recovers_a_known_rotation_and_stretch() {
        let r0 = DMat3::from_quat(DQuat::from_axis_angle(
            DVec3::new(1.0, 2.0, -0.5).normalize(),
            1.1,
        ));
        let turn = DMat3::from_quat(DQuat::from_axis_angle(DVec3::Z, 0.4));
        let s0 = turn * DMat3::from_diagonal(DVec3::new(1.3, 0.9, 1.05)) * turn.transpose();
        let (r, s) = polar_decomposition(&(r0 * s0));
        assert!(max_abs(r - r0) < 1e-12, "{r:?}");
        assert!(max_abs(s - s0) < 1e-12, "{s:?}");
        let (r, s) = polar_decomposition(&DMat3::from_cols_array(&[f64::NAN; 9]));
        assert_eq!(r, DMat3::IDENTITY);
        assert!(s.x_axis.x.is_nan());
    }

    /// Two triangles folded along an edge, and the two variants' features of
    /// the same mesh turned as a whole by 0.7 rad (part rotations left at the
    /// identity): the polar stretch does not see the rotation, the
    /// part-relative features are that rotation; decoding the stretch with the
    /// rotation as every part's rebuilds the turned mesh.
    #[test]
    fn polar_stretch_features_do_not_see_a_rotation() {
        let template = TriMesh::new(
            vec![
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
                Vec3::new(0.5, 0.6, 0.8),
            ],
            vec![[0, 1, 2], [1, 3, 2]],
        );
        let rot = DQuat::from_axis_angle(DVec3::new(0.3, -1.0, 0.2).normalize(), 0.7);
        let turned: Vec<Vec3> = template
            .positions
            .iter()
            .map(|p| (rot * p.as_dvec3()).as_vec3())
            .collect();
        let identity = [DQuat::IDENTITY; 2];
        let part = ScapeEncoder::new(&template, vec![0, 1]).unwrap();
        let polar = ScapeEncoder::new(&template, vec![0, 1])
            .unwrap()
            .with_features(ScapeFeatures::PolarStretch);
        assert_eq!(part.features(), ScapeFeatures::PartRelative);
        let f_part = part.encode(&turned, &identity).unwrap();
        let f_polar = polar.encode(&turned, &identity).unwrap();
        let r = DMat3::from_quat(rot);
        for t in 0..2 {
            let s_polar = read_row_major(&f_polar[9 * t..9 * t + 9]);
            let s_part = read_row_major(&f_part[9 * t..9 * t + 9]);
            assert!(max_abs(s_polar - DMat3::IDENTITY) < 1e-6, "{s_polar:?}");
            assert!(max_abs(s_part - r) < 1e-6, "{s_part:?}");
        }
        let back = polar
            .decode(&f_polar, &[rot; 2], centroid(&turned))
            .unwrap();
        let worst = back
            .iter()
            .zip(&turned)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "{worst} m");
    }

    #[test]
    fn components_of_two_separate_triangles() {
        let tris = [[3, 4, 5], [0, 2, 1]];
        assert_eq!(component_anchors(7, &tris), vec![0, 3, 6]);
    }
}
