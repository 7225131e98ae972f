//! Levenberg-Marquardt on the dense normal equations.
//!
//! With the pairs fixed the data energy is `Σ_i E_i(v_i(γ))`, `E_i` the
//! vertex quadrics of [`super::correspond`]; linearising `v_i(γ + δ) ≈ v_i +
//! J_i δ` gives `H = Σ_i J_iᵀ S_i J_i` and `g = Σ_i J_iᵀ (S_i v_i − h_i)`
//! (half the Gauss-Newton Hessian and gradient); each prior residual `r`
//! adds `∇r ∇rᵀ` and `r ∇r`. The step solves `(H + λ diag(H) + ε I) δ = −g`
//! (Marquardt's scaling, Cholesky; ε = 1e-9 keeps frozen directions
//! regular); it is accepted when the energy at the new state (same pairs)
//! is lower, with λ divided by 3, else λ is multiplied by 4 and the step
//! retried.

use super::correspond::Pairs;
use super::jacobian::{Evaluator, ParamLayout, Posed, VertexJacobian};
use super::prior::PriorResidual;
use glam::DVec3;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

/// Half Gauss-Newton Hessian and half gradient over a layout's unknowns.
#[derive(Debug, Clone, PartialEq)]
pub struct NormalEquations {
    /// `H` (P × P, symmetric).
    pub h: DMatrix<f64>,
    /// `g` (P).
    pub g: DVector<f64>,
}

/// The data part of the normal equations at `posed` over `layout`, and the
/// data energy there.
pub fn data_normal_equations(
    evaluator: &Evaluator<'_>,
    posed: &Posed,
    layout: &ParamLayout,
    pairs: &Pairs,
) -> (NormalEquations, f64) {
    let p = layout.len();
    let bones = evaluator.bone_count();
    let chunk = pairs.vertices.len().div_ceil(8).max(64);
    let (h, g, e) = pairs
        .vertices
        .par_chunks(chunk)
        .zip(pairs.quadrics.par_chunks(chunk))
        .map(|(verts, quads)| {
            let mut h = vec![0.0; p * p];
            let mut g = vec![0.0; p];
            let mut e = 0.0;
            let mut jac = VertexJacobian::default();
            let mut scratch = vec![(DVec3::ZERO, 0.0); bones];
            let mut sc: Vec<DVec3> = Vec::new();
            for (&i, q) in verts.iter().zip(quads) {
                evaluator.vertex_jacobian(posed, i, layout, &mut jac, &mut scratch);
                e += q.energy(jac.position);
                let r = q.half_gradient(jac.position);
                sc.clear();
                sc.extend(jac.columns.iter().map(|(_, c)| q.s * *c));
                // One triangle of H: each unordered pair of columns once
                // (H is symmetric; mirrored below).
                for (a, (ia, ca)) in jac.columns.iter().enumerate() {
                    g[*ia] += ca.dot(r);
                    let row = &mut h[ia * p..(ia + 1) * p];
                    for ((ib, _), scb) in jac.columns[..=a].iter().zip(&sc[..=a]) {
                        row[*ib] += ca.dot(*scb);
                    }
                }
            }
            (h, g, e)
        })
        .reduce(
            || (vec![0.0; p * p], vec![0.0; p], 0.0),
            |(mut h1, mut g1, e1), (h2, g2, e2)| {
                h1.iter_mut().zip(&h2).for_each(|(a, b)| *a += b);
                g1.iter_mut().zip(&g2).for_each(|(a, b)| *a += b);
                (h1, g1, e1 + e2)
            },
        );
    // Each off-diagonal pair was accumulated into one of (a, b), (b, a)
    // (the columns come in unknown order, so the lower one); the sum is
    // exact (the other is 0) and makes H symmetric.
    let mut h = h;
    for a in 0..p {
        for b in a + 1..p {
            let s = h[a * p + b] + h[b * p + a];
            h[a * p + b] = s;
            h[b * p + a] = s;
        }
    }
    (
        NormalEquations {
            h: DMatrix::from_row_slice(p, p, &h),
            g: DVector::from_vec(g),
        },
        e,
    )
}

/// Adds prior residuals to the normal equations.
pub fn add_priors(ne: &mut NormalEquations, residuals: &[PriorResidual]) {
    for r in residuals {
        for &(a, da) in &r.jacobian {
            ne.g[a] += r.value * da;
            for &(b, db) in &r.jacobian {
                ne.h[(a, b)] += da * db;
            }
        }
    }
}

/// The damped step `δ = −(H + λ diag(H) + ε I)⁻¹ g`; `None` when the
/// system is not positive definite or the step not finite.
pub fn damped_step(ne: &NormalEquations, lambda: f64) -> Option<DVector<f64>> {
    let p = ne.g.len();
    let mut a = ne.h.clone();
    for i in 0..p {
        a[(i, i)] += lambda * ne.h[(i, i)].max(0.0) + 1e-9;
    }
    let step = a.cholesky()?.solve(&(-&ne.g));
    step.iter().all(|x| x.is_finite()).then_some(step)
}
