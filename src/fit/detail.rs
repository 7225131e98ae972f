//! The detail layer: the customer's own surface on top of the model fit.
//!
//! The statistical model can only make the bodies its components span; a
//! customer whose bust, belly or thighs differ from every training body is
//! fitted as the nearest body the model can make, though the scan holds the
//! difference. The detail layer moves every vertex of the fitted scan-pose
//! body along its normal by a scalar displacement `d_i` (m) so that the
//! surface follows the merged scan where the scan covers it and stays on the
//! model where it does not:
//!
//! ```text
//! x_i = v_i + d_i n_i                              (scan pose, booth world, m)
//! E(d) = Σ_c w_c (a_c d_{i(c)} − r_c)²                       data, both ways
//!      + α Σ_{(i,j) ∈ edges} (d_i − d_j)²                     membrane
//!      + β Σ_i (d_i − mean_{j ∈ N(i)} d_j)²                   bending
//!      + ε Σ_i d_i²                                            stay on the model
//! ```
//!
//! Each correspondence `c` pairs a vertex `i` with a scan point `p` of normal
//! `m` (the vertex's nearest scan point, model → scan, and every scan point's
//! nearest vertex, scan → model): the point-to-plane residual of the
//! displaced vertex, `m · (v_i + d_i n_i − p)`, is linear in `d_i` with
//! `a_c = m · n_i` and `r_c = m · (p − v_i)`. Pairs farther apart than the
//! iteration's distance or with normals more than 60° apart are dropped;
//! the rest are weighted by a Cauchy kernel `w = 1 / (1 + (ρ/σ)²)` of the
//! current residual `ρ` (σ = [`DetailOptions::kernel_m`]). The data term is
//! diagonal in `d`, so the normal equations
//! `(W + α L_g + β L_uᵀ L_u + ε I) d = b` keep one sparsity pattern (the
//! mesh's two-ring) for every iteration: the symbolic Cholesky factorisation
//! (faer, AMD ordering) is done once per call and only the diagonal changes
//! between the [`DetailOptions::iterations`] correspondence refreshes. `L_g` is
//! the graph Laplacian of the triangles' edges, `L_u` the uniform
//! (row-normalised) Laplacian.
//!
//! Unseen regions (soles, armpits, the crotch, the top of the head at low
//! resolution) have no data term: the smoothness terms carry the seen
//! displacement into them and ε brings them back onto the model beyond, over
//! about ten edges (docs/fit.md, "Where the seen displacement ends"). Per vertex, the layer records its coverage: the distance
//! from the detailed vertex to the nearest scan point and whether that is
//! within [`DetailOptions::covered_m`].
//!
//! Triangles: a displacement that would turn a triangle over (its normal
//! against the model's) is halved on that triangle's vertices until none is
//! turned, so the detailed body never has a flipped triangle.
//!
//! The canonical pose: the same scalar displacement along the canonical
//! body's vertex normals, `c_i + d_i n^c_i`. Skinning turns each vertex's
//! neighbourhood nearly rigidly, so a displacement along the scan-pose normal
//! is the same displacement along the canonical normal: the canonical body
//! keeps the customer's surface, and measurements taken on it measure the
//! customer, not the model.
//!
//! Frames and units: booth world for the scan-pose body and the cloud, the
//! model's canonical frame for the canonical body; metres throughout.

use crate::error::{Classify, ErrorClass};
use crate::geom::{KdTree, PointCloud, TriMesh};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{
    LltRef, SymbolicCholesky, SymmetricOrdering, factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};
use glam::Vec3;
use rayon::prelude::*;
use std::time::Instant;

/// Why the detail layer could not run.
#[derive(Debug, thiserror::Error)]
pub enum DetailError {
    /// The scan-pose and canonical bodies differ in topology.
    #[error(
        "detail layer input `canonical_mesh`: {found} vertices / {found_tris} triangles, expected the fitted body's {expected} / {expected_tris} (the same triangles)"
    )]
    Topology {
        /// The fitted scan-pose body's vertex count.
        expected: usize,
        /// Its triangle count.
        expected_tris: usize,
        /// The canonical body's vertex count.
        found: usize,
        /// Its triangle count.
        found_tris: usize,
    },
    /// A triangle names a vertex the mesh does not have.
    #[error("detail layer input `scan_mesh.triangles[{triangle}]`: vertex {vertex} of {count}")]
    Triangle {
        /// The triangle's index.
        triangle: usize,
        /// The bad vertex index.
        vertex: u32,
        /// The mesh's vertex count.
        count: usize,
    },
    /// An option is out of range.
    #[error("detail layer option `{field}`: {reason}")]
    Option {
        /// The option's name.
        field: &'static str,
        /// What was expected.
        reason: String,
    },
    /// The sparse solve failed.
    #[error("detail layer solve: {0}")]
    Solve(String),
}

impl Classify for DetailError {
    fn class(&self) -> ErrorClass {
        match self {
            DetailError::Solve(_) => ErrorClass::Runtime,
            _ => ErrorClass::BadInput,
        }
    }
}

/// Options of [`detail`].
#[derive(Debug, Clone, PartialEq)]
pub struct DetailOptions {
    /// The correspondence distance of each iteration (m); its length is the
    /// number of correspondence refreshes.
    pub iterations: Vec<f32>,
    /// α, the membrane weight per edge (relative to one correspondence).
    pub membrane: f64,
    /// β, the bending weight per vertex.
    pub bending: f64,
    /// ε, the pull of every vertex back onto the model.
    pub anchor: f64,
    /// σ of the Cauchy kernel on the point-to-plane residual (m).
    pub kernel_m: f64,
    /// Pairs whose normals are further apart than this (cosine) are dropped.
    pub min_normal_cos: f32,
    /// Largest displacement kept (m); larger solutions are clamped.
    pub max_displacement_m: f32,
    /// A detailed vertex within this distance of a scan point is covered (m).
    pub covered_m: f32,
}

impl Default for DetailOptions {
    /// Three refreshes at 20 → 12 → 8 mm, α = 2, β = 20, ε = 0.05, σ = 4 mm,
    /// normals within 60°, displacements clamped at 40 mm, covered within
    /// 6 mm: first choices, checked on the training side only (seed 1 of the
    /// evaluation population, never the benchmark's seed; docs/fit.md, "The
    /// detail layer"), not swept.
    fn default() -> Self {
        DetailOptions {
            iterations: vec![0.020, 0.012, 0.008],
            membrane: 2.0,
            bending: 20.0,
            anchor: 0.05,
            kernel_m: 0.004,
            min_normal_cos: 0.5,
            max_displacement_m: 0.040,
            covered_m: 0.006,
        }
    }
}

impl DetailOptions {
    fn validate(&self) -> Result<(), DetailError> {
        let bad = |field, reason: &str| {
            Err(DetailError::Option {
                field,
                reason: reason.into(),
            })
        };
        if self.iterations.is_empty() || self.iterations.iter().any(|d| !d.is_finite() || *d <= 0.0)
        {
            return bad(
                "iterations",
                "expected at least one finite positive distance (m)",
            );
        }
        for (field, v) in [
            ("membrane", self.membrane),
            ("bending", self.bending),
            ("anchor", self.anchor),
        ] {
            if !v.is_finite() || v < 0.0 {
                return bad(field, "expected a finite weight ≥ 0");
            }
        }
        if self.anchor <= 0.0 {
            return bad(
                "anchor",
                "expected > 0 (the system is singular without it where nothing is seen)",
            );
        }
        if !self.kernel_m.is_finite() || self.kernel_m <= 0.0 {
            return bad("kernel_m", "expected a finite positive distance (m)");
        }
        if !(-1.0..=1.0).contains(&self.min_normal_cos) {
            return bad("min_normal_cos", "expected a cosine in [−1, 1]");
        }
        if !self.max_displacement_m.is_finite() || self.max_displacement_m <= 0.0 {
            return bad(
                "max_displacement_m",
                "expected a finite positive distance (m)",
            );
        }
        if !self.covered_m.is_finite() || self.covered_m <= 0.0 {
            return bad("covered_m", "expected a finite positive distance (m)");
        }
        Ok(())
    }
}

/// Figures of one detail layer (fit.json's `detail` block).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DetailStats {
    /// Mean |d| over the vertices (mm).
    pub displacement_mean_abs_mm: f64,
    /// 95th percentile of |d| (mm).
    pub displacement_p95_abs_mm: f64,
    /// Largest |d| (mm).
    pub displacement_max_abs_mm: f64,
    /// Share of vertices within [`DetailOptions::covered_m`] of a scan point.
    pub covered_fraction: f64,
    /// Mean point-to-plane distance of the covered vertices to their nearest
    /// scan point (along the point's normal), the model-only body (mm).
    pub residual_before_mm: f64,
    /// The same for the detailed body (mm).
    pub residual_after_mm: f64,
    /// Vertices whose displacement was shrunk so that no triangle turns over.
    pub shrunk_vertices: usize,
    /// Correspondence refreshes run.
    pub iterations: usize,
    /// Wall time (ms).
    pub time_ms: f64,
}

/// The detailed body.
#[derive(Debug, Clone)]
pub struct Detail {
    /// The displacement of every vertex along its normal (m).
    pub displacement: Vec<f32>,
    /// Per vertex, the distance of the detailed vertex to the nearest scan
    /// point (m; infinite for an empty cloud).
    pub coverage_m: Vec<f32>,
    /// The detailed body in the scan pose (booth world, m).
    pub scan_mesh: TriMesh,
    /// The detailed body in the model's canonical pose (m).
    pub canonical_mesh: TriMesh,
    /// Figures.
    pub stats: DetailStats,
}

impl Detail {
    /// Whether vertex `i` is covered by the scan (within `covered_m`).
    pub fn covered(&self, i: usize, covered_m: f32) -> bool {
        self.coverage_m.get(i).is_some_and(|d| *d <= covered_m)
    }
}

/// The two-ring sparsity pattern of the smoothness terms and their values
/// (lower triangle, column-major, f64), with the slot of every diagonal entry.
struct Smoothness {
    pattern: SymbolicSparseColMat<u32>,
    values: Vec<f64>,
    diagonal: Vec<usize>,
}

/// The neighbours of every vertex over the triangles' edges (sorted, unique).
fn neighbours(n: usize, triangles: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut nb: Vec<Vec<u32>> = vec![Vec::new(); n];
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            nb[a as usize].push(b);
            nb[b as usize].push(a);
        }
    }
    for list in &mut nb {
        list.sort_unstable();
        list.dedup();
    }
    nb
}

/// `α L_g + β L_uᵀ L_u + ε I` in the lower triangle.
fn smoothness(nb: &[Vec<u32>], options: &DetailOptions) -> Result<Smoothness, DetailError> {
    let n = nb.len();
    // Rows of L_u: the vertex itself (1) and each neighbour (−1/|N|).
    let row = |i: usize| -> Vec<(u32, f64)> {
        let mut r = vec![(i as u32, 1.0)];
        if !nb[i].is_empty() {
            let w = -1.0 / nb[i].len() as f64;
            r.extend(nb[i].iter().map(|&j| (j, w)));
        }
        r
    };
    let mut cols: Vec<Vec<u32>> = (0..n as u32).map(|c| vec![c]).collect();
    for (i, list) in nb.iter().enumerate() {
        let support: Vec<u32> = std::iter::once(i as u32)
            .chain(list.iter().copied())
            .collect();
        for &a in &support {
            for &b in &support {
                if a > b {
                    cols[b as usize].push(a);
                }
            }
        }
    }
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx: Vec<u32> = Vec::new();
    col_ptr.push(0u32);
    for list in &mut cols {
        list.sort_unstable();
        list.dedup();
        row_idx.extend_from_slice(list);
        let len = u32::try_from(row_idx.len())
            .map_err(|_| DetailError::Solve("more than 2^32 non-zeros".into()))?;
        col_ptr.push(len);
    }
    let slot = |r: u32, c: u32| -> Result<usize, DetailError> {
        let (r, c) = (r.max(c), r.min(c));
        let start = col_ptr[c as usize] as usize;
        let end = col_ptr[c as usize + 1] as usize;
        row_idx[start..end]
            .binary_search(&r)
            .map(|k| start + k)
            .map_err(|_| DetailError::Solve("internal: the pattern misses an entry".into()))
    };
    let mut values = vec![0.0; row_idx.len()];
    let mut diagonal = Vec::with_capacity(n);
    for i in 0..n {
        diagonal.push(slot(i as u32, i as u32)?);
    }
    for (i, list) in nb.iter().enumerate() {
        values[diagonal[i]] += options.anchor;
        for &j in list {
            if (j as usize) > i {
                values[diagonal[i]] += options.membrane;
                values[diagonal[j as usize]] += options.membrane;
                values[slot(i as u32, j)?] -= options.membrane;
            }
        }
        let r = row(i);
        for &(a, wa) in &r {
            for &(b, wb) in &r {
                if a >= b {
                    values[slot(a, b)?] += options.bending * wa * wb;
                }
            }
        }
    }
    let pattern = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
    Ok(Smoothness {
        pattern,
        values,
        diagonal,
    })
}

/// The merged scan as the data term reads it.
struct Scan<'a> {
    /// The cloud (booth world, m).
    cloud: &'a PointCloud,
    /// Its unit normals, when trusted (same length as the positions).
    normals: Option<&'a [Vec3]>,
    /// A k-d tree over its finite points.
    tree: &'a KdTree,
}

/// One correspondence's linearised residual: `(a, r, w)` of `w (a d − r)²`.
type Pair = (f64, f64, f64);

/// Per-vertex data term of one refresh: `(Σ w a², Σ w a r)`.
fn data_term(
    base: &[Vec3],
    normals: &[Vec3],
    displacement: &[f32],
    scan: &Scan<'_>,
    max_distance: f32,
    options: &DetailOptions,
) -> (Vec<f64>, Vec<f64>) {
    let (cloud, point_normals, scan_tree) = (scan.cloud, scan.normals, scan.tree);
    let n = base.len();
    let current: Vec<Vec3> = (0..n)
        .map(|i| base[i] + displacement[i] * normals[i])
        .collect();
    let point_normal = |j: usize, fallback: Vec3| -> Vec3 {
        point_normals
            .and_then(|ns| ns.get(j))
            .copied()
            .filter(|m| *m != Vec3::ZERO)
            .unwrap_or(fallback)
    };
    let sigma2 = options.kernel_m * options.kernel_m;
    // One pair's contribution (a, r, w), or None when it is dropped.
    let pair = |i: usize, j: usize| -> Option<Pair> {
        let p = cloud.positions[j];
        let m = point_normal(j, normals[i]);
        let cos = m.dot(normals[i]);
        if cos < options.min_normal_cos {
            return None;
        }
        let a = cos as f64;
        let r = m.dot(p - base[i]) as f64;
        let rho = a * displacement[i] as f64 - r;
        let w = 1.0 / (1.0 + rho * rho / sigma2);
        Some((a, r, w))
    };
    let max_sq = max_distance * max_distance;
    let mut diag = vec![0.0f64; n];
    let mut rhs = vec![0.0f64; n];
    // Model → scan: every vertex's nearest scan point.
    let forward: Vec<Option<Pair>> = current
        .par_iter()
        .enumerate()
        .map(|(i, x)| {
            if normals[i] == Vec3::ZERO {
                return None;
            }
            let nb = scan_tree.nearest(*x)?;
            (nb.dist_sq <= max_sq).then(|| pair(i, nb.index)).flatten()
        })
        .collect();
    for (i, f) in forward.into_iter().enumerate() {
        if let Some((a, r, w)) = f {
            diag[i] += w * a * a;
            rhs[i] += w * a * r;
        }
    }
    // Scan → model: every scan point's nearest vertex that has a normal
    // (the tree leaves the others out as non-finite).
    let with_normal: Vec<Vec3> = current
        .iter()
        .zip(normals)
        .map(|(x, n)| if *n == Vec3::ZERO { Vec3::NAN } else { *x })
        .collect();
    let vertex_tree = KdTree::build(&with_normal);
    let backward: Vec<Option<(usize, Pair)>> = cloud
        .positions
        .par_iter()
        .enumerate()
        .map(|(j, p)| {
            if !p.is_finite() {
                return None;
            }
            let nb = vertex_tree.nearest(*p)?;
            if nb.dist_sq > max_sq || normals[nb.index] == Vec3::ZERO {
                return None;
            }
            pair(nb.index, j).map(|c| (nb.index, c))
        })
        .collect();
    for (i, (a, r, w)) in backward.into_iter().flatten() {
        diag[i] += w * a * a;
        rhs[i] += w * a * r;
    }
    (diag, rhs)
}

/// Halves the displacement of every vertex of a triangle the displacement
/// turns over (against the undisplaced triangle's normal) in either pose —
/// the scan pose (`base`, `normals`) or the canonical pose (`canonical`,
/// `canonical_normals`) — once per pass, until no triangle is turned (at
/// most 40 passes, after which the displacement of the vertices still on a
/// turned triangle is zeroed, which restores the model's triangle). Returns
/// the vertices shrunk.
fn unflip(poses: [(&[Vec3], &[Vec3]); 2], triangles: &[[u32; 3]], d: &mut [f32]) -> usize {
    let face = |p: &dyn Fn(usize) -> Vec3, t: &[u32; 3]| {
        let [a, b, c] = t.map(|i| p(i as usize));
        (b - a).cross(c - a)
    };
    let mut shrunk = vec![false; d.len()];
    let turned = |d: &[f32]| -> Vec<bool> {
        let mut mark = vec![false; d.len()];
        for (base, normals) in poses {
            for t in triangles {
                let before = face(&|i| base[i], t);
                if before.length_squared() == 0.0 {
                    continue;
                }
                if face(&|i| base[i] + d[i] * normals[i], t).dot(before) <= 0.0 {
                    for &i in t {
                        mark[i as usize] = true;
                    }
                }
            }
        }
        mark
    };
    for pass in 0..=40 {
        let mark = turned(d);
        if !mark.iter().any(|m| *m) {
            break;
        }
        for (i, m) in mark.iter().enumerate() {
            if *m {
                d[i] = if pass == 40 { 0.0 } else { 0.5 * d[i] };
                shrunk[i] = true;
            }
        }
    }
    shrunk.iter().filter(|s| **s).count()
}

/// The detail layer of a fitted body (module docs): `scan_mesh` is the
/// fitted body in the scan pose (booth world), `canonical_mesh` the same
/// body in the model's canonical pose (same topology), `cloud` the merged
/// scan (booth world, normals used when present).
pub fn detail(
    scan_mesh: &TriMesh,
    canonical_mesh: &TriMesh,
    cloud: &PointCloud,
    options: &DetailOptions,
) -> Result<Detail, DetailError> {
    let started = Instant::now();
    options.validate()?;
    let n = scan_mesh.positions.len();
    if canonical_mesh.positions.len() != n || canonical_mesh.triangles != scan_mesh.triangles {
        return Err(DetailError::Topology {
            expected: n,
            expected_tris: scan_mesh.triangles.len(),
            found: canonical_mesh.positions.len(),
            found_tris: canonical_mesh.triangles.len(),
        });
    }
    for (t, tri) in scan_mesh.triangles.iter().enumerate() {
        if let Some(&v) = tri.iter().find(|v| **v as usize >= n) {
            return Err(DetailError::Triangle {
                triangle: t,
                vertex: v,
                count: n,
            });
        }
    }
    let base = &scan_mesh.positions;
    let normals = scan_mesh.vertex_normals();
    // Non-finite points are no evidence: the scan's tree leaves them out
    // and the scan → model pass skips them.
    let scan_tree = KdTree::build(&cloud.positions);
    // The scan's normals, made unit length; a list of another length than
    // the positions is not trusted at all (the vertex normals stand in), a
    // zero or non-finite normal only for its point.
    let point_normals: Option<Vec<Vec3>> = cloud
        .normals
        .as_ref()
        .filter(|ns| ns.len() == cloud.positions.len())
        .map(|ns| {
            ns.iter()
                .map(|m| {
                    if m.is_finite() {
                        m.normalize_or_zero()
                    } else {
                        Vec3::ZERO
                    }
                })
                .collect()
        });
    // Per vertex: the distance to the nearest scan point (coverage) and the
    // point-to-plane distance to it along the point's normal (the residual;
    // the vertex normal when the cloud has none).
    let nearest = |p: &[Vec3], vertex_normals: &[Vec3]| -> Vec<(f32, f32)> {
        p.par_iter()
            .zip(vertex_normals.par_iter())
            .map(|(x, n)| match scan_tree.nearest(*x) {
                Some(nb) => {
                    let m = point_normals
                        .as_deref()
                        .and_then(|ns| ns.get(nb.index))
                        .copied()
                        .filter(|m| *m != Vec3::ZERO)
                        .unwrap_or(*n);
                    let along = m.dot(*x - cloud.positions[nb.index]).abs();
                    (nb.dist_sq.sqrt(), along)
                }
                None => (f32::INFINITY, f32::INFINITY),
            })
            .collect()
    };
    let before = nearest(base, &normals);

    let nb = neighbours(n, &scan_mesh.triangles);
    let smooth = smoothness(&nb, options)?;
    let symbolic: SymbolicCholesky<u32> = factorize_symbolic_cholesky(
        smooth.pattern.as_ref(),
        Side::Lower,
        SymmetricOrdering::Amd,
        Default::default(),
    )
    .map_err(|e| DetailError::Solve(format!("symbolic Cholesky: {e:?}")))?;
    let mut factor = vec![0.0; symbolic.len_val()];
    let mut numeric = MemBuffer::try_new(
        symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
    )
    .map_err(|_| DetailError::Solve("out of memory for the factorisation".into()))?;
    let mut solve_buf = MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq))
        .map_err(|_| DetailError::Solve("out of memory for the solve".into()))?;

    let mut d = vec![0.0f32; n];
    let mut iterations = 0;
    if !scan_tree.is_empty() {
        for &max_distance in &options.iterations {
            let (w, mut rhs) = data_term(
                base,
                &normals,
                &d,
                &Scan {
                    cloud,
                    normals: point_normals.as_deref(),
                    tree: &scan_tree,
                },
                max_distance,
                options,
            );
            let mut values = smooth.values.clone();
            for (i, wi) in w.iter().enumerate() {
                values[smooth.diagonal[i]] += wi;
            }
            symbolic
                .factorize_numeric_llt::<f64>(
                    &mut factor,
                    SparseColMatRef::new(smooth.pattern.as_ref(), &values),
                    Side::Lower,
                    Default::default(),
                    Par::Seq,
                    MemStack::new(&mut numeric),
                    Default::default(),
                )
                .map_err(|e| DetailError::Solve(format!("not positive definite ({e:?})")))?;
            LltRef::new(&symbolic, &factor).solve_in_place_with_conj(
                Conj::No,
                MatMut::from_column_major_slice_mut(&mut rhs, n, 1),
                Par::Seq,
                MemStack::new(&mut solve_buf),
            );
            let limit = options.max_displacement_m;
            for (di, x) in d.iter_mut().zip(&rhs) {
                let x = *x as f32;
                *di = if x.is_finite() {
                    x.clamp(-limit, limit)
                } else {
                    0.0
                };
            }
            iterations += 1;
        }
    }
    let canonical_normals = canonical_mesh.vertex_normals();
    let shrunk = unflip(
        [
            (base, &normals),
            (&canonical_mesh.positions, &canonical_normals),
        ],
        &scan_mesh.triangles,
        &mut d,
    );

    let displaced = |mesh: &TriMesh, normals: &[Vec3]| TriMesh {
        positions: (0..n)
            .map(|i| mesh.positions[i] + d[i] * normals[i])
            .collect(),
        normals: None,
        colors: None,
        triangles: mesh.triangles.clone(),
    };
    let detailed = displaced(scan_mesh, &normals);
    let canonical = displaced(canonical_mesh, &canonical_normals);
    let after = nearest(&detailed.positions, &normals);

    let covered: Vec<usize> = (0..n)
        .filter(|&i| after[i].0 <= options.covered_m)
        .collect();
    let mean_over = |v: &[(f32, f32)]| {
        if covered.is_empty() {
            0.0
        } else {
            covered.iter().map(|&i| v[i].1 as f64).sum::<f64>() / covered.len() as f64 * 1e3
        }
    };
    let mut abs: Vec<f64> = d.iter().map(|x| x.abs() as f64 * 1e3).collect();
    abs.sort_by(f64::total_cmp);
    let mean_abs = abs.iter().sum::<f64>() / n.max(1) as f64;
    let p95 = abs
        .get(((n as f64 * 0.95) as usize).min(n.saturating_sub(1)))
        .copied()
        .unwrap_or(0.0);
    let stats = DetailStats {
        displacement_mean_abs_mm: mean_abs,
        displacement_p95_abs_mm: p95,
        displacement_max_abs_mm: abs.last().copied().unwrap_or(0.0),
        covered_fraction: covered.len() as f64 / n.max(1) as f64,
        residual_before_mm: mean_over(&before),
        residual_after_mm: mean_over(&after),
        shrunk_vertices: shrunk,
        iterations,
        time_ms: started.elapsed().as_secs_f64() * 1e3,
    };
    Ok(Detail {
        displacement: d,
        coverage_m: after.iter().map(|a| a.0).collect(),
        scan_mesh: detailed,
        canonical_mesh: canonical,
        stats,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A UV sphere of radius `r` (m) about the origin, outward triangles.
    fn sphere(r: f32, rings: usize, segments: usize) -> TriMesh {
        let mut positions = vec![Vec3::new(0.0, r, 0.0)];
        for i in 1..rings {
            let theta = std::f32::consts::PI * i as f32 / rings as f32;
            for j in 0..segments {
                let phi = std::f32::consts::TAU * j as f32 / segments as f32;
                positions.push(
                    r * Vec3::new(
                        theta.sin() * phi.cos(),
                        theta.cos(),
                        theta.sin() * phi.sin(),
                    ),
                );
            }
        }
        positions.push(Vec3::new(0.0, -r, 0.0));
        let last = positions.len() as u32 - 1;
        let at = |i: usize, j: usize| (1 + (i - 1) * segments + j % segments) as u32;
        let mut triangles = Vec::new();
        for j in 0..segments {
            triangles.push([0, at(1, j + 1), at(1, j)]);
            triangles.push([last, at(rings - 1, j), at(rings - 1, j + 1)]);
        }
        for i in 1..rings - 1 {
            for j in 0..segments {
                triangles.push([at(i, j), at(i, j + 1), at(i + 1, j)]);
                triangles.push([at(i, j + 1), at(i + 1, j + 1), at(i + 1, j)]);
            }
        }
        TriMesh {
            positions,
            normals: None,
            colors: None,
            triangles,
        }
    }

    fn sphere_cloud(r: f32, count: usize) -> PointCloud {
        // A Fibonacci sphere: near-uniform points with exact normals.
        let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
        let mut positions = Vec::new();
        let mut normals = Vec::new();
        for k in 0..count {
            let y = 1.0 - 2.0 * (k as f32 + 0.5) / count as f32;
            let s = (1.0 - y * y).sqrt();
            let n = Vec3::new(
                s * (golden * k as f32).cos(),
                y,
                s * (golden * k as f32).sin(),
            );
            positions.push(r * n);
            normals.push(n);
        }
        PointCloud {
            positions,
            normals: Some(normals),
            colors: None,
            camera_ids: None,
        }
    }

    #[test]
    fn follows_a_larger_scan_and_keeps_its_canonical_copy() {
        // The "model" is a 0.10 m sphere, the scan a 0.11 m one: every
        // vertex must move out by about 10 mm (the membrane and bending terms
        // are zero for a constant displacement; only ε pulls back).
        let model = sphere(0.10, 24, 48);
        let canonical = {
            let mut c = model.clone();
            c.positions
                .iter_mut()
                .for_each(|p| *p += Vec3::new(1.0, 0.0, 0.0));
            c
        };
        let cloud = sphere_cloud(0.11, 20_000);
        let out = detail(&model, &canonical, &cloud, &DetailOptions::default()).unwrap();
        let radii: Vec<f32> = out.scan_mesh.positions.iter().map(|p| p.length()).collect();
        let worst = radii
            .iter()
            .map(|r| (r - 0.11).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 0.0015, "worst radius error {worst} m");
        // The canonical copy moved by the same displacement along its normals.
        for (c, s) in out
            .canonical_mesh
            .positions
            .iter()
            .zip(&out.scan_mesh.positions)
        {
            assert!((*c - Vec3::new(1.0, 0.0, 0.0) - *s).length() < 1e-5);
        }
        assert!(out.stats.covered_fraction > 0.99);
        assert!(out.stats.residual_before_mm > 9.0);
        assert!(out.stats.residual_after_mm < 1.5);
        assert_eq!(out.stats.shrunk_vertices, 0);
    }

    #[test]
    fn unseen_regions_fade_back_onto_the_model() {
        // Only the upper part (y > 0.03) is scanned, 5 mm outside the model.
        // Seen vertices follow the scan; below the scan's edge the
        // displacement fades (the membrane's reach is sqrt(α/ε) ≈ 6 edges,
        // 13 mm each on this sphere; the bending term carries it further)
        // and the far cap, 9-11 rings from the scan's edge, keeps less than
        // 70 % of it (measured 2026-12-22: 3.8 mm just below the edge, 2.2 mm
        // on the far cap; a long reach, docs/fit.md).
        let model = sphere(0.10, 24, 48);
        let mut cloud = sphere_cloud(0.105, 20_000);
        let keep: Vec<usize> = (0..cloud.positions.len())
            .filter(|&j| cloud.positions[j].y > 0.03)
            .collect();
        cloud.positions = keep.iter().map(|&j| cloud.positions[j]).collect();
        cloud.normals = cloud
            .normals
            .map(|ns| keep.iter().map(|&j| ns[j]).collect());
        let out = detail(&model, &model, &cloud, &DetailOptions::default()).unwrap();
        let mean_abs = |lo: f32, hi: f32| {
            let d: Vec<f32> = model
                .positions
                .iter()
                .zip(&out.displacement)
                .filter(|(p, _)| p.y > lo && p.y <= hi)
                .map(|(_, d)| d.abs())
                .collect();
            d.iter().sum::<f32>() / d.len() as f32
        };
        for (p, d) in model.positions.iter().zip(&out.displacement) {
            if p.y > 0.05 {
                assert!((d - 0.005).abs() < 0.0015, "seen vertex moved {d}");
            }
            if p.y < -0.08 {
                assert!(d.abs() < 0.003, "far unseen vertex moved {d}");
            }
        }
        let (near, far) = (mean_abs(-0.03, 0.0), mean_abs(-0.1, -0.08));
        assert!(
            far < 0.7 * near,
            "no fade: {near} m near the edge, {far} m far"
        );
        assert!(out.stats.covered_fraction > 0.4 && out.stats.covered_fraction < 0.8);
    }

    #[test]
    fn noise_is_not_copied() {
        // A scan on the model's surface with 2 mm of normal noise: the layer
        // moves the surface by well under the noise.
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let model = sphere(0.10, 24, 48);
        let mut cloud = sphere_cloud(0.10, 20_000);
        let normals = cloud.normals.clone().unwrap();
        for (p, n) in cloud.positions.iter_mut().zip(&normals) {
            let e: f32 = rng.random_range(-0.0035..0.0035);
            *p += e * *n;
        }
        let out = detail(&model, &model, &cloud, &DetailOptions::default()).unwrap();
        assert!(
            out.stats.displacement_mean_abs_mm < 0.5,
            "moved {} mm",
            out.stats.displacement_mean_abs_mm
        );
    }

    #[test]
    fn bad_inputs_name_the_field() {
        let model = sphere(0.10, 8, 16);
        let cloud = sphere_cloud(0.10, 500);
        let mut other = model.clone();
        other.positions.pop();
        let e = detail(&model, &other, &cloud, &DetailOptions::default()).unwrap_err();
        assert!(e.to_string().contains("canonical_mesh"), "{e}");
        let options = DetailOptions {
            anchor: 0.0,
            ..DetailOptions::default()
        };
        let e = detail(&model, &model, &cloud, &options).unwrap_err();
        assert!(e.to_string().contains("`anchor`"), "{e}");
        let mut broken = model.clone();
        broken.triangles[3] = [0, 1, 9999];
        let e = detail(&broken, &broken, &cloud, &DetailOptions::default()).unwrap_err();
        assert!(e.to_string().contains("triangles[3]"), "{e}");
        // Normals of another length than the positions are not trusted: the
        // vertex normals stand in and the layer still follows the scan.
        let mut short = sphere_cloud(0.11, 5_000);
        short.normals.as_mut().unwrap().truncate(100);
        let out = detail(&model, &model, &short, &DetailOptions::default()).unwrap();
        let mean = out.displacement.iter().sum::<f32>() / out.displacement.len() as f32;
        assert!((mean - 0.01).abs() < 0.002, "mean displacement {mean} m");
        // An empty cloud and NaN points are no evidence: the body stays.
        let empty = PointCloud {
            positions: vec![Vec3::NAN; 3],
            normals: None,
            colors: None,
            camera_ids: None,
        };
        let out = detail(&model, &model, &empty, &DetailOptions::default()).unwrap();
        assert!(out.displacement.iter().all(|d| *d == 0.0));
        assert_eq!(out.stats.covered_fraction, 0.0);
    }
}
