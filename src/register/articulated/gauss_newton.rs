//! The energy of the articulated ICP and its Gauss-Newton machinery: the
//! mean of `(n·(v' − q))² + w_pt |v' − q|²` over the pairs (m²) plus the
//! rotation and scale priors, the analytic Jacobians of rotations about the
//! posed joints (posed world frame), log-scales and the root translation
//! accumulated as dense JᵀWJ and JᵀWr, the damped Cholesky solve over the
//! active unknowns, and the update `Q_k ← exp(R_parentᵀ δω_k) Q_k`,
//! `σ_k ← σ_k + δσ_k`, `t ← t + δt`.

use super::{ArticulatedIcp, ArticulatedPose, Fk, Pair};
use glam::{DMat3, DQuat, DVec3};
use rayon::prelude::*;

impl ArticulatedIcp {
    /// Mean data energy of `pairs` plus the priors (m²).
    pub(super) fn energy(&self, pose: &ArticulatedPose, pairs: &[Pair], active: &[bool]) -> f64 {
        let fk = self.forward_kinematics(pose);
        let (posed, _) = self.skin(&fk);
        let wpt = self.options.point_to_point_weight;
        let data: f64 = pairs
            .iter()
            .map(|p| {
                let d = posed[p.vertex] - p.target;
                p.weight * (p.normal.dot(d).powi(2) + wpt * d.length_squared())
            })
            .sum();
        data + self.prior_energy(pose, active)
    }

    fn prior_energy(&self, pose: &ArticulatedPose, active: &[bool]) -> f64 {
        let mut e = 0.0;
        for k in 1..self.heads.len() {
            let base = 3 + 4 * k;
            if active[base] {
                e += self.options.prior_rotation
                    * pose.rotations[k]
                        .normalize()
                        .to_scaled_axis()
                        .length_squared();
            }
            if active[base + 3] {
                e += self.options.prior_scale * pose.log_scales[k].powi(2);
            }
        }
        e
    }

    /// JᵀWJ and JᵀWr (dense, `unknowns()` square, row-major) of the data
    /// term and the priors.
    pub(super) fn normal_equations(
        &self,
        pose: &ArticulatedPose,
        fk: &Fk,
        posed: &[DVec3],
        pairs: &[Pair],
        active: &[bool],
    ) -> (Vec<f64>, Vec<f64>) {
        let n = self.unknowns();
        let wpt = self.options.point_to_point_weight;
        let (mut jtj, mut jtr) = pairs
            .par_iter()
            .with_min_len(256)
            .fold(
                || (vec![0.0; n * n], vec![0.0; n]),
                |(mut jtj, mut jtr), p| {
                    // Per bone on the vertex's chains: u_ik (the rotation's
                    // lever) and the scale's displacement ∂v'/∂σ_k.
                    let mut us: Vec<(usize, DVec3, DVec3)> = Vec::with_capacity(16);
                    let v = self.rest[p.vertex];
                    for inf in self.weights.vertex(p.vertex) {
                        let j = inf.bone as usize;
                        let g = fk.lin[j] * v + fk.off[j];
                        let mut below: Option<usize> = None;
                        for &k in &self.chains[j] {
                            let u = (g - fk.joints[k]) * inf.weight;
                            let us_k = if !self.length_bones[k] {
                                u
                            } else {
                                let a = self.axes[k];
                                let along = match below {
                                    None => a.dot(v - self.heads[k]),
                                    Some(c) => self.axial_offsets[c],
                                };
                                fk.frame_lin[k]
                                    * a
                                    * (along * pose.log_scales[k].exp() * inf.weight)
                            };
                            match us.iter_mut().find(|e| e.0 == k) {
                                Some(e) => {
                                    e.1 += u;
                                    e.2 += us_k;
                                }
                                None => us.push((k, u, us_k)),
                            }
                            below = Some(k);
                        }
                    }
                    // The pair's energy w [(n·d)² + w_pt |d|²] as three
                    // orthogonal rows: n̂ with weight w (|n|² + w_pt), and two
                    // tangents with w w_pt (the same quadratic form).
                    let d = posed[p.vertex] - p.target;
                    let n_sq = p.normal.length_squared();
                    let n_unit = if n_sq > 0.0 {
                        p.normal / n_sq.sqrt()
                    } else {
                        DVec3::X
                    };
                    let (t1, t2) = n_unit.any_orthonormal_pair();
                    let rows = [
                        (n_unit, p.weight * (n_sq + wpt)),
                        (t1, p.weight * wpt),
                        (t2, p.weight * wpt),
                    ];
                    let nrows = if wpt > 0.0 { 3 } else { 1 };
                    // The active unknowns this pair touches (one pattern
                    // for all rows) and each row's Jacobian entries.
                    let mut idx: Vec<usize> = Vec::with_capacity(3 + 4 * us.len());
                    let mut val: [Vec<f64>; 3] =
                        std::array::from_fn(|_| Vec::with_capacity(3 + 4 * us.len()));
                    for a in 0..3 {
                        idx.push(a);
                    }
                    for &(k, _, _) in &us {
                        let base = 3 + 4 * k;
                        idx.extend((base..base + 4).filter(|&x| active[x]));
                    }
                    for (r, &(dir, _)) in rows.iter().enumerate().take(nrows) {
                        let vals = &mut val[r];
                        vals.extend_from_slice(&[dir.x, dir.y, dir.z]);
                        for &(k, u, us_k) in &us {
                            let base = 3 + 4 * k;
                            let c = u.cross(dir);
                            for a in 0..3 {
                                if active[base + a] {
                                    vals.push(c[a]);
                                }
                            }
                            if active[base + 3] {
                                vals.push(dir.dot(us_k));
                            }
                        }
                    }
                    // Jᵀr, and JᵀWJ on one triangle (each unordered pair of
                    // entries once, mirrored after the reduction).
                    for (r, &(dir, w)) in rows.iter().enumerate().take(nrows) {
                        let wr = w * dir.dot(d);
                        for (x, &a) in idx.iter().enumerate() {
                            jtr[a] += wr * val[r][x];
                        }
                    }
                    let (w0, w1) = (rows[0].1, rows[1].1);
                    for x in 0..idx.len() {
                        let row = &mut jtj[idx[x] * n..(idx[x] + 1) * n];
                        if nrows == 3 {
                            let (a0, a1, a2) = (w0 * val[0][x], w1 * val[1][x], w1 * val[2][x]);
                            for y in x..idx.len() {
                                row[idx[y]] += a0 * val[0][y] + a1 * val[1][y] + a2 * val[2][y];
                            }
                        } else {
                            let a0 = w0 * val[0][x];
                            for y in x..idx.len() {
                                row[idx[y]] += a0 * val[0][y];
                            }
                        }
                    }
                    (jtj, jtr)
                },
            )
            .reduce(
                || (vec![0.0; n * n], vec![0.0; n]),
                |(mut a, mut b), (c, d)| {
                    a.iter_mut().zip(&c).for_each(|(x, y)| *x += y);
                    b.iter_mut().zip(&d).for_each(|(x, y)| *x += y);
                    (a, b)
                },
            );
        // Each off-diagonal pair was added to one of its two slots.
        for i in 0..n {
            for j in i + 1..n {
                let v = jtj[i * n + j] + jtj[j * n + i];
                jtj[i * n + j] = v;
                jtj[j * n + i] = v;
            }
        }
        // Priors: residual log Q_k + R_parentᵀ δω_k, and σ_k + δσ_k.
        for k in 1..self.heads.len() {
            let base = 3 + 4 * k;
            if active[base] {
                let lam = self.options.prior_rotation;
                let rp = self.parents[k].map_or(DMat3::IDENTITY, |p| fk.rot[p]);
                let g = rp * pose.rotations[k].normalize().to_scaled_axis() * lam;
                for a in 0..3 {
                    jtj[(base + a) * n + base + a] += lam;
                    jtr[base + a] += g[a];
                }
            }
            if active[base + 3] {
                let lam = self.options.prior_scale;
                jtj[(base + 3) * n + base + 3] += lam;
                jtr[base + 3] += lam * pose.log_scales[k];
            }
        }
        (jtj, jtr)
    }

    /// The pose after the increment `step` (see the module docs).
    pub(super) fn apply_step(
        &self,
        pose: &ArticulatedPose,
        fk: &Fk,
        step: &[f64],
    ) -> ArticulatedPose {
        let mut out = pose.clone();
        out.translation += DVec3::new(step[0], step[1], step[2]);
        for k in 0..self.heads.len() {
            let base = 3 + 4 * k;
            let w = DVec3::new(step[base], step[base + 1], step[base + 2]);
            if w != DVec3::ZERO {
                let rp = self.parents[k].map_or(DMat3::IDENTITY, |p| fk.rot[p]);
                out.rotations[k] =
                    (DQuat::from_scaled_axis(rp.transpose() * w) * pose.rotations[k]).normalize();
            }
            out.log_scales[k] += step[base + 3];
        }
        out
    }
}

/// Solves `(JᵀJ + μ diag(JᵀJ) + ε I) δ = −Jᵀr` over the active unknowns
/// (Cholesky); inactive unknowns get 0. `None` if not positive definite.
pub(super) fn solve_damped(jtj: &[f64], jtr: &[f64], active: &[bool], mu: f64) -> Option<Vec<f64>> {
    let n = jtr.len();
    let map: Vec<usize> = (0..n).filter(|&a| active[a]).collect();
    let m = map.len();
    let mut a = nalgebra::DMatrix::<f64>::zeros(m, m);
    let mut b = nalgebra::DVector::<f64>::zeros(m);
    for (x, &i) in map.iter().enumerate() {
        for (y, &j) in map.iter().enumerate() {
            a[(x, y)] = jtj[i * n + j];
        }
        a[(x, x)] += mu * jtj[i * n + i] + 1e-12;
        b[x] = -jtr[i];
    }
    let chol = nalgebra::linalg::Cholesky::new(a)?;
    let d = chol.solve(&b);
    let mut out = vec![0.0; n];
    for (x, &i) in map.iter().enumerate() {
        out[i] = d[x];
    }
    out.iter().all(|v| v.is_finite()).then_some(out)
}
